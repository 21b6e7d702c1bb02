//! The rules that bound the time step, in one place: the stability bounds of the contact and
//! of explicit films, the no-tunnelling bound of the rotating walls, and the choice between
//! explicit and implicit films. The scene refuses a `run.dt` above them, the automatic step
//! (the scene's, and the viewer's after a live change) takes the tightest, and `check` prints
//! them all.

use super::lubrication;
use super::params::{LubricationIntegrator, Numerics};
use super::pipeline::Effects;
use super::state::Beads;
use super::walls::Wall;

/// Which stability bound sets the automatic time step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DtBound {
    /// Δt = t_c / steps_per_contact.
    Contact { t_c: f64, steps_per_contact: f64 },
    /// Δt = 2 m*/(z η X11A(h_in)).
    Lubrication {
        m_eff: f64,
        damping: f64,
        coordination: f64,
    },
    /// Δt = a_min / (5 v): the fastest rotating surface, at speed v, moves a fifth of the
    /// smallest bead radius per step, so no bead tunnels through a disk in one step.
    Tunnelling { speed: f64, min_radius: f64 },
}

impl DtBound {
    pub fn dt(&self) -> f64 {
        match *self {
            DtBound::Contact {
                t_c,
                steps_per_contact,
            } => t_c / steps_per_contact,
            DtBound::Lubrication {
                m_eff,
                damping,
                coordination,
            } => 2.0 * m_eff / (coordination * damping),
            DtBound::Tunnelling { speed, min_radius } => 0.2 * min_radius / speed,
        }
    }

    pub fn describe(&self) -> String {
        match *self {
            DtBound::Contact {
                t_c,
                steps_per_contact,
            } => format!(
                "contact: t_c / {steps_per_contact} with head-on contact time t_c = {t_c:.4e} s"
            ),
            DtBound::Lubrication {
                m_eff,
                damping,
                coordination,
            } => format!(
                "lubrication: 2 m*/(z c) with m* = {m_eff:.4e} kg, squeeze damping at the inner \
                 cut-off c = {damping:.4e} kg/s, z = {coordination}"
            ),
            DtBound::Tunnelling { speed, .. } => format!(
                "rotating walls: a fifth of the smallest bead radius per step at {speed:.3} m/s"
            ),
        }
    }
}

/// The stability bounds of a world; the time step must not exceed the smallest.
pub fn stability_bounds(
    beads: &Beads,
    walls: bool,
    effects: &Effects,
    numerics: &Numerics,
) -> Vec<DtBound> {
    let mut out = Vec::new();
    if beads.is_empty() {
        return out;
    }
    let (a, m) = lightest(beads);
    if let Some(cm) = &effects.contact {
        // t_c grows with the bead (∝ √m* for a fixed k_n, ∝ a for the hooke rule), so the
        // shortest contacts are the lightest bead against its like and against a wall.
        let pair = cm.coeffs_raw(0.5 * a, 0.5 * m, false);
        let mut t_c = cm.oscillator_period_half(pair.kn, 0.5 * m, false);
        if walls {
            let wc = cm.coeffs_raw(a, m, true);
            t_c = t_c.min(cm.oscillator_period_half(wc.kn, m, true));
        }
        out.push(DtBound::Contact {
            t_c,
            steps_per_contact: numerics.steps_per_contact,
        });
    }
    if let Some(lm) = &effects.lubrication {
        let pair = DtBound::Lubrication {
            m_eff: 0.5 * m,
            damping: lubrication::squeeze_damping_at_inner(lm, a, a),
            coordination: numerics.lubrication_coordination,
        };
        let mut bound = pair;
        if lm.walls && walls {
            let wb = DtBound::Lubrication {
                m_eff: m,
                damping: lubrication::wall_squeeze_damping_at_inner(lm, a),
                coordination: numerics.lubrication_coordination,
            };
            if wb.dt() < bound.dt() {
                bound = wb;
            }
        }
        if !implicit_lubrication(out.first().copied(), bound, numerics) {
            out.push(bound);
        }
    }
    out
}

