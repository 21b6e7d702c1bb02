//! The scene contract (scene.md): a TOML file naming everything a run computes. Parsing
//! refuses unknown keys and wrong types; validation refuses what cannot run (non-positive
//! sizes, NaN, overlapping beads, beads outside the walls, fills that do not fit, a time step
//! above the stability bound), naming the file, the key and the line.

mod check;
mod locate;
pub mod presets;
mod spec;

pub use check::check_report;
pub use spec::*;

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

struct Check<'a> {
    source: &'a SceneSource,
    problems: Vec<Problem>,
}

impl<'a> Check<'a> {
    fn new(source: &'a SceneSource) -> Self {
        Check {
            source,
            problems: Vec::new(),
        }
    }

    /// The error of a scene refused for one reason.
    fn refusal(source: &SceneSource, key: &str, message: impl Into<String>) -> SceneError {
        let mut ck = Check::new(source);
        ck.fail(key, message);
        ck.problems_err()
    }

    fn fail(&mut self, key: &str, message: impl Into<String>) {
        let line = locate::line_of(&self.source.text, key);
        self.problems.push(Problem {
            key: Some(key.to_string()),
            line,
            message: message.into(),
        });
    }

    fn positive(&mut self, key: &str, v: f64) {
        if v <= 0.0 {
            self.fail(key, format!("must be positive, got {v}"));
        }
    }

    fn done(self) -> Result<(), SceneError> {
        if self.problems.is_empty() {
            Ok(())
        } else {
            Err(SceneError {
                origin: self.source.origin.clone(),
                problems: self.problems,
            })
        }
    }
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
        let mut lubrication = self.effects.lubrication.as_ref().map(|l| LubricationModel {
            viscosity: l.viscosity,
            inner_cutoff: l.inner_cutoff,
            outer_cutoff: l.outer_cutoff,
            walls: l.walls,
            log_terms: l.log_terms,
        });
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

