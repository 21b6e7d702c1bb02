//! Hard case: the liquid jumping from dry to 100 Pa s in the middle of a run (the viewer's
//! viscosity slider dragged to the end, or further by a script).
//! Guards against: a time step chosen for the dry mill meeting a film whose explicit bound is
//! 880× smaller (an explicit integrator would blow up at once), and energy appearing at the jump.
//!
//! The world switches its lubrication to implicit and keeps the contact's step; the run stays
//! finite, every bead inside, and the energy balance closes across the jump.

use crate::common::{ls1_small_from_settled, stir};
use beadmill::dem::LubricationModel;

#[test]
fn dry_to_100_pa_s_mid_run() {
    let world = ls1_small_from_settled(&[]).unwrap();
    let dt = world.dt;
    let dry = stir(world, 0.004, 2e-4);
    assert!(dry.error.is_none());
    let mut world = dry.world;
    let mut effects = world.effects.clone();
    effects.lubrication = Some(LubricationModel {
        walls: true,
        ..LubricationModel::with_viscosity(100.0)
    });
    world.set_effects(effects);
    let (auto, why) = world.auto_dt();
    assert!(
        world.lubrication_implicit(),
        "the film is integrated implicitly"
    );
    assert_eq!(auto, dt, "the contact still sets the step: {why}");
    let wet = stir(world, 0.004, 2e-4);
    assert!(wet.error.is_none(), "{:?}", wet.error);
    assert_eq!(wet.escaped_max, 0);
    // At 100 Pa s the films' forces squeeze pairs deeper than any impact; the bound is the one
    // of the stability matrix at that viscosity: centres kept well apart (a pair at 1 d would
    // coincide).
    assert!(wet.max_overlap < 0.9, "overlap {}", wet.max_overlap);
    assert!(wet.balance < 0.02, "energy balance {}", wet.balance);
    assert!(wet.world.energy.dissipated_lubrication > 0.0);
}
