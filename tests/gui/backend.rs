//! `run --backend gpu`: the beads stepped on the device, the world brought up to date at each
//! sample. The device's own physics is proven against the CPU's in `gpu.rs`; what is proven
//! here is what a run makes of it: the files, the clock, the ledger, the torques and the
//! refusals, against the CPU engine's run of the same scene.

use crate::common::{beadmill, fresh_dir, SMALL_MILL};
use beadmill::output::{read_timeseries, Summary};
use std::path::{Path, PathBuf};

/// Runs `scene` with `args` on `backend` into a fresh folder; it must succeed.
fn run(tag: &str, scene: &str, backend: &str, args: &[&str]) -> PathBuf {
    let out = fresh_dir("backend", &format!("{tag}-{backend}"));
    let mut all = vec!["run", scene, "--backend", backend, "-q", "--out"];
    all.push(out.to_str().unwrap());
    all.extend_from_slice(args);
    let (ok, _, err) = beadmill(&all);
    assert!(ok, "beadmill {all:?}: {err}");
    out
}

/// Each bead of beads.csv: position and velocity.
fn beads(dir: &Path) -> Vec<[f64; 6]> {
    let text = std::fs::read_to_string(dir.join("beads.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let c: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            [c[1], c[2], c[3], c[4], c[5], c[6]]
        })
        .collect()
}

/// The oblique wall impact (a bead, a wall, friction: 479 steps) and the two beads' squeeze
/// film (209 steps) on both engines: the same samples at the same times, the same final
/// state and the same ledger, within f32's reach. The device holds velocities in f32 and the
/// impact's 2.2 m/s is kept to a few 1e-7 m/s a step: measured 1.1e-5 m/s and 1.4e-8 m apart
/// at the end, the ledger 1e-6 of itself. Allowed 1e-4 m/s, 1e-6 m and 1e-4: a velocity not
/// brought back leaves the start's (metres per second off), a gravity kick lost is g t = 0.03
/// m/s, the clock one step off moves the bead by v Δt = 1.4e-5 m, a dissipation not added is
/// all of it. The contacts and films counted at each sample are the CPU's.
#[test]
fn a_gpu_run_ends_where_the_cpu_run_does() {
    if !crate::adapter_or_skip("a_gpu_run_ends_where_the_cpu_run_does") {
        return;
    }
    for scene in ["wall-impact", "two-beads"] {
        let (g, c) = (run(scene, scene, "gpu", &[]), run(scene, scene, "cpu", &[]));
        let (sg, sc) = (Summary::read(&g).unwrap(), Summary::read(&c).unwrap());
        assert!(sg.backend.starts_with("gpu: "), "{}", sg.backend);
        assert_eq!(sc.backend, "cpu");
        assert!(
            sg.completed && sg.steps == sc.steps,
            "{scene}: {} steps",
            sg.steps
        );
        let (tg, tc) = (
            read_timeseries(&g.join("timeseries.csv")).unwrap(),
            read_timeseries(&c.join("timeseries.csv")).unwrap(),
        );
        assert_eq!(tg.len(), tc.len(), "{scene}: samples");
        assert!(
            tg.iter().zip(&tc).all(|(a, b)| a.t == b.t),
            "{scene}: sample times"
        );
        // The contacts and films at each sample's step: the same, but where f32 puts a gap
        // within its rounding of zero (or of the films' cut-off) on the other side, at one
        // sample at most.
        let differ = tg
            .iter()
            .zip(&tc)
            .filter(|(a, b)| a.contacts != b.contacts || a.lubricated_pairs != b.lubricated_pairs)
            .count();
        assert!(
            differ <= 1,
            "{scene}: contacts or films differ at {differ} samples"
        );
        assert!(
            tc.iter().any(|s| s.contacts > 0),
            "{scene}: the samples see a contact"
        );
        for (a, b) in beads(&g).iter().zip(&beads(&c)) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() <= 1e-6, "{scene}: {a:?} against {b:?}");
                assert!(
                    (a[k + 3] - b[k + 3]).abs() <= 1e-4,
                    "{scene}: {a:?} against {b:?}"
                );
            }
        }
        for (what, x, y) in [
            ("contact", sg.dissipated_contact_J, sc.dissipated_contact_J),
            (
                "friction",
                sg.dissipated_friction_J,
                sc.dissipated_friction_J,
            ),
            (
                "films",
                sg.dissipated_lubrication_J,
                sc.dissipated_lubrication_J,
            ),
        ] {
            assert!(
                (x - y).abs() <= 1e-4 * y.abs(),
                "{scene}: dissipated by {what} {x:e} J on the device, {y:e} J on the CPU"
            );
        }
        assert!(sc.dissipated_contact_J > 0.0, "{scene}: the beads collide");
    }
}

