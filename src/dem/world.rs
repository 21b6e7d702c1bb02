//! The world and its step: named stages in a fixed order over plainly borrowed state.
//!
//! Velocity Verlet with rotation: half kick, drift, forces at the new positions, half kick.
//! Springs advance with the mid-step velocities (the step's exact displacement); dashpots and
//! lubrication see the end-of-step velocities predicted from the last force. With implicit
//! films the first half kick and the drift come from the films' solve instead (`films`), and
//! the second half kick adds what the films' impulse leaves over. The pair and
//! per-bead stages are monomorphised over the declared effects, so an effect the scene lacks
//! costs no branch in the pair loop.

use super::contact::{self, ContactModel, RelativeMotion};
use super::drive::Drive;
use super::films::{FilmMotion, FilmStats, Films};
use super::lubrication::{self, LubricationModel, PairFactors, PairResistance, WallResistance};
use super::neighbour::{split_mut, NeighbourList, CHUNK};
use super::params::Numerics;
use super::stability::{
    lubrication_is_implicit, no_tunnelling_bound, rotating_reach, stability_bounds, tightest,
};
use super::state::{self, Beads};
use super::timing::{Stage, StageTimers};
use super::walls::{Rotation, Wall};
use glam::DVec3;
use rayon::prelude::*;
use std::time::Instant;

/// The effects a world computes, resolved from a scene. What is `None`/false is not built.
#[derive(Clone, Debug, Default)]
pub struct Effects {
    pub gravity: Option<DVec3>,
    pub contact: Option<ContactModel>,
    /// Tangential history and Coulomb cap (requires `contact`).
    pub friction: bool,
    pub lubrication: Option<LubricationModel>,
}

impl Effects {
    /// Names of the effects computed, in a fixed order.
    pub fn names(&self, walls: bool) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.gravity.is_some() {
            v.push("gravity");
        }
        if self.contact.is_some() {
            v.push("contact");
        }
        if self.friction {
            v.push("friction");
        }
        if let Some(l) = &self.lubrication {
            v.push("lubrication");
            if l.walls && walls {
                v.push("wall_lubrication");
            }
        }
        if walls {
            v.push("walls");
        }
        v
    }
}

/// Everything that evolves in a world, as saved in a checkpoint.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DynamicState {
    pub time: f64,
    pub steps: u64,
    pub angle: f64,
    pub omega: f64,
    /// The id of the bead in each slot; the per-bead arrays are in this order (empty: in id
    /// order).
    pub id: Vec<u32>,
    /// The world renumbers its beads at each list build (see [`World::reorders`]).
    pub reorders: bool,
    /// Ledger: dissipated contact, friction, lubrication; work of the walls; the squeeze and
    /// rolling parts of the lubrication.
    pub energy: [f64; 6],
    pub elastic: f64,
    pub x: Vec<DVec3>,
    pub v: Vec<DVec3>,
    pub w: Vec<DVec3>,
    pub f: Vec<DVec3>,
    pub t: Vec<DVec3>,
    pub v_end: Vec<DVec3>,
    pub w_end: Vec<DVec3>,
    pub x_build: Vec<DVec3>,
    pub pair_history: Vec<(u32, u32, DVec3)>,
    pub wall_history: Vec<DVec3>,
}

/// Cumulative energy exchanges since the start, J.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyLedger {
    /// The normal dashpots of the contacts (bead–bead and bead–wall).
    pub dissipated_contact: f64,
    /// Friction: Coulomb sliding, the tangential dashpots and the tangential springs' energy
    /// lost when a contact opens.
    pub dissipated_friction: f64,
    /// The lubrication films, all modes.
    pub dissipated_lubrication: f64,
    /// Work done on the beads by the rotating walls.
    pub work_walls: f64,
    /// Of `dissipated_lubrication`: the films' squeeze (normal approach), bead–bead and
    /// bead–wall.
    pub dissipated_squeeze: f64,
    /// Of `dissipated_lubrication`: the bead–bead films' rolling resistance
    /// ([`super::lubrication::PairResistance::rolling`]).
    pub dissipated_film_rolling: f64,
}

impl EnergyLedger {
    pub fn dissipated(&self) -> f64 {
        self.dissipated_contact + self.dissipated_friction + self.dissipated_lubrication
    }

    /// Of `dissipated_lubrication`: the films' shear (everything but squeeze and rolling).
    pub fn dissipated_film_shear(&self) -> f64 {
        self.dissipated_lubrication - self.dissipated_squeeze - self.dissipated_film_rolling
    }

    /// The dissipation by mechanism, in the order of [`MECHANISMS`]: normal damping, squeeze,
    /// friction, film shear, film rolling. They sum to [`EnergyLedger::dissipated`].
    pub fn by_mechanism(&self) -> [f64; 5] {
        [
            self.dissipated_contact,
            self.dissipated_squeeze,
            self.dissipated_friction,
            self.dissipated_film_shear(),
            self.dissipated_film_rolling,
        ]
    }
}

