//! Scenes that cannot run are refused before any step: the message names the file, the key
//! (and line where TOML gives it), the exit code is non-zero and `--out` stays empty.
//! One test per class of scene.md "Bad input".

use crate::common::bin;
use std::process::Command;

const GOOD: &str = r#"name = "small box"
[run]
duration = 2e-3
sample_every = 1e-3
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
[beads]
diameter = 1.8e-3
count = 50
[geometry]
kind = "box"
min = [0.0, 0.0, 0.0]
max = [0.01, 0.01, 0.02]
"#;

/// Runs `beadmill run` on `scene` with `args`; asserts failure, that stderr names `key`
/// (and `line`, if given), and that the output folder was not created. Returns stderr.
fn refused(scene: &str, args: &[&str], key: &str, line: Option<usize>) -> String {
    let dir = tempdir();
    let path = dir.join("scene.toml");
    std::fs::write(&path, scene).unwrap();
    let out = dir.join("out");
    let o = Command::new(bin())
        .arg("run")
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .args(args)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success(), "accepted: {err}");
    assert!(err.contains("scene.toml"), "no file named in: {err}");
    assert!(err.contains(key), "key `{key}` not named in: {err}");
    if let Some(l) = line {
        assert!(
            err.contains(&format!("scene.toml:{l}:")),
            "line {l} not named in: {err}"
        );
    }
    assert!(!out.exists(), "--out was created");
    err
}

fn tempdir() -> std::path::PathBuf {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static N: AtomicUsize = AtomicUsize::new(0);
    let d = std::env::temp_dir().join(format!(
        "beadmill-bad-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn the_good_scene_runs() {
    let dir = tempdir();
    let path = dir.join("scene.toml");
    std::fs::write(&path, GOOD).unwrap();
    let o = Command::new(bin())
        .arg("run")
        .arg(&path)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("out/summary.json").exists());
}

#[test]
fn unknown_key() {
    let s = GOOD.replace(
        "friction = true\n[beads]",
        "friction = true\nlubricaton = 1.0\n[beads]",
    );
    let e = refused(&s, &[], "effects.lubricaton", Some(15));
    assert!(e.contains("unknown field"));
}

#[test]
fn wrong_type() {
    let s = GOOD.replace("duration = 2e-3", "duration = \"long\"");
    refused(&s, &[], "run.duration", Some(3));
}

#[test]
fn non_positive_size() {
    refused(
        &GOOD.replace("diameter = 1.8e-3", "diameter = -1.8e-3"),
        &[],
        "beads.diameter",
        Some(16),
    );
    refused(
        &GOOD.replace("density = 6000.0", "density = 0.0"),
        &[],
        "material.density",
        Some(6),
    );
    refused(
        GOOD,
        &["--set", "geometry.max=[0.01, -0.01, 0.02]"],
        "geometry.max",
        None,
    );
}

#[test]
fn not_a_number() {
    refused(
        &GOOD.replace("restitution = 0.5", "restitution = nan"),
        &[],
        "material.restitution",
        Some(9),
    );
    refused(GOOD, &["--set", "run.duration=inf"], "run.duration", None);
    // Zero is a value here (one skin for all); below it, or not finite, is not.
    for bad in ["-1", "nan", "inf"] {
        refused(
            GOOD,
            &["--set", &format!("numerics.skin_steps={bad}")],
            "numerics.skin_steps",
            None,
        );
    }
}

#[test]
fn overlapping_beads() {
    let s = GOOD.replace(
        "diameter = 1.8e-3\ncount = 50\n",
        "[[beads.list]]\nposition = [0.005, 0.005, 0.005]\ndiameter = 1.8e-3\n\
         [[beads.list]]\nposition = [0.006, 0.005, 0.005]\ndiameter = 1.8e-3\n",
    );
    let e = refused(&s, &[], "beads.list", None);
    assert!(e.contains("beads 0 and 1 overlap"), "{e}");
}

#[test]
fn bead_outside_the_walls() {
    let s = GOOD.replace(
        "diameter = 1.8e-3\ncount = 50\n",
        "[[beads.list]]\nposition = [0.005, 0.005, -0.003]\ndiameter = 1.8e-3\n",
    );
    let e = refused(&s, &[], "beads.list", None);
    assert!(e.contains("outside wall"), "{e}");
}

#[test]
fn fill_that_cannot_fit() {
    let e = refused(
        &GOOD.replace("count = 50", "count = 5000"),
        &[],
        "beads.count",
        Some(17),
    );
    assert!(e.contains("cannot fit"), "{e}");
}

#[test]
fn time_step_above_the_bound() {
    let e = refused(
        &GOOD.replace("duration = 2e-3", "duration = 2e-3\ndt = 1e-4"),
        &[],
        "run.dt",
        Some(4),
    );
    assert!(e.contains("stability bound"), "{e}");
}

#[test]
fn misspelt_override() {
    let e = refused(
        GOOD,
        &["--set", "effects.lubrication.viscosty=0.5"],
        "viscosty",
        None,
    );
    assert!(e.contains("unknown field"), "{e}");
    refused(
        GOOD,
        &["--set", "material.density.x=1"],
        "material.density",
        None,
    );
    refused(GOOD, &["--set", "run.duration"], "run.duration", None);
}

#[test]
fn unknown_scene_or_preset() {
    let dir = tempdir();
    let o = Command::new(bin())
        .args(["run", "no-such-preset", "--out"])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("no-such-preset") && err.contains("box-settle"),
        "{err}"
    );
    assert!(!dir.join("out").exists());
}

