//! The batch driver: steps a built scene for its duration, samples it, and writes
//! `timeseries.csv`, `beads.csv` and `summary.json` (scene.md) atomically, on the one
//! [`Driver`] that the viewer's thread and `bench` step with too.

mod driver;

use crate::analysis::{steady, Analysis};
use crate::dem::drive::RAD_PER_S_PER_RPM;
use crate::dem::{Drive, Stage, StepError, World};
use crate::output::{
    write_atomic, AtomicFile, Sample, StagePart, StageTime, Summary, TIMESERIES_HEADER,
};
use crate::scene::{Built, Scene};
use anyhow::Context;
use driver::Watch;
pub use driver::{Driver, Engine, Observer, Stepped, OVERLAP_WARNING};
use serde::Serialize;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

impl Sample {
    pub fn of(world: &World) -> Self {
        let b = &world.beads;
        let e = &world.energy;
        let split = world.tracks_mechanisms();
        Self {
            t: world.time,
            kinetic_energy: b.kinetic_energy(),
            rotational_energy: b.rotational_energy(),
            stirrer_torque: world.last.stirrer_torque,
            stirrer_power: world.last.stirrer_torque * world.rotation.omega,
            wall_torque: world.last.wall_torque,
            contacts: world.last.contacts + world.last.wall_contacts,
            lubricated_pairs: world.last.lubricated_pairs,
            work_stirrer: e.work_walls,
            dissipated_contact: e.dissipated_contact,
            dissipated_friction: e.dissipated_friction,
            dissipated_lubrication: e.dissipated_lubrication,
            mechanical_energy: world.mechanical_energy(),
            dissipated_squeeze: split.then_some(e.dissipated_squeeze),
            dissipated_film_shear: split.then(|| e.dissipated_film_shear()),
            dissipated_film_rolling: split.then_some(e.dissipated_film_rolling),
        }
    }
}

/// Relative energy balance error between two samples: |ΔE_mech + D − W| / max(D + |W|, |ΔE|),
/// with D the energy dissipated and W the work done by moving walls in between.
pub fn energy_balance_error(a: &Sample, b: &Sample) -> f64 {
    let d = (b.dissipated_contact - a.dissipated_contact)
        + (b.dissipated_friction - a.dissipated_friction)
        + (b.dissipated_lubrication - a.dissipated_lubrication);
    let w = b.work_stirrer - a.work_stirrer;
    let de = b.mechanical_energy - a.mechanical_energy;
    let scale = (d + w.abs())
        .max(de.abs())
        .max(a.mechanical_energy.abs() * 1e-12);
    if scale == 0.0 {
        0.0
    } else {
        (de + d - w).abs() / scale
    }
}

/// The effects each stage evaluates, for the timing table.
pub fn stage_effects(world: &World, stage: Stage) -> Vec<&'static str> {
    let names = world.effects.names(!world.walls.is_empty());
    let has = |n: &str| names.contains(&n);
    let pick = |list: &[&'static str]| list.iter().copied().filter(|n| has(n)).collect();
    match stage {
        Stage::Pairs => pick(&["contact", "friction", "lubrication"]),
        Stage::Walls => pick(&["walls", "wall_lubrication"]),
        Stage::BodyForces => pick(&["gravity"]),
        _ => vec![],
    }
}

/// The stages of the step, and the analysis (observers) when it ran: wall time and share.
pub fn stage_times(world: &World, analysis: Option<&Analysis>) -> Vec<StageTime> {
    let observed = analysis.map_or(0.0, |a| a.elapsed.as_secs_f64());
    let total = (world.timers.total_seconds() + observed).max(1e-300);
    let mut v: Vec<StageTime> = Stage::ALL
        .iter()
        .map(|&s| StageTime {
            stage: s.name().to_string(),
            seconds: world.timers.seconds(s),
            share: world.timers.seconds(s) / total,
            effects: stage_effects(world, s)
                .iter()
                .map(|e| e.to_string())
                .collect(),
            parts: match s {
                Stage::Films => world
                    .film_parts()
                    .into_iter()
                    .map(|(part, seconds)| StagePart {
                        part: part.to_string(),
                        seconds,
                        share: seconds / world.timers.seconds(s),
                    })
                    .collect(),
                _ => Vec::new(),
            },
        })
        .collect();
    if let Some(a) = analysis {
        v.push(StageTime {
            stage: "analysis".to_string(),
            seconds: observed,
            share: observed / total,
            effects: a.config.names().iter().map(|e| e.to_string()).collect(),
            parts: Vec::new(),
        });
    }
    v
}

