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
    /// Keep the logarithmic terms: the ln(1/ξ) correction of the squeeze and every
    /// tangential and rotational resistance (all of them are logarithmic). Without them only
    /// the leading squeeze term 1/ξ is left (an accuracy knob, `tradeoff --knob log_terms`).
    pub log_terms: bool,
}

/// The inner cut-off a scene gets by default, as a fraction of a_i + a_j (physics.md §2).
pub const DEFAULT_INNER_CUTOFF: f64 = 0.001;
/// The outer cut-off a scene gets by default, as a fraction of a_i + a_j.
pub const DEFAULT_OUTER_CUTOFF: f64 = 0.05;
/// The outer cut-off stays below this fraction of a_i + a_j, where the near-contact forms lose
/// meaning (the scene refuses more, the viewer holds its control below it).
pub const OUTER_CUTOFF_BELOW: f64 = 0.5;

impl LubricationModel {
    /// Whether an outer cut-off is one the films can take: above the inner one and below
    /// [`OUTER_CUTOFF_BELOW`].
    pub fn outer_cutoff_fits(&self, outer: f64) -> bool {
        outer > self.inner_cutoff && outer < OUTER_CUTOFF_BELOW
    }

    /// The nearest outer cut-off to `outer` that fits, with a margin on each side: at least
    /// twice the inner one, at most 0.9 of [`OUTER_CUTOFF_BELOW`] (the viewer's live control).
    pub fn fitting_outer_cutoff(&self, outer: f64) -> f64 {
        outer.clamp(2.0 * self.inner_cutoff, 0.9 * OUTER_CUTOFF_BELOW)
    }

    /// Bead–bead films of viscosity `eta` (Pa s) with the scene's defaults: the default
    /// cut-offs, dry walls, the logarithmic terms kept.
    pub fn with_viscosity(eta: f64) -> Self {
        Self {
            viscosity: eta,
            inner_cutoff: DEFAULT_INNER_CUTOFF,
            outer_cutoff: DEFAULT_OUTER_CUTOFF,
            walls: false,
            log_terms: true,
        }
    }

    /// 1 with the logarithmic terms, 0 without.
    pub fn log_weight(&self) -> f64 {
        if self.log_terms {
            1.0
        } else {
            0.0
        }
    }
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

    /// These factors with the logarithmic ones multiplied by `w` (1: as they are, 0: the
    /// leading squeeze term alone).
    pub fn with_log_weight(self, w: f64) -> Self {
        if w == 1.0 {
            return self;
        }
        Self {
            xa_sing: self.xa_sing,
            xa_log: w * self.xa_log,
            ya: w * self.ya,
            yb11: w * self.yb11,
            yb21: w * self.yb21,
            yc11: w * self.yc11,
            yc12: w * self.yc12,
            yc22: w * self.yc22,
        }
    }

    /// X11A (dimensional, without η) at dimensionless gap ξ = 2h/(a+b).
    pub fn xa(&self, xi: f64) -> f64 {
        self.xa_sing / xi + self.xa_log * (1.0 / xi).ln()
    }
}

/// The factors of a bead of radius `a` facing a wall (λ → ∞, ξ = h/a), in the form of
/// [`PairFactors`]: XA = `xa_sing`/h + `xa_log` ln(a/h), and YA, YB, YC = the factor · ln(a/h).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallFactors {
    pub a: f64,
    /// 6πa · a (multiplies 1/h in XA)
    pub xa_sing: f64,
    /// 6πa / 5 (multiplies ln(a/h) in XA)
    pub xa_log: f64,
    /// 6πa · 8/15
    pub ya: f64,
    /// −4πa² / 5
    pub yb: f64,
    /// 8πa³ · 2/5
    pub yc: f64,
}

impl WallFactors {
    pub fn new(a: f64) -> Self {
        Self {
            a,
            xa_sing: 6.0 * PI * a * a,
            xa_log: 6.0 * PI * a / 5.0,
            ya: 6.0 * PI * a * 8.0 / 15.0,
            yb: -4.0 * PI * a * a / 5.0,
            yc: 8.0 * PI * a * a * a * 0.4,
        }
    }

    /// These factors with the logarithmic ones multiplied by `w` (see
    /// [`PairFactors::with_log_weight`]).
    pub fn with_log_weight(self, w: f64) -> Self {
        Self {
            a: self.a,
            xa_sing: self.xa_sing,
            xa_log: w * self.xa_log,
            ya: w * self.ya,
            yb: w * self.yb,
            yc: w * self.yc,
        }
    }

