//! Bead state as structure-of-arrays in f64: positions, velocities, angular velocities,
//! the force and torque accumulators, and the per-bead constants (radius, mass, inertia).

use glam::DVec3;

/// All beads of a world, in storage order. A bead's place in the arrays (its slot) may change
/// when a world keeps its beads in spatial order ([`super::World::set_reorder`]); its id, the
/// order in which it was added, never does, and outputs, checkpoints and reports name beads
/// by id.
#[derive(Clone, Debug, Default)]
pub struct Beads {
    /// The id of the bead in each slot.
    pub id: Vec<u32>,
    pub x: Vec<DVec3>,
    pub v: Vec<DVec3>,
    pub w: Vec<DVec3>,
    pub f: Vec<DVec3>,
    pub t: Vec<DVec3>,
    pub radius: Vec<f64>,
    pub mass: Vec<f64>,
    pub inv_mass: Vec<f64>,
    pub inv_inertia: Vec<f64>,
}

impl Beads {
    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Adds a solid sphere of the given diameter and density.
    pub fn push(&mut self, x: DVec3, v: DVec3, w: DVec3, diameter: f64, density: f64) {
        let a = 0.5 * diameter;
        let m = density * 4.0 / 3.0 * std::f64::consts::PI * a * a * a;
        let inertia = 0.4 * m * a * a;
        self.id.push(self.x.len() as u32);
        self.x.push(x);
        self.v.push(v);
        self.w.push(w);
        self.f.push(DVec3::ZERO);
        self.t.push(DVec3::ZERO);
        self.radius.push(a);
        self.mass.push(m);
        self.inv_mass.push(1.0 / m);
        self.inv_inertia.push(1.0 / inertia);
    }

    /// Puts the bead of slot `order[k]` into slot k, for every array but the force and torque
    /// accumulators when `forces` is false (between a step's drift and its forces they hold
    /// nothing that is read again). `scratch` is reused from call to call.
    pub fn permute(&mut self, order: &[u32], forces: bool, scratch: &mut Scratch) {
        permute(&mut self.id, order, &mut scratch.ids);
        for v in [&mut self.x, &mut self.v, &mut self.w] {
            permute(v, order, &mut scratch.vecs);
        }
        if forces {
            for v in [&mut self.f, &mut self.t] {
                permute(v, order, &mut scratch.vecs);
            }
        }
        for v in [
            &mut self.radius,
            &mut self.mass,
            &mut self.inv_mass,
            &mut self.inv_inertia,
        ] {
            permute(v, order, &mut scratch.scalars);
        }
    }

    pub fn max_radius(&self) -> f64 {
        self.radius.iter().copied().fold(0.0, f64::max)
    }

    /// The box enclosing every bead (spheres included); a unit box at the origin when empty.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        if self.is_empty() {
            return (DVec3::ZERO, DVec3::ONE);
        }
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for (x, a) in self.x.iter().zip(&self.radius) {
            lo = lo.min(*x - DVec3::splat(*a));
            hi = hi.max(*x + DVec3::splat(*a));
        }
        (lo, hi)
    }

    pub fn min_radius(&self) -> f64 {
        self.radius.iter().copied().fold(f64::INFINITY, f64::min)
    }

    /// True when every bead has the same radius (the fast path of the pair laws).
    pub fn monodisperse(&self) -> bool {
        self.radius.iter().all(|&a| a == self.radius[0])
    }

    /// Translational kinetic energy, J.
    pub fn kinetic_energy(&self) -> f64 {
        self.v
            .iter()
            .zip(&self.mass)
            .map(|(v, m)| 0.5 * m * v.length_squared())
            .sum()
    }

    /// Rotational kinetic energy, J.
    pub fn rotational_energy(&self) -> f64 {
        self.w
            .iter()
            .zip(&self.inv_inertia)
            .map(|(w, ii)| 0.5 * w.length_squared() / ii)
            .sum()
    }

    /// Total linear momentum, kg m/s.
    pub fn momentum(&self) -> DVec3 {
        self.v.iter().zip(&self.mass).map(|(v, m)| *v * *m).sum()
    }
}

/// Buffers for renumbering the beads, kept so that no renumbering allocates.
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    pub ids: Vec<u32>,
    pub vecs: Vec<DVec3>,
    pub scalars: Vec<f64>,
}

/// `v[k] ← v[order[k]]` for every k (`order` a permutation of the slots).
pub fn permute<T: Copy + Send + Sync>(v: &mut Vec<T>, order: &[u32], scratch: &mut Vec<T>) {
    use rayon::prelude::*;
    if v.is_empty() || order.is_empty() {
        return;
    }
    debug_assert_eq!(v.len(), order.len());
    scratch.resize(v.len(), v[0]);
    let chunk = super::neighbour::CHUNK;
    scratch
        .par_chunks_mut(chunk)
        .enumerate()
        .for_each(|(c, dst)| {
            for (d, &o) in dst.iter_mut().zip(&order[c * chunk..]) {
                *d = v[o as usize];
            }
        });
    std::mem::swap(v, scratch);
}
