//! Gaussian coarse graining (physics.md §5): ρ(r) = Σ m W(r − xᵢ), p(r) = Σ m vᵢ W(r − xᵢ),
//! V = p/ρ, with W a Gaussian of width w cut off at c = 3w and normalised to integrate to one
//! over the cut-off sphere (the paper's Eq. 19 prints W = 1/V_w beyond c; it is 0 there).
//! The rotational field is Ω = Σ m ωᵢ W / ρ. Fields are evaluated on a grid in a plane and
//! averaged across a slab of the given thickness (sample planes at most w/2 apart) and over
//! snapshots; the velocity of the average is the ratio of the averaged densities.

use crate::dem::Beads;
use glam::DVec3;
use rayon::prelude::*;

/// The cut-off of the kernel, in widths.
pub const CUTOFF: f64 = 3.0;

/// ∫ exp(−r²/2w²) d³r over the sphere r < 3w, by Simpson's rule on the radial integral
/// (exact to rounding at 4096 intervals).
pub fn kernel_volume(w: f64) -> f64 {
    let c = CUTOFF * w;
    let n = 4096;
    let h = c / n as f64;
    let f = |r: f64| 4.0 * std::f64::consts::PI * r * r * (-r * r / (2.0 * w * w)).exp();
    let mut s = f(0.0) + f(c);
    for k in 1..n {
        s += if k % 2 == 1 { 4.0 } else { 2.0 } * f(k as f64 * h);
    }
    s * h / 3.0
}

/// Where the fields are evaluated: a grid in the plane normal to `axis` at `at`, averaged over
/// `thickness` along the axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Slab {
    /// 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    pub at: f64,
    pub thickness: f64,
    pub width: f64,
    /// Grid spacing in the plane.
    pub cell: f64,
    /// In-plane extent [lo, hi] of the two in-plane axes (in axis order).
    pub lo: [f64; 2],
    pub hi: [f64; 2],
}

impl Slab {
    /// The two in-plane axes, in order (x-plane: y, z).
    pub fn plane_axes(&self) -> [usize; 2] {
        match self.axis {
            0 => [1, 2],
            1 => [0, 2],
            _ => [0, 1],
        }
    }

    pub fn dims(&self) -> [usize; 2] {
        std::array::from_fn(|k| {
            (((self.hi[k] - self.lo[k]) / self.cell).round() as usize).max(1) + 1
        })
    }

    /// Grid coordinate `i` along in-plane axis `k`.
    pub fn coord(&self, k: usize, i: usize) -> f64 {
        self.lo[k] + i as f64 * self.cell
    }

    /// Normal positions of the sample planes across the slab.
    pub fn layers(&self) -> Vec<f64> {
        let n = ((self.thickness / (0.5 * self.width)).ceil() as usize).max(1);
        if self.thickness == 0.0 {
            return vec![self.at];
        }
        (0..n)
            .map(|k| self.at - 0.5 * self.thickness + (k as f64 + 0.5) * self.thickness / n as f64)
            .collect()
    }
}

/// Per grid node: mass density, momentum density and the mass-weighted spin density.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Field {
    pub rho: Vec<f64>,
    #[serde(with = "vectors")]
    pub p: Vec<DVec3>,
    #[serde(with = "vectors")]
    pub l: Vec<DVec3>,
}

/// Vectors as `[x, y, z]` triples (saved with an interrupted run's analysis).
mod vectors {
    use glam::DVec3;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[DVec3], s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .map(|x| x.to_array())
            .collect::<Vec<_>>()
            .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<DVec3>, D::Error> {
        Ok(Vec::<[f64; 3]>::deserialize(d)?
            .into_iter()
            .map(DVec3::from_array)
            .collect())
    }
}

impl Field {
    pub fn zeros(n: usize) -> Self {
        Self {
            rho: vec![0.0; n],
            p: vec![DVec3::ZERO; n],
            l: vec![DVec3::ZERO; n],
        }
    }

    fn add(&mut self, o: &Field) {
        for k in 0..self.rho.len() {
            self.rho[k] += o.rho[k];
            self.p[k] += o.p[k];
            self.l[k] += o.l[k];
        }
    }

    /// Velocity V = p/ρ at node k (zero where no mass).
    pub fn velocity(&self, k: usize) -> DVec3 {
        if self.rho[k] > 0.0 {
            self.p[k] / self.rho[k]
        } else {
            DVec3::ZERO
        }
    }