    /// XA (dimensional, without η) at gap `h`.
    pub fn xa(&self, h: f64) -> f64 {
        self.xa_sing / h + self.xa_log * (self.a / h).ln()
    }
}

/// Forces and torques of one lubricated pair (on bead i = 1 and j = 2) and the power it
/// dissipates (W, ≥ 0 up to rounding for any motion). Of the power, the squeeze and the
/// rolling resistance are [`PairResistance::squeeze`] and [`PairResistance::rolling`]; the rest
/// is the film's shear.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LubOut {
    pub force_i: DVec3,
    pub torque_i: DVec3,
    pub torque_j: DVec3,
    pub power: f64,
}

/// The resistance of one bead–bead film at its gap: the resistance functions of the pair
/// (without η), its normal and η, as the linear map from the beads' velocities to the film's
/// forces and torques. The explicit kernel evaluates it once per step at the step's
/// velocities; the implicit films ([`super::films`]) apply it to the solver's trial
/// velocities. The map is symmetric and positive semi-definite (physics.md §2).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairResistance {
    /// Unit normal from j to i.
    pub n: DVec3,
    pub eta: f64,
    /// X11A, YA, YB11, YB21 (translational), YC11, YC12, YC22 (rotational), dimensional,
    /// without η, at the clamped gap.
    pub xa: f64,
    pub ya: f64,
    pub yb11: f64,
    pub yb21: f64,
    pub yc11: f64,
    pub yc12: f64,
    pub yc22: f64,
}

impl PairResistance {
    /// The film of the pair with factors `p` at gap `h` (held at `h_in` below it), a + b =
    /// `aij`, normal `n` from j to i.
    #[inline(always)]
    pub fn new(p: &PairFactors, eta: f64, h: f64, h_in: f64, aij: f64, n: DVec3) -> Self {
        Self::with_log(p, eta, h, h_in, aij, n).0
    }

    /// [`Self::new`] and the ln(1/ξ) its Y functions are the factors times.
    #[inline(always)]
    pub fn with_log(
        p: &PairFactors,
        eta: f64,
        h: f64,
        h_in: f64,
        aij: f64,
        n: DVec3,
    ) -> (Self, f64) {
        let xi = 2.0 * h.max(h_in) / aij;
        let log = (1.0 / xi).ln();
        (
            Self::at(p, eta, p.xa_sing / xi + p.xa_log * log, log, n),
            log,
        )
    }

    /// The film of the pair with factors `p` whose X11A is `xa` and whose Y functions are the
    /// factors times `log` = ln(1/ξ): what a film is rebuilt from when only those two numbers
    /// and its normal are kept.
    #[inline(always)]
    pub fn at(p: &PairFactors, eta: f64, xa: f64, log: f64, n: DVec3) -> Self {
        Self {
            n,
            eta,
            xa,
            ya: p.ya * log,
            yb11: p.yb11 * log,
            yb21: p.yb21 * log,
            yc11: p.yc11 * log,
            yc12: p.yc12 * log,
            yc22: p.yc22 * log,
        }
    }

    /// (force on i, torque on i, torque on j) for bead velocities and spins; the force on j is
    /// −(force on i).
    #[inline(always)]
    pub fn forces(&self, vi: DVec3, vj: DVec3, wi: DVec3, wj: DVec3) -> (DVec3, DVec3, DVec3) {
        self.forces_at(vi - vj, wi, wj)
    }

    /// [`Self::forces`] from the relative velocity u = v_i − v_j.
    #[inline(always)]
    pub fn forces_at(&self, u: DVec3, wi: DVec3, wj: DVec3) -> (DVec3, DVec3, DVec3) {
        let (n, eta) = (self.n, self.eta);
        let un = u.dot(n);
        let ut = u - n * un;
        let wi_t = wi - n * wi.dot(n);
        let wj_t = wj - n * wj.dot(n);
        let nxu = n.cross(u);
        let force_i = -eta
            * (n * (self.xa * un) + ut * self.ya
                - n.cross(wi) * self.yb11
                - n.cross(wj) * self.yb21);
        let torque_i = -eta * (nxu * self.yb11 + wi_t * self.yc11 + wj_t * self.yc12);
        let torque_j = -eta * (nxu * self.yb21 + wi_t * self.yc12 + wj_t * self.yc22);
        (force_i, torque_i, torque_j)
    }

    /// Power of the squeeze mode, η X11A ((v_i − v_j)·n)², W.
    #[inline(always)]
    pub fn squeeze(&self, vi: DVec3, vj: DVec3) -> f64 {
        let un = (vi - vj).dot(self.n);
        self.eta * self.xa * un * un
    }

