//! What `beadmill check` prints of a built scene: its effects, the time step and every bound
//! on it (from `dem::stability`), the films' integrator, the contacts' stiffness and time, the
//! fill, the neighbour range and the memory.

use super::{free_volume, Built, Scene, SceneSource};
use crate::dem::stability;
use std::fmt::Write as _;

/// The report, a line per item.
pub fn check_report(sc: &Scene, source: &SceneSource, built: &Built) -> String {
    let w = &built.world;
    let mut out = String::new();
    // Writing into a String cannot fail.
    macro_rules! put {
        ($($arg:tt)*) => {{
            let _ = writeln!(out, $($arg)*);
        }};
    }
    put!("scene      {} ({})", sc.name, source.origin);
    put!("beads      {}", w.beads.len());
    match sc.numerics.backend() {
        super::Backend::Cpu => put!("backend    cpu"),
        super::Backend::Gpu => put!(
            "backend    gpu (the wgpu compute stepper: films explicit unless \"implicit\" is asked, \
             no analysis; docs/gpu.md)"
        ),
    }
    put!("walls      {}", w.walls.len());
    put!(
        "effects    {}",
        w.effects.names(!w.walls.is_empty()).join(", ")
    );
    for n in &built.notes {
        put!("note       {n}");
    }
    match (&built.dt_bound, built.dt_auto) {
        (Some(b), true) => put!("dt         {:.4e} s (auto, set by {})", w.dt, b.describe()),
        (None, true) => put!(
            "dt         {:.4e} s (auto: no force law bounds it; sample_every / 10)",
            w.dt
        ),
        (_, false) => put!("dt         {:.4e} s (from the scene)", w.dt),
    }
    for b in &built.bounds {
        put!("  bound    {:.4e} s  {}", b.dt(), b.describe());
    }
    if w.effects.lubrication.is_some() {
        let lub = stability::explicit_lubrication_bound(
            &w.beads,
            !w.walls.is_empty(),
            &w.effects,
            &w.numerics,
        );
        match (w.lubrication_implicit(), lub) {
            (true, Some(b)) => put!(
                "lubrication implicit (every film of a step solved together); explicitly it would \
                 need dt ≤ {:.4e} s",
                b.dt()
            ),
            (true, None) => put!("lubrication implicit (every film of a step solved together)"),
            (false, _) => put!("lubrication explicit (within its bound above)"),
        }
    }
    if let (Some(cm), false, false) = (&w.effects.contact, w.walls.is_empty(), w.beads.is_empty()) {
        let (a, m) = stability::lightest(&w.beads);
        let pair = cm.coeffs_raw(0.5 * a, 0.5 * m, false);
        let wall = cm.coeffs_raw(a, m, true);
        let (tp, tw) = (
            cm.oscillator_period_half(pair.kn, 0.5 * m, false),
            cm.oscillator_period_half(wall.kn, m, true),
        );
        let own = sc
            .walls
            .as_ref()
            .and_then(|x| x.material.as_ref())
            .is_some();
        put!(
            "contacts   bead–bead k_n = {:.4e} N/m, t_c = {tp:.4e} s; bead–wall ({}) k_n = {:.4e} N/m, \
             t_c = {tw:.4e} s, μ = {}: the {} contact sets the contact bound",
            pair.kn,
            if own { "[walls.material]" } else { "the beads' material, rigid wall" },
            wall.kn,
            wall.mu,
            if tw < tp { "wall" } else { "bead–bead" }
        );
    }
    if w.walls.iter().any(|x| x.rotating) {
        let rpm = crate::dem::drive::RAD_PER_S_PER_RPM;
        put!(
            "rotating   up to {:.0} rpm (now {:.0} rpm), last change at t = {} s",
            w.drive.max_omega() / rpm,
            w.drive.omega_at(0.0) / rpm,
            w.drive.last_change()
        );
    }
    if let Some(region) = sc.fill_region() {
        let free = free_volume(&w.walls, region);
        let solid: f64 = w
            .beads
            .radius
            .iter()
            .map(|a| 4.0 / 3.0 * std::f64::consts::PI * a * a * a)
            .sum();
        put!(
            "fill       {:.4} l free volume, {:.4} l of beads: solid fraction {:.3}; settle {} s before t = 0",
            free * 1e3,
            solid * 1e3,
            solid / free,
            built.settle
        );
    }
    let steps = (sc.run.duration / w.dt).ceil();
    put!("steps      {steps:.0} for {} s simulated", sc.run.duration);
    let skin = if w.numerics.skin_steps > 0.0 {
        format!(
            "(s_i + s_j)/2, each bead's skin s = {:.4e} m + 2 x {} steps x dt x its speed at the \
             build, at most {:.4e} m",
            w.skin(),
            w.numerics.skin_steps,
            w.skin_cap()
        )
    } else {
        format!("skin, skin = {:.4e} m", w.skin())
    };
    put!(
        "neighbours pairs listed when r < (a_i + a_j)(1 + {}) + {skin}; {} pairs now",
        w.interaction_range_factor(),
        w.neighbour_pairs()
    );
    let n = w.beads.len();
    put!(
        "order      {}",
        match w.numerics.spatial_order {
            Some(true) =>
                "beads renumbered into the neighbour cells' order at every list build".to_string(),
            Some(false) => "beads kept in id order".to_string(),
            None if n < crate::dem::world::REORDER_MIN_BEADS => format!(
                "beads kept in id order ({n} beads, under {} for spatial order)",
                crate::dem::world::REORDER_MIN_BEADS
            ),
            None => format!(
                "beads renumbered into the neighbour cells' order once a bead moves faster than \
                 {:.3} m/s (half the skin in {} steps: the list rebuilt often) or mixing has \
                 scrambled them",
                w.frequent_build_speed(),
                crate::dem::world::FREQUENT_BUILDS
            ),
        }
    );
    let per_bead = 6 * 24 + 4 * 8;
    let per_pair = 4 + 4 + 24 + 24 + if w.effects.friction { 24 } else { 0 };
    let bytes = w.beads.len() * per_bead + w.neighbour_pairs() * per_pair;
    put!(
        "memory     about {:.1} MiB (state and neighbour list)",
        bytes as f64 / (1024.0 * 1024.0)
    );
    out
}
