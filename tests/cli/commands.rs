//! The command line as a user meets it: presets, check, every preset running through `run`
//! with the documented outputs, `--set` switching an effect on, and determinism.

use crate::common::{beadmill, bin};
use std::path::{Path, PathBuf};

fn tempdir(tag: &str) -> PathBuf {
    crate::common::fresh_dir("cli", tag)
}

fn run_to(scene: &str, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["run", scene, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let (ok, _, err) = beadmill(&args);
    assert!(ok, "{scene}: {err}");
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn presets_are_listed_with_a_line_each() {
    let (ok, out, _) = beadmill(&["presets"]);
    assert!(ok);
    for p in [
        "two-beads",
        "wall-impact",
        "box-settle",
        "ls1-small",
        "ls1",
        "drum",
    ] {
        let line = out
            .lines()
            .find(|l| l.starts_with(p))
            .unwrap_or_else(|| panic!("{p} missing"));
        assert!(line.len() > p.len() + 10, "no description for {p}");
    }
}

#[test]
fn check_prints_effects_dt_and_bound() {
    let (ok, out, err) = beadmill(&["check", "two-beads"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("effects    contact, friction, lubrication"),
        "{out}"
    );
    assert!(out.contains("(auto, set by contact"), "{out}");
    assert!(out.contains("lubrication: 2 m*/(z c)"), "{out}");
    assert!(out.contains("memory"));
    let (_, out, _) = beadmill(&[
        "check",
        "two-beads",
        "--set",
        "effects.lubrication.viscosity=100",
    ]);
    // 100 Pa s: the films go implicit and the contact still sets the step.
    assert!(out.contains("(auto, set by contact"), "{out}");
    assert!(out.contains("lubrication implicit"), "{out}");
    let (_, out, _) = beadmill(&[
        "check",
        "two-beads",
        "--set",
        "effects.lubrication.viscosity=100",
        "--set",
        "numerics.lubrication=\"explicit\"",
    ]);
    assert!(out.contains("(auto, set by lubrication"), "{out}");
}

#[test]
fn every_preset_runs_and_writes_its_outputs() {
    let dir = tempdir("presets");
    for (p, extra) in [
        ("two-beads", vec![]),
        ("wall-impact", vec![]),
        (
            "box-settle",
            vec!["--set", "run.duration=0.005", "--set", "beads.count=800"],
        ),
        ("ls1-small", vec!["--set", "run.duration=0.005"]),
        ("drum", vec!["--set", "run.duration=0.005"]),
        (
            "ls1",
            vec![
                "--set",
                "run.duration=2e-4",
                "--set",
                "run.sample_every=5e-5",
                "--set",
                "beads.settle=1e-3",
            ],
        ),
    ] {
        let out = dir.join(p);
        let s = run_to(p, &out, &extra);
        for k in [
            "beads",
            "steps",
            "dt",
            "simulated_time",
            "wall_time_s",
            "particle_steps_per_s",
            "effects",
            "steady_window",
            "stirrer_torque_Nm",
            "stirrer_power_W",
            "energy_balance_error",
            "stages",
        ] {
            assert!(s.get(k).is_some(), "{p}: summary lacks {k}");
        }
        assert!(s["steps"].as_u64().unwrap() > 0);
        assert!(
            s["energy_balance_error"].as_f64().unwrap() < 0.02,
            "{p}: {}",
            s["energy_balance_error"]
        );
        let ts = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
        let header = ts.lines().next().unwrap();
        assert!(header.starts_with(
            "t,kinetic_energy,rotational_energy,stirrer_torque,stirrer_power,wall_torque,contacts,\
             lubricated_pairs,work_stirrer,dissipated_contact,dissipated_friction,dissipated_lubrication"
        ));
        assert!(ts.lines().count() > 3);
        let beads = std::fs::read_to_string(out.join("beads.csv")).unwrap();
        assert!(beads.starts_with("id,x,y,z,vx,vy,vz,wx,wy,wz,diameter\n"));
        assert_eq!(
            beads.lines().count() - 1,
            s["beads"].as_u64().unwrap() as usize
        );
        // No temporary files left behind.
        for f in std::fs::read_dir(&out).unwrap() {
            let name = f.unwrap().file_name().into_string().unwrap();
            assert!(!name.starts_with('.'), "left {name}");
        }
    }
}

#[test]
fn set_switches_lubrication_on_in_a_dry_scene() {
    let dir = tempdir("set");
    let s = run_to(
        "box-settle",
        &dir.join("wet"),
        &[
            "--set",
            "run.duration=0.002",
            "--set",
            "beads.count=300",
            "--set",
            "effects.lubrication.viscosity=0.5",
        ],
    );
    let effects: Vec<&str> = s["effects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e.as_str().unwrap())
        .collect();
    assert!(effects.contains(&"lubrication"), "{effects:?}");
    let dry = run_to(
        "box-settle",
        &dir.join("dry"),
        &["--set", "run.duration=0.002", "--set", "beads.count=300"],
    );
    let effects: Vec<&str> = dry["effects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e.as_str().unwrap())
        .collect();
    assert!(!effects.contains(&"lubrication"));
}

#[test]
fn same_seed_same_result_for_any_thread_count() {
    let dir = tempdir("det");
    let args = [
        "--set",
        "run.duration=0.01",
        "--set",
        "beads.count=1500",
        "--set",
        "effects.lubrication.viscosity=0.1",
    ];
    let mut a = args.to_vec();
    a.extend(["--threads", "2"]);
    run_to("box-settle", &dir.join("a"), &a);
    run_to("box-settle", &dir.join("b"), &a);
    let mut c = args.to_vec();
    c.extend(["--threads", "1"]);
    run_to("box-settle", &dir.join("c"), &c);
    let read = |d: &str| std::fs::read_to_string(dir.join(d).join("beads.csv")).unwrap();
    assert_eq!(read("a"), read("b"), "same seed, same threads");
    assert_eq!(read("a"), read("c"), "one thread and two agree");
    let mut d = args.to_vec();
    d.extend(["--set", "run.seed=2"]);
    run_to("box-settle", &dir.join("d"), &d);
    assert_ne!(read("a"), read("d"), "another seed, another packing");
}

/// `--beads N` scales a filled scene to N beads at the same solid fraction (the geometry's
/// lengths × (N/count)^(1/3)); `--set beads.count` keeps the geometry and changes the fill.
#[test]
fn beads_flag_keeps_the_solid_fraction() {
    let fraction = |out: &str| -> f64 {
        let line = out
            .lines()
            .find(|l| l.starts_with("fill"))
            .expect("fill line");
        let k = line.find("solid fraction ").unwrap() + "solid fraction ".len();
        line[k..].split(';').next().unwrap().trim().parse().unwrap()
    };
    let (ok, full, err) = beadmill(&["check", "ls1"]);
    assert!(ok, "{err}");
    let (ok, small, err) = beadmill(&["check", "ls1", "--beads", "20000"]);
    assert!(ok, "{err}");
    assert!(small.contains("beads      20000"), "{small}");
    assert!(
        (fraction(&small) - fraction(&full)).abs() < 0.002,
        "{small}"
    );
    let (ok, fewer, _) = beadmill(&["check", "ls1", "--set", "beads.count=20000"]);
    assert!(ok);
    assert!(fraction(&fewer) < 0.5 * fraction(&full), "{fewer}");
    let (ok, _, err) = beadmill(&["check", "two-beads", "--beads", "10"]);
    assert!(!ok && err.contains("--beads"), "{err}");
}

/// `bench --quick` runs and reports well-formed numbers for every case (no timing asserted).
#[test]
fn bench_quick_reports_well_formed_numbers() {
    let (ok, out, err) = beadmill(&["bench", "--quick", "--json"]);
    assert!(ok, "{err}");
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(r["threads"].as_u64().unwrap() >= 1);
    let cases = r["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    for c in cases {
        crate::common::assert_positive(c, &crate::common::BENCH_FIGURES);
        let share: f64 = c["stages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s[1].as_f64().unwrap())
            .sum();
        assert!((share - 1.0).abs() < 1e-6, "stage shares sum to {share}");
    }
    assert!(
        cases[2]["dt"].as_f64() > cases[1]["dt"].as_f64(),
        "implicit takes the contact's step"
    );
    // The implicit films' stage by part: each part timed, and the parts the whole stage (its
    // rest, what no part names, cannot be negative).
    assert!(cases[0].get("film_parts").is_none() && cases[1].get("film_parts").is_none());
    let parts = cases[2]["film_parts"].as_array().unwrap();
    let names: Vec<&str> = parts.iter().map(|p| p[0].as_str().unwrap()).collect();
    assert_eq!(names, ["build", "passes", "gather", "updates", "rest"]);
    for p in &parts[..4] {
        assert!(p[1].as_f64().unwrap() > 0.0, "{p}");
    }
    let share: f64 = parts.iter().map(|p| p[1].as_f64().unwrap()).sum();
    assert!(
        (share - 1.0).abs() < 1e-6,
        "the films' parts sum to {share}"
    );
}

/// Output into a pipe closed early (`beadmill check ls1 | head -1`) ends the program quietly,
/// not with a panic about a broken pipe.
#[test]
fn a_closed_pipe_ends_the_output_quietly() {
    use std::io::Read;
    use std::process::Stdio;
    for args in [&["check", "ls1"][..], &["presets"][..]] {
        let mut child = std::process::Command::new(bin())
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let mut err = String::new();
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        child.wait().unwrap();
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}
