//! `beadmill bench`: particle-steps per second on a dense packing (box-settle after settling),
//! dry and with lubrication at 1 Pa s, and (without `--quick`) the full `ls1` mill at
//! 2500 rpm, 2 ms after a fill or from a checkpoint, with the per-stage breakdown. The dry
//! mill is timed twice, with its beads in spatial order (the default) and in id order.
//! `--backend gpu` times the dry and explicit cases on the GPU stepper instead
//! (`beadmill::gpu`), the dry mill again in both orders: the device keeps the order it is given.

use crate::cli::args::Backend;
use anyhow::Result;
use beadmill::dem::{self, Beads, LubricationModel, Stage, World};
use beadmill::run::{Driver, Stepped};
use beadmill::scene::{self, SceneSource};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

#[derive(Serialize)]
struct Case {
    case: String,
    beads: usize,
    steps: u64,
    dt: f64,
    wall_s: f64,
    particle_steps_per_s: f64,
    neighbour_pairs: usize,
    contacts: u64,
    lubricated_pairs: u64,
    /// Simulated seconds per wall-clock second: what the time step and the speed per step
    /// give together.
    sim_seconds_per_wall_s: f64,
    /// Implicit films: conjugate-gradient iterations per solve (two solves a step).
    #[serde(skip_serializing_if = "Option::is_none")]
    film_iterations_per_solve: Option<f64>,
    stages: Vec<(String, f64)>,
    /// Implicit films: the films' stage by part, shares of the stage.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    film_parts: Vec<(String, f64)>,
}

