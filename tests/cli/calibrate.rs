//! `beadmill calibrate`: on measurements that are simulations of the same mill at a friction and
//! viscosity off the candidate grid, the fit picks the nearest candidates — its stated resolution
//! is the grid — and its residuals are the simulated minus the measured powers; bad data files
//! are refused with file and line.

use crate::common::{beadmill, SMALL_MILL};

/// Mean power the way calibrate reads a run: the summary's mean over its window.
fn simulated_power(out: &str) -> f64 {
    let s = beadmill::output::Summary::read(std::path::Path::new(out)).unwrap();
    s.stirrer_power_W.expect("a power")
}

#[test]
fn recovers_the_nearest_candidates_to_the_friction_and_viscosity_that_made_the_data() {
    let d = std::env::temp_dir().join(format!("beadmill-cal-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let dir = d.to_str().unwrap();
    // "Measurements": the same small mill at μ = 0.32, dry at two speeds, and liquid A at
    // 0.55 Pa s, each run from one fill as calibrate runs its candidates. Neither value is on the
    // grid below, so no residual can vanish by determinism; the nearest candidates are μ = 0.3
    // (of 0.1, 0.3, 0.5) and η = 0.5 (of 0.2, 0.5, 1). The power rises with μ, and with η on
    // this branch (η ≥ 0.2 Pa s, where the films' viscous work outgrows the friction they take
    // away), so the nearest candidate in the parameter is the nearest in power.
    let state = format!("{dir}/truth.state");
    let mut f = vec!["fill", "ls1-small", "--out", &state, "-q"];
    f.extend(SMALL_MILL);
    let (ok, _, err) = beadmill(&f);
    assert!(ok, "{err}");
    let mut csv = String::from(
        "# synthetic: simulated at friction 0.32, liquid A at 0.55 Pa s\nrpm,liquid,power_W\n",
    );
    let mut measured = Vec::new();
    for (rpm, liquid, eta) in [
        (1000, "dry", 0.0),
        (3000, "dry", 0.0),
        (3000, "A", 0.55),
        (1500, "A", 0.55),
    ] {
        let out = format!("{dir}/truth-{rpm}-{liquid}");
        let mut a = vec!["run", "ls1-small", "--from", &state, "--out", &out, "-q"];
        a.extend(SMALL_MILL);
        let r = format!("stirrer.rpm={rpm}");
        let m = "material.friction=0.32".to_string();
        let e = format!("effects.lubrication.viscosity={eta}");
        a.extend(["--set", &r, "--set", &m, "--set", &e]);
        let (ok, _, err) = beadmill(&a);
        assert!(ok, "{err}");
        let p = simulated_power(&out);
        measured.push((liquid, rpm as f64, p));
        csv += &format!("{rpm},{liquid},{p}\n");
    }
    let data = format!("{dir}/measured.csv");
    std::fs::write(&data, csv).unwrap();
    let out = format!("{dir}/cal");
    let mut a = vec![
        "calibrate",
        "ls1-small",
        "--data",
        &data,
        "--out",
        &out,
        "-q",
        "--friction",
        "0.1,0.3,0.5",
        "--viscosity",
        "0.2,0.5,1",
        "--jobs",
        "2",
    ];
    a.extend(SMALL_MILL);
    let (ok, stdout, err) = beadmill(&a);
    assert!(ok, "{err}");
    assert!(stdout.contains("friction μ = 0.3"), "{stdout}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{out}/calibration.json")).unwrap())
            .unwrap();
    assert_eq!(report["friction"].as_f64(), Some(0.3));
    assert_eq!(report["viscosity_Pa_s"]["A"].as_f64(), Some(0.5));
    assert_eq!(
        report["viscosity_fitted_at_rpm"]["A"].as_f64(),
        Some(3000.0)
    );
    // residuals.csv: liquid,rpm,viscosity,measured_W,simulated_W,residual_W — one row per
    // measurement, its measured power the data's, its residual simulated − measured and not zero.
    let res = std::fs::read_to_string(format!("{out}/residuals.csv")).unwrap();
    assert_eq!(res.lines().count(), 1 + measured.len(), "{res}");
    for line in res.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let num = |i: usize| f[i].parse::<f64>().unwrap();
        let (_, _, p) = measured
            .iter()
            .find(|(l, rpm, _)| *l == f[0] && *rpm == num(1))
            .unwrap_or_else(|| panic!("a residual for no measurement: {line}"));
        assert_eq!(num(3), *p, "{line}");
        assert_eq!(num(5), num(4) - num(3), "{line}");
        assert!(num(5) != 0.0, "{line}");
    }
    let fit = std::fs::read_to_string(format!("{out}/friction.csv")).unwrap();
    assert_eq!(fit.lines().count(), 4);
}

#[test]
fn bad_data_is_refused_with_its_line() {
    let d = std::env::temp_dir().join(format!("beadmill-cal-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    let data = d.join("m.csv");
    let out = d.join("out");
    for (text, expect) in [
        ("rpm,power\n1000,1\n", "header"),
        ("rpm,liquid,power_W\n1000,dry,x\n", "m.csv:2"),
        ("rpm,liquid,power_W\n1000,dry,1\n2000,,1\n", "m.csv:3"),
        ("rpm,liquid,power_W\n1000,A,1\n", "no `dry` rows"),
    ] {
        std::fs::write(&data, text).unwrap();
        let (ok, _, err) = beadmill(&[
            "calibrate",
            "ls1-small",
            "--data",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!ok && err.contains(expect), "{text}: {err}");
        assert!(!out.exists());
    }
}
