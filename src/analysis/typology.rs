//! Collision typology after Beinert et al. (2015), as used by the paper (§3.3): the relative
//! motion of two touching beads split into impact, torsion, shearing and rolling, each with an
//! energy.
//!
//! The decomposition, for beads 1 and 2 with radii a₁, a₂, masses m₁, m₂, centres r apart,
//! unit normal n from 1 to 2, pair mass m* = 2m₁m₂/(m₁+m₂) and pair radius
//! a* = 2a₁a₂/(a₁+a₂) (both equal m and a for equal beads, which makes the energies those of
//! the paper's equations):
//! - impact:   E_i = ½ m* v_n²,          v_n = n·(v₁ − v₂)                       (Eq. 12)
//! - torsion:  E_t = ⅕ m* a*² ω_n²,      ω_n = n·(ω₁ − ω₂)                       (Eq. 13)
//! - shearing: E_s = ½ m* |v_s|²,        v_s = (1 − nnᵀ)(v₁ − v₂) + (a₁′ω₁ + a₂′ω₂) × n,
//!   the slip of the two surfaces at the contact point (a₁′ = a₁ r/(a₁+a₂), a₂′ = a₂ r/(a₁+a₂)
//!   the arms to it); for beads without spin it is the paper's Eq. 14;
//! - rolling:  E_r = ⅕ m* a*² |δ|²,      δ = (1 − nnᵀ)(ω₁ − ω₂),
//!   the beads' relative rotation about a tangential axis: surfaces that move together at the
//!   contact (gears meshing) roll without slip.
//!
//! Each of v_n, ω_n, v_s and δ is unchanged by a rigid motion of the pair (any common
//! translation and any common rotation, about any axis), so a pair moving as one body carries
//! no collision energy. The paper's Eqs. 14–17 split the tangential motion into translational
//! and rotational parts in per-bead frames; a pair turning rigidly about an axis across n
//! then gets 2.8 m a² Ω² of shearing with nothing sliding at the contact, which is why the
//! shearing here is measured by the slip itself. Where the spin alone makes the slip (two
//! beads spinning the same way), E_s = ½ m* |v_s|² is 2.5 times the paper's rotational term
//! ⅕ m a² (ω_s1 − ω_s2)².

use glam::DVec3;

/// The four modes, in the order of every table.
pub const MODES: [&str; 4] = ["impact", "torsion", "shearing", "rolling"];

/// Energies (J) of one contact by mode: [impact, torsion, shearing, rolling].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ModeEnergies {
    pub energy: [f64; 4],
}

impl ModeEnergies {
    pub fn total(&self, mode: usize) -> f64 {
        self.energy[mode]
    }

    pub fn sum(&self) -> f64 {
        self.energy.iter().sum()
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

impl Body {
    /// Bead `i` of `beads`.
    pub fn of(beads: &crate::dem::Beads, i: usize) -> Self {
        Self {
            x: beads.x[i],
            v: beads.v[i],
            w: beads.w[i],
            radius: beads.radius[i],
            mass: beads.mass[i],
        }
    }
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
    let arm = r / (p.radius + q.radius);
    let slip = u + (p.w * (p.radius * arm) + q.w * (q.radius * arm)).cross(n);
    let dw = p.w - q.w;
    let wn = n.dot(dw);
    let roll = dw - wn * n;
    ModeEnergies {
        energy: [
            0.5 * m * vn * vn,
            0.2 * m * a * a * wn * wn,
            0.5 * m * slip.length_squared(),
            0.2 * m * a * a * roll.length_squared(),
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
        for (k, (got, name)) in e.energy.iter().zip(MODES).enumerate() {
            let want = if k == mode { expect } else { 0.0 };
            assert!(
                (got - want).abs() <= 1e-9 * expect,
                "{name}: {got} vs {want}"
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
        // Translational sliding (the paper's Eq. 14), and co-rotation (both spins the same way:
        // the surfaces at the contact move in opposite directions, slipping by 2 a ω).
        let e = pair(DVec3::Y * 0.7, DVec3::ZERO, DVec3::Z * 0.2, DVec3::ZERO);
        only(&e, 2, 0.5 * M * (0.49 + 0.04));
        let w = DVec3::Z * 500.0;
        let e = pair(DVec3::ZERO, w, DVec3::ZERO, w);
        let arm = 1.99 / 2.0;
        only(&e, 2, 0.5 * M * (2.0 * arm * A * 500.0f64).powi(2));
    }

    #[test]
    fn counter_rotation_is_rolling() {
        let e = pair(
            DVec3::ZERO,
            DVec3::Z * 500.0,
            DVec3::ZERO,
            -DVec3::Z * 500.0,
        );
        only(&e, 3, 0.2 * M * A * A * 1000.0f64.powi(2));
    }

    /// Sliding that a spin cancels at the contact point is no shearing: bead 1 moves along y
    /// while spinning so that its contact point stands still against bead 2.
    #[test]
    fn slip_cancelled_by_spin_is_not_shearing() {
        // Bead 1's contact point sits at arm · x; spinning at 100 z it moves at 100 arm y
        // relative to the bead's centre, which moves at −100 arm y.
        let arm = 1.99 / 2.0 * A;
        let e = pair(
            DVec3::Y * (-100.0 * arm),
            DVec3::Z * 100.0,
            DVec3::ZERO,
            DVec3::ZERO,
        );
        assert!(e.total(2) < 1e-12 * e.sum(), "{e:?}");
        // what is left is the relative rotation about z: rolling.
        only(&e, 3, 0.2 * M * A * A * 100.0f64.powi(2));
    }

    /// A rigid motion of the pair is not relative motion: a common translation, and a common
    /// rotation about any axis through any point (the beads then translate relative to each
    /// other, tangentially when the axis crosses n), carry no energy in any mode.
    #[test]
    fn rigid_motions_carry_no_energy() {
        let v = DVec3::new(3.0, -1.0, 2.0);
        let e = pair(v, DVec3::ZERO, v, DVec3::ZERO);
        assert_eq!(e.sum(), 0.0);
        let x2 = DVec3::new(1.99 * A, 0.0, 0.0);
        let centre = DVec3::new(0.3 * A, -2.0 * A, 0.7 * A);
        for omega in [
            DVec3::X * 40.0,
            DVec3::Y * 40.0,
            DVec3::Z * -70.0,
            DVec3::new(20.0, -35.0, 50.0),
        ] {
            let (v1, v2) = (
                v + omega.cross(DVec3::ZERO - centre),
                v + omega.cross(x2 - centre),
            );
            let e = pair(v1, omega, v2, omega);
            // the scale a relative motion of the same speeds would have
            let scale = 0.5 * M * (omega.length() * A).powi(2);
            assert!(e.sum() <= 1e-12 * scale, "{omega}: {e:?}");
        }
    }
}
