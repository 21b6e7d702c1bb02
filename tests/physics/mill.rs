//! The mill: every wall primitive returns a bead along its normal with the target restitution,
//! a spinning disk drags a resting bead until its contact point moves with the surface, `ls1-small`
//! reports its power with an uncertainty, no bead through a wall and a closed energy balance,
//! and the power drawn rises with speed and with viscosity.
//!
//! The torques obey the bed's angular-momentum balance about the axis: what the stirrer gives
//! the beads leaves through the chamber's walls and gravity or stays in the bed. With the drive
//! torque's sign flipped (`stirrer_torque -= p.cross(fw).x` in `BeadCtx::walls_of`), or the
//! chamber's, or either doubled, that balance fails by the whole torque.

use crate::common::*;
use beadmill::dem::walls::{self, Shape, Wall};
use beadmill::dem::{Beads, Drive, Effects, Rotation};
use beadmill::output::{read_timeseries, Summary};
use glam::DVec3;
use std::path::Path;
use std::process::Command;

/// A bead sent at 1 m/s along −`normal` towards `wall` from `start`; returns its velocity
/// after the rebound.
fn rebound(wall: Wall, start: DVec3, normal: DVec3) -> DVec3 {
    let mut beads = Beads::default();
    beads.push(start, -normal, DVec3::ZERO, D, DENSITY);
    let effects = Effects {
        contact: Some(contact_model(&beads, 0.5, 0.0)),
        ..Default::default()
    };
    let mut w = world(beads, vec![wall.clone()], effects, None);
    let mut touched = false;
    for _ in 0..20_000 {
        w.step().unwrap();
        touched |= w.last.wall_contacts > 0;
        if touched
            && w.last.wall_contacts == 0
            && wall.query(w.beads.x[0], Rotation::default()).distance > A + 1e-5
        {
            break;
        }
    }
    assert!(touched, "never touched");
    w.beads.v[0]
}

/// A turning disk of the mill's kind (70 mm across, 8 mm thick, six 14 mm holes) at axial
/// position `centre`.
fn perforated_disk(centre: f64) -> Wall {
    Wall {
        shape: Shape::Disk {
            centre,
            half_thickness: 0.004,
            radius: 0.035,
            holes: 6,
            hole_radius: 0.007,
            pitch_radius: 0.024,
        },
        rotating: true,
    }
}

#[test]
fn every_wall_primitive_rebounds_along_its_normal() {
    let disk = || perforated_disk(0.1);
    let gap = 2e-5;
    let cases = [
        (
            "chamber cylinder",
            Wall {
                shape: Shape::CylinderInside { radius: 0.042 },
                rotating: false,
            },
            DVec3::new(0.1, 0.0, 0.042 - A - gap),
            -DVec3::Z,
        ),
        (
            "end plate",
            Wall::plane(DVec3::ZERO, DVec3::X),
            DVec3::new(A + gap, 0.01, 0.02),
            DVec3::X,
        ),
        (
            "shaft",
            Wall {
                shape: Shape::CylinderOutside { radius: 0.0125 },
                rotating: true,
            },
            DVec3::new(0.1, 0.0, 0.0125 + A + gap),
            DVec3::Z,
        ),
        (
            "disk face",
            disk(),
            DVec3::new(0.1 + 0.004 + A + gap, 0.0, 0.015),
            DVec3::X,
        ),
        // Holes sit at 0°, 60°, …: 90° is solid rim.
        (
            "disk rim",
            disk(),
            DVec3::new(0.1, 0.0, 0.035 + A + gap),
            DVec3::Z,
        ),
        // Inside the hole centred at (y, z) = (24 mm, 0), moving out towards its wall.
        (
            "hole wall",
            disk(),
            DVec3::new(0.1, 0.024 + 0.007 - A - gap, 0.0),
            -DVec3::Y,
        ),
    ];
    for (name, wall, start, normal) in cases {
        let q = wall.query(start, Rotation::default());
        assert!(
            (q.normal - normal).length() < 1e-12,
            "{name}: normal {:?}",
            q.normal
        );
        assert!(
            (q.distance - A - gap).abs() < 1e-12,
            "{name}: distance {}",
            q.distance
        );
        let v = rebound(wall, start, normal);
        let vn = v.dot(normal);
        assert!(rel(vn, 0.5) < 0.01, "{name}: rebound speed {vn}");
        assert!(
            (v - normal * vn).length() < 1e-9,
            "{name}: tangential {v:?}"
        );
    }
}

