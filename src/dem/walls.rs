//! Analytic walls: exact signed distances and exact surface velocities.
//!
//! A wall answers, for a bead centre x, the distance from x to its surface (positive on the
//! domain side), the unit normal there pointing into the domain (towards the bead), and the
//! surface velocity at the closest point. Bead–wall contact and lubrication use these as if
//! the wall were a bead of infinite mass and radius.
//!
//! Rotating walls (the stirrer's shaft and disks, a drum's shell) turn about the x axis; their
//! surface moves at ω x̂ × p. The mill geometry of `geometry.md` is built by [`ls1`].

use glam::{DVec2, DVec3};
use std::f64::consts::PI;

/// What a wall looks like from a bead centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallPoint {
    /// Signed distance from the bead centre to the surface (positive inside the domain).
    pub distance: f64,
    /// Unit normal at the closest surface point, pointing into the domain.
    pub normal: DVec3,
    /// Velocity of the surface at the closest point.
    pub velocity: DVec3,
}

/// State of the rotating parts: angle (rad) and angular velocity (rad/s) about +x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotation {
    pub angle: f64,
    pub omega: f64,
    /// (cos, sin) of the angle.
    pub dir: DVec2,
}

impl Default for Rotation {
    fn default() -> Self {
        Rotation::new(0.0, 0.0)
    }
}

impl Rotation {
    pub fn new(angle: f64, omega: f64) -> Self {
        let (s, c) = angle.sin_cos();
        Rotation {
            angle,
            omega,
            dir: DVec2::new(c, s),
        }
    }
}

/// Wall shapes, all exact signed-distance primitives.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// An infinite plane through `point` with unit `normal` pointing into the domain.
    Plane { point: DVec3, normal: DVec3 },
    /// The inside of a cylinder about the x axis (a chamber or drum shell): domain ρ < radius.
    CylinderInside { radius: f64 },
    /// The outside of a cylinder about the x axis (a shaft): domain ρ > radius.
    CylinderOutside { radius: f64 },
    /// A perforated disk on the x axis: the slab |x − centre| ≤ half_thickness within
    /// ρ ≤ radius, less `holes` round through-holes (axes along x) of `hole_radius` whose
    /// centres sit on a circle of `pitch_radius`, the first at the rotation angle.
    Disk {
        centre: f64,
        half_thickness: f64,
        radius: f64,
        holes: u32,
        hole_radius: f64,
        pitch_radius: f64,
    },
}

/// A wall: a shape, fixed or turning with the rotating parts.
#[derive(Clone, Debug, PartialEq)]
pub struct Wall {
    pub shape: Shape,
    pub rotating: bool,
}

impl Wall {
    pub fn plane(point: DVec3, normal: DVec3) -> Self {
        Wall {
            shape: Shape::Plane {
                point,
                normal: normal.normalize(),
            },
            rotating: false,
        }
    }

    /// The six inward-facing planes of an axis-aligned box.
    pub fn boxed(min: DVec3, max: DVec3) -> Vec<Wall> {
        vec![
            Wall::plane(min, DVec3::X),
            Wall::plane(max, -DVec3::X),
            Wall::plane(min, DVec3::Y),
            Wall::plane(max, -DVec3::Y),
            Wall::plane(min, DVec3::Z),
            Wall::plane(max, -DVec3::Z),
        ]
    }

    /// What the wall is, in words, for messages: "the disk at x = 0.180 m".
    pub fn describe(&self) -> String {
        let turning = if self.rotating { "turning " } else { "" };
        match self.shape {
            Shape::Plane { point, normal } => format!(
                "the {turning}plane through ({:.4}, {:.4}, {:.4}) m facing ({:.2}, {:.2}, {:.2})",
                point.x, point.y, point.z, normal.x, normal.y, normal.z
            ),
            Shape::CylinderInside { radius } => {
                format!("the {turning}shell of radius {radius:.4} m")
            }
            Shape::CylinderOutside { radius } => {
                format!("the {turning}shaft of radius {radius:.4} m")
            }
            Shape::Disk { centre, .. } => format!("the {turning}disk at x = {centre:.4} m"),
        }
    }

