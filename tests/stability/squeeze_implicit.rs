//! Hard case: the squeeze film at 100 Pa s, integrated implicitly at the contact's time step.
//! Guards against: an implicit lubrication that is stable but wrong — stopping the beads too
//! early or too late — and one that creates energy.
//!
//! Two beads close head-on at 10 m/s through a 100 Pa s film (no contact force, so only the film
//! stops them), and are looked at after 50 µs (8 contact steps: the implicit films damp a mode
//! of exponent x ≈ 3 per step by 0.2 where e^{−x} is 0.05, so the closing speed is below 1e-3
//! of its start only after some 5 steps; the gap it still travels then is below 0.1 µm). The implicit path at dt = 6.27 µs (the contact's step for this material, 880×
//! the explicit bound of 7.1 ns) must stop them at the same gap as the explicit path at
//! dt = 2 ns, within 2%, and both close to the analytic stopping gap of
//! m* u₀ = ∫ η X11A(h) dh.

use crate::common::build;

const SCENE: &str = r#"
name = "squeeze at 100 Pa s"
[run]
duration = 5e-5
sample_every = 1e-5
[material]
density = 6000.0
restitution = 0.5
[effects.lubrication]
viscosity = 100.0
[[beads.list]]
position = [-0.95e-3, 0.0, 0.0]
velocity = [5.0, 0.0, 0.0]
diameter = 1.8e-3
[[beads.list]]
position = [0.95e-3, 0.0, 0.0]
velocity = [-5.0, 0.0, 0.0]
diameter = 1.8e-3
"#;

fn stopping_gap(dt: f64, integrator: &str) -> (f64, f64) {
    let built = build(
        SCENE,
        &[
            &format!("run.dt={dt:e}"),
            &format!("numerics.lubrication=\"{integrator}\""),
        ],
    )
    .unwrap();
    let mut w = built.world;
    assert_eq!(w.lubrication_implicit(), integrator == "implicit");
    let e0 = w.beads.kinetic_energy();
    while w.time < 5e-5 {
        w.step().unwrap();
    }
    let gap = w.beads.x[0].distance(w.beads.x[1]) - 1.8e-3;
    let speed = (w.beads.v[0] - w.beads.v[1]).length();
    assert!(
        speed < 1e-3 * 10.0,
        "{integrator}: still closing at {speed} m/s"
    );
    // Energy only leaves: what the ledger took is what the beads lost.
    let lost = e0 - w.beads.kinetic_energy();
    assert!(
        (lost - w.energy.dissipated_lubrication).abs() < 1e-6 * e0,
        "{integrator}: ledger"
    );
    (gap, lost)
}

#[test]
fn implicit_at_the_contact_step_stops_where_explicit_at_2_ns_does() {
    let (implicit, _) = stopping_gap(6.2668e-6, "implicit");
    let (explicit, _) = stopping_gap(2e-9, "explicit");
    assert!(
        (implicit - explicit).abs() < 0.02 * explicit,
        "stopping gap: implicit {implicit:.4e} m, explicit {explicit:.4e} m"
    );
    // The analytic stop: m* u₀ = η ∫_{h_s}^{h_out} X11A(h) dh for equal beads,
    // X11A = 6πa (a/(4h) + (9/40) ln(a/h)) (ξ = h/a).
    let (a, eta, u0) = (0.9e-3f64, 100.0, 10.0);
    let m_red = 0.5 * 6000.0 * 4.0 / 3.0 * std::f64::consts::PI * a.powi(3);
    let h_out = 0.05 * 2.0 * a;
    let prim = |h: f64| {
        6.0 * std::f64::consts::PI * a * (a / 4.0 * h.ln() + 0.225 * (h * (a / h).ln() + h))
    };
    let (mut lo, mut hi) = (1e-9, h_out);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if eta * (prim(h_out) - prim(mid)) > m_red * u0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    assert!(
        (explicit - lo).abs() < 0.01 * lo,
        "explicit {explicit:.4e} vs analytic {lo:.4e}"
    );
}
