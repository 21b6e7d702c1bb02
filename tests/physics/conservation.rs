//! Invariants of the integrator: linear momentum is conserved without walls and gravity,
//! energy is conserved when nothing dissipates, and otherwise every dissipation channel only
//! grows and the energy balance (E_mech + dissipated = E_0) closes.
//!
//! Sign check: if the gather stage added +F instead of −F on the j side of a pair (in
//! `PairCtx::chunk`, `pf[s] = fp`), momentum is no longer conserved and
//! `momentum_is_conserved` fails; with the dashpot sign flipped, dissipation turns negative
//! and `dissipation_only_grows_and_the_balance_closes` fails.

use crate::common::*;
use beadmill::dem::{Beads, Effects, Wall, World};
use beadmill::rng::SplitMix64;
use glam::DVec3;

/// `n` beads on a jittered cubic lattice of spacing `s`, random velocities of size `speed`
/// around a mean drift, and random spins.
fn cloud(n: usize, s: f64, speed: f64, drift: DVec3, seed: u64, origin: DVec3) -> Beads {
    let mut rng = SplitMix64::new(seed);
    let side = (n as f64).cbrt().ceil() as usize;
    let mut beads = Beads::default();
    for k in 0..n {
        let (i, j, l) = (k % side, (k / side) % side, k / (side * side));
        let jit = 0.5 * (s - D) * 0.9;
        let x = origin
            + DVec3::new(i as f64 + 0.5, j as f64 + 0.5, l as f64 + 0.5) * s
            + DVec3::new(
                rng.range(-jit, jit),
                rng.range(-jit, jit),
                rng.range(-jit, jit),
            );
        let v = drift
            + DVec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            ) * speed;
        let w = DVec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        ) * 200.0;
        beads.push(x, v, w, D * rng.range(0.9, 1.1), DENSITY);
    }
    beads
}

/// 1000 beads of 0.9–1.1 d drifting through each other in films of viscosity `eta`, stepped
/// `steps` times: the world, the most contacts and films seen, and the drift of the total
/// momentum relative to Σ m|v| at the start.
fn colliding_cloud(eta: f64, steps: usize) -> (World, u64, u64, f64) {
    let beads = cloud(
        1000,
        1.05 * D * 1.1,
        0.5,
        DVec3::new(0.3, -0.1, 0.2),
        21,
        DVec3::ZERO,
    );
    let effects = Effects {
        contact: Some(contact_model(&beads, 0.5, 0.3)),
        friction: true,
        lubrication: Some(lubrication(eta)),
        ..Default::default()
    };
    let mut w = world(beads, vec![], effects, None);
    let p0 = w.beads.momentum();
    let scale: f64 = w
        .beads
        .v
        .iter()
        .zip(&w.beads.mass)
        .map(|(v, m)| m * v.length())
        .sum();
    let (mut contacts, mut films) = (0, 0);
    for _ in 0..steps {
        w.step().unwrap();
        contacts = contacts.max(w.last.contacts);
        films = films.max(w.last.lubricated_pairs);
    }
    let dp = (w.beads.momentum() - p0).length() / scale;
    (w, contacts, films, dp)
}

#[test]
fn momentum_is_conserved() {
    let (w, contacts, films, dp) = colliding_cloud(0.1, 10_000);
    assert!(!w.lubrication_implicit());
    assert!(
        contacts > 50,
        "the beads must collide ({contacts} contacts)"
    );
    assert!(films > 0);
    assert!(w.energy.dissipated() > 0.0);
    assert!(dp < 1e-10, "momentum drifted by {dp:e} (relative)");
}

fn settle_box(n: usize, e: f64, mu: f64, eta: Option<f64>) -> World {
    let side = (n as f64).cbrt().ceil();
    let s = 1.3 * D;
    let beads = cloud(n, s, 0.5, DVec3::ZERO, 5, DVec3::ZERO);
    let hi = DVec3::splat(side * s);
    let effects = Effects {
        gravity: Some(DVec3::new(0.0, 0.0, -9.81)),
        contact: Some(contact_model(&beads, e, mu)),
        friction: mu > 0.0,
        lubrication: eta.map(lubrication),
    };
    world(beads, Wall::boxed(DVec3::ZERO, hi), effects, None)
}

#[test]
fn energy_is_conserved_without_dissipation() {
    let mut w = settle_box(300, 1.0, 0.0, None);
    let e0 = w.mechanical_energy();
    let mut worst = 0.0f64;
    let mut contacts = 0;
    for _ in 0..100_000 {
        w.step().unwrap();
        contacts = contacts.max(w.last.contacts + w.last.wall_contacts);
        worst = worst.max((w.mechanical_energy() - e0).abs() / e0);
    }
    assert!(
        contacts > 50,
        "the beads must collide ({contacts} contacts at most)"
    );
    assert_eq!(w.energy.dissipated(), 0.0);
    // Drift: the secular change over the run. During a contact the velocity-Verlet energy
    // also oscillates by O((ω Δt)²) around its shadow value; that bounded wobble is checked
    // separately.
    let drift = (w.mechanical_energy() - e0).abs() / e0;
    eprintln!("energy drift {drift:e}, largest excursion {worst:e}");
    assert!(drift < 1e-4, "energy drifted by {drift:e} (relative)");
    assert!(worst < 1e-3, "energy excursion {worst:e} (relative)");
}

