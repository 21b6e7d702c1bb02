//! The world and its step: named stages in a fixed order over plainly borrowed state.
//!
//! Velocity Verlet with rotation: half kick, drift, forces at the new positions, half kick.
//! Springs advance with the mid-step velocities (the step's exact displacement); dashpots and
//! lubrication see the end-of-step velocities predicted from the last force. With implicit
//! films the first half kick and the drift come from the films' solve instead (`films`), and
//! the second half kick adds what the films' impulse leaves over. The pair and per-bead
//! stages run the laws of the world's [`Pipeline`], monomorphised over the declared effects
//! ([`super::pipeline`]), so an effect the scene lacks costs no branch in the pair loop. The
//! kernels are in [`super::kernels`], the ledger in [`super::ledger`], checkpoints in
//! [`restore`].

mod restore;

pub use restore::{DynamicState, PairSprings, RestoreError};

use super::drive::Drive;
use super::films::{FilmMotion, FilmStats, Films};
use super::kernels::{BeadChunk, BeadCtx, PairCtx};
use super::ledger::{EnergyLedger, Guards, Tally};
use super::lubrication::{LubricationModel, PairFactors};
use super::neighbour::{split_mut, NeighbourList, CHUNK};
use super::params::{Numerics, SKIN_CAP};
use super::pipeline::Effects;
use super::pipeline::{BeadStage, FilmKind, PairFilm, PairStage, Pipeline, Solid, WallFilm};
use super::stability::{
    lubrication_is_implicit, no_tunnelling_bound, rotating_reach, stability_bounds, tightest,
};
use super::state::{self, Beads};
use super::timing::{Stage, StageTimers};
use super::walls::{Rotation, Wall};
use glam::DVec3;
use rayon::prelude::*;
use std::time::Instant;

/// A step that could not be completed.
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error(
        "bead {bead} has a non-finite {what} at step {step} (t = {time:.6e} s); the run is \
         stopped. Likely causes: a time step above the stability bound, or overlapping beads."
    )]
    NonFinite {
        bead: usize,
        what: &'static str,
        step: u64,
        time: f64,
    },
    #[error(
        "bead {bead}'s centre is inside wall {wall} ({what}), {depth:.3} of its radius past \
         the surface, at step {step} (t = {time:.6e} s): the walls' contacts \
         (k_n = {kn:.3e} N/m) cannot hold the beads against the forces driving them, and the \
         run is stopped. Stiffen the walls \
         ([walls.material] kn, e.g. --set walls.material.kn={stiffer:.1e}), let the liquid wet \
         them (effects.lubrication.walls = true), or lower the speed or the viscosity."
    )]
    InWall {
        bead: usize,
        wall: usize,
        what: String,
        depth: f64,
        kn: f64,
        stiffer: f64,
        step: u64,
        time: f64,
    },
    /// A step of another engine that steps the beads (the GPU's) failed.
    #[error("{message} (by step {step}, t = {time:.6e} s)")]
    Engine {
        message: String,
        step: u64,
        time: f64,
    },
}

/// A simulated system: beads, walls, the declared effects and the integrator state.
pub struct World {
    pub beads: Beads,
    pub walls: Vec<Wall>,
    pub effects: Effects,
    pub numerics: Numerics,
    pub dt: f64,
    pub time: f64,
    pub steps: u64,
    /// Speed of the rotating walls over time.
    pub drive: Drive,
    /// Angle and speed of the rotating walls now.
    pub rotation: Rotation,
    pub energy: EnergyLedger,
    /// Tallies of the last force evaluation.
    pub last: Tally,
    pub guards: Guards,
    pub timers: StageTimers,
    neighbours: NeighbourList,
    uniform_lub: Option<PairFactors>,
    /// Every bead's radius and mass, where all beads are alike (the pair walk then reads
    /// neither per pair).
    alike: Option<(f64, f64)>,
    /// The laws the step runs, resolved from the effects (see [`World::resolve`]).
    pipeline: Pipeline,
    pair_force: Vec<DVec3>,
    pair_torque: Vec<DVec3>,
    /// The bead–wall tangential springs, with friction: one per wall of each bead's mask, by
    /// bead and then by wall; `wall_start[i]..wall_start[i + 1]` are bead i's. Only the beads
    /// near a wall hold any, so the walls' pass reads them in one short stream and a
    /// renumbering does not move them (see [`World::lay_wall_springs`]).
    wall_hist: Vec<DVec3>,
    wall_start: Vec<u32>,
    /// Velocities and angular velocities predicted at the end of the step,
    /// v(t+Δt) ≈ v(t+Δt/2) + Δt/2 · F(t)/m, seen by the dashpots and the lubrication.
    v_end: Vec<DVec3>,
    w_end: Vec<DVec3>,
    /// Per bead, the walls (as bits) it may touch before the next rebuild.
    wall_mask: Vec<u64>,
    /// Split the films' dissipation into squeeze, shear and rolling in the ledger (only when
    /// an analysis asks: see [`World::track_mechanisms`]).
    mechanisms: bool,
    /// The implicit films of the step and their solver.
    films: Films,
    /// With implicit films: what the second half kick adds to each bead's drift velocity
    /// besides the forces' half kick (see [`FilmMotion`]).
    kick_v: Vec<DVec3>,
    kick_w: Vec<DVec3>,
    /// With implicit films: the drift velocities of the step.
    v_mid: Vec<DVec3>,
    w_mid: Vec<DVec3>,
    /// Renumber the beads into the cells' order at each list build ([`Numerics::spatial_order`];
    /// left to the engine, from the build at which their numbering is found scrambled on).
    reorder: bool,
    /// The slot of each bead id.
    slot: Vec<u32>,
    scratch: state::Scratch,
}

