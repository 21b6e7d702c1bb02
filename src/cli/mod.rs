//! The command line: the arguments of each command and what it does with them. The work itself
//! lives in the library (`beadmill::run`, `beadmill::headless`, `beadmill::ui`) and in the
//! studies beside this module (`sweep`, `calibrate`, `tradeoff`, `bench`, `report`).

pub mod args;
#[cfg(feature = "gui")]
mod render;
mod run;
mod studies;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};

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
pub struct Cli {
    /// Worker threads for the force computation (default: all cores). Results are identical
    /// for any thread count.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene and write summary.json, timeseries.csv and beads.csv into --out.
    Run(run::RunArgs),
    /// Render a scene offscreen (no window or display needed) into PNG frames, and optionally
    /// an MP4 video, a rerun recording and VTK files. Frame k shows simulated time
    /// k / fps × --speed after settling.
    #[cfg(feature = "gui")]
    Render(render::RenderArgs),
    /// Watch and steer a scene live in a window: stirrer speed, viscosity, effects, a cut plane
    /// coloured by speed, spin or region, live torque and power plots. `beadmill` with no
    /// command opens it on ls1-small when a display is available.
    #[cfg(feature = "gui")]
    View(render::ViewArgs),
    /// Turn a finished run folder into one self-contained page, DIR/report.html: the summary
    /// numbers, the analysis tables and every plot of the run.
    Report {
        /// A folder written by `beadmill run`.
        dir: std::path::PathBuf,
    },
    /// Fill a scene's beads, settle them under gravity with the rotating parts still
    /// (`beads.settle` seconds), and save the state as a checkpoint for `run --from`.
    Fill(run::FillArgs),
    /// Power curves: run a mill over a grid of stirrer speeds and viscosities, every point from
    /// one filled checkpoint (DIR/fill.state), and write DIR/power.csv. Points already
    /// finished in DIR are kept, so an interrupted sweep resumes and shards can share DIR.
    Sweep(studies::SweepArgs),
    /// Fit the friction coefficient to measured dry net power against speed, then each
    /// liquid's simulation viscosity at one speed (least squares over candidate sweeps, all
    /// from one fill), and write the residual curves. DATA is CSV: `rpm,liquid,power_W`, with
    /// `liquid` = `dry` for the dry mill.
    Calibrate(studies::CalibrateArgs),
    /// Validate a scene and print what a run would compute: effects, time step and the bound
    /// that set it, neighbour range, memory.
    Check(run::CheckArgs),
    /// What an accuracy knob buys and costs on a scene: one run per value from one fill, each
    /// timed and compared with the reference (the first value, or --reference) in its steady
    /// power (mills) or final kinetic energy, and with --analysis in its collision-mode shares and
    /// coarse-grained speed field. Writes DIR/tradeoff.csv, tradeoff.md and tradeoff.svg/png.
    Tradeoff(studies::TradeoffArgs),
    /// List the built-in scenes.
    Presets,
    /// Measure particle-steps per second on a settled box-settle packing and the full ls1
    /// mill, dry and wet, with the time of each stage.
    Bench(studies::BenchArgs),
}

/// Runs the parsed command line.
pub fn main(cli: Cli) -> Result<()> {
    if cli.threads == Some(0) {
        bail!("--threads must be at least 1");
    }
    let command = match cli.command {
        Some(c) => c,
        None => return no_command(cli.threads),
    };
    // The window's event loop must own the main thread; the simulation gets its own.
    #[cfg(feature = "gui")]
    if let Command::View(a) = command {
        if let Some(n) = cli.threads {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build_global()
                .context("thread pool")?;
        }
        return render::view(a);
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
            |pool| pool.install(|| dispatch(command)),
        )
        .context("thread pool")?
}

/// `beadmill` alone: the window on a machine with a display, else the help.
fn no_command(threads: Option<usize>) -> Result<()> {
    let display = ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|x| !x.is_empty()));
    #[cfg(feature = "gui")]
    if display {
        return main(Cli {
            threads,
            command: Some(Command::View(render::ViewArgs::default_scene())),
        });
    }
    let _ = (display, threads);
    use clap::CommandFactory;
    Cli::command().print_help()?;
    println!();
    Ok(())
}

fn dispatch(command: Command) -> Result<()> {
    match command {
        Command::Run(a) => run::run(a),
        #[cfg(feature = "gui")]
        Command::Render(a) => render::render(a),
        #[cfg(feature = "gui")]
        Command::View(_) => unreachable!("the window runs on the main thread"),
        Command::Report { dir } => {
            let page = crate::report::write(&dir)?;
            println!("wrote {}", page.display());
            Ok(())
        }
        Command::Fill(a) => run::fill(a),
        Command::Check(a) => run::check(a),
        Command::Presets => run::presets(),
        Command::Bench(a) => studies::bench(a),
        Command::Calibrate(a) => studies::calibrate(a),
        Command::Tradeoff(a) => studies::tradeoff(a),
        Command::Sweep(a) => studies::sweep(a),
    }
}