    pub fn spin(&self, k: usize) -> DVec3 {
        if self.rho[k] > 0.0 {
            self.l[k] / self.rho[k]
        } else {
            DVec3::ZERO
        }
    }
}

/// The slab-averaged fields of one snapshot.
pub fn snapshot(slab: &Slab, beads: &Beads) -> Field {
    let [nu, nv] = slab.dims();
    let [au, av] = slab.plane_axes();
    let w = slab.width;
    let c = CUTOFF * w;
    let norm = 1.0 / kernel_volume(w);
    let layers = slab.layers();
    let nl = layers.len() as f64;
    let reach = 0.5 * slab.thickness + c;
    let chunks: Vec<usize> = (0..beads.len()).step_by(1024).collect();
    chunks
        .par_iter()
        .fold(
            || Field::zeros(nu * nv),
            |mut acc, &start| {
                for i in start..(start + 1024).min(beads.len()) {
                    let x = beads.x[i].to_array();
                    if (x[slab.axis] - slab.at).abs() > reach {
                        continue;
                    }
                    let (m, v, om) = (beads.mass[i], beads.v[i], beads.w[i]);
                    let span = |k: usize, ax: usize, n: usize| {
                        let lo = ((x[ax] - c - slab.lo[k]) / slab.cell).ceil().max(0.0) as usize;
                        let hi = ((x[ax] + c - slab.lo[k]) / slab.cell).floor();
                        let hi = if hi < 0.0 {
                            None
                        } else {
                            Some((hi as usize).min(n - 1))
                        };
                        hi.filter(|&h| h >= lo).map(|h| (lo, h))
                    };
                    let (Some((u0, u1)), Some((v0, v1))) = (span(0, au, nu), span(1, av, nv))
                    else {
                        continue;
                    };
                    for &s in &layers {
                        let dn = s - x[slab.axis];
                        if dn.abs() >= c {
                            continue;
                        }
                        for iu in u0..=u1 {
                            let du = slab.coord(0, iu) - x[au];
                            let r2uv = dn * dn + du * du;
                            if r2uv >= c * c {
                                continue;
                            }
                            for iv in v0..=v1 {
                                let dv = slab.coord(1, iv) - x[av];
                                let r2 = r2uv + dv * dv;
                                if r2 < c * c {
                                    let wk = m * norm * (-r2 / (2.0 * w * w)).exp() / nl;
                                    let k = iu * nv + iv;
                                    acc.rho[k] += wk;
                                    acc.p[k] += wk * v;
                                    acc.l[k] += wk * om;
                                }
                            }
                        }
                    }
                }
                acc
            },
        )
        .reduce(
            || Field::zeros(nu * nv),
            |mut a, b| {
                a.add(&b);
                a
            },
        )
}

/// Solid fraction below which a grid node counts as empty in the maps.
pub const EMPTY_FRACTION: f64 = 0.05;

/// The speed (m/s) or, with `spin`, the rotational speed (rad/s) of a field as an image:
/// row-major, rows top to bottom with the second in-plane axis pointing up, columns along the
/// first; None where the solid fraction (ρ over the bead density) is under 5%. Returns the
/// pixels and [width, height].
pub fn image(slab: &Slab, f: &Field, density: f64, spin: bool) -> (Vec<Option<f64>>, [usize; 2]) {
    let [nu, nv] = slab.dims();
    let mut px = vec![None; nu * nv];
    for iu in 0..nu {
        for iv in 0..nv {
            let k = iu * nv + iv;
            if f.rho[k] / density >= EMPTY_FRACTION {
                let value = if spin { f.spin(k) } else { f.velocity(k) };
                px[(nv - 1 - iv) * nu + iu] = Some(value.length());
            }
        }
    }
    (px, [nu, nv])
}