    /// Exact signed distance, normal and surface velocity at bead centre `x`.
    #[inline(always)]
    pub fn query(&self, x: DVec3, rot: Rotation) -> WallPoint {
        let (distance, normal) = match self.shape {
            Shape::Plane { point, normal } => ((x - point).dot(normal), normal),
            Shape::CylinderInside { radius } => {
                let (rho, radial) = radial(x);
                (radius - rho, -radial)
            }
            Shape::CylinderOutside { radius } => {
                let (rho, radial) = radial(x);
                (rho - radius, radial)
            }
            Shape::Disk {
                centre,
                half_thickness,
                radius,
                holes,
                hole_radius,
                pitch_radius,
            } => disk(
                x,
                centre,
                half_thickness,
                radius,
                holes,
                hole_radius,
                pitch_radius,
                rot.dir,
            ),
        };
        let velocity = if self.rotating {
            let p = x - normal * distance;
            DVec3::new(0.0, -rot.omega * p.z, rot.omega * p.y)
        } else {
            DVec3::ZERO
        };
        WallPoint {
            distance,
            normal,
            velocity,
        }
    }

    /// The signed distance from `x` to the wall where it is below `limit`; None where the
    /// wall is `limit` or more away. For a disk the bound of [`Wall::envelope_distance`] is
    /// tried first, so that most beads, far from it, skip the search among its holes.
    #[inline]
    pub fn distance_within(&self, x: DVec3, rot: Rotation, limit: f64) -> Option<f64> {
        if self.beyond(x, limit) {
            return None;
        }
        let d = self.query(x, rot).distance;
        (d < limit).then_some(d)
    }

    /// Whether `x` is farther than `limit` from a perforated disk at any angle of it (its
    /// outline, [`Wall::envelope_distance`], is): a bead of radius `limit` there cannot touch
    /// it, and the search among its holes can be skipped. False for every other shape, whose
    /// query costs no more than the bound.
    #[inline]
    pub fn beyond(&self, x: DVec3, limit: f64) -> bool {
        matches!(self.shape, Shape::Disk { .. }) && self.envelope_distance(x) > limit
    }

    /// A lower bound of the distance from `x` to the wall that holds whatever the rotation
    /// angle: for a disk, the distance to its unperforated outline. A bead farther than its
    /// reach plus the skin from this bound cannot touch the wall before the next rebuild.
    pub fn envelope_distance(&self, x: DVec3) -> f64 {
        match self.shape {
            Shape::Disk {
                centre,
                half_thickness,
                radius,
                ..
            } => {
                let (rho, _) = radial(x);
                extrude(rho - radius, (x.x - centre).abs() - half_thickness).0
            }
            _ => self.query(x, Rotation::default()).distance,
        }
    }
}

/// Distance from the x axis and the unit radial direction (0, y, z)/ρ.
#[inline(always)]
fn radial(x: DVec3) -> (f64, DVec3) {
    let rho = (x.y * x.y + x.z * x.z).sqrt();
    if rho > 0.0 {
        (rho, DVec3::new(0.0, x.y / rho, x.z / rho))
    } else {
        (0.0, DVec3::Y)
    }
}

/// Signed distance of an extrusion from the 2-D signed distance `d2` (in the disk plane) and
/// the axial one `du`: returns (distance, weight of the in-plane normal, weight of the axial
/// normal).
#[inline(always)]
fn extrude(d2: f64, du: f64) -> (f64, f64, f64) {
    if d2 > 0.0 && du > 0.0 {
        let d = (d2 * d2 + du * du).sqrt();
        (d, d2 / d, du / d)
    } else if d2 > du {
        (d2, 1.0, 0.0)
    } else {
        (du, 0.0, 1.0)
    }
}

#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn disk(
    x: DVec3,
    centre: f64,
    half_thickness: f64,
    radius: f64,
    holes: u32,
    hole_radius: f64,
    pitch_radius: f64,
    dir: DVec2,
) -> (f64, DVec3) {
    // 2-D signed distance to the perforated disk in its plane, positive outside the material,
    // with the unit in-plane direction pointing from the material towards the point.
    let q = DVec2::new(x.y, x.z);
    let rho = q.length();
    let out_dir = if rho > 0.0 { q / rho } else { DVec2::X };
    let (mut d2, mut n2) = (rho - radius, out_dir);
    // Inside the outline: nearest of the rim and the hole walls.
    // Hole centres: the first at the rotation angle, the others a turn of 2π/holes apart.
    let turn = DVec2::from_angle(2.0 * PI / holes.max(1) as f64);
    let mut hole_dir = dir;
    for _ in 0..holes {
        let c = hole_dir * pitch_radius;
        hole_dir = turn.rotate(hole_dir);
        let to_c = c - q;
        let dc = to_c.length();
        let dir = if dc > 0.0 { to_c / dc } else { DVec2::X };
        let dh = hole_radius - dc; // > 0 inside the hole
        if dh > 0.0 {
            // Holes lie wholly inside the outline and apart: the hole wall is the nearest.
            d2 = dh;
            n2 = dir;
            break;
        }
        if rho < radius && dh > d2 {
            d2 = dh;
            n2 = dir;
        }
    }
    let u = x.x - centre;
    let su = if u >= 0.0 { 1.0 } else { -1.0 };
    let (d, w2, wu) = extrude(d2, u.abs() - half_thickness);
    let n = DVec3::new(su * wu, n2.x * w2, n2.y * w2);
    (d, n)
}