/// Writes `beads.csv`: `id,x,y,z,vx,vy,vz,wx,wy,wz,diameter`.
pub fn beads_csv(world: &World) -> String {
    let b = &world.beads;
    let mut s = String::with_capacity(b.len() * 200);
    s.push_str("id,x,y,z,vx,vy,vz,wx,wy,wz,diameter\n");
    for (id, i) in world.slots_by_id().enumerate() {
        let (x, v, w) = (b.x[i], b.v[i], b.w[i]);
        s.push_str(&format!(
            "{id},{},{},{},{},{},{},{},{},{},{}\n",
            x.x,
            x.y,
            x.z,
            v.x,
            v.y,
            v.z,
            w.x,
            w.y,
            w.z,
            2.0 * b.radius[i]
        ));
    }
    s
}

/// Saves the run's final state as a checkpoint (`run --save-state`), for `run --from` or
/// `tradeoff --from`: e.g. a mill already at its steady state.
pub struct SaveState(pub std::path::PathBuf);

impl Observer for SaveState {
    fn sample(&mut self, _world: &World) -> anyhow::Result<()> {
        Ok(())
    }
    fn finish(&mut self, world: &World, _summary: &Summary) -> anyhow::Result<()> {
        crate::checkpoint::save(world, &self.0)?;
        Ok(())
    }
}

/// Writes a VTK file per sample (see [`crate::vtk`]).
impl Observer for crate::vtk::VtkSeries {
    fn sample(&mut self, world: &World) -> anyhow::Result<()> {
        self.write(world)
    }
}

/// Set by Ctrl-C (SIGINT) or SIGTERM: the run stops at the end of the current step, saves a
/// checkpoint it can resume from, and leaves only complete files.
pub static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Installs the handler that sets [`STOP`]; a second interrupt ends the process at once.
pub fn install_interrupt_handler() {
    let _ = ctrlc::set_handler(|| {
        if STOP.swap(true, std::sync::atomic::Ordering::SeqCst) {
            std::process::exit(130);
        }
    });
}

fn stopped() -> bool {
    STOP.load(std::sync::atomic::Ordering::Relaxed)
}

/// Progress of an interrupted run, saved next to its checkpoint (`DIR/resume.json`, with
/// the state file it names).
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
struct Resume {
    /// Steps done of the run (after settling).
    done: u64,
    next_sample: f64,
    wall_s: f64,
    settled: f64,
    watch: Watch,
    /// `timeseries.csv` rows written so far.
    rows: Vec<String>,
    /// What the analysis has gathered (a run with `[analysis]`).
    #[serde(default)]
    analysis: Option<crate::analysis::Progress>,
    /// The checkpoint file beside it that holds the state (one of [`STATE_FILES`]).
    #[serde(default = "first_state_file")]
    state: String,
}

/// The two names a run's checkpoint for `--resume` takes in turn: a new one is written under
/// the name `resume.json` does not point to, and only then does `resume.json` point to it, so
/// that a run killed while saving still leaves a matching pair.
const STATE_FILES: [&str; 2] = ["resume.state", "resume-b.state"];

fn first_state_file() -> String {
    STATE_FILES[0].into()
}

/// Where a run starts.
pub enum Start<'a> {
    /// From the scene's own beads, settled for `beads.settle` first.
    Scene,
    /// From a checkpoint (already settled).
    Checkpoint(&'a Path),
    /// Where an interrupted run into the same `--out` folder stopped.
    Resume,
}

/// How a run reports and guards its progress.
#[derive(Clone, Copy, Debug, Default)]
pub struct Options {
    /// Draw a progress bar.
    pub progress: bool,
    /// Without a bar (stderr not a terminal, e.g. a batch job's log), say at each periodic
    /// checkpoint how far the run has come.
    pub log_progress: bool,
    /// Also save what `--resume` needs every this much wall time (at the next sample), so
    /// that a run killed outright loses at most about that much; None: only when interrupted.
    pub checkpoint_every: Option<Duration>,
    /// An interrupted run saves what `--resume` needs; otherwise (a render into a video or a
    /// recording, which cannot be continued) it stops at once and keeps only the files already
    /// complete.
    pub resumable: bool,
    /// Makes the engine that steps the beads, from the world at t = 0 (settled); None: the
    /// world steps itself on the CPU.
    pub engine: Option<EngineMaker>,
}