/// The mechanisms of [`EnergyLedger::by_mechanism`], as the tables name them.
pub const MECHANISMS: [&str; 5] = [
    "normal_damping",
    "squeeze_film",
    "friction",
    "film_shear",
    "film_rolling",
];

/// Per-step tallies, summed over chunks in a fixed order.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Tally {
    pub dissipated_contact: f64,
    pub dissipated_friction: f64,
    pub dissipated_lubrication: f64,
    pub dissipated_squeeze: f64,
    pub dissipated_film_rolling: f64,
    pub work_walls: f64,
    /// Elastic energy stored in normal and tangential springs (pairs and walls).
    pub elastic: f64,
    /// Torque the beads exert on the fixed walls about the x axis, N m.
    pub wall_torque: f64,
    /// Torque the rotating walls exert on the beads about the x axis (the torque a motor must
    /// supply to hold the speed), N m.
    pub stirrer_torque: f64,
    pub contacts: u64,
    pub wall_contacts: u64,
    pub lubricated_pairs: u64,
    /// Pairs whose centres (nearly) coincide, given an arbitrary normal.
    pub coincident: u64,
    /// Beads whose centre lies inside a wall's material, and the first of them: (bead, wall,
    /// depth of the centre as a fraction of the bead's radius).
    pub in_wall: u64,
    pub in_wall_first: Option<(u32, u32, f64)>,
}

impl Tally {
    fn add(&mut self, o: &Tally) {
        self.dissipated_contact += o.dissipated_contact;
        self.dissipated_friction += o.dissipated_friction;
        self.dissipated_lubrication += o.dissipated_lubrication;
        self.dissipated_squeeze += o.dissipated_squeeze;
        self.dissipated_film_rolling += o.dissipated_film_rolling;
        self.work_walls += o.work_walls;
        self.elastic += o.elastic;
        self.wall_torque += o.wall_torque;
        self.stirrer_torque += o.stirrer_torque;
        self.contacts += o.contacts;
        self.wall_contacts += o.wall_contacts;
        self.lubricated_pairs += o.lubricated_pairs;
        self.coincident += o.coincident;
        self.in_wall += o.in_wall;
        self.in_wall_first = self.in_wall_first.or(o.in_wall_first);
    }
}

/// A saved state that does not fit the world it is restored into.
#[derive(Debug, thiserror::Error)]
pub enum RestoreError {
    #[error("{what}: {len} entries for {beads} beads")]
    Length {
        what: &'static str,
        len: usize,
        beads: usize,
    },
    #[error("beads {i} and {j} have contact history but are not neighbours")]
    History { i: u32, j: u32 },
    #[error("the bead ids are not each bead once")]
    Ids,
}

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
}

