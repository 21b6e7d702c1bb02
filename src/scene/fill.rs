//! The beads of a scene: its explicit list, or a fill of its region on a jittered lattice of
//! the sites where a bead fits inside every wall.

use super::*;

impl Scene {
    /// The beads: the explicit list, or a fill of the region on a jittered lattice.
    pub(super) fn beads(&self, ck: &mut Check) -> Beads {
        let spec = &self.beads;
        let rho = self.material.density;
        let mut beads = Beads::default();
        if let Some(list) = &spec.list {
            for b in list {
                beads.push(
                    DVec3::from_array(b.position),
                    DVec3::from_array(b.velocity),
                    DVec3::from_array(b.angular_velocity),
                    b.diameter,
                    rho,
                );
            }
            return beads;
        }
        let walls = self.walls();
        let Some(region) = self.fill_region() else {
            ck.fail(
                "beads.region",
                "a fill in this geometry needs region = { min = [..], max = [..] }",
            );
            return beads;
        };
        let (dmin, dmax) = match (spec.diameter, spec.diameter_range) {
            (Some(d), _) => (d, d),
            (None, Some([a, b])) => (a, b),
            _ => return beads,
        };
        let count = match (spec.count, spec.solid_fraction) {
            (Some(c), _) => c,
            (None, Some(phi)) => {
                let dm = 0.5 * (dmin + dmax);
                let vb = std::f64::consts::PI / 6.0 * dm * dm * dm;
                (phi * free_volume(&walls, region) / vb).round() as usize
            }
            _ => return beads,
        };
        // A cubic lattice for boxes (a loose pour), a face-centred one for mills and drums
        // (dense enough for 43% of the free volume); spacing: the largest diameter plus room
        // for the jitter.
        let fcc = matches!(self.geometry.kind, GeometryKind::Ls1 | GeometryKind::Drum);
        let s = dmax * if fcc { 1.01 } else { 1.05 };
        let ext = region.1 - region.0;
        let lattice = ext.x * ext.y * ext.z / (s * s * s) * if fcc { 1.42 } else { 1.0 };
        if count as f64 > MAX_BEADS || lattice.is_nan() || lattice > 4.0 * MAX_BEADS {
            let key = if spec.count.is_some() {
                "beads.count"
            } else {
                "beads.solid_fraction"
            };
            ck.fail(
                key,
                format!(
                    "the fill asks for {count} beads in a region of room for about {lattice:.3e}: beyond \
                     beadmill's limit of {MAX_BEADS:.0e} beads per scene (check the sizes and units)"
                ),
            );
            return beads;
        }
        let sites = lattice_sites(region, s, fcc, 0.5 * dmax, &walls);
        if count > sites.len() {
            let key = if spec.count.is_some() {
                "beads.count"
            } else {
                "beads.solid_fraction"
            };
            let ext = region.1 - region.0;
            ck.fail(
                key,
                format!(
                    "{count} beads cannot fit: the fill region {:.4} × {:.4} × {:.4} m holds at most {} \
                     beads of {dmax} m on a lattice of spacing {s:.4e} m",
                    ext.x,
                    ext.y,
                    ext.z,
                    sites.len()
                ),
            );
            return beads;
        }
        let mut rng = SplitMix64::new(self.run.seed);
        let v0 = DVec3::from_array(spec.velocity);
        // Jitter that keeps every pair apart: per axis (s − d)/2 on a cubic lattice, and
        // (s − d)/(2√3) on a face-centred one, whose neighbours lie along face diagonals.
        let jit_factor = if fcc { 0.5 / 3f64.sqrt() } else { 0.5 };
        for &(c, clearance) in &sites[..count] {
            let d = rng.range(dmin, dmax);
            let jit = (jit_factor * (s - d)).min(clearance / 3f64.sqrt());
            let j = DVec3::new(
                rng.range(-jit, jit),
                rng.range(-jit, jit),
                rng.range(-jit, jit),
            );
            beads.push(c + j, v0, DVec3::ZERO, d, rho);
        }
        beads
    }

    /// The region a fill occupies: `beads.region`, else the geometry's bounding box.
    pub fn fill_region(&self) -> Option<(DVec3, DVec3)> {
        let g = &self.geometry;
        if let Some(r) = &self.beads.region {
            return Some((DVec3::from_array(r.min), DVec3::from_array(r.max)));
        }
        match g.kind {
            GeometryKind::Box => Some((DVec3::from_array(g.min?), DVec3::from_array(g.max?))),
            GeometryKind::Ls1 => {
                let s = g.scale.unwrap_or(1.0);
                let r = walls::ls1_dims::CHAMBER_RADIUS * s;
                Some((
                    DVec3::new(0.0, -r, -r),
                    DVec3::new(walls::ls1_dims::LENGTH * s, r, r),
                ))
            }
            GeometryKind::Drum => {
                let r = g.radius?;
                Some((DVec3::new(0.0, -r, -r), DVec3::new(g.length?, r, r)))
            }
            GeometryKind::None => None,
        }
    }
}

/// Lattice sites in `region` where a bead of radius `a` fits inside every wall, lowest first
/// (by z, then y, then x), each with its clearance (distance to the nearest wall minus `a`).
pub(super) fn lattice_sites(
    region: (DVec3, DVec3),
    s: f64,
    fcc: bool,
    a: f64,
    walls: &[Wall],
) -> Vec<(DVec3, f64)> {
    let (lo, hi) = region;
    // A face-centred cubic cell of side s√2 holds 4 sites at nearest distance s.
    let (cell, basis): (f64, &[DVec3]) = if fcc {
        (
            s * 2f64.sqrt(),
            &[
                DVec3::ZERO,
                DVec3::new(0.5, 0.5, 0.0),
                DVec3::new(0.5, 0.0, 0.5),
                DVec3::new(0.0, 0.5, 0.5),
            ],
        )
    } else {
        (s, &[DVec3::ZERO])
    };
    let dims = ((hi - lo) / cell).ceil();
    let start = lo + DVec3::splat(a);
    let mut sites = Vec::new();
    for iz in 0..dims.z as i64 {
        for iy in 0..dims.y as i64 {
            for ix in 0..dims.x as i64 {
                for b in basis {
                    let p = start + (DVec3::new(ix as f64, iy as f64, iz as f64) + *b) * cell;
                    if p.cmpgt(hi - DVec3::splat(a)).any() {
                        continue;
                    }
                    let clearance = walls
                        .iter()
                        .map(|w| w.query(p, dem::Rotation::default()).distance - a)
                        .fold(f64::INFINITY, f64::min);
                    if clearance >= 0.0 {
                        sites.push((
                            p,
                            clearance
                                .min((p - lo).min_element() - a)
                                .min((hi - p).min_element() - a),
                        ));
                    }
                }
            }
        }
    }
    sites.sort_by(|p, q| {
        (p.0.z, p.0.y, p.0.x)
            .partial_cmp(&(q.0.z, q.0.y, q.0.x))
            .unwrap()
    });
    sites
}

/// Volume of `region` inside every wall, by Monte Carlo with a fixed seed (0.1% noise).
pub fn free_volume(walls: &[Wall], region: (DVec3, DVec3)) -> f64 {
    let (lo, hi) = region;
    let ext = hi - lo;
    let n = 400_000;
    let mut rng = SplitMix64::new(12345);
    let inside = (0..n)
        .filter(|_| {
            let p = lo + DVec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * ext;
            walls
                .iter()
                .all(|w| w.query(p, dem::Rotation::default()).distance > 0.0)
        })
        .count();
    ext.x * ext.y * ext.z * inside as f64 / n as f64
}