/// Opens an [`Engine`] for a world (the GPU stepper's is `gpu::engine`).
pub type EngineMaker = fn(&World) -> anyhow::Result<Box<dyn Engine>>;

/// Runs a built scene to its duration and writes its outputs into `out` (created if needed).
/// Nothing is written under a final name unless the run completes.
///
/// In three phases: [`begin`] (resume, checkpoint or settling), the steps with their samples
/// ([`Batch::steps`], on the one [`Driver`]), then the summary ([`Batch::finish`]).
pub fn run(
    scene: &Scene,
    origin: &str,
    built: Built,
    start: Start,
    out: &Path,
    options: Options,
    observers: &mut [&mut dyn Observer],
) -> anyhow::Result<Summary> {
    let Built {
        mut world,
        settle,
        dt_auto,
        dt_bound,
        ..
    } = built;
    let (resume, settled) = begin(scene, &mut world, settle, start, out, options.progress)?;
    let mut batch = Batch::new(scene, world, resume, settled, out, options)?;
    if !batch.resumed {
        for o in observers.iter_mut() {
            o.sample(&batch.driver.world)?;
        }
    }
    let failure = batch.steps(observers)?;
    let meta = RunMeta {
        scene: scene.name.clone(),
        origin: origin.to_string(),
        dt_auto,
        dt_bound: dt_bound.map(|b| b.describe()),
    };
    batch.finish(meta, failure, observers)
}

/// What a summary says of a run besides the world's own figures.
struct RunMeta {
    scene: String,
    origin: String,
    dt_auto: bool,
    dt_bound: Option<String>,
}

/// Where the run starts: the saved progress of an interrupted run, loaded, or a checkpoint
/// loaded, or the scene's beads settled. Returns the progress to resume and the seconds
/// settled before t = 0.
fn begin(
    scene: &Scene,
    world: &mut World,
    settle_s: f64,
    start: Start,
    out: &Path,
    progress: bool,
) -> anyhow::Result<(Option<Resume>, f64)> {
    let resume = match start {
        Start::Resume => {
            let r = read_resume(out)?;
            let path = out.join("resume.json");
            if !STATE_FILES.contains(&r.state.as_str()) {
                anyhow::bail!("{} is damaged: no state file `{}`", path.display(), r.state);
            }
            crate::checkpoint::load(world, &out.join(&r.state))?;
            remove_stale_temporaries(out);
            Some(r)
        }
        _ => None,
    };
    let settled = match start {
        Start::Checkpoint(path) => {
            crate::checkpoint::load(world, path)?;
            0.0
        }
        Start::Scene => settle_s,
        Start::Resume => resume.as_ref().map_or(0.0, |r| r.settled),
    };
    // The ledger splits the films' dissipation by mechanism only for a collision analysis.
    world.track_mechanisms(scene.analysis_config().is_some_and(|c| c.collisions));
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    if settled > 0.0 && resume.is_none() {
        settle(world, settled, progress).map_err(|e| run_failed(e, out))?;
        if stopped() {
            anyhow::bail!("interrupted while settling, before t = 0: nothing was saved or written");
        }
    }
    Ok((resume, settled))
}

/// `timeseries.csv` being written: a row per sample.
struct Series {
    file: AtomicFile,
    samples: Vec<Sample>,
}

impl Observer for Series {
    fn sample(&mut self, world: &World) -> anyhow::Result<()> {
        let s = Sample::of(world);
        self.file.write_all(s.csv_row().as_bytes())?;
        self.samples.push(s);
        Ok(())
    }
}

/// The observers of a step: the run's own (the time series, the analysis), then the caller's.
fn everyone<'a>(
    series: &'a mut Series,
    analysis: &'a mut Option<Analysis>,
    rest: &'a mut [&mut dyn Observer],
) -> Vec<&'a mut dyn Observer> {
    let mut all: Vec<&'a mut dyn Observer> = Vec::with_capacity(2 + rest.len());
    all.push(series);
    if let Some(a) = analysis {
        all.push(a);
    }
    all.extend(rest.iter_mut().map(|o| &mut **o as &mut dyn Observer));
    all
}