    fn check_values(&self, ck: &mut Check) {
        self.check_analysis(ck);
        ck.positive("run.duration", self.run.duration);
        ck.positive("run.sample_every", self.run.sample_every);
        let m = &self.material;
        ck.positive("material.density", m.density);
        match (m.youngs_modulus, m.kn) {
            (Some(_), Some(_)) => {
                ck.fail("material.kn", "give either youngs_modulus or kn, not both")
            }
            (None, None) if self.effects.contact => ck.fail(
                "material",
                "contact needs youngs_modulus (with poisson) or kn",
            ),
            (Some(e), None) => {
                ck.positive("material.youngs_modulus", e);
                match m.poisson {
                    None => ck.fail("material.poisson", "youngs_modulus needs poisson"),
                    Some(p) if !(p > -1.0 && p < 0.5) => {
                        ck.fail("material.poisson", format!("must be in (-1, 0.5), got {p}"))
                    }
                    _ => {}
                }
                ck.positive(
                    "material.characteristic_velocity",
                    m.characteristic_velocity,
                );
            }
            (None, Some(kn)) => ck.positive("material.kn", kn),
            _ => {}
        }
        if let Some(kt) = m.kt {
            ck.positive("material.kt", kt);
        }
        if !(m.restitution >= dem::contact::MIN_RESTITUTION && m.restitution <= 1.0) {
            ck.fail(
                "material.restitution",
                format!(
                    "must be in [{}, 1], got {}",
                    dem::contact::MIN_RESTITUTION,
                    m.restitution
                ),
            );
        }
        if m.friction < 0.0 {
            ck.fail(
                "material.friction",
                format!("must be ≥ 0, got {}", m.friction),
            );
        }
        if self.effects.friction && !self.effects.contact {
            ck.fail("effects.friction", "friction needs contact = true");
        }
        if let Some(w) = self.walls.as_ref().and_then(|w| w.material.as_ref()) {
            match (w.youngs_modulus, w.kn) {
                (Some(_), Some(_)) => ck.fail(
                    "walls.material.kn",
                    "give either youngs_modulus or kn, not both",
                ),
                (Some(e), None) => {
                    ck.positive("walls.material.youngs_modulus", e);
                    if m.youngs_modulus.is_none() {
                        ck.fail(
                            "walls.material.youngs_modulus",
                            "acts in series with the beads' modulus, which material.kn does not \
                             give: set walls.material.kn instead",
                        );
                    }
                }
                (None, Some(kn)) => ck.positive("walls.material.kn", kn),
                (None, None) => {}
            }
            if let Some(p) = w.poisson {
                if !(p > -1.0 && p < 0.5) {
                    ck.fail(
                        "walls.material.poisson",
                        format!("must be in (-1, 0.5), got {p}"),
                    );
                }
            }
            if let Some(e) = w.restitution {
                if !(dem::contact::MIN_RESTITUTION..=1.0).contains(&e) {
                    ck.fail(
                        "walls.material.restitution",
                        format!("must be in [{}, 1], got {e}", dem::contact::MIN_RESTITUTION),
                    );
                }
            }
            if let Some(mu) = w.friction {
                if mu < 0.0 {
                    ck.fail("walls.material.friction", format!("must be ≥ 0, got {mu}"));
                }
            }
        }
        if let Some(l) = &self.effects.lubrication {
            if l.viscosity < 0.0 {
                ck.fail(
                    "effects.lubrication.viscosity",
                    format!("must be ≥ 0, got {}", l.viscosity),
                );
            }
            ck.positive("effects.lubrication.inner_cutoff", l.inner_cutoff);
            if !(l.outer_cutoff > l.inner_cutoff && l.outer_cutoff < 0.5) {
                ck.fail(
                    "effects.lubrication.outer_cutoff",
                    format!(
                        "must lie between inner_cutoff ({}) and 0.5 (where the near-contact forms \
                         lose meaning), got {}",
                        l.inner_cutoff, l.outer_cutoff
                    ),
                );
            }
        }
        if let Some(g) = &self.geometry.min.zip(self.geometry.max) {
            for k in 0..3 {
                if g.1[k] <= g.0[k] {
                    ck.fail(
                        "geometry.max",
                        format!("must exceed geometry.min on every axis (axis {k})"),
                    );
                }
            }
        }
        if self.geometry.kind == GeometryKind::Box
            && (self.geometry.min.is_none() || self.geometry.max.is_none())
        {
            ck.fail(
                "geometry",
                "kind = \"box\" needs min = [x, y, z] and max = [x, y, z]",
            );
        }
        for (k, p) in self.geometry.planes.iter().enumerate() {
            if DVec3::from_array(p.normal).length() == 0.0 {
                ck.fail(&format!("geometry.planes[{k}].normal"), "must not be zero");
            }
        }
        self.check_geometry(ck);
        let b = &self.beads;
        if b.settle < 0.0 {
            ck.fail("beads.settle", format!("must be ≥ 0, got {}", b.settle));
        }
        match (&b.list, b.diameter, b.diameter_range) {
            (Some(_), _, _) => {
                if b.count.is_some() || b.solid_fraction.is_some() {
                    ck.fail(
                        "beads.list",
                        "give either a list of beads or a fill (count / solid_fraction), not both",
                    );
                }
            }
            (None, Some(_), Some(_)) => ck.fail(
                "beads.diameter_range",
                "give either diameter or diameter_range",
            ),
            (None, None, None) => ck.fail(
                "beads",
                "give diameter (or diameter_range) and count (or solid_fraction), or a list",
            ),
            (None, Some(d), None) => ck.positive("beads.diameter", d),
            (None, None, Some([lo, hi])) => {
                ck.positive("beads.diameter_range", lo);
                if hi < lo {
                    ck.fail("beads.diameter_range", "must be [smallest, largest]");
                }
            }
        }
        if b.list.is_none() {
            match (b.count, b.solid_fraction) {
                (Some(_), Some(_)) => ck.fail(
                    "beads.solid_fraction",
                    "give either count or solid_fraction",
                ),
                (None, None) => ck.fail("beads", "a fill needs count or solid_fraction"),
                (Some(0), _) => ck.fail("beads.count", "must be positive"),
                (_, Some(f)) if !(f > 0.0 && f < 0.74) => ck.fail(
                    "beads.solid_fraction",
                    format!("must be in (0, 0.74), got {f}"),
                ),
                _ => {}
            }
        }
        for (k, bead) in b.list.iter().flatten().enumerate() {
            ck.positive(&format!("beads.list[{k}].diameter"), bead.diameter);
        }
        if let Some(r) = &b.region {
            for k in 0..3 {
                if r.max[k] <= r.min[k] {
                    ck.fail(
                        "beads.region.max",
                        format!("must exceed beads.region.min on every axis (axis {k})"),
                    );
                }
            }
        }
        let n = &self.numerics;
        for (key, v) in [
            ("numerics.steps_per_contact", n.steps_per_contact),
            ("numerics.skin", n.skin),
            (
                "numerics.lubrication_coordination",
                n.lubrication_coordination,
            ),
            ("numerics.max_initial_overlap", n.max_initial_overlap),
            ("numerics.film_tolerance", n.film_tolerance),
        ] {
            if let Some(v) = v {
                ck.positive(key, v);
            }
        }
        if n.film_max_iterations == Some(0) {
            ck.fail("numerics.film_max_iterations", "must be at least 1");
        }
        if let Some(m) = &n.lubrication {
            if !["auto", "explicit", "implicit"].contains(&m.as_str()) {
                ck.fail(
                    "numerics.lubrication",
                    format!("expected \"auto\", \"explicit\" or \"implicit\", got \"{m}\""),
                );
            }
        }
    }

