//! Hard case: a bead launched at 50 m/s at a wall.
//! Guards against: a bead passing through a wall because its contact is too soft for the
//! impact (with the paper's 5 MPa beads it would overlap by more than a diameter).
//!
//! With the paper's material the scene is refused before stepping, and the message names the
//! stiffness that would hold. With that stiffness the bead rebounds at e × 50 m/s, its centre
//! never reaching the wall, the overlap under a quarter of a diameter.

use crate::common::{build, stir};

const LAUNCH: &str =
    "beads.list=[{position=[0.0,0.0,2.0e-3],velocity=[0.0,0.0,-50.0],diameter=1.8e-3}]";

#[test]
fn a_50_m_per_s_impact_on_soft_beads_is_refused_naming_the_fix() {
    let err = build("wall-impact", &[LAUNCH]).err().expect("refused");
    assert!(
        err.contains("moves at 50 m/s") && err.contains("pass through"),
        "{err}"
    );
    assert!(err.contains("material.youngs_modulus ≥"), "{err}");
}

#[test]
fn with_the_named_stiffness_the_bead_rebounds_outside_the_wall() {
    let built = build(
        "wall-impact",
        &[
            LAUNCH,
            "material.characteristic_velocity=50",
            "material.youngs_modulus=2.2e9",
            "effects.friction=false",
        ],
    )
    .unwrap();
    let o = stir(built.world, 2e-4, 1e-7);
    assert!(o.error.is_none(), "{:?}", o.error);
    assert_eq!(o.escaped_max, 0);
    assert!(o.max_overlap < 0.25, "overlap {}", o.max_overlap);
    let v = o.world.beads.v[0];
    assert!((v.z - 25.0).abs() < 0.5, "rebound {v}");
}