/// Steps `w` and checks that the energy taken by every channel only grows, and that the balance
/// closes at the end (E_mech + dissipated = E_0 within 1%); returns the world.
fn channels_only_grow_and_the_balance_closes(mut w: World, steps: usize) -> World {
    let e0 = w.mechanical_energy();
    let mut prev = w.energy;
    for _ in 0..steps {
        w.step().unwrap();
        let e = w.energy;
        assert!(e.dissipated_contact >= prev.dissipated_contact);
        assert!(e.dissipated_friction >= prev.dissipated_friction);
        assert!(e.dissipated_lubrication >= prev.dissipated_lubrication);
        prev = e;
    }
    let e = w.energy;
    let balance = (w.mechanical_energy() + e.dissipated() - e0).abs() / e.dissipated();
    assert!(balance < 0.01, "energy balance error {balance:e}");
    w
}

#[test]
fn dissipation_only_grows_and_the_balance_closes() {
    let w =
        channels_only_grow_and_the_balance_closes(settle_box(400, 0.5, 0.3, Some(0.05)), 20_000);
    let e = w.energy;
    assert!(
        e.dissipated_contact > 0.0 && e.dissipated_friction > 0.0 && e.dissipated_lubrication > 0.0
    );
}

/// The implicit films (every film of a step solved together) keep linear momentum to rounding
/// whatever the solver's residual — each pair's impulses are equal and opposite — and do not
/// depend on the thread count: the same bits on one thread and on two.
#[test]
fn implicit_films_conserve_momentum_on_any_thread_count() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let (w, _, films, dp) = colliding_cloud(10.0, 1500);
            assert!(w.lubrication_implicit(), "10 Pa s: implicit films");
            assert!(films > 100, "the beads must meet in films ({films})");
            assert!(w.energy.dissipated_lubrication > 0.0);
            assert!(dp < 1e-10, "momentum drifted by {dp:e} (relative)");
            (w.beads.x.clone(), w.beads.v.clone(), w.energy)
        })
    };
    assert!(run(2) == run(1), "one thread and two differ");
}

/// With implicit films in a settling box the energy taken by every channel only grows and the
/// balance closes (E_mech + dissipated = E_0 within 1%).
#[test]
fn implicit_films_only_take_energy_and_the_balance_closes() {
    let w = settle_box(400, 0.5, 0.3, Some(10.0));
    assert!(w.lubrication_implicit());
    let w = channels_only_grow_and_the_balance_closes(w, 5_000);
    assert!(w.energy.dissipated_lubrication > 0.0);
}

/// With gravity alone (no contact, no films, friction declared without contact and so
/// ignored) beads fall freely, passing through each other: velocity Verlet is exact for a
/// constant force, so x = x₀ + v₀ t + g t²/2 and v = v₀ + g t to rounding. A force left over
/// from the step before (forces summed across steps instead of evaluated afresh) makes the
/// fall after 1000 steps hundreds of times too deep.
#[test]
fn gravity_alone_is_free_fall() {
    let g = DVec3::new(0.0, 0.0, -9.81);
    let mut beads = Beads::default();
    beads.push(
        DVec3::ZERO,
        DVec3::new(0.1, 0.0, 0.0),
        DVec3::ZERO,
        D,
        DENSITY,
    );
    beads.push(
        DVec3::new(0.5 * D, 0.0, 0.0),
        DVec3::ZERO,
        DVec3::ZERO,
        D,
        DENSITY,
    );
    let effects = Effects {
        gravity: Some(g),
        friction: true,
        ..Effects::default()
    };
    assert_eq!(effects.names(false), ["gravity"]);
    let dt = 1e-5;
    let mut w = World::new(beads, vec![], effects, Default::default(), dt);
    let x0 = w.beads.x.clone();
    let v0 = w.beads.v.clone();
    for _ in 0..1000 {
        w.step().unwrap();
    }
    let t = w.time;
    for k in 0..2 {
        let x = x0[k] + v0[k] * t + g * (0.5 * t * t);
        let v = v0[k] + g * t;
        // 1000 steps of rounding in positions of millimetres: 1e-12 m and 1e-12 m/s.
        assert!(
            w.beads.x[k].distance(x) < 1e-12,
            "bead {k} at {}, free fall {x}",
            w.beads.x[k]
        );
        assert!(
            w.beads.v[k].distance(v) < 1e-12,
            "bead {k} at {} m/s, free fall {v}",
            w.beads.v[k]
        );
    }
    assert_eq!(w.energy.dissipated(), 0.0);
}
