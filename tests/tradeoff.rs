//! The accuracy-vs-cost study on a tiny scene: the reference row has zero error, the error
//! shrinks monotonically as the time step shrinks, and the table, the CSV and the plot are
//! written.

mod common;
use common::bin;
use std::process::Command;

#[test]
fn errors_shrink_with_the_time_step_and_the_reference_is_exact() {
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
    let error = |r: &Vec<String>| r[7].parse::<f64>().unwrap();
    let dt = |r: &Vec<String>| r[4].parse::<f64>().unwrap();
    assert_eq!(rows[0][11], "true");
    assert_eq!(error(&rows[0]), 0.0);
    for w in rows.windows(2) {
        assert!(dt(&w[1]) > dt(&w[0]), "the values run from the finest step");
        assert!(
            error(&w[1]) > error(&w[0]),
            "error not growing with dt: {csv}"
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