#[derive(Serialize)]
struct Report {
    cpu: String,
    threads: usize,
    cases: Vec<Case>,
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// Times `steps` bare steps of the world on the run's driver (no sample, no observer).
fn measure(name: &str, world: World, steps: u64) -> Result<Case> {
    let mut driver = Driver::new(world, f64::INFINITY);
    driver.world.reset_counters();
    let t = Instant::now();
    for _ in 0..steps {
        if let Stepped::Failed(e) = driver.step(&mut [])? {
            return Err(e.into());
        }
    }
    let wall = t.elapsed().as_secs_f64();
    let world = &driver.world;
    let total = world.timers.total_seconds().max(1e-300);
    Ok(Case {
        case: name.to_string(),
        beads: world.beads.len(),
        steps,
        dt: world.dt,
        wall_s: wall,
        particle_steps_per_s: world.beads.len() as f64 * steps as f64 / wall,
        neighbour_pairs: world.neighbour_pairs(),
        contacts: world.last.contacts + world.last.wall_contacts,
        lubricated_pairs: world.last.lubricated_pairs,
        sim_seconds_per_wall_s: world.dt * steps as f64 / wall,
        film_iterations_per_solve: world.lubrication_implicit().then(|| {
            let f = world.film_stats();
            f.iterations as f64 / f.solves.max(1) as f64
        }),
        stages: Stage::ALL
            .iter()
            .map(|&s| (s.name().to_string(), world.timers.seconds(s) / total))
            .collect(),
        film_parts: world
            .film_parts()
            .into_iter()
            .map(|(n, s)| (n.to_string(), s / world.timers.seconds(Stage::Films)))
            .collect(),
    })
}

/// A copy of the world's current state (without its contact histories) with other effects
/// and numerics; the drive and the rotation go along.
fn copy(world: &World, beads: Beads, effects: dem::Effects, numerics: dem::Numerics) -> World {
    let mut w = World::new(beads, world.walls.clone(), effects, numerics, world.dt);
    w.drive = world.drive.clone();
    w.rotation = world.rotation;
    w
}

/// The world's beads in id order.
fn beads_by_id(world: &World) -> Beads {
    let order: Vec<u32> = world.slots_by_id().map(|k| k as u32).collect();
    let mut beads = world.beads.clone();
    beads.permute(&order, true, &mut Default::default());
    beads
}

/// A copy of a world's current state with its own effects and time step.
fn dry(world: &World) -> World {
    copy(
        world,
        world.beads.clone(),
        world.effects.clone(),
        world.numerics,
    )
}

/// A copy of a world's current state with lubrication at 1 Pa s integrated by `l`, at that
/// integrator's own step (explicit: the films' bound; implicit: the contact's).
fn wet(world: &World, l: dem::LubricationIntegrator) -> World {
    let mut effects = world.effects.clone();
    effects.lubrication = Some(LubricationModel::with_viscosity(1.0));
    let numerics = dem::Numerics {
        lubrication: l,
        ..world.numerics
    };
    let mut w = copy(world, world.beads.clone(), effects, numerics);
    w.dt = w.auto_dt().0;
    w
}

/// Copies of a world's current state: dry, and at 1 Pa s explicit and implicit ([`wet`]).
fn dry_and_wet(world: &World) -> (World, World, World) {
    (
        dry(world),
        wet(world, dem::LubricationIntegrator::Explicit),
        wet(world, dem::LubricationIntegrator::Implicit),
    )
}

/// The full `ls1` mill at 2500 rpm, filled and settled once and stirred for 2 ms dry, or
/// loaded from a checkpoint; and how it was made.
fn mill_state(json: bool, from: Option<&Path>) -> Result<(World, String)> {
    let source = SceneSource::resolve("ls1")?;
    let overrides: Vec<String> = if from.is_some() {
        vec!["beads.settle=0".into()]
    } else {
        vec![]
    };
    let sc = scene::load(&source, &overrides)?;
    let built = sc.build(&source)?;
    let mut world = built.world;
    let when = match from {
        Some(path) => {
            beadmill::checkpoint::load(&mut world, path)?;
            format!("from {}", path.display())
        }
        None => {
            if !json {
                eprintln!("ls1: filling, settling and stirring 128,000 beads …");
            }
            beadmill::run::settle(&mut world, built.settle, false)?;
            for _ in 0..(2e-3 / world.dt).ceil() as u64 {
                world.step()?;
            }
            "2 ms after the fill".into()
        }
    };
    Ok((world, when))
}

/// The dense box of `box-settle` (1,500 beads with `quick`), settled.
fn dense_box(quick: bool, json: bool) -> Result<World> {
    let source = SceneSource::resolve("box-settle")?;
    let overrides: Vec<String> = if quick {
        vec!["beads.count=1500".into()]
    } else {
        vec![]
    };
    let sc = scene::load(&source, &overrides)?;
    let built = sc.build(&source)?;
    let mut world = built.world;
    // Settle until the packing is dense: the column falls and comes to rest.
    let settle = (if quick { 0.04 } else { 0.1 } / world.dt).ceil() as u64;
    if !json {
        eprintln!("settling {} beads for {settle} steps …", world.beads.len());
    }
    for _ in 0..settle {
        world.step()?;
    }
    Ok(world)
}

/// A copy of a world's current state with its beads in id order, kept so (never renumbered).
fn in_id_order(world: &World) -> World {
    copy(
        world,
        beads_by_id(world),
        world.effects.clone(),
        dem::Numerics {
            spatial_order: Some(false),
            ..world.numerics
        },
    )
}

/// The full `ls1` mill at 2500 rpm, dry and at 1 Pa s, each case timed from the same state.
fn mill(json: bool, from: Option<&Path>) -> Result<Vec<Case>> {
    let (world, when) = mill_state(json, from)?;
    let in_id_order = in_id_order(&world);
    let (dry, explicit, implicit) = dry_and_wet(&world);
    Ok(vec![
        measure(&format!("ls1 128k beads, 2500 rpm, dry, {when}"), dry, 300)?,
        measure(
            &format!("ls1 128k beads, 2500 rpm, dry, beads in id order, {when}"),
            in_id_order,
            300,
        )?,
        measure(
            &format!("ls1 128k beads, 2500 rpm, 1 Pa s, explicit, {when}"),
            explicit,
            300,
        )?,
        measure(
            &format!("ls1 128k beads, 2500 rpm, 1 Pa s, implicit, {when}"),
            implicit,
            300,
        )?,
    ])
}

pub fn run(quick: bool, json: bool, from: Option<&Path>, backend: Backend) -> Result<()> {
    if quick && from.is_some() {
        anyhow::bail!("--from times the mill, which --quick leaves out");
    }
    if backend == Backend::Gpu {
        return gpu::run(quick, json, from);
    }
    let world = dense_box(quick, json)?;
    let steps = if quick { 300 } else { 3000 };
    let (dry, explicit, implicit) = dry_and_wet(&world);
    let mut cases = vec![
        measure("box-settle dense, dry (contact + friction)", dry, steps)?,
        measure("box-settle dense, 1 Pa s, explicit", explicit, steps)?,
        measure("box-settle dense, 1 Pa s, implicit", implicit, steps)?,
    ];
    if !quick {
        cases.extend(mill(json, from)?);
    }
    let report = Report {
        cpu: cpu_model(),
        threads: rayon::current_num_threads(),
        cases,
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("cpu: {}, threads: {}", report.cpu, report.threads);
    for c in &report.cases {
        println!(
            "{:<48} {:>6} beads {:>6} steps of {:.3e} s  {:>10.3e} particle-steps/s  {:.3e} simulated s per s  ({} pairs listed, {} contacts, {} lubricated)",
            c.case, c.beads, c.steps, c.dt, c.particle_steps_per_s, c.sim_seconds_per_wall_s, c.neighbour_pairs, c.contacts, c.lubricated_pairs
        );
        let mut parts: Vec<String> = c
            .stages
            .iter()
            .filter(|(_, s)| *s > 0.0)
            .map(|(n, s)| format!("{n} {:.0}%", 100.0 * s))
            .collect();
        if let Some(k) = c.film_iterations_per_solve {
            parts.push(format!("{k:.1} film iterations per solve"));
        }
        println!("    {}", parts.join(", "));
        if !c.film_parts.is_empty() {
            let films: Vec<String> = c
                .film_parts
                .iter()
                .map(|(n, s)| format!("{n} {:.0}%", 100.0 * s))
                .collect();
            println!("    films: {}", films.join(", "));
        }
    }
    Ok(())
}

/// The cases on the GPU stepper: dry, and at 1 Pa s with explicit films (at their own step)
/// and implicit ones (at the contact's).
#[cfg(feature = "gui")]
mod gpu {
    use super::{dense_box, in_id_order, mill_state, wet};
    use anyhow::Result;
    use beadmill::dem::LubricationIntegrator::{Explicit, Implicit};
    use beadmill::dem::World;
    use beadmill::gpu::{Compute, Input};
    use serde::Serialize;
    use std::path::Path;
    use std::time::Instant;

    #[derive(Serialize)]
    struct Case {
        case: String,
        beads: usize,
        steps: usize,
        dt: f64,
        wall_s: f64,
        particle_steps_per_s: f64,
        sim_seconds_per_wall_s: f64,
        /// Pairs in the device's neighbour list at the end.
        neighbour_pairs: usize,
        /// Builds of the list per 100 steps.
        builds_per_100_steps: f64,
        /// The device's seconds per step by stage, from timestamp queries over 20 steps after
        /// the timed ones (each kernel in a pass of its own); None where the device has none.
        stage_seconds_per_step: Option<Vec<(String, f64)>>,
        /// With implicit films: the iterations per solve over the timed steps.
        film_iterations_per_solve: Option<f64>,
    }

    #[derive(Serialize)]
    struct Report {
        adapter: String,
        cases: Vec<Case>,
    }

    /// Steps a copy of `world` on the device: 20 steps to start, then `steps` timed (the
    /// clock stops once the device has finished them).
    fn measure(gpu: &Compute, name: &str, world: &World, steps: usize) -> Result<Case> {
        let mut s = gpu.stepper(&Input::of_world(world)?)?;
        s.steps(20)?;
        let (builds0, solves0) = (s.builds()?, s.film_stats()?);
        let t = Instant::now();
        s.steps(steps)?;
        let wall = t.elapsed().as_secs_f64();
        let (builds, solves) = (s.builds()? - builds0, s.film_stats()?);
        let film_iterations_per_solve = world.lubrication_implicit().then(|| {
            (solves.iterations - solves0.iterations) as f64
                / (solves.solves - solves0.solves).max(1) as f64
        });
        let n = world.beads.len();
        let stages = s.profile(20)?.map(|v| {
            v.into_iter()
                .map(|(stage, secs)| (stage.to_string(), secs))
                .collect()
        });
        Ok(Case {
            case: name.into(),
            beads: n,
            steps,
            dt: world.dt,
            wall_s: wall,
            particle_steps_per_s: n as f64 * steps as f64 / wall,
            sim_seconds_per_wall_s: world.dt * steps as f64 / wall,
            neighbour_pairs: s.neighbours()?.iter().map(Vec::len).sum::<usize>() / 2,
            builds_per_100_steps: 100.0 * builds as f64 / steps as f64,
            stage_seconds_per_step: stages,
            film_iterations_per_solve,
        })
    }

    pub fn run(quick: bool, json: bool, from: Option<&Path>) -> Result<()> {
        let gpu = Compute::new()?;
        if !json {
            eprintln!("adapter: {}", gpu.adapter);
        }
        let world = dense_box(quick, json)?;
        let steps = if quick { 300 } else { 3000 };
        // The device takes a world as it is: the dry cases step the world itself.
        let mut cases = vec![
            measure(
                &gpu,
                "box-settle dense, dry (contact + friction)",
                &world,
                steps,
            )?,
            measure(
                &gpu,
                "box-settle dense, 1 Pa s, explicit",
                &wet(&world, Explicit),
                steps,
            )?,
            // (each implicit step covers the explicit films' several)
            measure(
                &gpu,
                "box-settle dense, 1 Pa s, implicit",
                &wet(&world, Implicit),
                steps / 10,
            )?,
        ];
        if !quick {
            let (mill, when) = mill_state(json, from)?;
            cases.push(measure(
                &gpu,
                &format!("ls1 128k beads, 2500 rpm, dry, {when}"),
                &mill,
                300,
            )?);
            // The device re-sorts the beads into its cells' order at each build of the list;
            // the world in id order with `spatial_order = false` is kept in that order, to see
            // what the re-sorting buys (the same bits either way).
            cases.push(measure(
                &gpu,
                &format!("ls1 128k beads, 2500 rpm, dry, beads in id order, not re-sorted, {when}"),
                &in_id_order(&mill),
                300,
            )?);
            cases.push(measure(
                &gpu,
                &format!("ls1 128k beads, 2500 rpm, 1 Pa s, explicit, {when}"),
                &wet(&mill, Explicit),
                300,
            )?);
            cases.push(measure(
                &gpu,
                &format!("ls1 128k beads, 2500 rpm, 1 Pa s, implicit, {when}"),
                &wet(&mill, Implicit),
                60,
            )?);
        }
        let report = Report {
            adapter: gpu.adapter.clone(),
            cases,
        };
        if json {
            println!("{}", serde_json::to_string_pretty(&report)?);
            return Ok(());
        }
        println!("adapter: {} (GPU stepper)", report.adapter);
        for c in &report.cases {
            println!(
                "{:<48} {:>6} beads {:>6} steps of {:.3e} s  {:>10.3e} particle-steps/s  {:.3e} simulated s per s  ({} pairs listed, {:.1} builds per 100 steps)",
                c.case, c.beads, c.steps, c.dt, c.particle_steps_per_s, c.sim_seconds_per_wall_s, c.neighbour_pairs, c.builds_per_100_steps
            );
            match &c.stage_seconds_per_step {
                Some(stages) => {
                    let total: f64 = stages.iter().map(|(_, s)| s).sum::<f64>().max(1e-300);
                    let parts: Vec<String> = stages
                        .iter()
                        .map(|(n, s)| format!("{n} {:.3} ms ({:.0}%)", 1e3 * s, 100.0 * s / total))
                        .collect();
                    println!("    device time per step: {}", parts.join(", "));
                }
                None => println!("    (no stage breakdown: the device has no timestamp queries)"),
            }
            if let Some(it) = c.film_iterations_per_solve {
                println!("    implicit films: {it:.2} iterations per solve");
            }
        }
        Ok(())
    }
}

#[cfg(not(feature = "gui"))]
mod gpu {
    pub fn run(_: bool, _: bool, _: Option<&std::path::Path>) -> anyhow::Result<()> {
        anyhow::bail!("this beadmill was built without the GPU (feature `gui`)")
    }
}
