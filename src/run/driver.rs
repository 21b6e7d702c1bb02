//! The one loop that steps a world, under every front end: `run` and `render` (which add the
//! files, the progress bar and the checkpoints around it, [`super::run`]), the viewer's thread
//! (a frame of steps at a time between commands) and `bench` (bare steps, timed).
//!
//! A [`Driver`] steps, tells its [`Observer`]s of every step and of every sample (one every
//! `every` simulated seconds, or when asked), looks at the guards at each sample, and keeps the
//! state of the last sample to go back to when a step fails.

use crate::analysis::Analysis;
use crate::dem::{DynamicState, StepError, World};
use crate::output::{Guards, Summary};
use serde::Serialize;

/// Something that watches a driven world: told of every step (an analysis following the
/// collisions), called with the world at t = 0 and at every sample, then once at the end of a
/// run with its summary (recorders, VTK writers).
pub trait Observer {
    /// After every step; most observers only look at the samples. (With an [`Engine`] of its
    /// own the world's beads are brought up to date only at the samples: a run with one
    /// refuses the observers that need every step, the analysis.)
    fn step(&mut self, _world: &World) {}
    fn sample(&mut self, world: &World) -> anyhow::Result<()>;
    fn finish(&mut self, _world: &World, _summary: &Summary) -> anyhow::Result<()> {
        Ok(())
    }
}

/// The analysis follows every step; its tables are written by the run's summary.
impl Observer for Analysis {
    fn step(&mut self, world: &World) {
        self.observe(world);
    }
    fn sample(&mut self, _world: &World) -> anyhow::Result<()> {
        Ok(())
    }
}

/// An engine other than the world's own that steps its beads (the GPU stepper). The world
/// keeps the clock, one [`World::advance_clock`] a step; its beads, ledger and last tallies
/// are brought up to date from the engine at each sample ([`Engine::sync`]), the only times
/// the observers look at them.
pub trait Engine: Send {
    /// What steps the beads, for `summary.json` (e.g. "gpu: Vulkan NVIDIA H100 (DiscreteGpu)").
    fn name(&self) -> String;
    /// One step of the beads (it may only be queued); the world's clock advances.
    fn step(&mut self, world: &mut World);
    /// Waits for the steps queued and brings the world's beads, ledger and last tallies up to
    /// date; an error if a step failed on the way.
    fn sync(&mut self, world: &mut World) -> Result<(), StepError>;
    /// Waits for the steps queued and brings the world's ledger and last tallies up to date,
    /// its beads left as the last sync left them (for a window that draws the beads from
    /// where they are stepped; the sums may be added up where they are, to a looser rounding
    /// than a sync's); an error if a step failed on the way.
    fn tally(&mut self, world: &mut World) -> Result<(), StepError>;
    /// The contacts' tangential springs into the world (which a sync leaves cleared), for a
    /// checkpoint; after a sync.
    fn springs(&mut self, world: &mut World) -> anyhow::Result<()>;
    /// Starts again from the world as it is (after it was put back to a sample).
    fn reload(&mut self, world: &World) -> anyhow::Result<()>;
    /// The deepest overlap (a fraction of the smaller diameter) and the highest speed (m/s)
    /// since the last call, seen at every step.
    fn guards(&mut self, world: &World) -> Result<(f64, f64), StepError>;
    /// The neighbour list's pairs now and how often it was built.
    fn list(&self) -> anyhow::Result<(usize, u64)>;
    /// The engine as what it is, for a front end that knows it (the viewer painting the beads
    /// on the GPU stepper's device).
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any;
}

/// What a step of the driver did.
#[derive(Debug)]
pub enum Stepped {
    /// A step, no sample due.
    Step,
    /// A step, then a sample (the observers have seen it).
    Sampled,
    /// The step failed: the world is as the failed step left it ([`Driver::back_to_sample`]).
    Failed(StepError),
}

/// A world being stepped: the sampling schedule, the guards watched at the samples and the
/// state of the last sample.
pub struct Driver {
    pub world: World,
    /// Simulated seconds between samples (infinite: only the samples asked for).
    every: f64,
    /// When the next sample is due.
    pub(super) next_sample: f64,
    pub(super) watch: Watch,
    /// The state at the last sample, kept for a step that fails.
    last_good: DynamicState,
    /// The engine that steps the beads, when not the world itself.
    engine: Option<Box<dyn Engine>>,
}

