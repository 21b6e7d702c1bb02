//! The mill analysis end to end: `run --analysis` on ls1-small writes the collision typology,
//! the region map and the coarse-grained fields with consistent totals, and the dry mill at
//! 1500 rpm dissipates mostly through tangential motion (shearing and rolling), as the paper
//! finds for the full mill.

use crate::common::bin;
use std::path::PathBuf;
use std::process::Command;

fn tempdir(tag: &str) -> PathBuf {
    crate::common::fresh_dir("analysis", tag)
}

fn rows(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

#[test]
fn ls1_small_dry_at_1500_rpm_counts_collisions_and_dissipation_by_mechanism() {
    let out = tempdir("ls1");
    let o = Command::new(bin())
        .args([
            "run",
            "ls1-small",
            "--analysis",
            "--set",
            "stirrer.rpm=1500",
            "--set",
            "run.duration=0.12",
            "--set",
            "analysis.every=1e-3",
            "-q",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("collisions.csv"), "{stdout}");

    let modes = rows(&std::fs::read_to_string(out.join("collisions.csv")).unwrap());
    let names: Vec<&str> = modes.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(names, ["impact", "torsion", "shearing", "rolling"]);
    let share = |k: usize| modes[k][3].parse::<f64>().unwrap();
    let col = |k: usize, c: usize| -> f64 { modes[k][c].parse().unwrap() };
    // Each share is the mode's onset energy over the four modes' (not, say, its count's share).
    let energy: f64 = (0..4).map(|k| col(k, 2)).sum();
    for (k, m) in modes.iter().enumerate() {
        let expected = col(k, 2) / energy;
        assert!(
            (share(k) - expected).abs() <= 1e-12,
            "{m:?}: share {} against energy / {energy}",
            share(k)
        );
    }
    for (k, m) in modes.iter().enumerate() {
        assert!(col(k, 2) >= 0.0 && col(k, 4) > 0.0, "{m:?}");
    }
    // What the model dissipates, by the paper's modes: the ledger's mechanisms (dissipation.csv)
    // summed per mode. Dry, nothing resists torsion and no film exists: torsion and rolling
    // dissipate nothing, impact is the normal dashpots', shearing the friction's.
    let dissipated: Vec<f64> = (0..4).map(|k| col(k, 5)).collect();
    assert_eq!(dissipated[1], 0.0, "torsion");
    assert_eq!(dissipated[3], 0.0, "rolling");
    let mechanisms = rows(&std::fs::read_to_string(out.join("dissipation.csv")).unwrap());
    let names: Vec<&str> = mechanisms.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(
        names,
        [
            "normal_damping",
            "squeeze_film",
            "friction",
            "film_shear",
            "film_rolling"
        ]
    );
    let power = |k: usize| -> f64 { mechanisms[k][2].parse().unwrap() };
    for k in [1, 3, 4] {
        assert_eq!(power(k), 0.0, "{:?} in a dry mill", mechanisms[k]);
    }
    assert!(power(0) > 0.0 && power(2) > 0.0);
    assert!((dissipated[0] - power(0)).abs() <= 1e-12 * power(0));
    assert!((dissipated[2] - power(2)).abs() <= 1e-12 * power(2));
    // The paper's finding for a dense sheared bed: the collisions' energy is mostly
    // tangential (shearing and rolling), not head-on.
    let tangential = share(2) + share(3);
    assert!(
        tangential > share(0),
        "impact {} vs tangential {tangential}",
        share(0)
    );

    let regions = rows(&std::fs::read_to_string(out.join("regions.csv")).unwrap());
    assert_eq!(regions.len(), 9);
    assert_eq!(regions[0][0], "1B");
    assert_eq!(regions[8][0], "3F");
    // region,count,percent,...: each percent is the region's count over all collisions.
    let count: f64 = regions.iter().map(|r| r[1].parse::<f64>().unwrap()).sum();
    for r in &regions {
        let expected = 100.0 * r[1].parse::<f64>().unwrap() / count;
        let pct: f64 = r[2].parse().unwrap();
        assert!(
            (pct - expected).abs() <= 1e-9,
            "{r:?}: {pct}% against {expected}%"
        );
    }
    // The bed lies against the outer wall: more collisions begin in the outer ring than in the
    // inner, which the disks' hub fills.
    let ring = |k: usize| -> f64 {
        regions[3 * k..3 * k + 3]
            .iter()
            .map(|r| r[2].parse::<f64>().unwrap())
            .sum()
    };
    assert!(
        ring(2) > ring(0),
        "ring 3 {} vs ring 1 {}",
        ring(2),
        ring(0)
    );

    let coarse = std::fs::read_to_string(out.join("coarse.csv")).unwrap();
    assert!(coarse.starts_with("y,z,solid_fraction,"));
    let cells = rows(&coarse);
    assert!(cells.len() > 100);
    let phi_max = cells
        .iter()
        .map(|r| r[2].parse::<f64>().unwrap())
        .fold(0.0, f64::max);
    assert!(
        phi_max > 0.3 && phi_max < 0.75,
        "largest solid fraction {phi_max}"
    );

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let effects: Vec<&str> = summary["effects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for e in ["collisions", "regions", "coarse_grain"] {
        assert!(effects.contains(&e), "{effects:?}");
    }
    let stage = summary["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["stage"] == "analysis")
        .expect("analysis stage");
    assert!(stage["seconds"].as_f64().unwrap() > 0.0);
    let total = summary["analysis"]["dissipated_power_W"].as_f64().unwrap();
    let sum: f64 = (0..5).map(power).sum();
    assert!(
        total > 0.0 && (sum - total).abs() <= 1e-9 * total,
        "{sum} vs {total}"
    );

    // The report inlines the plots and the tables.
    let o = Command::new(bin())
        .arg("report")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for needle in ["<svg", "collisions.csv", "regions.csv", "shearing", "3F"] {
        assert!(html.contains(needle), "report lacks {needle}");
    }
}

/// Without `[analysis]` nothing is computed or written, and the timing has no analysis stage.
#[test]
fn no_analysis_unless_asked() {
    let out = tempdir("none");
    let o = Command::new(bin())
        .args([
            "run",
            "box-settle",
            "-q",
            "--set",
            "run.duration=0.002",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!out.join("collisions.csv").exists());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["analysis"].is_null());
    assert!(!summary["stages"]
        .as_array()
        .unwrap()
        .iter()
        .any(|s| s["stage"] == "analysis"));
}

/// Regions need a cylindrical chamber: asked of a box, the scene is refused before stepping.
#[test]
fn regions_of_a_box_are_refused() {
    let out = tempdir("refused");
    let o = Command::new(bin())
        .args([
            "run",
            "box-settle",
            "-q",
            "--set",
            "analysis.regions=true",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("analysis.regions") && err.contains("cylindrical"),
        "{err}"
    );
    assert!(!out.join("summary.json").exists());
}