/// The mean of snapshots.
pub fn mean(fields: &[&Field]) -> Option<Field> {
    let first = fields.first()?;
    let mut acc = Field::zeros(first.rho.len());
    for f in fields {
        acc.add(f);
    }
    let k = 1.0 / fields.len() as f64;
    for i in 0..acc.rho.len() {
        acc.rho[i] *= k;
        acc.p[i] *= k;
        acc.l[i] *= k;
    }
    Some(acc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    #[test]
    fn kernel_volume_matches_the_closed_form() {
        // (2π w²)^{3/2} [erf(3/√2) − √(2/π)·3·e^{−9/2}], erf(3/√2) = 0.9973002039367398.
        let w = 1.3e-3;
        let closed = (2.0 * std::f64::consts::PI * w * w).powf(1.5)
            * (0.997_300_203_936_739_8
                - (2.0 / std::f64::consts::PI).sqrt() * 3.0 * (-4.5f64).exp());
        assert!((kernel_volume(w) / closed - 1.0).abs() < 1e-10);
    }

    /// Random sequential addition of non-overlapping beads in a box at a known solid
    /// fraction; uniform velocity and spin.
    fn packing(phi: f64, side: f64, a: f64, v: DVec3, w: DVec3) -> Beads {
        let vol = 4.0 / 3.0 * std::f64::consts::PI * a * a * a;
        let n = (phi * side.powi(3) / vol).round() as usize;
        let mut rng = SplitMix64::new(7);
        let mut beads = Beads::default();
        let cell = 2.0 * a;
        let nc = (side / cell).ceil() as usize;
        let mut grid: Vec<Vec<DVec3>> = vec![Vec::new(); nc * nc * nc];
        let idx = |p: DVec3| {
            let c = |q: f64| ((q / cell) as usize).min(nc - 1);
            (c(p.x) * nc + c(p.y)) * nc + c(p.z)
        };
        while beads.len() < n {
            // Periodic placement: centres anywhere, overlaps checked across the faces too,
            // so the density is uniform up to the faces.
            let p = DVec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * side;
            let (cx, cy, cz) = (
                ((p.x / cell) as usize).min(nc - 1),
                ((p.y / cell) as usize).min(nc - 1),
                ((p.z / cell) as usize).min(nc - 1),
            );
            let mut free = true;
            'scan: for dx in [nc - 1, 0, 1] {
                for dy in [nc - 1, 0, 1] {
                    for dz in [nc - 1, 0, 1] {
                        let k = (((cx + dx) % nc) * nc + (cy + dy) % nc) * nc + (cz + dz) % nc;
                        for q in &grid[k] {
                            let mut d = *q - p;
                            d -= (d / side).round() * side;
                            if d.length_squared() < 4.0 * a * a {
                                free = false;
                                break 'scan;
                            }
                        }
                    }
                }
            }
            if free {
                grid[idx(p)].push(p);
                beads.push(p, v, w, 2.0 * a, 6000.0);
            }
        }
        beads
    }

    /// The mean coarse-grained density of a uniform packing, away from the faces (where the
    /// kernel would reach outside), is the solid fraction times the bead density within 2%;
    /// a uniform velocity and spin come back exactly.
    #[test]
    fn uniform_packing_gives_its_density_and_velocity() {
        let (phi, side, a) = (0.3, 0.03, 0.5e-3);
        let v = DVec3::new(0.3, -1.2, 0.05);
        let om = DVec3::new(10.0, 0.0, -40.0);
        let beads = packing(phi, side, a, v, om);
        let width = 1.0e-3;
        let margin = CUTOFF * width + 1e-3;
        let slab = Slab {
            axis: 0,
            at: 0.5 * side,
            thickness: 0.01,
            width,
            cell: 0.5e-3,
            lo: [margin; 2],
            hi: [side - margin; 2],
        };
        let f = snapshot(&slab, &beads);
        let mean_rho = f.rho.iter().sum::<f64>() / f.rho.len() as f64;
        assert!(
            (mean_rho / (phi * 6000.0) - 1.0).abs() < 0.02,
            "solid fraction {} vs {phi}",
            mean_rho / 6000.0
        );
        for k in 0..f.rho.len() {
            assert!(f.rho[k] > 0.0);
            assert!((f.velocity(k) - v).length() < 1e-12 * v.length());
            assert!((f.spin(k) - om).length() < 1e-12 * om.length());
        }
    }

    #[test]
    fn layers_cover_the_slab() {
        let mut s = Slab {
            axis: 0,
            at: 0.1,
            thickness: 0.0115,
            width: 1.8e-3,
            cell: 0.9e-3,
            lo: [-0.042; 2],
            hi: [0.042; 2],
        };
        let l = s.layers();
        assert_eq!(l.len(), 13);
        assert!((l[0] - (0.1 - 0.0115 / 2.0)).abs() < 0.0115 / 13.0);
        assert_eq!(s.dims(), [94, 94]);
        s.thickness = 0.0;
        assert_eq!(s.layers(), vec![0.1]);
    }
}