    /// Power of the film's rolling resistance, W: the least the rotational resistance
    /// (YC11, YC12, YC22) dissipates at the pair's relative rotation δ = (ω_i − ω_j)
    /// about a tangential axis, whatever their common spin:
    /// η (YC11 YC22 − YC12²)/(YC11 + 2 YC12 + YC22) |δ_t|² (for equal beads η (YC11 − YC12)/2 |δ_t|²,
    /// exactly the counter-rotating part of the form). For equal beads the rest of the tangential
    /// power (the translational YA, the YB coupling and the common spin) depends only on the
    /// slip at the contact point and is the shear; for unequal beads the YB coupling also
    /// sees δ, which the split leaves in the shear.
    #[inline(always)]
    pub fn rolling(&self, wi: DVec3, wj: DVec3) -> f64 {
        let sum = self.yc11 + 2.0 * self.yc12 + self.yc22;
        if sum <= 0.0 {
            return 0.0;
        }
        let d = wi - wj;
        let dn = d.dot(self.n);
        let roll = (self.yc11 * self.yc22 - self.yc12 * self.yc12) / sum;
        self.eta * roll * (d.length_squared() - dn * dn)
    }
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
    pair_with(
        &PairResistance::new(p, eta, h, h_in, a + b, n),
        vi,
        vj,
        wi,
        wj,
    )
}

/// The film `r` applied to the beads' velocities and spins.
#[inline(always)]
pub fn pair_with(r: &PairResistance, vi: DVec3, vj: DVec3, wi: DVec3, wj: DVec3) -> LubOut {
    let (force_i, torque_i, torque_j) = r.forces(vi, vj, wi, wj);
    let power = -(force_i.dot(vi - vj) + torque_i.dot(wi) + torque_j.dot(wj));
    LubOut {
        force_i,
        torque_i,
        torque_j,
        power,
    }
}

/// The resistance of a bead's film against a wall, in the form of [`PairResistance`]: the
/// wall is a partner of infinite mass moving at `vw` (its velocity at the gap) without spin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WallResistance {
    /// The wall normal, pointing at the bead.
    pub n: DVec3,
    pub eta: f64,
    pub xa: f64,
    pub ya: f64,
    pub yb: f64,
    pub yc: f64,
}

impl WallResistance {
    /// The film of a bead of radius `a` at gap `h` (held at `h_in` below it, ξ = h/a);
    /// `log_weight` multiplies the logarithmic terms (1, or 0 for the leading squeeze term).
    #[inline(always)]
    pub fn new(eta: f64, h: f64, h_in: f64, a: f64, n: DVec3, log_weight: f64) -> Self {
        let p = WallFactors::new(a).with_log_weight(log_weight);
        let h = h.max(h_in);
        let log = (a / h).ln();
        Self {
            n,
            eta,
            xa: p.xa(h),
            ya: p.ya * log,
            yb: p.yb * log,
            yc: p.yc * log,
        }
    }

    /// (force, torque) on the bead moving at `u` relative to the wall with spin `w`.
    #[inline(always)]
    pub fn forces(&self, u: DVec3, w: DVec3) -> (DVec3, DVec3) {
        let (n, eta) = (self.n, self.eta);
        let un = u.dot(n);
        let ut = u - n * un;
        let w_t = w - n * w.dot(n);
        let force = -eta * (n * (self.xa * un) + ut * self.ya - n.cross(w) * self.yb);
        let torque = -eta * (n.cross(u) * self.yb + w_t * self.yc);
        (force, torque)
    }

    /// Power of the squeeze mode, η XA (u·n)², W. The rest of a wall film's power, its
    /// tangential part, is all counted as shear: the split of a pair's rotation into a
    /// common spin and a relative one has no counterpart against a wall.
    #[inline(always)]
    pub fn squeeze(&self, u: DVec3) -> f64 {
        let un = u.dot(self.n);
        self.eta * self.xa * un * un
    }
}

/// Lubrication between a bead of radius `a` and a wall at gap `h` (ξ = h/a), with `n` the
/// wall normal pointing at the bead and `vw` the wall velocity at the gap; `log_weight`
/// multiplies the logarithmic terms (1, or 0 for the leading squeeze term alone).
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
    log_weight: f64,
) -> LubOut {
    wall_with(
        &WallResistance::new(eta, h, h_in, a, n, log_weight),
        v - vw,
        w,
    )
}

/// The wall film `r` applied to a bead moving at `u` relative to the wall with spin `w`.
#[inline(always)]
pub fn wall_with(r: &WallResistance, u: DVec3, w: DVec3) -> LubOut {
    let (force_i, torque_i) = r.forces(u, w);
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
    model.viscosity * WallFactors::new(a).xa(2.0 * model.inner_cutoff * a)
}

