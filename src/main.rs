//! The `beadmill` command line: run, check, presets, bench.

mod bench;
mod calibrate;
mod report;
mod sweep;
mod tradeoff;

use anyhow::{bail, Context, Result};
use beadmill::scene::{self, SceneSource};
use clap::{Parser, Subcommand};
use std::io::IsTerminal;
use std::path::PathBuf;

/// The scene `beadmill run` takes when none is named.
const DEFAULT_SCENE: &str = "ls1-small";

#[derive(Parser)]
#[command(
    name = "beadmill",
    version,
    about = "Discrete-element simulation of wet stirred bead mills",
    long_about = "Discrete-element simulation of wet stirred bead mills: spring–dashpot contacts \
with Coulomb friction, pairwise hydrodynamic lubrication between near-touching beads, analytic \
walls.\n\nA scene is a TOML file (see the README) or the name of a built-in preset \
(`beadmill presets`). Only the effects a scene declares are computed.",
    after_help = "Examples:\n  beadmill presets\n  beadmill check box-settle\n  beadmill run                      (the ls1-small mill into runs/ls1-small)\n  \
beadmill run box-settle --out runs/box\n  \
beadmill run two-beads --out runs/wet --set effects.lubrication.viscosity=0.5\n  beadmill bench --quick"
)]
struct Cli {
    /// Worker threads for the force computation (default: all cores). Results are identical
    /// for any thread count.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Option<Command>,
}

/// Changes to the scene, shared by every command that builds one.
#[derive(clap::Args, Clone, Debug, Default)]
struct Overrides {
    /// Override a scene value by its dotted TOML path, e.g.
    /// --set effects.lubrication.viscosity=0.5 (repeatable). May add a table the scene lacks;
    /// a misspelt key is an error.
    #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
    set: Vec<String>,
}

/// The scene's size.
#[derive(clap::Args, Clone, Copy, Debug, Default)]
struct Scale {
    /// Scale the scene to N beads at the same solid fraction and bead size (every length of
    /// the geometry × (N/count)^(1/3)); `--set beads.count=N` instead keeps the geometry.
    #[arg(long, value_name = "N")]
    beads: Option<usize>,
}

