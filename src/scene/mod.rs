//! The scene contract (scene.md): a TOML file naming everything a run computes. Parsing
//! refuses unknown keys and wrong types; validation refuses what cannot run (non-positive
//! sizes, NaN, overlapping beads, beads outside the walls, fills that do not fit, a time step
//! above the stability bound), naming the file, the key and the line.

mod check;
mod fill;
mod locate;
pub mod presets;
mod spec;
mod validate;

pub use check::check_report;
pub use fill::free_volume;
pub use spec::*;
use validate::Check;

use crate::dem::walls;
use crate::dem::{
    self, Beads, ContactMaterial, ContactModel, Drive, DtBound, Effects, LubricationModel,
    Numerics, Stiffness, Wall, World,
};
use crate::rng::SplitMix64;
use glam::DVec3;

/// Where a scene's text came from, for messages.
#[derive(Clone, Debug)]
pub struct SceneSource {
    /// A file path, or `preset NAME`.
    pub origin: String,
    pub text: String,
}

impl SceneSource {
    /// A file on disk, or a built-in preset of that name when no such file exists.
    pub fn resolve(name: &str) -> Result<Self, SceneError> {
        let path = std::path::Path::new(name);
        if path.is_file() {
            return match std::fs::read_to_string(path) {
                Ok(text) => Ok(Self {
                    origin: name.to_string(),
                    text,
                }),
                Err(e) => Err(SceneError::single(
                    name,
                    None,
                    None,
                    format!("cannot read: {e}"),
                )),
            };
        }
        if let Some(p) = presets::find(name) {
            return Ok(Self {
                origin: format!("preset {}", p.name),
                text: p.text.to_string(),
            });
        }
        let names: Vec<&str> = presets::ALL.iter().map(|p| p.name).collect();
        Err(SceneError::single(
            name,
            None,
            None,
            format!(
                "no such scene file or preset (presets: {})",
                names.join(", ")
            ),
        ))
    }
}

/// One thing wrong with a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Dotted key path, e.g. `effects.lubrication.viscosity`.
    pub key: Option<String>,
    /// 1-based line in the scene file, when known.
    pub line: Option<usize>,
    pub message: String,
}

/// A scene that cannot run, with every problem found: one line each, `origin:line: `key`: message`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}", self.lines())]
pub struct SceneError {
    pub origin: String,
    pub problems: Vec<Problem>,
}

impl SceneError {
    fn single(origin: &str, key: Option<&str>, line: Option<usize>, message: String) -> Self {
        Self {
            origin: origin.to_string(),
            problems: vec![Problem {
                key: key.map(str::to_string),
                line,
                message,
            }],
        }
    }

    fn lines(&self) -> String {
        use std::fmt::Write;
        let mut f = String::new();
        for (k, p) in self.problems.iter().enumerate() {
            if k > 0 {
                f.push('\n');
            }
            f.push_str(&self.origin);
            if let Some(l) = p.line {
                let _ = write!(f, ":{l}");
            }
            f.push_str(": ");
            if let Some(key) = &p.key {
                let _ = write!(f, "`{key}`: ");
            }
            f.push_str(&p.message);
        }
        f
    }
}

/// A `--set KEY.PATH=VALUE` that cannot be applied.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum OverrideError {
    #[error("--set `{0}`: expected KEY.PATH=VALUE")]
    NoValue(String),
    #[error("--set `{assignment}`: empty key in `{path}`")]
    EmptyKey { assignment: String, path: String },
    #[error("--set `{assignment}`: `{value}` is a value, not a table")]
    NotATable { assignment: String, value: String },
}

/// Why `--beads N` cannot scale a scene.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ScaleError {
    #[error("--beads needs a filled scene (beads.count), not a list of beads")]
    NotFilled,
    #[error("--beads must be at least 1")]
    Zero,
    #[error("--beads: the box needs geometry.min and geometry.max")]
    OpenBox,
    #[error("--beads: a scene with beads.region cannot be scaled; use --set beads.count")]
    Region,
    #[error("--beads needs a geometry (box, ls1 or drum) to scale")]
    NoGeometry,
}

