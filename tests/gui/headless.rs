//! The front ends that need no screen, as a user calls them: `render` to PNG frames and to an
//! H.264 video, rerun recordings to a file and streamed to a server, VTK files, and the
//! window itself driven under `xvfb-run`. Each output is read back by an independent reader:
//! the `image` crate, `ffprobe`, the rerun SDK for Python, a strict legacy-VTK parser.
//!
//! Needs what `scripts/setup-debian.sh --render` installs: a Vulkan driver, ffmpeg, Xvfb and
//! the rerun SDK for Python in `~/.cache/beadmill-venv` (or the Python named by
//! `BEADMILL_PYTHON`).

use crate::common::bin;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tempdir(tag: &str) -> PathBuf {
    crate::common::fresh_dir("headless", tag)
}

/// Runs beadmill and returns its standard output; it must succeed. A run killed by a signal
/// is run once more, its death printed: one `render --connect` of the CI's died of SIGSEGV
/// once and passed in six runs of this suite and 200 runs of the command on their own here,
/// which did not show why. A second death fails, as any other failure does.
fn beadmill(args: &[&str]) -> String {
    let runtime = tempdir("xdg");
    let run = || {
        Command::new(bin())
            .args(args)
            .env("XDG_RUNTIME_DIR", &runtime)
            .output()
            .unwrap()
    };
    let mut o = run();
    if o.status.code().is_none() {
        eprintln!(
            "beadmill {args:?} ended with {}, run again: {}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        );
        o = run();
    }
    assert!(
        o.status.success(),
        "beadmill {args:?} ended with {}: {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into()
}

fn python() -> PathBuf {
    let p = std::env::var_os("BEADMILL_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").expect("HOME"))
                .join(".cache/beadmill-venv/bin/python")
        });
    assert!(
        p.exists(),
        "{} not found: run scripts/setup-debian.sh --render (it installs the rerun SDK)",
        p.display()
    );
    p
}

fn rrd_summary(file: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/tools/rrd_summary.py");
    let o = Command::new(python())
        .arg(script)
        .arg(file)
        .env("RERUN_ANALYTICS", "0")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "rrd_summary: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn png(path: &Path) -> image::RgbaImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8()
}

/// Pixels of a saturated colour (beads: the colour map), as opposed to greys (background,
/// walls, panels).
fn coloured(img: &image::RgbaImage, x0: u32, x1: u32) -> usize {
    img.enumerate_pixels()
        .filter(|(x, _, p)| {
            let (hi, lo) = (p[0].max(p[1]).max(p[2]), p[0].min(p[1]).min(p[2]));
            *x >= x0 && *x < x1 && hi - lo > 40
        })
        .count()
}

const SCENE: &[&str] = &["ls1-small", "--set", "beads.settle=0.002"];

#[test]
fn render_writes_exactly_the_frames_asked_and_the_same_seed_gives_the_same_pixels() {
    if !crate::adapter_or_skip(
        "render_writes_exactly_the_frames_asked_and_the_same_seed_gives_the_same_pixels",
    ) {
        return;
    }
    let (a, b) = (tempdir("a"), tempdir("b"));
    for d in [&a, &b] {
        let mut args = vec!["render"];
        args.extend_from_slice(SCENE);
        // The cut plane opens the chamber towards the camera: the beads show in full colour.
        args.extend_from_slice(&[
            "--frames",
            "4",
            "--width",
            "320",
            "--height",
            "200",
            "--cut-plane",
            "y=0",
            "-q",
        ]);
        args.extend_from_slice(&["--out", d.to_str().unwrap()]);
        beadmill(&args);
    }
    let mut names: Vec<String> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".png"))
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "frame_00000.png",
            "frame_00001.png",
            "frame_00002.png",
            "frame_00003.png"
        ]
    );
    // The frames are the samples of a run: its time series has a row per frame, at
    // k × speed / fps (the default 0.02 / 30) to within a step, and its summary is complete.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["completed"], true);
    let dt = summary["dt"].as_f64().unwrap();
    let ts = std::fs::read_to_string(a.join("timeseries.csv")).unwrap();
    let times: Vec<f64> = ts
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(times.len(), names.len(), "{times:?}");
    for (k, t) in times.iter().enumerate() {
        let want = k as f64 * 0.02 / 30.0;
        assert!((t - want).abs() <= dt, "frame {k} at t = {t}, not {want}");
    }
    for n in &names {
        let (ia, ib) = (png(&a.join(n)), png(&b.join(n)));
        assert_eq!(ia.dimensions(), (320, 200));
        assert!(coloured(&ia, 0, 320) > 500, "{n}: no bead pixels");
        let differ = ia
            .pixels()
            .zip(ib.pixels())
            .filter(|(p, q)| p.0.iter().zip(q.0).any(|(x, y)| x.abs_diff(y) > 2))
            .count();
        assert!(
            differ <= 32,
            "{n}: {differ} pixels differ between identical runs"
        );
    }
}