/// A run under way: the driven world with `timeseries.csv` being written, the analysis, and
/// what a run adds around the driver (the duration, the progress bar, the saves for
/// `--resume`).
struct Batch<'o> {
    driver: Driver,
    out: &'o Path,
    duration: f64,
    settled: f64,
    series: Series,
    analysis: Option<Analysis>,
    /// Steps and wall seconds done before this process (a resumed run).
    done: u64,
    wall_before: f64,
    wall: f64,
    /// The step count at this run's t = 0 (a checkpoint carries the steps that made it).
    steps0: u64,
    /// Whether it goes on from an interrupted run.
    resumed: bool,
    /// The progress bar, and the saves for `--resume` with their log lines.
    options: Options,
    /// The state file of the last save for `--resume` (or of the one resumed from).
    state_file: Option<String>,
}

impl<'o> Batch<'o> {
    /// Opens `timeseries.csv` with the first sample (or the resumed run's rows) and starts the
    /// analysis and the guards.
    fn new(
        scene: &Scene,
        world: World,
        resume: Option<Resume>,
        settled: f64,
        out: &'o Path,
        options: Options,
    ) -> anyhow::Result<Self> {
        let mut file = AtomicFile::create(&out.join("timeseries.csv"))
            .with_context(|| format!("cannot write into {}", out.display()))?;
        writeln!(file, "{TIMESERIES_HEADER}")?;
        let mut series = Series {
            file,
            samples: Vec::new(),
        };
        match &resume {
            Some(r) => {
                for row in &r.rows {
                    series.samples.push(
                        Sample::parse(row)
                            .with_context(|| format!("resume.json: bad row `{row}`"))?,
                    );
                    series.file.write_all(row.as_bytes())?;
                }
                if series.samples.is_empty() {
                    anyhow::bail!("resume.json has no rows");
                }
            }
            None => series.sample(&world)?,
        }
        let analysis = match (scene.analysis_config(), &resume) {
            (None, _) => None,
            (Some(c), None) => {
                let mut a = Analysis::new(c);
                a.observe(&world);
                Some(a)
            }
            (Some(c), Some(r)) => {
                let saved = r.analysis.clone().context(
                    "resume.json holds no analysis (the run was made without [analysis], or by \
                     an older beadmill): run it again",
                )?;
                Some(Analysis::resume(c, saved).context(
                    "resume.json's analysis asked for other things than the scene's [analysis] \
                     does now: resume with the scene and options of the interrupted run",
                )?)
            }
        };
        let (done, wall_before) = resume.as_ref().map_or((0, 0.0), |r| (r.done, r.wall_s));
        let steps0 = world.steps.saturating_sub(done);
        let every = scene.run.sample_every;
        // Samples fall every `sample_every` from the run's start (a checkpoint's time).
        let mut driver = match &resume {
            Some(r) => Driver::resumed(world, every, r.next_sample, r.watch.clone()),
            None => Driver::new(world, every),
        };
        if let Some(make) = options.engine {
            let engine = make(&driver.world)?;
            driver = driver.with_engine(engine);
        }
        Ok(Self {
            driver,
            steps0,
            duration: scene.run.duration,
            out,
            settled,
            series,
            analysis,
            done,
            wall_before,
            wall: wall_before,
            resumed: resume.is_some(),
            options,
            state_file: resume.as_ref().map(|r| r.state.clone()),
        })
    }

    /// Saves what `--resume` needs to go on after `done` steps, `wall_s` seconds of wall time
    /// in: the state under the name the last save did not use, then `resume.json` pointing to
    /// it (each atomically), then the older state is removed. Returns the state's path.
    fn save_for_resume(&mut self, done: u64, wall_s: f64) -> anyhow::Result<std::path::PathBuf> {
        let name = match self.state_file.as_deref() {
            Some(n) if n == STATE_FILES[0] => STATE_FILES[1],
            _ => STATE_FILES[0],
        };
        let r = Resume {
            done,
            next_sample: self.driver.next_sample,
            wall_s,
            settled: self.settled,
            watch: self.driver.watch.clone(),
            // Rows print f64 in their shortest round-trip form: re-printing the parsed
            // samples gives the rows back to the byte.
            rows: self.series.samples.iter().map(Sample::csv_row).collect(),
            analysis: self.analysis.as_ref().map(Analysis::progress),
            state: name.into(),
        };
        let path = self.out.join(name);
        crate::checkpoint::save(&self.driver.world, &path)?;
        write_atomic(
            &self.out.join("resume.json"),
            serde_json::to_string(&r)?.as_bytes(),
        )?;
        if let Some(old) = self.state_file.replace(name.into()) {
            if old != name {
                let _ = std::fs::remove_file(self.out.join(old));
            }
        }
        Ok(path)
    }

