//! Hard case: a bead whose state has become infinite (a velocity overflowed by a step far above
//! the stability bound, or set so from the library).
//! Guards against: the neighbour build looking for a cell size that fits an infinite extent
//! (it never ends), or the bead passing silently into the outputs.
//!
//! The step that moves it to infinity is reported as non-finite, naming the bead, and the beads
//! that stay finite are listed as before.

use crate::common::contact_model;
use beadmill::dem::{Beads, Effects, Numerics, StepError, World};
use glam::DVec3;

#[test]
fn a_bead_flung_to_infinity_is_reported_by_the_step() {
    let mut beads = Beads::default();
    for k in 0..3 {
        let x = DVec3::new(1.9e-3 * k as f64, 0.0, 0.0);
        beads.push(x, DVec3::ZERO, DVec3::ZERO, 1.8e-3, 6000.0);
    }
    let effects = Effects {
        contact: Some(contact_model(&beads, 0.5, 0.0)),
        ..Default::default()
    };
    let mut w = World::new(beads, vec![], effects, Numerics::default(), 1e-6);
    w.step().unwrap();
    let pairs = w.neighbour_pairs();
    assert_eq!(pairs, 2, "the chain's two neighbours are listed");
    // Infinite, so the bead has moved further than any skin: the list is rebuilt this step.
    w.beads.v[2] = DVec3::new(f64::INFINITY, 0.0, 0.0);
    match w.step() {
        Err(StepError::NonFinite { bead: 2, .. }) => {}
        other => panic!("expected bead 2 reported as non-finite, got {other:?}"),
    }
    assert_eq!(w.neighbour_pairs(), 1, "beads 0 and 1 stay listed");
}
