//! Pairwise hydrodynamic lubrication between near-touching beads (physics.md §2): the leading
//! near-contact resistance functions of Jeffrey & Onishi (1984) as collected by Kim & Karrila
//! (1991), for unequal beads (λ = a_j/a_i) and for a bead facing a wall (λ → ∞, ξ = h/a).
//!
//! Coefficients follow the literature, not the printed paper: Cabiscol et al. (2021) Eq. 7
//! prints the Y11A numerator as (1 + 7β + β²), which is X11A's; Jeffrey & Onishi have
//! (2 + β + 2β²) (1/6 for equal beads). Their Y12C has β where the literature has β². And η
//! multiplies every term, not only the first bracket of their Eq. 5.

use glam::DVec3;
use std::f64::consts::PI;

/// Lubrication parameters as declared by the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LubricationModel {
    /// Dynamic viscosity η, Pa s.
    pub viscosity: f64,
    /// Inner cut-off: the gap is held at h_in = inner · (a_i + a_j) below it.
    pub inner_cutoff: f64,
    /// Outer cut-off: no force for h ≥ h_out = outer · (a_i + a_j).
    pub outer_cutoff: f64,
    /// Lubricate bead–wall gaps too (bead diameter 2a in place of a_i + a_j).
    pub walls: bool,
}

/// The λ-dependent factors of the resistance functions of one pair (all but the gap
/// dependence), so that each function is `factor · 1/ξ` or `factor · ln(1/ξ)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairFactors {
    /// 6πa · 2λ²/(1+λ)³ (multiplies 1/ξ in X11A)
    pub xa_sing: f64,
    /// 6πa · λ(1+7λ+λ²)/(5(1+λ)³) (multiplies L in X11A)
    pub xa_log: f64,
    /// 6πa · 4λ(2+λ+2λ²)/(15(1+λ)³)
    pub ya: f64,
    /// 4πa² f(λ), f(λ) = −λ(4+λ)/(5(1+λ)²)
    pub yb11: f64,
    /// 4πb² f(1/λ)
    pub yb21: f64,
    /// 8πa³ · 2λ/(5(1+λ))
    pub yc11: f64,
    /// π(a+b)³ · 4λ²/(5(1+λ)⁴)
    pub yc12: f64,
    /// 8πb³ · 2λ⁻¹/(5(1+λ⁻¹))
    pub yc22: f64,
}

impl PairFactors {
    /// Factors for bead 1 of radius `a` and bead 2 of radius `b`.
    pub fn new(a: f64, b: f64) -> Self {
        let l = b / a;
        let f = |l: f64| -l * (4.0 + l) / (5.0 * (1.0 + l) * (1.0 + l));
        let c3 = (1.0 + l).powi(3);
        let li = 1.0 / l;
        Self {
            xa_sing: 6.0 * PI * a * 2.0 * l * l / c3,
            xa_log: 6.0 * PI * a * l * (1.0 + 7.0 * l + l * l) / (5.0 * c3),
            ya: 6.0 * PI * a * 4.0 * l * (2.0 + l + 2.0 * l * l) / (15.0 * c3),
            yb11: 4.0 * PI * a * a * f(l),
            yb21: 4.0 * PI * b * b * f(li),
            yc11: 8.0 * PI * a * a * a * 2.0 * l / (5.0 * (1.0 + l)),
            yc12: PI * (a + b).powi(3) * 4.0 * l * l / (5.0 * (1.0 + l).powi(4)),
            yc22: 8.0 * PI * b * b * b * 2.0 * li / (5.0 * (1.0 + li)),
        }
    }

    /// X11A (dimensional, without η) at dimensionless gap ξ = 2h/(a+b).
    pub fn xa(&self, xi: f64) -> f64 {
        self.xa_sing / xi + self.xa_log * (1.0 / xi).ln()
    }
}

