//! Hard case: the stirrer jumping from rest to 4000 rpm in one step.
//! Guards against: the disks' first sweep through a resting bed launching beads through the
//! chamber or trapping them inside the disks, and a time step that was fine at rest tunnelling
//! at speed (the step is checked against the schedule's top speed up front).

use crate::common::{build, settled_ls1_small, stir};

#[test]
fn rest_to_4000_rpm_in_one_step() {
    let text = beadmill::scene::presets::find("ls1-small").unwrap().text;
    assert!(text.contains("rpm = 2500.0"));
    let scene = text.replace("rpm = 2500.0", "schedule = [[0.0, 0.0], [0.002, 4000.0]]");
    let mut world = build(&scene, &[]).unwrap().world;
    world.restore(settled_ls1_small()).unwrap();
    assert_eq!(world.drive.omega_at(0.001), 0.0);
    let o = stir(world, 0.012, 2e-4);
    assert!(o.error.is_none(), "{:?}", o.error);
    assert_eq!(o.escaped_max, 0, "beads outside the walls");
    assert!(o.max_overlap < 0.5, "overlap {}", o.max_overlap);
    assert!(o.balance < 0.02, "energy balance {}", o.balance);
    assert!(o.world.last.stirrer_torque > 0.0);
}

/// At 40,000 rpm the disk tips outrun the contact's step: the automatic step is lowered until a
/// tip moves a fifth of a bead radius per step (the same rule the viewer applies when the speed
/// changes), and a `run.dt` above it is refused with the bound named.
#[test]
fn a_speed_whose_disks_would_outrun_the_step_lowers_it_or_is_refused() {
    let world = build("ls1-small", &["stirrer.rpm=40000"]).unwrap().world;
    let omega = 40000.0 * std::f64::consts::PI / 30.0;
    let tip = omega * world.rotating_reach();
    let expected = 0.2 * world.beads.min_radius() / tip;
    assert!(
        expected < 6.26e-6,
        "the tips must outrun the contact's 6.27 µs step: {expected:e} s"
    );
    assert!(
        (world.dt - expected).abs() <= 1e-12 * expected,
        "dt {:e} s against a fifth of a radius at {tip} m/s: {expected:e} s",
        world.dt
    );
    assert_eq!(
        world.auto_dt().0,
        world.dt,
        "the viewer's rule is the scene's"
    );
    let e = build("ls1-small", &["stirrer.rpm=40000", "run.dt=5e-6"])
        .err()
        .expect("a step above the bound is refused");
    assert!(e.contains("run.dt") && e.contains("rotating walls"), "{e}");
}