/// Progress on long work.
#[derive(clap::Args, Clone, Copy, Debug)]
struct Progress {
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

/// Recording the run for the rerun viewer.
#[derive(clap::Args, Clone, Debug)]
struct RecordArgs {
    /// Save a rerun recording (.rrd) of the run: beads, stirrer, scalars, timings (and the
    /// analysis). Open it with `rerun FILE`.
    #[arg(long, value_name = "FILE", conflicts_with = "connect")]
    rrd: Option<PathBuf>,
    /// Stream the recording to a running rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL")]
    connect: Option<String>,
    /// Log every K-th bead only (recordings of big mills stay small).
    #[arg(long, value_name = "K", default_value_t = 1)]
    rrd_subsample: usize,
}

#[cfg(feature = "gui")]
impl RecordArgs {
    fn sink(&self) -> Option<beadmill::record::Sink> {
        match (&self.rrd, &self.connect) {
            (Some(p), _) => Some(beadmill::record::Sink::File(p.clone())),
            (None, Some(u)) => Some(beadmill::record::Sink::Connect(u.clone())),
            _ => None,
        }
    }
}

#[cfg(feature = "gui")]
#[derive(clap::Args, Clone, Debug)]
struct RenderArgs {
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
    #[command(flatten)]
    progress: Progress,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene and write summary.json, timeseries.csv and beads.csv into --out.
    Run {
        /// Scene file or preset name.
        #[arg(default_value = DEFAULT_SCENE)]
        scene: String,
        /// Output folder (created; files in it are replaced atomically). Default: runs/NAME,
        /// NAME being the preset or the scene file's stem.
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        overrides: Overrides,
        #[command(flatten)]
        scale: Scale,
        /// Start from a checkpoint written by `beadmill fill` (or `--save-state`) instead of
        /// filling and settling. It must come from a scene with the same beads and walls;
        /// effects, speed and time step may differ.
        #[arg(long, value_name = "STATE")]
        from: Option<PathBuf>,
        /// Save the final state as this checkpoint (e.g. a mill run into its steady state, to
        /// start studies from with `--from`).
        #[arg(long, value_name = "STATE")]
        save_state: Option<PathBuf>,
        /// Continue a run into the same --out folder that was interrupted (Ctrl-C or SIGTERM),
        /// from the checkpoint it saved there; the outputs equal those of an uninterrupted run.
        #[arg(long, conflicts_with = "from")]
        resume: bool,
        /// Compute every analysis the scene allows (collision typology, regions, coarse-grained
        /// fields with their defaults) unless the scene's [analysis] asks for some; writes
        /// collisions.csv, regions.csv, coarse.csv and their plots. See `beadmill report`.
        #[arg(long)]
        analysis: bool,
        #[command(flatten)]
        record: RecordArgs,
        /// Write one VTK PolyData file per sample into this folder (positions, radii,
        /// velocities, spins) with a beads.vtk.series index for ParaView.
        #[arg(long, value_name = "DIR")]
        vtk: Option<PathBuf>,
        #[command(flatten)]
        progress: Progress,
    },
    /// Render a scene offscreen (no window or display needed) into PNG frames, and optionally
    /// an MP4 video, a rerun recording and VTK files. Frame k shows simulated time
    /// k / fps × --speed after settling.
    #[cfg(feature = "gui")]
    Render(RenderArgs),
    /// Watch and steer a scene live in a window: stirrer speed, viscosity, effects, a cut plane
    /// coloured by speed, spin or region, live torque and power plots. `beadmill` with no
    /// command opens it on ls1-small when a display is available.
    #[cfg(feature = "gui")]
    View {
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
    },
    /// Turn a finished run folder into one self-contained page, DIR/report.html: the summary
    /// numbers, the analysis tables and every plot of the run.
    Report {
        /// A folder written by `beadmill run`.
        dir: PathBuf,
    },
    /// Fill a scene's beads, settle them under gravity with the rotating parts still
    /// (`beads.settle` seconds), and save the state as a checkpoint for `run --from`.
    Fill {
        scene: String,
        /// Checkpoint file to write.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
        #[command(flatten)]
        scale: Scale,
        #[command(flatten)]
        progress: Progress,
    },
    /// Power curves: run a mill over a grid of stirrer speeds and viscosities, every point from
    /// one filled checkpoint (DIR/fill.state), and write DIR/power.csv. Points already
    /// finished in DIR are kept, so an interrupted sweep resumes and shards can share DIR.
    Sweep {
        /// A mill scene (a stirrer with `rpm`).
        scene: String,
        /// Speeds, rpm: START:END:STEP (inclusive) or a comma list.
        #[arg(long, default_value = "1000:4000:500")]
        rpm: String,
        /// Viscosities, Pa s: a comma list or START:END:STEP (0 = dry).
        #[arg(long, default_value = "0")]
        viscosity: String,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Points run side by side as separate processes (the cores are shared out).
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Run only every N-th point starting at the I-th (I/N, 1-based), for a batch
        /// scheduler's array jobs.
        #[arg(long, default_value = "1/1")]
        shard: String,
        #[command(flatten)]
        overrides: Overrides,
        #[command(flatten)]
        progress: Progress,
    },
    /// Fit the friction coefficient to measured dry net power against speed, then each
    /// liquid's simulation viscosity at one speed (least squares over candidate sweeps, all
    /// from one fill), and write the residual curves. DATA is CSV: `rpm,liquid,power_W`, with
    /// `liquid` = `dry` for the dry mill.
    Calibrate {
        /// A mill scene.
        scene: String,
        /// Measured net power, CSV `rpm,liquid,power_W`.
        #[arg(long)]
        data: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Friction candidates: START:END:STEP or a comma list.
        #[arg(long, default_value = "0.1:0.5:0.05")]
        friction: String,
        /// Viscosity candidates, Pa s: a comma list or START:END:STEP.
        #[arg(long, default_value = "0.01,0.02,0.05,0.1,0.2,0.5,1")]
        viscosity: String,
        /// Speed (rpm) at which each liquid's viscosity is fitted (default: its first row).
        #[arg(long)]
        at: Option<f64>,
        /// Runs side by side as separate processes.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        #[command(flatten)]
        overrides: Overrides,
        #[command(flatten)]
        progress: Progress,
    },
    /// Validate a scene and print what a run would compute: effects, time step and the bound
    /// that set it, neighbour range, memory.
    Check {
        scene: String,
        #[command(flatten)]
        overrides: Overrides,
        #[command(flatten)]
        scale: Scale,
    },
    /// What an accuracy knob buys and costs on a scene: one run per value from one fill, each
    /// timed and compared with the reference (the first value, or --reference) in its steady
    /// power (mills) or final kinetic energy, and with --analysis in its collision-mode shares and
    /// coarse-grained speed field. Writes DIR/tradeoff.csv, tradeoff.md and tradeoff.svg/png.
    Tradeoff {
        /// Scene file or preset name.
        scene: String,
        /// NAME=v1,v2,...: dt (seconds, or a factor of the automatic step like 0.5x),
        /// steps_per_contact, skin, outer_cutoff, log_terms (on, off: the films' logarithmic
        /// terms, i.e. all but the leading squeeze term), stiffness (× youngs_modulus),
        /// bead_scale (× bead diameter at the same fill; each setting fills its own beads),
        /// lubrication (explicit, implicit), precision (f64 only), or any scene key path. List
        /// the finest value first.
        #[arg(long)]
        knob: String,
        /// The value the others are measured against (default: the first).
        #[arg(long)]
        reference: Option<String>,
        /// Output folder; finished runs in it are kept and reused.
        #[arg(long)]
        out: PathBuf,
        /// Also compare the collision-mode shares and the coarse-grained speed field.
        #[arg(long)]
        analysis: bool,
        #[command(flatten)]
        overrides: Overrides,
        #[command(flatten)]
        progress: Progress,
        /// Start every setting from this checkpoint (e.g. a steady state saved by
        /// `run --save-state`) instead of a fresh fill of the scene.
        #[arg(long, value_name = "STATE")]
        from: Option<PathBuf>,
    },
    /// List the built-in scenes.
    Presets,
    /// Measure particle-steps per second on a settled box-settle packing and the full ls1
    /// mill, dry and wet, with the time of each stage.
    Bench {
        /// A smaller, shorter measurement (seconds instead of minutes): the box only.
        #[arg(long)]
        quick: bool,
        /// Print the results as JSON.
        #[arg(long)]
        json: bool,
        /// Time the mill from this checkpoint of `ls1` (e.g. a steady state saved by `beadmill
        /// run ls1 --save-state ls1-steady.state`, where the list is rebuilt every few steps)
        /// instead of 2 ms after a fresh fill
        #[arg(long, value_name = "STATE")]
        from: Option<std::path::PathBuf>,
    },
}

/// Restores the default action of SIGPIPE (Rust ignores it, so that a `println!` into a
/// closed pipe panics): `beadmill check ls1 | head -3` then ends quietly, as Unix tools do.
#[cfg(unix)]
fn default_sigpipe() {
    extern "C" {
        fn signal(signum: i32, handler: usize) -> usize;
    }
    const SIGPIPE: i32 = 13;
    const SIG_DFL: usize = 0;
    // SAFETY: setting a signal's disposition to the default before any thread starts.
    unsafe {
        signal(SIGPIPE, SIG_DFL);
    }
}

fn main() {
    #[cfg(unix)]
    default_sigpipe();
    let cli = Cli::parse();
    if let Err(e) = real_main(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn real_main(cli: Cli) -> Result<()> {
    if cli.threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    let command = match cli.command {
        Some(c) => c,
        None => return no_command(cli.threads),
    };
    // The window's event loop must own the main thread; the simulation gets its own.
    #[cfg(feature = "gui")]
    if let Command::View {
        scene,
        overrides: Overrides { set },
        frames,
        screenshot,
        width,
        height,
        scale: Scale { beads },
        cut_plane,
        field,
    } = command
    {
        let cut = cut_plane
            .as_deref()
            .map(beadmill::render::CutPlane::parse)
            .transpose()
            .map_err(anyhow::Error::msg)?;
        if field && cut.and_then(|c| c.axis()).is_none() {
            bail!("--field needs a cut plane normal to x, y or z (e.g. --cut-plane x=0.03)");
        }
        if let Some(n) = cli.threads {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build_global()
                .context("thread pool")?;
        }
        if frames == Some(0) {
            bail!("--frames must be at least 1");
        }
        return beadmill::ui::run(beadmill::ui::ViewOptions {
            scene,
            set,
            beads,
            frames,
            screenshot,
            width,
            height,
            cut,
            field,
        });
    }
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = cli.threads {
        builder = builder.num_threads(n);
    }
    // The whole command runs on a worker of the pool, so that each parallel stage of a step is
    // forked from a worker rather than injected from outside (which costs a context switch per
    // stage). The pool is scoped: its workers have ended before the process exits. A worker
    // still tearing down its thread-locals while the exit handlers unload the graphics driver
    // frees the driver's per-thread state twice (the render command ran on a worker).
    builder
        .build_scoped(
            |worker| worker.run(),
            |pool| pool.install(|| run_command(command)),
        )
        .context("thread pool")?
}

/// Loads a scene with its overrides, scaled to `beads` when given.
fn load(source: &SceneSource, set: &[String], beads: Option<usize>) -> Result<scene::Scene> {
    let mut sc = scene::load(source, set)?;
    if let Some(n) = beads {
        sc.scale_to_beads(n)
            .map_err(|e| anyhow::anyhow!("{}: {e}", source.origin))?;
    }
    Ok(sc)
}

/// `beadmill` alone: the window on a machine with a display, else the help.
fn no_command(threads: Option<usize>) -> Result<()> {
    let display = ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty()));
    #[cfg(feature = "gui")]
    if display {
        return real_main(Cli {
            threads,
            command: Some(Command::View {
                scene: DEFAULT_SCENE.into(),
                overrides: Overrides::default(),
                frames: None,
                screenshot: None,
                width: 1280,
                height: 800,
                scale: Scale::default(),
                cut_plane: None,
                field: false,
            }),
        });
    }
    let _ = (display, threads);
    use clap::CommandFactory;
    Cli::command().print_help()?;
    println!();
    Ok(())
}

fn run_command(command: Command) -> Result<()> {
    match command {
        Command::Run {
            scene,
            out,
            overrides: Overrides { set },
            from,
            resume,
            scale: Scale { beads },
            analysis,
            record,
            vtk,
            progress: Progress { quiet },
            save_state,
        } => {
            let out = out.unwrap_or_else(|| {
                let stem = std::path::Path::new(&scene)
                    .file_stem()
                    .map_or("run".into(), |s| s.to_os_string());
                PathBuf::from("runs").join(stem)
            });
            let source = SceneSource::resolve(&scene)?;
            let mut sc = load(&source, &set, beads)?;
            let asks =
                |a: &scene::AnalysisSpec| a.collisions || a.regions || a.coarse_grain.is_some();
            if analysis && !sc.analysis.as_ref().is_some_and(asks) {
                let (regions, coarse) = (sc.chamber().is_some(), sc.domain().is_some());
                let a = sc.analysis.get_or_insert_with(Default::default);
                a.collisions = true;
                a.regions = regions;
                a.coarse_grain = coarse.then(scene::CoarseGrainSpec::default);
            }
            let built = sc.build(&source)?;
            for n in &built.notes {
                eprintln!("note: {n}");
            }
            let progress = !quiet && std::io::stderr().is_terminal();
            let start = match (&from, resume) {
                (Some(p), _) => beadmill::run::Start::Checkpoint(p),
                (None, true) => beadmill::run::Start::Resume,
                (None, false) => beadmill::run::Start::Scene,
            };
            beadmill::run::install_interrupt_handler();
            let mut observers: Vec<Box<dyn beadmill::run::Observer>> = Vec::new();
            if let Some(dir) = &vtk {
                observers.push(Box::new(beadmill::vtk::VtkSeries::create(dir)?));
            }
            if let Some(p) = save_state {
                observers.push(Box::new(beadmill::run::SaveState(p)));
            }
            #[cfg(feature = "gui")]
            if let Some(sink) = record.sink() {
                let regions =
                    sc.chamber()
                        .map(|(radius, length)| beadmill::analysis::regions::Regions {
                            radius,
                            length,
                        });
                let r = beadmill::record::Recorder::new(
                    &sink,
                    &sc.name,
                    record.rrd_subsample,
                    beadmill::render::ColourBy::Speed,
                    regions,
                )?;
                let domain = sc.domain().unwrap_or_else(|| built.world.beads.bounds());
                r.log_geometry(&built.world, domain)?;
                observers.push(Box::new(r));
            }
            #[cfg(not(feature = "gui"))]
            if record.rrd.is_some() || record.connect.is_some() {
                bail!("this beadmill was built without the `gui` feature: no rerun recordings");
            }
            let s = beadmill::run::run(
                &sc,
                &source.origin,
                built,
                start,
                &out,
                progress,
                &mut observers,
            )?;
            println!(
                "{}: {} beads, {} steps of {:.4e} s, {:.3} s wall, {:.3e} particle-steps/s, energy balance error {:.2e}",
                s.scene, s.beads, s.steps, s.dt, s.wall_time_s, s.particle_steps_per_s, s.energy_balance_error
            );
            if let Some(a) = &s.analysis {
                let shares = |f: &dyn Fn(&beadmill::analysis::ModeRow) -> Option<f64>| {
                    a.modes
                        .iter()
                        .map(|m| {
                            f(m).map_or(format!("{} –", m.mode), |x| {
                                format!("{} {:.1}%", m.mode, 100.0 * x)
                            })
                        })
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                println!(
                    "analysis over t = {:.4} … {:.4} s: {} collisions ({}), {} contacts, {} snapshots",
                    a.span[0], a.span[1], a.collisions, a.collision, a.contacts, a.coarse_snapshots
                );
                if a.collisions > 0 {
                    println!(
                        "  collision energy at onset: {}",
                        shares(&|m| Some(m.share))
                    );
                }
                if let Some(p) = a.dissipated_power_W {
                    println!("  dissipated {p:.4} W: {}", shares(&|m| m.dissipated_share));
                }
            }
            let mut files = vec!["summary.json", "timeseries.csv", "beads.csv"];
            files.extend(s.analysis_files.iter().map(String::as_str));
            println!("wrote {}/{{{}}}", out.display(), files.join(","));
        }
        #[cfg(feature = "gui")]
        Command::Render(args) => render(args)?,
        #[cfg(feature = "gui")]
        Command::View { .. } => unreachable!("the window runs on the main thread"),
        Command::Report { dir } => {
            let page = report::write(&dir)?;
            println!("wrote {}", page.display());
        }
        Command::Fill {
            scene,
            out,
            overrides: Overrides { set },
            scale: Scale { beads },
            progress: Progress { quiet },
        } => {
            let source = SceneSource::resolve(&scene)?;
            let sc = load(&source, &set, beads)?;
            let built = sc.build(&source)?;
            let mut world = built.world;
            let progress = !quiet && std::io::stderr().is_terminal();
            let t = std::time::Instant::now();
            beadmill::run::settle(&mut world, built.settle, progress)?;
            beadmill::checkpoint::save(&world, &out)?;
            println!(
                "{}: {} beads filled and settled for {} s in {:.1} s wall; kinetic energy {:.3e} J; wrote {}",
                sc.name,
                world.beads.len(),
                built.settle,
                t.elapsed().as_secs_f64(),
                world.beads.kinetic_energy() + world.beads.rotational_energy(),
                out.display()
            );
        }
        Command::Check {
            scene,
            overrides: Overrides { set },
            scale: Scale { beads },
        } => {
            let source = SceneSource::resolve(&scene)?;
            let sc = load(&source, &set, beads)?;
            let built = sc.build(&source)?;
            print!("{}", scene::check_report(&sc, &source, &built));
        }
        Command::Presets => {
            for p in scene::presets::ALL {
                let sc = scene::load(
                    &SceneSource {
                        origin: p.name.into(),
                        text: p.text.into(),
                    },
                    &[],
                )?;
                println!("{:<12} {}", p.name, sc.description);
            }
        }
        Command::Bench { quick, json, from } => bench::run(quick, json, from.as_deref())?,
        Command::Calibrate {
            scene,
            data,
            out,
            friction,
            viscosity,
            at,
            jobs,
            overrides: Overrides { set },
            progress: Progress { quiet },
        } => {
            if jobs == 0 {
                bail!("--jobs must be at least 1");
            }
            calibrate::run(calibrate::Calibrate {
                scene,
                data,
                out,
                friction: sweep::parse_list(&friction, "--friction")?,
                viscosity: sweep::parse_list(&viscosity, "--viscosity")?,
                at,
                jobs,
                set,
                quiet,
            })?
        }
        Command::Tradeoff {
            scene,
            knob,
            reference,
            out,
            analysis,
            overrides: Overrides { set },
            progress: Progress { quiet },
            from,
        } => {
            tradeoff::run(tradeoff::Tradeoff {
                scene,
                knob,
                reference,
                out: out.clone(),
                analysis,
                set,
                quiet,
                from,
            })?;
            println!(
                "wrote {}/{{tradeoff.csv,tradeoff.md,tradeoff.svg}}",
                out.display()
            );
        }
        Command::Sweep {
            scene,
            rpm,
            viscosity,
            out,
            jobs,
            shard,
            overrides: Overrides { set },
            progress: Progress { quiet },
        } => {
            if jobs == 0 {
                bail!("--jobs must be at least 1");
            }
            sweep::run(sweep::Sweep {
                scene,
                rpm: sweep::parse_list(&rpm, "--rpm")?,
                viscosity: sweep::parse_list(&viscosity, "--viscosity")?,
                out,
                jobs,
                shard: sweep::parse_shard(&shard)?,
                set,
                quiet,
            })?
        }
    }
    Ok(())
}

#[cfg(feature = "gui")]
fn render(a: RenderArgs) -> Result<()> {
    use beadmill::render::{ColourBy, CutPlane, View};
    let source = SceneSource::resolve(&a.scene)?;
    let sc = load(&source, &a.overrides.set, a.scale.beads)?;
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
        Some(c) => CutPlane::parse(c).map_err(anyhow::Error::msg)?,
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
    let progress = !a.progress.quiet && std::io::stderr().is_terminal();
    let domain = sc.domain().unwrap_or_else(|| built.world.beads.bounds());
    let mut world = built.world;
    match &a.from {
        Some(p) => beadmill::checkpoint::load(&mut world, p)?,
        None => beadmill::run::settle(&mut world, built.settle, progress)?,
    }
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
    let done = beadmill::headless::render(&job, &mut world, domain, regions, &sc.name)?;
    println!(
        "{}: {} frames of {}×{} ({} steps, {:.1} s wall, {:.1} ms per frame to render) on {}",
        sc.name,
        done.frames,
        a.width,
        a.height,
        done.steps,
        done.wall_s,
        1e3 * done.render_s / done.frames as f64,
        done.adapter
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
