//! Triangle meshes of the walls for drawing: cylinders, end plates, and perforated disks
//! (faces with the holes cut out, rims and hole walls). Rotating parts are meshed at angle 0;
//! the shader turns them about x with the stirrer.

use crate::dem::walls::{Shape, Wall};
use glam::{DVec3, Vec3};
use std::f32::consts::TAU;

#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    pub pos: [f32; 3],
    pub normal: [f32; 3],
}

#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub vertices: Vec<Vertex>,
}

impl Mesh {
    fn tri(&mut self, a: Vec3, b: Vec3, c: Vec3, n: Vec3) {
        for p in [a, b, c] {
            self.vertices.push(Vertex {
                pos: p.to_array(),
                normal: n.to_array(),
            });
        }
    }

    fn quad(&mut self, a: Vec3, b: Vec3, c: Vec3, d: Vec3, n: Vec3) {
        self.tri(a, b, c, n);
        self.tri(a, c, d, n);
    }

    /// A cylinder of `radius` about x from x0 to x1, normals pointing outwards (`sign` = 1) or
    /// inwards (−1), optionally offset to centre (cy, cz).
    fn cylinder(&mut self, radius: f32, x0: f32, x1: f32, centre: (f32, f32), segments: usize) {
        for k in 0..segments {
            let (a0, a1) = (
                TAU * k as f32 / segments as f32,
                TAU * (k + 1) as f32 / segments as f32,
            );
            let p = |a: f32, x: f32| {
                Vec3::new(x, centre.0 + radius * a.cos(), centre.1 + radius * a.sin())
            };
            let n = Vec3::new(0.0, (0.5 * (a0 + a1)).cos(), (0.5 * (a0 + a1)).sin());
            self.quad(p(a0, x0), p(a1, x0), p(a1, x1), p(a0, x1), n);
        }
    }

    /// A disk face at x between radii r0 and r1, less the given holes (centre y, z, radius),
    /// cut out on a fine polar grid.
    fn face(&mut self, x: f32, r0: f32, r1: f32, holes: &[(f32, f32, f32)], normal: Vec3) {
        let (nr, ns) = (28usize, 180usize);
        for i in 0..nr {
            let (ra, rb) = (
                r0 + (r1 - r0) * i as f32 / nr as f32,
                r0 + (r1 - r0) * (i + 1) as f32 / nr as f32,
            );
            for k in 0..ns {
                let (a0, a1) = (TAU * k as f32 / ns as f32, TAU * (k + 1) as f32 / ns as f32);
                let (rm, am) = (0.5 * (ra + rb), 0.5 * (a0 + a1));
                let (ym, zm) = (rm * am.cos(), rm * am.sin());
                if holes
                    .iter()
                    .any(|&(hy, hz, hr)| (ym - hy).hypot(zm - hz) < hr)
                {
                    continue;
                }
                let p = |r: f32, a: f32| Vec3::new(x, r * a.cos(), r * a.sin());
                self.quad(p(ra, a0), p(rb, a0), p(rb, a1), p(ra, a1), normal);
            }
        }
    }
}

