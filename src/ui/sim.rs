//! The simulation side of the viewer: a thread that owns the world, takes commands from the
//! UI (speed, viscosity, effect toggles, pause, step, reset, another scene) and hands
//! snapshots back through a double buffer, so the UI never waits for a step and no frame
//! allocates once the buffers have grown to the bead count.

use crate::analysis::regions::Regions;
use crate::dem::drive::RAD_PER_S_PER_RPM;
use crate::dem::{Drive, DynamicState, Effects, LubricationModel, Stage, StepError};
use crate::render::{ColourBy, Snapshot};
use crate::run::{Driver, Stepped};
use crate::scene::{self, Scene, SceneSource};
use glam::DVec3;
use std::collections::VecDeque;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A live change in words, for messages.
fn describe(c: &Cmd) -> String {
    match c {
        Cmd::SetRpm(r) => format!("the speed of {r} rpm"),
        Cmd::SetViscosity(e) => format!("the viscosity of {e} Pa s"),
        Cmd::OuterCutoff(x) => format!("the films' outer cut-off of {x}"),
        Cmd::Lubrication(on) => format!("lubrication {}", if *on { "on" } else { "off" }),
        Cmd::Gravity(on) => format!("gravity {}", if *on { "on" } else { "off" }),
        Cmd::Friction(on) => format!("friction {}", if *on { "on" } else { "off" }),
        other => format!("{other:?}"),
    }
}

/// What the UI can ask of the simulation.
#[derive(Clone, Debug, PartialEq)]
pub enum Cmd {
    /// Stirrer (or drum) speed, rpm.
    SetRpm(f64),
    /// Liquid viscosity, Pa s (0 = dry: lubrication off).
    SetViscosity(f64),
    Gravity(bool),
    Friction(bool),
    Lubrication(bool),
    Pause(bool),
    /// One step (while paused).
    Step,
    /// Back to the settled state the scene started from.
    Reset,
    /// Steps between two snapshots.
    StepsPerFrame(u32),
    /// Simulated seconds per wall second (None: as fast as possible).
    RealTime(Option<f64>),
    ColourBy(ColourBy),
    /// Accuracy knob: steps per contact duration (sets dt through the contact bound).
    StepsPerContact(f64),
    /// Accuracy knob: how the films are integrated.
    Integrator(crate::dem::LubricationIntegrator),
    /// Speed knob: the Verlet skin, × the largest bead diameter.
    Skin(f64),
    /// Accuracy knob: the films' outer cut-off, × (a_i + a_j).
    OuterCutoff(f64),
    /// Coarse-grain the beads on a plane normal to an axis (0 = x, 1 = y, 2 = z) at a
    /// position, m, across a slab of a thickness, m (0: the scene's default), and show it on
    /// the cut plane; None stops it.
    Field(Option<(usize, f64, f64)>),
    /// Load another scene (file or preset) by name.
    Load(String),
    Quit,
}

impl Cmd {
    /// Whether the command changes what the world computes or how fast its walls turn (the
    /// live changes a bead entering a wall can refuse).
    fn changes_effects(&self) -> bool {
        matches!(
            self,
            Cmd::SetViscosity(_)
                | Cmd::OuterCutoff(_)
                | Cmd::Lubrication(_)
                | Cmd::Gravity(_)
                | Cmd::Friction(_)
                | Cmd::SetRpm(_)
        )
    }

    /// Whether the command changes the world's state or numerics (an engine stepping it
    /// elsewhere then starts again from it).
    fn changes_world(&self) -> bool {
        self.changes_effects()
            || matches!(
                self,
                Cmd::StepsPerContact(_) | Cmd::Integrator(_) | Cmd::Skin(_) | Cmd::Reset
            )
    }
}

/// Where the simulation stands, for the panels.
#[derive(Clone, Debug, Default)]
pub struct Status {
    pub scene: String,
    /// What steps the beads: "cpu", or "gpu: " and the device.
    pub backend: String,
    /// Changes whenever another scene is loaded (the renderer rebuilds its meshes).
    pub generation: u64,
    pub walls: Vec<crate::dem::Wall>,
    pub domain: (DVec3, DVec3),
    pub regions: Option<Regions>,
    pub beads: usize,
    pub time: f64,
    pub steps: u64,
    pub rpm: f64,
    pub viscosity: f64,
    pub gravity: bool,
    pub friction: bool,
    pub lubrication: bool,
    pub has_friction: bool,
    pub dt: f64,
    /// The stability bound (or guard) that set dt.
    pub dt_reason: String,
    pub steps_per_s: f64,
    pub particle_steps_per_s: f64,
    /// Simulated seconds per wall second.
    pub sim_rate: f64,
    pub steps_per_contact: f64,
    pub implicit: bool,
    /// Verlet skin, × the largest diameter.
    pub skin: f64,
    /// The films' outer cut-off, × (a_i + a_j).
    pub outer_cutoff: f64,
    /// Share of the step's wall time per stage, over the last second.
    pub stages: Vec<(&'static str, f64)>,
    /// (t, torque N m, power W).
    pub history: VecDeque<(f64, f64, f64)>,
    pub paused: bool,
    pub settling: bool,
    /// Set when the simulation stopped on an error (non-finite state, a bad scene).
    pub error: Option<String>,
    /// Something the simulation changed by itself, to show.
    pub note: Option<String>,
    /// Guards as a run's summary reports them, from the samples since the start, the last
    /// live change or Reset: the most beads outside the walls and the deepest overlap
    /// (fraction of a diameter).
    pub escaped: usize,
    pub max_overlap: f64,
    /// Live analysis of the contacts now (over the last half second): share of the collision
    /// energy by mode (impact, torsion, shearing, rolling) and, for mills, % of contacts per
    /// region (`1B` … `3F`).
    pub mode_shares: [f64; 4],
    pub region_percent: Option<[f64; 9]>,
    pub steps_per_frame: u32,
    /// The coarse-grained field on the cut plane, when asked for.
    pub field: Option<Arc<LiveField>>,
}

/// The coarse-grained speed (or spin, when beads are coloured by spin) on a plane, averaged
/// over the last few snapshots, as an image for the cut plane (coloured like the beads).
#[derive(Clone, Debug)]
pub struct LiveField {
    pub image: crate::render::FieldImage,
    /// The largest value: m/s, or rad/s for spin.
    pub hi: f64,
    pub spin: bool,
    /// Snapshots in the average.
    pub snapshots: usize,
}

/// Snapshots the live field averages.
const FIELD_SNAPSHOTS: usize = 8;

/// What the simulation thread and the UI share.
pub struct Shared {
    pub front: Snapshot,
    pub fresh: bool,
    pub status: Status,
    /// The window's device, once it has one: the GPU engine steps the beads on it and paints
    /// them there for the renderer.
    pub device: Option<crate::gpu::SharedDevice>,
}

/// The UI's end of the simulation.
pub struct SimHandle {
    pub tx: Sender<Cmd>,
    pub shared: Arc<Mutex<Shared>>,
    thread: Option<JoinHandle<()>>,
}

impl SimHandle {
    /// Starts the simulation thread on a scene (file or preset name) with `--set` overrides.
    pub fn start(scene_name: &str, set: &[String], beads: Option<usize>) -> anyhow::Result<Self> {
        let sim = Sim::load(scene_name, set, beads)?;
        let shared = Arc::new(Mutex::new(Shared {
            front: Snapshot::default(),
            fresh: false,
            status: sim.status.clone(),
            device: None,
        }));
        let (tx, rx) = channel();
        let sh = shared.clone();
        let set = set.to_vec();
        let thread = std::thread::Builder::new()
            .name("simulation".into())
            .spawn(move || sim.run(rx, sh, set))?;
        Ok(SimHandle {
            tx,
            shared,
            thread: Some(thread),
        })
    }

