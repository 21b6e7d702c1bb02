//! Validation of a scene before anything is built: values, geometry, analysis and the beads'
//! placement. Every problem is collected with its key and line, and all are refused together.

use super::*;

pub(super) struct Check<'a> {
    source: &'a SceneSource,
    problems: Vec<Problem>,
}

impl<'a> Check<'a> {
    pub(super) fn new(source: &'a SceneSource) -> Self {
        Check {
            source,
            problems: Vec::new(),
        }
    }

    /// The error of a scene refused for one reason.
    pub(super) fn refusal(
        source: &SceneSource,
        key: &str,
        message: impl Into<String>,
    ) -> SceneError {
        let mut ck = Check::new(source);
        ck.fail(key, message);
        ck.problems_err()
    }

    pub(super) fn fail(&mut self, key: &str, message: impl Into<String>) {
        let line = locate::line_of(&self.source.text, key);
        self.problems.push(Problem {
            key: Some(key.to_string()),
            line,
            message: message.into(),
        });
    }

    pub(super) fn positive(&mut self, key: &str, v: f64) {
        if v <= 0.0 {
            self.fail(key, format!("must be positive, got {v}"));
        }
    }

    pub(super) fn done(self) -> Result<(), SceneError> {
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
    pub(super) fn check_values(&self, ck: &mut Check) {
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
            if !l.model().outer_cutoff_fits(l.outer_cutoff) {
                ck.fail(
                    "effects.lubrication.outer_cutoff",
                    format!(
                        "must lie between inner_cutoff ({}) and {} (where the near-contact forms \
                         lose meaning), got {}",
                        l.inner_cutoff,
                        dem::lubrication::OUTER_CUTOFF_BELOW,
                        l.outer_cutoff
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
        if let Some(v) = n.skin_steps {
            if !(v >= 0.0 && v.is_finite()) {
                ck.fail(
                    "numerics.skin_steps",
                    format!("must be zero (one skin for all beads) or positive, got {v}"),
                );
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
        match n.backend.as_deref().map(|b| (b, super::Backend::parse(b))) {
            None | Some((_, Some(super::Backend::Cpu))) => {}
            Some((_, Some(super::Backend::Gpu))) => {
                if self.analysis.is_some() {
                    ck.fail(
                        "analysis",
                        "the analysis follows every step on the CPU engine, and \
                         numerics.backend = \"gpu\" brings the beads back only at samples: run \
                         the analysis on the CPU",
                    );
                }
            }
            Some((b, None)) => ck.fail(
                "numerics.backend",
                format!("expected \"cpu\" or \"gpu\", got \"{b}\""),
            ),
        }
    }

    /// Keys that belong to another kind of geometry, and the stirrer's speeds.
    pub(super) fn check_geometry(&self, ck: &mut Check) {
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

    pub(super) fn check_analysis(&self, ck: &mut Check) {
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

    /// Overlaps between beads and with walls beyond the tolerance, and beads outside walls.
    pub(super) fn check_placement(
        &self,
        ck: &mut Check,
        beads: &Beads,
        walls: &[Wall],
        numerics: &Numerics,
    ) {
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
    pub(super) fn problems_err(self) -> SceneError {
        SceneError {
            origin: self.source.origin.clone(),
            problems: self.problems,
        }
    }
}
