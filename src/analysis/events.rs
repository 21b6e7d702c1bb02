//! Collision events, detected at every step.
//!
//! A collision is one approach of two beads: it begins at the first step end at which their gap
//! is below the interaction range and ends at the first at which it is above it again. The
//! range is contact (gap < 0) in a dry scene; with lubrication it is the film's outer cut-off,
//! where the film's forces begin, so that a lubricated approach counts as a collision whether
//! or not the beads then touch. Solid contacts are tracked as events of their own beside it
//! (in a dry scene they are the collisions).
//!
//! Each collision is characterised once, at its onset: the mode energies of
//! [`super::typology`] from the velocities and spins at that step's end, and the region of the
//! point between the two surfaces. Its duration is known when it ends. Events are summed into
//! blocks of the analysis interval, so that any window of a run can be read afterwards without
//! keeping every event.
//!
//! The tracker keeps the pairs of the previous step as sorted keys and merges them with this
//! step's: a pass over the neighbour list and a sort per step, and nothing at all in a run
//! without collision or region analysis.

use super::regions::Regions;
use super::typology::{self, Body};
use super::{bin_of, BINS};
use crate::dem::World;
use serde::{Deserialize, Serialize};

/// Events of one region that began in one block.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RegionEvents {
    pub events: u64,
    /// Events whose largest mode energy is each mode (impact, torsion, shearing, rolling).
    pub dominant: [u64; 4],
    /// Mode energies at onset, summed, J.
    pub energy: [f64; 4],
    /// Of these events, those that have ended, and their durations summed, by dominant mode.
    pub ended: [u64; 4],
    pub duration: [f64; 4],
}

impl RegionEvents {
    pub fn add(&mut self, o: &RegionEvents) {
        self.events += o.events;
        for m in 0..4 {
            self.dominant[m] += o.dominant[m];
            self.energy[m] += o.energy[m];
            self.ended[m] += o.ended[m];
            self.duration[m] += o.duration[m];
        }
    }
}

/// What began in one block of time (t0, t1].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Block {
    pub t0: f64,
    pub t1: f64,
    /// Per region (index 0 holds everything when regions are not asked).
    pub regions: [RegionEvents; 9],
    /// Per mode, and for the sum of the modes (index 4), events by onset energy bin.
    #[serde(with = "spectra")]
    pub spectra: [[u64; BINS]; 5],
    /// Solid contacts that began (the same as the collisions in a dry scene).
    pub contacts: u64,
    /// The ledger's dissipation by mechanism, cumulative at t0 and at t1, J
    /// ([`crate::dem::EnergyLedger::by_mechanism`]).
    pub ledger0: [f64; 5],
    pub ledger1: [f64; 5],
}

impl Block {
    fn new(t0: f64, ledger: [f64; 5]) -> Self {
        Self {
            t0,
            t1: t0,
            regions: [RegionEvents::default(); 9],
            spectra: [[0; BINS]; 5],
            contacts: 0,
            ledger0: ledger,
            ledger1: ledger,
        }
    }
}

/// The block of an event that was under way when the tracking began.
const NONE: u32 = u32::MAX;

/// An event under way: its pair key, onset, block, dominant mode and region.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
struct Active {
    key: u64,
    t0: f64,
    block: u32,
    mode: u8,
    region: u8,
}

/// The pairs in range at the last step, sorted by key (all that an interrupted run saves of
/// it; the rest is the step's scratch).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct Tracker {
    active: Vec<Active>,
    #[serde(skip)]
    next: Vec<Active>,
    #[serde(skip)]
    now: Vec<u64>,
    /// Of the last step: indices into `active` of the events that began, and the events that
    /// ended with their durations.
    #[serde(skip)]
    fresh: Vec<usize>,
    #[serde(skip)]
    gone: Vec<(Active, f64)>,
}

impl Tracker {
    /// Merges this step's pairs (within `gap`) with the last step's: new pairs are listed in
    /// `fresh` (their mode and region still to be set), pairs gone in `gone`.
    fn step(&mut self, world: &World, gap: f64, block: u32) {
        let t = world.time;
        self.now.clear();
        let now = &mut self.now;
        // Keyed by bead ids: slots may change from one step to the next.
        let id = &world.beads.id;
        world.for_each_pair_within(gap, |i, j| {
            let (a, b) = (id[i].min(id[j]), id[i].max(id[j]));
            now.push(((a as u64) << 32) | b as u64)
        });
        self.now.sort_unstable();
        self.next.clear();
        self.fresh.clear();
        self.gone.clear();
        let (mut a, old) = (0, &self.active);
        for &key in &self.now {
            while a < old.len() && old[a].key < key {
                self.gone.push((old[a], t - old[a].t0));
                a += 1;
            }
            if a < old.len() && old[a].key == key {
                self.next.push(old[a]);
                a += 1;
            } else {
                self.fresh.push(self.next.len());
                self.next.push(Active {
                    key,
                    t0: t,
                    block,
                    mode: 0,
                    region: 0,
                });
            }
        }
        for e in &old[a..] {
            self.gone.push((*e, t - e.t0));
        }
        std::mem::swap(&mut self.active, &mut self.next);
    }

