//! Collision typology after Beinert et al. (2015), as used by the paper (§3.3): the relative
//! motion of two touching beads split into impact, torsion, shearing and rolling, each with an
//! energy.
//!
//! The decomposition, for beads 1 and 2 with radii a₁, a₂, masses m₁, m₂, unit normal n from
//! 1 to 2, pair mass m* = 2m₁m₂/(m₁+m₂) and pair radius a* = 2a₁a₂/(a₁+a₂) (both equal m and a
//! for equal beads, which makes the energies those of the paper's equations):
//! - impact:   E_i = ½ m* v_n²,                 v_n = n·(v₁ − v₂)
//! - torsion:  E_t = ⅕ m* a*² ω_n²,             ω_n = n·(ω₁ − ω₂)
//! - shearing: E_s,t = ½ m* |u|²,               u = (1 − nnᵀ)(v₁ − v₂)
//!   and       E_s,r = ⅕ m* |s₁ − s₂|²,
//! - rolling:  E_r,r = ⅕ m* |s₁ + s₂|²,
//!
//! where s_k = a_k ω_k × n_k is the surface velocity that bead k's spin gives its contact point,
//! each with its own outward normal (n₁ = n, n₂ = −n), as in Beinert's per-bead contact frames.
//! Surface velocities that oppose each other (s₁ − s₂, the spin part of the slip) shear the
//! contact; those that move together (s₁ + s₂, gears meshing) roll it. Translation is measured
//! in the pair's centre-of-mass frame, where the two beads' tangential velocities are always
//! opposite: translation therefore only shears, and the translational rolling term of the
//! paper's Eq. (16) is zero in this frame (a term with v_r1 + v_r2 would depend on the frame
//! of the observer).

use glam::DVec3;

/// The four modes, in the order of every table.
pub const MODES: [&str; 4] = ["impact", "torsion", "shearing", "rolling"];

/// Energies (J) of one contact, by mode and by translational / rotational part.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ModeEnergies {
    /// [impact, torsion, shearing, rolling], translational part.
    pub translational: [f64; 4],
    /// The same, rotational part.
    pub rotational: [f64; 4],
}

impl ModeEnergies {
    pub fn total(&self, mode: usize) -> f64 {
        self.translational[mode] + self.rotational[mode]
    }

    pub fn sum(&self) -> f64 {
        (0..4).map(|m| self.total(m)).sum()
    }

    /// The mode carrying the most energy (impact on a tie at zero).
    pub fn dominant(&self) -> usize {
        (0..4).fold(0, |best, m| {
            if self.total(m) > self.total(best) {
                m
            } else {
                best
            }
        })
    }
}

/// One bead of a contact: position, velocity, angular velocity, radius, mass.
#[derive(Clone, Copy, Debug)]
pub struct Body {
    pub x: DVec3,
    pub v: DVec3,
    pub w: DVec3,
    pub radius: f64,
    pub mass: f64,
}

/// The mode energies of the contact between `p` and `q` (see the module text).
pub fn decompose(p: &Body, q: &Body) -> ModeEnergies {
    let d = q.x - p.x;
    let r = d.length();
    if r == 0.0 {
        return ModeEnergies::default();
    }
    let n = d / r;
    let m = 2.0 * p.mass * q.mass / (p.mass + q.mass);
    let a = 2.0 * p.radius * q.radius / (p.radius + q.radius);
    let dv = p.v - q.v;
    let vn = n.dot(dv);
    let u = dv - vn * n;
    let wn = n.dot(p.w - q.w);
    let s1 = p.radius * p.w.cross(n);
    let s2 = q.radius * q.w.cross(-n);
    ModeEnergies {
        translational: [0.5 * m * vn * vn, 0.0, 0.5 * m * u.length_squared(), 0.0],
        rotational: [
            0.0,
            0.2 * m * a * a * wn * wn,
            0.2 * m * (s1 - s2).length_squared(),
            0.2 * m * (s1 + s2).length_squared(),
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: f64 = 0.9e-3;
    const M: f64 = 1.8e-5;

    fn pair(v1: DVec3, w1: DVec3, v2: DVec3, w2: DVec3) -> ModeEnergies {
        let b = |x, v, w| Body {
            x,
            v,
            w,
            radius: A,
            mass: M,
        };
        decompose(
            &b(DVec3::ZERO, v1, w1),
            &b(DVec3::new(1.99 * A, 0.0, 0.0), v2, w2),
        )
    }

    fn only(e: &ModeEnergies, mode: usize, expect: f64) {
        for k in 0..4 {
            let want = if k == mode { expect } else { 0.0 };
            assert!(
                (e.total(k) - want).abs() <= 1e-9 * expect,
                "{}: {} vs {want}",
                MODES[k],
                e.total(k)
            );
        }
    }

    #[test]
    fn head_on_is_all_impact() {
        let e = pair(DVec3::X * 2.0, DVec3::ZERO, -DVec3::X, DVec3::ZERO);
        only(&e, 0, 0.5 * M * 9.0);
    }

    #[test]
    fn spin_about_the_normal_is_torsion() {
        let e = pair(
            DVec3::ZERO,
            DVec3::X * 300.0,
            DVec3::ZERO,
            -DVec3::X * 100.0,
        );
        only(&e, 1, 0.2 * M * A * A * 400.0 * 400.0);
    }

    #[test]
    fn sliding_is_shearing() {
        // Translational sliding, and co-rotation (both spins the same way: the surfaces at
        // the contact move in opposite directions).
        let e = pair(DVec3::Y * 0.7, DVec3::ZERO, DVec3::Z * 0.2, DVec3::ZERO);
        only(&e, 2, 0.5 * M * (0.49 + 0.04));
        let w = DVec3::Z * 500.0;
        let e = pair(DVec3::ZERO, w, DVec3::ZERO, w);
        only(&e, 2, 0.2 * M * (2.0 * A * 500.0f64).powi(2));
        assert_eq!(e.translational[2], 0.0);
    }

    #[test]
    fn counter_rotation_is_rolling() {
        let e = pair(
            DVec3::ZERO,
            DVec3::Z * 500.0,
            DVec3::ZERO,
            -DVec3::Z * 500.0,
        );
        only(&e, 3, 0.2 * M * (2.0 * A * 500.0f64).powi(2));
    }

    /// A rigid motion of the pair (common translation, common rotation about the pair's
    /// axis) is not relative motion: nothing to any mode.
    #[test]
    fn common_translation_carries_no_energy() {
        let v = DVec3::new(3.0, -1.0, 2.0);
        let e = pair(v, DVec3::ZERO, v, DVec3::ZERO);
        assert_eq!(e.sum(), 0.0);
        let w = DVec3::X * 40.0;
        let e = pair(v, w, v, w);
        assert!(e.sum() < 1e-30);
    }
}