/// [`load`], then scaled to `beads` when given (`--beads N`).
pub fn load_scaled(
    source: &SceneSource,
    overrides: &[String],
    beads: Option<usize>,
) -> Result<Scene, SceneError> {
    let mut sc = load(source, overrides)?;
    if let Some(n) = beads {
        sc.scale_to_beads(n)
            .map_err(|e| SceneError::single(&source.origin, None, None, e.to_string()))?;
    }
    Ok(sc)
}

/// Parses a scene, applying `--set key.path=value` overrides first.
pub fn load(source: &SceneSource, overrides: &[String]) -> Result<Scene, SceneError> {
    let origin = &source.origin;
    let text = &source.text;
    let mut table: toml::Table = toml::from_str(text).map_err(|e| toml_error(source, &e, false))?;
    for o in overrides {
        apply_override(&mut table, o)
            .map_err(|e| SceneError::single(origin, None, None, e.to_string()))?;
    }
    if let Some((key, what)) = first_non_finite(&toml::Value::Table(table.clone()), "") {
        let line = locate::line_of(text, &key);
        return Err(SceneError::single(
            origin,
            Some(&key),
            line,
            format!("{what} is not allowed"),
        ));
    }
    let scene: Scene = if overrides.is_empty() {
        toml::from_str(text).map_err(|e| toml_error(source, &e, false))?
    } else {
        table.try_into().map_err(|e| toml_error(source, &e, true))?
    };
    Ok(scene)
}

fn toml_error(source: &SceneSource, e: &toml::de::Error, overridden: bool) -> SceneError {
    // A span into the text only means something when the text itself was parsed.
    let line = e.span().filter(|_| !overridden).map(|s| {
        let at = s.start.min(source.text.len());
        source.text[..at].matches('\n').count() + 1
    });
    let key = line.and_then(|l| locate::key_of_line(&source.text, l));
    let mut msg = e.message().trim().to_string();
    if overridden {
        msg.push_str(" (after applying --set)");
    }
    SceneError::single(&source.origin, key.as_deref(), line, msg)
}

/// Sets the value at a dotted path, creating tables on the way. The value is parsed as TOML
/// (numbers, booleans, arrays, quoted strings) and taken as a bare string otherwise.
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), OverrideError> {
    let Some((path, raw)) = assignment.split_once('=') else {
        return Err(OverrideError::NoValue(assignment.into()));
    };
    let path = path.trim();
    let raw = raw.trim();
    let keys: Vec<&str> = path.split('.').collect();
    if keys.iter().any(|k| k.is_empty()) {
        return Err(OverrideError::EmptyKey {
            assignment: assignment.into(),
            path: path.into(),
        });
    }
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap(),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let mut cur = table;
    for (depth, k) in keys[..keys.len() - 1].iter().enumerate() {
        let entry = cur
            .entry(k.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => {
                return Err(OverrideError::NotATable {
                    assignment: assignment.into(),
                    value: keys[..=depth].join("."),
                })
            }
        };
    }
    cur.insert(keys[keys.len() - 1].to_string(), value);
    Ok(())
}

fn first_non_finite(v: &toml::Value, path: &str) -> Option<(String, &'static str)> {
    match v {
        toml::Value::Float(f) if f.is_nan() => Some((path.to_string(), "NaN")),
        toml::Value::Float(f) if f.is_infinite() => Some((path.to_string(), "an infinite value")),
        toml::Value::Table(t) => t.iter().find_map(|(k, v)| {
            let p = if path.is_empty() {
                k.clone()
            } else {
                format!("{path}.{k}")
            };
            first_non_finite(v, &p)
        }),
        toml::Value::Array(a) => a.iter().enumerate().find_map(|(i, v)| match v {
            toml::Value::Table(_) => first_non_finite(v, &format!("{path}[{i}]")),
            _ => first_non_finite(v, path),
        }),
        _ => None,
    }
}

/// The most beads a scene may hold.
pub const MAX_BEADS: f64 = 2e7;

/// The deepest head-on overlap, as a fraction of a diameter, that the fastest initial bead may
/// reach; faster scenes are refused.
pub const MAX_IMPACT_OVERLAP: f64 = 0.25;