/// Ctrl-C during `render` leaves the frames drawn and a checkpoint; `--resume` draws the rest,
/// and the frames, time series and beads equal an uninterrupted render's (to the byte: the
/// same state drawn by the same renderer, in a fixed colour range, since the automatic one
/// starts afresh on resuming). A video cannot be continued and is refused.
#[test]
fn an_interrupted_render_resumes_into_the_same_frames() {
    if !crate::adapter_or_skip("an_interrupted_render_resumes_into_the_same_frames") {
        return;
    }
    let args = |out: &Path| -> Vec<String> {
        let mut v: Vec<String> = ["render"].iter().map(|s| s.to_string()).collect();
        v.extend(SCENE.iter().map(|s| s.to_string()));
        for a in [
            "--frames",
            "24",
            "--width",
            "160",
            "--height",
            "100",
            "--cut-plane",
            "y=0",
            "--range",
            "0:3",
            "-q",
            "--out",
        ] {
            v.push(a.into());
        }
        v.push(out.to_str().unwrap().into());
        v
    };
    let whole = tempdir("render-whole");
    let a = args(&whole);
    beadmill(&a.iter().map(String::as_str).collect::<Vec<_>>());

    let cut = tempdir("render-cut");
    let child = Command::new(bin())
        .args(args(&cut))
        .env("XDG_RUNTIME_DIR", tempdir("xdg"))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    while !cut.join("frame_00003.png").exists() {
        assert!(t.elapsed().as_secs() < 60, "the render drew no frames");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let out = crate::common::interrupt(child);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--resume"),
        "the render was not interrupted: {err}"
    );
    assert!(cut.join("resume.json").exists() && !cut.join("summary.json").exists());
    let drawn = std::fs::read_dir(&cut)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .ends_with(".png")
        })
        .count();
    assert!(drawn < 24, "all {drawn} frames drawn before the interrupt");

    let mut video = args(&cut);
    video.extend(["--resume", "--video", "x.mp4"].map(String::from));
    let o = Command::new(bin()).args(&video).output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("PNG frames only"), "{e}");

    let mut resume = args(&cut);
    resume.push("--resume".into());
    beadmill(&resume.iter().map(String::as_str).collect::<Vec<_>>());
    for k in 0..24 {
        let n = format!("frame_{k:05}.png");
        assert_eq!(
            std::fs::read(whole.join(&n)).unwrap(),
            std::fs::read(cut.join(&n)).unwrap(),
            "{n} differs from the uninterrupted render's"
        );
    }
    for f in ["timeseries.csv", "beads.csv"] {
        assert_eq!(
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(cut.join(f)).unwrap(),
            "{f}"
        );
    }
    assert!(!cut.join("resume.json").exists());
}

