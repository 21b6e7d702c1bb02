//! Checkpoints: fill → save → load → run equals an uninterrupted run bit for bit, older
//! formats still load (a world in spatial order: tests/physics/spatial_order.rs), and a
//! checkpoint from another scene, or a file that is not one, is refused with a clear message
//! and nothing written.

use crate::common;

fn tmp(tag: &str) -> std::path::PathBuf {
    crate::common::fresh_dir("ckpt", tag)
}

/// Runs the program: (whether it succeeded, its standard error).
fn beadmill(args: &[&str]) -> (bool, String) {
    let (ok, _, err) = common::beadmill(args);
    (ok, err)
}

#[test]
fn fill_save_load_run_equals_an_uninterrupted_run() {
    let d = tmp("roundtrip");
    let state = d.join("state.bin");
    let s = state.to_str().unwrap();
    let common = ["--set", "run.duration=0.02", "-q"];
    let (ok, err) = beadmill(&["fill", "ls1-small", "--out", s, "-q"]);
    assert!(ok, "{err}");
    let from = d.join("from");
    let direct = d.join("direct");
    let mut a = vec![
        "run",
        "ls1-small",
        "--from",
        s,
        "--out",
        from.to_str().unwrap(),
    ];
    a.extend(common);
    let (ok, err) = beadmill(&a);
    assert!(ok, "{err}");
    let mut b = vec!["run", "ls1-small", "--out", direct.to_str().unwrap()];
    b.extend(common);
    let (ok, err) = beadmill(&b);
    assert!(ok, "{err}");
    let read = |p: &std::path::Path| std::fs::read(p.join("beads.csv")).unwrap();
    assert_eq!(
        read(&from),
        read(&direct),
        "a run from the checkpoint differs from the uninterrupted run"
    );
    // The same checkpoint serves another speed and viscosity (a sweep point).
    let other = d.join("other");
    let (ok, err) = beadmill(&[
        "run",
        "ls1-small",
        "--from",
        s,
        "--out",
        other.to_str().unwrap(),
        "-q",
        "--set",
        "run.duration=0.002",
        "--set",
        "stirrer.rpm=4000",
        "--set",
        "effects.lubrication.viscosity=0.1",
    ]);
    assert!(ok, "{err}");
    // A run's final state (--save-state) starts another run, whose summary counts only its
    // own steps.
    let saved = d.join("later.state");
    let (ok, err) = beadmill(&[
        "run",
        "ls1-small",
        "--from",
        s,
        "--out",
        d.join("first").to_str().unwrap(),
        "-q",
        "--set",
        "run.duration=0.003",
        "--save-state",
        saved.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let second = d.join("second");
    let (ok, err) = beadmill(&[
        "run",
        "ls1-small",
        "--from",
        saved.to_str().unwrap(),
        "--out",
        second.to_str().unwrap(),
        "-q",
        "--set",
        "run.duration=0.002",
    ]);
    assert!(ok, "{err}");
    let summary = beadmill::output::Summary::read(&second).unwrap();
    let (steps, dt) = (summary.steps, summary.dt);
    assert_eq!(steps, (0.002 / dt).ceil() as u64);
}

#[test]
fn an_incompatible_or_broken_checkpoint_is_refused() {
    let d = tmp("refuse");
    let state = d.join("state.bin");
    let s = state.to_str().unwrap();
    let (ok, err) = beadmill(&[
        "fill",
        "ls1-small",
        "--out",
        s,
        "-q",
        "--set",
        "beads.settle=0.001",
    ]);
    assert!(ok, "{err}");
    for (scene, extra, expect) in [
        ("box-settle", vec![], "4000 beads"),
        (
            "ls1-small",
            vec!["--set", "geometry.scale=0.32"],
            "walls differ",
        ),
        ("ls1-small", vec!["--set", "material.density=7000"], "mass"),
    ] {
        let out = d.join("out");
        let mut a = vec!["run", scene, "--from", s, "--out", out.to_str().unwrap()];
        a.extend(extra);
        let (ok, err) = beadmill(&a);
        assert!(!ok, "{scene} accepted the checkpoint");
        assert!(
            err.contains("made for another scene") && err.contains(expect),
            "{err}"
        );
        assert!(!out.exists(), "--out was created");
    }
    let junk = d.join("junk.bin");
    std::fs::write(&junk, b"not a checkpoint at all").unwrap();
    let out = d.join("out");
    let (ok, err) = beadmill(&[
        "run",
        "ls1-small",
        "--from",
        junk.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("not a beadmill checkpoint"), "{err}");
    // Truncated.
    let bytes = std::fs::read(&state).unwrap();
    std::fs::write(&junk, &bytes[..bytes.len() / 2]).unwrap();
    let (ok, err) = beadmill(&[
        "run",
        "ls1-small",
        "--from",
        junk.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("junk.bin"), "{err}");
    assert!(!out.exists());
}

/// A checkpoint of format 1 (the ledger without the films' squeeze and rolling parts) still
/// loads: the same beads and ledger as the format-3 file it is made from, the two new parts
/// zero. Made from a format-3 file by its layout: magic, version, the bead fingerprint
/// (count, then radius and mass per bead), walls (count, hash), time, steps, angle, omega,
/// then the ledger's six numbers, of which format 1 has the first four; format 1 ends without
/// the ids (a count and one u64 per bead).
#[test]
fn a_format_1_checkpoint_still_loads() {
    use beadmill::checkpoint;
    let d = tmp("format1");
    let built = common::build("ls1-small", &["beads.settle=0.002"]).unwrap();
    let mut w = built.world;
    w.track_mechanisms(true);
    w.energy.dissipated_squeeze = 1.0;
    w.energy.dissipated_film_rolling = 2.0;
    w.energy.dissipated_lubrication = 5.0;
    let v3 = d.join("v3.state");
    checkpoint::save(&w, &v3).unwrap();
    let bytes = std::fs::read(&v3).unwrap();
    let n = w.beads.len();
    let ledger = 8 + 4 + 8 + 16 * n + 8 + 8 + 8 * 4;
    let mut v1 = bytes[..ledger + 4 * 8].to_vec();
    v1[8..12].copy_from_slice(&1u32.to_le_bytes());
    // Format 1 ends with the wall springs: no ids (a count and one u64 per bead), renumbering
    // choice (one u64) or list skins (a count, zero here).
    v1.extend_from_slice(&bytes[ledger + 6 * 8..bytes.len() - 24 - 8 * n]);
    let v1_path = d.join("v1.state");
    std::fs::write(&v1_path, v1).unwrap();

    let mut a = common::build("ls1-small", &["beads.settle=0.002"])
        .unwrap()
        .world;
    let mut b = common::build("ls1-small", &["beads.settle=0.002"])
        .unwrap()
        .world;
    checkpoint::load(&mut a, &v3).unwrap();
    checkpoint::load(&mut b, &v1_path).unwrap();
    assert_eq!(a.beads.x, b.beads.x);
    assert_eq!(a.beads.v, b.beads.v);
    assert_eq!(a.energy.dissipated_lubrication, 5.0);
    assert_eq!(b.energy.dissipated_lubrication, 5.0);
    assert_eq!(
        (
            a.energy.dissipated_squeeze,
            a.energy.dissipated_film_rolling
        ),
        (1.0, 2.0)
    );
    assert_eq!(
        (
            b.energy.dissipated_squeeze,
            b.energy.dissipated_film_rolling
        ),
        (0.0, 0.0)
    );
    let _ = std::fs::remove_dir_all(&d);
}