#[test]
fn a_wall_material_that_cannot_be() {
    let e = refused(
        GOOD,
        &[
            "--set",
            "walls.material.kn=1e4",
            "--set",
            "walls.material.youngs_modulus=1e8",
        ],
        "walls.material.kn",
        None,
    );
    assert!(e.contains("not both"), "{e}");
    refused(
        GOOD,
        &["--set", "walls.material.kn=-1"],
        "walls.material.kn",
        None,
    );
    refused(
        GOOD,
        &["--set", "walls.material.restitution=0.05"],
        "walls.material.restitution",
        None,
    );
    refused(
        GOOD,
        &["--set", "walls.material.poisson=0.7"],
        "walls.material.poisson",
        None,
    );
    let mill = include_str!("../../assets/scenes/ls1-small.toml");
    refused(mill, &["--set", "stirrer.ramp=-1"], "stirrer.ramp", None);
}

/// A bead that sinks through a wall too soft to carry it stops the run mid-way: the message
/// names the bead, the wall and the fixes; the last good state, the samples up to it and a
/// summary that says it did not complete are kept; beads.csv is not written.
#[test]
fn a_bead_through_a_wall_stops_the_run_with_its_state_kept() {
    // One bead resting on a plane whose contact (0.01 N/m) cannot carry its weight (1.8e-4 N:
    // it would need an overlap of 18 mm): its centre crosses the plane within about 14 ms.
    let scene = r#"name = "a bead on a wall too soft"
[run]
duration = 0.03
sample_every = 1e-3
[material]
density = 6000.0
youngs_modulus = 5e6
poisson = 0.45
restitution = 0.5
[effects]
gravity = [0.0, 0.0, -9.81]
contact = true
[walls.material]
kn = 0.01
[[geometry.planes]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
[[beads.list]]
position = [0.0, 0.0, 0.9e-3]
diameter = 1.8e-3
"#;
    let dir = tempdir();
    let path = dir.join("scene.toml");
    std::fs::write(&path, scene).unwrap();
    let out = dir.join("out");
    let o = Command::new(bin())
        .args(["run", "-q"])
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success(), "completed: {err}");
    for want in [
        "bead 0",
        "inside wall 0 (the plane through (0.0000, 0.0000, 0.0000) m facing (0.00, 0.00, 1.00))",
        "walls.material.kn",
        "effects.lubrication.walls",
    ] {
        assert!(err.contains(want), "`{want}` not in: {err}");
    }
    assert!(out.join("last-good.state").exists());
    assert!(!out.join("beads.csv").exists());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["completed"], false);
    assert!(s["stopped_by"].as_str().unwrap().contains("inside wall 0"));
    assert_eq!(s["guards"]["beads_in_walls"], 1);
    let t = s["simulated_time"].as_f64().unwrap();
    assert!(t > 0.005 && t < 0.03, "stopped at {t} s");
    let rows = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    assert!(rows.lines().count() > 5);
}

/// `render` with frames closer in simulated time than a step (they would repeat a state) is
/// refused before it settles or writes anything, with the smallest `--speed` that works.
#[cfg(feature = "gui")]
#[test]
fn render_frames_closer_than_a_step() {
    let dir = tempdir();
    let path = dir.join("scene.toml");
    std::fs::write(&path, GOOD).unwrap();
    let out = dir.join("frames");
    // The box's step is microseconds; 1e-7 s of simulated time per second of video at 30 fps
    // puts 3.3e-9 s between frames.
    let o = Command::new(bin())
        .args([
            "render",
            path.to_str().unwrap(),
            "--speed",
            "1e-7",
            "-q",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "render ran: {err}");
    assert!(
        err.contains("less than the time step") && err.contains("use --speed"),
        "{err}"
    );
    assert!(!out.exists(), "{} was created", out.display());
}

/// The films' outer cut-off must lie above the inner one and below half the radii sum (where
/// the near-contact forms lose meaning): beyond either end it is refused naming the key; inside
/// it runs.
#[test]
fn an_outer_cut_off_beyond_its_range_is_refused() {
    let wet = format!("{GOOD}[effects.lubrication]\nviscosity = 0.01\nouter_cutoff = 0.05\n");
    for outer in ["0.5", "0.0005"] {
        let err = refused(
            &wet,
            &[
                "--set",
                &format!("effects.lubrication.outer_cutoff={outer}"),
            ],
            "effects.lubrication.outer_cutoff",
            None,
        );
        assert!(
            err.contains("must lie between inner_cutoff (0.001) and 0.5"),
            "{err}"
        );
    }
    let dir = tempdir();
    let path = dir.join("scene.toml");
    std::fs::write(&path, &wet).unwrap();
    let o = Command::new(bin())
        .args(["check"])
        .arg(&path)
        .args(["--set", "effects.lubrication.outer_cutoff=0.49"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