#[test]
fn video_is_h264_of_the_requested_size_and_frame_count() {
    if !crate::adapter_or_skip("video_is_h264_of_the_requested_size_and_frame_count") {
        return;
    }
    let d = tempdir("video");
    let video = d.join("mill.mp4");
    let mut args = vec!["render"];
    args.extend_from_slice(SCENE);
    args.extend_from_slice(&[
        "--frames", "12", "--width", "320", "--height", "240", "--no-png", "-q", "--out",
    ]);
    args.push(d.to_str().unwrap());
    args.extend_from_slice(&["--video", video.to_str().unwrap()]);
    beadmill(&args);
    let o = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-select_streams",
            "v:0",
            "-count_frames",
            "-show_entries",
        ])
        .args([
            "stream=codec_name,width,height,pix_fmt,nb_read_frames",
            "-of",
            "default=nw=1",
        ])
        .arg(&video)
        .output()
        .expect("ffprobe (Debian package ffmpeg)");
    let info = String::from_utf8_lossy(&o.stdout);
    for want in [
        "codec_name=h264",
        "width=320",
        "height=240",
        "pix_fmt=yuv420p",
        "nb_read_frames=12",
    ] {
        assert!(info.contains(want), "{want} not in {info}");
    }
    assert!(!d.join("frame_00000.png").exists(), "--no-png wrote frames");
}

/// Parses a legacy ASCII VTK PolyData file strictly (format version 3.0): header, POINTS,
/// VERTICES and the POINT_DATA arrays, each with exactly the counts it declares. Returns the
/// point count and the names of the point arrays.
fn parse_vtk(text: &str) -> (usize, Vec<String>) {
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("# vtk DataFile Version 3.0"));
    assert!(
        lines
            .next()
            .is_some_and(|l| !l.is_empty() && l.len() <= 256),
        "title line"
    );
    assert_eq!(lines.next(), Some("ASCII"));
    assert_eq!(lines.next(), Some("DATASET POLYDATA"));
    let head: Vec<&str> = lines.next().unwrap().split(' ').collect();
    assert_eq!(&head[..], &["POINTS", head[1], "double"]);
    let n: usize = head[1].parse().unwrap();
    for _ in 0..n {
        let l = lines.next().expect("truncated");
        let v: Vec<f64> = l.split(' ').map(|x| x.parse().expect("number")).collect();
        assert_eq!(v.len(), 3, "line `{l}`");
        assert!(v.iter().all(|x| x.is_finite()));
    }
    let rest: Vec<&str> = text.lines().skip(5 + n).collect();
    assert_eq!(rest[0], format!("VERTICES {n} {}", 2 * n));
    for (i, l) in rest[1..=n].iter().enumerate() {
        assert_eq!(*l, format!("1 {i}"));
    }
    assert_eq!(rest[n + 1], format!("POINT_DATA {n}"));
    let mut arrays = Vec::new();
    let mut k = n + 2;
    while k < rest.len() {
        let f: Vec<&str> = rest[k].split(' ').collect();
        let (name, width, skip) = match f[0] {
            "SCALARS" => {
                assert_eq!(rest[k + 1], "LOOKUP_TABLE default");
                (f[1], 1, 2)
            }
            "VECTORS" => (f[1], 3, 1),
            other => panic!("unexpected section {other}"),
        };
        for l in &rest[k + skip..k + skip + n] {
            assert_eq!(
                l.split(' ').filter(|x| x.parse::<f64>().is_ok()).count(),
                width,
                "{name}: `{l}`"
            );
        }
        arrays.push(name.to_string());
        k += skip + n;
    }
    (n, arrays)
}

