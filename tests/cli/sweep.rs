//! `beadmill sweep`: a grid of speeds and viscosities from one fill, `power.csv` with a row
//! per point, shards that split the grid and resume, and bad grids refused.

use crate::common::{bin, SMALL_MILL};
use std::process::Command;

fn sweep(out: &str, extra: &[&str]) -> (bool, String) {
    let mut c = Command::new(bin());
    c.args(["sweep", "ls1-small", "--out", out, "-q"])
        .args(SMALL_MILL)
        .args(extra);
    let o = c.output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

fn rows(out: &str) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(format!("{out}/power.csv")).unwrap();
    assert!(text.starts_with(
        "rpm,viscosity,stirrer_torque_Nm,stirrer_torque_se_Nm,stirrer_power_W,stirrer_power_se_W,steady,"
    ));
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

#[test]
fn a_grid_from_one_fill_in_shards() {
    let d = std::env::temp_dir().join(format!("beadmill-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    let out = d.to_str().unwrap();
    let grid = ["--rpm", "1000,3000", "--viscosity", "0,0.05"];
    let mut first = grid.to_vec();
    first.extend(["--shard", "1/2"]);
    let (ok, err) = sweep(out, &first);
    assert!(ok, "{err}");
    assert_eq!(rows(out).len(), 2, "shard 1/2 runs every other point");
    let mut second = grid.to_vec();
    second.extend(["--shard", "2/2", "--jobs", "2"]);
    let (ok, err) = sweep(out, &second);
    assert!(ok, "{err}");
    let r = rows(out);
    assert_eq!(r.len(), 4);
    let power = |rpm: &str, eta: &str| -> f64 {
        r.iter().find(|x| x[0] == rpm && x[1] == eta).unwrap()[4]
            .parse()
            .unwrap()
    };
    for eta in ["0", "0.05"] {
        assert!(
            power("3000", eta) > power("1000", eta),
            "power must rise with speed at {eta} Pa s"
        );
    }
    assert!(d.join("fill.state").exists());
}

#[test]
fn bad_grids_are_refused_before_anything_is_written() {
    let d = std::env::temp_dir().join(format!("beadmill-sweep-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    let out = d.to_str().unwrap();
    for (args, expect) in [
        (vec!["--rpm", "4000:1000:500"], "--rpm"),
        (vec!["--viscosity", "0,x"], "--viscosity"),
        (vec!["--shard", "3/2"], "--shard"),
        (vec!["--set", "stirrer.rpn=3"], "rpn"),
    ] {
        let (ok, err) = sweep(out, &args);
        assert!(!ok && err.contains(expect), "{args:?}: {err}");
        assert!(!d.exists(), "{args:?} created the output folder");
    }
}

/// A point left unfinished with a checkpoint (`resume.json`) by an interrupted sweep is
/// continued with `run --resume`, not started again from the fill: a damaged checkpoint in its
/// folder is then what the sweep reports.
#[test]
fn a_point_under_way_goes_on_from_its_checkpoint() {
    let d = std::env::temp_dir().join(format!("beadmill-sweep-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    let out = d.to_str().unwrap();
    let grid = ["--rpm", "1000", "--viscosity", "0"];
    let (ok, err) = sweep(out, &grid);
    assert!(ok, "{err}");
    let point = d.join("points").join("rpm1000_eta0");
    assert!(point.join("summary.json").exists(), "{point:?}");
    // Unfinished, with a checkpoint that cannot be read.
    std::fs::remove_file(point.join("summary.json")).unwrap();
    std::fs::write(point.join("resume.json"), "{").unwrap();
    let (ok, err) = sweep(out, &grid);
    assert!(!ok, "the sweep ran the point afresh instead of resuming it");
    assert!(err.contains("resume.json"), "{err}");
    // Without the checkpoint the point runs again from the fill.
    std::fs::remove_file(point.join("resume.json")).unwrap();
    let (ok, err) = sweep(out, &grid);
    assert!(ok, "{err}");
    assert!(point.join("summary.json").exists());
    std::fs::remove_dir_all(&d).unwrap();
}