    /// Steps to the end of the run, sampling every `run.sample_every`. Returns the step that
    /// failed, if one did (with the note on the state kept), or the interruption as an error
    /// once the state is saved for `--resume`.
    fn steps(
        &mut self,
        observers: &mut [&mut dyn Observer],
    ) -> anyhow::Result<Option<(StepError, String)>> {
        let steps = (self.duration / self.driver.world.dt).ceil() as u64;
        let bar = self.options.progress.then(|| {
            progress_bar(
                steps,
                "{spinner} {elapsed_precise} [{bar:40}] {percent:>3}% t={msg} ETA {eta}",
            )
        });
        self.driver.world.reset_counters();
        let t_wall = Instant::now();
        let mut saved_at = t_wall;
        let mut failure = None;
        // The observers of every step, let go only while the state is saved for `--resume`.
        let mut all = everyone(&mut self.series, &mut self.analysis, observers);
        for k in self.done..steps {
            if stopped() {
                drop(all);
                if let Some(b) = &bar {
                    b.abandon();
                }
                if !self.options.resumable {
                    anyhow::bail!(
                        "interrupted at t = {:.6e} s (step {k} of {steps}); only the files \
                         already complete were kept",
                        self.driver.world.time
                    );
                }
                let wall = self.wall_before + t_wall.elapsed().as_secs_f64();
                let saved = self
                    .driver
                    .sync()
                    .and_then(|()| self.save_for_resume(k, wall));
                return Err(match saved {
                    Err(e) => e.context("interrupted, and the state could not be saved"),
                    Ok(path) => anyhow::anyhow!(
                        "interrupted at t = {:.6e} s (step {k} of {steps}); the state is saved in \
                         {}: continue with the same command and --resume",
                        self.driver.world.time,
                        path.display()
                    ),
                });
            }
            let stepped = match self.driver.step(&mut all)? {
                // The last step is always sampled.
                Stepped::Step if k + 1 == steps => self
                    .driver
                    .sample_or_fail(&mut all)?
                    .map_or(Stepped::Sampled, Stepped::Failed),
                stepped => stepped,
            };
            let sampled = match stepped {
                Stepped::Failed(e) => {
                    if let Some(b) = &bar {
                        b.abandon();
                    }
                    let note = keep_last_good(&mut self.driver, self.out);
                    failure = Some((e, note));
                    break;
                }
                Stepped::Sampled => true,
                Stepped::Step => false,
            };
            if sampled
                && self
                    .options
                    .checkpoint_every
                    .is_some_and(|every| saved_at.elapsed() >= every && k + 1 < steps)
            {
                let wall = self.wall_before + t_wall.elapsed().as_secs_f64();
                drop(all);
                self.driver.sync()?;
                let path = self
                    .save_for_resume(k + 1, wall)
                    .context("cannot save the checkpoint for --resume")?;
                all = everyone(&mut self.series, &mut self.analysis, observers);
                saved_at = Instant::now();
                if self.options.log_progress && !self.options.progress {
                    let done = (k + 1 - self.done) as f64;
                    let left = (steps - k - 1) as f64;
                    let eta = t_wall.elapsed().as_secs_f64() * left / done.max(1.0);
                    eprintln!(
                        "t = {:.6} s: step {} of {steps} ({:.1}%) after {:.1} min of wall time, \
                             about {:.0} min to go; checkpoint saved in {}",
                        self.driver.world.time,
                        k + 1,
                        100.0 * (k + 1) as f64 / steps as f64,
                        wall / 60.0,
                        eta / 60.0,
                        path.display()
                    );
                }
            }
            if let Some(b) = &bar {
                if k % 64 == 0 {
                    b.set_position(k);
                    b.set_message(format!("{:.4e} s", self.driver.world.time));
                }
            }
        }
        self.wall = self.wall_before + t_wall.elapsed().as_secs_f64();
        if let Some(b) = &bar {
            b.finish_and_clear();
        }
        Ok(failure)
    }

