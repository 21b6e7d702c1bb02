//! The `beadmill` command line: run, check, presets, bench.

mod bench;
mod calibrate;
mod sweep;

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
    command: Command,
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
        /// Override a scene value by its dotted TOML path, e.g.
        /// --set effects.lubrication.viscosity=0.5 (repeatable). May add a table the scene
        /// lacks; a misspelt key is an error.
        #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
        set: Vec<String>,
        /// Start from a checkpoint written by `beadmill fill` (or an earlier state) instead of
        /// filling and settling. It must come from a scene with the same beads and walls;
        /// effects, speed and time step may differ.
        #[arg(long, value_name = "STATE")]
        from: Option<PathBuf>,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Fill a scene's beads, settle them under gravity with the rotating parts still
    /// (`beads.settle` seconds), and save the state as a checkpoint for `run --from`.
    Fill {
        scene: String,
        /// Checkpoint file to write.
        #[arg(long)]
        out: PathBuf,
        #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
        set: Vec<String>,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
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
        #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
        set: Vec<String>,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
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
        #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
        set: Vec<String>,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Validate a scene and print what a run would compute: effects, time step and the bound
    /// that set it, neighbour range, memory.
    Check {
        scene: String,
        #[arg(long = "set", value_name = "KEY.PATH=VALUE")]
        set: Vec<String>,
    },
    /// List the built-in scenes.
    Presets,
    /// Measure particle-steps per second on a settled box-settle packing, dry and wet.
    Bench {
        /// A smaller, shorter measurement (seconds instead of a minute).
        #[arg(long)]
        quick: bool,
        /// Print the results as JSON.
        #[arg(long)]
        json: bool,
    },
}

fn main() {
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
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = cli.threads {
        builder = builder.num_threads(n);
    }
    // The whole command runs on a worker of the pool, so that each parallel stage of a step is
    // forked from a worker rather than injected from outside (which costs a context switch per
    // stage).
    let pool = builder.build().context("thread pool")?;
    pool.install(|| command(cli.command))
}

fn command(command: Command) -> Result<()> {
    match command {
        Command::Run {
            scene,
            out,
            set,
            from,
            quiet,
        } => {
            let out = out.unwrap_or_else(|| {
                let stem = std::path::Path::new(&scene)
                    .file_stem()
                    .map_or("run".into(), |s| s.to_os_string());
                PathBuf::from("runs").join(stem)
            });
            let source = SceneSource::resolve(&scene)?;
            let sc = scene::load(&source, &set)?;
            let built = sc.build(&source)?;
            for n in &built.notes {
                eprintln!("note: {n}");
            }
            let progress = !quiet && std::io::stderr().is_terminal();
            let start = match &from {
                Some(p) => beadmill::run::Start::Checkpoint(p),
                None => beadmill::run::Start::Scene,
            };
            let s = beadmill::run::run(&sc, &source.origin, built, start, &out, progress)?;
            println!(
                "{}: {} beads, {} steps of {:.4e} s, {:.3} s wall, {:.3e} particle-steps/s, energy balance error {:.2e}",
                s.scene, s.beads, s.steps, s.dt, s.wall_time_s, s.particle_steps_per_s, s.energy_balance_error
            );
            println!(
                "wrote {}/{{summary.json,timeseries.csv,beads.csv}}",
                out.display()
            );
        }
        Command::Fill {
            scene,
            out,
            set,
            quiet,
        } => {
            let source = SceneSource::resolve(&scene)?;
            let sc = scene::load(&source, &set)?;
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
        Command::Check { scene, set } => {
            let source = SceneSource::resolve(&scene)?;
            let sc = scene::load(&source, &set)?;
            let built = sc.build(&source)?;
            print_check(&sc, &source, &built);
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
        Command::Bench { quick, json } => bench::run(quick, json)?,
        Command::Calibrate {
            scene,
            data,
            out,
            friction,
            viscosity,
            at,
            jobs,
            set,
            quiet,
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
        Command::Sweep {
            scene,
            rpm,
            viscosity,
            out,
            jobs,
            shard,
            set,
            quiet,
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

fn print_check(sc: &scene::Scene, source: &SceneSource, built: &scene::Built) {
    let w = &built.world;
    println!("scene      {} ({})", sc.name, source.origin);
    println!("beads      {}", w.beads.len());
    println!("walls      {}", w.walls.len());
    println!(
        "effects    {}",
        w.effects.names(!w.walls.is_empty()).join(", ")
    );
    for n in &built.notes {
        println!("note       {n}");
    }
    match (&built.dt_bound, built.dt_auto) {
        (Some(b), true) => println!("dt         {:.4e} s (auto, set by {})", w.dt, b.describe()),
        (None, true) => println!(
            "dt         {:.4e} s (auto: no force law bounds it; sample_every / 10)",
            w.dt
        ),
        (_, false) => println!("dt         {:.4e} s (from the scene)", w.dt),
    }
    for b in &built.bounds {
        println!("  bound    {:.4e} s  {}", b.dt(), b.describe());
    }
    if w.walls.iter().any(|x| x.rotating) {
        let rpm = beadmill::dem::drive::RAD_PER_S_PER_RPM;
        println!(
            "rotating   up to {:.0} rpm (now {:.0} rpm), last change at t = {} s",
            w.drive.max_omega() / rpm,
            w.drive.omega_at(0.0) / rpm,
            w.drive.last_change()
        );
    }
    if let Some(region) = sc.fill_region() {
        let free = scene::free_volume(&w.walls, region);
        let solid: f64 = w
            .beads
            .radius
            .iter()
            .map(|a| 4.0 / 3.0 * std::f64::consts::PI * a * a * a)
            .sum();
        println!(
            "fill       {:.4} l free volume, {:.4} l of beads: solid fraction {:.3}; settle {} s before t = 0",
            free * 1e3,
            solid * 1e3,
            solid / free,
            built.settle
        );
    }
    let steps = (sc.run.duration / w.dt).ceil();
    println!("steps      {steps:.0} for {} s simulated", sc.run.duration);
    println!(
        "neighbours pairs listed when r < (a_i + a_j)(1 + {}) + skin, skin = {:.4e} m; {} pairs now",
        w.interaction_range_factor(),
        w.skin(),
        w.neighbour_pairs()
    );
    let per_bead = 6 * 24 + 4 * 8;
    let per_pair = 4 + 4 + 24 + 24 + if w.effects.friction { 24 } else { 0 };
    let bytes = w.beads.len() * per_bead + w.neighbour_pairs() * per_pair;
    println!(
        "memory     about {:.1} MiB (state and neighbour list)",
        bytes as f64 / (1024.0 * 1024.0)
    );
}
