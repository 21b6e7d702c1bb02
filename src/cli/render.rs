//! `render` (offscreen frames, video, recordings) and `view` (the window).

use super::args::{Overrides, Progress, RecordArgs, Scale, DEFAULT_SCENE};
use anyhow::{bail, Context, Result};
use beadmill::scene::{self, SceneSource};
use std::path::PathBuf;

#[derive(clap::Args, Clone, Debug)]
pub struct RenderArgs {
    /// Scene file or preset name.
    #[arg(default_value = DEFAULT_SCENE)]
    scene: String,
    /// Folder for the frames (frame_00000.png, …).
    #[arg(long, default_value = "frames")]
    out: PathBuf,
    #[arg(long, default_value_t = 1280)]
    width: u32,
    #[arg(long, default_value_t = 720)]
    height: u32,
    /// Frames per second of video.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Number of frames (default 60).
    #[arg(long, conflicts_with = "duration")]
    frames: Option<usize>,
    /// Seconds of video (frames = duration × fps).
    #[arg(long)]
    duration: Option<f64>,
    /// Real-time factor: simulated seconds per second of video (0.02 = 50× slow motion).
    #[arg(long, default_value_t = 0.02)]
    speed: f64,
    /// View: default (three-quarter), x, y or z (along an axis), or YAW,PITCH[,ZOOM] in
    /// degrees (zoom: distance factor, 0.5 = twice as close).
    #[arg(long, default_value = "default")]
    camera: String,
    /// Cut plane: AXIS=OFFSET hides what lies beyond (e.g. y=0), AXIS=OFFSET:THICKNESS shows
    /// only a slab (x=0.1:0.0115), NX,NY,NZ=OFFSET a free normal; metres.
    #[arg(long, value_name = "PLANE")]
    cut_plane: Option<String>,
    /// Draw the coarse-grained speed (or spin, with --color-by spin) on the cut plane, averaged
    /// over the last 8 frames and coloured like the beads; needs an x, y or z --cut-plane.
    #[arg(long, requires = "cut_plane")]
    field: bool,
    /// Colour beads by speed (m/s), spin (rad/s) or region (1B … 3F).
    #[arg(long, default_value = "speed", value_parser = ["speed", "spin", "region"])]
    color_by: String,
    /// Fixed colour range LO:HI (default: 0 … the 98th percentile of the frame, rising at once
    /// and falling by at most 5% a frame).
    #[arg(long, value_name = "LO:HI")]
    range: Option<String>,
    /// Also encode the frames as an H.264 MP4 (needs ffmpeg).
    #[arg(long, value_name = "FILE")]
    video: Option<PathBuf>,
    /// Do not write PNG frames (with --video or --rrd only).
    #[arg(long)]
    no_png: bool,
    #[command(flatten)]
    record: RecordArgs,
    /// Log the rendered frames into the recording as images.
    #[arg(long)]
    rrd_frames: bool,
    /// Write one VTK file per frame into this folder.
    #[arg(long, value_name = "DIR")]
    vtk: Option<PathBuf>,
    #[command(flatten)]
    overrides: Overrides,
    #[command(flatten)]
    scale: Scale,
    /// Start from a checkpoint written by `beadmill fill` instead of filling and settling.
    #[arg(long, value_name = "STATE")]
    from: Option<PathBuf>,
    /// Continue a render into the same --out folder that was interrupted (Ctrl-C or SIGTERM)
    /// from the checkpoint it saved there: the frames written are kept and the next ones
    /// follow. PNG frames only (a video or a recording cannot be continued). The automatic
    /// colour range and the --field mean start afresh: with a fixed --range and no --field the
    /// frames are those of an uninterrupted render.
    #[arg(long, conflicts_with = "from")]
    resume: bool,
    #[command(flatten)]
    progress: Progress,
}

#[derive(clap::Args)]
pub struct ViewArgs {
    /// Scene file or preset name.
    #[arg(default_value = DEFAULT_SCENE)]
    scene: String,
    #[command(flatten)]
    overrides: Overrides,
    /// Close after this many frames (scripted use, e.g. under xvfb-run in CI).
    #[arg(long)]
    frames: Option<usize>,
    /// Save the last frame (panels included) as this PNG; needs --frames.
    #[arg(long, value_name = "FILE", requires = "frames")]
    screenshot: Option<PathBuf>,
    #[arg(long, default_value_t = 1280)]
    width: u32,
    #[arg(long, default_value_t = 800)]
    height: u32,
    #[command(flatten)]
    scale: Scale,
    /// Start with this cut plane (as `render --cut-plane`): AXIS=OFFSET hides what lies
    /// beyond, AXIS=OFFSET:THICKNESS shows only a slab; metres.
    #[arg(long, value_name = "PLANE")]
    cut_plane: Option<String>,
    /// Start with the coarse-grained field (speed, or spin when colouring by spin) drawn
    /// on the cut plane; needs an x, y or z plane.
    #[arg(long, requires = "cut_plane")]
    field: bool,
}

impl ViewArgs {
    /// The window on the default scene, as `beadmill` alone opens it.
    pub fn default_scene() -> Self {
        Self {
            scene: DEFAULT_SCENE.into(),
            overrides: Overrides::default(),
            frames: None,
            screenshot: None,
            width: 1280,
            height: 800,
            scale: Scale::default(),
            cut_plane: None,
            field: false,
        }
    }
}