    /// Characterises the events that began (`onset` gives the mode and region of the pair of
    /// bead ids (i, j))
    /// and adds the durations of those that ended to the blocks they began in.
    fn settle(
        &mut self,
        blocks: &mut [Block],
        mut onset: impl FnMut(&mut Block, usize, usize) -> (u8, u8),
    ) {
        let k = blocks.len() - 1;
        for &f in &self.fresh {
            let e = &mut self.active[f];
            let (i, j) = ((e.key >> 32) as usize, (e.key & 0xffff_ffff) as usize);
            (e.mode, e.region) = onset(&mut blocks[k], i, j);
        }
        for (e, d) in self.gone.iter().filter(|(e, _)| e.block != NONE) {
            let r = &mut blocks[e.block as usize].regions[e.region as usize];
            r.ended[e.mode as usize] += 1;
            r.duration[e.mode as usize] += d;
        }
    }
}

/// The collision and contact events of a run, in blocks of `every` simulated seconds.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Events {
    every: f64,
    regions: Option<Regions>,
    collisions: Tracker,
    contacts: Tracker,
    pub blocks: Vec<Block>,
    /// As last seen: the interaction range of a collision (the film's outer cut-off,
    /// × (a_i + a_j)), None for contact; whether the ledger split the films by mechanism.
    pub film: Option<f64>,
    pub mechanisms: bool,
}

impl Events {
    pub fn new(every: f64, regions: Option<Regions>) -> Self {
        Self {
            every,
            regions,
            collisions: Tracker::default(),
            contacts: Tracker::default(),
            blocks: Vec::new(),
            film: None,
            mechanisms: false,
        }
    }

    /// Takes the events of the step that has just ended (call after every step).
    pub fn observe(&mut self, world: &World) {
        let t = world.time;
        let ledger = world.energy.by_mechanism();
        let tol = 1e-9 * world.dt;
        let first = self.blocks.is_empty();
        match self.blocks.last() {
            None => self.blocks.push(Block::new(t, ledger)),
            Some(b) if t > b.t0 + self.every + tol => {
                let (start, led) = (b.t1, b.ledger1);
                self.blocks.push(Block::new(start, led));
            }
            _ => {}
        }
        let k = self.blocks.len() - 1;
        let regions = self.regions;
        let body = |id: usize| Body::of(&world.beads, world.slot_of(id));
        let film = world.effects.lubrication.map(|l| l.outer_cutoff);
        self.film = film;
        self.mechanisms = world.tracks_mechanisms();
        if first {
            // What touches at the start began before it: tracked to its end, not counted.
            self.contacts.step(world, 0.0, NONE);
            if let Some(gap) = film {
                self.collisions.step(world, gap, NONE);
            }
            return;
        }
        self.contacts.step(world, 0.0, k as u32);
        self.blocks[k].contacts += self.contacts.fresh.len() as u64;
        match film {
            // wet: the contacts are only counted, the collisions are the films' events
            Some(gap) => {
                self.collisions.step(world, gap, k as u32);
                self.collisions.settle(&mut self.blocks, |blk, i, j| {
                    tally_onset(blk, regions.as_ref(), &body(i), &body(j))
                });
            }
            None => {
                self.contacts.settle(&mut self.blocks, |blk, i, j| {
                    tally_onset(blk, regions.as_ref(), &body(i), &body(j))
                });
            }
        }
        let last = &mut self.blocks[k];
        last.t1 = t;
        last.ledger1 = ledger;
    }
}

/// The region of the point midway between the surfaces of `p` and `q` (0 without regions).
pub fn region_of(regions: Option<&Regions>, p: &Body, q: &Body) -> u8 {
    let d = q.x - p.x;
    let r = d.length().max(1e-300);
    // the surfaces along the line of centres are at p.x + a_p n and q.x − a_q n
    let at = p.x + d * ((p.radius + 0.5 * (r - p.radius - q.radius)) / r);
    regions.map_or(0, |g| g.index(at)) as u8
}

/// Adds an onset to `block`; returns its dominant mode and region.
fn tally_onset(block: &mut Block, regions: Option<&Regions>, p: &Body, q: &Body) -> (u8, u8) {
    let modes = typology::decompose(p, q);
    let region = region_of(regions, p, q);
    let mode = modes.dominant();
    let r = &mut block.regions[region as usize];
    r.events += 1;
    r.dominant[mode] += 1;
    for m in 0..4 {
        r.energy[m] += modes.total(m);
        if let Some(k) = bin_of(modes.total(m)) {
            block.spectra[m][k] += 1;
        }
    }
    if let Some(k) = bin_of(modes.sum()) {
        block.spectra[4][k] += 1;
    }
    (mode as u8, region)
}

/// The spectra as lists (serde's arrays stop at 32 elements).
mod spectra {
    use super::BINS;
    use serde::{de::Error, Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[[u64; BINS]; 5], s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .map(|r| r.to_vec())
            .collect::<Vec<_>>()
            .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[[u64; BINS]; 5], D::Error> {
        let rows = Vec::<Vec<u64>>::deserialize(d)?;
        let mut out = [[0; BINS]; 5];
        if rows.len() != 5 || rows.iter().any(|r| r.len() != BINS) {
            return Err(D::Error::custom(format!(
                "spectra: expected 5 rows of {BINS} bins"
            )));
        }
        for (o, r) in out.iter_mut().zip(&rows) {
            o.copy_from_slice(r);
        }
        Ok(out)
    }
}
