//! Hard case: a bead pinched between a disk's rim and the chamber wall.
//! Guards against: a bead squeezed between a rotating and a fixed surface (two walls at
//! once) being pushed through either, or spinning up without bound.
//!
//! The LS1 mill is scaled so that the rim–wall gap is 0.99 bead diameters (scale 0.2546): one
//! bead sits in that gap under the first disk, pressed by both surfaces (1% overlap, within the
//! start tolerance), and the disk turns at 4000 rpm. The bead must stay
//! in the gap, the run finite, the overlap small, and friction must drag it round.

use crate::common::{build, stir};

#[test]
fn a_bead_in_the_rim_gap_at_4000_rpm() {
    let s = 0.99 * 1.8e-3 / 0.007;
    let (r_disk, r_chamber) = (0.035 * s, 0.042 * s);
    let z = -0.5 * (r_disk + r_chamber);
    let scene = format!(
        r#"
name = "pinched bead"
[run]
duration = 0.02
sample_every = 1e-4
[material]
density = 6000.0
youngs_modulus = 5e6
poisson = 0.45
restitution = 0.5
friction = 0.3
[effects]
gravity = [0.0, 0.0, -9.81]
contact = true
friction = true
[[beads.list]]
position = [{x}, 0.0, {z}]
diameter = 1.8e-3
[geometry]
kind = "ls1"
scale = {s}
[stirrer]
rpm = 4000.0
"#,
        x = 0.02 * s
    );
    let built = build(&scene, &[]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(built.world.beads.len(), 1);
    let o = stir(built.world, 0.02, 1e-4);
    assert!(o.error.is_none(), "{:?}", o.error);
    assert_eq!(o.escaped_max, 0);
    assert!(o.max_overlap < 0.2, "overlap {}", o.max_overlap);
    let b = &o.world.beads;
    let rho = b.x[0].y.hypot(b.x[0].z);
    assert!(rho > r_disk && rho < r_chamber, "left the gap: ρ = {rho}");
    let speed = b.v[0].length();
    let tip = 4000.0 * std::f64::consts::PI / 30.0 * r_disk;
    assert!(speed > 0.01 && speed < tip, "speed {speed} (tip {tip})");
}