impl Driver {
    /// Samples every `every` simulated seconds from the world's time now (`f64::INFINITY`:
    /// only when [`Driver::sample`] is called); the guards start from the world as it is.
    pub fn new(world: World, every: f64) -> Self {
        let watch = Watch::new(&world);
        let next_sample = world.time + every;
        Self::resumed(world, every, next_sample, watch)
    }

    /// Goes on with the schedule and the guards of an interrupted run.
    pub(super) fn resumed(world: World, every: f64, next_sample: f64, watch: Watch) -> Self {
        Self {
            next_sample,
            last_good: world.dynamic_state(),
            every,
            watch,
            world,
            engine: None,
        }
    }

    /// The beads stepped by `engine` from now on, the world keeping the clock.
    pub fn with_engine(mut self, engine: Box<dyn Engine>) -> Self {
        self.engine = Some(engine);
        self
    }

    /// The beads stepped by `engine` from now on (None: by the world itself).
    pub fn set_engine(&mut self, engine: Option<Box<dyn Engine>>) {
        self.engine = engine;
    }

    /// Whether an engine other than the world's own steps the beads.
    pub fn has_engine(&self) -> bool {
        self.engine.is_some()
    }

    /// Brings the world's beads, ledger and tallies up to date with the engine that steps
    /// them (its springs stay there), to look at them between samples (the viewer's frames).
    pub fn refresh(&mut self) -> Result<(), StepError> {
        match &mut self.engine {
            Some(e) => e.sync(&mut self.world),
            None => Ok(()),
        }
    }

    /// Brings the world's ledger and tallies up to date with the engine that steps the beads,
    /// the beads left there ([`Engine::tally`]).
    pub fn tally(&mut self) -> Result<(), StepError> {
        match &mut self.engine {
            Some(e) => e.tally(&mut self.world),
            None => Ok(()),
        }
    }

    /// The engine that steps the beads, when not the world itself.
    pub fn engine_mut(&mut self) -> Option<&mut (dyn Engine + 'static)> {
        self.engine.as_deref_mut()
    }

    /// The engine that steps the beads starts again from the world as it is now (after the
    /// world was changed: a live change, a state restored).
    pub fn reload(&mut self) -> anyhow::Result<()> {
        match &mut self.engine {
            Some(e) => e.reload(&self.world),
            None => Ok(()),
        }
    }

    /// What steps the beads: "cpu", or the engine's name.
    pub fn backend(&self) -> String {
        self.engine.as_ref().map_or("cpu".into(), |e| e.name())
    }

    /// The neighbour list's pairs and builds, from the engine that steps the beads.
    pub fn list(&self) -> anyhow::Result<(usize, u64)> {
        match &self.engine {
            Some(e) => e.list(),
            None => Ok((self.world.neighbour_pairs(), self.world.neighbour_builds())),
        }
    }

    /// Brings the world up to date with the engine that steps its beads, its contacts'
    /// springs included (nothing to do when the world steps itself): before it is saved.
    pub fn sync(&mut self) -> anyhow::Result<()> {
        match &mut self.engine {
            Some(e) => {
                e.sync(&mut self.world)?;
                e.springs(&mut self.world)
            }
            None => Ok(()),
        }
    }

    /// One step, told to the observers, then a sample when one is due.
    pub fn step(&mut self, observers: &mut [&mut dyn Observer]) -> anyhow::Result<Stepped> {
        match &mut self.engine {
            Some(e) => e.step(&mut self.world),
            None => {
                if let Err(e) = self.world.step() {
                    return Ok(Stepped::Failed(e));
                }
            }
        }
        for o in observers.iter_mut() {
            o.step(&self.world);
        }
        let w = &self.world;
        if w.time + 1e-9 * w.dt >= self.next_sample {
            return Ok(match self.sample_or_fail(observers)? {
                None => Stepped::Sampled,
                Some(e) => Stepped::Failed(e),
            });
        }
        Ok(Stepped::Step)
    }

