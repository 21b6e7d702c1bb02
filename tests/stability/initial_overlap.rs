//! Hard case: beads that start overlapping, by up to 10% of a diameter.
//! Guards against: an overlapping start exploding (the stored spring energy flinging beads
//! through walls) or being silently accepted.
//!
//! Beyond `numerics.max_initial_overlap` (2% by default) the scene is refused before stepping,
//! naming the beads and the overlap. With the tolerance raised to 10%, the pair pushes itself
//! apart: every step finite, and the kinetic energy afterwards never more than the elastic energy
//! stored at the start (the dashpot only takes energy away).

use crate::common::{build, stir};

fn scene(overlap: f64) -> String {
    let d = 1.8e-3;
    let half = 0.5 * d * (1.0 - overlap);
    format!(
        r#"
name = "overlapping pair"
[run]
duration = 2e-3
sample_every = 1e-4
[material]
density = 6000.0
youngs_modulus = 5e6
poisson = 0.45
restitution = 0.5
friction = 0.3
[effects]
contact = true
friction = true
[[beads.list]]
position = [{}, 0.0, 0.0]
diameter = 1.8e-3
[[beads.list]]
position = [{half}, 0.0, 0.0]
diameter = 1.8e-3
"#,
        -half
    )
}

#[test]
fn overlaps_beyond_the_tolerance_are_refused_by_name() {
    for overlap in [0.05, 0.1] {
        let err = build(&scene(overlap), &[]).err().expect("refused");
        assert!(err.contains("beads 0 and 1 overlap by"), "{err}");
        assert!(err.contains("numerics.max_initial_overlap"), "{err}");
    }
}

#[test]
fn a_ten_percent_overlap_pushes_apart_without_creating_energy() {
    let built = build(&scene(0.1), &["numerics.max_initial_overlap=0.11"]).unwrap();
    let elastic = built.world.mechanical_energy();
    assert!(elastic > 0.0);
    let o = stir(built.world, 2e-3, 1e-4);
    assert!(o.error.is_none(), "{:?}", o.error);
    let w = &o.world;
    let gap = w.beads.x[0].distance(w.beads.x[1]) - 1.8e-3;
    assert!(gap > 0.0, "still overlapping");
    let ke = w.beads.kinetic_energy() + w.beads.rotational_energy();
    assert!(
        ke > 0.0 && ke <= elastic * (1.0 + 1e-9),
        "kinetic {ke:.4e} J vs stored {elastic:.4e} J"
    );
    // Released from rest at its deepest, the pair runs the second half of a collision: the
    // dashpot takes energy at a steady rate, so half a collision (which returns e² = 0.25 of
    // the energy) returns e = 0.5.
    assert!((ke / elastic - 0.5).abs() < 0.05, "{}", ke / elastic);
}
