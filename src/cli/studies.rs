//! `sweep`, `calibrate`, `tradeoff` and `bench`: many runs, or runs timed.

use super::args::{Overrides, Progress};
use crate::{bench, calibrate, sweep, tradeoff};
use anyhow::{bail, Result};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct SweepArgs {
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
}

#[derive(clap::Args)]
pub struct CalibrateArgs {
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
}

#[derive(clap::Args)]
pub struct TradeoffArgs {
    /// Scene file or preset name.
    scene: String,
    /// NAME=v1,v2,...: dt (seconds, or a factor of the automatic step like 0.5x),
    /// steps_per_contact, skin, skin_steps (each bead's skin grown with its speed; 0: one
    /// skin), film_tolerance (the implicit films' solves), outer_cutoff,
    /// log_terms (on, off: the films' logarithmic
    /// terms, i.e. all but the leading squeeze term), stiffness (× youngs_modulus),
    /// bead_scale (× bead diameter at the same fill; each setting fills its own beads),
    /// lubrication (explicit, implicit), backend (cpu, gpu: the GPU stepper in f32),
    /// precision (f64 only), or any scene key path. List the finest value first.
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
}

#[derive(clap::Args)]
pub struct BenchArgs {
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
    from: Option<PathBuf>,
    /// The engine to time: `cpu` (the reference, with its stage breakdown) or `gpu` (the wgpu
    /// compute stepper on the first adapter, `WGPU_BACKEND` honoured: the box and the mill, dry
    /// and at 1 Pa s with explicit films, with the device's stages)
    #[arg(long, value_enum, default_value = "cpu")]
    backend: super::args::Backend,
}

pub fn sweep(a: SweepArgs) -> Result<()> {
    if a.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    sweep::run(sweep::Sweep {
        scene: a.scene,
        rpm: sweep::parse_list(&a.rpm, "--rpm")?,
        viscosity: sweep::parse_list(&a.viscosity, "--viscosity")?,
        out: a.out,
        jobs: a.jobs,
        shard: sweep::parse_shard(&a.shard)?,
        set: a.overrides.sets(),
        quiet: a.progress.quiet,
    })
}

pub fn calibrate(a: CalibrateArgs) -> Result<()> {
    if a.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    calibrate::run(calibrate::Calibrate {
        scene: a.scene,
        data: a.data,
        out: a.out,
        friction: sweep::parse_list(&a.friction, "--friction")?,
        viscosity: sweep::parse_list(&a.viscosity, "--viscosity")?,
        at: a.at,
        jobs: a.jobs,
        set: a.overrides.sets(),
        quiet: a.progress.quiet,
    })
}

pub fn tradeoff(a: TradeoffArgs) -> Result<()> {
    let out = a.out.clone();
    tradeoff::run(tradeoff::Tradeoff {
        scene: a.scene,
        knob: a.knob,
        reference: a.reference,
        out: a.out,
        analysis: a.analysis,
        set: a.overrides.sets(),
        quiet: a.progress.quiet,
        from: a.from,
    })?;
    println!(
        "wrote {}/{{tradeoff.csv,tradeoff.md,tradeoff.svg}}",
        out.display()
    );
    Ok(())
}

pub fn bench(a: BenchArgs) -> Result<()> {
    bench::run(a.quick, a.json, a.from.as_deref(), a.backend)
}
