//! Pairwise lubrication (physics.md §2): reference forces from the assembled resistance
//! matrix, and invariants 1–6, including unequal beads (λ ∈ [0.5, 2]).
//!
//! Sign checks: with the squeeze term's sign flipped in `lubrication::pair`
//! (`n * (xa * un)` → `-n * (xa * un)`), the reference comparison, invariant 1 (approach opposes
//! the motion), invariant 4 (dissipation ≥ 0) and the squeeze trajectory all fail; with the
//! YB coupling flipped (`- n.cross(wi) * yb11` → `+`), the reference, invariant 1
//! (co-rotation), 3 and 5 fail.

use crate::common::*;
use beadmill::dem::lubrication::{self, PairFactors};
use beadmill::dem::{Beads, Effects};
use beadmill::rng::SplitMix64;
use glam::DVec3;
use std::f64::consts::PI;

fn close(a: DVec3, b: DVec3, tol: f64, scale: f64) -> bool {
    (a - b).length() <= tol * scale.max(1e-300)
}

/// Forces on bead i at `xi` (radius a) from bead j at `xj` (radius b), through the kernel.
#[allow(clippy::too_many_arguments)]
fn lub(
    a: f64,
    b: f64,
    xi: DVec3,
    xj: DVec3,
    eta: f64,
    vi: DVec3,
    vj: DVec3,
    wi: DVec3,
    wj: DVec3,
) -> lubrication::LubOut {
    lub_clamped(0.001, a, b, xi, xj, eta, vi, vj, wi, wj)
}

/// The same with inner cut-off `inner` × (a + b).
#[allow(clippy::too_many_arguments)]
fn lub_clamped(
    inner: f64,
    a: f64,
    b: f64,
    xi: DVec3,
    xj: DVec3,
    eta: f64,
    vi: DVec3,
    vj: DVec3,
    wi: DVec3,
    wj: DVec3,
) -> lubrication::LubOut {
    let d = xi - xj;
    let r = d.length();
    let n = d / r;
    let h = r - a - b;
    lubrication::pair(
        &PairFactors::new(a, b),
        eta,
        h,
        inner * (a + b),
        a,
        b,
        n,
        vi,
        vj,
        wi,
        wj,
    )
}

#[test]
fn matches_reference_forces_from_the_resistance_matrix() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/reference/lubrication.json"
    ))
    .unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let v = |c: &serde_json::Value, k: &str| {
        let a = c[k].as_array().unwrap();
        DVec3::new(
            a[0].as_f64().unwrap(),
            a[1].as_f64().unwrap(),
            a[2].as_f64().unwrap(),
        )
    };
    let cases = json["cases"].as_array().unwrap();
    assert!(cases.len() >= 5);
    for c in cases {
        let (a, b, eta) = (
            c["a"].as_f64().unwrap(),
            c["b"].as_f64().unwrap(),
            c["eta"].as_f64().unwrap(),
        );
        let h_in = c["h_in"].as_f64().unwrap();
        // The reference labels 1 = i, 2 = j; the kernel wants n from j to i.
        let (x1, x2) = (v(c, "x1"), v(c, "x2"));
        let d = x1 - x2;
        let r = d.length();
        let out = lubrication::pair(
            &PairFactors::new(a, b),
            eta,
            r - a - b,
            h_in,
            a,
            b,
            d / r,
            v(c, "v1"),
            v(c, "v2"),
            v(c, "w1"),
            v(c, "w2"),
        );
        let (f1, t1, t2) = (v(c, "f1"), v(c, "t1"), v(c, "t2"));
        assert!(
            close(out.force_i, f1, 1e-9, f1.length()),
            "force {:?} vs {:?}",
            out.force_i,
            f1
        );
        assert!(close(-out.force_i, v(c, "f2"), 1e-9, f1.length()));
        assert!(
            close(out.torque_i, t1, 1e-9, t1.length()),
            "torque i {:?} vs {:?}",
            out.torque_i,
            t1
        );
        assert!(
            close(out.torque_j, t2, 1e-9, t2.length()),
            "torque j {:?} vs {:?}",
            out.torque_j,
            t2
        );
    }
}