impl LubricationSpec {
    /// The films the spec declares.
    pub fn model(&self) -> LubricationModel {
        LubricationModel {
            viscosity: self.viscosity,
            inner_cutoff: self.inner_cutoff,
            outer_cutoff: self.outer_cutoff,
            walls: self.walls,
            log_terms: self.log_terms,
        }
    }
}

/// A scene turned into a world, with what was decided on the way.
pub struct Built {
    pub world: World,
    /// The stability bounds of the declared effects.
    pub bounds: Vec<DtBound>,
    /// The bound that set the automatic time step (None for a user time step or no bound).
    pub dt_bound: Option<DtBound>,
    pub dt_auto: bool,
    /// Notes worth printing (e.g. an effect dropped because it does nothing).
    pub notes: Vec<String>,
    /// Seconds to settle under gravity with the rotating parts still before t = 0.
    pub settle: f64,
}

impl Scene {
    /// Validates the scene and builds its world. Nothing is stepped.
    pub fn build(&self, source: &SceneSource) -> Result<Built, SceneError> {
        let mut ck = Check::new(source);
        let mut notes = Vec::new();
        self.check_values(&mut ck);
        ck.done()?;
        let mut ck = Check::new(source);

        let numerics = self.numerics.resolve();
        let walls = self.walls();
        let beads = self.beads(&mut ck);
        ck.done()?;
        let mut ck = Check::new(source);
        if beads.is_empty() {
            return Err(Check::refusal(source, "beads", "the scene has no beads"));
        }
        self.check_placement(&mut ck, &beads, &walls, &numerics);
        ck.done()?;

        let uniform = beads
            .monodisperse()
            .then(|| (beads.radius[0], beads.mass[0]));
        let contact = self
            .effects
            .contact
            .then(|| ContactModel::with_walls(self.material_law(), self.wall_law(), uniform));
        let mut lubrication = self
            .effects
            .lubrication
            .as_ref()
            .map(LubricationSpec::model);
        if lubrication.is_some_and(|l| l.viscosity == 0.0) {
            lubrication = None;
            notes.push("lubrication dropped: viscosity is 0 (a dry run)".to_string());
        }
        // The fastest bead must not be able to drive through a contact: a head-on impact at
        // its speed (twice it between two such beads) overlaps by v √(m*/k); refused beyond a
        // quarter of a diameter, where a bead would pass a wall's surface before stopping.
        if let Some(cm) = &contact {
            let fastest = (0..beads.len())
                .max_by(|&i, &j| beads.v[i].length().total_cmp(&beads.v[j].length()));
            if let Some(i) = fastest {
                let (v, a, m) = (beads.v[i].length(), beads.radius[i], beads.mass[i]);
                let wall = v * (m / cm.coeffs_raw(a, m, true).kn).sqrt();
                let pair = if beads.len() > 1 {
                    2.0 * v * (0.5 * m / cm.coeffs_raw(0.5 * a, 0.5 * m, false).kn).sqrt()
                } else {
                    0.0
                };
                let depth = wall.max(pair) / (2.0 * a);
                if depth > MAX_IMPACT_OVERLAP {
                    let m = &self.material;
                    let advice = match m.youngs_modulus {
                        // Hooke rule: k ∝ E^{4/5} V_c^{2/5}, so the overlap goes as E^{-2/5} V_c^{-1/5}.
                        Some(e) => {
                            let at_v = depth * (m.characteristic_velocity / v).powf(0.2);
                            format!(
                                "material.characteristic_velocity = {v} and material.youngs_modulus ≥ {:.2e}",
                                e * (at_v / MAX_IMPACT_OVERLAP).powf(2.5)
                            )
                        }
                        None => format!(
                            "material.kn ≥ {:.3e}",
                            m.kn.unwrap_or(0.0) * (depth / MAX_IMPACT_OVERLAP).powi(2)
                        ),
                    };
                    let key = if self.beads.list.is_some() {
                        "beads.list"
                    } else {
                        "beads.velocity"
                    };
                    return Err(Check::refusal(
                        source,
                        key,
                        format!(
                            "bead {i} moves at {v} m/s: with these contacts a head-on impact at that speed \
                             would overlap by up to {:.0}% of a diameter (more than {:.0}%), and the bead \
                             could pass through a wall. Stiffen the contacts ({advice}), or slow the bead",
                            100.0 * depth,
                            100.0 * MAX_IMPACT_OVERLAP,
                        ),
                    ));
                }
            }
        }
        let effects = Effects {
            gravity: self.effects.gravity.map(DVec3::from_array),
            contact,
            friction: self.effects.friction && self.material.friction > 0.0,
            lubrication,
        };
        if self.effects.friction && self.material.friction == 0.0 {
            notes.push("friction dropped: material.friction is 0".to_string());
        }

        let drive = self.drive();
        let mut bounds = dem::stability_bounds(&beads, !walls.is_empty(), &effects, &numerics);
        bounds.extend(dem::stability::no_tunnelling_bound(
            &walls,
            drive.max_omega(),
            &beads,
        ));
        let tight = dem::tightest(&bounds);
        let (dt, dt_bound, dt_auto) = match (self.run.dt.clone(), tight) {
            (DtSpec::Word(ref w), _) if w != "auto" => {
                return Err(Check::refusal(
                    source,
                    "run.dt",
                    format!("expected a time step in seconds or \"auto\", got \"{w}\""),
                ));
            }
            (DtSpec::Word(_), Some(b)) => (b.dt(), Some(b), true),
            (DtSpec::Word(_), None) => (
                self.run.sample_every.min(self.run.duration) / 10.0,
                None,
                true,
            ),
            (DtSpec::Seconds(dt), b) => {
                let mut ck = Check::new(source);
                ck.positive("run.dt", dt);
                if let Some(b) = b {
                    if dt > b.dt() {
                        ck.fail(
                            "run.dt",
                            format!(
                                "{dt:e} s is above the stability bound {:.4e} s ({}); use dt = \"auto\" or a \
                                 smaller step",
                                b.dt(),
                                b.describe()
                            ),
                        );
                    }
                }
                ck.done()?;
                (dt, None, false)
            }
        };
        let mut world = World::new(beads, walls, effects, numerics, dt);
        world.drive = drive;
        Ok(Built {
            world,
            bounds,
            dt_bound,
            dt_auto,
            notes,
            settle: self.beads.settle,
        })
    }

