//! Contact law reference forces and the frictional oblique impact on a plane (physics.md §1).
//!
//! In gross sliding the Coulomb force acts throughout the contact, so the tangential velocity
//! changes by −μ(1+e)v_n and the bead spins up to 2.5 μ(1+e) v_n / R.
//! Sign check: with the friction force's sign flipped in `contact::contact`
//! (`let mut ft = (u * c.kt) + vt * c.gt`), the tangential velocity grows instead of shrinking
//! and `oblique_impact_in_gross_sliding` fails; with the torque arm flipped (`(n * ai).cross(ft)`)
//! the spin has the wrong sign and it fails too.

use crate::common::*;
use beadmill::dem::{contact, Beads, ContactModel, Effects, Wall};
use glam::DVec3;

#[test]
fn normal_force_matches_reference() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/reference/contact.json"
    ))
    .unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    for c in json["cases"].as_array().unwrap() {
        let g = |k: &str| c[k].as_f64().unwrap();
        let a = g("radius");
        let m = g("density") * 4.0 / 3.0 * std::f64::consts::PI * a * a * a;
        let cm = ContactModel::new(material(g("restitution"), 0.0), None);
        let co = cm.pair(a, a, m, m);
        assert!(rel(co.kn, g("kn")) < 1e-10, "kn {} vs {}", co.kn, g("kn"));
        assert!(
            rel(co.gn, g("gamma_n")) < 1e-8,
            "gamma_n {} vs {}",
            co.gn,
            g("gamma_n")
        );
        // A step deep inside a contact (no onset correction): F = k δ − γ v_n, clipped at 0.
        let n = DVec3::X;
        let rm = contact::RelativeMotion {
            v: n * g("normal_velocity"),
            w_arm: DVec3::ZERO,
        };
        let mut h = DVec3::ZERO;
        let out = contact::contact::<false>(&co, n, g("overlap"), rm, rm, a, a, 1e-9, &mut h);
        assert!((out.normal - g("normal_force")).abs() <= 1e-10 * g("normal_force").max(1e-12));
        assert!(out.force.x >= 0.0, "a contact never pulls");
    }
}

/// A bead striking the plane z = 0 with normal speed `vn` and tangential speed `vt`.
fn impact(e: f64, mu: f64, vn: f64, vt: f64) -> (DVec3, DVec3) {
    let mut beads = Beads::default();
    beads.push(
        DVec3::new(0.0, 0.0, A + 1.3e-5),
        DVec3::new(vt, 0.0, -vn),
        DVec3::ZERO,
        D,
        DENSITY,
    );
    let effects = Effects {
        contact: Some(contact_model(&beads, e, mu)),
        friction: true,
        ..Default::default()
    };
    let mut w = world(
        beads,
        vec![Wall::plane(DVec3::ZERO, DVec3::Z)],
        effects,
        None,
    );
    for _ in 0..100_000 {
        w.step().unwrap();
        if w.beads.v[0].z > 0.0 && w.beads.x[0].z > A + 1e-5 {
            break;
        }
    }
    (w.beads.v[0], w.beads.w[0])
}

#[test]
fn oblique_impact_in_gross_sliding() {
    for (e, mu) in [(0.5, 0.3), (0.9, 0.1), (0.2, 0.2)] {
        let (vn, vt) = (1.0, 2.5);
        let (v, w) = impact(e, mu, vn, vt);
        let dvt = v.x - vt;
        let expect_dvt = -mu * (1.0 + e) * vn;
        assert!(
            rel(dvt, expect_dvt) < 0.01,
            "e = {e}, μ = {mu}: Δv_t = {dvt}, expected {expect_dvt}"
        );
        let expect_spin = 2.5 * mu * (1.0 + e) * vn / A;
        assert!(
            rel(w.y, expect_spin) < 0.01,
            "spin {} vs {expect_spin}",
            w.y
        );
        assert!(rel(v.z, e * vn) < 0.01, "rebound {} vs {}", v.z, e * vn);
    }
}

#[test]
fn frictionless_impact_keeps_tangential_velocity_and_no_spin() {
    let (v, w) = impact(0.5, 0.0, 1.0, 2.5);
    assert!((v.x - 2.5).abs() < 1e-12 && w.length() < 1e-9);
}

/// Friction switched on in a world made without it takes hold at the walls at once: a bead
/// sliding at 0.1 m/s on a plane under its weight, frictionless until then, slows by μ g t and
/// spins up by (5/2) μ g t / a while it slides (within 1% of those changes over 5 ms, a
/// third of the way to rolling). The bead–wall springs are laid out at the next list build;
/// a world that kept none would skip the walls' pass, or all of it.
#[test]
fn friction_switched_on_mid_run_slows_a_sliding_bead() {
    let (mu, v0, g) = (0.3, 0.1, 9.81);
    let mut beads = Beads::default();
    beads.push(
        DVec3::new(0.0, 0.0, A),
        DVec3::new(v0, 0.0, 0.0),
        DVec3::ZERO,
        D,
        DENSITY,
    );
    let effects = Effects {
        gravity: Some(DVec3::new(0.0, 0.0, -g)),
        contact: Some(contact_model(&beads, 0.5, mu)),
        friction: false,
        ..Default::default()
    };
    let mut w = world(
        beads,
        vec![Wall::plane(DVec3::ZERO, DVec3::Z)],
        effects,
        None,
    );
    // Settled onto the plane, still frictionless.
    for _ in 0..2000 {
        w.step().unwrap();
    }
    assert_eq!(w.beads.v[0].x, v0);
    let mut e = w.effects.clone();
    e.friction = true;
    w.set_effects(e);
    let t = 5e-3;
    let steps = (t / w.dt).round() as usize;
    for _ in 0..steps {
        w.step().unwrap();
    }
    let t = steps as f64 * w.dt;
    let dv = v0 - w.beads.v[0].x;
    assert!(
        rel(dv, mu * g * t) < 0.01,
        "slowed by {dv}, expected {}",
        mu * g * t
    );
    // Rolling forward along +x is a spin about +y.
    let (spin, expected) = (w.beads.w[0].y, 2.5 * mu * g * t / A);
    assert!(
        rel(spin, expected) < 0.01,
        "spin {spin}, expected {expected}"
    );
    assert!(w.energy.dissipated_friction > 0.0);
}