/// The contacts' tangential springs go into a GPU run's checkpoint and back onto the device:
/// the oblique wall impact saved mid-contact (t = 0.25 ms, the bead sliding on the wall with its
/// spring stretched 4 µm) and run on from the checkpoint ends with the uninterrupted run's
/// ledger. Measured: the same to the last digit (the state goes through f64 and back exactly
/// enough); allowed 10⁻⁵ of each account. Springs left behind (the device starting them
/// unstretched) put the friction's dissipation 3.2 × 10⁻⁴ of itself off.
/// A GPU run where there is no desktop session (no `XDG_RUNTIME_DIR`: a server, CI) prints
/// nothing on stderr with `-q`: Mesa's Vulkan device-select layer, left on there, prints
/// "error: XDG_RUNTIME_DIR is invalid or not set in the environment." twice for each device
/// opened (seen in every such run before the program turned the layer off; where the layer is
/// not installed the test cannot tell, and passes).
#[test]
fn a_gpu_run_without_a_session_prints_no_driver_errors() {
    if !crate::adapter_or_skip("a_gpu_run_without_a_session_prints_no_driver_errors") {
        return;
    }
    let out = fresh_dir("backend", "no-session");
    let o = std::process::Command::new(crate::common::bin())
        .args(["run", "two-beads", "--backend", "gpu", "-q", "--out"])
        .arg(&out)
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .env_remove("MESA_VK_DEVICE_SELECT")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.trim().is_empty(), "stderr: {err}");
}

#[test]
fn a_gpu_run_from_its_own_checkpoint_goes_on_as_if_never_stopped() {
    if !crate::adapter_or_skip("a_gpu_run_from_its_own_checkpoint_goes_on_as_if_never_stopped") {
        return;
    }
    let whole = run("whole", "wall-impact", "gpu", &[]);
    let state = fresh_dir("backend", "mid").join("mid.state");
    let mid = state.to_str().unwrap();
    run(
        "first",
        "wall-impact",
        "gpu",
        &["--set", "run.duration=2.5e-4", "--save-state", mid],
    );
    let rest = run(
        "rest",
        "wall-impact",
        "gpu",
        &["--from", mid, "--set", "run.duration=2.75e-3"],
    );
    let (a, b) = (
        Summary::read(&whole).unwrap(),
        Summary::read(&rest).unwrap(),
    );
    assert!((a.simulated_time - b.simulated_time).abs() < 1e-9 * a.simulated_time);
    for (what, x, y) in [
        ("contact", a.dissipated_contact_J, b.dissipated_contact_J),
        ("friction", a.dissipated_friction_J, b.dissipated_friction_J),
        ("kinetic energy", a.kinetic_energy_J, b.kinetic_energy_J),
    ] {
        assert!(
            (x - y).abs() <= 1e-5 * x.abs(),
            "{what}: {x:e} J uninterrupted, {y:e} J from the checkpoint"
        );
    }
}

/// A small mill stirred on the device (600 beads, 20 ms): its ledger closes within the 2% the
/// CPU's is allowed over a mill's run (tests/physics/mill.rs), and each sample's stirrer power,
/// the torque averaged over the steps since the last sample times the constant speed, is the
/// rate of the stirrer's work between the two samples within 1e-3 (the device sums both in
/// f32 a bead at a time; a torque not divided by its steps is 80 times off, the steps between
/// two samples, and the last step's torque alone is not the rate of the work).
#[test]
fn a_mill_stirred_on_the_gpu_balances_its_energy_and_its_power() {
    if !crate::adapter_or_skip("a_mill_stirred_on_the_gpu_balances_its_energy_and_its_power") {
        return;
    }
    let g = run("mill", "ls1-small", "gpu", &SMALL_MILL);
    let s = Summary::read(&g).unwrap();
    assert!(s.completed, "{:?}", s.stopped_by);
    assert!(
        s.energy_balance_error_run <= 0.02,
        "energy balance error {}",
        s.energy_balance_error_run
    );
    assert!(s.stirrer_power_W.unwrap() > 0.0);
    assert!(s.neighbour_pairs > 0 && s.neighbour_builds > 1, "{s:?}");
    let t = read_timeseries(&g.join("timeseries.csv")).unwrap();
    let mut compared = 0;
    for w in t.windows(2) {
        let rate = (w[1].work_stirrer - w[0].work_stirrer) / (w[1].t - w[0].t);
        if rate > 0.1 * s.stirrer_power_W.unwrap() {
            assert!(
                (w[1].stirrer_power - rate).abs() <= 1e-3 * rate,
                "t = {}: power {} W, work's rate {rate} W",
                w[1].t,
                w[1].stirrer_power
            );
            compared += 1;
        }
    }
    assert!(compared >= t.len() / 2, "{compared} of {} samples", t.len());
}