    /// The drive of the rotating parts: the stirrer of a mill, or a drum's speed.
    pub fn drive(&self) -> Drive {
        let rpm = dem::drive::RAD_PER_S_PER_RPM;
        match (&self.stirrer, self.geometry.rpm) {
            (
                Some(StirrerSpec {
                    schedule: Some(steps),
                    ramp,
                    ..
                }),
                _,
            ) => {
                Drive::schedule(steps.iter().map(|s| (s[0], s[1] * rpm)).collect()).with_ramp(*ramp)
            }
            (
                Some(StirrerSpec {
                    rpm: Some(r), ramp, ..
                }),
                _,
            ) => Drive::constant(r * rpm).with_ramp(*ramp),
            (_, Some(r)) => Drive::constant(r * rpm),
            _ => Drive::default(),
        }
    }

    fn material_law(&self) -> ContactMaterial {
        let m = &self.material;
        let stiffness = match (m.youngs_modulus, m.kn) {
            (Some(e), _) => Stiffness::Hooke {
                youngs_modulus: e,
                poisson: m.poisson.unwrap_or(0.45),
                characteristic_velocity: m.characteristic_velocity,
            },
            (None, Some(kn)) => Stiffness::Fixed { kn },
            (None, None) => Stiffness::Fixed { kn: 0.0 },
        };
        let kt_ratio = match (m.kt, m.kn) {
            (Some(kt), Some(kn)) => kt / kn,
            _ => 2.0 / 7.0,
        };
        ContactMaterial {
            stiffness,
            kt_ratio,
            gamma_t_ratio: m.tangential_damping_ratio,
            restitution: m.restitution,
            friction: m.friction,
        }
    }

