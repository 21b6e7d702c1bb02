//! The mill: every wall primitive returns a bead along its normal with the target restitution,
//! a spinning disk drags a resting bead until its contact point moves with the surface, `ls1-small`
//! reports its power with an uncertainty, no bead through a wall and a closed energy balance,
//! and the power drawn rises with speed and with viscosity.
//!
//! Sign check: with the drive torque's sign flipped (`stirrer_torque -= p.cross(fw).x` in
//! `BeadCtx::walls_of`), the sampled torque comes out negative and disagrees with the power
//! from the work the rotating walls did on the beads (a ledger summed from force · surface
//! velocity), and `ls1_small_reports_its_power_with_an_uncertainty_and_a_closed_balance` fails.

mod common;
use beadmill::dem::walls::{self, Shape, Wall};
use beadmill::dem::{Beads, Drive, Effects, Rotation};
use common::*;
use glam::DVec3;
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

#[test]
fn every_wall_primitive_rebounds_along_its_normal() {
    let disk = || Wall {
        shape: Shape::Disk {
            centre: 0.1,
            half_thickness: 0.004,
            radius: 0.035,
            holes: 6,
            hole_radius: 0.007,
            pitch_radius: 0.024,
        },
        rotating: true,
    };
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
    let disk = Wall {
        shape: Shape::Disk {
            centre: 0.0,
            half_thickness: 0.004,
            radius: 0.035,
            holes: 6,
            hole_radius: 0.007,
            pitch_radius: 0.024,
        },
        rotating: true,
    };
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

fn run(args: &[&str]) -> serde_json::Value {
    let o = Command::new(bin()).args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = args[args.iter().position(|a| *a == "--out").unwrap() + 1];
    serde_json::from_str(&std::fs::read_to_string(format!("{out}/summary.json")).unwrap()).unwrap()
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
    let window = s["steady_window"].as_array().expect("a window");
    let (t0, t1) = (window[0].as_f64().unwrap(), window[1].as_f64().unwrap());
    // The transient cut leaves at least half of the 10 revolutions.
    assert!(t1 - t0 >= 5.0 * 60.0 / 2500.0, "window {t0}..{t1}");
    let power = s["stirrer_power_W"].as_f64().unwrap();
    let se = s["stirrer_power_se_W"].as_f64().unwrap();
    assert!(power > 0.0, "the beads resist the stirrer");
    assert!(se > 0.0 && se < 0.1 * power, "{power} ± {se} W");
    assert!(s["steady"].is_boolean());
    assert_eq!(
        s["guards"]["escaped_beads_max"].as_u64(),
        Some(0),
        "a bead went through a wall"
    );
    // Two estimators of one power from two ledgers: the summary's is the work of the walls'
    // forces on the beads (Σ F · v_surface Δt, every step) over the window; the sampled
    // torque (Σ (r × F)ₓ, at the samples) times ω must agree with it within the sampling
    // noise (4 standard errors).
    // (the films' split by mechanism is left empty without a collision analysis: NaN here)
    let ts = std::fs::read_to_string(format!("{out}/timeseries.csv")).unwrap();
    let rows: Vec<Vec<f64>> = ts
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let inside: Vec<&Vec<f64>> = rows.iter().filter(|r| r[0] > t0 && r[0] <= t1).collect();
    let omega = 2500.0 * std::f64::consts::PI / 30.0;
    let sampled = inside.iter().map(|r| r[3]).sum::<f64>() / inside.len() as f64 * omega;
    assert!(
        (sampled - power).abs() < 4.0 * se,
        "sampled torque × ω {sampled} W against the work's {power} ± {se} W"
    );
    let err = s["energy_balance_error"].as_f64().unwrap();
    assert!(err <= 0.02, "energy balance error {err}");
}

/// Mean stirrer power over the second half of a run (W).
fn late_power(out: &str) -> f64 {
    // (the films' split by mechanism is left empty without a collision analysis: NaN here)
    let ts = std::fs::read_to_string(format!("{out}/timeseries.csv")).unwrap();
    let rows: Vec<Vec<f64>> = ts
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let half = &rows[rows.len() / 2..];
    half.iter().map(|r| r[4]).sum::<f64>() / half.len() as f64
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
    assert!(s["dissipated_lubrication_J"].as_f64().unwrap() > 0.0);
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