/// Opens the window; runs on the main thread, which the window's event loop must own.
pub fn view(a: ViewArgs) -> Result<()> {
    let cut = a
        .cut_plane
        .as_deref()
        .map(beadmill::render::CutPlane::parse)
        .transpose()?;
    if a.field && cut.and_then(|c| c.axis()).is_none() {
        bail!("--field needs a cut plane normal to x, y or z (e.g. --cut-plane x=0.03)");
    }
    if a.frames == Some(0) {
        bail!("--frames must be at least 1");
    }
    beadmill::ui::run(beadmill::ui::ViewOptions {
        scene: a.scene,
        set: a.overrides.sets(),
        beads: a.scale.beads,
        frames: a.frames,
        screenshot: a.screenshot,
        width: a.width,
        height: a.height,
        cut,
        field: a.field,
    })
}

pub fn render(a: RenderArgs) -> Result<()> {
    use beadmill::render::{ColourBy, CutPlane, View};
    let source = SceneSource::resolve(&a.scene)?;
    let sc = scene::load_scaled(&source, &a.overrides.sets(), a.scale.beads)?;
    let built = sc.build(&source)?;
    for n in &built.notes {
        eprintln!("note: {n}");
    }
    if !(a.fps > 0.0 && a.fps.is_finite()) {
        bail!("--fps must be positive, got {}", a.fps);
    }
    if !(a.speed > 0.0 && a.speed.is_finite()) {
        bail!("--speed must be positive, got {}", a.speed);
    }
    let frames = match (a.frames, a.duration) {
        (Some(n), _) => n,
        (None, Some(d)) if d > 0.0 && d.is_finite() => (d * a.fps).round() as usize,
        (None, Some(d)) => bail!("--duration must be positive, got {d}"),
        (None, None) => 60,
    };
    if frames == 0 {
        bail!("nothing to render: --frames is 0");
    }
    let (view, orbit) = match View::parse(&a.camera) {
        Some(v) => (v, None),
        None => {
            let v: Vec<f32> = a
                .camera
                .split(',')
                .map(|t| t.trim().parse::<f32>())
                .collect::<std::result::Result<_, _>>()
                .ok()
                .filter(|v: &Vec<f32>| {
                    (2..=3).contains(&v.len()) && v.iter().all(|x| x.is_finite())
                })
                .with_context(|| {
                    format!(
                        "--camera `{}`: expected default, x, y, z or YAW,PITCH[,ZOOM] in degrees",
                        a.camera
                    )
                })?;
            (
                View::Perspective,
                Some((v[0], v[1], v.get(2).copied().unwrap_or(1.0))),
            )
        }
    };
    let cut = match &a.cut_plane {
        Some(c) => CutPlane::parse(c)?,
        None => CutPlane::default(),
    };
    let range = match &a.range {
        Some(r) => {
            let (lo, hi) = r
                .split_once(':')
                .and_then(|(l, h)| Some((l.parse::<f32>().ok()?, h.parse::<f32>().ok()?)))
                .filter(|(l, h)| h > l)
                .with_context(|| format!("--range `{r}`: expected LO:HI with HI > LO"))?;
            Some((lo, hi))
        }
        None => None,
    };
    let colour_by = ColourBy::parse(&a.color_by).expect("clap checked");
    let regions = sc
        .chamber()
        .map(|(radius, length)| beadmill::analysis::regions::Regions { radius, length });
    if colour_by == ColourBy::Region && regions.is_none() {
        bail!(
            "--color-by region needs a mill or drum scene (regions divide a cylindrical chamber)"
        );
    }
    if a.video.is_some() {
        beadmill::headless::require_ffmpeg()?;
    }
    let field = if a.field {
        let axis = cut
            .axis()
            .context("--field needs a cut plane normal to x, y or z (e.g. --cut-plane x=0.03)")?;
        if colour_by == ColourBy::Region {
            bail!("--field shows speed or spin: use it with --color-by speed or spin");
        }
        let thickness = match cut.mode {
            beadmill::render::CutMode::Slab { half_thickness } => Some(2.0 * half_thickness as f64),
            _ => None,
        };
        Some((
            sc.slab_at(axis, cut.offset as f64, thickness)
                .context("--field: this scene has no domain to grid")?,
            sc.material.density,
        ))
    } else {
        None
    };
    let progress = a.progress.shown();
    let domain = sc.domain().unwrap_or_else(|| built.world.beads.bounds());
    let start = match (&a.from, a.resume) {
        (Some(p), _) => beadmill::run::Start::Checkpoint(p),
        (None, true) => beadmill::run::Start::Resume,
        (None, false) => beadmill::run::Start::Scene,
    };
    let job = beadmill::headless::Job {
        out: a.out.clone(),
        width: a.width,
        height: a.height,
        fps: a.fps,
        frames,
        speed: a.speed,
        view,
        orbit,
        cut,
        colour_by,
        range,
        video: a.video.clone(),
        png: !a.no_png,
        record: a.record.sink(),
        record_frames: a.rrd_frames,
        record_subsample: a.record.rrd_subsample,
        vtk: a.vtk.clone(),
        progress,
        field,
    };
    let done =
        beadmill::headless::render(&job, &sc, &source.origin, built, start, domain, regions)?;
    let s = &done.summary;
    println!(
        "{}: {} frames of {}×{} ({} steps, {:.1} s wall, {:.1} ms per frame to render) on {}, energy balance error {:.2e}",
        sc.name,
        done.frames,
        a.width,
        a.height,
        s.steps,
        s.wall_time_s,
        1e3 * done.render_s / done.frames as f64,
        done.adapter,
        s.energy_balance_error
    );
    println!(
        "wrote {}/{{summary.json,timeseries.csv,beads.csv}}",
        a.out.display()
    );
    if job.png {
        println!(
            "wrote {}/frame_00000.png … frame_{:05}.png",
            a.out.display(),
            frames - 1
        );
    }
    if let Some(v) = &a.video {
        println!("wrote {}", v.display());
    }
    if let Some(p) = &a.record.rrd {
        println!("wrote {}", p.display());
    }
    Ok(())
}