    /// A sample now: the guards look, the state is kept as the last good one, the observers see
    /// it, and the next sample falls `every` later.
    /// With an engine of its own the world is brought up to date first; a step that failed on
    /// the way comes back as the error.
    pub fn sample(&mut self, observers: &mut [&mut dyn Observer]) -> anyhow::Result<()> {
        self.sample_or_fail(observers)?
            .map_or(Ok(()), |e| Err(anyhow::Error::new(e)))
    }

    /// A sample, or the step error that the engine's steps since the last one ended in.
    pub fn sample_or_fail(
        &mut self,
        observers: &mut [&mut dyn Observer],
    ) -> anyhow::Result<Option<StepError>> {
        let seen = match &mut self.engine {
            Some(e) => {
                let synced = e.sync(&mut self.world).and_then(|()| e.guards(&self.world));
                match synced {
                    Ok(seen) => Some(seen),
                    Err(err) => return Ok(Some(err)),
                }
            }
            None => None,
        };
        let w = &self.world;
        self.watch.look(w, seen);
        self.last_good = w.dynamic_state();
        for o in observers.iter_mut() {
            o.sample(w)?;
        }
        while self.next_sample <= w.time + 1e-9 * w.dt {
            self.next_sample += self.every;
        }
        Ok(None)
    }

    /// After a failed step: the world as it was at the last sample. Returns that time.
    pub fn back_to_sample(&mut self) -> anyhow::Result<f64> {
        self.world.restore(self.last_good.clone())?;
        if let Some(e) = &mut self.engine {
            e.reload(&self.world)?;
        }
        Ok(self.world.time)
    }

    /// The guards of the samples so far (the deepest overlap, the most beads outside the walls,
    /// the fastest bead) with the world's own counts.
    pub fn guards(&self) -> Guards {
        guards(&self.world, &self.watch)
    }

    /// The guards start afresh (the viewer's Reset, a live change).
    pub fn watch_afresh(&mut self) {
        self.watch = Watch::new(&self.world);
    }
}

/// An overlap deeper than this fraction of a diameter is counted as a warning.
pub const OVERLAP_WARNING: f64 = 0.1;

/// The guards of summary.json: the world's own counts over the run and what `watch` saw at
/// the samples.
fn guards(world: &World, watch: &Watch) -> Guards {
    let films = world.film_stats();
    let implicit = world.lubrication_implicit();
    Guards {
        coincident_centres: world.guards.coincident_centres,
        beads_in_walls: world.guards.beads_in_walls,
        escaped_beads_max: watch.escaped,
        max_overlap: watch.max_overlap,
        deep_overlap_samples: watch.deep,
        max_speed: watch.max_speed,
        fast_samples: watch.fast,
        speed_cap: watch.cap,
        lubrication_integrator: world
            .effects
            .lubrication
            .map(|_| if implicit { "implicit" } else { "explicit" }.to_string()),
        film_solves: implicit.then_some(films.solves),
        film_iterations_mean: implicit
            .then(|| films.iterations as f64 / films.solves.max(1) as f64),
        film_iterations_max: implicit.then_some(films.max_iterations),
        film_solves_unconverged: implicit.then_some(films.unconverged),
    }
}

/// Watches the guard quantities at every sample.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub(super) struct Watch {
    escaped: usize,
    max_overlap: f64,
    deep: usize,
    max_speed: f64,
    fast: usize,
    cap: f64,
}

impl Watch {
    fn new(world: &World) -> Self {
        let surface = world.drive.max_omega() * world.rotating_reach();
        let mut w = Watch {
            escaped: 0,
            max_overlap: 0.0,
            deep: 0,
            max_speed: 0.0,
            fast: 0,
            cap: (10.0 * surface.max(world.max_speed())).max(10.0),
        };
        w.look(world, None);
        w
    }