/// ∫ X11A dh over the gap a pair sweeps from `h0` to h1, as a function of h1 (dimensional,
/// without η), for a pair of factors `p` and a_i + a_j = `aij`, with the gap held at `h_in`
/// below it and no resistance beyond `h_out`: with ξ = 2h/aij,
/// ∫ (s/ξ + l ln(1/ξ)) dh = aij/2 [s ln ξ + l ξ (1 − ln ξ)].
pub fn xa_swept(
    p: &PairFactors,
    aij: f64,
    h_in: f64,
    h_out: f64,
    h0: f64,
) -> impl Fn(f64) -> f64 + '_ {
    let prim = move |h: f64| {
        let xi = 2.0 * h / aij;
        0.5 * aij * (p.xa_sing * xi.ln() + p.xa_log * xi * (1.0 - xi.ln()))
    };
    swept(prim, p.xa(2.0 * h_in / aij), h_in, h_out, h0)
}

/// The same for a bead of radius `a` facing a wall: X = 6πa (a/h + ln(a/h)/5), whose
/// primitive is 6πa (a ln h + h (1 − ln(h/a))/5).
pub fn wall_xa_swept(p: &WallFactors, h_in: f64, h_out: f64, h0: f64) -> impl Fn(f64) -> f64 + '_ {
    let a = p.a;
    let prim = move |h: f64| p.xa_sing * h.ln() + p.xa_log * h * (1.0 - (h / a).ln());
    swept(prim, p.xa(h_in), h_in, h_out, h0)
}

/// ∫ X dh between `h0` and h1 from X's primitive above `h_in` (X held at `at_in` below it, 0
/// beyond `h_out`). The primitive at h0's end (h0 within [h_in, h_out], the only end it is
/// taken at) is computed once, at the first h1 that needs it: the travel's root find asks for
/// many h1 from one h0.
fn swept(
    prim: impl Fn(f64) -> f64,
    at_in: f64,
    h_in: f64,
    h_out: f64,
    h0: f64,
) -> impl Fn(f64) -> f64 {
    let at_h0 = std::cell::OnceCell::new();
    move |h1: f64| {
        let (lo, hi) = (h1.min(h0), h1.max(h0).min(h_out));
        if hi <= lo {
            return 0.0;
        }
        let below = (h_in.min(hi) - lo).max(0.0) * at_in;
        let lo = lo.max(h_in);
        if hi <= lo {
            return below;
        }
        let fixed = *at_h0.get_or_init(|| prim(h0.max(h_in).min(h_out)));
        below
            + if h1 < h0 {
                fixed - prim(lo)
            } else {
                prim(hi) - fixed
            }
    }
}