/// Guards that fired, counted over the whole run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Guards {
    /// Pairs whose centres coincided (normal chosen arbitrarily), counted per pair-step.
    pub coincident_centres: u64,
    /// Bead–wall pairs found with the bead's centre inside the wall's material (the step that
    /// finds one fails with [`StepError::InWall`]).
    pub beads_in_walls: u64,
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
    pair_force: Vec<DVec3>,
    pair_torque: Vec<DVec3>,
    wall_hist: Vec<DVec3>,
    /// Velocities and angular velocities predicted at the end of the step,
    /// v(t+Δt) ≈ v(t+Δt/2) + Δt/2 · F(t)/m, seen by the dashpots and the lubrication.
    v_end: Vec<DVec3>,
    w_end: Vec<DVec3>,
    /// Per bead, the walls (as bits) it may touch before the next rebuild.
    wall_mask: Vec<u64>,
    /// Bead–bead lubrication solved implicitly (see [`LubricationIntegrator`]).
    implicit_lub: bool,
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
        let wall_hist = if effects.friction {
            vec![DVec3::ZERO; beads.len() * walls.len()]
        } else {
            vec![]
        };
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
            pair_force: Vec::new(),
            pair_torque: Vec::new(),
            wall_hist,
            v_end: Vec::new(),
            w_end: Vec::new(),
            wall_mask: Vec::new(),
            implicit_lub: false,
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
        w.implicit_lub =
            lubrication_is_implicit(&w.beads, !w.walls.is_empty(), &w.effects, &w.numerics);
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

    /// With `spatial_order` left to the engine: starts renumbering when the numbering has lost
    /// its spatial order (see [`SCRAMBLED_RATIO`]), judged on the pairs of the list about to be
    /// replaced, numbered as they are and as the cells' order would number them.
    fn decide_reorder(&mut self) {
        if self.reorder
            || self.numerics.spatial_order.is_some()
            || self.beads.len() < REORDER_MIN_BEADS
            || self.neighbours.pairs() == 0
        {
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
        state::permute(&mut self.wall_hist, order, &mut scratch.walls);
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

    /// Absolute Verlet skin, m.
    pub fn skin(&self) -> f64 {
        self.neighbours.skin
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
                    .map(|w| (r - w.query(*p, rot).distance) / (2.0 * r))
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
        let rebuild =
            range != self.neighbours.range_factor || effects.friction != self.effects.friction;
        self.effects = effects;
        self.implicit_lub = lubrication_is_implicit(
            &self.beads,
            !self.walls.is_empty(),
            &self.effects,
            &self.numerics,
        );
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
    }

    /// Whether the ledger splits the films' dissipation by mechanism.
    pub fn tracks_mechanisms(&self) -> bool {
        self.mechanisms
    }

    /// Whether bead–bead lubrication is being integrated implicitly.
    pub fn lubrication_implicit(&self) -> bool {
        self.implicit_lub && self.effects.lubrication.is_some()
    }

    /// The implicit films' solver figures since the counters were last reset.
    pub fn film_stats(&self) -> FilmStats {
        self.films.stats
    }

    /// Starts the stage timers and the films' solver figures afresh.
    pub fn reset_counters(&mut self) {
        self.timers.reset();
        self.films.stats = FilmStats::default();
    }

    /// The implicit films of the step: collects them at the step's start, solves for the
    /// drift velocities and moves the beads by them (see [`super::films`]). Returns the largest
    /// squared displacement since the last list build.
    fn film_drift(&mut self, lm: &LubricationModel) -> f64 {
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
        let x_build = self.neighbours.positions_at_build();
        let b = &mut self.beads;
        b.x.par_chunks_mut(CHUNK)
            .zip(b.v.par_chunks_mut(CHUNK))
            .zip(b.w.par_chunks_mut(CHUNK))
            .zip(self.v_mid.par_chunks(CHUNK))
            .zip(self.w_mid.par_chunks(CHUNK))
            .zip(x_build.par_chunks(CHUNK))
            .map(|(((((x, v), w), vm), wm), xb)| {
                let mut moved2 = 0.0f64;
                for k in 0..x.len() {
                    v[k] = vm[k];
                    w[k] = wm[k];
                    x[k] += v[k] * dt;
                    moved2 = moved2.max((x[k] - xb[k]).length_squared());
                }
                moved2
            })
            .reduce(|| 0.0, f64::max)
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

    /// The complete dynamic state, enough to continue bit for bit: see [`DynamicState`].
    pub fn dynamic_state(&self) -> DynamicState {
        let b = &self.beads;
        DynamicState {
            time: self.time,
            steps: self.steps,
            angle: self.rotation.angle,
            omega: self.rotation.omega,
            id: b.id.clone(),
            reorders: self.reorder,
            energy: [
                self.energy.dissipated_contact,
                self.energy.dissipated_friction,
                self.energy.dissipated_lubrication,
                self.energy.work_walls,
                self.energy.dissipated_squeeze,
                self.energy.dissipated_film_rolling,
            ],
            elastic: self.last.elastic,
            x: b.x.clone(),
            v: b.v.clone(),
            w: b.w.clone(),
            f: b.f.clone(),
            t: b.t.clone(),
            v_end: self.v_end.clone(),
            w_end: self.w_end.clone(),
            x_build: self.neighbours.positions_at_build().to_vec(),
            pair_history: self.neighbours.histories(),
            wall_history: self.wall_hist.clone(),
        }
    }

    /// Continues from a saved state of a world with the same beads and walls (the caller
    /// checks that). The neighbour list is rebuilt at the positions of its last build, so it
    /// is the list the saved world had; histories are put back into it.
    pub fn restore(&mut self, mut s: DynamicState) -> Result<(), RestoreError> {
        let n = self.beads.len();
        for (name, len) in [
            ("positions", s.x.len()),
            ("velocities", s.v.len()),
            ("spins", s.w.len()),
            ("forces", s.f.len()),
            ("torques", s.t.len()),
            ("predicted velocities", s.v_end.len()),
            ("predicted spins", s.w_end.len()),
            ("list positions", s.x_build.len()),
        ] {
            if len != n {
                return Err(RestoreError::Length {
                    what: name,
                    len,
                    beads: n,
                });
            }
        }
        // The beads into the saved state's slots.
        let id = if s.id.is_empty() {
            (0..n as u32).collect()
        } else {
            s.id
        };
        let mut seen = vec![false; n];
        if id.len() != n
            || id
                .iter()
                .any(|&i| i as usize >= n || std::mem::replace(&mut seen[i as usize], true))
        {
            return Err(RestoreError::Ids);
        }
        let order: Vec<u32> = id.iter().map(|&i| self.slot[i as usize]).collect();
        self.permute(&order, true);
        // Renumbering once begun goes on; the saved world's choice is this one's unless the
        // scene decides.
        self.reorder = self.numerics.spatial_order.unwrap_or(s.reorders);
        self.time = s.time;
        self.steps = s.steps;
        self.rotation = Rotation::new(s.angle, s.omega);
        let [c, f, l, w, sq, ro] = s.energy;
        self.energy = EnergyLedger {
            dissipated_contact: c,
            dissipated_friction: f,
            dissipated_lubrication: l,
            work_walls: w,
            dissipated_squeeze: sq,
            dissipated_film_rolling: ro,
        };
        self.beads.v = s.v;
        self.beads.w = s.w;
        self.v_end = s.v_end;
        self.w_end = s.w_end;
        if self.effects.friction && s.wall_history.len() == self.wall_hist.len() {
            self.wall_hist = s.wall_history;
        }
        self.beads.x = s.x_build;
        // Only the saved histories count, not what this world's list carried.
        self.neighbours.hist.clear();
        // A state saved in another order (an older format, or saved without reordering) is
        // renumbered by this build; its positions and histories follow.
        let histories = match self.rebuild_neighbours() {
            Some(order) => {
                let mut new_slot = vec![0u32; n];
                for (k, &o) in order.iter().enumerate() {
                    new_slot[o as usize] = k as u32;
                }
                let h = s.pair_history.iter().map(|&(i, j, u)| {
                    let (a, b) = (new_slot[i as usize], new_slot[j as usize]);
                    if a < b {
                        (a, b, u)
                    } else {
                        (b, a, -u)
                    }
                });
                let mut scratch = Vec::new();
                for v in [&mut s.x, &mut s.f, &mut s.t] {
                    state::permute(v, &order, &mut scratch);
                }
                h.collect()
            }
            None => s.pair_history,
        };
        self.beads.x = s.x;
        self.beads.f = s.f;
        self.beads.t = s.t;
        if self.effects.friction {
            for (i, j, u) in histories {
                if !self.neighbours.set_history(i as usize, j as usize, u) {
                    let id = |k: u32| self.beads.id[k as usize];
                    return Err(RestoreError::History { i: id(i), j: id(j) });
                }
            }
        }
        let npairs = self.neighbours.pairs();
        self.pair_force.resize(npairs, DVec3::ZERO);
        self.pair_torque.resize(npairs, DVec3::ZERO);
        self.last = Tally {
            elastic: s.elastic,
            ..Tally::default()
        };
        Ok(())
    }

    /// Beads whose centre lies outside a wall: in the solid of the stirrer, beyond the
    /// chamber, or through a plane. Zero in any sound state.
    pub fn escaped(&self) -> usize {
        let (walls, rot) = (&self.walls, self.rotation);
        self.beads
            .x
            .par_iter()
            .filter(|x| walls.iter().any(|w| w.query(**x, rot).distance < 0.0))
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

    /// Advances one time step.
    pub fn step(&mut self) -> Result<(), StepError> {
        let dt = self.dt;
        let t0 = Instant::now();
        let films = self.effects.lubrication.filter(|_| self.implicit_lub);
        let (moved2, t0) = match &films {
            Some(lm) => {
                let moved2 = self.film_drift(lm);
                (moved2, self.timers.add(Stage::Films, t0))
            }
            None => {
                let moved2 = self.kick_and_drift();
                (moved2, self.timers.add(Stage::Drift, t0))
            }
        };
        self.time += dt;
        self.steps += 1;
        let omega = self.drive.omega_at(self.time);
        self.rotation = Rotation::new(self.rotation.angle + omega * dt, omega);
        // Rebuild when some bead has moved more than half the skin.
        let rebuild = moved2 > 0.25 * self.neighbours.skin * self.neighbours.skin;
        let bad = self.compute_forces::<true>(t0, rebuild);
        if films.is_some() {
            let t0 = Instant::now();
            let ft = self.films.tally(&self.beads, &self.walls, self.mechanisms);
            self.energy.dissipated_lubrication += ft.dissipated;
            self.energy.dissipated_squeeze += ft.squeeze;
            self.energy.dissipated_film_rolling += ft.rolling;
            self.energy.work_walls += ft.work_walls;
            self.last.dissipated_lubrication += ft.dissipated;
            self.last.dissipated_squeeze += ft.squeeze;
            self.last.dissipated_film_rolling += ft.rolling;
            self.last.work_walls += ft.work_walls;
            self.last.stirrer_torque += ft.stirrer_torque;
            self.last.wall_torque += ft.wall_torque;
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

    /// Velocity Verlet's first half kick and drift; returns the largest squared displacement
    /// since the last list build.
    fn kick_and_drift(&mut self) -> f64 {
        let dt = self.dt;
        let x_build = self.neighbours.positions_at_build();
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
            .zip(x_build.par_chunks(CHUNK))
            .map(|(((((((((x, v), w), ve), we), f), t), im), ii), xb)| {
                let mut moved2 = 0.0f64;
                for k in 0..x.len() {
                    let dv = f[k] * (0.5 * dt * im[k]);
                    let dw = t[k] * (0.5 * dt * ii[k]);
                    v[k] += dv;
                    w[k] += dw;
                    x[k] += v[k] * dt;
                    ve[k] = v[k] + dv;
                    we[k] = w[k] + dw;
                    moved2 = moved2.max((x[k] - xb[k]).length_squared());
                }
                moved2
            })
            .reduce(|| 0.0, f64::max)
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

        let c = self.effects.contact.is_some();
        let f = self.effects.friction;
        let l = self.effects.lubrication.is_some();
        let mut tally = match (c, f, l) {
            (true, true, true) => self.pairs::<true, true, true>(),
            (true, true, false) => self.pairs::<true, true, false>(),
            (true, false, true) => self.pairs::<true, false, true>(),
            (true, false, false) => self.pairs::<true, false, false>(),
            (false, _, true) => self.pairs::<false, false, true>(),
            (false, _, false) => Tally::default(),
        };
        t0 = self.timers.add(Stage::Pairs, t0);

        // Implicitly integrated lubrication takes the walls' films into its sweeps.
        let lw = self.effects.lubrication.is_some_and(|l| l.walls) && !self.implicit_lub;
        let (wall_tally, bad, shares) = match (c && !self.walls.is_empty(), f, lw) {
            (true, true, true) => self.per_bead::<true, true, true, KICK>(),
            (true, true, false) => self.per_bead::<true, true, false, KICK>(),
            (true, false, true) => self.per_bead::<true, false, true, KICK>(),
            (true, false, false) => self.per_bead::<true, false, false, KICK>(),
            (false, _, true) if !self.walls.is_empty() => {
                self.per_bead::<false, false, true, KICK>()
            }
            (false, _, _) => self.per_bead::<false, false, false, KICK>(),
        };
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

        self.energy.dissipated_contact += tally.dissipated_contact;
        self.energy.dissipated_friction += tally.dissipated_friction;
        self.energy.dissipated_lubrication += tally.dissipated_lubrication;
        self.energy.dissipated_squeeze += tally.dissipated_squeeze;
        self.energy.dissipated_film_rolling += tally.dissipated_film_rolling;
        self.energy.work_walls += tally.work_walls;
        self.guards.coincident_centres += tally.coincident;
        self.guards.beads_in_walls += tally.in_wall;
        self.last = tally;
        bad
    }

    /// Rebuilds the Verlet list and, for each bead, the set of walls within reach until the
    /// next rebuild.
    /// With reordering, returns the renumbering applied (`order[k]`: the old slot of bead k).
    fn rebuild_neighbours(&mut self) -> Option<Vec<u32>> {
        let order = if self.reorder {
            let order = self
                .neighbours
                .cell_order(&self.beads.x, &self.beads.radius);
            self.permute(&order, false);
            self.neighbours.build_sorted(
                &self.beads.x,
                &self.beads.radius,
                self.effects.friction,
                &order,
            );
            Some(order)
        } else {
            self.neighbours
                .build(&self.beads.x, &self.beads.radius, self.effects.friction);
            None
        };
        let walls = &self.walls;
        if walls.is_empty() {
            return order;
        }
        // A bead moves at most skin/2 before the next rebuild.
        let reach = self
            .effects
            .lubrication
            .filter(|l| l.walls)
            .map_or(0.0, |l| l.outer_cutoff * 2.0);
        let skin = self.neighbours.skin;
        let b = &self.beads;
        self.wall_mask
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, mask)| {
                for (k, m) in mask.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    let a = b.radius[i];
                    *m = 0;
                    for (wi, wall) in walls.iter().enumerate() {
                        if wall.envelope_distance(b.x[i]) < a * (1.0 + reach) + skin {
                            *m |= 1 << wi;
                        }
                    }
                }
            });
        order
    }

    /// Pair stage: each bead i evaluates its listed pairs (i < j), keeps the force and torque
    /// on itself and stores those on j per pair for the gather of [`World::per_bead`].
    fn pairs<const C: bool, const F: bool, const L: bool>(&mut self) -> Tally {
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
            contact: self.effects.contact,
            lub: self.effects.lubrication,
            uniform_lub: self.uniform_lub.map(|u| {
                u.with_log_weight(self.effects.lubrication.map_or(1.0, |l| l.log_weight()))
            }),
            implicit_lub: self.implicit_lub,
            mechanisms: self.mechanisms,
            dt: self.dt,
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
        let hs: Vec<&mut [DVec3]> = if F {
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
            .map(|(c, ((((f, t), pf), pt), h))| ctx.chunk::<C, F, L>(c * CHUNK, f, t, pf, pt, h))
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
    #[allow(clippy::type_complexity)]
    fn per_bead<const C: bool, const F: bool, const LW: bool, const KICK: bool>(
        &mut self,
    ) -> (Tally, Option<(usize, &'static str)>, [f64; 4]) {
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
        let nw = self.walls.len();
        let ctx = BeadCtx {
            mechanisms: self.mechanisms,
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
            rotation: self.rotation,
            contact: self.effects.contact,
            lub: self.effects.lubrication,
            gravity: self.effects.gravity,
            dt: self.dt,
            film_kick: (self.implicit_lub && self.effects.lubrication.is_some())
                .then_some((&self.kick_v[..], &self.kick_w[..])),
        };
        let nchunks = n.div_ceil(CHUNK);
        let hist: Vec<&mut [DVec3]> = if F && C {
            self.wall_hist.chunks_mut(CHUNK * nw).collect()
        } else {
            (0..nchunks).map(|_| <&mut [DVec3]>::default()).collect()
        };
        let results: Vec<(Tally, Option<(usize, &'static str)>, [f64; 4])> = f
            .par_chunks_mut(CHUNK)
            .zip(t.par_chunks_mut(CHUNK))
            .zip(v.par_chunks_mut(CHUNK))
            .zip(w.par_chunks_mut(CHUNK))
            .zip(hist)
            .enumerate()
            .map(|(c, ((((f, t), v), w), hist))| {
                ctx.chunk::<C, F, LW, KICK>(c * CHUNK, f, t, v, w, hist)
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

/// Read-only inputs of the per-bead pass.
struct BeadCtx<'a> {
    /// Tally the wall films' squeeze apart.
    mechanisms: bool,
    x: &'a [DVec3],
    radius: &'a [f64],
    mass: &'a [f64],
    inv_mass: &'a [f64],
    inv_inertia: &'a [f64],
    v_end: &'a [DVec3],
    w_end: &'a [DVec3],
    rstart: &'a [usize],
    rpair: &'a [u32],
    pair_force: &'a [DVec3],
    pair_torque: &'a [DVec3],
    walls: &'a [Wall],
    wall_mask: &'a [u64],
    rotation: Rotation,
    contact: Option<ContactModel>,
    lub: Option<LubricationModel>,
    gravity: Option<DVec3>,
    dt: f64,
    /// With implicit films, what the kick adds besides the forces' half kick.
    film_kick: Option<(&'a [DVec3], &'a [DVec3])>,
}

impl BeadCtx<'_> {
    /// Beads `i0..i0 + f.len()`; `v`, `w` are their mid-step velocities until kicked.
    #[allow(clippy::type_complexity)]
    fn chunk<const C: bool, const F: bool, const LW: bool, const KICK: bool>(
        &self,
        i0: usize,
        f: &mut [DVec3],
        t: &mut [DVec3],
        v: &mut [DVec3],
        w: &mut [DVec3],
        hist: &mut [DVec3],
    ) -> (Tally, Option<(usize, &'static str)>, [f64; 4]) {
        let mut secs = [0.0; 4];
        let mut tally = Tally::default();
        let t0 = Instant::now();
        // Gather: the forces and torques stored for these beads as the j side of a pair.
        for k in 0..f.len() {
            let j = i0 + k;
            let (mut fj, mut tj) = (DVec3::ZERO, DVec3::ZERO);
            for &p in &self.rpair[self.rstart[j]..self.rstart[j + 1]] {
                fj += self.pair_force[p as usize];
                tj += self.pair_torque[p as usize];
            }
            f[k] += fj;
            t[k] += tj;
        }
        let t1 = Instant::now();
        secs[0] = (t1 - t0).as_secs_f64();
        if C || LW {
            self.walls_of::<C, F, LW>(i0, f, t, v, w, hist, &mut tally);
        }
        let t2 = Instant::now();
        secs[1] = (t2 - t1).as_secs_f64();
        if let Some(g) = self.gravity {
            for (fk, m) in f.iter_mut().zip(&self.mass[i0..]) {
                *fk += g * *m;
            }
        }
        let t3 = Instant::now();
        secs[2] = (t3 - t2).as_secs_f64();
        let mut bad = None;
        if KICK {
            let dt = self.dt;
            if let Some((kv, kw)) = self.film_kick {
                for k in 0..f.len() {
                    v[k] += kv[i0 + k];
                    w[k] += kw[i0 + k];
                }
            }
            for k in 0..f.len() {
                let i = i0 + k;
                v[k] += f[k] * (0.5 * dt * self.inv_mass[i]);
                w[k] += t[k] * (0.5 * dt * self.inv_inertia[i]);
                if bad.is_none() {
                    if !self.x[i].is_finite() {
                        bad = Some((i, "position"));
                    } else if !(v[k].is_finite() && w[k].is_finite()) {
                        bad = Some((i, "velocity"));
                    }
                }
            }
        }
        secs[3] = t3.elapsed().as_secs_f64();
        (tally, bad, secs)
    }

    /// Bead–wall contact (and lubrication, if declared for walls) for the walls within reach.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn walls_of<const C: bool, const F: bool, const LW: bool>(
        &self,
        i0: usize,
        f: &mut [DVec3],
        t: &mut [DVec3],
        v_half: &[DVec3],
        w_half: &[DVec3],
        hist: &mut [DVec3],
        tally: &mut Tally,
    ) {
        let nw = self.walls.len();
        let dt = self.dt;
        for k in 0..f.len() {
            let i = i0 + k;
            let mut mask = self.wall_mask[i];
            if mask == 0 {
                continue;
            }
            let (xi, vi, wi, ai) = (self.x[i], self.v_end[i], self.w_end[i], self.radius[i]);
            let (mut fi, mut ti) = (DVec3::ZERO, DVec3::ZERO);
            while mask != 0 {
                let wi_idx = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let wall = &self.walls[wi_idx];
                let q = wall.query(xi, self.rotation);
                let h = q.distance - ai;
                if q.distance < 0.0 {
                    tally.in_wall += 1;
                    if tally.in_wall_first.is_none() {
                        tally.in_wall_first = Some((i as u32, wi_idx as u32, -q.distance / ai));
                    }
                }
                let mut fw = DVec3::ZERO;
                if C {
                    let cm = self.contact.as_ref().unwrap();
                    let mut none = DVec3::ZERO;
                    let hk = if F {
                        &mut hist[k * nw + wi_idx]
                    } else {
                        &mut none
                    };
                    if h < 0.0 {
                        let co = cm.wall(ai, self.mass[i]);
                        let now = RelativeMotion {
                            v: vi - q.velocity,
                            w_arm: wi * ai,
                        };
                        let half = RelativeMotion {
                            v: v_half[k] - q.velocity,
                            w_arm: w_half[k] * ai,
                        };
                        let out =
                            contact::contact::<F>(&co, q.normal, -h, now, half, ai, 0.0, dt, hk);
                        fw += out.force;
                        ti += out.torque_i;
                        tally.dissipated_contact += out.dissipated_normal;
                        tally.dissipated_friction += out.dissipated_tangential;
                        tally.elastic += out.elastic;
                        tally.wall_contacts += 1;
                    } else if F && *hk != DVec3::ZERO {
                        let co = cm.wall(ai, self.mass[i]);
                        tally.dissipated_friction += 0.5 * co.kt * hk.length_squared();
                        *hk = DVec3::ZERO;
                    }
                }
                if LW {
                    let lm = self.lub.as_ref().unwrap();
                    let d = 2.0 * ai;
                    if h < lm.outer_cutoff * d {
                        let r = WallResistance::new(
                            lm.viscosity,
                            h,
                            lm.inner_cutoff * d,
                            ai,
                            q.normal,
                            lm.log_weight(),
                        );
                        let out = lubrication::wall_with(&r, vi - q.velocity, wi);
                        fw += out.force_i;
                        ti += out.torque_i;
                        tally.dissipated_lubrication += out.power * dt;
                        if self.mechanisms {
                            tally.dissipated_squeeze += r.squeeze(vi - q.velocity) * dt;
                        }
                    }
                }
                if fw != DVec3::ZERO {
                    fi += fw;
                    tally.work_walls += fw.dot(q.velocity) * dt;
                    let p = xi - q.normal * q.distance;
                    if wall.rotating {
                        tally.stirrer_torque += p.cross(fw).x;
                    } else {
                        tally.wall_torque -= p.cross(fw).x;
                    }
                }
            }
            f[k] += fi;
            t[k] += ti;
        }
    }
}

/// Read-only inputs of the pair stage.
struct PairCtx<'a> {
    x: &'a [DVec3],
    /// Mid-step velocities (tangential displacement increments).
    v_half: &'a [DVec3],
    w_half: &'a [DVec3],
    /// End-of-step velocities (dashpots, lubrication).
    v: &'a [DVec3],
    w: &'a [DVec3],
    radius: &'a [f64],
    mass: &'a [f64],
    start: &'a [usize],
    j: &'a [u32],
    contact: Option<ContactModel>,
    lub: Option<LubricationModel>,
    uniform_lub: Option<PairFactors>,
    /// The lubrication is left to the implicit sweeps: pairs are only counted here.
    implicit_lub: bool,
    /// Tally the films' squeeze and rolling apart.
    mechanisms: bool,
    dt: f64,
}

impl PairCtx<'_> {
    /// The pairs of beads `i0..i0 + f.len()`; `pf`, `pt`, `hist` are that range's pair slots.
    #[inline(never)]
    fn chunk<const C: bool, const F: bool, const L: bool>(
        &self,
        i0: usize,
        f: &mut [DVec3],
        t: &mut [DVec3],
        pf: &mut [DVec3],
        pt: &mut [DVec3],
        hist: &mut [DVec3],
    ) -> Tally {
        let mut tally = Tally::default();
        let k0 = self.start[i0];
        let (outer, inner, eta) = match &self.lub {
            Some(l) if L => (l.outer_cutoff, l.inner_cutoff, l.viscosity),
            _ => (0.0, 0.0, 0.0),
        };
        let reach_factor = 1.0 + outer;
        let mut scratch = DVec3::ZERO;
        for k in 0..f.len() {
            let i = i0 + k;
            let (xi, vi, wi, ai) = (self.x[i], self.v[i], self.w[i], self.radius[i]);
            let (mut fi, mut ti) = (DVec3::ZERO, DVec3::ZERO);
            for p in self.start[i]..self.start[i + 1] {
                let j = self.j[p] as usize;
                let s = p - k0;
                let d = xi - self.x[j];
                let r2 = d.length_squared();
                let aj = self.radius[j];
                let aij = ai + aj;
                let reach = if L { aij * reach_factor } else { aij };
                let (mut fp, mut tip, mut tjp) = (DVec3::ZERO, DVec3::ZERO, DVec3::ZERO);
                let hk = if F { &mut hist[s] } else { &mut scratch };
                if r2 < reach * reach {
                    let r = r2.sqrt();
                    let n = if r > 1e-12 * aij {
                        d / r
                    } else {
                        tally.coincident += 1;
                        DVec3::X
                    };
                    let h = r - aij;
                    if C {
                        let cm = self.contact.as_ref().unwrap();
                        if h < 0.0 {
                            let co = cm.pair(ai, aj, self.mass[i], self.mass[j]);
                            let now = RelativeMotion {
                                v: vi - self.v[j],
                                w_arm: wi * ai + self.w[j] * aj,
                            };
                            let half = if F {
                                RelativeMotion {
                                    v: self.v_half[i] - self.v_half[j],
                                    w_arm: self.w_half[i] * ai + self.w_half[j] * aj,
                                }
                            } else {
                                now
                            };
                            let out =
                                contact::contact::<F>(&co, n, -h, now, half, ai, aj, self.dt, hk);
                            fp += out.force;
                            tip += out.torque_i;
                            tjp += out.torque_j;
                            tally.dissipated_contact += out.dissipated_normal;
                            tally.dissipated_friction += out.dissipated_tangential;
                            tally.elastic += out.elastic;
                            tally.contacts += 1;
                        } else if F && *hk != DVec3::ZERO {
                            self.forget(cm, i, j, hk, &mut tally);
                        }
                    }
                    if L && h < outer * aij && self.implicit_lub {
                        tally.lubricated_pairs += 1;
                    } else if L && h < outer * aij {
                        let factors = match self.uniform_lub {
                            Some(u) => u,
                            None => PairFactors::new(ai, aj)
                                .with_log_weight(self.lub.map_or(1.0, |l| l.log_weight())),
                        };
                        let r = PairResistance::new(&factors, eta, h, inner * aij, aij, n);
                        let out = lubrication::pair_with(&r, vi, self.v[j], wi, self.w[j]);
                        fp += out.force_i;
                        tip += out.torque_i;
                        tjp += out.torque_j;
                        tally.dissipated_lubrication += out.power * self.dt;
                        if self.mechanisms {
                            tally.dissipated_squeeze += r.squeeze(vi, self.v[j]) * self.dt;
                            tally.dissipated_film_rolling += r.rolling(wi, self.w[j]) * self.dt;
                        }
                        tally.lubricated_pairs += 1;
                    }
                } else if C && F && *hk != DVec3::ZERO {
                    self.forget(self.contact.as_ref().unwrap(), i, j, hk, &mut tally);
                }
                fi += fp;
                ti += tip;
                pf[s] = -fp;
                pt[s] = tjp;
            }
            f[k] = fi;
            t[k] = ti;
        }
        tally
    }

    /// A contact has opened: its stored tangential spring energy is lost.
    #[cold]
    fn forget(&self, cm: &ContactModel, i: usize, j: usize, hk: &mut DVec3, tally: &mut Tally) {
        let co = cm.pair(self.radius[i], self.radius[j], self.mass[i], self.mass[j]);
        tally.dissipated_friction += 0.5 * co.kt * hk.length_squared();
        *hk = DVec3::ZERO;
    }
}