/// Whether bead–bead lubrication is integrated implicitly: as asked, or with `Auto` when its
/// explicit bound would be tighter than the contact's.
fn implicit_lubrication(
    contact: Option<DtBound>,
    lubrication: DtBound,
    numerics: &Numerics,
) -> bool {
    match numerics.lubrication {
        LubricationIntegrator::Explicit => false,
        LubricationIntegrator::Implicit => true,
        LubricationIntegrator::Auto => {
            contact.is_some_and(|c| lubrication.dt() * AUTO_IMPLICIT_FACTOR < c.dt())
        }
    }
}

/// `Auto` integrates the films implicitly once explicit integration would need this many times
/// more steps than the contact: the break-even of their costs, both being accurate (the implicit
/// films are exact under load). An implicit step costs, measured at 1 Pa s in steady stirring
/// (docs/tradeoff.md), about 8× an explicit one on ls1-small with dry walls, 8.7× with wet
/// walls and 9–10× on the full ls1 (two conjugate-gradient solves of 5–6 iterations at the
/// default tolerance, each a pass over every film). 9, about their geometric mean, keeps the
/// time lost on a wrong choice within 1.15× on either mill. The explicit path needs 8.8× the
/// contact's steps at 1 Pa s with dry walls, so it stays explicit up to about 1 Pa s (and
/// 0.5 Pa s with wet walls, whose stiffer films halve the explicit bound). Measured again with
/// the solve's films at half their size: 7.4–10.2× on ls1-small, 7.6–8.4× on the full mill, a
/// spread wider than the change.
pub const AUTO_IMPLICIT_FACTOR: f64 = 9.0;

/// Whether a world with these beads, effects and numerics integrates its bead–bead
/// lubrication implicitly (see [`LubricationIntegrator`]).
pub fn lubrication_is_implicit(
    beads: &Beads,
    walls: bool,
    effects: &Effects,
    numerics: &Numerics,
) -> bool {
    let contact = stability_bounds(beads, walls, effects, numerics)
        .into_iter()
        .find(|b| matches!(b, DtBound::Contact { .. }));
    explicit_lubrication_bound(beads, walls, effects, numerics)
        .is_some_and(|lub| implicit_lubrication(contact, lub, numerics))
}

/// The bound the films would put on the step if they were integrated explicitly (None without
/// lubrication or beads), whichever integrator `numerics` asks for.
pub fn explicit_lubrication_bound(
    beads: &Beads,
    walls: bool,
    effects: &Effects,
    numerics: &Numerics,
) -> Option<DtBound> {
    let explicit = Numerics {
        lubrication: LubricationIntegrator::Explicit,
        ..*numerics
    };
    stability_bounds(beads, walls, effects, &explicit)
        .into_iter()
        .find(|b| matches!(b, DtBound::Lubrication { .. }))
}

/// The bound with the smallest time step.
pub fn tightest(bounds: &[DtBound]) -> Option<DtBound> {
    bounds
        .iter()
        .copied()
        .min_by(|a, b| a.dt().total_cmp(&b.dt()))
}

/// Radius and mass of the lightest bead, whose contacts are the shortest (`beads` not empty).
pub fn lightest(beads: &Beads) -> (f64, f64) {
    let i = (0..beads.len())
        .min_by(|&i, &j| beads.mass[i].total_cmp(&beads.mass[j]))
        .unwrap();
    (beads.radius[i], beads.mass[i])
}

/// The largest radius of a rotating wall among `walls` (0 without any): where its surface
/// moves fastest.
pub fn rotating_reach(walls: &[Wall]) -> f64 {
    use super::walls::Shape;
    walls
        .iter()
        .filter(|w| w.rotating)
        .map(|w| match w.shape {
            Shape::CylinderInside { radius } | Shape::CylinderOutside { radius } => radius,
            Shape::Disk { radius, .. } => radius,
            Shape::Plane { .. } => 0.0,
        })
        .fold(0.0, f64::max)
}

/// The bound that keeps beads from tunnelling through the rotating walls turning at up to
/// `omega_max` (rad/s), None when nothing turns. Beside the stability bounds wherever a step
/// is chosen or checked: the scene refuses a larger `run.dt`, `auto_dt` never picks one.
pub fn no_tunnelling_bound(walls: &[Wall], omega_max: f64, beads: &Beads) -> Option<DtBound> {
    let speed = omega_max * rotating_reach(walls);
    (speed > 0.0 && !beads.is_empty()).then(|| DtBound::Tunnelling {
        speed,
        min_radius: beads.min_radius(),
    })
}