/// The squeeze mode's exponent c̄ Δt / m* over one step, with c̄ the film's resistance averaged
/// over the gap the pair actually sweeps in the step. A free pair closing at `un` < 0 (or
/// opening) from gap `h0` moves |un| Δt φ(x) in a step whose drift velocity is φ(x) times the
/// starting one (`mean` = φ, the integrator's), and momentum balance over that travel gives
/// c̄ = ∫ c dh / travel; the two are solved together. `integral(h1)` is ∫ η X dh from h0. The
/// film's impulse c̄ · travel is then ∫ c dh over the swept gap, as in the exact motion, even
/// when the film stiffens tenfold within the step.
pub fn swept_exponent(
    un: f64,
    h0: f64,
    dt: f64,
    m_red: f64,
    c0: f64,
    mean: impl Fn(f64) -> f64,
    integral: impl Fn(f64) -> f64,
) -> f64 {
    let x0 = c0 * dt / m_red;
    if x0 < 0.05 || un == 0.0 {
        return x0;
    }
    let closing = un < 0.0;
    let reach = un.abs() * dt;
    // The exponent for a travel t, and f(t) = |un| Δt φ(x(t)) − t, whose root is the travel.
    // f(0) > 0 and f(|un| Δt) ≤ 0 (φ ≤ 1), and f falls monotonically between (closing, the
    // film stiffens with t; opening, it softens, but φ's growth stays below the travel's):
    // bracketed regula falsi with the Illinois step converges superlinearly.
    let x_of = |t: f64| {
        if t <= 0.0 {
            return x0;
        }
        let h1 = if closing { h0 - t } else { h0 + t };
        integral(h1) / t * dt / m_red
    };
    // f(t) and the exponent it was taken at (the root's exponent is the answer).
    let f = |t: f64| {
        let x = x_of(t);
        (reach * mean(x) - t, x)
    };
    // The first guess: the travel at the film's resistance where the step starts; where the
    // film barely changes over it, it is the root already.
    let t1 = reach * mean(x0);
    let (f1, x1) = f(t1);
    if f1.abs() <= 1e-4 * t1 {
        return x1;
    }
    let ((mut a, mut fa), (mut b, mut fb)) = if f1 <= 0.0 {
        ((0.0, t1), (t1, f1))
    } else {
        let (fr, xr) = f(reach);
        if fr >= 0.0 {
            return xr;
        }
        ((t1, f1), (reach, fr))
    };
    let mut x = x1;
    let mut last = 0;
    for _ in 0..40 {
        if fb == fa {
            break;
        }
        let t = (a * fb - b * fa) / (fb - fa);
        let ft;
        (ft, x) = f(t);
        if ft.abs() <= 1e-4 * t || b - a <= 1e-6 * t {
            break;
        }
        if ft > 0.0 {
            (a, fa) = (t, ft);
            if last > 0 {
                fb *= 0.5;
            }
            last = 1;
        } else {
            (b, fb) = (t, ft);
            if last < 0 {
                fa *= 0.5;
            }
            last = -1;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The swept exponent solves its travel equation: the travel at the returned exponent's
    /// drift, |un| Δt φ(x), is the travel whose swept film gives that exponent (within the
    /// iteration's 1e-4, checked at 2e-3), closing and opening, from barely to very strongly
    /// damped pairs.
    #[test]
    fn the_swept_exponent_solves_its_travel_equation() {
        let a = 0.9e-3;
        let p = PairFactors::new(a, a);
        let (h_in, h_out) = (0.001 * 2.0 * a, 0.05 * 2.0 * a);
        let m_red = 0.5 * 3800.0 * 4.0 / 3.0 * PI * a * a * a;
        let mean = super::super::films::drift_factor;
        for eta in [0.01, 0.1, 1.0, 10.0] {
            for h0 in [2e-6, 1e-5, 5e-5] {
                for un in [-3.0, -0.3, -0.01, 0.01, 0.3, 3.0] {
                    let dt = 6e-6;
                    let c0 = eta * p.xa(2.0 * h0 / (2.0 * a));
                    let swept = xa_swept(&p, 2.0 * a, h_in, h_out, h0);
                    let integral = |h1: f64| eta * swept(h1);
                    let x = swept_exponent(un, h0, dt, m_red, c0, mean, integral);
                    let x0 = c0 * dt / m_red;
                    if x0 < 0.05 {
                        assert_eq!(x, x0);
                        continue;
                    }
                    let t = f64::abs(un) * dt * mean(x);
                    let h1 = if un < 0.0 { h0 - t } else { h0 + t };
                    let back = integral(h1) / t * dt / m_red;
                    assert!(
                        (back - x).abs() <= 2e-3 * x,
                        "eta {eta} h0 {h0} un {un}: x {x}, from its travel {back}"
                    );
                }
            }
        }
    }

    /// A film that barely changes over the gap it sweeps (a pair closing at 0.1 mm/s from 10 µm,
    /// x ≈ 0.4: inside the root find) is answered from the first guess with one evaluation of
    /// the swept film — the root find before took three or more (bracket, a step, the answer
    /// again) — and the answer still solves the travel equation within the iteration's 1e-4.
    #[test]
    fn a_film_that_barely_changes_takes_one_evaluation() {
        let a = 0.9e-3;
        let p = PairFactors::new(a, a);
        let (h_in, h_out) = (0.001 * 2.0 * a, 0.05 * 2.0 * a);
        let m_red = 0.5 * 3800.0 * 4.0 / 3.0 * PI * a * a * a;
        let mean = super::super::films::drift_factor;
        let (eta, h0, un, dt) = (1.0, 1e-5, -1e-4, 6e-6);
        let c0 = eta * p.xa(2.0 * h0 / (2.0 * a));
        assert!(c0 * dt / m_red > 0.05, "the case must reach the root find");
        let swept = xa_swept(&p, 2.0 * a, h_in, h_out, h0);
        let calls = std::cell::Cell::new(0);
        let integral = |h1: f64| {
            calls.set(calls.get() + 1);
            eta * swept(h1)
        };
        let x = swept_exponent(un, h0, dt, m_red, c0, mean, integral);
        assert_eq!(calls.get(), 1);
        let t = f64::abs(un) * dt * mean(x);
        let back = eta * swept(h0 - t) / t * dt / m_red;
        assert!(
            (back - x).abs() <= 1e-4 * x,
            "x {x}, from its travel {back}"
        );
    }
}