    /// The law of bead–wall contacts: the beads' material against a rigid wall, with what
    /// `[walls.material]` changes. A wall modulus acts in series with the beads' (Hertz), so
    /// it can only soften the contact; `kn` sets the stiffness directly.
    fn wall_law(&self) -> ContactMaterial {
        let mut law = self.material_law();
        let Some(w) = self.walls.as_ref().and_then(|w| w.material.as_ref()) else {
            return law;
        };
        match (w.youngs_modulus, w.kn, law.stiffness) {
            (
                Some(ew),
                _,
                Stiffness::Hooke {
                    youngs_modulus,
                    poisson,
                    characteristic_velocity,
                },
            ) => {
                let nw = w.poisson.unwrap_or(poisson);
                let y = 1.0 / ((1.0 - poisson * poisson) / youngs_modulus + (1.0 - nw * nw) / ew);
                // Y* = E/(1 − ν²) of the rule with ν = 0.
                law.stiffness = Stiffness::Hooke {
                    youngs_modulus: y,
                    poisson: 0.0,
                    characteristic_velocity,
                };
            }
            (_, Some(kn), _) => {
                law.stiffness = Stiffness::Fixed { kn };
                law.kt_ratio = 2.0 / 7.0;
            }
            _ => {}
        }
        if let Some(e) = w.restitution {
            law.restitution = e;
        }
        if let Some(mu) = w.friction {
            law.friction = mu;
        }
        law
    }

    /// The walls the geometry declares.
    pub fn walls(&self) -> Vec<Wall> {
        let g = &self.geometry;
        let mut w = match (g.kind, g.min, g.max) {
            (GeometryKind::Box, Some(lo), Some(hi)) => {
                Wall::boxed(DVec3::from_array(lo), DVec3::from_array(hi))
            }
            (GeometryKind::Ls1, _, _) => walls::ls1(g.scale.unwrap_or(1.0)),
            (GeometryKind::Drum, _, _) => match (g.radius, g.length) {
                (Some(r), Some(l)) => walls::drum(r, l),
                _ => Vec::new(),
            },
            _ => Vec::new(),
        };
        for p in &g.planes {
            w.push(Wall::plane(
                DVec3::from_array(p.point),
                DVec3::from_array(p.normal),
            ));
        }
        w
    }

    /// `--beads N`: the same scene with N beads at the same solid fraction and bead size,
    /// every length of the geometry scaled by (N / count)^(1/3) so the shape is kept. (To keep
    /// the geometry and change only the count, and so the fill, use `--set beads.count=N`.)
    pub fn scale_to_beads(&mut self, n: usize) -> Result<(), ScaleError> {
        let count = self.beads.count.ok_or(ScaleError::NotFilled)?;
        if n == 0 {
            return Err(ScaleError::Zero);
        }
        let k = (n as f64 / count as f64).cbrt();
        let g = &mut self.geometry;
        match g.kind {
            GeometryKind::Ls1 => g.scale = Some(g.scale.unwrap_or(1.0) * k),
            GeometryKind::Drum => {
                g.radius = g.radius.map(|r| r * k);
                g.length = g.length.map(|l| l * k);
            }
            GeometryKind::Box => {
                let (Some(lo), Some(hi)) = (g.min, g.max) else {
                    return Err(ScaleError::OpenBox);
                };
                g.max = Some(std::array::from_fn(|i| lo[i] + (hi[i] - lo[i]) * k));
                if self.beads.region.is_some() {
                    return Err(ScaleError::Region);
                }
            }
            GeometryKind::None => return Err(ScaleError::NoGeometry),
        }
        self.beads.count = Some(n);
        Ok(())
    }

    /// `run --analysis`: every analysis the scene allows (collision events, the regions of a
    /// chamber, the coarse-grained fields of a domain), unless its `[analysis]` asks for some.
    pub fn ask_every_analysis(&mut self) {
        let asks = |a: &AnalysisSpec| a.collisions || a.regions || a.coarse_grain.is_some();
        if self.analysis.as_ref().is_some_and(asks) {
            return;
        }
        let (regions, coarse) = (self.chamber().is_some(), self.domain().is_some());
        let a = self.analysis.get_or_insert_with(Default::default);
        a.collisions = true;
        a.regions = regions;
        a.coarse_grain = coarse.then(CoarseGrainSpec::default);
    }

