//! `run`, `fill`, `check` and `presets`: one scene at a time.

use super::args::{Overrides, Progress, RecordArgs, Scale, DEFAULT_SCENE};
use anyhow::Result;
use beadmill::run::{Observer, Start};
use beadmill::scene::{self, SceneSource};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct RunArgs {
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
    /// or killed outright after a --checkpoint-every save, from the checkpoint it saved
    /// there; the outputs (the analysis' included) equal those of an uninterrupted run.
    #[arg(long, conflicts_with = "from")]
    resume: bool,
    /// Also save that checkpoint every MINUTES of wall time (at the next sample), so that a
    /// run killed outright (SIGKILL, a batch system's limit, a lost machine) loses at most
    /// about that much; 0: only when interrupted.
    #[arg(long, value_name = "MINUTES", default_value_t = 30.0)]
    checkpoint_every: f64,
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
}

#[derive(clap::Args)]
pub struct FillArgs {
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
}

#[derive(clap::Args)]
pub struct CheckArgs {
    scene: String,
    #[command(flatten)]
    overrides: Overrides,
    #[command(flatten)]
    scale: Scale,
}

pub fn run(a: RunArgs) -> Result<()> {
    let out = a.out.clone().unwrap_or_else(|| {
        let stem = Path::new(&a.scene)
            .file_stem()
            .map_or("run".into(), |s| s.to_os_string());
        PathBuf::from("runs").join(stem)
    });
    let source = SceneSource::resolve(&a.scene)?;
    let mut sc = scene::load_scaled(&source, &a.overrides.sets(), a.scale.beads)?;
    if a.analysis {
        if sc.numerics.backend() == scene::Backend::Gpu {
            anyhow::bail!(
                "--analysis follows every step on the CPU engine, and the GPU brings the beads \
                 back only at samples: run the analysis with --backend cpu"
            );
        }
        sc.ask_every_analysis();
    }
    let built = sc.build(&source)?;
    for n in &built.notes {
        eprintln!("note: {n}");
    }
    let engine = engine_for(&sc, &built.world)?;
    let start = match (&a.from, a.resume) {
        (Some(p), _) => Start::Checkpoint(p),
        (None, true) => Start::Resume,
        (None, false) => Start::Scene,
    };
    beadmill::run::install_interrupt_handler();
    let mut observers: Vec<Box<dyn Observer>> = Vec::new();
    if let Some(dir) = &a.vtk {
        observers.push(Box::new(beadmill::vtk::VtkSeries::create(dir)?));
    }
    if let Some(p) = &a.save_state {
        observers.push(Box::new(beadmill::run::SaveState(p.clone())));
    }
    #[cfg(feature = "gui")]
    if let Some(sink) = a.record.sink() {
        let regions = sc
            .chamber()
            .map(|(radius, length)| beadmill::analysis::regions::Regions { radius, length });
        let r = beadmill::record::Recorder::new(
            &sink,
            &sc.name,
            a.record.rrd_subsample,
            beadmill::render::ColourBy::Speed,
            regions,
        )?;
        let domain = sc.domain().unwrap_or_else(|| built.world.beads.bounds());
        r.log_geometry(&built.world, domain)?;
        observers.push(Box::new(r));
    }
    #[cfg(not(feature = "gui"))]
    if a.record.rrd.is_some() || a.record.connect.is_some() {
        anyhow::bail!("this beadmill was built without the `gui` feature: no rerun recordings");
    }
    if !(a.checkpoint_every >= 0.0 && a.checkpoint_every.is_finite()) {
        anyhow::bail!(
            "--checkpoint-every must be a number of minutes, 0 or more, got {}",
            a.checkpoint_every
        );
    }
    let options = beadmill::run::Options {
        progress: a.progress.shown(),
        log_progress: !a.progress.quiet,
        checkpoint_every: (a.checkpoint_every > 0.0)
            .then(|| std::time::Duration::from_secs_f64(60.0 * a.checkpoint_every)),
        resumable: true,
        engine,
    };
    let mut observers: Vec<&mut dyn Observer> = observers
        .iter_mut()
        .map(|o| o.as_mut() as &mut dyn Observer)
        .collect();
    let s = beadmill::run::run(
        &sc,
        &source.origin,
        built,
        start,
        &out,
        options,
        &mut observers,
    )?;
    println!(
        "{}: {} beads, {} steps of {:.4e} s, {:.3} s wall, {:.3e} particle-steps/s, energy balance error {:.2e}",
        s.scene, s.beads, s.steps, s.dt, s.wall_time_s, s.particle_steps_per_s, s.energy_balance_error
    );
    if let Some(an) = &s.analysis {
        print_analysis(an);
    }
    let mut files = vec!["summary.json", "timeseries.csv", "beads.csv"];
    files.extend(s.analysis_files.iter().map(String::as_str));
    println!("wrote {}/{{{}}}", out.display(), files.join(","));
    Ok(())
}

/// The engine a scene's beads are stepped by ([`beadmill::gpu::maker_for`]), in a build
/// without the GPU engine only the CPU's.
fn engine_for(
    sc: &scene::Scene,
    world: &beadmill::dem::World,
) -> Result<Option<beadmill::run::EngineMaker>> {
    #[cfg(feature = "gui")]
    return beadmill::gpu::maker_for(sc, world);
    #[cfg(not(feature = "gui"))]
    {
        let _ = world;
        match sc.numerics.backend() {
            scene::Backend::Cpu => Ok(None),
            scene::Backend::Gpu => {
                anyhow::bail!("this beadmill was built without the `gui` feature: no GPU engine")
            }
        }
    }
}

/// The analysis in three lines: the window and counts, the onset-energy shares, the
/// dissipation shares.
fn print_analysis(a: &beadmill::analysis::Results) {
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

pub fn fill(a: FillArgs) -> Result<()> {
    let source = SceneSource::resolve(&a.scene)?;
    let sc = scene::load_scaled(&source, &a.overrides.sets(), a.scale.beads)?;
    let built = sc.build(&source)?;
    let mut world = built.world;
    let t = std::time::Instant::now();
    beadmill::run::settle(&mut world, built.settle, a.progress.shown())?;
    beadmill::checkpoint::save(&world, &a.out)?;
    println!(
        "{}: {} beads filled and settled for {} s in {:.1} s wall; kinetic energy {:.3e} J; wrote {}",
        sc.name,
        world.beads.len(),
        built.settle,
        t.elapsed().as_secs_f64(),
        world.beads.kinetic_energy() + world.beads.rotational_energy(),
        a.out.display()
    );
    Ok(())
}

pub fn check(a: CheckArgs) -> Result<()> {
    let source = SceneSource::resolve(&a.scene)?;
    let sc = scene::load_scaled(&source, &a.overrides.sets(), a.scale.beads)?;
    let built = sc.build(&source)?;
    print!("{}", scene::check_report(&sc, &source, &built));
    // What the device would refuse, said here as `run` would say it.
    engine_for(&sc, &built.world)?;
    Ok(())
}

pub fn presets() -> Result<()> {
    for p in scene::presets::ALL {
        let source = SceneSource {
            origin: p.name.into(),
            text: p.text.into(),
        };
        let sc = scene::load(&source, &[])?;
        println!("{:<12} {}", p.name, sc.description);
    }
    Ok(())
}