/// Forces and torques of one lubricated pair (on bead i = 1 and j = 2) and the power it
/// dissipates (W, ≥ 0 up to rounding for any motion).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LubOut {
    pub force_i: DVec3,
    pub torque_i: DVec3,
    pub torque_j: DVec3,
    pub power: f64,
}

/// Lubrication between bead i (radius a) and bead j (radius b) with the factors of that pair,
/// at gap `h` (already known to be below the outer cut-off), normal `n` from j to i.
/// The force on j is −`force_i`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn pair(
    p: &PairFactors,
    eta: f64,
    h: f64,
    h_in: f64,
    a: f64,
    b: f64,
    n: DVec3,
    vi: DVec3,
    vj: DVec3,
    wi: DVec3,
    wj: DVec3,
) -> LubOut {
    let xi = 2.0 * h.max(h_in) / (a + b);
    let log = (1.0 / xi).ln();
    let xa = p.xa_sing / xi + p.xa_log * log;
    let ya = p.ya * log;
    let yb11 = p.yb11 * log;
    let yb21 = p.yb21 * log;
    let u = vi - vj;
    let un = u.dot(n);
    let ut = u - n * un;
    let wi_t = wi - n * wi.dot(n);
    let wj_t = wj - n * wj.dot(n);
    let nxu = n.cross(u);
    let force_i = -eta * (n * (xa * un) + ut * ya - n.cross(wi) * yb11 - n.cross(wj) * yb21);
    let torque_i = -eta * (nxu * yb11 + wi_t * (p.yc11 * log) + wj_t * (p.yc12 * log));
    let torque_j = -eta * (nxu * yb21 + wi_t * (p.yc12 * log) + wj_t * (p.yc22 * log));
    let power = -(force_i.dot(u) + torque_i.dot(wi) + torque_j.dot(wj));
    LubOut {
        force_i,
        torque_i,
        torque_j,
        power,
    }
}

/// Lubrication between a bead of radius `a` and a wall at gap `h` (ξ = h/a), with `n` the
/// wall normal pointing at the bead and `vw` the wall velocity at the gap.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn wall(
    eta: f64,
    h: f64,
    h_in: f64,
    a: f64,
    n: DVec3,
    v: DVec3,
    vw: DVec3,
    w: DVec3,
) -> LubOut {
    let r = a / h.max(h_in);
    let log = r.ln();
    let xa = 6.0 * PI * a * (r + 0.2 * log);
    let ya = 6.0 * PI * a * (8.0 / 15.0) * log;
    let yb = -4.0 * PI * a * a * 0.2 * log;
    let yc = 8.0 * PI * a * a * a * 0.4 * log;
    let u = v - vw;
    let un = u.dot(n);
    let ut = u - n * un;
    let w_t = w - n * w.dot(n);
    let force_i = -eta * (n * (xa * un) + ut * ya - n.cross(w) * yb);
    let torque_i = -eta * (n.cross(u) * yb + w_t * yc);
    let power = -(force_i.dot(u) + torque_i.dot(w));
    LubOut {
        force_i,
        torque_i,
        torque_j: DVec3::ZERO,
        power,
    }
}

/// Damping coefficient of the squeeze mode at the inner cut-off, c = η X11A(h_in) (kg/s):
/// explicit integration of one such damper is stable for Δt < 2 m*/c.
pub fn squeeze_damping_at_inner(model: &LubricationModel, a: f64, b: f64) -> f64 {
    model.viscosity * PairFactors::new(a, b).xa(2.0 * model.inner_cutoff)
}

/// The same for a bead facing a wall: η 6πa (a/h_in + ln(a/h_in)/5), h_in = inner · 2a.
pub fn wall_squeeze_damping_at_inner(model: &LubricationModel, a: f64) -> f64 {
    let r = 1.0 / (2.0 * model.inner_cutoff);
    model.viscosity * 6.0 * PI * a * (r + 0.2 * r.ln())
}