/// Worlds of this many beads or more keep them in spatial order once their numbering has lost
/// it, unless told otherwise ([`Numerics::spatial_order`]); below it their arrays fit in cache
/// anyway.
pub const REORDER_MIN_BEADS: usize = 4096;

/// The numbering has lost its spatial order when a bead's listed partners lie, on average,
/// more than this many times further from it in the arrays than they would in the cells'
/// order. A fill's lattice is as good as the cells' order (1,692 against 1,712 slots on a
/// 100,000-bead drum); six revolutions of the stirred `ls1` mill leave 10,387 against 1,870
/// (read once, docs/performance.md).
pub const SCRAMBLED_RATIO: f64 = 2.0;

/// The list is rebuilt often when its fastest bead would cross half the skin in fewer steps
/// than this; then the beads are kept in spatial order whatever their numbering, because a
/// build over beads in cell order costs less than half of one over any other order (24 against
/// 58 ms for the 128,000-bead `ls1` on 2 threads), and that saving, spread over the steps between
/// builds, outweighs the most that order was seen to cost the pair stage (12% on the drum, about
/// 1 ms a step for 100,000 beads) below about 20 steps (docs/performance.md).
pub const FREQUENT_BUILDS: f64 = 16.0;

impl World {
    /// Builds a world and evaluates the forces at t = 0.
    pub fn new(
        beads: Beads,
        walls: Vec<Wall>,
        effects: Effects,
        numerics: Numerics,
        dt: f64,
    ) -> Self {
        let range = effects.lubrication.map_or(0.0, |l| l.outer_cutoff);
        let skin = numerics.skin * 2.0 * beads.max_radius();
        let uniform_lub = (!beads.is_empty() && beads.monodisperse())
            .then(|| PairFactors::new(beads.radius[0], beads.radius[0]));
        let alike = (uniform_lub.is_some() && beads.mass.iter().all(|&m| m == beads.mass[0]))
            .then(|| (beads.radius[0], beads.mass[0]));
        let mut w = Self {
            beads,
            walls,
            effects,
            numerics,
            dt,
            time: 0.0,
            steps: 0,
            drive: Drive::default(),
            rotation: Rotation::default(),
            energy: EnergyLedger::default(),
            last: Tally::default(),
            guards: Guards::default(),
            timers: StageTimers::default(),
            neighbours: NeighbourList::new(range, skin),
            uniform_lub,
            alike,
            pipeline: Pipeline::new(&Effects::default(), false, None, false, false),
            pair_force: Vec::new(),
            pair_torque: Vec::new(),
            wall_hist: Vec::new(),
            wall_start: Vec::new(),
            v_end: Vec::new(),
            w_end: Vec::new(),
            wall_mask: Vec::new(),
            mechanisms: false,
            films: Films::default(),
            kick_v: Vec::new(),
            kick_w: Vec::new(),
            v_mid: Vec::new(),
            w_mid: Vec::new(),
            reorder: false,
            slot: Vec::new(),
            scratch: state::Scratch::default(),
        };
        w.reorder = numerics.spatial_order == Some(true);
        w.slot = w.beads.id.clone();
        w.resolve();
        w.v_end = w.beads.v.clone();
        w.w_end = w.beads.w.clone();
        w.wall_mask = vec![0; w.beads.len()];
        w.compute_forces::<false>(Instant::now(), true);
        w
    }

    /// Whether the beads are kept in spatial order now ([`Numerics::spatial_order`]): at each
    /// build of the neighbour list they are renumbered into the order of its cells. Slots
    /// change, ids do not ([`Beads::id`], [`World::slot_of`]).
    pub fn reorders(&self) -> bool {
        self.reorder
    }

    /// With `spatial_order` left to the engine: starts renumbering when the list is rebuilt
    /// often (see [`FREQUENT_BUILDS`]) or when the numbering has lost its spatial order (see
    /// [`SCRAMBLED_RATIO`]), judged on the pairs of the list about to be replaced, numbered as
    /// they are and as the cells' order would number them.
    fn decide_reorder(&mut self) {
        if self.reorder
            || self.numerics.spatial_order.is_some()
            || self.beads.len() < REORDER_MIN_BEADS
            || self.neighbours.pairs() == 0
        {
            return;
        }
        // Judged from the state alone (the fastest bead now), so that a run resumed from a
        // checkpoint decides as the uninterrupted one does.
        if self.max_speed() > self.frequent_build_speed() {
            self.reorder = true;
            return;
        }
        let order = self
            .neighbours
            .cell_order(&self.beads.x, &self.beads.radius);
        let mut new_slot = vec![0u32; order.len()];
        for (k, &o) in order.iter().enumerate() {
            new_slot[o as usize] = k as u32;
        }
        let now = self.neighbours.mean_index_gap(None);
        let cells = self.neighbours.mean_index_gap(Some(&new_slot));
        self.reorder = now > SCRAMBLED_RATIO * cells;
    }

    /// The bead speed at which the list counts as rebuilt often: half the skin such a bead
    /// has crossed in [`FREQUENT_BUILDS`] steps, m/s.
    pub fn frequent_build_speed(&self) -> f64 {
        let (skin, dt, f) = (self.neighbours.skin, self.dt, FREQUENT_BUILDS);
        let n = self.numerics.skin_steps;
        if n <= 0.0 {
            return 0.5 * skin / (f * dt);
        }
        // Half the skin is skin/2 + n·dt·v up to the cap: the speed where the smaller of the
        // two meets f·dt·v.
        let grown = if n < f {
            0.5 * skin / ((f - n) * dt)
        } else {
            f64::INFINITY
        };
        grown.min(0.5 * self.skin_cap() / (f * dt))
    }

