//! Restitution and contact duration of the clipped spring–dashpot (physics.md §1): a head-on
//! collision of two beads (no friction, lubrication or gravity) must rebound with the target e
//! within 1%, and the force must act for the analytic duration of the clipped oscillator. That
//! analytic solution is itself checked against a direct numerical integration of the clipped
//! equation of motion.
//!
//! Sign check: with the dashpot sign flipped in `contact::contact` (`+ c.gn * vn`), the beads
//! gain energy and the measured e exceeds 1, so `restitution_matches_target` fails.

use crate::common::*;
use beadmill::dem::{contact, Beads, Effects};
use glam::DVec3;

/// Collides two beads head-on at closing speed `u`; returns (measured e, measured force
/// duration, analytic force duration of the clipped oscillator).
///
/// The duration is measured between interpolated crossings: the start where the overlap δ
/// crosses 0, the end where the trial force k_n δ − γ_n v_n crosses 0.
fn collide(e: f64, u: f64) -> (f64, f64, f64) {
    let mut beads = Beads::default();
    beads.push(
        DVec3::new(-A - 1.3e-5, 0.0, 0.0),
        DVec3::new(0.5 * u, 0.0, 0.0),
        DVec3::ZERO,
        D,
        DENSITY,
    );
    beads.push(
        DVec3::new(A + 1.3e-5, 0.0, 0.0),
        DVec3::new(-0.5 * u, 0.0, 0.0),
        DVec3::ZERO,
        D,
        DENSITY,
    );
    let cm = contact_model(&beads, e, 0.0);
    let m_eff = 0.5 * beads.mass[0];
    let co = cm.pair(A, A, beads.mass[0], beads.mass[1]);
    let expected_duration = cm.contact_duration(co.kn, m_eff);
    let effects = Effects {
        contact: Some(cm),
        ..Default::default()
    };
    let mut w = world(beads, vec![], effects, None);
    let state = |w: &beadmill::dem::World| {
        let delta = 2.0 * A - (w.beads.x[1].x - w.beads.x[0].x);
        let vn = w.beads.v[0].x - w.beads.v[1].x; // (v_i − v_j)·n with n from 1 to 0 = −x
        (w.time, delta, co.kn * delta + co.gn * vn)
    };
    let (mut t_start, mut t_end) = (None, None);
    let mut prev = state(&w);
    for _ in 0..100_000 {
        w.step().unwrap();
        let cur = state(&w);
        if t_start.is_none() && prev.1 <= 0.0 && cur.1 > 0.0 {
            t_start = Some(prev.0 + (cur.0 - prev.0) * (0.0 - prev.1) / (cur.1 - prev.1));
        }
        if t_start.is_some() && t_end.is_none() && prev.2 > 0.0 && cur.2 <= 0.0 {
            t_end = Some(prev.0 + (cur.0 - prev.0) * prev.2 / (prev.2 - cur.2));
        }
        prev = cur;
        if t_end.is_some() && cur.1 < -1e-5 {
            break;
        }
    }
    let u_after = w.beads.v[1].x - w.beads.v[0].x;
    (
        u_after / u,
        t_end.unwrap() - t_start.unwrap(),
        expected_duration,
    )
}

#[test]
fn restitution_matches_target() {
    for e in [0.2, 0.5, 0.9] {
        let (measured, _, _) = collide(e, 1.0);
        assert!(
            rel(measured, e) < 0.01,
            "target e = {e}, measured {measured}"
        );
    }
}

#[test]
fn contact_duration_matches_clipped_oscillator() {
    for e in [0.2, 0.5, 0.9] {
        let (_, duration, expected) = collide(e, 1.0);
        assert!(
            rel(duration, expected) < 0.01,
            "e = {e}: force acted {duration:e} s, expected {expected:e} s"
        );
    }
}

#[test]
fn restitution_is_independent_of_impact_speed() {
    // Linear springs: e does not depend on the speed.
    for u in [0.1, 3.0] {
        let (measured, _, _) = collide(0.5, u);
        assert!(rel(measured, 0.5) < 0.01, "u = {u}: e = {measured}");
    }
}

#[test]
fn clipped_solution_is_consistent() {
    // The damping ratio solved for e reproduces e, and without clipping the closed form
    // ζ = −ln e / √(π² + ln² e) would give a larger e once clipped.
    for e in [0.14, 0.2, 0.5, 0.9, 0.99] {
        let z = contact::damping_ratio_for_restitution(e);
        assert!((contact::clipped_contact(z).0 - e).abs() < 1e-9);
        let z_closed = -f64::ln(e) / (std::f64::consts::PI.powi(2) + f64::ln(e).powi(2)).sqrt();
        assert!(contact::clipped_contact(z_closed).0 > e);
        assert!(z > z_closed);
    }
    assert_eq!(contact::damping_ratio_for_restitution(1.0), 0.0);
}

/// The clipped oscillator integrated directly, independently of `contact::clipped_contact`'s
/// closed form: ẍ = −x − 2ζẋ (units of √(m*/k), closing speed 1) from x = 0, ẋ = 1, by RK4 at
/// 10⁻⁵ of the period, until the force x + 2ζẋ reaches zero (located by linear interpolation).
/// Returns (restitution −ẋ at the end, duration).
fn clipped_by_integration(zeta: f64) -> (f64, f64) {
    let acc = |x: f64, v: f64| -x - 2.0 * zeta * v;
    let h = 1e-5;
    let (mut t, mut x, mut v) = (0.0, 0.0, 1.0);
    loop {
        let (k1x, k1v) = (v, acc(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x, v + h * k3v));
        let xn = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        let vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        let (f0, f1) = (x + 2.0 * zeta * v, xn + 2.0 * zeta * vn);
        if t > 0.0 && f1 <= 0.0 {
            let s = f0 / (f0 - f1);
            return (-(v + s * (vn - v)), t + s * h);
        }
        (t, x, v) = (t + h, xn, vn);
    }
}

#[test]
fn the_clipped_closed_form_matches_a_direct_integration() {
    for e in [0.14, 0.2, 0.5, 0.9, 0.99] {
        let zeta = contact::damping_ratio_for_restitution(e);
        let (e_num, t_num) = clipped_by_integration(zeta);
        let (e_cf, t_cf) = contact::clipped_contact(zeta);
        // Interpolating the end within one step of 10⁻⁵ leaves errors of order 10⁻⁹.
        assert!(
            (e_num - e_cf).abs() < 1e-6,
            "ζ = {zeta}: e {e_num} against {e_cf}"
        );
        assert!(
            (t_num - t_cf).abs() < 1e-6,
            "ζ = {zeta}: duration {t_num} against {t_cf}"
        );
    }
}
