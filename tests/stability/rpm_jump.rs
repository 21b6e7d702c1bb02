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
