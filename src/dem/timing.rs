//! Cheap wall-clock counters for the named stages of a step.

use std::time::{Duration, Instant};

/// The stages of [`crate::dem::World::step`], in the order they run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Implicit films: collecting them and solving for the drift velocities (with implicit
    /// lubrication only), and their energy and torques after the kick.
    Films,
    /// First half kick and drift.
    Drift,
    /// Verlet-list check and rebuild.
    Neighbours,
    /// Bead–bead pairs: contact, friction and lubrication of each listed pair.
    Pairs,
    /// Sum of the pair forces onto the j side of each pair. Gather, walls, body forces and
    /// kick run as one pass over the beads; its wall time is shared out among the four in
    /// proportion to their summed per-chunk times.
    Gather,
    /// Bead–wall contact and lubrication.
    Walls,
    /// Gravity.
    BodyForces,
    /// Second half kick and the finiteness check.
    Kick,
}

impl Stage {
    pub const ALL: [Stage; Stage::COUNT] = [
        Stage::Films,
        Stage::Drift,
        Stage::Neighbours,
        Stage::Pairs,
        Stage::Gather,
        Stage::Walls,
        Stage::BodyForces,
        Stage::Kick,
    ];

    /// How many stages a step has.
    pub const COUNT: usize = 8;

    pub fn name(self) -> &'static str {
        match self {
            Stage::Films => "films",
            Stage::Drift => "drift",
            Stage::Neighbours => "neighbours",
            Stage::Pairs => "pairs",
            Stage::Gather => "gather",
            Stage::Walls => "walls",
            Stage::BodyForces => "body_forces",
            Stage::Kick => "kick",
        }
    }
}

/// Accumulated wall time per stage.
#[derive(Clone, Debug, Default)]
pub struct StageTimers {
    total: [Duration; Stage::COUNT],
}

impl StageTimers {
    #[inline]
    pub fn add(&mut self, stage: Stage, since: Instant) -> Instant {
        let now = Instant::now();
        self.total[stage as usize] += now - since;
        now
    }

    pub fn add_duration(&mut self, stage: Stage, d: Duration) {
        self.total[stage as usize] += d;
    }

    pub fn seconds(&self, stage: Stage) -> f64 {
        self.total[stage as usize].as_secs_f64()
    }

    pub fn total_seconds(&self) -> f64 {
        self.total.iter().map(|d| d.as_secs_f64()).sum()
    }

    pub fn reset(&mut self) {
        *self = Self::default();
    }
}
