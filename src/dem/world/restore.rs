//! The world's dynamic state as a checkpoint saves it, and its restoration.

use super::World;
use crate::dem::ledger::{EnergyLedger, Tally};
use crate::dem::state;
use crate::dem::walls::Rotation;
use glam::DVec3;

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
    pub energy: EnergyLedger,
    pub elastic: f64,
    pub x: Vec<DVec3>,
    pub v: Vec<DVec3>,
    pub w: Vec<DVec3>,
    pub f: Vec<DVec3>,
    pub t: Vec<DVec3>,
    pub v_end: Vec<DVec3>,
    pub w_end: Vec<DVec3>,
    pub x_build: Vec<DVec3>,
    /// Each bead's skin at the last list build (empty: the scene's one skin for all).
    pub list_skins: Vec<f64>,
    pub pair_history: Vec<(u32, u32, DVec3)>,
    pub wall_history: Vec<DVec3>,
}

/// The tangential springs of the listed pairs that hold one: (slot i, slot j > i, the stretch
/// as bead i sees it).
pub type PairSprings = Vec<(u32, u32, DVec3)>;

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

impl World {
    /// The contacts' tangential springs: each listed pair's that holds one (slots i < j, the
    /// stretch as bead i sees it), and each bead's with each wall (bead i's at i × walls + w;
    /// empty without friction).
    pub fn springs(&self) -> (PairSprings, Vec<DVec3>) {
        (self.neighbours.histories(), self.wall_springs_dense())
    }

    /// The springs another engine kept, slots as [`World::springs`] gives them: the list is
    /// built afresh at the positions now, the beads kept in their slots, and takes them over.
    pub fn set_springs(
        &mut self,
        pairs: &[(u32, u32, DVec3)],
        walls: &[DVec3],
    ) -> Result<(), RestoreError> {
        if !self.effects.frictional() {
            return Ok(());
        }
        let nw = self.walls.len();
        if walls.len() != self.beads.len() * nw {
            return Err(RestoreError::Length {
                what: "wall springs",
                len: walls.len(),
                beads: self.beads.len(),
            });
        }
        self.lay_wall_springs_dense(walls);
        self.relist();
        self.take_pair_springs(pairs.iter().copied())
    }

    /// The neighbour list built afresh at the positions now, the beads kept in their slots and
    /// the pairs' springs cleared: the contacts of a world whose beads another engine stepped
    /// (whose list is as it was built before), to look at.
    pub fn relist(&mut self) {
        let reorder = std::mem::replace(&mut self.reorder, false);
        self.neighbours.hist.clear();
        self.rebuild_neighbours();
        self.reorder = reorder;
    }

    /// The list just built takes over the pairs' springs (each pair must be listed), and the
    /// per-pair buffers follow its size.
    fn take_pair_springs(
        &mut self,
        pairs: impl IntoIterator<Item = (u32, u32, DVec3)>,
    ) -> Result<(), RestoreError> {
        if self.effects.frictional() {
            for (i, j, u) in pairs {
                if !self.neighbours.set_history(i as usize, j as usize, u) {
                    let id = |k: u32| self.beads.id[k as usize];
                    return Err(RestoreError::History { i: id(i), j: id(j) });
                }
            }
        }
        let npairs = self.neighbours.pairs();
        self.pair_force.resize(npairs, DVec3::ZERO);
        self.pair_torque.resize(npairs, DVec3::ZERO);
        Ok(())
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
            energy: self.energy,
            elastic: self.last.elastic,
            x: b.x.clone(),
            v: b.v.clone(),
            w: b.w.clone(),
            f: b.f.clone(),
            t: b.t.clone(),
            v_end: self.v_end.clone(),
            w_end: self.w_end.clone(),
            x_build: self.neighbours.positions_at_build().to_vec(),
            list_skins: self.neighbours.skins.clone(),
            pair_history: self.neighbours.histories(),
            wall_history: self.wall_springs_dense(),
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
        self.energy = s.energy;
        self.beads.v = s.v;
        self.beads.w = s.w;
        self.v_end = s.v_end;
        self.w_end = s.w_end;
        // Saved springs that do not fit (none saved, other walls) leave this world's own.
        if self.effects.frictional() {
            self.lay_wall_springs_dense(&s.wall_history);
        }
        self.beads.x = s.x_build;
        // Only the saved histories count, not what this world's list carried.
        self.neighbours.hist.clear();
        // A state saved in another order (an older format, or saved without reordering) is
        // renumbered by this build; its positions and histories follow.
        if !s.list_skins.is_empty() && s.list_skins.len() != n {
            return Err(RestoreError::Length {
                what: "list skins",
                len: s.list_skins.len(),
                beads: n,
            });
        }
        let skins = std::mem::take(&mut s.list_skins);
        let histories = match self.rebuild_neighbours_with(Some(skins)) {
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
        self.take_pair_springs(histories)?;
        self.last = Tally {
            elastic: s.elastic,
            ..Tally::default()
        };
        Ok(())
    }
}