    /// The largest skin a bead's speed gives it, m.
    pub fn skin_cap(&self) -> f64 {
        self.neighbours
            .skin
            .max(SKIN_CAP * 2.0 * self.beads.max_radius())
    }

    /// Each bead's skin for a list build, in slot order (empty: the one skin for all; see
    /// [`Numerics::skin_steps`]).
    fn speed_skins(&self) -> Vec<f64> {
        let n = self.numerics.skin_steps;
        if n <= 0.0 {
            return Vec::new();
        }
        let (skin, cap, per_speed) = (self.neighbours.skin, self.skin_cap(), 2.0 * n * self.dt);
        self.beads
            .v
            .par_iter()
            .map(|v| (skin + per_speed * v.length()).min(cap))
            .collect()
    }

    /// The slot in the arrays of [`World::beads`] of the bead with this id.
    pub fn slot_of(&self, id: usize) -> usize {
        self.slot[id] as usize
    }

    /// The slots of the beads in id order (for outputs that list beads by id).
    pub fn slots_by_id(&self) -> impl Iterator<Item = usize> + '_ {
        self.slot.iter().map(|&k| k as usize)
    }

    /// Moves the bead of slot `order[k]` to slot k in every per-bead array that is read again
    /// after a list build (the forces and torques too when `forces`).
    fn permute(&mut self, order: &[u32], forces: bool) {
        let scratch = &mut self.scratch;
        self.beads.permute(order, forces, scratch);
        for v in [
            &mut self.v_end,
            &mut self.w_end,
            &mut self.kick_v,
            &mut self.kick_w,
        ] {
            state::permute(v, order, &mut scratch.vecs);
        }
        // The walls' springs follow their beads (a build lays them out afresh anyway, and takes
        // them out before it renumbers).
        if !self.wall_mask.is_empty() {
            let (mask, start, hist) = (
                std::mem::take(&mut self.wall_mask),
                std::mem::take(&mut self.wall_start),
                std::mem::take(&mut self.wall_hist),
            );
            self.wall_mask = order.iter().map(|&o| mask[o as usize]).collect();
            let old = WallSprings {
                mask: &mask,
                start: &start,
                hist: &hist,
            };
            self.lay_wall_springs(
                |k| old.held(order[k] as usize),
                |k, w| old.get(order[k] as usize, w),
            );
        }
        let scratch = &mut self.scratch;
        let new_slot = &mut scratch.ids;
        new_slot.resize(order.len(), 0);
        for (k, &o) in order.iter().enumerate() {
            new_slot[o as usize] = k as u32;
        }
        self.films.renumber(new_slot);
        for (k, &id) in self.beads.id.iter().enumerate() {
            self.slot[id as usize] = k as u32;
        }
    }

    /// Range beyond contact that the neighbour list covers, as a fraction of a_i + a_j.
    pub fn interaction_range_factor(&self) -> f64 {
        self.neighbours.range_factor
    }

    /// Absolute Verlet skin, m (each bead's least, with [`Numerics::skin_steps`]).
    pub fn skin(&self) -> f64 {
        self.neighbours.skin
    }

    /// The one skin for an engine that lists every bead with the same: the scene's skin or,
    /// where each bead's grows with its speed, half the widest one a bead may get (one skin
    /// for all pays for its width on every bead; the fastest beads then rebuild the list
    /// sooner), m.
    pub fn uniform_skin(&self) -> f64 {
        if self.numerics.skin_steps > 0.0 {
            0.5 * self.skin_cap()
        } else {
            self.neighbours.skin
        }
    }

    pub fn neighbour_pairs(&self) -> usize {
        self.neighbours.pairs()
    }

    pub fn neighbour_builds(&self) -> u64 {
        self.neighbours.builds
    }

    /// The deepest overlap now, as a fraction of the bead diameter: bead–bead (of the pair's
    /// smaller bead) and bead–wall.
    pub fn max_overlap(&self) -> f64 {
        let (x, a) = (&self.beads.x, &self.beads.radius);
        let mut worst = 0.0f64;
        self.for_each_contact(|i, j| {
            let d = a[i] + a[j] - x[i].distance(x[j]);
            worst = worst.max(d / (2.0 * a[i].min(a[j])));
        });
        let (walls, rot) = (&self.walls, self.rotation);
        let w = x
            .par_iter()
            .zip(a.par_iter())
            .map(|(p, r)| {
                walls
                    .iter()
                    .filter_map(|w| w.distance_within(*p, rot, *r))
                    .map(|d| (r - d) / (2.0 * r))
                    .fold(0.0, f64::max)
            })
            .reduce(|| 0.0, f64::max);
        worst.max(w)
    }

    /// The largest bead speed now, m/s.
    pub fn max_speed(&self) -> f64 {
        self.beads
            .v
            .par_iter()
            .map(|v| v.length())
            .reduce(|| 0.0, f64::max)
    }

    /// Changes the effects of a running world (the viewer's toggles and sliders). When the
    /// reach of the pair interactions changes (lubrication switched on or off, or its outer
    /// cut-off changed), the neighbour list is rebuilt at once so that no pair within reach
    /// is missed. The time step is left alone: see [`World::auto_dt`].
    pub fn set_effects(&mut self, effects: Effects) {
        let range = effects.lubrication.map_or(0.0, |l| l.outer_cutoff);
        let rebuild = range != self.neighbours.range_factor
            || effects.frictional() != self.effects.frictional();
        self.effects = effects;
        self.resolve();
        if rebuild {
            self.neighbours.range_factor = range;
            self.rebuild_neighbours();
        }
    }

    /// Sets the Verlet skin (× the largest diameter) and rebuilds the list. Only which pairs
    /// are listed changes, never a force: a knob of speed alone.
    pub fn set_skin(&mut self, factor: f64) {
        self.numerics.skin = factor;
        self.neighbours.skin = factor * 2.0 * self.beads.max_radius();
        self.rebuild_neighbours();
    }

    /// Splits the films' dissipation by mechanism in the ledger from now on
    /// ([`EnergyLedger::by_mechanism`]); off by default (computed on every step it cost 5–10%
    /// of an explicit wet step). The motion is the same either way.
    pub fn track_mechanisms(&mut self, on: bool) {
        self.mechanisms = on;
        self.resolve();
    }

    /// Chooses the films' integrator and the laws of the step from the effects.
    fn resolve(&mut self) {
        let walls = !self.walls.is_empty();
        let implicit = lubrication_is_implicit(&self.beads, walls, &self.effects, &self.numerics);
        self.pipeline = Pipeline::new(
            &self.effects,
            walls,
            self.uniform_lub,
            implicit,
            self.mechanisms,
        );
    }

    /// Whether the ledger splits the films' dissipation by mechanism.
    pub fn tracks_mechanisms(&self) -> bool {
        self.mechanisms
    }

    /// Whether bead–bead lubrication is being integrated implicitly.
    pub fn lubrication_implicit(&self) -> bool {
        matches!(self.pipeline.film, FilmKind::Implicit(_))
    }

    /// The implicit films' solver figures since the counters were last reset.
    pub fn film_stats(&self) -> FilmStats {
        self.films.stats
    }

    /// The implicit films' solves another engine made of this world's steps, added to its own.
    pub fn add_film_stats(&mut self, s: &FilmStats) {
        let own = &mut self.films.stats;
        own.solves += s.solves;
        own.iterations += s.iterations;
        own.unconverged += s.unconverged;
        own.max_iterations = own.max_iterations.max(s.max_iterations);
    }

    /// Where the films' stage spent its time since the counters were last reset, seconds by
    /// part ([`super::films::FilmTimes`], then the `rest` of the stage); empty where it spent
    /// none.
    pub fn film_parts(&self) -> Vec<(&'static str, f64)> {
        let stage = self.timers.seconds(Stage::Films);
        if stage <= 0.0 {
            return Vec::new();
        }
        let mut parts = self.films.stats.times.parts().to_vec();
        let rest = stage - parts.iter().map(|p| p.1).sum::<f64>();
        parts.push(("rest", rest.max(0.0)));
        parts
    }

    /// Starts the stage timers and the films' solver figures afresh.
    pub fn reset_counters(&mut self) {
        self.timers.reset();
        self.films.stats = FilmStats::default();
    }

    /// The implicit films of the step: collects them at the step's start, solves for the
    /// drift velocities and moves the beads by them (see [`super::films`]). Returns whether some
    /// bead has moved more than half its skin since the last list build.
    fn film_drift(&mut self, lm: &LubricationModel) -> bool {
        let dt = self.dt;
        let uniform = self.uniform_lub;
        self.films.build(
            lm,
            uniform,
            &self.beads,
            &self.neighbours,
            &self.walls,
            &self.wall_mask,
            self.rotation,
            dt,
        );
        let n = self.beads.len();
        for v in [
            &mut self.v_mid,
            &mut self.w_mid,
            &mut self.kick_v,
            &mut self.kick_w,
        ] {
            v.resize(n, DVec3::ZERO);
        }
        self.films.step(
            &self.beads,
            self.numerics.film_tolerance,
            self.numerics.film_max_iterations,
            FilmMotion {
                v_mid: &mut self.v_mid,
                w_mid: &mut self.w_mid,
                v_end: &mut self.v_end,
                w_end: &mut self.w_end,
                kick_v: &mut self.kick_v,
                kick_w: &mut self.kick_w,
            },
        );
        let (x_build, h2) = (
            self.neighbours.positions_at_build(),
            self.neighbours.half_skins_squared(),
        );
        let b = &mut self.beads;
        b.x.par_chunks_mut(CHUNK)
            .zip(b.v.par_chunks_mut(CHUNK))
            .zip(b.w.par_chunks_mut(CHUNK))
            .zip(self.v_mid.par_chunks(CHUNK))
            .zip(self.w_mid.par_chunks(CHUNK))
            .zip(x_build.par_chunks(CHUNK).zip(h2.par_chunks(CHUNK)))
            .map(|(((((x, v), w), vm), wm), (xb, h2))| {
                let mut stale = false;
                for k in 0..x.len() {
                    v[k] = vm[k];
                    w[k] = wm[k];
                    x[k] += v[k] * dt;
                    stale |= (x[k] - xb[k]).length_squared() > h2[k];
                }
                stale
            })
            .reduce(|| false, |a, b| a || b)
    }

    /// The largest radius of a rotating wall (0 without any).
    pub fn rotating_reach(&self) -> f64 {
        rotating_reach(&self.walls)
    }

    /// The automatic time step for the current effects and the drive's top speed: the tightest
    /// stability bound, lowered further when needed so that the fastest rotating surface moves
    /// at most a fifth of the smallest bead radius per step (no tunnelling). Returns the step
    /// and what set it.
    pub fn auto_dt(&self) -> (f64, String) {
        let mut bounds = stability_bounds(
            &self.beads,
            !self.walls.is_empty(),
            &self.effects,
            &self.numerics,
        );
        bounds.extend(no_tunnelling_bound(
            &self.walls,
            self.drive.max_omega(),
            &self.beads,
        ));
        match tightest(&bounds) {
            Some(b) => (b.dt(), b.describe()),
            None => (
                1e-5,
                "no stability bound (no contact or lubrication): 10 µs".to_string(),
            ),
        }
    }

    /// Calls `f(i, j)` for every bead pair (i < j) whose spheres overlap now. The Verlet list
    /// holds every pair within reach, so nothing is missed and no search is repeated.
    pub fn for_each_contact(&self, f: impl FnMut(usize, usize)) {
        self.for_each_pair_within(0.0, f);
    }

    /// Calls `f(i, j)` for every bead pair (i < j) whose gap is below `gap` (a_i + a_j):
    /// 0 for the pairs in contact, the lubrication's outer cut-off for those in a film (the
    /// list holds every pair within the largest reach of the scene's effects).
    pub fn for_each_pair_within(&self, gap: f64, mut f: impl FnMut(usize, usize)) {
        let (x, a) = (&self.beads.x, &self.beads.radius);
        let nl = &self.neighbours;
        let reach = 1.0 + gap;
        for i in 0..nl.start.len().saturating_sub(1) {
            for &j in &nl.j[nl.start[i]..nl.start[i + 1]] {
                let j = j as usize;
                let r = (a[i] + a[j]) * reach;
                if x[i].distance_squared(x[j]) < r * r {
                    f(i, j);
                }
            }
        }
    }

    /// Tangential history of the pair (i, j), when listed and friction is on.
    pub fn pair_history(&self, i: usize, j: usize) -> Option<DVec3> {
        let (i, j) = if i < j { (i, j) } else { (j, i) };
        self.neighbours.history(i, j)
    }

    /// Beads whose centre lies outside a wall: in the solid of the stirrer, beyond the
    /// chamber, or through a plane. Zero in any sound state.
    pub fn escaped(&self) -> usize {
        let (walls, rot) = (&self.walls, self.rotation);
        self.beads
            .x
            .par_iter()
            .filter(|x| {
                walls
                    .iter()
                    .any(|w| w.distance_within(**x, rot, 0.0).is_some())
            })
            .count()
    }

    /// Starts the clock again at t = 0 from the current state: time, step count, rotation
    /// angle, energy ledger and timers are reset (after settling a fill, say).
    pub fn restart_clock(&mut self) {
        self.time = 0.0;
        self.steps = 0;
        self.rotation = Rotation::new(0.0, self.drive.omega_at(0.0));
        self.energy = EnergyLedger::default();
        self.reset_counters();
    }

    /// Mechanical energy: kinetic + rotational + gravitational + elastic, J.
    pub fn mechanical_energy(&self) -> f64 {
        self.beads.kinetic_energy()
            + self.beads.rotational_energy()
            + self.potential_energy()
            + self.last.elastic
    }

    /// Gravitational potential energy −Σ m g·x, J (zero without gravity).
    pub fn potential_energy(&self) -> f64 {
        match self.effects.gravity {
            Some(g) => -self
                .beads
                .x
                .iter()
                .zip(&self.beads.mass)
                .map(|(x, m)| m * g.dot(*x))
                .sum::<f64>(),
            None => 0.0,
        }
    }

    /// The clock and the stirrer one step on: what a step does besides moving the beads (an
    /// engine that steps the beads elsewhere keeps the world's clock with it).
    pub fn advance_clock(&mut self) {
        self.time += self.dt;
        self.steps += 1;
        let omega = self.drive.omega_at(self.time);
        self.rotation = Rotation::new(self.rotation.angle + omega * self.dt, omega);
    }

    /// The beads as another engine stepped them, slot by slot: positions, velocities, spins
    /// and the forces and torques of the last evaluation. The contacts' tangential springs,
    /// which that engine keeps to itself, are cleared here. The neighbour list stays as it
    /// was built: a step here rebuilds it once a bead has moved half the skin since then.
    pub fn take_beads_from(
        &mut self,
        x: Vec<DVec3>,
        v: Vec<DVec3>,
        w: Vec<DVec3>,
        f: Vec<DVec3>,
        t: Vec<DVec3>,
    ) {
        let n = self.beads.len();
        assert!(
            [x.len(), v.len(), w.len(), f.len(), t.len()] == [n; 5],
            "a state of {n} beads"
        );
        self.v_end.clone_from(&v);
        self.w_end.clone_from(&w);
        (
            self.beads.x,
            self.beads.v,
            self.beads.w,
            self.beads.f,
            self.beads.t,
        ) = (x, v, w, f, t);
        self.neighbours
            .hist
            .iter_mut()
            .for_each(|h| *h = DVec3::ZERO);
        self.wall_hist.iter_mut().for_each(|h| *h = DVec3::ZERO);
    }

    /// Advances one time step.
    pub fn step(&mut self) -> Result<(), StepError> {
        let t0 = Instant::now();
        let films = self
            .effects
            .lubrication
            .filter(|_| self.lubrication_implicit());
        let (rebuild, t0) = match &films {
            Some(lm) => {
                let stale = self.film_drift(lm);
                (stale, self.timers.add(Stage::Films, t0))
            }
            None => {
                let stale = self.kick_and_drift();
                (stale, self.timers.add(Stage::Drift, t0))
            }
        };
        self.advance_clock();
        // Rebuilt once some bead has moved more than half its skin.
        let bad = self.compute_forces::<true>(t0, rebuild);
        if films.is_some() {
            let t0 = Instant::now();
            let ft = self.films.tally(&self.beads, &self.walls, self.mechanisms);
            self.energy.add(&ft);
            self.last.add(&ft);
            self.timers.add(Stage::Films, t0);
        }
        if let Some((slot, what)) = bad {
            return Err(StepError::NonFinite {
                bead: self.beads.id[slot] as usize,
                what,
                step: self.steps,
                time: self.time,
            });
        }
        if let Some((slot, wall, depth)) = self.last.in_wall_first {
            let slot = slot as usize;
            let kn = self.effects.contact.as_ref().map_or(0.0, |cm| {
                let (a, m) = (self.beads.radius[slot], self.beads.mass[slot]);
                cm.coeffs_raw(a, m, true).kn
            });
            return Err(StepError::InWall {
                bead: self.beads.id[slot] as usize,
                wall: wall as usize,
                what: self.walls[wall as usize].describe(),
                depth,
                kn,
                stiffer: 10.0 * kn,
                step: self.steps,
                time: self.time,
            });
        }
        Ok(())
    }

    /// Velocity Verlet's first half kick and drift; returns whether some bead has moved more
    /// than half its skin since the last list build.
    fn kick_and_drift(&mut self) -> bool {
        let dt = self.dt;
        let (x_build, h2) = (
            self.neighbours.positions_at_build(),
            self.neighbours.half_skins_squared(),
        );
        let b = &mut self.beads;
        b.x.par_chunks_mut(CHUNK)
            .zip(b.v.par_chunks_mut(CHUNK))
            .zip(b.w.par_chunks_mut(CHUNK))
            .zip(self.v_end.par_chunks_mut(CHUNK))
            .zip(self.w_end.par_chunks_mut(CHUNK))
            .zip(b.f.par_chunks(CHUNK))
            .zip(b.t.par_chunks(CHUNK))
            .zip(b.inv_mass.par_chunks(CHUNK))
            .zip(b.inv_inertia.par_chunks(CHUNK))
            .zip(x_build.par_chunks(CHUNK).zip(h2.par_chunks(CHUNK)))
            .map(
                |(((((((((x, v), w), ve), we), f), t), im), ii), (xb, h2))| {
                    let mut stale = false;
                    for k in 0..x.len() {
                        let dv = f[k] * (0.5 * dt * im[k]);
                        let dw = t[k] * (0.5 * dt * ii[k]);
                        v[k] += dv;
                        w[k] += dw;
                        x[k] += v[k] * dt;
                        ve[k] = v[k] + dv;
                        we[k] = w[k] + dw;
                        stale |= (x[k] - xb[k]).length_squared() > h2[k];
                    }
                    stale
                },
            )
            .reduce(|| false, |a, b| a || b)
    }

    /// Neighbours (rebuilt if `rebuild`), pairs, then one pass per bead that gathers the j-side
    /// pair forces, adds walls and body forces and, with `KICK`, applies the second half kick
    /// and checks that the bead is finite. Updates the energy ledger. Returns the first
    /// non-finite bead.
    fn compute_forces<const KICK: bool>(
        &mut self,
        mut t0: Instant,
        rebuild: bool,
    ) -> Option<(usize, &'static str)> {
        if rebuild {
            self.decide_reorder();
            self.rebuild_neighbours();
        }
        let npairs = self.neighbours.pairs();
        self.pair_force.resize(npairs, DVec3::ZERO);
        self.pair_torque.resize(npairs, DVec3::ZERO);
        t0 = self.timers.add(Stage::Neighbours, t0);

        let pipeline = self.pipeline;
        let mut tally = pipeline.pairs(PairPass(self));
        t0 = self.timers.add(Stage::Pairs, t0);

        let (wall_tally, bad, shares) = pipeline.beads(BeadPass::<KICK>(self));
        tally.add(&wall_tally);
        // One pass, timed as a whole; its wall time is shared out among the stages it ran in
        // proportion to their summed per-chunk times.
        let elapsed = t0.elapsed();
        let total: f64 = shares.iter().sum::<f64>().max(1e-300);
        for (stage, share) in [Stage::Gather, Stage::Walls, Stage::BodyForces, Stage::Kick]
            .into_iter()
            .zip(shares)
        {
            self.timers
                .add_duration(stage, elapsed.mul_f64(share / total));
        }

        self.energy.add(&tally);
        self.guards.coincident_centres += tally.coincident;
        self.guards.beads_in_walls += tally.in_wall;
        self.last = tally;
        bad
    }

    /// Rebuilds the Verlet list and, for each bead, the set of walls within reach until the
    /// next rebuild, each bead's skin from its speed now.
    /// With reordering, returns the renumbering applied (`order[k]`: the old slot of bead k).
    fn rebuild_neighbours(&mut self) -> Option<Vec<u32>> {
        self.rebuild_neighbours_with(None)
    }

    /// [`World::rebuild_neighbours`], with the beads' skins given (in slot order before any
    /// renumbering; a saved list's) or, with `None`, from their speeds.
    fn rebuild_neighbours_with(&mut self, skins: Option<Vec<f64>>) -> Option<Vec<u32>> {
        let springs = (
            std::mem::take(&mut self.wall_mask),
            std::mem::take(&mut self.wall_start),
            std::mem::take(&mut self.wall_hist),
        );
        // The skins first: the cells of the build are as wide as the largest reach.
        self.neighbours.skins = match skins {
            Some(s) if !s.is_empty() => s,
            _ => self.speed_skins(),
        };
        let order = if self.reorder {
            let order = self
                .neighbours
                .cell_order(&self.beads.x, &self.beads.radius);
            self.permute(&order, false);
            let skins = &mut self.neighbours.skins;
            if !skins.is_empty() {
                state::permute(skins, &order, &mut self.scratch.scalars);
            }
            self.neighbours.build_sorted(
                &self.beads.x,
                &self.beads.radius,
                self.effects.frictional(),
                &order,
            );
            Some(order)
        } else {
            self.neighbours
                .build(&self.beads.x, &self.beads.radius, self.effects.frictional());
            None
        };
        let n = self.beads.len();
        self.wall_mask.resize(n, 0);
        let walls = &self.walls;
        if !walls.is_empty() {
            // A bead moves at most half its skin before the next rebuild.
            let reach = self
                .effects
                .lubrication
                .filter(|l| l.walls)
                .map_or(0.0, |l| l.outer_cutoff * 2.0);
            let (skin, skins) = (self.neighbours.skin, &self.neighbours.skins);
            let b = &self.beads;
            self.wall_mask
                .par_chunks_mut(CHUNK)
                .enumerate()
                .for_each(|(c, mask)| {
                    for (k, m) in mask.iter_mut().enumerate() {
                        let i = c * CHUNK + k;
                        let a = b.radius[i];
                        let skin = skins.get(i).copied().unwrap_or(skin);
                        *m = 0;
                        for (wi, wall) in walls.iter().enumerate() {
                            if wall.envelope_distance(b.x[i]) < a * (1.0 + reach) + skin {
                                *m |= 1 << wi;
                            }
                        }
                    }
                });
        }
        // The springs follow their beads: bead k was in slot `order[k]` (they were taken out
        // before the renumbering).
        let (mask, start, hist) = springs;
        let old = WallSprings {
            mask: &mask,
            start: &start,
            hist: &hist,
        };
        match &order {
            Some(order) => self.lay_wall_springs(
                |k| old.held(order[k] as usize),
                |k, w| old.get(order[k] as usize, w),
            ),
            None => self.lay_wall_springs(|k| old.held(k), |k, w| old.get(k, w)),
        }
        order
    }

    /// Lays the bead–wall springs out for the masks in `wall_mask`, each taken from
    /// `old(bead, wall)` (zero where none was stretched; `held(bead)`: the walls, as bits, that
    /// may hold one). A bead whose spring with a wall is stretched keeps that wall in its mask,
    /// however far it is, until the spring is let go.
    fn lay_wall_springs(
        &mut self,
        held: impl Fn(usize) -> u64 + Sync,
        old: impl Fn(usize, usize) -> DVec3 + Sync,
    ) {
        let (n, nw) = (self.beads.len(), self.walls.len());
        if !self.effects.frictional() || nw == 0 {
            // No springs: none laid out, none to carry.
            self.wall_start.clear();
            self.wall_hist.clear();
            return;
        }
        self.wall_mask
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, mask)| {
                for (k, m) in mask.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    let mut more = held(i) & !*m;
                    while more != 0 {
                        let w = more.trailing_zeros() as usize;
                        more &= more - 1;
                        if old(i, w) != DVec3::ZERO {
                            *m |= 1 << w;
                        }
                    }
                }
            });
        self.wall_start.clear();
        self.wall_start.reserve(n + 1);
        let mut total = 0u32;
        self.wall_start.push(0);
        for m in &self.wall_mask {
            total += m.count_ones();
            self.wall_start.push(total);
        }
        self.wall_hist.clear();
        self.wall_hist.resize(total as usize, DVec3::ZERO);
        let (start, mask) = (&self.wall_start, &self.wall_mask);
        let sizes = (0..n.div_ceil(CHUNK))
            .map(|c| (start[((c + 1) * CHUNK).min(n)] - start[c * CHUNK]) as usize);
        split_mut(&mut self.wall_hist, sizes)
            .into_par_iter()
            .enumerate()
            .for_each(|(c, h)| {
                let mut s = 0;
                let i0 = c * CHUNK;
                for (k, &m) in mask[i0..(i0 + CHUNK).min(n)].iter().enumerate() {
                    let mut m = m;
                    while m != 0 {
                        h[s] = old(i0 + k, m.trailing_zeros() as usize);
                        m &= m - 1;
                        s += 1;
                    }
                }
            });
    }

    /// Lays out the bead–wall springs given as one array of every bead with every wall (bead
    /// i's with wall w at i × walls + w), as [`World::springs`] and checkpoints hold them.
    pub(super) fn lay_wall_springs_dense(&mut self, dense: &[DVec3]) {
        let nw = self.walls.len();
        if nw == 0 || dense.len() != self.beads.len() * nw {
            return;
        }
        let all = u64::MAX >> (64 - nw);
        self.lay_wall_springs(|_| all, |k, w| dense[k * nw + w]);
    }

    /// The bead–wall springs as one array of every bead with every wall (bead i's with wall w
    /// at i × walls + w; empty without friction).
    fn wall_springs_dense(&self) -> Vec<DVec3> {
        if !self.effects.frictional() {
            return Vec::new();
        }
        let nw = self.walls.len();
        let springs = WallSprings {
            mask: &self.wall_mask,
            start: &self.wall_start,
            hist: &self.wall_hist,
        };
        (0..self.beads.len() * nw)
            .map(|k| springs.get(k / nw, k % nw))
            .collect()
    }

    /// Pair stage: each bead i evaluates its listed pairs (i < j), keeps the force and torque
    /// on itself and stores those on j per pair for the gather of [`World::per_bead`].
    fn pairs<S: Solid, M: PairFilm>(&mut self, solid: S, film: M) -> Tally {
        let Beads {
            x,
            v,
            w,
            f,
            t,
            radius,
            mass,
            ..
        } = &mut self.beads;
        let n = x.len();
        let nl = &mut self.neighbours;
        let ctx = PairCtx {
            x,
            v_half: v,
            w_half: w,
            v: &self.v_end,
            w: &self.w_end,
            radius,
            mass,
            start: &nl.start,
            j: &nl.j,
            dt: self.dt,
            two_pass: self.reorder,
            alike: self.alike,
        };
        let nchunks = n.div_ceil(CHUNK);
        let bead_sizes = || (0..nchunks).map(|c| CHUNK.min(n - c * CHUNK));
        let pair_sizes: Vec<usize> = (0..nchunks)
            .map(|c| ctx.start[((c + 1) * CHUNK).min(n)] - ctx.start[c * CHUNK])
            .collect();
        let fs = split_mut(f, bead_sizes());
        let ts = split_mut(t, bead_sizes());
        let pfs = split_mut(&mut self.pair_force, pair_sizes.iter().copied());
        let pts = split_mut(&mut self.pair_torque, pair_sizes.iter().copied());
        let hs: Vec<&mut [DVec3]> = if S::FRICTION {
            split_mut(&mut nl.hist, pair_sizes.iter().copied())
        } else {
            (0..nchunks).map(|_| <&mut [DVec3]>::default()).collect()
        };
        let tallies: Vec<Tally> = fs
            .into_par_iter()
            .zip(ts)
            .zip(pfs)
            .zip(pts)
            .zip(hs)
            .enumerate()
            .map_init(Vec::new, |touching, (c, ((((f, t), pf), pt), h))| {
                ctx.chunk(&solid, &film, c * CHUNK, f, t, pf, pt, h, touching)
            })
            .collect();
        let mut sum = Tally::default();
        for t in &tallies {
            sum.add(t);
        }
        sum
    }

    /// The per-bead pass: gather, walls, body forces and (with `KICK`) the second half kick,
    /// chunk by chunk. Returns the wall tally, the first non-finite bead and the summed
    /// per-chunk seconds of [gather, walls, body forces, kick].
    fn per_bead<S: Solid, W: WallFilm, const KICK: bool>(
        &mut self,
        solid: S,
        film: W,
    ) -> BeadChunk {
        let implicit = self.lubrication_implicit();
        let Beads {
            x,
            v,
            w,
            f,
            t,
            radius,
            mass,
            inv_mass,
            inv_inertia,
            ..
        } = &mut self.beads;
        let n = x.len();
        let ctx = BeadCtx {
            x,
            radius,
            mass,
            inv_mass,
            inv_inertia,
            v_end: &self.v_end,
            w_end: &self.w_end,
            rstart: &self.neighbours.rstart,
            rpair: &self.neighbours.rpair,
            pair_force: &self.pair_force,
            pair_torque: &self.pair_torque,
            walls: &self.walls,
            wall_mask: &self.wall_mask,
            wall_start: &self.wall_start,
            rotation: self.rotation,
            gravity: self.effects.gravity,
            dt: self.dt,
            film_kick: implicit.then_some((&self.kick_v[..], &self.kick_w[..])),
        };
        let nchunks = n.div_ceil(CHUNK);
        let hist: Vec<&mut [DVec3]> = if S::FRICTION {
            let start = &self.wall_start;
            let sizes =
                (0..nchunks).map(|c| (start[((c + 1) * CHUNK).min(n)] - start[c * CHUNK]) as usize);
            split_mut(&mut self.wall_hist, sizes)
        } else {
            (0..nchunks).map(|_| <&mut [DVec3]>::default()).collect()
        };
        let results: Vec<BeadChunk> = f
            .par_chunks_mut(CHUNK)
            .zip(t.par_chunks_mut(CHUNK))
            .zip(v.par_chunks_mut(CHUNK))
            .zip(w.par_chunks_mut(CHUNK))
            .zip(hist)
            .enumerate()
            .map(|(c, ((((f, t), v), w), hist))| {
                ctx.chunk::<S, W, KICK>(&solid, &film, c * CHUNK, f, t, v, w, hist)
            })
            .collect();
        let mut tally = Tally::default();
        let mut bad = None;
        let mut secs = [0.0; 4];
        for (t, b, s) in &results {
            tally.add(t);
            bad = bad.or(*b);
            for k in 0..4 {
                secs[k] += s[k];
            }
        }
        (tally, bad, secs)
    }
}