    /// Keys that belong to another kind of geometry, and the stirrer's speeds.
    fn check_geometry(&self, ck: &mut Check) {
        let g = &self.geometry;
        let kind = match g.kind {
            GeometryKind::Box => "box",
            GeometryKind::Ls1 => "ls1",
            GeometryKind::Drum => "drum",
            GeometryKind::None => "none",
        };
        let foreign = |key: &str, present: bool, owner: &str, ck: &mut Check| {
            if present && kind != owner {
                ck.fail(
                    &format!("geometry.{key}"),
                    format!("belongs to kind = \"{owner}\", not \"{kind}\""),
                );
            }
        };
        foreign("min", g.min.is_some(), "box", ck);
        foreign("max", g.max.is_some(), "box", ck);
        foreign("scale", g.scale.is_some(), "ls1", ck);
        foreign("radius", g.radius.is_some(), "drum", ck);
        foreign("length", g.length.is_some(), "drum", ck);
        foreign("rpm", g.rpm.is_some(), "drum", ck);
        if let Some(s) = g.scale {
            ck.positive("geometry.scale", s);
        }
        if g.kind == GeometryKind::Drum {
            match (g.radius, g.length) {
                (Some(r), Some(l)) => {
                    ck.positive("geometry.radius", r);
                    ck.positive("geometry.length", l);
                }
                _ => ck.fail("geometry", "kind = \"drum\" needs radius and length"),
            }
        }
        if let Some(st) = &self.stirrer {
            if g.kind != GeometryKind::Ls1 {
                ck.fail(
                    "stirrer",
                    format!(
                        "only a mill (kind = \"ls1\") has a stirrer; this geometry is \"{kind}\""
                    ),
                );
            }
            match (&st.rpm, &st.schedule) {
                (Some(_), Some(_)) => ck.fail("stirrer.schedule", "give either rpm or schedule"),
                (None, Some(steps)) => {
                    if steps.is_empty() {
                        ck.fail("stirrer.schedule", "needs at least one [time, rpm] step");
                    }
                    if steps.windows(2).any(|w| w[1][0] < w[0][0])
                        || steps.iter().any(|s| s[0] < 0.0)
                    {
                        ck.fail(
                            "stirrer.schedule",
                            "times must be ≥ 0 and in increasing order",
                        );
                    }
                }
                _ => {}
            }
            if st.ramp.is_nan() || st.ramp < 0.0 {
                ck.fail("stirrer.ramp", format!("must be ≥ 0 s, got {}", st.ramp));
            }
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

    /// The beads: the explicit list, or a fill of the region on a jittered lattice.
    fn beads(&self, ck: &mut Check) -> Beads {
        let spec = &self.beads;
        let rho = self.material.density;
        let mut beads = Beads::default();
        if let Some(list) = &spec.list {
            for b in list {
                beads.push(
                    DVec3::from_array(b.position),
                    DVec3::from_array(b.velocity),
                    DVec3::from_array(b.angular_velocity),
                    b.diameter,
                    rho,
                );
            }
            return beads;
        }
        let walls = self.walls();
        let Some(region) = self.fill_region() else {
            ck.fail(
                "beads.region",
                "a fill in this geometry needs region = { min = [..], max = [..] }",
            );
            return beads;
        };
        let (dmin, dmax) = match (spec.diameter, spec.diameter_range) {
            (Some(d), _) => (d, d),
            (None, Some([a, b])) => (a, b),
            _ => return beads,
        };
        let count = match (spec.count, spec.solid_fraction) {
            (Some(c), _) => c,
            (None, Some(phi)) => {
                let dm = 0.5 * (dmin + dmax);
                let vb = std::f64::consts::PI / 6.0 * dm * dm * dm;
                (phi * free_volume(&walls, region) / vb).round() as usize
            }
            _ => return beads,
        };
        // A cubic lattice for boxes (a loose pour), a face-centred one for mills and drums
        // (dense enough for 43% of the free volume); spacing: the largest diameter plus room
        // for the jitter.
        let fcc = matches!(self.geometry.kind, GeometryKind::Ls1 | GeometryKind::Drum);
        let s = dmax * if fcc { 1.01 } else { 1.05 };
        let ext = region.1 - region.0;
        let lattice = ext.x * ext.y * ext.z / (s * s * s) * if fcc { 1.42 } else { 1.0 };
        if count as f64 > MAX_BEADS || lattice.is_nan() || lattice > 4.0 * MAX_BEADS {
            let key = if spec.count.is_some() {
                "beads.count"
            } else {
                "beads.solid_fraction"
            };
            ck.fail(
                key,
                format!(
                    "the fill asks for {count} beads in a region of room for about {lattice:.3e}: beyond \
                     beadmill's limit of {MAX_BEADS:.0e} beads per scene (check the sizes and units)"
                ),
            );
            return beads;
        }
        let sites = lattice_sites(region, s, fcc, 0.5 * dmax, &walls);
        if count > sites.len() {
            let key = if spec.count.is_some() {
                "beads.count"
            } else {
                "beads.solid_fraction"
            };
            let ext = region.1 - region.0;
            ck.fail(
                key,
                format!(
                    "{count} beads cannot fit: the fill region {:.4} × {:.4} × {:.4} m holds at most {} \
                     beads of {dmax} m on a lattice of spacing {s:.4e} m",
                    ext.x,
                    ext.y,
                    ext.z,
                    sites.len()
                ),
            );
            return beads;
        }
        let mut rng = SplitMix64::new(self.run.seed);
        let v0 = DVec3::from_array(spec.velocity);
        // Jitter that keeps every pair apart: per axis (s − d)/2 on a cubic lattice, and
        // (s − d)/(2√3) on a face-centred one, whose neighbours lie along face diagonals.
        let jit_factor = if fcc { 0.5 / 3f64.sqrt() } else { 0.5 };
        for &(c, clearance) in &sites[..count] {
            let d = rng.range(dmin, dmax);
            let jit = (jit_factor * (s - d)).min(clearance / 3f64.sqrt());
            let j = DVec3::new(
                rng.range(-jit, jit),
                rng.range(-jit, jit),
                rng.range(-jit, jit),
            );
            beads.push(c + j, v0, DVec3::ZERO, d, rho);
        }
        beads
    }

    /// The region a fill occupies: `beads.region`, else the geometry's bounding box.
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

    fn check_analysis(&self, ck: &mut Check) {
        let Some(a) = &self.analysis else { return };
        if let Some(e) = a.every {
            ck.positive("analysis.every", e);
        }
        if a.regions && self.chamber().is_none() {
            ck.fail(
                "analysis.regions",
                "the regions divide a cylindrical chamber: needs geometry.kind = \"ls1\" or \"drum\"",
            );
        }
        let Some(c) = &a.coarse_grain else { return };
        for (key, v) in [
            ("analysis.coarse_grain.width", c.width),
            ("analysis.coarse_grain.every", c.every),
            ("analysis.coarse_grain.cell", c.cell),
        ] {
            if let Some(v) = v {
                ck.positive(key, v);
            }
        }
        if let Some(t) = c.thickness {
            if t < 0.0 {
                ck.fail(
                    "analysis.coarse_grain.thickness",
                    format!("must be 0 or more, got {t}"),
                );
            }
        }
        if let Some(p) = &c.plane {
            if !["x", "y", "z"].contains(&p.as_str()) {
                ck.fail(
                    "analysis.coarse_grain.plane",
                    format!("expected \"x\", \"y\" or \"z\", got \"{p}\""),
                );
                return;
            }
        }
        if self.domain().is_none() {
            ck.fail(
                "analysis.coarse_grain",
                "needs a bounded domain: a geometry (box, ls1, drum) or beads.region",
            );
            return;
        }
        if !ck.problems.is_empty() {
            return;
        }
        let Some(slab) = self.slab(c) else {
            ck.fail(
                "analysis.coarse_grain.width",
                "no bead diameter to default the width to: give width",
            );
            return;
        };
        let (lo, hi) = self.domain().expect("checked");
        if !(slab.at >= lo[slab.axis] && slab.at <= hi[slab.axis]) {
            ck.fail(
                "analysis.coarse_grain.at",
                format!(
                    "{} m is outside the domain along {} ({} … {} m)",
                    slab.at,
                    ["x", "y", "z"][slab.axis],
                    lo[slab.axis],
                    hi[slab.axis]
                ),
            );
        }
        let [nu, nv] = slab.dims();
        if nu * nv > 4_000_000 {
            ck.fail(
                "analysis.coarse_grain.cell",
                format!("the grid would have {nu} × {nv} nodes; use a larger cell"),
            );
        }
    }

    pub fn fill_region(&self) -> Option<(DVec3, DVec3)> {
        let g = &self.geometry;
        if let Some(r) = &self.beads.region {
            return Some((DVec3::from_array(r.min), DVec3::from_array(r.max)));
        }
        match g.kind {
            GeometryKind::Box => Some((DVec3::from_array(g.min?), DVec3::from_array(g.max?))),
            GeometryKind::Ls1 => {
                let s = g.scale.unwrap_or(1.0);
                let r = walls::ls1_dims::CHAMBER_RADIUS * s;
                Some((
                    DVec3::new(0.0, -r, -r),
                    DVec3::new(walls::ls1_dims::LENGTH * s, r, r),
                ))
            }
            GeometryKind::Drum => {
                let r = g.radius?;
                Some((DVec3::new(0.0, -r, -r), DVec3::new(g.length?, r, r)))
            }
            GeometryKind::None => None,
        }
    }

    /// Overlaps between beads and with walls beyond the tolerance, and beads outside walls.
    fn check_placement(&self, ck: &mut Check, beads: &Beads, walls: &[Wall], numerics: &Numerics) {
        let tol = numerics.max_initial_overlap;
        let key = if self.beads.list.is_some() {
            "beads.list"
        } else {
            "beads"
        };
        let mut nl = dem::neighbour::NeighbourList::new(0.0, 0.0);
        nl.build(&beads.x, &beads.radius, false);
        let mut shown = 0;
        let mut total = 0usize;
        for i in 0..beads.len() {
            for p in nl.start[i]..nl.start[i + 1] {
                let j = nl.j[p] as usize;
                let aij = beads.radius[i] + beads.radius[j];
                let delta = aij - (beads.x[i] - beads.x[j]).length();
                if delta > tol * aij {
                    total += 1;
                    if shown < 5 {
                        shown += 1;
                        ck.fail(
                            key,
                            format!(
                                "beads {i} and {j} overlap by {:.3}% of a_i + a_j (more than the \
                                 tolerance numerics.max_initial_overlap = {tol})",
                                100.0 * delta / aij
                            ),
                        );
                    }
                }
            }
        }
        if total > shown {
            ck.fail(
                key,
                format!("… and {} more overlapping pairs", total - shown),
            );
        }
        let mut outside = 0usize;
        for i in 0..beads.len() {
            for (w, wall) in walls.iter().enumerate() {
                let q = wall.query(beads.x[i], dem::Rotation::default());
                let a = beads.radius[i];
                let msg = if q.distance < 0.0 {
                    Some(format!(
                        "bead {i} at {:?} lies outside wall {w}",
                        beads.x[i].to_array()
                    ))
                } else if a - q.distance > tol * 2.0 * a {
                    Some(format!(
                        "bead {i} overlaps wall {w} by {:.3}% of its diameter (tolerance {tol})",
                        100.0 * (a - q.distance) / (2.0 * a)
                    ))
                } else {
                    None
                };
                if let Some(m) = msg {
                    outside += 1;
                    if outside <= 5 {
                        ck.fail(key, m);
                    }
                }
            }
        }
        if outside > 5 {
            ck.fail(
                key,
                format!("… and {} more beads outside or into walls", outside - 5),
            );
        }
    }
}

impl Check<'_> {
    fn problems_err(self) -> SceneError {
        SceneError {
            origin: self.source.origin.clone(),
            problems: self.problems,
        }
    }
}

/// Lattice sites in `region` where a bead of radius `a` fits inside every wall, lowest first
/// (by z, then y, then x), each with its clearance (distance to the nearest wall minus `a`).
fn lattice_sites(
    region: (DVec3, DVec3),
    s: f64,
    fcc: bool,
    a: f64,
    walls: &[Wall],
) -> Vec<(DVec3, f64)> {
    let (lo, hi) = region;
    // A face-centred cubic cell of side s√2 holds 4 sites at nearest distance s.
    let (cell, basis): (f64, &[DVec3]) = if fcc {
        (
            s * 2f64.sqrt(),
            &[
                DVec3::ZERO,
                DVec3::new(0.5, 0.5, 0.0),
                DVec3::new(0.5, 0.0, 0.5),
                DVec3::new(0.0, 0.5, 0.5),
            ],
        )
    } else {
        (s, &[DVec3::ZERO])
    };
    let dims = ((hi - lo) / cell).ceil();
    let start = lo + DVec3::splat(a);
    let mut sites = Vec::new();
    for iz in 0..dims.z as i64 {
        for iy in 0..dims.y as i64 {
            for ix in 0..dims.x as i64 {
                for b in basis {
                    let p = start + (DVec3::new(ix as f64, iy as f64, iz as f64) + *b) * cell;
                    if p.cmpgt(hi - DVec3::splat(a)).any() {
                        continue;
                    }
                    let clearance = walls
                        .iter()
                        .map(|w| w.query(p, dem::Rotation::default()).distance - a)
                        .fold(f64::INFINITY, f64::min);
                    if clearance >= 0.0 {
                        sites.push((
                            p,
                            clearance
                                .min((p - lo).min_element() - a)
                                .min((hi - p).min_element() - a),
                        ));
                    }
                }
            }
        }
    }
    sites.sort_by(|p, q| {
        (p.0.z, p.0.y, p.0.x)
            .partial_cmp(&(q.0.z, q.0.y, q.0.x))
            .unwrap()
    });
    sites
}

/// Volume of `region` inside every wall, by Monte Carlo with a fixed seed (0.1% noise).
pub fn free_volume(walls: &[Wall], region: (DVec3, DVec3)) -> f64 {
    let (lo, hi) = region;
    let ext = hi - lo;
    let n = 400_000;
    let mut rng = SplitMix64::new(12345);
    let inside = (0..n)
        .filter(|_| {
            let p = lo + DVec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * ext;
            walls
                .iter()
                .all(|w| w.query(p, dem::Rotation::default()).distance > 0.0)
        })
        .count();
    ext.x * ext.y * ext.z * inside as f64 / n as f64
}