#[test]
fn vtk_files_parse_and_hold_every_bead() {
    let d = tempdir("vtk");
    let vtk = d.join("vtk");
    let out = d.join("run");
    beadmill(&[
        "run",
        "box-settle",
        "--set",
        "run.duration=0.004",
        "--set",
        "run.sample_every=0.001",
        "-q",
        "--out",
        out.to_str().unwrap(),
        "--vtk",
        vtk.to_str().unwrap(),
    ]);
    let beads = std::fs::read_to_string(out.join("beads.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    let mut files: Vec<PathBuf> = std::fs::read_dir(&vtk)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "vtk"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 5, "t = 0 and four samples");
    for f in &files {
        let (n, arrays) = parse_vtk(&std::fs::read_to_string(f).unwrap());
        assert_eq!(n, beads);
        assert_eq!(
            arrays,
            ["radius", "diameter", "velocity", "angular_velocity"]
        );
    }
    let series: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(vtk.join("beads.vtk.series")).unwrap())
            .unwrap();
    assert_eq!(series["files"].as_array().unwrap().len(), 5);
}

#[test]
fn a_recording_holds_the_entities_beads_and_steps_logged() {
    let d = tempdir("rrd");
    let rrd = d.join("run.rrd");
    beadmill(&[
        "run",
        "ls1-small",
        "--set",
        "beads.settle=0.002",
        "--set",
        "run.duration=0.002",
        "--set",
        "run.sample_every=5e-4",
        "-q",
        "--out",
        d.join("run").to_str().unwrap(),
        "--rrd",
        rrd.to_str().unwrap(),
    ]);
    let s = rrd_summary(&rrd);
    let entities: Vec<&str> = s["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for e in [
        "/world/beads",
        "/world/stirrer",
        "/metrics/stirrer_torque",
        "/metrics/stirrer_power",
        "/metrics/kinetic_energy",
        "/timing/pairs",
    ] {
        assert!(entities.contains(&e), "{e} missing from {entities:?}");
    }
    let steps = s["steps"].as_array().unwrap();
    // t = 0 and every 0.5 ms of 2 ms: five samples, at increasing steps.
    assert_eq!(steps.len(), 5, "{steps:?}");
    assert!(steps.windows(2).all(|w| w[0].as_i64() < w[1].as_i64()));
    for p in s["points"].as_array().unwrap() {
        assert_eq!(p.as_u64(), Some(4000));
    }
}

/// The real rerun binary inside the Python package (the `rerun` script is a shim whose PID
/// would not stop the server).
fn rerun_binary() -> PathBuf {
    let venv = python().parent().unwrap().parent().unwrap().to_path_buf();
    for lib in std::fs::read_dir(venv.join("lib")).unwrap() {
        let p = lib
            .unwrap()
            .path()
            .join("site-packages/rerun_sdk/rerun_cli/rerun");
        if p.exists() {
            return p;
        }
    }
    panic!("no rerun_cli/rerun under {}", venv.display());
}

#[test]
fn connect_streams_the_recording_to_a_server() {
    if !crate::adapter_or_skip("connect_streams_the_recording_to_a_server") {
        return;
    }
    let d = tempdir("connect");
    let saved = d.join("received.rrd");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut server = Command::new(rerun_binary())
        .args(["--bind", "127.0.0.1", "--port", &port.to_string(), "--save"])
        .arg(&saved)
        .env("RERUN_ANALYTICS", "0")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until it listens.
    let t = std::time::Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t.elapsed().as_secs() < 30, "the rerun server did not start");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    beadmill(&[
        "render",
        "two-beads",
        "--frames",
        "3",
        "--width",
        "160",
        "--height",
        "120",
        "--no-png",
        "-q",
        "--out",
        d.to_str().unwrap(),
        "--connect",
        &url,
    ]);
    // The server writes as it receives; give it a moment, then stop it by its own PID.
    std::thread::sleep(std::time::Duration::from_millis(800));
    server.kill().unwrap();
    server.wait().unwrap();
    let s = rrd_summary(&saved);
    assert_eq!(s["steps"].as_array().unwrap().len(), 3);
    assert!(s["points"]
        .as_array()
        .unwrap()
        .iter()
        .all(|p| p.as_u64() == Some(2)));
}

#[test]
fn the_window_under_xvfb_shows_panels_and_beads() {
    if !crate::adapter_or_skip("the_window_under_xvfb_shows_panels_and_beads") {
        return;
    }
    let d = tempdir("view");
    let shot = d.join("shot.png");
    let runtime = tempdir("view-xdg");
    let o = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1280x800x24"])
        .arg(bin())
        .args(["view", "ls1-small", "--frames", "30", "--screenshot"])
        .arg(&shot)
        .env("XDG_RUNTIME_DIR", &runtime)
        .output()
        .expect("xvfb-run (Debian packages xvfb xauth)");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = png(&shot);
    assert_eq!(img.dimensions(), (1280, 800));
    // The left panel: egui's dark grey fills most of its column.
    let panel = img
        .enumerate_pixels()
        .filter(|(x, y, p)| *x < 200 && *y > 700 && p[0] == p[1] && p[1] == p[2] && p[0] < 60)
        .count();
    assert!(panel > 200 * 100 / 2, "panel pixels: {panel}");
    // The mill between the panels: beads in colour-map colours.
    assert!(
        coloured(&img, 260, 990) > 5000,
        "bead pixels: {}",
        coloured(&img, 260, 990)
    );
}

