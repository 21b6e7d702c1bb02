//! Collisions are events, detected at every step: an isolated head-on collision is one event
//! with the closed-form impact energy and the contact's duration; a bead resting on another is
//! one event however long it rests; the ledger's dissipation by mechanism sums to its total
//! and puts a film's squeeze, shear and rolling where they belong; and the analysis changes
//! nothing of the motion.

use crate::common::*;
use beadmill::analysis::{Analysis, Config};
use beadmill::dem::{Beads, Effects, World, MECHANISMS};
use glam::DVec3;

fn config(every: f64) -> Config {
    Config {
        collisions: true,
        regions: None,
        coarse: None,
        every,
        coarse_every: every,
        density: DENSITY,
    }
}

/// Steps `w` for `steps` steps under the analysis.
fn observe(w: &mut World, a: &mut Analysis, steps: usize) {
    a.observe(w);
    for _ in 0..steps {
        w.step().unwrap();
        a.observe(w);
    }
}

/// Two equal beads meet head on at relative speed `u` without damping or friction: one event,
/// all of it impact, ½ m* u² with m* = m for equal beads (the paper's Eq. 12), lasting the
/// undamped contact's half period π √(m_eff/k_n).
#[test]
fn a_head_on_collision_is_one_event_of_impact() {
    let u = 0.8;
    let mut beads = Beads::default();
    for s in [-1.0, 1.0] {
        beads.push(
            DVec3::new(s * (A + 2e-5), 0.0, 0.0),
            DVec3::new(-s * 0.5 * u, 0.0, 0.0),
            DVec3::ZERO,
            D,
            DENSITY,
        );
    }
    let m = beads.mass[0];
    let cm = contact_model(&beads, 1.0, 0.0);
    let co = cm.pair(A, A, m, m);
    let t_c = std::f64::consts::PI * (0.5 * m / co.kn).sqrt();
    let effects = Effects {
        contact: Some(cm),
        ..Default::default()
    };
    let mut w = world(beads, vec![], effects, None);
    let dt = w.dt;
    let mut a = Analysis::new(config(1e-4));
    let steps = ((4e-5 / u + 2.0 * t_c) / dt) as usize;
    observe(&mut w, &mut a, steps);
    let r = a.results([0.0, w.time]);
    assert_eq!((r.collisions, r.contacts), (1, 1));
    assert_eq!(r.modes[0].count, 1, "{:?}", r.modes);
    // At onset the contact has pushed for less than one step: the approach speed has lost at
    // most (ω dt)² of itself, ω = π/t_c, so the energy at most twice that.
    let expect = 0.5 * m * u * u;
    let tol = 2.0 * (std::f64::consts::PI * dt / t_c).powi(2);
    assert!(
        rel(r.modes[0].energy_J, expect) <= tol,
        "impact {} J vs {expect} J (tolerance {tol})",
        r.modes[0].energy_J
    );
    for m in 1..4 {
        assert!(r.modes[m].energy_J <= 1e-12 * expect, "{:?}", r.modes[m]);
    }
    // Onset and end are seen at step ends: each within one step of the truth.
    let d = r.modes[0].mean_duration_s.expect("the collision has ended");
    assert!(
        (d - t_c).abs() <= 2.0 * dt,
        "duration {d} s vs t_c = {t_c} s (dt {dt} s)"
    );
}

/// A bead that settles onto another and stays there is one collision over the whole run
/// (fifty blocks of the analysis interval), not one per block or per step.
#[test]
fn a_bead_resting_on_another_is_one_event() {
    let g = 9.81;
    let mut beads = Beads::default();
    beads.push(
        DVec3::new(0.0, 0.0, A),
        DVec3::ZERO,
        DVec3::ZERO,
        D,
        DENSITY,
    );
    // Just above the first, falling onto it at √(2 g 10⁻⁹ m): far too slow to bounce off
    // the sag of the contact under its weight.
    beads.push(
        DVec3::new(0.0, 0.0, 3.0 * A + 1e-9),
        DVec3::ZERO,
        DVec3::ZERO,
        D,
        DENSITY,
    );
    let cm = contact_model(&beads, 0.3, 0.3);
    let effects = Effects {
        contact: Some(cm),
        friction: true,
        gravity: Some(DVec3::new(0.0, 0.0, -g)),
        ..Default::default()
    };
    let floor = beadmill::dem::Wall::plane(DVec3::ZERO, DVec3::Z);
    let mut w = world(beads, vec![floor], effects, None);
    let mut a = Analysis::new(config(1e-3));
    let steps = (0.05 / w.dt) as usize;
    observe(&mut w, &mut a, steps);
    assert!(
        w.beads.x[1].z < 3.0 * A,
        "the upper bead rests on the lower"
    );
    let r = a.results([0.0, w.time]);
    assert!(a.events.as_ref().unwrap().blocks.len() >= 50);
    assert_eq!((r.collisions, r.contacts), (1, 1), "{r:?}");
    assert!(
        r.modes.iter().all(|m| m.mean_duration_s.is_none()),
        "still under way: no duration"
    );
}

