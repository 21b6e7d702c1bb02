//! Hard case: the stirred mill across viscosity (0 … 100 Pa s) and speed (1000 … 8000 rpm).
//! Guards against: lubrication damping blowing up explicit integration at high viscosity (the
//! explicit bound falls to 7 ns at 100 Pa s), beads tunnelling through the disks at high speed,
//! beads driven through walls by their neighbours' films, and energy created by the integrator.
//!
//! Every case runs 10 ms of ls1-small from one settled fill at the time step the scene picks:
//! the contact's 6.3 µs, or the explicit films' bound while it is within 10× of it (0.1 Pa s
//! with wet walls: 3.6 µs); from 1 Pa s with wet walls the films are implicit and the contact
//! sets the step. It passes when every step is finite, no bead is ever outside the chamber
//! or inside the stirrer, the deepest overlap stays under 50% of a diameter (90% from 10 Pa s),
//! and the energy balance closes within 2%. Each case runs the preset as it is (walls without films). Where
//! the walls' soft contacts cannot hold the beads the films drive into them, a bead's centre
//! enters a wall and the run stops (measured on this mill: 1 Pa s at 8000 rpm, 10 and 100 Pa s
//! from 4000 rpm, with films integrated either way); the stop must name the fixes, and the case
//! must then pass with `effects.lubrication.walls = true`. Up to 0.1 Pa s no case may stop.

use crate::common::{ls1_small_from_settled, stir};
use beadmill::dem::StepError;

/// Deepest overlap allowed, as a fraction of a diameter. The paper's soft material (5 MPa:
/// k_n = 1.97 kN/m against a wall) lets a bead struck by a disk tip at 9 m/s (8000 rpm in this
/// small mill) press into the disk by v √(m/k_n) = 0.48 d, undamped: the deepest one impact
/// reaches, hence 50%. From 10 Pa s the films' forces reach newtons and squeeze bead pairs
/// deeper than any impact; there the bound is what keeps two centres apart (90%: a pair at 1 d
/// would have coincident centres).
fn max_overlap(eta: f64) -> f64 {
    if eta >= 10.0 {
        0.9
    } else {
        0.5
    }
}

/// Runs one case; Err is the guard's stop.
fn case(eta: f64, rpm: f64, walls: bool) -> Result<(), String> {
    let (e, r) = (
        format!("effects.lubrication.viscosity={eta}"),
        format!("stirrer.rpm={rpm}"),
    );
    let w = format!("effects.lubrication.walls={walls}");
    let world = ls1_small_from_settled(&[&e, &r, &w])
        .unwrap_or_else(|m| panic!("η = {eta}, {rpm} rpm: refused: {m}"));
    // The contact's step, or the explicit films' own bound while it is within 10× of it.
    assert!(
        world.dt > 6.2e-6 / 10.0,
        "η = {eta}: dt {} is far below the contact's",
        world.dt
    );
    if eta >= 10.0 {
        assert!(
            world.dt > 6.2e-6 && world.lubrication_implicit(),
            "η = {eta}: the films must be implicit"
        );
    }
    let o = stir(world, 0.01, 5e-4);
    let label = format!("η = {eta} Pa s, {rpm} rpm, wall films {walls}");
    match o.error {
        None => {}
        Some(StepError::InWall {
            bead, wall, depth, ..
        }) => {
            // The stop is real: the bead's centre lies past the wall's surface, by the depth
            // the message gives.
            let w = &o.world;
            let d = w.walls[wall].query(w.beads.x[bead], w.rotation).distance;
            let a = w.beads.radius[bead];
            assert!(
                d < 0.0 && (d + depth * a).abs() < 1e-9 * a,
                "{label}: bead {bead} stopped as {depth} of a radius inside wall {wall}, \
                 but its centre is {d:e} m from it"
            );
            return Err(o.error.unwrap().to_string());
        }
        Some(e) => panic!("{label}: {e}"),
    }
    assert_eq!(o.escaped_max, 0, "{label}: beads outside the walls");
    assert!(
        o.max_overlap < max_overlap(eta),
        "{label}: overlap {:.3} of a diameter",
        o.max_overlap
    );
    assert!(
        o.balance < 0.02,
        "{label}: energy balance error {:.3e}",
        o.balance
    );
    eprintln!(
        "{label}: overlap {:.3}, balance {:.1e}",
        o.max_overlap, o.balance
    );
    Ok(())
}

/// The preset as it is (walls without films); where the walls cannot hold the beads, the stop
/// must name the fixes, and the scene with wet walls must then pass.
fn row(eta: f64, rpm: f64) {
    if let Err(m) = case(eta, rpm, false) {
        assert!(eta >= 1.0, "η = {eta} Pa s, {rpm} rpm stopped: {m}");
        assert!(
            m.contains("walls.material.kn") && m.contains("effects.lubrication.walls = true"),
            "η = {eta}, {rpm} rpm stopped without the fixes: {m}"
        );
        eprintln!("η = {eta} Pa s, {rpm} rpm, dry walls: a bead entered a wall");
        case(eta, rpm, true).unwrap_or_else(|m| panic!("η = {eta}, {rpm} rpm, wet walls: {m}"));
    }
}

#[test]
fn dry() {
    for rpm in [1000.0, 4000.0, 8000.0] {
        row(0.0, rpm);
    }
}

#[test]
fn eta_0_01() {
    for rpm in [1000.0, 4000.0, 8000.0] {
        row(0.01, rpm);
    }
}

#[test]
fn eta_0_1() {
    for rpm in [1000.0, 4000.0, 8000.0] {
        row(0.1, rpm);
    }
}

#[test]
fn eta_1() {
    for rpm in [1000.0, 4000.0, 8000.0] {
        row(1.0, rpm);
    }
}

#[test]
fn eta_10() {
    for rpm in [1000.0, 4000.0, 8000.0] {
        row(10.0, rpm);
    }
}

#[test]
fn eta_100() {
    for rpm in [1000.0, 4000.0, 8000.0] {
        row(100.0, rpm);
    }
}