    /// The cylindrical chamber along x (radius, length) of a mill or drum.
    pub fn chamber(&self) -> Option<(f64, f64)> {
        let g = &self.geometry;
        match g.kind {
            GeometryKind::Ls1 => {
                let s = g.scale.unwrap_or(1.0);
                Some((
                    walls::ls1_dims::CHAMBER_RADIUS * s,
                    walls::ls1_dims::LENGTH * s,
                ))
            }
            GeometryKind::Drum => Some((g.radius?, g.length?)),
            _ => None,
        }
    }

    /// The box the walls enclose (the fill region when the geometry has none).
    pub fn domain(&self) -> Option<(DVec3, DVec3)> {
        if let Some((r, l)) = self.chamber() {
            return Some((DVec3::new(0.0, -r, -r), DVec3::new(l, r, r)));
        }
        self.fill_region()
    }

    /// The analyses the scene asks for, resolved with their defaults (None: no `[analysis]`
    /// or nothing in it). The scene must have been validated.
    pub fn analysis_config(&self) -> Option<crate::analysis::Config> {
        let a = self.analysis.as_ref()?;
        let every = a.every.unwrap_or(self.run.sample_every);
        let regions = if a.regions {
            self.chamber()
                .map(|(radius, length)| crate::analysis::regions::Regions { radius, length })
        } else {
            None
        };
        let coarse = a.coarse_grain.as_ref().and_then(|c| self.slab(c));
        let config = crate::analysis::Config {
            collisions: a.collisions,
            regions,
            coarse_every: a
                .coarse_grain
                .as_ref()
                .and_then(|c| c.every)
                .unwrap_or(every),
            coarse,
            every,
            density: self.material.density,
        };
        (!config.names().is_empty()).then_some(config)
    }

    /// A coarse-graining slab normal to `axis` (0 = x, 1 = y, 2 = z) centred at `at`, with the
    /// width and cell of the scene's `[analysis.coarse_grain]` (or their defaults) and the
    /// given thickness (None: the scene's, or its default). None without a domain.
    pub fn slab_at(
        &self,
        axis: usize,
        at: f64,
        thickness: Option<f64>,
    ) -> Option<crate::analysis::coarse::Slab> {
        let base = self
            .analysis
            .as_ref()
            .and_then(|a| a.coarse_grain.clone())
            .unwrap_or_default();
        let spec = CoarseGrainSpec {
            plane: Some(["x", "y", "z"].get(axis)?.to_string()),
            at: Some(at),
            thickness: thickness.or(base.thickness),
            ..base
        };
        self.slab(&spec)
    }

    fn slab(&self, c: &CoarseGrainSpec) -> Option<crate::analysis::coarse::Slab> {
        let (lo, hi) = self.domain()?;
        let axis = match c.plane.as_deref().unwrap_or("x") {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return None,
        };
        let diameter = self
            .beads
            .diameter
            .or(self.beads.diameter_range.map(|r| 0.5 * (r[0] + r[1])))
            .or_else(|| self.beads.list.as_ref()?.first().map(|b| b.diameter))?;
        let width = c.width.unwrap_or(diameter);
        let paper = self.geometry.kind == GeometryKind::Ls1 && axis == 0;
        let s = self.geometry.scale.unwrap_or(1.0);
        let at = c.at.unwrap_or(if paper {
            0.102_25 * s
        } else {
            0.5 * (lo[axis] + hi[axis])
        });
        let thickness = c
            .thickness
            .unwrap_or(if paper { 0.0115 * s } else { 2.0 * width });
        let plane = match axis {
            0 => [1, 2],
            1 => [0, 2],
            _ => [0, 1],
        };
        Some(crate::analysis::coarse::Slab {
            axis,
            at,
            thickness,
            width,
            cell: c.cell.unwrap_or(0.5 * width),
            lo: plane.map(|k| lo[k]),
            hi: plane.map(|k| hi[k]),
        })
    }
}