#[test]
fn invariant1_equal_bead_closed_forms() {
    let (a, eta, u) = (A, 0.8, 0.3);
    for xi in [0.002, 0.01, 0.05] {
        let h = xi * a;
        let l = (1.0 / xi).ln();
        let xi_ = DVec3::ZERO;
        let xj = DVec3::new(2.0 * a + h, 0.0, 0.0); // n = −x
                                                    // Pure approach: i moves towards j.
        let o = lub(
            a,
            a,
            xi_,
            xj,
            eta,
            DVec3::new(u, 0.0, 0.0),
            DVec3::ZERO,
            DVec3::ZERO,
            DVec3::ZERO,
        );
        let expect = 6.0 * PI * eta * a * (1.0 / (4.0 * xi) + 9.0 / 40.0 * l) * u;
        assert!(rel(o.force_i.length(), expect) < 1e-12);
        assert!(o.force_i.x < 0.0, "the squeeze force opposes the approach");
        // Pure sliding.
        let o = lub(
            a,
            a,
            xi_,
            xj,
            eta,
            DVec3::new(0.0, u, 0.0),
            DVec3::ZERO,
            DVec3::ZERO,
            DVec3::ZERO,
        );
        assert!(rel(o.force_i.length(), PI * eta * a * l * u) < 1e-12);
        assert!(o.force_i.y < 0.0);
        // Co-rotation, beads at rest.
        let w = DVec3::new(0.0, 0.0, 40.0);
        let o = lub(a, a, xi_, xj, eta, DVec3::ZERO, DVec3::ZERO, w, w);
        assert!(close(
            o.torque_i,
            -2.0 * PI * eta * a.powi(3) * l * w,
            1e-12,
            o.torque_i.length()
        ));
        assert!(close(
            o.torque_j,
            -2.0 * PI * eta * a.powi(3) * l * w,
            1e-12,
            o.torque_j.length()
        ));
        assert!(rel(o.force_i.length(), 2.0 * PI * eta * a * a * l * w.length()) < 1e-12);
        // Counter-rotation: torque −(6/5)πηa³ L ω_i, no force.
        let o = lub(a, a, xi_, xj, eta, DVec3::ZERO, DVec3::ZERO, w, -w);
        assert!(close(
            o.torque_i,
            -1.2 * PI * eta * a.powi(3) * l * w,
            1e-12,
            o.torque_i.length()
        ));
        assert!(o.force_i.length() < 1e-12 * (PI * eta * a * a * l * w.length()));
    }
}

/// Random pair: radii with λ ∈ [0.5, 2], gap in [h_in/2, h_out], random direction and motion.
fn random_pair(rng: &mut SplitMix64) -> (f64, f64, DVec3, DVec3, [DVec3; 4]) {
    let a = A;
    let b = a * rng.range(0.5, 2.0);
    let dir = loop {
        let d = DVec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        );
        if d.length() > 0.1 && d.length() < 1.0 {
            break d.normalize();
        }
    };
    let h = (a + b) * rng.range(0.0005, 0.05);
    let xi = DVec3::new(rng.range(-1e-3, 1e-3), 0.0, 0.0);
    let xj = xi - dir * (a + b + h);
    let mut r = || {
        DVec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        )
    };
    let m = [r(), r(), r() * 500.0, r() * 500.0];
    (a, b, xi, xj, m)
}

#[test]
fn invariant2_forces_cancel_in_the_world() {
    let mut rng = SplitMix64::new(11);
    for _ in 0..200 {
        let (a, b, xi, xj, [vi, vj, wi, wj]) = random_pair(&mut rng);
        let mut beads = Beads::default();
        beads.push(xi, vi, wi, 2.0 * a, DENSITY);
        beads.push(xj, vj, wj, 2.0 * b, DENSITY);
        let effects = Effects {
            lubrication: Some(lubrication(0.5)),
            ..Default::default()
        };
        let w = world(beads, vec![], effects, None);
        let (f0, f1) = (w.beads.f[0], w.beads.f[1]);
        assert!(f0.length() > 0.0);
        assert!((f0 + f1).length() <= 1e-14 * f0.length(), "{f0:?} + {f1:?}");
        // The same pair through the kernel directly.
        let o = lub(a, b, xi, xj, 0.5, vi, vj, wi, wj);
        assert!(close(f0, o.force_i, 1e-12, f0.length()));
    }
}