/// The pair stage of a world, handed its laws by [`Pipeline::pairs`].
struct PairPass<'w>(&'w mut World);

impl PairStage for PairPass<'_> {
    type Out = Tally;
    fn run<S: Solid, M: PairFilm>(self, solid: S, film: M) -> Tally {
        self.0.pairs(solid, film)
    }
}

/// The per-bead pass of a world, handed its laws by [`Pipeline::beads`].
struct BeadPass<'w, const KICK: bool>(&'w mut World);

impl<const KICK: bool> BeadStage for BeadPass<'_, KICK> {
    type Out = BeadChunk;
    fn run<S: Solid, W: WallFilm>(self, solid: S, film: W) -> BeadChunk {
        self.0.per_bead::<S, W, KICK>(solid, film)
    }
}

/// The bead–wall springs of a build, as [`World::lay_wall_springs`] lays them out.
struct WallSprings<'a> {
    mask: &'a [u64],
    start: &'a [u32],
    hist: &'a [DVec3],
}

impl WallSprings<'_> {
    /// The walls bead i holds a spring for (none where no springs are laid out: without
    /// friction, or before the first build).
    fn held(&self, i: usize) -> u64 {
        if self.start.len() != self.mask.len() + 1 {
            return 0;
        }
        self.mask[i]
    }

    /// Bead i's spring with wall w (zero where it holds none).
    fn get(&self, i: usize, w: usize) -> DVec3 {
        let m = self.held(i);
        if m & (1 << w) == 0 {
            return DVec3::ZERO;
        }
        self.hist[self.start[i] as usize + (m & ((1 << w) - 1)).count_ones() as usize]
    }
}