    /// Commits `timeseries.csv` and, when the run completed, `beads.csv` and the analysis'
    /// files; writes `summary.json` (also for a failed run, with `completed: false`).
    fn finish(
        mut self,
        meta: RunMeta,
        failure: Option<(StepError, String)>,
        observers: &mut [&mut dyn Observer],
    ) -> anyhow::Result<Summary> {
        if failure.is_none() {
            // The observers' end (a saved state among them) sees the springs too.
            self.driver.sync()?;
        }
        let guards = self.driver.guards();
        let backend = self.driver.backend();
        let (neighbour_pairs, neighbour_builds) = self.driver.list()?;
        let on_cpu = backend == "cpu";
        let Self {
            driver: Driver { world, .. },
            out,
            series: Series { file, samples },
            analysis,
            settled,
            steps0,
            wall,
            ..
        } = self;
        file.commit()?;
        if failure.is_none() {
            write_atomic(&out.join("beads.csv"), beads_csv(&world).as_bytes())?;
        }
        let first = samples[0];
        let last = *samples.last().expect("a first sample");
        let omega = world.rotation.omega;
        let rotating = world.walls.iter().any(|w| w.rotating) && omega != 0.0;
        let power = if rotating {
            let series: Vec<(f64, f64)> = samples.iter().map(|s| (s.t, s.work_stirrer)).collect();
            steady::analyse(&series, world.drive.last_change(), omega)
        } else {
            None
        };
        let balance = match power {
            Some(p) => {
                let a = samples.iter().find(|s| s.t >= p.t0).unwrap_or(&first);
                energy_balance_error(a, &last)
            }
            None => energy_balance_error(&first, &last),
        };
        let window = power.map_or([0.0, last.t], |p| [p.t0, p.t1]);
        let analysis = analysis.filter(|_| failure.is_none());
        let (analysis_results, analysis_files) = match &analysis {
            Some(a) => {
                let (r, files) = a.finish(window, out)?;
                (Some(r), files)
            }
            None => (None, Vec::new()),
        };
        let mut effects = world.effects.names(!world.walls.is_empty());
        if let Some(a) = &analysis {
            effects.extend(a.config.names());
        }
        let steps = world.steps - steps0;
        let summary = Summary {
            scene: meta.scene,
            origin: meta.origin,
            beads: world.beads.len(),
            steps,
            dt: world.dt,
            dt_auto: meta.dt_auto,
            dt_bound: meta.dt_bound,
            simulated_time: world.time,
            wall_time_s: wall,
            particle_steps_per_s: world.beads.len() as f64 * steps as f64 / wall.max(1e-12),
            threads: rayon::current_num_threads(),
            effects: effects.iter().map(|e| e.to_string()).collect(),
            rpm: omega / RAD_PER_S_PER_RPM,
            completed: failure.is_none(),
            stopped_by: failure.as_ref().map(|(e, _)| e.to_string()),
            steady_window: power.map(|p| [p.t0, p.t1]),
            window_revolutions: power.map(|p| p.revolutions),
            stirrer_torque_Nm: power.map(|p| p.mean_torque),
            stirrer_torque_se_Nm: power.map(|p| p.torque_se),
            stirrer_power_W: power.map(|p| p.mean_power),
            stirrer_power_se_W: power.map(|p| p.power_se),
            steady: power.map(|p| p.steady),
            power_drift_W: power.map(|p| p.drift),
            power_drift_se_W: power.map(|p| p.drift_se),
            energy_balance_error: balance,
            energy_balance_error_run: energy_balance_error(&first, &last),
            settled_s: settled,
            kinetic_energy_J: last.kinetic_energy + last.rotational_energy,
            dissipated_contact_J: world.energy.dissipated_contact,
            dissipated_friction_J: world.energy.dissipated_friction,
            dissipated_lubrication_J: world.energy.dissipated_lubrication,
            work_walls_J: world.energy.work_walls,
            neighbour_pairs,
            neighbour_builds,
            guards,
            // The stages are timed on the CPU; a device steps them all in one.
            stages: if on_cpu {
                stage_times(&world, analysis.as_ref())
            } else {
                Vec::new()
            },
            backend,
            analysis: analysis_results,
            analysis_files,
        };
        if failure.is_none() {
            for o in observers.iter_mut() {
                o.finish(&world, &summary)?;
            }
        }
        write_atomic(
            &out.join("summary.json"),
            serde_json::to_string_pretty(&summary)?.as_bytes(),
        )?;
        for f in STATE_FILES.iter().chain(&["resume.json"]) {
            let _ = std::fs::remove_file(out.join(f));
        }
        match failure {
            Some((e, note)) => Err(anyhow::anyhow!(
                "{e}{note}\nsummary.json (completed: false) and timeseries.csv up to t = {:.6e} s \
                 are in {}",
                last.t,
                out.display()
            )),
            None => Ok(summary),
        }
    }
}