/// Size of the lubrication response to a rigid-body motion, relative to the response when
/// bead i alone moves with its share of that motion.
fn rigid_residual(lam: f64, h_over_a: f64, rng: &mut SplitMix64) -> f64 {
    let (a, b) = (A, A * lam);
    let dir = DVec3::new(
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
    )
    .normalize();
    let xi = DVec3::new(1e-3, -2e-3, 5e-4);
    let xj = xi - dir * (a + b + h_over_a * a);
    let vel = DVec3::new(
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
    );
    let omega = DVec3::new(
        rng.range(-300.0, 300.0),
        rng.range(-300.0, 300.0),
        rng.range(-300.0, 300.0),
    );
    let (vi, vj) = (vel + omega.cross(xi), vel + omega.cross(xj));
    // The resistance functions themselves, not the clamp: an inner cut-off far below h.
    let rigid = lub_clamped(1e-9, a, b, xi, xj, 1.0, vi, vj, omega, omega);
    let alone = lub_clamped(
        1e-9,
        a,
        b,
        xi,
        xj,
        1.0,
        vi - vj,
        DVec3::ZERO,
        omega,
        DVec3::ZERO,
    );
    let f = rigid.force_i.length() / alone.force_i.length();
    let torque_scale = alone.torque_i.length().max(alone.torque_j.length());
    let t = rigid.torque_i.length().max(rigid.torque_j.length()) / torque_scale;
    f.max(t)
}

#[test]
fn invariant3_rigid_body_motion_gives_almost_nothing() {
    let mut rng = SplitMix64::new(3);
    for lam in [0.5, 0.8, 1.0, 1.5, 2.0] {
        for _ in 0..20 {
            let near = rigid_residual(lam, 0.001, &mut rng.clone());
            let far = rigid_residual(lam, 0.01, &mut rng);
            assert!(near < 4e-3, "λ = {lam}: residual {near} at h = 0.001 a");
            // O((h/a) L): a tenfold smaller gap shrinks it at least fourfold.
            assert!(
                near < 0.25 * far,
                "λ = {lam}: {near} at h = 0.001 a vs {far} at 0.01 a"
            );
        }
    }
}

#[test]
fn invariant4_dissipation_is_never_negative() {
    let mut rng = SplitMix64::new(5);
    for _ in 0..20_000 {
        let (a, b, xi, xj, [vi, vj, wi, wj]) = random_pair(&mut rng);
        let o = lub(a, b, xi, xj, 1.0, vi, vj, wi, wj);
        let p = -(o.force_i.dot(vi) - o.force_i.dot(vj) + o.torque_i.dot(wi) + o.torque_j.dot(wj));
        let scale = o.force_i.length() * (vi - vj).length()
            + o.torque_i.length() * wi.length()
            + o.torque_j.length() * wj.length();
        assert!(p >= -1e-12 * scale, "dissipation {p} < 0");
        assert!((p - o.power).abs() <= 1e-9 * scale);
    }
}

#[test]
fn invariant5_unequal_reduces_to_equal_and_labels_swap() {
    let mut rng = SplitMix64::new(9);
    for _ in 0..500 {
        let (a, b, xi, xj, [vi, vj, wi, wj]) = random_pair(&mut rng);
        // Swapping the labels: bead j computed as "i" feels −F_i and the torques swap.
        let o = lub(a, b, xi, xj, 1.0, vi, vj, wi, wj);
        let s = lub(b, a, xj, xi, 1.0, vj, vi, wj, wi);
        let sc = o.force_i.length();
        assert!(
            close(s.force_i, -o.force_i, 1e-10, sc),
            "{:?} vs {:?}",
            s.force_i,
            -o.force_i
        );
        assert!(close(s.torque_i, o.torque_j, 1e-10, o.torque_j.length()));
        assert!(close(s.torque_j, o.torque_i, 1e-10, o.torque_i.length()));
        // λ → 1: a pair of radii a and a(1 + ε) approaches the equal-bead law.
        let eq = lub(
            a,
            a,
            xi,
            xi - (xi - xj).normalize() * (2.0 * a + 0.01 * a),
            1.0,
            vi,
            vj,
            wi,
            wj,
        );
        let near = lub(
            a,
            a * (1.0 + 1e-7),
            xi,
            xi - (xi - xj).normalize() * (2.0 * a + 1e-7 * a + 0.01 * a),
            1.0,
            vi,
            vj,
            wi,
            wj,
        );
        assert!(close(near.force_i, eq.force_i, 1e-5, eq.force_i.length()));
        assert!(close(
            near.torque_i,
            eq.torque_i,
            1e-5,
            eq.torque_i.length()
        ));
    }
}