/// `ls1-small` at 1 Pa s with implicit films between the beads and at the wetted walls, 2 ms
/// (320 steps at the contact's step) from its fill on both engines: the device's films take
/// the CPU's dissipation, the contacts and friction theirs, within 1%, the stirrer draws the
/// CPU's power within 1% (the walls' films turn it too), with as many solves and iterations
/// within 10% of the CPU's, and the device's energy balance closes within 2%. Over so few steps
/// the two runs' trajectories have not yet parted (f32 against f64 starts them 10⁻⁷ apart):
/// measured 10⁻⁵ apart in each account and in the power, the same iterations. Films without
/// their impulse's kick, the impulse twice or the walls' drag left out are off by a multiple of
/// the films' dissipation.
#[test]
fn a_wet_mill_with_implicit_films_on_the_gpu_follows_the_cpu() {
    if !crate::adapter_or_skip("a_wet_mill_with_implicit_films_on_the_gpu_follows_the_cpu") {
        return;
    }
    let args = [
        "--set",
        "effects.lubrication.viscosity=1",
        "--set",
        "numerics.lubrication=\"implicit\"",
        "--set",
        "effects.lubrication.walls=true",
        "--set",
        "run.duration=0.002",
    ];
    let (g, c) = (
        run("wet", "ls1-small", "gpu", &args),
        run("wet", "ls1-small", "cpu", &args),
    );
    let (sg, sc) = (Summary::read(&g).unwrap(), Summary::read(&c).unwrap());
    assert!(sg.completed && sg.steps == sc.steps, "{} steps", sg.steps);
    for (what, x, y) in [
        (
            "films",
            sg.dissipated_lubrication_J,
            sc.dissipated_lubrication_J,
        ),
        ("contact", sg.dissipated_contact_J, sc.dissipated_contact_J),
        (
            "friction",
            sg.dissipated_friction_J,
            sc.dissipated_friction_J,
        ),
    ] {
        assert!(
            y > 0.0 && (x - y).abs() <= 0.01 * y,
            "dissipated by {what} {x:e} J on the device, {y:e} J on the CPU"
        );
    }
    let (pg, pc) = (sg.stirrer_power_W.unwrap(), sc.stirrer_power_W.unwrap());
    assert!(
        pc > 0.0 && (pg - pc).abs() <= 0.01 * pc,
        "stirrer power {pg} W on the device, {pc} W on the CPU"
    );
    let (fg, fc) = (&sg.guards, &sc.guards);
    assert_eq!(fg.lubrication_integrator.as_deref(), Some("implicit"));
    assert_eq!(fg.film_solves, fc.film_solves);
    assert_eq!(fg.film_solves_unconverged, Some(0));
    let (ig, ic) = (
        fg.film_iterations_mean.unwrap(),
        fc.film_iterations_mean.unwrap(),
    );
    assert!((ig - ic).abs() <= 0.1 * ic, "iterations {ig} against {ic}");
    assert!(
        sg.energy_balance_error_run <= 0.02,
        "energy balance error {}",
        sg.energy_balance_error_run
    );
}

/// What the device does not step is refused before anything runs, each naming what to change:
/// the analysis, beads of two sizes; and a backend that does not exist.
#[test]
fn the_gpu_backend_refuses_what_it_does_not_step() {
    for (args, says) in [
        (
            &["run", "two-beads", "--backend", "gpu", "--analysis"][..],
            "--analysis",
        ),
        (
            &[
                "run",
                "two-beads",
                "--set",
                "numerics.backend=\"gpu\"",
                "--set",
                "analysis.collisions=true",
            ][..],
            "`analysis`",
        ),
        (
            &["run", "two-beads", "--set", "numerics.backend=\"tpu\""][..],
            "expected \"cpu\" or \"gpu\"",
        ),
        (
            &[
                "run",
                "two-beads",
                "--backend",
                "gpu",
                "--set",
                "beads.list=[{position=[0.0,0.0,0.0],diameter=1.8e-3},\
                 {position=[0.0,0.0,0.003],diameter=1.2e-3}]",
            ][..],
            "beads of one size",
        ),
    ] {
        let out = fresh_dir("backend", "refused");
        let mut all = args.to_vec();
        if args[0] == "run" {
            all.extend(["-q", "--out", out.to_str().unwrap()]);
        }
        let (ok, _, err) = beadmill(&all);
        assert!(!ok && err.contains(says), "{all:?}: {err}");
        assert!(
            !out.join("summary.json").exists(),
            "{all:?} wrote a summary"
        );
    }
}

/// `render --backend gpu` draws its frames from the beads the device stepped: the frames asked
/// for, and a summary that names the device.
#[test]
fn render_draws_the_frames_of_a_gpu_run() {
    if !crate::adapter_or_skip("render_draws_the_frames_of_a_gpu_run") {
        return;
    }
    let out = fresh_dir("backend", "render");
    let (ok, _, err) = beadmill(&[
        "render",
        "two-beads",
        "--backend",
        "gpu",
        "--frames",
        "3",
        "--width",
        "64",
        "--height",
        "48",
        "-q",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    for k in 0..3 {
        assert!(out.join(format!("frame_{k:05}.png")).exists(), "frame {k}");
    }
    assert!(!out.join("frame_00003.png").exists());
    let s = Summary::read(&out).unwrap();
    assert!(
        s.completed && s.backend.starts_with("gpu: "),
        "{}",
        s.backend
    );
}