/// A progress bar of `steps` steps in the given template.
fn progress_bar(steps: u64, template: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(steps);
    bar.set_style(
        indicatif::ProgressStyle::with_template(template)
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar
}

/// A settling in progress: the beads settle under gravity with the rotating parts held still
/// for `steps` steps (the caller steps the world), then [`Settling::finish`] gives the walls
/// their drive back and starts the clock at t = 0. `run`, `fill` and the viewer settle so.
pub struct Settling {
    drive: Drive,
    /// Steps the settling takes.
    pub steps: u64,
}

impl Settling {
    /// Holds the rotating parts still for `seconds` of settling.
    pub fn start(world: &mut World, seconds: f64) -> Self {
        Self {
            drive: std::mem::take(&mut world.drive),
            steps: (seconds / world.dt).ceil() as u64,
        }
    }

    pub fn finish(self, world: &mut World) {
        world.drive = self.drive;
        world.restart_clock();
    }
}

/// Settles the beads under gravity for `seconds` with the rotating parts still, then starts
/// the clock at t = 0.
pub fn settle(world: &mut World, seconds: f64, progress: bool) -> Result<(), StepError> {
    let settling = Settling::start(world, seconds);
    let steps = settling.steps;
    let bar = progress.then(|| {
        progress_bar(
            steps,
            "settling {elapsed_precise} [{bar:40}] {percent:>3}% ETA {eta}",
        )
    });
    for k in 0..steps {
        if stopped() {
            break;
        }
        world.step()?;
        if let Some(b) = &bar {
            if k % 64 == 0 {
                b.set_position(k);
            }
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    settling.finish(world);
    Ok(())
}

/// How many samples the interrupted run in `out` had taken (the rows of `timeseries.csv` it
/// will keep): where a resumed run's observers that number their outputs go on from.
pub fn resumed_samples(out: &Path) -> anyhow::Result<usize> {
    Ok(read_resume(out)?.rows.len())
}

/// The progress an interrupted run saved in `out`.
fn read_resume(out: &Path) -> anyhow::Result<Resume> {
    let path = out.join("resume.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "nothing to resume in {}: no resume.json (was the run interrupted?)",
            out.display()
        )
    })?;
    serde_json::from_str(&text).with_context(|| format!("{} is damaged", path.display()))
}

/// Removes what a run killed outright left half-written in `out` (its `.NAME.PID.tmp` files).
fn remove_stale_temporaries(out: &Path) {
    let Ok(dir) = std::fs::read_dir(out) else {
        return;
    };
    for e in dir.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.starts_with('.') && name.ends_with(".tmp") {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// After a failed step: puts the world back to the last sampled state and saves it, complete
/// and loadable, as `out/last-good.state` for a look or a restart; the note that says so
/// (empty when it could not be saved).
fn keep_last_good(driver: &mut Driver, out: &Path) -> String {
    let path = out.join("last-good.state");
    match driver.back_to_sample() {
        Ok(t) if crate::checkpoint::save(&driver.world, &path).is_ok() => format!(
            "\nthe last good state (t = {t:.6e} s) is saved in {} (`beadmill run ... --from` it)",
            path.display()
        ),
        _ => String::new(),
    }
}

fn run_failed(e: StepError, out: &Path) -> anyhow::Error {
    anyhow::anyhow!("{e}\nno outputs were written to {}", out.display())
}