#[test]
fn wall_squeeze_matches_its_closed_form() {
    let (a, eta, u) = (A, 0.3, 0.2);
    for h_over_a in [0.002, 0.02, 0.08] {
        let h = h_over_a * a;
        let o = lubrication::wall(
            eta,
            h,
            0.002 * a,
            a,
            DVec3::Z,
            DVec3::new(0.0, 0.0, -u),
            DVec3::ZERO,
            DVec3::ZERO,
            1.0,
        );
        let r = 1.0 / h_over_a;
        let expect = 6.0 * PI * eta * a * (r + 0.2 * r.ln()) * u;
        assert!(rel(o.force_i.z, expect) < 1e-12 && o.force_i.z > 0.0);
        assert!(o.power > 0.0);
    }
}

/// Analytic stopping gap of a squeeze: ∫_{h_s}^{h0} η X11A(h) dh = m* u0, for X11A at
/// ξ = 2h/(a+b), by bisection on the closed-form integral.
fn stopping_gap(a: f64, b: f64, eta: f64, m_eff: f64, h0: f64, u0: f64) -> f64 {
    let p = PairFactors::new(a, b);
    let c = 0.5 * (a + b); // ξ = h/c
                           // ∫ X dh = xa_sing c ln h − xa_log (h ln(h/c) − h)   (X = xa_sing c/h + xa_log ln(c/h))
    let prim = |h: f64| p.xa_sing * c * h.ln() - p.xa_log * (h * (h / c).ln() - h);
    let target = m_eff * u0 / eta;
    let (mut lo, mut hi) = (1e-12 * c, h0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if prim(h0) - prim(mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Two beads of radii a and λa closing head-on at 0.05 m/s from a gap of 0.04 (a + b), with
/// the viscosity that stops them at 0.005 (a + b): the beads, η and the analytic stopping gap.
fn squeeze_pair(lam: f64) -> (Beads, f64, f64) {
    let (a, b) = (A, A * lam);
    let h0 = 0.04 * (a + b);
    let u0 = 0.05;
    let mut beads = Beads::default();
    beads.push(
        DVec3::ZERO,
        DVec3::new(u0, 0.0, 0.0),
        DVec3::ZERO,
        2.0 * a,
        DENSITY,
    );
    beads.push(
        DVec3::new(a + b + h0, 0.0, 0.0),
        DVec3::ZERO,
        DVec3::ZERO,
        2.0 * b,
        DENSITY,
    );
    let m_eff = beads.mass[0] * beads.mass[1] / (beads.mass[0] + beads.mass[1]);
    let target_gap = 0.005 * (a + b);
    let p = PairFactors::new(a, b);
    let c = 0.5 * (a + b);
    let prim = |h: f64| p.xa_sing * c * h.ln() - p.xa_log * (h * (h / c).ln() - h);
    let eta = m_eff * u0 / (prim(h0) - prim(target_gap));
    let expected = stopping_gap(a, b, eta, m_eff, h0, u0);
    assert!(rel(expected, target_gap) < 1e-9);
    (beads, eta, expected)
}

/// Where the pair of [`squeeze_pair`] stops closing, and its analytic stopping gap: with
/// explicit films at a twentieth of their bound, or implicit ones at a step that covers 2% of
/// the starting gap (the pair closes tenfold within a few steps).
fn squeeze_stop(lam: f64, implicit: bool) -> (f64, f64) {
    use beadmill::dem::LubricationIntegrator;
    let (beads, eta, expected) = squeeze_pair(lam);
    let effects = Effects {
        lubrication: Some(lubrication(eta)),
        ..Default::default()
    };
    let mut w = world(beads, vec![], effects, None);
    if implicit {
        w.numerics.lubrication = LubricationIntegrator::Implicit;
        let e = w.effects.clone();
        w.set_effects(e);
        assert!(w.lubrication_implicit());
        w.dt = 0.02 * 0.04 * (A + A * lam) / 0.05;
    } else {
        w.dt /= 20.0;
    }
    let u0 = w.beads.v[0].x - w.beads.v[1].x;
    let mut last = f64::INFINITY;
    for _ in 0..2_000_000 {
        w.step().unwrap();
        last = w.beads.x[1].x - w.beads.x[0].x - A - A * lam;
        if w.beads.v[0].x - w.beads.v[1].x <= 1e-4 * u0 {
            break;
        }
    }
    (last, expected)
}

#[test]
fn invariant6_squeeze_trajectory_stops_at_the_analytic_gap() {
    for lam in [1.0, 0.5, 2.0] {
        let (last, expected) = squeeze_stop(lam, false);
        assert!(
            rel(last, expected) < 0.01,
            "λ = {lam}: stopped at {last:e}, analytic {expected:e}"
        );
    }
}

/// The implicit films take each pair's own squeeze resistance: beads of radii a and λa stop at
/// the analytic gap of their λ within 2% (as the wall film below). With equal beads' X11A (its
/// 1/ξ factor 2λ²/(1 + λ)³ is 0.148 at λ = 0.5 against 0.25) the λ = 0.5 pair stops at 2.4
/// times the gap: it fails.
#[test]
fn unequal_beads_squeeze_implicitly_to_their_analytic_gap() {
    for lam in [0.5, 2.0] {
        let (last, expected) = squeeze_stop(lam, true);
        assert!(
            rel(last, expected) < 0.02,
            "λ = {lam}: stopped at {last:e}, analytic {expected:e}"
        );
    }
}

/// The implicit films take each pair's own shear and rotational resistance: two beads of radii
/// a and a/2 at a gap of 0.01 (a + b), sliding past each other at 5 cm/s with spins of
/// 300 rad/s about two axes, under a film that changes their sliding by more than half of it
/// in the run's 400 steps, end (implicitly, at the explicit films' own step) where the explicit
/// films take them: every velocity within 1% of the sliding speed and every spin within 1% of
/// the spins'.
#[test]
fn unequal_beads_slide_and_spin_implicitly_as_explicitly() {
    use beadmill::dem::LubricationIntegrator;
    let (a, b) = (A, 0.5 * A);
    let run = |integrator| {
        let mut beads = Beads::default();
        beads.push(
            DVec3::ZERO,
            DVec3::new(0.0, 0.05, 0.0),
            DVec3::new(0.0, 0.0, 300.0),
            2.0 * a,
            DENSITY,
        );
        beads.push(
            DVec3::new(1.01 * (a + b), 0.0, 0.0),
            DVec3::ZERO,
            DVec3::new(0.0, 300.0, 0.0),
            2.0 * b,
            DENSITY,
        );
        let effects = Effects {
            lubrication: Some(lubrication(0.3)),
            ..Default::default()
        };
        let mut w = world(beads, vec![], effects, None);
        w.numerics.lubrication = integrator;
        let e = w.effects.clone();
        w.set_effects(e);
        assert_eq!(
            w.lubrication_implicit(),
            integrator == LubricationIntegrator::Implicit
        );
        for _ in 0..400 {
            w.step().unwrap();
        }
        w.beads
    };
    let (explicit, implicit) = (
        run(LubricationIntegrator::Explicit),
        run(LubricationIntegrator::Implicit),
    );
    let sliding = (explicit.v[0] - explicit.v[1]).y;
    assert!(
        (0.05 - sliding).abs() > 0.5 * 0.05,
        "sliding at {sliding} m/s"
    );
    for k in 0..2 {
        let dv = (implicit.v[k] - explicit.v[k]).length() / 0.05;
        let dw = (implicit.w[k] - explicit.w[k]).length() / 300.0;
        assert!(
            dv < 0.01 && dw < 0.01,
            "bead {k}: velocity {dv:e}, spin {dw:e}"
        );
    }
}

/// Explicitly at a twentieth of its bound, and implicitly at a step that covers 2% of the
/// starting gap (the bead closes tenfold within a few steps): both stop at the analytic gap.
#[test]
fn wall_squeeze_trajectory_stops_at_the_analytic_gap() {
    use beadmill::dem::{LubricationIntegrator, Wall};
    // Bead–wall film: m du/dt = −η 6πa (a/h + ln(a/h)/5) u, so
    // ∫_{h_s}^{h0} 6πa (a/h + ln(a/h)/5) dh = m u0 / η.
    let (a, h0, u0) = (A, 0.08 * A, 0.05);
    let prim = |h: f64| 6.0 * PI * a * (a * h.ln() - 0.2 * (h * (h / a).ln() - h));
    for (integrator, tolerance) in [
        (LubricationIntegrator::Explicit, 0.01),
        (LubricationIntegrator::Implicit, 0.02),
    ] {
        let mut beads = Beads::default();
        beads.push(
            DVec3::new(0.0, 0.0, a + h0),
            DVec3::new(0.0, 0.0, -u0),
            DVec3::ZERO,
            D,
            DENSITY,
        );
        let m = beads.mass[0];
        let target = 0.01 * a;
        let eta = m * u0 / (prim(h0) - prim(target));
        let lm = beadmill::dem::LubricationModel {
            walls: true,
            ..lubrication(eta)
        };
        let effects = Effects {
            lubrication: Some(lm),
            ..Default::default()
        };
        let mut w = world(
            beads,
            vec![Wall::plane(DVec3::ZERO, DVec3::Z)],
            effects,
            None,
        );
        w.numerics.lubrication = integrator;
        let e = w.effects.clone();
        w.set_effects(e);
        assert_eq!(
            w.lubrication_implicit(),
            integrator == LubricationIntegrator::Implicit
        );
        if w.lubrication_implicit() {
            w.dt = 0.02 * h0 / u0;
        } else {
            w.dt /= 20.0;
        }
        for _ in 0..2_000_000 {
            w.step().unwrap();
            if w.beads.v[0].z >= -1e-4 * u0 {
                break;
            }
        }
        let gap = w.beads.x[0].z - a;
        assert!(
            rel(gap, target) < tolerance,
            "{integrator:?}: stopped at {gap:e}, analytic {target:e}"
        );
        assert!(w.energy.dissipated_lubrication > 0.0);
    }
}

/// Without the logarithmic terms only the leading squeeze term is left: a pair sliding past
/// each other at a fixed gap keeps its relative tangential velocity and spin (explicitly and
/// implicitly integrated alike), while with them the film brakes the sliding; an approaching
/// pair meets X11A's leading term alone, less than the full function.
#[test]
fn without_log_terms_only_the_leading_squeeze_term_acts() {
    let p = PairFactors::new(A, A).with_log_weight(0.0);
    let (h, h_in, eta) = (0.02 * A, 0.002 * A, 0.5);
    let slide = lubrication::pair(
        &p,
        eta,
        h,
        h_in,
        A,
        A,
        DVec3::Z,
        DVec3::new(0.1, 0.0, 0.0),
        DVec3::ZERO,
        DVec3::new(0.0, 30.0, 0.0),
        DVec3::ZERO,
    );
    assert_eq!(slide.force_i, DVec3::ZERO);
    assert_eq!(slide.torque_i, DVec3::ZERO);
    assert_eq!(slide.torque_j, DVec3::ZERO);
    let squeeze = |p: &PairFactors| {
        lubrication::pair(
            p,
            eta,
            h,
            h_in,
            A,
            A,
            DVec3::Z,
            DVec3::new(0.0, 0.0, -0.1),
            DVec3::ZERO,
            DVec3::ZERO,
            DVec3::ZERO,
        )
        .force_i
        .z
    };
    let xi = 2.0 * h / (2.0 * A);
    let leading = eta * PairFactors::new(A, A).xa_sing / xi * 0.1;
    assert!(rel(squeeze(&p), leading) < 1e-12);
    // At h = 0.02 a the log term adds 7% for equal beads.
    assert!(squeeze(&PairFactors::new(A, A)) > 1.05 * leading);

    for integrator in [
        beadmill::dem::LubricationIntegrator::Explicit,
        beadmill::dem::LubricationIntegrator::Implicit,
    ] {
        let slip_after = |log_terms: bool| {
            let mut beads = Beads::default();
            let gap = 0.02 * A;
            beads.push(
                DVec3::ZERO,
                DVec3::new(0.05, 0.0, 0.0),
                DVec3::ZERO,
                D,
                DENSITY,
            );
            beads.push(
                DVec3::new(0.0, 0.0, D + gap),
                DVec3::new(-0.05, 0.0, 0.0),
                DVec3::ZERO,
                D,
                DENSITY,
            );
            let effects = Effects {
                lubrication: Some(beadmill::dem::LubricationModel {
                    log_terms,
                    ..lubrication(1.0)
                }),
                ..Default::default()
            };
            let mut w = world(beads, vec![], effects, Some(1e-7));
            w.numerics.lubrication = integrator;
            let e = w.effects.clone();
            w.set_effects(e);
            for _ in 0..200 {
                w.step().unwrap();
            }
            (w.beads.v[0].x - w.beads.v[1].x, w.beads.w[0].length())
        };
        let (kept, spin) = slip_after(false);
        // (The squeeze term alone acts as the sliding tilts the normal: a 1e-7 effect here.)
        assert!(
            rel(kept, 0.1) < 1e-5 && spin == 0.0,
            "{integrator:?}: {kept} {spin}"
        );
        let (braked, spin) = slip_after(true);
        assert!(
            braked < 0.99 * 0.1 && spin > 0.0,
            "{integrator:?}: {braked} {spin}"
        );
    }
}

/// Two beads sliding past each other through their film, from outside it to outside it again,
/// at 1 Pa s and 1 m/s: the film pushes them apart as they approach, pulls as they part and
/// brakes the sliding (by 30% here), while the line of centres turns through the pass. Implicit
/// films at the contact's step (6.27 µs) must leave the pair as explicit films at a fortieth of
/// their own bound do: the change of the relative velocity within 1% (0.46% measured), the
/// energy the film takes within 1%. Holding the line of centres at the step's start instead of
/// its middle misses the rate at which the sliding opens the gap (u_t² Δt / 2r): 2.0%, and the
/// pair leaves with 13% too little deflection.
#[test]
fn a_pair_sliding_through_its_film_leaves_it_as_with_explicit_films() {
    let (u, g0, eta) = (1.0, 0.004 * D, 1.0);
    let s0 = 0.7e-3;
    let pass = |integrator: beadmill::dem::LubricationIntegrator, dt: f64| {
        let mut beads = Beads::default();
        beads.push(
            DVec3::new(-s0, 0.0, 0.0),
            DVec3::new(0.5 * u, 0.0, 0.0),
            DVec3::ZERO,
            D,
            DENSITY,
        );
        beads.push(
            DVec3::new(s0, 0.0, D + g0),
            DVec3::new(-0.5 * u, 0.0, 0.0),
            DVec3::ZERO,
            D,
            DENSITY,
        );
        let effects = Effects {
            lubrication: Some(lubrication(eta)),
            ..Default::default()
        };
        let mut w = world(beads, vec![], effects, Some(dt));
        w.numerics.lubrication = integrator;
        let e = w.effects.clone();
        w.set_effects(e);
        let e0 = w.beads.kinetic_energy();
        let steps = (4.0 * s0 / u / dt).ceil() as usize;
        for _ in 0..steps {
            w.step().unwrap();
        }
        let gap = (w.beads.x[1] - w.beads.x[0]).length() - D;
        assert!(
            gap > 0.05 * D,
            "the pair has not left its film: gap {gap:e}"
        );
        (
            w.beads.v[0] - w.beads.v[1],
            e0 - w.beads.kinetic_energy() - w.beads.rotational_energy(),
        )
    };
    let (v_ref, lost_ref) = pass(beadmill::dem::LubricationIntegrator::Explicit, 1.8e-8);
    let (v, lost) = pass(beadmill::dem::LubricationIntegrator::Implicit, 6.2668e-6);
    let incoming = DVec3::new(u, 0.0, 0.0);
    let change = (v_ref - incoming).length();
    // The film must matter here: it changes the relative velocity by several percent.
    assert!(change > 0.03 * u, "film too weak to test: {change:e}");
    assert!(
        (v - v_ref).length() < 0.01 * change,
        "relative velocity {v:?}, explicit {v_ref:?} (change {change:e})"
    );
    assert!(
        rel(lost, lost_ref) < 0.01,
        "energy lost {lost:e}, explicit {lost_ref:e}"
    );
}
