//! Bead state as structure-of-arrays in f64: positions, velocities, angular velocities,
//! the force and torque accumulators, and the per-bead constants (radius, mass, inertia).

use glam::DVec3;

/// All beads of a world. Index `i` is the bead id everywhere (outputs, guards, lists).
#[derive(Clone, Debug, Default)]
pub struct Beads {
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
