//! Interruptions: Ctrl-C (SIGINT) during `run` leaves only complete files and a checkpoint to
//! resume from; `--resume` continues and ends with exactly the outputs of an uninterrupted run.

use crate::common::bin;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn tempdir(tag: &str) -> PathBuf {
    crate::common::fresh_dir("interrupt", tag)
}

const ARGS: &[&str] = &[
    "run",
    "ls1-small",
    "--set",
    "run.duration=0.04",
    "--threads",
    "2",
    "-q",
    "--out",
];

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    v.sort();
    v
}

/// Starts `beadmill` with `ARGS`, the folder `dir` and `extra`, interrupts it (SIGINT) `after`
/// it has begun stepping, and returns what it left: the run must not have finished first.
fn interrupted(dir: &Path, extra: &[&str], after: Duration) -> std::process::Output {
    let child = Command::new(bin())
        .args(ARGS)
        .arg(dir)
        .args(extra)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until stepping has begun (the time series is being written), then interrupt.
    let t = Instant::now();
    while !names(dir).iter().any(|n| n.starts_with(".timeseries.csv")) {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "the run never started stepping"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(after);
    let out = crate::common::interrupt(child);
    assert!(
        !out.status.success(),
        "the run finished before the interrupt; make it longer"
    );
    out
}

#[test]
fn ctrl_c_then_resume_equals_an_uninterrupted_run() {
    let whole = tempdir("whole");
    let o = Command::new(bin()).args(ARGS).arg(&whole).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let cut = tempdir("cut");
    let out = interrupted(&cut, &[], Duration::from_millis(500));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("interrupted at t =") && err.contains("--resume"),
        "{err}"
    );
    // Only complete files: the checkpoint and its progress, nothing half-written, no outputs.
    assert_eq!(names(&cut), ["resume.json", "resume.state"]);

    let o = Command::new(bin())
        .args(ARGS)
        .arg(&cut)
        .arg("--resume")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["beads.csv", "timeseries.csv"] {
        let (a, b) = (
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(cut.join(f)).unwrap(),
        );
        assert!(a == b, "{f} differs from the uninterrupted run");
    }
    assert!(
        !cut.join("resume.state").exists(),
        "the checkpoint is removed once the run completes"
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cut.join("summary.json")).unwrap()).unwrap();
    let w: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["steps"], w["steps"]);
    assert_eq!(s["stirrer_power_W"], w["stirrer_power_W"]);
}

#[test]
fn resume_without_an_interrupted_run_says_so() {
    let d = tempdir("none");
    let o = Command::new(bin())
        .args(ARGS)
        .arg(&d)
        .arg("--resume")
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nothing to resume"));
}

/// A run killed outright (SIGKILL: no handler runs) goes on from its last periodic save
/// (`--checkpoint-every`), analysis included: the resumed run's outputs and tables equal an
/// uninterrupted run's byte for byte, and the half-written time series it left is removed.
#[test]
fn a_killed_analysis_run_resumes_from_its_last_periodic_save() {
    let args = [
        "run",
        "ls1-small",
        "--analysis",
        "--set",
        "run.duration=0.04",
        "--threads",
        "2",
        "-q",
        "--out",
    ];
    let whole = tempdir("whole-analysis");
    let o = Command::new(bin())
        .args(args)
        .arg(&whole)
        .args(["--checkpoint-every", "0"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // A save every 0.6 s of wall time; killed a moment after the first.
    let cut = tempdir("killed");
    let every = ["--checkpoint-every", "0.01"];
    let mut child = Command::new(bin())
        .args(args)
        .arg(&cut)
        .args(every)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while !cut.join("resume.json").exists() {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "no periodic save came"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run finished before its first save; make it longer"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    child.kill().unwrap();
    assert!(!child.wait().unwrap().success());
    let left = names(&cut);
    assert!(left.contains(&"resume.json".to_string()), "{left:?}");
    assert!(
        left.iter().any(|n| n.starts_with(".timeseries.csv")),
        "a killed run leaves its time series half-written: {left:?}"
    );
    assert!(!left.iter().any(|n| n == "summary.json"), "{left:?}");

    let o = Command::new(bin())
        .args(args)
        .arg(&cut)
        .args(every)
        .arg("--resume")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "beads.csv",
        "timeseries.csv",
        "collisions.csv",
        "dissipation.csv",
        "spectra.csv",
        "regions.csv",
        "coarse.csv",
    ] {
        let (a, b) = (
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(cut.join(f)).unwrap(),
        );
        assert!(a == b, "{f} differs from the uninterrupted run");
    }
    let left = names(&cut);
    assert!(
        !left
            .iter()
            .any(|n| n.starts_with("resume") || n.ends_with(".tmp")),
        "the checkpoints and the stale temporaries are removed: {left:?}"
    );
}

/// A run interrupted on its way to 0.02 s and resumed with `run.duration=0.04` goes on to
/// 0.04 s, and its outputs are those of a run of 0.04 s from the start, byte for byte: a resumed
/// run steps to the duration it is given (how a long mill run is lengthened).
#[test]
fn a_resumed_run_can_be_lengthened() {
    let whole = tempdir("long");
    let o = Command::new(bin()).args(ARGS).arg(&whole).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let cut = tempdir("lengthened");
    let out = interrupted(
        &cut,
        &["--set", "run.duration=0.02"],
        Duration::from_millis(300),
    );
    // The interrupted run was on its way to 0.02 s: half the steps of the whole one.
    let err = String::from_utf8_lossy(&out.stderr);
    let of: u64 = err
        .split(" of ")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no step count in {err}"));
    let summary = |dir: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
    };
    let steps = summary(&whole)["steps"].as_u64().unwrap();
    assert!(
        of * 2 >= steps - 1 && of * 2 <= steps + 1,
        "{of} steps of {steps}"
    );
    let o = Command::new(bin())
        .args(ARGS)
        .arg(&cut)
        .arg("--resume")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["beads.csv", "timeseries.csv"] {
        let (a, b) = (
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(cut.join(f)).unwrap(),
        );
        assert!(a == b, "{f} differs from the run of 0.04 s");
    }
    assert_eq!(summary(&cut)["steps"], summary(&whole)["steps"]);
}