/// Coloured pixels between the panels whose four neighbours have exactly their colour: the
/// flat cells of a coarse-grained map (beads are shaded, so few of their pixels qualify).
fn flat_coloured(img: &image::RgbaImage, x0: u32, x1: u32) -> usize {
    let (w, h) = img.dimensions();
    let mut n = 0;
    for y in 1..h - 1 {
        for x in x0.max(1)..x1.min(w - 1) {
            let p = img.get_pixel(x, y);
            let (hi, lo) = (p[0].max(p[1]).max(p[2]), p[0].min(p[1]).min(p[2]));
            if hi - lo > 40
                && [(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)]
                    .iter()
                    .all(|&(u, v)| img.get_pixel(u, v) == p)
            {
                n += 1;
            }
        }
    }
    n
}

/// `view --cut-plane x=… --field` draws the coarse-grained speed on the plane: the frame gains
/// a large area of flat map-coloured cells that the same view without the field lacks.
#[test]
fn the_window_draws_the_coarse_grained_field_on_the_cut_plane() {
    if !crate::adapter_or_skip("the_window_draws_the_coarse_grained_field_on_the_cut_plane") {
        return;
    }
    let d = tempdir("view-field");
    let runtime = tempdir("view-field-xdg");
    let mut flat = Vec::new();
    for field in [false, true] {
        let shot = d.join(format!("shot-{field}.png"));
        let mut args: Vec<&str> = vec!["view"];
        args.extend(SCENE);
        args.extend(["--frames", "40", "--cut-plane", "x=0.03", "--screenshot"]);
        let o = Command::new("xvfb-run")
            .args(["-a", "-s", "-screen 0 1280x800x24"])
            .arg(bin())
            .args(&args)
            .arg(&shot)
            .args(field.then_some("--field"))
            .env("XDG_RUNTIME_DIR", &runtime)
            .output()
            .expect("xvfb-run (Debian packages xvfb xauth)");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        flat.push(flat_coloured(&png(&shot), 330, 960));
    }
    assert!(
        flat[1] > 3 * flat[0] + 5000,
        "flat map-coloured pixels without the field {}, with it {}",
        flat[0],
        flat[1]
    );
}

/// `render --field` draws the coarse-grained field on the cut plane (flat map-coloured cells
/// the same frame without it lacks) and refuses a plane it cannot grid or a region colouring.
#[test]
fn render_draws_the_coarse_grained_field_and_refuses_what_it_cannot_grid() {
    if !crate::adapter_or_skip(
        "render_draws_the_coarse_grained_field_and_refuses_what_it_cannot_grid",
    ) {
        return;
    }
    let mut flat = Vec::new();
    for field in [false, true] {
        let d = tempdir(&format!("render-field-{field}"));
        let mut args = vec!["render"];
        args.extend_from_slice(SCENE);
        args.extend_from_slice(&[
            "--frames",
            "1",
            "--width",
            "480",
            "--height",
            "320",
            "--cut-plane",
            "x=0.03",
            "-q",
            "--out",
            d.to_str().unwrap(),
        ]);
        if field {
            args.push("--field");
        }
        beadmill(&args);
        flat.push(flat_coloured(&png(&d.join("frame_00000.png")), 0, 480));
    }
    assert!(
        flat[1] > 3 * flat[0] + 2000,
        "flat map-coloured pixels without the field {}, with it {}",
        flat[0],
        flat[1]
    );
    let d = tempdir("render-field-refused");
    for (extra, says) in [
        (
            &["--cut-plane", "1,1,0=0", "--field"][..],
            "normal to x, y or z",
        ),
        (
            &["--cut-plane", "x=0.03", "--field", "--color-by", "region"][..],
            "speed or spin",
        ),
    ] {
        let o = Command::new(bin())
            .args(["render", "ls1-small", "--frames", "1", "-q", "--out"])
            .arg(&d)
            .args(extra)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(says),
            "{extra:?}: {err}"
        );
    }
}
