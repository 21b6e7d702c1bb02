//! The TOML schema of a scene (scene.md). Unknown keys are refused everywhere.

use crate::dem::Numerics;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub name: String,
    /// One line shown by `beadmill presets`.
    #[serde(default)]
    pub description: String,
    pub run: RunSpec,
    pub material: MaterialSpec,
    #[serde(default)]
    pub effects: EffectsSpec,
    pub beads: BeadsSpec,
    #[serde(default)]
    pub geometry: GeometrySpec,
    #[serde(default)]
    pub numerics: NumericsSpec,
    /// The walls' own contact law; absent = the beads' material against a rigid wall.
    pub walls: Option<WallsSpec>,
    /// The stirrer of a mill (`geometry.kind = "ls1"`); absent = still.
    pub stirrer: Option<StirrerSpec>,
    /// Analyses of the run; absent = none computed.
    pub analysis: Option<AnalysisSpec>,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AnalysisSpec {
    /// Collision typology: energy by mode (impact, torsion, shearing, rolling).
    #[serde(default)]
    pub collisions: bool,
    /// Contacts per region (3 rings × 3 thirds); needs a cylindrical chamber.
    #[serde(default)]
    pub regions: bool,
    /// Gaussian coarse-grained fields on a slab.
    pub coarse_grain: Option<CoarseGrainSpec>,
    /// Simulated seconds between contact samples; default `run.sample_every`.
    pub every: Option<f64>,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CoarseGrainSpec {
    /// Gaussian width w, m (cut off at 3w); default one bead diameter.
    pub width: Option<f64>,
    /// Normal of the slab: "x", "y" or "z" (default "x").
    pub plane: Option<String>,
    /// Centre of the slab along its normal, m; default the paper's x = 102.25 mm (scaled
    /// with the mill), or the middle of the domain.
    pub at: Option<f64>,
    /// Slab thickness, m; default the paper's 11.5 mm (scaled), or 2w.
    pub thickness: Option<f64>,
    /// Simulated seconds between snapshots; default `analysis.every`.
    pub every: Option<f64>,
    /// Grid spacing in the plane, m; default w/2.
    pub cell: Option<f64>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StirrerSpec {
    /// Constant speed, rpm.
    pub rpm: Option<f64>,
    /// Steps of [time s, rpm], like the paper's ramp; replaces `rpm`.
    pub schedule: Option<Vec<[f64; 2]>>,
    /// Seconds over which the stirrer starts from rest, its speed rising linearly to `rpm` (or
    /// the schedule's); default 0 (full speed at once).
    #[serde(default)]
    pub ramp: f64,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// Simulated seconds.
    pub duration: f64,
    /// Seconds, or "auto".
    #[serde(default)]
    pub dt: DtSpec,
    /// Simulated seconds between samples.
    pub sample_every: f64,
    #[serde(default = "one")]
    pub seed: u64,
}

fn one() -> u64 {
    1
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum DtSpec {
    Seconds(f64),
    Word(String),
}

impl Default for DtSpec {
    fn default() -> Self {
        DtSpec::Word("auto".into())
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// kg/m³
    pub density: f64,
    /// Pa; with `poisson`, sets k_n by the hooke rule.
    pub youngs_modulus: Option<f64>,
    /// N/m, in place of `youngs_modulus`.
    pub kn: Option<f64>,
    /// N/m; default (2/7) k_n.
    pub kt: Option<f64>,
    pub poisson: Option<f64>,
    pub restitution: f64,
    /// Coulomb μ; 0 = frictionless.
    #[serde(default)]
    pub friction: f64,
    /// m/s, for the E → k_n rule. Default 1 m/s.
    #[serde(default = "unit")]
    pub characteristic_velocity: f64,
    /// γ_t / γ_n. Default 1.
    #[serde(default = "unit")]
    pub tangential_damping_ratio: f64,
}

fn unit() -> f64 {
    1.0
}

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct WallsSpec {
    pub material: Option<WallMaterialSpec>,
}

/// The walls' material: every key absent keeps the beads' value.
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct WallMaterialSpec {
    /// Pa; with `poisson`, the walls' modulus, in series with the beads' (Hertz): 1/Y* =
    /// (1 − ν²)/E + (1 − ν_w²)/E_w for bead–wall contacts.
    pub youngs_modulus: Option<f64>,
    pub poisson: Option<f64>,
    /// N/m: the bead–wall stiffness directly, in place of `youngs_modulus`.
    pub kn: Option<f64>,
    pub restitution: Option<f64>,
    /// Coulomb μ of bead–wall contacts.
    pub friction: Option<f64>,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EffectsSpec {
    /// m/s²; absent = no gravity.
    pub gravity: Option<[f64; 3]>,
    #[serde(default)]
    pub contact: bool,
    #[serde(default)]
    pub friction: bool,
    pub lubrication: Option<LubricationSpec>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LubricationSpec {
    /// Pa s.
    pub viscosity: f64,
    /// × (a_i + a_j).
    #[serde(default = "default_inner")]
    pub inner_cutoff: f64,
    /// × (a_i + a_j).
    #[serde(default = "default_outer")]
    pub outer_cutoff: f64,
    #[serde(default)]
    pub walls: bool,
    /// Keep the films' logarithmic terms (default true); false leaves the leading squeeze
    /// term alone.
    #[serde(default = "default_true")]
    pub log_terms: bool,
}

fn default_true() -> bool {
    true
}

fn default_inner() -> f64 {
    crate::dem::lubrication::DEFAULT_INNER_CUTOFF
}

fn default_outer() -> f64 {
    crate::dem::lubrication::DEFAULT_OUTER_CUTOFF
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BeadsSpec {
    pub diameter: Option<f64>,
    pub diameter_range: Option<[f64; 2]>,
    pub count: Option<usize>,
    pub solid_fraction: Option<f64>,
    /// Fill region; default: the box of the geometry.
    pub region: Option<RegionSpec>,
    /// Initial velocity of filled beads, m/s.
    #[serde(default)]
    pub velocity: [f64; 3],
    /// Seconds of settling under gravity with the rotating parts still, before t = 0.
    #[serde(default)]
    pub settle: f64,
    pub list: Option<Vec<BeadSpec>>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RegionSpec {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BeadSpec {
    pub position: [f64; 3],
    #[serde(default)]
    pub velocity: [f64; 3],
    #[serde(default)]
    pub angular_velocity: [f64; 3],
    pub diameter: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum GeometryKind {
    Box,
    /// The LS1-like mill of geometry.md: chamber, shaft and five perforated disks.
    Ls1,
    /// A horizontal drum along x whose shell and end plates rotate at `rpm`.
    Drum,
    #[default]
    None,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GeometrySpec {
    #[serde(default)]
    pub kind: GeometryKind,
    pub min: Option<[f64; 3]>,
    pub max: Option<[f64; 3]>,
    #[serde(default)]
    pub planes: Vec<PlaneSpec>,
    /// ls1: every length of the mill multiplied by this (default 1).
    pub scale: Option<f64>,
    /// drum: inner radius and length, m.
    pub radius: Option<f64>,
    pub length: Option<f64>,
    /// drum: speed, rpm.
    pub rpm: Option<f64>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneSpec {
    pub point: [f64; 3],
    /// Points into the domain.
    pub normal: [f64; 3],
}

/// Overrides of [`Numerics`]; absent keys keep the defaults.
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct NumericsSpec {
    pub steps_per_contact: Option<f64>,
    pub skin: Option<f64>,
    /// Each bead's skin grown with its speed (see `Numerics::skin_steps`; default 0: one skin).
    pub skin_steps: Option<f64>,
    pub lubrication_coordination: Option<f64>,
    pub max_initial_overlap: Option<f64>,
    /// "auto" (default), "explicit" or "implicit": how bead–bead lubrication is integrated.
    pub lubrication: Option<String>,
    /// Relative tolerance of the implicit films' solves (default 1e-4).
    pub film_tolerance: Option<f64>,
    /// Iteration limit of one implicit film solve (default 500).
    pub film_max_iterations: Option<u64>,
    /// Keep the beads in spatial order (default: from 4096 beads on).
    pub spatial_order: Option<bool>,
    /// "cpu" (default: the reference engine) or "gpu" (the wgpu compute stepper, `run`,
    /// `render` and `view`): what steps the beads.
    pub backend: Option<String>,
}

/// What steps a scene's beads (`numerics.backend`, and `--backend` on the command line).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// The CPU engine, the reference.
    Cpu,
    /// The wgpu compute stepper (docs/gpu.md): explicit films only.
    Gpu,
}

impl Backend {
    pub const ALL: [Backend; 2] = [Backend::Cpu, Backend::Gpu];

    /// As the scene spells it.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|b| b.name() == s)
    }
}

impl NumericsSpec {
    /// The engine asked for (the scene must have been validated).
    pub fn backend(&self) -> Backend {
        self.backend
            .as_deref()
            .and_then(Backend::parse)
            .unwrap_or(Backend::Cpu)
    }

    /// The numerics; on the GPU "auto" films are explicit (its implicit films are asked for by
    /// name).
    pub fn resolve(&self) -> Numerics {
        let d = Numerics::default();
        Numerics {
            steps_per_contact: self.steps_per_contact.unwrap_or(d.steps_per_contact),
            skin: self.skin.unwrap_or(d.skin),
            skin_steps: self.skin_steps.unwrap_or(d.skin_steps),
            lubrication_coordination: self
                .lubrication_coordination
                .unwrap_or(d.lubrication_coordination),
            max_initial_overlap: self.max_initial_overlap.unwrap_or(d.max_initial_overlap),
            lubrication: match (self.lubrication.as_deref(), self.backend()) {
                (Some("implicit"), _) => crate::dem::LubricationIntegrator::Implicit,
                (Some("explicit"), _) | (_, Backend::Gpu) => {
                    crate::dem::LubricationIntegrator::Explicit
                }
                _ => crate::dem::LubricationIntegrator::Auto,
            },
            film_tolerance: self.film_tolerance.unwrap_or(d.film_tolerance),
            film_max_iterations: self.film_max_iterations.unwrap_or(d.film_max_iterations),
            spatial_order: self.spatial_order,
        }
    }
}