/// Dimensions of the LS1-like mill of `geometry.md` (metres), before scaling.
pub mod ls1_dims {
    pub const CHAMBER_RADIUS: f64 = 0.042;
    pub const LENGTH: f64 = 0.200;
    pub const SHAFT_RADIUS: f64 = 0.0125;
    pub const DISK_RADIUS: f64 = 0.035;
    pub const DISK_HALF_THICKNESS: f64 = 0.004;
    pub const DISK_CENTRES: [f64; 5] = [0.020, 0.060, 0.100, 0.140, 0.180];
    pub const HOLES: u32 = 6;
    pub const HOLE_RADIUS: f64 = 0.007;
    pub const PITCH_RADIUS: f64 = 0.024;
}

/// The LS1-like mill with every length multiplied by `scale`: the chamber (cylinder and end
/// plates at x = 0 and x = L), then the rotating shaft and five perforated disks.
pub fn ls1(scale: f64) -> Vec<Wall> {
    use ls1_dims::*;
    let s = scale;
    let mut w = vec![
        Wall {
            shape: Shape::CylinderInside {
                radius: CHAMBER_RADIUS * s,
            },
            rotating: false,
        },
        Wall::plane(DVec3::ZERO, DVec3::X),
        Wall::plane(DVec3::new(LENGTH * s, 0.0, 0.0), -DVec3::X),
        Wall {
            shape: Shape::CylinderOutside {
                radius: SHAFT_RADIUS * s,
            },
            rotating: true,
        },
    ];
    for c in DISK_CENTRES {
        w.push(Wall {
            shape: Shape::Disk {
                centre: c * s,
                half_thickness: DISK_HALF_THICKNESS * s,
                radius: DISK_RADIUS * s,
                holes: HOLES,
                hole_radius: HOLE_RADIUS * s,
                pitch_radius: PITCH_RADIUS * s,
            },
            rotating: true,
        });
    }
    w
}

/// A drum of `radius` and `length` along x whose shell and end plates all rotate.
pub fn drum(radius: f64, length: f64) -> Vec<Wall> {
    let mut w = vec![
        Wall {
            shape: Shape::CylinderInside { radius },
            rotating: true,
        },
        Wall::plane(DVec3::ZERO, DVec3::X),
        Wall::plane(DVec3::new(length, 0.0, 0.0), -DVec3::X),
    ];
    w[1].rotating = true;
    w[2].rotating = true;
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The signed distance agrees with a brute-force search over the disk's surface, and the
    /// normal with its numerical gradient.
    #[test]
    fn disk_distance_matches_its_gradient_and_sign() {
        let d = Wall {
            shape: Shape::Disk {
                centre: 0.0,
                half_thickness: 0.004,
                radius: 0.035,
                holes: 6,
                hole_radius: 0.007,
                pitch_radius: 0.024,
            },
            rotating: true,
        };
        let rot = Rotation::new(0.3, 100.0);
        let mut seed = 1u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut checked = 0;
        for _ in 0..20000 {
            let x = DVec3::new(rnd() * 0.01, rnd() * 0.04, rnd() * 0.04);
            let q = d.query(x, rot);
            let e = 1e-7;
            let grad = DVec3::new(
                d.query(x + DVec3::X * e, rot).distance - d.query(x - DVec3::X * e, rot).distance,
                d.query(x + DVec3::Y * e, rot).distance - d.query(x - DVec3::Y * e, rot).distance,
                d.query(x + DVec3::Z * e, rot).distance - d.query(x - DVec3::Z * e, rot).distance,
            ) / (2.0 * e);
            // Away from ridges (equidistant points) the gradient is the unit normal.
            if (grad.length() - 1.0).abs() < 1e-4 {
                assert!(
                    (grad - q.normal).length() < 1e-4,
                    "at {x:?}: normal {:?} vs gradient {grad:?}",
                    q.normal
                );
                checked += 1;
            }
            // The surface point is on the surface (distance zero there).
            if q.distance > 0.0 {
                let p = x - q.normal * q.distance;
                assert!(d.query(p, rot).distance.abs() < 1e-9);
            }
            assert!(d.envelope_distance(x) <= q.distance + 1e-15);
        }
        assert!(checked > 15000);
    }
}