/// A film's dissipation split by mechanism: two beads in a film, apart, moving in one mode at
/// a time. An approach dissipates only by squeeze, a counter-rotation (surfaces moving
/// together) only by rolling resistance, a slide without spin only by shear; and the five
/// columns always sum to the ledger's total. Explicit and implicit films alike.
#[test]
fn a_films_dissipation_goes_to_its_mechanism() {
    let cases: [(&str, [DVec3; 4], usize); 3] = [
        (
            "approach",
            [DVec3::X * 0.02, DVec3::ZERO, -DVec3::X * 0.02, DVec3::ZERO],
            1,
        ),
        (
            "counter-rotation",
            [DVec3::ZERO, DVec3::Z * 30.0, DVec3::ZERO, -DVec3::Z * 30.0],
            4,
        ),
        (
            "slide",
            [DVec3::Y * 0.02, DVec3::ZERO, -DVec3::Y * 0.02, DVec3::ZERO],
            3,
        ),
    ];
    for integrator in [
        beadmill::dem::LubricationIntegrator::Explicit,
        beadmill::dem::LubricationIntegrator::Implicit,
    ] {
        for (name, [v1, w1, v2, w2], only) in cases {
            let mut beads = Beads::default();
            let gap = 0.01 * D;
            beads.push(DVec3::new(-A - 0.5 * gap, 0.0, 0.0), v1, w1, D, DENSITY);
            beads.push(DVec3::new(A + 0.5 * gap, 0.0, 0.0), v2, w2, D, DENSITY);
            // (apart: the contact only sets the step)
            let effects = Effects {
                contact: Some(contact_model(&beads, 0.5, 0.0)),
                lubrication: Some(lubrication(0.1)),
                ..Default::default()
            };
            let numerics = beadmill::dem::Numerics {
                lubrication: integrator,
                ..Default::default()
            };
            let b = beadmill::dem::stability_bounds(&beads, false, &effects, &numerics);
            let dt = beadmill::dem::tightest(&b).unwrap().dt();
            let mut w = World::new(beads, vec![], effects, numerics, dt);
            w.track_mechanisms(true);
            // One step: the beads have not yet made the other modes out of this one.
            let (by0, total0) = (w.energy.by_mechanism(), w.energy.dissipated());
            w.step().unwrap();
            let by: [f64; 5] = std::array::from_fn(|k| w.energy.by_mechanism()[k] - by0[k]);
            let total = w.energy.dissipated() - total0;
            assert!(total > 0.0, "{integrator:?} {name}");
            assert!(
                (by.iter().sum::<f64>() - total).abs() <= 1e-12 * total,
                "{integrator:?} {name}: {by:?} vs {total}"
            );
            for k in 0..5 {
                let share = by[k] / total;
                let want = if k == only { 1.0 } else { 0.0 };
                // the step turns a little of the motion into the other modes (the YB coupling
                // spins a sliding pair): within 1% of one step's exchange
                assert!(
                    (share - want).abs() <= 1e-2,
                    "{integrator:?} {name}: {} has {share} of {total} J ({by:?})",
                    MECHANISMS[k]
                );
            }
        }
    }
}

/// Watching changes nothing: a run with every analysis ends in the same state, bit for bit, as
/// the same run without.
#[test]
fn the_analysis_does_not_touch_the_motion() {
    let dir = std::env::temp_dir().join(format!("beadmill-events-{}", std::process::id()));
    let run = |analysis: bool, out: &str| {
        let mut c = std::process::Command::new(bin());
        c.args([
            "run",
            "ls1-small",
            "--set",
            "beads.settle=0.002",
            "--set",
            "run.duration=0.004",
            "--set",
            "effects.lubrication.viscosity=0.1",
            "-q",
            "--out",
        ])
        .arg(dir.join(out));
        if analysis {
            c.arg("--analysis");
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(dir.join(out).join("beads.csv")).unwrap()
    };
    let (with, without) = (run(true, "with"), run(false, "without"));
    assert!(with == without, "the beads differ with the analysis on");
    assert!(dir.join("with/collisions.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
