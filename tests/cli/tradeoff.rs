//! The accuracy-vs-cost study on a tiny scene: each row's error is its metric's distance from
//! the reference's, the error falls at least as fast as the time step (velocity Verlet is of
//! second order between contact events and of first order across them), and the table, the CSV
//! and the plot are written.

use crate::common::bin;
use std::process::Command;

#[test]
fn errors_fall_at_least_as_fast_as_the_time_step() {
    let out = std::env::temp_dir().join(format!("beadmill-tradeoff-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(bin())
        .args([
            "tradeoff",
            "two-beads",
            "--knob",
            "dt=0.25x,1x,2.5x,5x",
            "-q",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("tradeoff.csv")).unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    assert_eq!(rows.len(), 4);
    let num = |r: &Vec<String>, i: usize| r[i].parse::<f64>().unwrap();
    let (dt, metric, error) = (4, 6, 7);
    assert_eq!(rows[0][11], "true", "the first value is the reference");
    let reference = num(&rows[0], metric);
    for r in &rows {
        // The error is the relative distance of the final kinetic energy from the reference's.
        let expected = (num(r, metric) - reference).abs() / reference.abs();
        assert!(
            (num(r, error) - expected).abs() <= 1e-12 * expected.max(1e-300),
            "{r:?}: error {} against |E − E_ref| / E_ref = {expected}",
            num(r, error)
        );
    }
    // Between the coarser steps (1x → 2.5x → 5x) the reference's own error (its step 4× below
    // the finest compared) is negligible, and a first-order error at least grows in proportion
    // to the step; 25% is left for the reference's error and the contact's discrete onset.
    for w in rows[1..].windows(2) {
        let ratio = num(&w[1], dt) / num(&w[0], dt);
        assert!(ratio > 1.0, "the values run from the finest step");
        assert!(
            num(&w[1], error) >= 0.75 * ratio * num(&w[0], error),
            "the error grows less than the step ({ratio}×): {csv}"
        );
    }
    assert!(rows
        .iter()
        .all(|r| r[2].parse::<f64>().unwrap() > 0.0 && r[3].parse::<f64>().unwrap() > 0.0));
    let md = std::fs::read_to_string(out.join("tradeoff.md")).unwrap();
    assert!(md.contains("(reference)") && md.lines().count() == 6);
    assert!(std::fs::read_to_string(out.join("tradeoff.svg"))
        .unwrap()
        .contains("<circle"));
}

#[test]
fn unknown_knobs_are_refused_before_running() {
    let out = std::env::temp_dir().join(format!("beadmill-tradeoff-bad-{}", std::process::id()));
    let o = Command::new(bin())
        .args(["tradeoff", "two-beads", "--knob", "warp=1,2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown knob `warp`"));
    assert!(!out.exists());
}