#[test]
fn a_spinning_disk_drags_a_resting_bead_to_its_surface_velocity() {
    let omega = 10.0;
    let disk = perforated_disk(0.0);
    let mut beads = Beads::default();
    // On the face at radius 15 mm, pressed onto it by gravity along −x.
    let x0 = DVec3::new(0.004 + A, 0.0, 0.015);
    beads.push(x0, DVec3::ZERO, DVec3::ZERO, D, DENSITY);
    let effects = Effects {
        gravity: Some(DVec3::new(-9.81, 0.0, 0.0)),
        contact: Some(contact_model(&beads, 0.5, 0.5)),
        friction: true,
        ..Default::default()
    };
    let mut w = world(beads, vec![disk], effects, None);
    w.drive = Drive::constant(omega);
    for _ in 0..(0.5 / w.dt) as usize {
        w.step().unwrap();
    }
    // No slip: the bead's contact point moves with the disk surface beneath it.
    let (x, v, spin) = (w.beads.x[0], w.beads.v[0], w.beads.w[0]);
    let contact_point = x - DVec3::X * A;
    let surface = DVec3::new(0.0, -omega * contact_point.z, omega * contact_point.y);
    let bead_point = v + spin.cross(-DVec3::X * A);
    assert!(
        surface.length() > 0.05,
        "the bead left the disk centre region"
    );
    assert!(
        (bead_point - surface).length() < 0.02 * surface.length(),
        "contact point {bead_point:?}, surface {surface:?}"
    );
    // Still on the face, and the disk turned many times.
    assert!(
        (x.x - (0.004 + A)).abs() < 1e-4,
        "left the face: x = {}",
        x.x
    );
    assert!(w.rotation.angle > 4.0);
}

fn run(args: &[&str]) -> Summary {
    let o = Command::new(bin()).args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = args[args.iter().position(|a| *a == "--out").unwrap() + 1];
    Summary::read(Path::new(out)).unwrap()
}