/// The meshes of the walls: (fixed parts, rotating parts). `domain` bounds the infinite
/// shapes (planes, cylinders) along x and in the cross-section.
pub fn build(walls: &[Wall], domain: (DVec3, DVec3)) -> (Mesh, Mesh) {
    let (lo, hi) = (domain.0.as_vec3(), domain.1.as_vec3());
    let chamber = walls.iter().find_map(|w| match w.shape {
        Shape::CylinderInside { radius } => Some(radius as f32),
        _ => None,
    });
    let shaft = walls.iter().find_map(|w| match w.shape {
        Shape::CylinderOutside { radius } => Some(radius as f32),
        _ => None,
    });
    // Beads press slightly into the walls they touch; the enclosing walls are drawn a hair
    // outside the true surface so those beads do not poke through the translucent shell.
    let pad = 0.01 * chamber.unwrap_or(0.5 * (hi - lo).min_element());
    let (mut fixed, mut turning) = (Mesh::default(), Mesh::default());
    for w in walls {
        let m = if w.rotating { &mut turning } else { &mut fixed };
        match w.shape {
            Shape::CylinderInside { radius } => {
                m.cylinder(radius as f32 + pad, lo.x, hi.x, (0.0, 0.0), 128)
            }
            Shape::CylinderOutside { radius } => {
                m.cylinder(radius as f32 - pad, lo.x, hi.x, (0.0, 0.0), 128)
            }
            Shape::Plane { point, normal } => {
                let (n, p) = (normal.as_vec3(), point.as_vec3() - pad * normal.as_vec3());
                if n.x.abs() > 0.999 && chamber.is_some() {
                    m.face(
                        p.x,
                        shaft.unwrap_or(0.0),
                        chamber.unwrap_or(0.0) + pad,
                        &[],
                        n,
                    );
                } else {
                    plane_quad(m, p, n, lo, hi);
                }
            }
            Shape::Disk {
                centre,
                half_thickness,
                radius,
                holes,
                hole_radius,
                pitch_radius,
            } => {
                // Drawn a hair inside the true solid, for the same reason as the shell.
                let (c, h, r) = (
                    centre as f32,
                    half_thickness as f32 - pad,
                    radius as f32 - pad,
                );
                let list: Vec<(f32, f32, f32)> = (0..holes)
                    .map(|k| {
                        let a = TAU * k as f32 / holes as f32;
                        let p = pitch_radius as f32;
                        (p * a.cos(), p * a.sin(), hole_radius as f32 + pad)
                    })
                    .collect();
                let inner = shaft.map_or(0.0, |r| r - pad);
                m.face(c - h, inner, r, &list, -Vec3::X);
                m.face(c + h, inner, r, &list, Vec3::X);
                m.cylinder(r, c - h, c + h, (0.0, 0.0), 128);
                for &(y, z, hr) in &list {
                    m.cylinder(hr, c - h, c + h, (y, z), 32);
                }
            }
        }
    }
    (fixed, turning)
}

/// An axis-aligned plane drawn as the rectangle of the domain box it spans.
fn plane_quad(m: &mut Mesh, p: Vec3, n: Vec3, lo: Vec3, hi: Vec3) {
    let axis = n.abs().max_position();
    let v = p[axis];
    let (u, w) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let corner = |a: f32, b: f32| {
        let mut q = Vec3::ZERO;
        q[axis] = v;
        q[u] = a;
        q[w] = b;
        q
    };
    m.quad(
        corner(lo[u], lo[w]),
        corner(hi[u], lo[w]),
        corner(hi[u], hi[w]),
        corner(lo[u], hi[w]),
        n,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mill_meshes_into_a_fixed_and_a_turning_part_with_holes() {
        let walls = crate::dem::walls::ls1(1.0);
        let d = (
            DVec3::new(0.0, -0.042, -0.042),
            DVec3::new(0.2, 0.042, 0.042),
        );
        let (fixed, turning) = build(&walls, d);
        assert!(!fixed.vertices.is_empty() && !turning.vertices.is_empty());
        // No disk-face vertex lies strictly inside a hole.
        for v in &turning.vertices {
            let (y, z) = (v.pos[1], v.pos[2]);
            if v.normal[0].abs() > 0.99 {
                for k in 0..6 {
                    let a = TAU * k as f32 / 6.0;
                    let d = (y - 0.024 * a.cos()).hypot(z - 0.024 * a.sin());
                    assert!(d > 0.007 - 0.0025, "vertex in a hole: {v:?}");
                }
            }
        }
        // Every vertex is inside the chamber.
        for v in fixed.vertices.iter().chain(&turning.vertices) {
            assert!(v.pos[1].hypot(v.pos[2]) <= 0.042 * 1.01 + 1e-6);
        }
    }
}