    /// Looks at the world, or takes the deepest overlap and highest speed `seen` by the
    /// engine that steps it.
    fn look(&mut self, world: &World, seen: Option<(f64, f64)>) {
        self.escaped = self.escaped.max(world.escaped());
        let (o, v) = seen.unwrap_or_else(|| (world.max_overlap(), world.max_speed()));
        self.max_overlap = self.max_overlap.max(o);
        self.deep += usize::from(o > OVERLAP_WARNING);
        self.max_speed = self.max_speed.max(v);
        self.fast += usize::from(v > self.cap);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{self, SceneSource};

    fn world(name: &str) -> World {
        let source = SceneSource::resolve(name).unwrap();
        let sc = scene::load_scaled(&source, &["beads.settle=0".into()], None).unwrap();
        sc.build(&source).unwrap().world
    }

    /// Counts what it is told.
    #[derive(Default)]
    struct Count {
        steps: usize,
        samples: Vec<u64>,
    }

    impl Observer for Count {
        fn step(&mut self, _world: &World) {
            self.steps += 1;
        }
        fn sample(&mut self, world: &World) -> anyhow::Result<()> {
            self.samples.push(world.steps);
            Ok(())
        }
    }

    /// Samples fall every `every` of simulated time, counted from the world's time at the
    /// start (here 5 steps apart); every step is told; with an infinite interval only the
    /// samples asked for are taken.
    #[test]
    fn samples_fall_every_interval_and_every_step_is_told() {
        let w = world("two-beads");
        let (dt, s0) = (w.dt, w.steps);
        let mut d = Driver::new(w, 5.0 * dt);
        let mut c = Count::default();
        for _ in 0..23 {
            assert!(!matches!(
                d.step(&mut [&mut c]).unwrap(),
                Stepped::Failed(_)
            ));
        }
        assert_eq!(c.steps, 23);
        let at: Vec<u64> = c.samples.iter().map(|s| s - s0).collect();
        assert_eq!(at, [5, 10, 15, 20]);

        let mut d = Driver::new(world("two-beads"), f64::INFINITY);
        let mut c = Count::default();
        for _ in 0..50 {
            d.step(&mut [&mut c]).unwrap();
        }
        d.sample(&mut [&mut c]).unwrap();
        assert_eq!((c.steps, c.samples.len()), (50, 1));
    }

    /// A step that fails (a bead's velocity made non-finite after a sample) is reported, not
    /// sampled, and the driver takes the world back to the state of the last sample exactly.
    #[test]
    fn a_failed_step_goes_back_to_the_last_sample() {
        let w = world("two-beads");
        let dt = w.dt;
        let mut d = Driver::new(w, 4.0 * dt);
        for _ in 0..8 {
            d.step(&mut []).unwrap();
        }
        let (t, x) = (d.world.time, d.world.beads.x.clone());
        d.step(&mut []).unwrap();
        d.world.beads.v[1].x = f64::NAN;
        let mut c = Count::default();
        let failed = d.step(&mut [&mut c]).unwrap();
        assert!(
            matches!(failed, Stepped::Failed(StepError::NonFinite { .. })),
            "{failed:?}"
        );
        assert!(c.samples.is_empty() && c.steps == 0);
        assert_eq!(d.back_to_sample().unwrap(), t);
        assert_eq!(d.world.beads.x, x);
        assert!(d.world.beads.v.iter().all(|v| v.is_finite()));
    }

    /// The guards are the maxima over the samples: an overlap seen at one sample stays in them
    /// after the beads part, until they start afresh.
    #[test]
    fn the_guards_keep_the_deepest_overlap_of_the_samples() {
        let mut d = Driver::new(world("two-beads"), f64::INFINITY);
        assert_eq!(d.guards().max_overlap, 0.0);
        let b = &mut d.world.beads;
        let gap = b.x[1] - b.x[0];
        let sum = b.radius[0] + b.radius[1];
        let x0 = b.x[0];
        // Overlapping by 5% of the first diameter, then apart again.
        b.x[1] = x0 + gap.normalize() * (sum - 0.05 * 2.0 * b.radius[0]);
        d.world.set_skin(d.world.numerics.skin);
        d.sample(&mut []).unwrap();
        let deep = d.guards().max_overlap;
        assert!((deep - 0.05).abs() < 1e-9, "{deep}");
        d.world.beads.x[1] = x0 + gap;
        d.world.set_skin(d.world.numerics.skin);
        d.sample(&mut []).unwrap();
        assert_eq!(d.guards().max_overlap, deep);
        d.watch_afresh();
        assert_eq!(d.guards().max_overlap, 0.0);
    }
}