fn tmp(tag: &str) -> String {
    let d = std::env::temp_dir().join(format!("beadmill-mill-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d.to_str().unwrap().to_string()
}

#[test]
fn ls1_small_reports_its_power_with_an_uncertainty_and_a_closed_balance() {
    let out = tmp("steady");
    let s = run(&["run", "ls1-small", "--out", &out, "-q"]);
    let [t0, t1] = s.steady_window.expect("a window");
    // The transient cut leaves at least half of the 10 revolutions.
    assert!(t1 - t0 >= 5.0 * 60.0 / 2500.0, "window {t0}..{t1}");
    let power = s.stirrer_power_W.unwrap();
    let se = s.stirrer_power_se_W.unwrap();
    assert!(power > 0.0, "the beads resist the stirrer");
    assert!(se > 0.0 && se < 0.1 * power, "{power} ± {se} W");
    assert!(s.steady.is_some());
    assert_eq!(s.guards.escaped_beads_max, 0, "a bead went through a wall");
    let err = s.energy_balance_error;
    assert!(err <= 0.02, "energy balance error {err}");
}

/// The beads' angular momentum about the mill's axis (x through the origin): orbital and spin.
fn axial_momentum(b: &Beads) -> f64 {
    crate::common::axial_momentum(&b.x, &b.v, &b.w, &b.mass, &b.inv_inertia)
}

/// Gravity's torque on the beads about the axis.
fn gravity_torque(b: &Beads, g: DVec3) -> f64 {
    (0..b.len()).map(|i| b.x[i].cross(b.mass[i] * g).x).sum()
}

#[test]
fn the_stirrer_torque_balances_the_chamber_gravity_and_the_beds_angular_momentum() {
    // ls1-small, dry, from rest to 2500 rpm and on for two revolutions: the spin-up, when the
    // bed gains angular momentum, and the stirred bed. Velocity Verlet changes each bead's
    // angular momentum by exactly the trapezoid rule of its torques (x × v and Iω alike), so
    // ∫ T_stirrer dt = ∫ (T_chamber − T_gravity) dt + ΔL over the steps, T_chamber being the
    // torque the beads exert on the fixed walls, but for the pair forces: they cancel except for
    // the overlap δ between the two centres' lever arms, δ ≲ 2% of a radius against the
    // chamber's 13 mm radius, so the balance must close to 10⁻³ of the stirrer's integral.
    // A sign or a factor of two in the stirrer's or the chamber's torque breaks it by tens of
    // percent; gravity's torque is small in this full chamber (its bed barely tilts), about
    // 0.14% of the stirrer's, and its sign flipped breaks the balance by 0.28%.
    let mut world = ls1_small_from_settled(&[]).unwrap();
    let g = world.effects.gravity.expect("the mill has gravity");
    let dt = world.dt;
    world.step().unwrap();
    let torques = |w: &beadmill::dem::World| {
        (
            w.last.stirrer_torque,
            w.last.wall_torque,
            gravity_torque(&w.beads, g),
        )
    };
    let l0 = axial_momentum(&world.beads);
    let mut prev = torques(&world);
    let (mut stirrer, mut chamber, mut gravity) = (0.0, 0.0, 0.0);
    let steps = (2.0 * 60.0 / 2500.0 / dt).ceil() as usize;
    for _ in 0..steps {
        world.step().unwrap();
        let now = torques(&world);
        stirrer += 0.5 * dt * (prev.0 + now.0);
        chamber += 0.5 * dt * (prev.1 + now.1);
        gravity += 0.5 * dt * (prev.2 + now.2);
        prev = now;
    }
    let gained = axial_momentum(&world.beads) - l0;
    let residual = stirrer - (chamber - gravity + gained);
    eprintln!(
        "∫T_stirrer {stirrer:.4e}, ∫T_chamber {chamber:.4e}, ∫T_gravity {gravity:.4e}, \
         ΔL {gained:.4e} N m s; residual {:.2e} of the stirrer's",
        residual / stirrer
    );
    assert!(
        stirrer > 0.0,
        "the stirrer drives the beads: {stirrer} N m s"
    );
    assert!(
        residual.abs() < 1e-3 * stirrer,
        "∫T_stirrer {stirrer:.4e} against ∫T_chamber {chamber:.4e} − ∫T_gravity {gravity:.4e} + \
         ΔL {gained:.4e} N m s: off by {residual:.3e}"
    );
}

/// Mean stirrer power over the second half of a run (W).
fn late_power(out: &str) -> f64 {
    let rows = read_timeseries(&Path::new(out).join("timeseries.csv")).unwrap();
    let half = &rows[rows.len() / 2..];
    half.iter().map(|r| r.stirrer_power).sum::<f64>() / half.len() as f64
}

#[test]
fn power_rises_with_speed() {
    let mut last = 0.0;
    for rpm in [1000, 2500, 4000] {
        let out = tmp(&format!("rpm{rpm}"));
        run(&[
            "run",
            "ls1-small",
            "--out",
            &out,
            "-q",
            "--set",
            "run.duration=0.12",
            "--set",
            &format!("stirrer.rpm={rpm}"),
        ]);
        let p = late_power(&out);
        assert!(p > last, "{rpm} rpm draws {p} W, not more than {last} W");
        last = p;
    }
}

#[test]
fn power_rises_with_viscosity() {
    // A smaller mill (600 beads) keeps the wet run, at its 0.7 µs lubrication step, short.
    let common = [
        "-q",
        "--set",
        "geometry.scale=0.2",
        "--set",
        "beads.count=600",
        "--set",
        "run.duration=0.03",
        "--set",
        "beads.settle=0.005",
    ];
    let dry = tmp("dry");
    let wet = tmp("wet");
    let mut a = vec!["run", "ls1-small", "--out", &dry];
    a.extend(common);
    run(&a);
    let mut b = vec![
        "run",
        "ls1-small",
        "--out",
        &wet,
        "--set",
        "effects.lubrication.viscosity=1.0",
    ];
    b.extend(common);
    let s = run(&b);
    assert!(s.dissipated_lubrication_J > 0.0);
    let (pd, pw) = (late_power(&dry), late_power(&wet));
    assert!(pw > pd, "wet {pw} W vs dry {pd} W");
}

#[test]
fn the_mill_geometry_has_the_documented_free_volume() {
    // geometry.md: chamber 1.108 l − shaft 0.098 l − disks 0.097 l ≈ 0.913 l.
    let w = walls::ls1(1.0);
    let v = beadmill::scene::free_volume(
        &w,
        (
            DVec3::new(0.0, -0.042, -0.042),
            DVec3::new(0.2, 0.042, 0.042),
        ),
    );
    assert!(rel(v, 0.913e-3) < 0.01, "free volume {v} m³");
}