    pub fn send(&self, c: Cmd) {
        let _ = self.tx.send(c);
    }

    /// Swaps the newest snapshot into `into` (O(1)); true when there was a new one.
    pub fn take_snapshot(&self, into: &mut Snapshot) -> bool {
        let mut s = self.shared.lock().expect("simulation state");
        if s.fresh {
            std::mem::swap(&mut s.front, into);
            s.fresh = false;
            true
        } else {
            false
        }
    }

    pub fn status(&self) -> Status {
        self.shared.lock().expect("simulation state").status.clone()
    }

    /// The window's device, for the GPU engine to step and paint the beads on.
    pub fn share_device(&self, device: crate::gpu::SharedDevice) {
        self.shared.lock().expect("simulation state").device = Some(device);
    }
}

impl Drop for SimHandle {
    fn drop(&mut self) {
        let _ = self.tx.send(Cmd::Quit);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Wall time between the snapshots the thread publishes while the beads settle.
const SETTLING_FRAME: Duration = Duration::from_millis(40);

/// How long the GPU engine waits for the window's device before it opens one of its own (and
/// the beads are read back for each frame).
const WINDOW_WAIT: Duration = Duration::from_secs(30);

/// What the commands that came while the thread was busy (settling, waiting for the window)
/// ask: to go on, to quit, or another scene.
enum Busy {
    Go,
    Quit,
    Load(Box<Sim>),
}

/// The simulation thread's state: the world on the run's [`Driver`], sampled (its guards
/// looked at, its state kept to go back to) every half second of wall time.
pub struct Sim {
    pub driver: Driver,
    pub scene: Scene,
    start: Option<DynamicState>,
    settle: f64,
    pub status: Status,
    back: Snapshot,
    colour_by: ColourBy,
    real_time: Option<f64>,
    lubrication_model: LubricationModel,
    gravity: DVec3,
    field_slab: Option<crate::analysis::coarse::Slab>,
    field_snapshots: VecDeque<crate::analysis::coarse::Field>,
    /// The state and settings just before the last live change of speed or liquid, to go
    /// back to when the walls cannot hold what it brought.
    undo: Option<Undo>,
    /// Opens the engine that steps the beads once they have settled (None: the CPU's own).
    engine: Option<crate::run::EngineMaker>,
    /// Whether the beads are painted on the device that steps them (the window's), rather than
    /// read back for each frame.
    painting: bool,
}

/// A live change that can be taken back: the state before it, the commands that restore the
/// settings of then, and the change itself.
struct Undo {
    state: DynamicState,
    settings: Vec<Cmd>,
    change: Cmd,
}

impl Sim {
    /// Builds the scene's world (not yet settled: the thread settles it first).
    pub fn load(name: &str, set: &[String], beads: Option<usize>) -> anyhow::Result<Self> {
        let source = SceneSource::resolve(name)?;
        let sc = scene::load_scaled(&source, set, beads)?;
        let built = sc.build(&source)?;
        // What the device does not step is refused before the window opens.
        let engine = crate::gpu::maker_for(&sc, &built.world)?;
        let mut world = built.world;
        let domain = sc.domain().unwrap_or_else(|| world.beads.bounds());
        let regions = sc
            .chamber()
            .map(|(radius, length)| Regions { radius, length });
        let lubrication_model = world
            .effects
            .lubrication
            .unwrap_or(LubricationModel::with_viscosity(0.0));
        let gravity = world.effects.gravity.unwrap_or(DVec3::new(0.0, 0.0, -9.81));
        let (dt, why) = world.auto_dt();
        let (dt, why) = if built.dt_auto {
            (dt, why)
        } else if world.dt <= dt {
            (world.dt, "set by the scene".to_string())
        } else {
            (dt, why)
        };
        world.dt = dt;
        let status = Status {
            scene: sc.name.clone(),
            backend: "cpu".into(),
            walls: world.walls.clone(),
            domain,
            regions,
            beads: world.beads.len(),
            // The speed the drive settles at (a ramped start, as `ls1`'s, begins at rest).
            rpm: world.drive.omega_at(world.drive.last_change()) / RAD_PER_S_PER_RPM,
            viscosity: world.effects.lubrication.map_or(0.0, |l| l.viscosity),
            gravity: world.effects.gravity.is_some(),
            friction: world.effects.friction,
            lubrication: world.effects.lubrication.is_some(),
            has_friction: sc.material.friction > 0.0 && world.effects.contact.is_some(),
            dt,
            dt_reason: why,
            steps_per_frame: 20,
            steps_per_contact: world.numerics.steps_per_contact,
            implicit: world.lubrication_implicit(),
            skin: world.numerics.skin,
            outer_cutoff: lubrication_model.outer_cutoff,
            settling: built.settle > 0.0,
            ..Default::default()
        };
        Ok(Sim {
            driver: Driver::new(world, f64::INFINITY),
            scene: sc,
            start: None,
            settle: built.settle,
            status,
            back: Snapshot::default(),
            colour_by: ColourBy::Speed,
            real_time: None,
            lubrication_model,
            gravity,
            field_slab: None,
            field_snapshots: VecDeque::new(),
            undo: None,
            engine,
            painting: false,
        })
    }

    /// The beads go to the engine the scene asks for (after the settling, which the CPU does):
    /// on the GPU, on `device` when there is one (the window's: the beads are then painted
    /// there for each frame, not read back), else on a device of its own.
    pub fn attach_engine(&mut self, device: Option<crate::gpu::SharedDevice>) {
        let Some(make) = self.engine else {
            return;
        };
        let painting = device.is_some();
        let engine: anyhow::Result<Box<dyn crate::run::Engine>> = match device {
            Some(d) => {
                crate::gpu::DeviceEngine::new(crate::gpu::Compute::on(d), &self.driver.world)
                    .map(|e| Box::new(e) as Box<dyn crate::run::Engine>)
                    .map_err(Into::into)
            }
            None => make(&self.driver.world),
        };
        match engine {
            Ok(e) => {
                self.status.backend = e.name();
                self.driver.set_engine(Some(e));
                self.painting = painting;
            }
            Err(e) => {
                self.status.error = Some(format!("{e:#}; the beads are stepped on the CPU"));
            }
        }
    }

    /// The beads painted where the engine steps them, into the back snapshot; false when they
    /// are not (stepped on the CPU, or on a device the window does not draw with).
    fn paint(&mut self) -> bool {
        if !self.painting {
            return false;
        }
        let Some(engine) = self
            .driver
            .engine_mut()
            .and_then(|e| e.as_any_mut().downcast_mut::<crate::gpu::DeviceEngine>())
        else {
            return false;
        };
        match engine.paint(self.colour_by, self.status.regions.as_ref()) {
            Ok(p) => {
                self.back
                    .painted(&self.driver.world, p.beads, &p.levels, p.max);
                true
            }
            Err(e) => {
                self.status.error = Some(format!("{e}"));
                false
            }
        }
    }

    /// Answers the commands that came while the thread is busy: Quit and Load at once, the
    /// others kept in `pending` for when the beads have settled.
    fn while_busy(&mut self, rx: &Receiver<Cmd>, set: &[String], pending: &mut Vec<Cmd>) -> Busy {
        while let Ok(c) = rx.try_recv() {
            match c {
                Cmd::Quit => return Busy::Quit,
                Cmd::Load(name) => match self.next(&name, set) {
                    Ok(next) => return Busy::Load(Box::new(next)),
                    Err(e) => self.status.error = Some(format!("cannot load {name}: {e:#}")),
                },
                c => pending.push(c),
            }
        }
        Busy::Go
    }

    /// Adds a snapshot of the coarse-grained field (when one is asked for) and publishes the
    /// mean of the last few as an image.
    fn sample_field(&mut self) {
        let Some(slab) = &self.field_slab else {
            self.status.field = None;
            return;
        };
        use crate::analysis::coarse;
        self.field_snapshots
            .push_back(coarse::snapshot(slab, &self.driver.world.beads));
        while self.field_snapshots.len() > FIELD_SNAPSHOTS {
            self.field_snapshots.pop_front();
        }
        let all: Vec<&coarse::Field> = self.field_snapshots.iter().collect();
        let Some(mean) = coarse::mean(&all) else {
            return;
        };
        let spin = self.colour_by == ColourBy::Spin;
        let image =
            crate::render::FieldImage::on_slab(slab, &mean, self.scene.material.density, spin);
        self.status.field = Some(Arc::new(LiveField {
            hi: image.max() as f64,
            image,
            spin,
            snapshots: all.len(),
        }));
    }

    /// A sample of the world as it is now, with the guards started afresh: after the settling,
    /// a live change or Reset, what a failed step goes back to and what the guards count from.
    fn sample_afresh(&mut self) {
        self.driver.watch_afresh();
        // Without observers a sample cannot fail.
        let _ = self.driver.sample(&mut []);
    }

    /// The commands that set the speed and the liquid as they are now.
    fn settings(&self) -> Vec<Cmd> {
        vec![
            Cmd::SetRpm(self.status.rpm),
            Cmd::OuterCutoff(self.status.outer_cutoff),
            Cmd::SetViscosity(self.status.viscosity),
            Cmd::Lubrication(self.status.lubrication),
            Cmd::Gravity(self.status.gravity),
            Cmd::Friction(self.status.friction),
        ]
    }

    /// Applies one command to the world.
    pub fn apply(&mut self, c: &Cmd) {
        // A world stepped elsewhere is brought up to date, its springs included, before it
        // changes (and the engine starts again from it after, in `set`).
        if self.driver.has_engine() && c.changes_world() {
            if let Err(e) = self.driver.sync() {
                self.status.error = Some(format!("{e:#}"));
                return;
            }
        }
        if c.changes_effects() {
            self.undo = Some(Undo {
                state: self.driver.world.dynamic_state(),
                settings: self.settings(),
                change: c.clone(),
            });
        }
        self.set(c);
    }

    /// Applies one command to the world, without keeping the way back.
    fn set(&mut self, c: &Cmd) {
        let mut effects: Effects = self.driver.world.effects.clone();
        match *c {
            Cmd::SetRpm(rpm) => {
                self.driver.world.drive = Drive::constant(rpm * RAD_PER_S_PER_RPM);
                self.status.rpm = rpm;
            }
            Cmd::SetViscosity(eta) => {
                // Choosing a viscosity means wanting that liquid: lubrication follows it (off
                // at 0, on above).
                self.lubrication_model.viscosity = eta.max(0.0);
                self.status.viscosity = eta.max(0.0);
                effects.lubrication = (eta > 0.0).then_some(self.lubrication_model);
                self.status.lubrication = eta > 0.0;
            }
            Cmd::Lubrication(on) => {
                effects.lubrication = (on && self.lubrication_model.viscosity > 0.0)
                    .then_some(self.lubrication_model);
                self.status.lubrication = effects.lubrication.is_some();
            }
            Cmd::Gravity(on) => {
                effects.gravity = on.then_some(self.gravity);
                self.status.gravity = on;
            }
            Cmd::Friction(on) => {
                effects.friction = on && self.status.has_friction;
                self.status.friction = effects.friction;
            }
            Cmd::Pause(p) => self.status.paused = p,
            Cmd::StepsPerFrame(n) => self.status.steps_per_frame = n.max(1),
            Cmd::RealTime(r) => self.real_time = r.filter(|r| *r > 0.0),
            Cmd::ColourBy(b) => {
                self.colour_by = b;
                if self.field_slab.is_some() {
                    self.sample_field();
                }
            }
            Cmd::Field(plane) => {
                self.field_snapshots.clear();
                self.field_slab = plane.and_then(|(axis, at, thickness)| {
                    self.scene
                        .slab_at(axis, at, (thickness > 0.0).then_some(thickness))
                });
                self.sample_field();
            }
            Cmd::StepsPerContact(n) => {
                self.driver.world.numerics.steps_per_contact = n.max(1.0);
                self.status.steps_per_contact = self.driver.world.numerics.steps_per_contact;
            }
            Cmd::Integrator(i) => {
                self.driver.world.numerics.lubrication = i;
                let e = self.driver.world.effects.clone();
                self.driver.world.set_effects(e);
            }
            Cmd::Skin(s) => {
                let s = s.clamp(0.01, 2.0);
                self.driver.world.set_skin(s);
                self.status.skin = s;
            }
            Cmd::OuterCutoff(c) => {
                let c = self.lubrication_model.fitting_outer_cutoff(c);
                self.lubrication_model.outer_cutoff = c;
                self.status.outer_cutoff = c;
                if let Some(l) = effects.lubrication.as_mut() {
                    l.outer_cutoff = c;
                }
            }
            Cmd::Reset => {
                if let Some(s) = &self.start {
                    self.status.error = self
                        .driver
                        .world
                        .restore(s.clone())
                        .err()
                        .map(|e| format!("cannot go back to the start: {e}"));
                    self.status.history.clear();
                    self.field_snapshots.clear();
                }
            }
            Cmd::Step | Cmd::Load(_) | Cmd::Quit => {}
        }
        if c.changes_effects() {
            self.driver.world.set_effects(effects);
        }
        // Live changes never break the stability bound: dt follows it.
        let (dt, why) = self.driver.world.auto_dt();
        self.driver.world.dt = dt;
        self.status.dt = dt;
        self.status.dt_reason = why;
        self.status.implicit = self.driver.world.lubrication_implicit();
        if c.changes_world() {
            if let Err(e) = self.driver.reload() {
                self.status.error = Some(format!("{e:#}"));
            }
        }
        // The guards count from the changed world (on the device, once it has it).
        if c.changes_effects() || (*c == Cmd::Reset && self.start.is_some()) {
            self.sample_afresh();
        }
    }

    fn publish(&mut self, shared: &Mutex<Shared>) {
        if !self.paint() {
            self.back.fill(
                &self.driver.world,
                self.colour_by,
                self.status.regions.as_ref(),
            );
        }
        let w = &self.driver.world;
        self.status.time = w.time;
        self.status.steps = w.steps;
        self.status.history.push_back((
            w.time,
            w.last.stirrer_torque,
            w.last.stirrer_torque * w.rotation.omega,
        ));
        while self.status.history.len() > 4000 {
            self.status.history.pop_front();
        }
        let mut s = shared.lock().expect("simulation state");
        std::mem::swap(&mut s.front, &mut self.back);
        s.fresh = true;
        // The status is small apart from the history; clone_from reuses its buffers.
        s.status.clone_from(&self.status);
    }

    /// Steps `n` times; stops on the first error, which it reports. When a bead has entered
    /// a wall after a live change, the change is refused: the state and settings from just
    /// before it come back, and the message names the change and the fix. Any other failure
    /// takes the world back to its last sample, paused.
    fn advance(&mut self, n: u32) -> bool {
        for k in 0..=n {
            let e = if k == n {
                // The frame's steps done: a world stepped elsewhere is brought up to date (its
                // beads too, unless they are painted where they are).
                let refreshed = if self.painting {
                    self.driver.tally()
                } else {
                    self.driver.refresh()
                };
                match refreshed {
                    Ok(()) => break,
                    Err(e) => e,
                }
            } else {
                match self.driver.step(&mut []) {
                    Ok(Stepped::Failed(e)) => e,
                    Ok(_) => continue,
                    Err(e) => {
                        self.status.error = Some(format!("{e:#}"));
                        return false;
                    }
                }
            };
            self.status.paused = true;
            match (&e, self.undo.take()) {
                (StepError::InWall { .. }, Some(u)) => {
                    if let Err(r) = self.driver.world.restore(u.state) {
                        self.status.error =
                            Some(format!("{e}; the state before could not be restored: {r}"));
                        return false;
                    }
                    for c in &u.settings {
                        self.set(c);
                    }
                    self.status.error = Some(format!(
                        "{} refused, settings and state restored: {e}",
                        describe(&u.change)
                    ));
                }
                _ => {
                    self.status.error = Some(match self.driver.back_to_sample() {
                        Ok(t) => format!("{e} — back at t = {t:.6} s, the last state sampled"),
                        Err(r) => format!("{e}; the last state sampled could not be restored: {r}"),
                    })
                }
            }
            return false;
        }
        true
    }

    /// Another scene's simulation, next in the generation count and coloured the same.
    fn next(&self, name: &str, set: &[String]) -> anyhow::Result<Sim> {
        let mut next = Sim::load(name, set, None)?;
        next.status.generation = self.status.generation + 1;
        next.colour_by = self.colour_by;
        Ok(next)
    }

    fn run(mut self, rx: Receiver<Cmd>, shared: Arc<Mutex<Shared>>, set: Vec<String>) {
        // Settle first (rotating parts still), publishing as it goes so the window shows it.
        let mut pending = Vec::new();
        if self.settle > 0.0 {
            let settling = crate::run::Settling::start(&mut self.driver.world, self.settle);
            let steps = settling.steps;
            let mut done = 0;
            while done < steps {
                // Commands wait for the settled state (all but Quit and Load).
                match self.while_busy(&rx, &set, &mut pending) {
                    Busy::Go => {}
                    Busy::Quit => return,
                    Busy::Load(next) => return next.run(rx, shared, set),
                }
                // As many steps as fit in a frame of wall time (at least one), so that the
                // window shows the bed falling into place however slow the steps are.
                let frame = Instant::now();
                let mut ok = true;
                while ok && done < steps {
                    ok = self.advance(1);
                    done += 1;
                    if frame.elapsed() >= SETTLING_FRAME {
                        break;
                    }
                }
                self.publish(&shared);
                if !ok {
                    break;
                }
            }
            settling.finish(&mut self.driver.world);
        }
        self.status.settling = false;
        self.status.history.clear();
        self.start = Some(self.driver.world.dynamic_state());
        // On the GPU the beads are stepped on the window's device, once it has one, and
        // painted there for each frame.
        let mut device = None;
        if self.engine.is_some() {
            let asked = Instant::now();
            while device.is_none() && asked.elapsed() < WINDOW_WAIT {
                match self.while_busy(&rx, &set, &mut pending) {
                    Busy::Go => {}
                    Busy::Quit => return,
                    Busy::Load(next) => return next.run(rx, shared, set),
                }
                device = shared.lock().expect("simulation state").device.clone();
                if device.is_none() {
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        }
        // The CPU driver (lavapipe) runs a device's submissions one after another: there the
        // steps and the drawing keep a device each and run side by side on the cores (ls1-small
        // under Xvfb on 2 cores: 131 and 141 steps/s so, 69 and 93 on the one device).
        let device = device.filter(|d| d.info.device_type != wgpu::DeviceType::Cpu);
        self.attach_engine(device);
        self.sample_afresh();
        for c in pending.iter().filter(|c| **c != Cmd::Step) {
            self.apply(c);
        }
        self.publish(&shared);
        let mut window = (
            Instant::now(),
            self.driver.world.steps,
            [0.0f64; Stage::COUNT],
        );
        let wall0 = Instant::now();
        let sim0 = self.driver.world.time;
        loop {
            let mut step_once = false;
            loop {
                let c = if self.status.paused && !step_once {
                    match rx.recv_timeout(Duration::from_millis(30)) {
                        Ok(c) => c,
                        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => break,
                        Err(_) => return,
                    }
                } else {
                    match rx.try_recv() {
                        Ok(c) => c,
                        Err(std::sync::mpsc::TryRecvError::Empty) => break,
                        Err(_) => return,
                    }
                };
                match &c {
                    Cmd::Quit => return,
                    Cmd::Step => step_once = true,
                    Cmd::Load(name) => match self.next(name, &set) {
                        Ok(next) => return next.run(rx, shared, set),
                        Err(e) => self.status.error = Some(format!("cannot load {name}: {e:#}")),
                    },
                    _ => {}
                }
                self.apply(&c);
                self.publish(&shared);
            }
            if self.status.paused && !step_once {
                continue;
            }
            if let Some(r) = self.real_time {
                // Hold back when the simulation runs ahead of the wall clock × factor.
                let ahead = (self.driver.world.time - sim0) - r * wall0.elapsed().as_secs_f64();
                if ahead > 0.0 {
                    std::thread::sleep(Duration::from_secs_f64((ahead / r).min(0.05)));
                    continue;
                }
            }
            let n = if step_once {
                1
            } else {
                self.status.steps_per_frame
            };
            self.advance(n);
            let el = window.0.elapsed().as_secs_f64();
            if el > 0.5 {
                let steps = (self.driver.world.steps - window.1) as f64;
                self.status.steps_per_s = steps / el;
                self.status.particle_steps_per_s =
                    steps * self.driver.world.beads.len() as f64 / el;
                self.status.sim_rate = steps * self.driver.world.dt / el;
                let now: [f64; Stage::COUNT] =
                    std::array::from_fn(|k| self.driver.world.timers.seconds(Stage::ALL[k]));
                let d: Vec<f64> = (0..Stage::COUNT).map(|k| now[k] - window.2[k]).collect();
                let total = d.iter().sum::<f64>().max(1e-12);
                // The stages are the CPU's; a device steps them all in one.
                self.status.stages = if self.driver.has_engine() {
                    Vec::new()
                } else {
                    Stage::ALL
                        .iter()
                        .zip(&d)
                        .map(|(s, x)| (s.name(), x / total))
                        .collect()
                };
                // A sample: the guards look and the state is kept to go back to (a world
                // stepped elsewhere first takes its beads and a list built afresh, which the
                // contacts' statistics below read; its springs stay on the device, and come
                // back before a live change).
                if self.driver.has_engine() {
                    match self.driver.refresh() {
                        Ok(()) => self.driver.world.relist(),
                        Err(e) => self.status.error = Some(format!("{e:#}")),
                    }
                }
                if let Err(e) = self.driver.sample(&mut []) {
                    self.status.error = Some(format!("{e:#}"));
                }
                let guards = self.driver.guards();
                self.status.escaped = guards.escaped_beads_max;
                self.status.max_overlap = guards.max_overlap;
                let c = crate::analysis::sample_contacts(
                    &self.driver.world,
                    self.status.regions.as_ref(),
                );
                let energy: [f64; 4] =
                    std::array::from_fn(|m| c.regions.iter().map(|r| r.energy[m]).sum());
                let total: f64 = energy.iter().sum();
                if total > 0.0 {
                    self.status.mode_shares = energy.map(|e| e / total);
                }
                let contacts: u64 = c.regions.iter().map(|r| r.contacts).sum();
                self.status.region_percent =
                    (self.status.regions.is_some() && contacts > 0).then(|| {
                        std::array::from_fn(|k| {
                            100.0 * c.regions[k].contacts as f64 / contacts as f64
                        })
                    });
                self.sample_field();
                window = (Instant::now(), self.driver.world.steps, now);
            }
            self.publish(&shared);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rpm and viscosity controls reach the running simulation: the drive, the
    /// lubrication and a time step that stays within the new stability bound.
    #[test]
    fn speed_and_viscosity_commands_change_the_world() {
        let mut sim = Sim::load("ls1-small", &[], None).unwrap();
        sim.apply(&Cmd::SetRpm(3000.0));
        assert!((sim.driver.world.drive.omega_at(1.0) - 3000.0 * RAD_PER_S_PER_RPM).abs() < 1e-9);
        assert!(sim.driver.world.effects.lubrication.is_none());
        sim.apply(&Cmd::Lubrication(true));
        sim.apply(&Cmd::SetViscosity(50.0));
        let l = sim.driver.world.effects.lubrication.expect("lubricated");
        assert_eq!(l.viscosity, 50.0);
        let bounds = crate::dem::stability_bounds(
            &sim.driver.world.beads,
            true,
            &sim.driver.world.effects,
            &sim.driver.world.numerics,
        );
        let b = crate::dem::tightest(&bounds).unwrap();
        assert!(sim.driver.world.dt <= b.dt() * (1.0 + 1e-12));
        // 50 Pa s: the films go implicit, the contact keeps setting dt, and the walls stay as
        // the scene has them (never wetted behind the user's back).
        assert!(sim.driver.world.lubrication_implicit());
        assert!(
            sim.status.dt_reason.starts_with("contact"),
            "{}",
            sim.status.dt_reason
        );
        assert!(!l.walls && sim.status.note.is_none());
        assert!(sim.driver.world.interaction_range_factor() > 0.0);
        sim.apply(&Cmd::SetViscosity(0.0));
        assert!(sim.driver.world.effects.lubrication.is_none());
        sim.apply(&Cmd::Gravity(false));
        assert!(sim.driver.world.effects.gravity.is_none());
        for _ in 0..3 {
            sim.driver.world.step().unwrap();
        }
    }

    /// A live change after which a bead enters a wall is refused: the state and the settings
    /// from just before it come back, and the message names the change and the fix.
    #[test]
    fn a_change_the_walls_cannot_hold_is_refused_and_taken_back() {
        let mut sim = Sim::load("ls1-small", &["beads.settle=0".into()], None).unwrap();
        for _ in 0..3 {
            sim.driver.world.step().unwrap();
        }
        let (before, time) = (sim.driver.world.beads.x.clone(), sim.driver.world.time);
        sim.apply(&Cmd::SetRpm(3000.0));
        sim.apply(&Cmd::SetViscosity(1.0));
        // A bead driven into the shaft (on the axis, inside its material).
        sim.driver.world.beads.x[0] = DVec3::new(before[0].x, 0.0, 0.0);
        assert!(!sim.advance(1));
        let message = sim.status.error.clone().unwrap();
        assert!(
            message.contains("the viscosity of 1 Pa s refused"),
            "{message}"
        );
        assert!(message.contains("walls.material.kn"), "{message}");
        assert_eq!(sim.driver.world.beads.x, before);
        assert_eq!(sim.driver.world.time, time);
        // The speed set before the refused change stays; the viscosity goes back to dry.
        assert_eq!(sim.status.rpm, 3000.0);
        assert!(sim.driver.world.effects.lubrication.is_none());
        assert!(sim.status.paused);
        sim.driver.world.step().unwrap();
    }

    /// Any other failure (here a non-finite velocity) pauses the viewer with the world back at
    /// its last sample, finite, and says so.
    #[test]
    fn a_failed_step_pauses_at_the_last_sample() {
        let mut sim = Sim::load("ls1-small", &["beads.settle=0".into()], None).unwrap();
        for _ in 0..3 {
            sim.driver.world.step().unwrap();
        }
        sim.driver.sample(&mut []).unwrap();
        let (x, time) = (sim.driver.world.beads.x.clone(), sim.driver.world.time);
        assert!(sim.advance(2));
        sim.driver.world.beads.v[7].y = f64::INFINITY;
        assert!(!sim.advance(5));
        let message = sim.status.error.clone().unwrap();
        assert!(message.contains("non-finite"), "{message}");
        assert!(message.contains("back at t ="), "{message}");
        assert!(sim.status.paused);
        assert_eq!(sim.driver.world.time, time);
        assert_eq!(sim.driver.world.beads.x, x);
        assert!(sim.advance(1));
    }

    /// The speed and accuracy knobs beside their cost reach the world: the skin re-lists the
    /// pairs, the film cut-off changes the lubrication and the listed range (and is held
    /// below half the radii sum).
    #[test]
    fn the_skin_and_cut_off_knobs_change_the_world() {
        let mut sim = Sim::load("ls1-small", &["beads.settle=0".into()], None).unwrap();
        let pairs = sim.driver.world.neighbour_pairs();
        sim.apply(&Cmd::Skin(0.5));
        assert_eq!(sim.driver.world.numerics.skin, 0.5);
        assert!((sim.driver.world.skin() - 0.5 * 1.8e-3).abs() < 1e-12);
        assert!(sim.driver.world.neighbour_pairs() > pairs);
        sim.apply(&Cmd::SetViscosity(0.1));
        sim.apply(&Cmd::OuterCutoff(0.1));
        assert_eq!(
            sim.driver.world.effects.lubrication.unwrap().outer_cutoff,
            0.1
        );
        assert_eq!(sim.driver.world.interaction_range_factor(), 0.1);
        sim.apply(&Cmd::OuterCutoff(3.0));
        assert_eq!(sim.status.outer_cutoff, 0.45);
        for _ in 0..3 {
            sim.driver.world.step().unwrap();
        }
    }

    /// Asking for the field grids the beads on that plane at once: an image on x = 30 mm,
    /// beads in it, speeds of moving beads; switching to spin colouring regrids the spin, and
    /// None takes it away.
    #[test]
    fn the_field_command_grids_the_beads_on_the_plane() {
        let mut sim = Sim::load("ls1-small", &["beads.settle=0".into()], None).unwrap();
        for _ in 0..200 {
            sim.driver.world.step().unwrap();
        }
        sim.apply(&Cmd::Field(Some((0, 0.03, 0.0))));
        let f = sim.status.field.clone().expect("a field");
        assert!(!f.spin && f.snapshots == 1);
        assert!(f.image.corners.iter().all(|c| (c.x - 0.03).abs() < 1e-7));
        let [w, h] = f.image.size;
        assert_eq!(f.image.values.len(), (w * h) as usize);
        let filled = f.image.values.iter().filter(|v| **v >= 0.0).count();
        assert!(
            filled > f.image.values.len() / 4,
            "{filled} of {} nodes",
            w * h
        );
        assert!(f.hi > 0.0 && f.hi < 20.0, "{}", f.hi);
        sim.apply(&Cmd::ColourBy(ColourBy::Spin));
        assert!(sim.status.field.as_ref().unwrap().spin);
        sim.apply(&Cmd::Field(None));
        assert!(sim.status.field.is_none());
    }

    /// With `numerics.backend = "gpu"` the viewer's frames show the beads the device stepped,
    /// and a live change reaches the device: the oblique wall impact in frames of 10 steps on
    /// both engines, gravity switched off mid-contact, stays on the CPU's bead within f32's
    /// reach (1e-6 m, 1e-4 m/s; a frame left at the last sample is 4e-4 m off, gravity left on
    /// the device 2e-3 m/s after the five frames since); then the implicit integrator chosen
    /// goes onto the device too. Skipped without a graphics adapter.
    #[test]
    fn the_viewer_steps_on_the_gpu_as_on_the_cpu() {
        if crate::render::adapter_name().is_none() {
            eprintln!("skipped the_viewer_steps_on_the_gpu_as_on_the_cpu: no graphics adapter");
            return;
        }
        let mut gpu = Sim::load("wall-impact", &["numerics.backend=\"gpu\"".into()], None).unwrap();
        let mut cpu = Sim::load("wall-impact", &[], None).unwrap();
        gpu.attach_engine(None);
        assert!(
            gpu.status.backend.starts_with("gpu: "),
            "{}",
            gpu.status.backend
        );
        let close = |gpu: &Sim, cpu: &Sim| {
            let (g, c) = (&gpu.driver.world, &cpu.driver.world);
            assert_eq!(g.steps, c.steps);
            assert!(
                g.beads.x[0].distance(c.beads.x[0]) < 1e-6,
                "{} {}",
                g.beads.x[0],
                c.beads.x[0]
            );
            assert!(
                g.beads.v[0].distance(c.beads.v[0]) < 1e-4,
                "{} {}",
                g.beads.v[0],
                c.beads.v[0]
            );
        };
        for _ in 0..3 {
            assert!(gpu.advance(10) && cpu.advance(10));
        }
        close(&gpu, &cpu);
        assert!(cpu.driver.world.last.wall_contacts > 0, "mid-contact");
        for s in [&mut gpu, &mut cpu] {
            s.apply(&Cmd::Gravity(false));
        }
        for _ in 0..5 {
            assert!(gpu.advance(10) && cpu.advance(10));
        }
        close(&gpu, &cpu);
        assert!(gpu.status.error.is_none(), "{:?}", gpu.status.error);
        // Implicit films go onto the device as well.
        for s in [&mut gpu, &mut cpu] {
            s.apply(&Cmd::Integrator(
                crate::dem::LubricationIntegrator::Implicit,
            ));
        }
        assert!(gpu.advance(10) && cpu.advance(10));
        close(&gpu, &cpu);
        assert!(gpu.status.error.is_none(), "{:?}", gpu.status.error);
    }

    /// On the window's device the GPU engine paints the beads for each frame where it steps
    /// them, and the world takes only the ledger and the tallies, their sums added up on the
    /// device: ls1-small stirred for five frames on the device that draws, and on one that
    /// reads the beads back, ends with the same contacts, and the same work, dissipation and
    /// torque within 1e-5 (blocks of 256 beads summed pairwise in f32 err by about 32 × 2^-24 =
    /// 2e-6 of their magnitudes; measured 1e-9 to 6e-9; a block left out is 1/16 off); the
    /// painted instances are the read-back beads' within f32 (centres 1e-7 m, speeds 1e-5
    /// relative, regions exact), their histogram gives the host's 98th percentile within a
    /// bin, and the frame drawn from the device's buffer is the frame drawn from the host's
    /// copy (all but 0.5% of the pixels within 2 levels: one pixel of 19,200 differs; the frame
    /// without beads differs in 36%, and at least 25% must). Skipped
    /// without a graphics adapter.
    #[test]
    fn the_window_draws_the_beads_where_the_device_steps_them() {
        if crate::render::adapter_name().is_none() {
            eprintln!(
                "skipped the_window_draws_the_beads_where_the_device_steps_them: no graphics adapter"
            );
            return;
        }
        let set = ["numerics.backend=\"gpu\"".into(), "beads.settle=0".into()];
        let device = crate::gpu::open().unwrap();
        let mut painting = Sim::load("ls1-small", &set, None).unwrap();
        let mut reading = Sim::load("ls1-small", &set, None).unwrap();
        // Stirred first on the CPU (the same steps: the same worlds), so that the stirrer works.
        for sim in [&mut painting, &mut reading] {
            for _ in 0..1000 {
                sim.driver.world.step().unwrap();
            }
        }
        let before = painting.driver.world.energy;
        painting.attach_engine(Some(device.clone()));
        reading.attach_engine(None);
        assert!(painting.painting && !reading.painting);
        for _ in 0..5 {
            assert!(painting.advance(20) && reading.advance(20));
            assert!(painting.paint());
            assert!(!reading.paint());
        }
        let (p, r) = (&painting.driver.world, &reading.driver.world);
        assert_eq!(p.steps, r.steps);
        assert_eq!(p.last.contacts, r.last.contacts);
        // What the device added to each, and the last frame's torque.
        let near = |what: &str, a: f64, b: f64| {
            assert!(
                b != 0.0 && (a - b).abs() <= 1e-5 * b.abs(),
                "{what}: {a:e} {b:e}"
            );
        };
        let (e, f, b) = (&p.energy, &r.energy, &before);
        near(
            "work",
            e.work_walls - b.work_walls,
            f.work_walls - b.work_walls,
        );
        near(
            "damping",
            e.dissipated_contact - b.dissipated_contact,
            f.dissipated_contact - b.dissipated_contact,
        );
        near(
            "friction",
            e.dissipated_friction - b.dissipated_friction,
            f.dissipated_friction - b.dissipated_friction,
        );
        near("torque", p.last.stirrer_torque, r.last.stirrer_torque);
        // The instances painted, read back, against the beads the other engine read back.
        let read = |d: &crate::render::DeviceBeads| -> Vec<crate::render::Instance> {
            let size = d.buffer.size();
            let back = device.device.create_buffer(&wgpu::BufferDescriptor {
                label: None,
                size,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            });
            let mut enc = device.device.create_command_encoder(&Default::default());
            enc.copy_buffer_to_buffer(&d.buffer, 0, &back, 0, size);
            device.queue.submit([enc.finish()]);
            back.slice(..).map_async(wgpu::MapMode::Read, |_| {});
            device
                .device
                .poll(wgpu::PollType::wait_indefinitely())
                .unwrap();
            let v = bytemuck::cast_slice(&back.slice(..).get_mapped_range().unwrap()).to_vec();
            v
        };
        let regions = reading.status.regions;
        let mut host = Snapshot::default();
        for by in [ColourBy::Speed, ColourBy::Region] {
            painting.colour_by = by;
            assert!(painting.paint());
            host.fill(&reading.driver.world, by, regions.as_ref());
            let painted = read(painting.back.on_device.as_ref().expect("painted"));
            assert_eq!(painted.len(), host.beads.len());
            for (a, b) in painted.iter().zip(&host.beads) {
                let (ca, cb) = (a.centre_radius, b.centre_radius);
                let d = (0..3).map(|k| (ca[k] - cb[k]).abs()).fold(0.0, f32::max);
                assert!(d < 1e-7, "{ca:?} {cb:?}");
                assert_eq!(ca[3], cb[3]);
                match by {
                    ColourBy::Region => assert_eq!(a.value, b.value),
                    _ => assert!(
                        (a.value - b.value).abs() <= 1e-5 * b.value.max(1e-3),
                        "{} {}",
                        a.value,
                        b.value
                    ),
                }
            }
            let s = &painting.back;
            assert_eq!(s.levels.iter().sum::<u32>() as usize, s.count());
            let bin = host.max_value / 255.0;
            assert!(
                (s.percentile(0.98) - host.percentile(0.98)).abs() <= 1.01 * bin,
                "{} {}",
                s.percentile(0.98),
                host.percentile(0.98)
            );
        }
        // The frame drawn from the device's buffer and from the host's copy.
        let domain = painting.status.domain;
        let mut off = crate::render::Offscreen::on(
            device.device.clone(),
            device.queue.clone(),
            &device.info,
            160,
            120,
            &painting.status.walls,
            domain,
        )
        .unwrap();
        let frame = crate::render::FrameParams {
            camera: crate::render::Camera::framing(
                domain.0.as_vec3(),
                domain.1.as_vec3(),
                crate::render::View::AlongY,
            ),
            width: 160,
            height: 120,
            cut: Default::default(),
            range: (0.0, 8.0),
            stirrer_angle: painting.driver.world.rotation.angle as f32,
            background: [0.0; 3],
            show_walls: false,
            viewport: None,
        };
        let from_device = off
            .render_beads(&frame, painting.back.drawn())
            .unwrap()
            .to_vec();
        let from_host = off.render(&frame, &host.beads).unwrap().to_vec();
        let empty = off.render(&frame, &[]).unwrap().to_vec();
        let differ = |a: &[u8], b: &[u8]| {
            a.chunks(4)
                .zip(b.chunks(4))
                .filter(|(p, q)| p.iter().zip(*q).any(|(x, y)| x.abs_diff(*y) > 2))
                .count()
        };
        let pixels = 160 * 120;
        assert!(differ(&from_device, &from_host) * 200 <= pixels);
        assert!(differ(&from_device, &empty) * 4 >= pixels);
    }

    /// A drive ramped from rest (as `ls1`'s) shows the speed it reaches, not the rest it
    /// starts from: the panel's slider is the speed the stirrer is set to.
    #[test]
    fn a_ramped_stirrer_shows_the_speed_it_reaches() {
        let set = ["stirrer.ramp=0.01".into(), "beads.settle=0".into()];
        let sim = Sim::load("ls1-small", &set, None).unwrap();
        assert_eq!(sim.driver.world.drive.omega_at(0.0), 0.0);
        assert!((sim.status.rpm - 2500.0).abs() < 1e-9, "{}", sim.status.rpm);
    }

    /// The thread takes commands while it runs and hands back fresh snapshots.
    #[test]
    fn the_thread_answers_while_running() {
        let h = SimHandle::start("two-beads", &[], None).unwrap();
        h.send(Cmd::SetRpm(1234.0));
        let mut snap = Snapshot::default();
        let t = Instant::now();
        while !(h.take_snapshot(&mut snap) && h.status().rpm == 1234.0) {
            assert!(t.elapsed().as_secs() < 20, "no snapshot");
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(snap.beads.len(), 2);
    }
}
