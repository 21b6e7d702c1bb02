//! `summary.json`: what a run did and measured, written by `run` and read back by the studies
//! (sweep, calibrate, tradeoff), `report` and the tests. Field names carry their SI unit.

use super::ReadError;
use crate::analysis::Results;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Wall time of one stage and its share of the step.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StageTime {
    pub stage: String,
    pub seconds: f64,
    pub share: f64,
    /// The effects this stage computes.
    pub effects: Vec<String>,
    /// Where the stage's time went, where it says (the implicit films: `build`, `passes`,
    /// `gather`, `updates` and the `rest`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub parts: Vec<StagePart>,
}

/// Wall time of a part of a stage and its share of the stage.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StagePart {
    pub part: String,
    pub seconds: f64,
    pub share: f64,
}

/// `summary.json`. Field names carry their SI unit (`_Nm`, `_W`, `_J`) as the contract spells them.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct Summary {
    pub scene: String,
    pub origin: String,
    pub beads: usize,
    pub steps: u64,
    pub dt: f64,
    pub dt_auto: bool,
    pub dt_bound: Option<String>,
    pub simulated_time: f64,
    pub wall_time_s: f64,
    pub particle_steps_per_s: f64,
    pub threads: usize,
    /// What stepped the beads: "cpu", or "gpu: " and the device (`numerics.backend`).
    #[serde(default = "cpu")]
    pub backend: String,
    pub effects: Vec<String>,
    /// Final speed of the rotating walls, rpm (0 without any).
    pub rpm: f64,
    /// False when a guard stopped the run (`stopped_by` says which and why): the samples up
    /// to the last good one are kept, beads.csv is not written.
    pub completed: bool,
    pub stopped_by: Option<String>,
    /// [t0, t1] of the window the means are taken over: from the last change of speed, less
    /// the initial transient (see `analysis::steady`); null without a turning stirrer.
    pub steady_window: Option<[f64; 2]>,
    /// Stirrer revolutions in that window.
    pub window_revolutions: Option<f64>,
    /// Mean torque the motor supplies over the window, N m, and its standard error.
    pub stirrer_torque_Nm: Option<f64>,
    pub stirrer_torque_se_Nm: Option<f64>,
    /// Mean power the stirrer draws over the window (its work over the window's duration), W,
    /// and its standard error (blocking).
    pub stirrer_power_W: Option<f64>,
    pub stirrer_power_se_W: Option<f64>,
    /// Whether the window's two halves agree within twice their combined standard error;
    /// the difference of their mean powers (second − first) and its standard error.
    pub steady: Option<bool>,
    pub power_drift_W: Option<f64>,
    pub power_drift_se_W: Option<f64>,
    /// Over the window when there is one, else over the whole run.
    pub energy_balance_error: f64,
    /// Over the whole run.
    pub energy_balance_error_run: f64,
    /// Seconds of settling before t = 0 (rotating parts still).
    pub settled_s: f64,
    pub kinetic_energy_J: f64,
    pub dissipated_contact_J: f64,
    pub dissipated_friction_J: f64,
    pub dissipated_lubrication_J: f64,
    pub work_walls_J: f64,
    pub neighbour_pairs: usize,
    pub neighbour_builds: u64,
    pub guards: Guards,
    pub stages: Vec<StageTime>,
    /// The analyses of `[analysis]` over the steady window (the whole run without one).
    pub analysis: Option<Results>,
    /// Files the analyses wrote.
    pub analysis_files: Vec<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Guards {
    pub coincident_centres: u64,
    /// Bead–wall pairs found with the bead's centre inside the wall's material, checked every
    /// step (the first stops the run: 0 in every completed run).
    pub beads_in_walls: u64,
    /// Most beads found outside the walls (centre in solid material or beyond the chamber)
    /// at any sample.
    pub escaped_beads_max: usize,
    /// Deepest overlap seen at any sample, as a fraction of the bead diameter.
    pub max_overlap: f64,
    /// Samples at which some overlap exceeded [`OVERLAP_WARNING`] of a diameter.
    pub deep_overlap_samples: usize,
    /// Fastest bead seen at any sample, m/s.
    pub max_speed: f64,
    /// Samples at which some bead was faster than `speed_cap`.
    pub fast_samples: usize,
    /// The speed cap: 10 × the fastest wall surface or initial bead speed, at least 10 m/s.
    pub speed_cap: f64,
    /// "explicit" or "implicit": how the bead–bead lubrication was integrated.
    pub lubrication_integrator: Option<String>,
    /// Implicit films: the linear solves (two a step), their mean and largest iteration
    /// counts, and the solves stopped at `numerics.film_max_iterations` (0 in a sound run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub film_solves: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub film_iterations_mean: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub film_iterations_max: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub film_solves_unconverged: Option<u64>,
}

fn cpu() -> String {
    "cpu".into()
}

impl Summary {
    /// `DIR/summary.json`; an error names the file and what is wrong (missing, not JSON, or a
    /// field missing or of the wrong type, as from an older beadmill).
    pub fn read(dir: &Path) -> Result<Summary, ReadError> {
        let path = dir.join("summary.json");
        let text = std::fs::read_to_string(&path).map_err(ReadError::io(&path))?;
        serde_json::from_str(&text).map_err(|source| ReadError::Summary { path, source })
    }
}
