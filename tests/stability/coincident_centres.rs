//! Hard case: two beads with coincident centres.
//! Guards against: a division by a zero distance (a NaN normal) propagating silently.
//!
//! A scene with them is refused before stepping (they overlap by 100%). Built directly in the
//! library (no validation), the world steps finitely: the pair's normal falls back to a fixed
//! axis, the beads are pushed apart along it, and the guard counts the event.

use crate::common::{build, contact_model};
use beadmill::dem::{Beads, Effects, Numerics, World};
use glam::DVec3;

#[test]
fn a_scene_with_coincident_centres_is_refused() {
    let scene = r#"
name = "coincident"
[run]
duration = 1e-3
sample_every = 1e-4
[material]
density = 6000.0
kn = 1000.0
restitution = 0.5
[effects]
contact = true
[[beads.list]]
position = [0.0, 0.0, 0.0]
diameter = 1.8e-3
[[beads.list]]
position = [0.0, 0.0, 0.0]
diameter = 1.8e-3
"#;
    let err = build(scene, &[]).err().expect("refused");
    assert!(err.contains("beads 0 and 1 overlap by 100.000%"), "{err}");
}

#[test]
fn coincident_centres_in_the_library_stay_finite_and_are_counted() {
    let mut beads = Beads::default();
    for _ in 0..2 {
        beads.push(DVec3::ZERO, DVec3::ZERO, DVec3::ZERO, 1.8e-3, 6000.0);
    }
    let effects = Effects {
        contact: Some(contact_model(&beads, 0.5, 0.0)),
        ..Default::default()
    };
    let mut w = World::new(beads, vec![], effects, Numerics::default(), 1e-6);
    for _ in 0..2000 {
        w.step().expect("finite");
    }
    assert!(w.guards.coincident_centres >= 1);
    let (a, b) = (w.beads.x[0], w.beads.x[1]);
    assert!(a.is_finite() && b.is_finite());
    assert!(a.distance(b) > 0.0, "never pushed apart");
}
