//! Analyses of a run, computed only when the scene's `[analysis]` asks:
//! - [`steady`]: the stirrer's mean power, its uncertainty and a steady verdict (always, for
//!   mills);
//! - [`typology`]: collision typology and energy by mode (impact, torsion, shearing, rolling);
//! - [`regions`]: the nine regions of the chamber;
//! - [`coarse`]: Gaussian coarse-grained velocity fields on a slab.
//!
//! [`Analysis`] is an observer: the run calls [`Analysis::observe`] at the analysis interval,
//! and [`Analysis::finish`] writes the tables and plots over the chosen window.

pub mod coarse;
pub mod plots;
pub mod regions;
pub mod steady;
pub mod typology;

use crate::dem::World;
use crate::output::write_atomic;
use coarse::{Field, Slab};
use regions::Regions;
use serde::Serialize;
use std::path::Path;
use std::time::{Duration, Instant};
use typology::{Body, MODES};

/// Log-spaced bins of the energy spectra: `BINS_PER_DECADE` per decade from 10^`FIRST_DECADE` J.
pub const FIRST_DECADE: i32 = -16;
pub const DECADES: usize = 12;
pub const BINS_PER_DECADE: usize = 3;
pub const BINS: usize = DECADES * BINS_PER_DECADE;

/// What a scene asks for, resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    pub collisions: bool,
    /// The chamber the regions divide (None: regions not asked).
    pub regions: Option<Regions>,
    pub coarse: Option<Slab>,
    /// Simulated seconds between samples of contacts (collisions, regions).
    pub every: f64,
    /// Simulated seconds between coarse-graining snapshots.
    pub coarse_every: f64,
    /// Bead material density, kg/m³ (solid fraction = ρ / density).
    pub density: f64,
}

impl Config {
    /// The effect names for `summary.json`.
    pub fn names(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.collisions {
            v.push("collisions");
        }
        if self.regions.is_some() {
            v.push("regions");
        }
        if self.coarse.is_some() {
            v.push("coarse_grain");
        }
        v
    }

    fn contacts_needed(&self) -> bool {
        self.collisions || self.regions.is_some()
    }
}

/// Contacts of one region at one sample.
#[derive(Clone, Copy, Debug, Default)]
pub struct RegionTally {
    pub contacts: u64,
    /// Contacts whose largest mode energy is each mode.
    pub dominant: [u64; 4],
    pub translational: [f64; 4],
    pub rotational: [f64; 4],
}

impl RegionTally {
    fn add(&mut self, o: &RegionTally) {
        self.contacts += o.contacts;
        for m in 0..4 {
            self.dominant[m] += o.dominant[m];
            self.translational[m] += o.translational[m];
            self.rotational[m] += o.rotational[m];
        }
    }

    fn energy(&self, m: usize) -> f64 {
        self.translational[m] + self.rotational[m]
    }
}

/// All bead–bead contacts at one instant.
#[derive(Clone, Debug)]
pub struct ContactSample {
    pub t: f64,
    /// Cumulative dissipation of the energy ledger at t: contact damping, friction,
    /// lubrication, J.
    pub ledger: [f64; 3],
    /// Per region (index 0 holds everything when regions are not asked).
    pub regions: [RegionTally; 9],
    /// Per mode, counts of contacts by energy bin.
    pub spectra: [[u64; BINS]; 4],
}

/// The bin of an energy (None below the first bin; the last bin takes everything above).
pub fn bin_of(e: f64) -> Option<usize> {
    if !(e > 0.0) {
        return None;
    }
    let x = (e.log10() - FIRST_DECADE as f64) * BINS_PER_DECADE as f64;
    if x < 0.0 {
        None
    } else {
        Some((x as usize).min(BINS - 1))
    }
}

/// Lower edge of bin k, J.
pub fn bin_low(k: usize) -> f64 {
    10f64.powf(FIRST_DECADE as f64 + k as f64 / BINS_PER_DECADE as f64)
}

/// Samples every bead–bead contact of `world` into a [`ContactSample`].
pub fn sample_contacts(world: &World, regions: Option<&Regions>) -> ContactSample {
    let b = &world.beads;
    let e = &world.energy;
    let mut s = ContactSample {
        t: world.time,
        ledger: [
            e.dissipated_contact,
            e.dissipated_friction,
            e.dissipated_lubrication,
        ],
        regions: [RegionTally::default(); 9],
        spectra: [[0; BINS]; 4],
    };
    let body = |i: usize| Body {
        x: b.x[i],
        v: b.v[i],
        w: b.w[i],
        radius: b.radius[i],
        mass: b.mass[i],
    };
    world.for_each_contact(|i, j| {
        let (p, q) = (body(i), body(j));
        let modes = typology::decompose(&p, &q);
        let at = (p.x * q.radius + q.x * p.radius) / (p.radius + q.radius);
        let r = regions.map_or(0, |g| g.index(at));
        let t = &mut s.regions[r];
        t.contacts += 1;
        t.dominant[modes.dominant()] += 1;
        for m in 0..4 {
            t.translational[m] += modes.translational[m];
            t.rotational[m] += modes.rotational[m];
            if let Some(k) = bin_of(modes.total(m)) {
                s.spectra[m][k] += 1;
            }
        }
    });
    s
}

/// The observer.
pub struct Analysis {
    pub config: Config,
    pub contacts: Vec<ContactSample>,
    /// (t, field) per coarse-graining snapshot.
    pub snapshots: Vec<(f64, Field)>,
    next_contacts: f64,
    next_coarse: f64,
    pub elapsed: Duration,
}

impl Analysis {
    pub fn new(config: Config) -> Self {
        Self {
            config,
            contacts: Vec::new(),
            snapshots: Vec::new(),
            next_contacts: 0.0,
            next_coarse: 0.0,
            elapsed: Duration::ZERO,
        }
    }

    /// Takes whatever samples are due at the world's time (call after every step).
    pub fn observe(&mut self, world: &World) {
        let t = world.time;
        let tol = 1e-9 * world.dt;
        let due_contacts = self.config.contacts_needed() && t + tol >= self.next_contacts;
        let due_coarse = self.config.coarse.is_some() && t + tol >= self.next_coarse;
        if !(due_contacts || due_coarse) {
            return;
        }
        let start = Instant::now();
        if due_contacts {
            self.contacts
                .push(sample_contacts(world, self.config.regions.as_ref()));
            while self.next_contacts <= t + tol {
                self.next_contacts += self.config.every;
            }
        }
        if due_coarse {
            let slab = self.config.coarse.as_ref().expect("coarse asked");
            self.snapshots
                .push((t, coarse::snapshot(slab, &world.beads)));
            while self.next_coarse <= t + tol {
                self.next_coarse += self.config.coarse_every;
            }
        }
        self.elapsed += start.elapsed();
    }

    /// The results over the window [t0, t1] (inclusive).
    pub fn results(&self, window: [f64; 2]) -> Results {
        let inside = |t: f64| t >= window[0] - 1e-15 && t <= window[1] + 1e-15;
        let samples: Vec<&ContactSample> = self.contacts.iter().filter(|s| inside(s.t)).collect();
        let mut total = [RegionTally::default(); 9];
        let mut spectra = [[0u64; BINS]; 4];
        for s in &samples {
            for r in 0..9 {
                total[r].add(&s.regions[r]);
            }
            for m in 0..4 {
                for k in 0..BINS {
                    spectra[m][k] += s.spectra[m][k];
                }
            }
        }
        let mut all = RegionTally::default();
        for r in &total {
            all.add(r);
        }
        let (first, last) = (samples.first(), samples.last());
        let (power, ledger_power) = match (first, last) {
            (Some(a), Some(b)) if b.t > a.t => {
                let d: [f64; 3] =
                    std::array::from_fn(|k| (b.ledger[k] - a.ledger[k]) / (b.t - a.t));
                (Some(d.iter().sum::<f64>()), Some(d))
            }
            _ => (None, None),
        };
        let energy: f64 = (0..4).map(|m| all.energy(m)).sum();
        let modes = (0..4)
            .map(|m| {
                let share = if energy > 0.0 {
                    all.energy(m) / energy
                } else {
                    0.0
                };
                ModeRow {
                    mode: MODES[m],
                    count: all.dominant[m],
                    energy_J: all.energy(m),
                    share,
                    translational_J: all.translational[m],
                    rotational_J: all.rotational[m],
                    power_W: power.map(|p| p * share),
                }
            })
            .collect();
        let contacts = all.contacts.max(1) as f64;
        let region_rows = self.config.regions.map(|_| {
            (0..9)
                .map(|r| {
                    let t = &total[r];
                    let e: f64 = (0..4).map(|m| t.energy(m)).sum();
                    RegionRow {
                        region: regions::NAMES[r],
                        count: t.contacts,
                        percent: 100.0 * t.contacts as f64 / contacts,
                        energy_J: std::array::from_fn(|m| t.energy(m)),
                        share: std::array::from_fn(|m| if e > 0.0 { t.energy(m) / e } else { 0.0 }),
                    }
                })
                .collect()
        });
        let fields: Vec<&Field> = self
            .snapshots
            .iter()
            .filter(|(t, _)| inside(*t))
            .map(|(_, f)| f)
            .collect();
        Results {
            window,
            contact_samples: samples.len(),
            mean_contacts: all.contacts as f64 / samples.len().max(1) as f64,
            dissipated_power_W: power,
            ledger_power_W: ledger_power,
            modes,
            spectra,
            regions: region_rows,
            coarse: coarse::mean(&fields),
            slab: self.config.coarse.clone(),
            density: self.config.density,
            coarse_snapshots: fields.len(),
        }
    }

    /// Writes the tables and plots of [`Analysis::results`] into `out`; returns the results
    /// and the names of the files written.
    pub fn finish(&self, window: [f64; 2], out: &Path) -> anyhow::Result<(Results, Vec<String>)> {
        let r = self.results(window);
        let mut wrote = Vec::new();
        let mut put = |name: &str, text: String| -> anyhow::Result<()> {
            write_atomic(&out.join(name), text.as_bytes())?;
            wrote.push(name.to_string());
            Ok(())
        };
        if self.config.collisions {
            put("collisions.csv", r.collisions_csv())?;
            put("spectra.csv", r.spectra_csv())?;
            put("collisions.svg", plots::modes_svg(&r))?;
        }
        if self.config.regions.is_some() {
            put("regions.csv", r.regions_csv())?;
            put("regions.svg", plots::regions_svg(&r))?;
        }
        if let (Some(slab), Some(field)) = (&self.config.coarse, &r.coarse) {
            put("coarse.csv", coarse_csv(slab, field, self.config.density))?;
            for (name, svg) in plots::coarse_svgs(slab, field, self.config.density) {
                put(&name, svg)?;
            }
        }
        let svgs: Vec<String> = wrote
            .iter()
            .filter(|n| n.ends_with(".svg"))
            .cloned()
            .collect();
        for svg in svgs {
            let png = svg.replace(".svg", ".png");
            if crate::plot::svg_to_png(&out.join(&svg), &out.join(&png)) {
                wrote.push(png);
            }
        }
        Ok((r, wrote))
    }
}

/// One row of `collisions.csv`.
#[derive(Clone, Debug, Serialize)]
#[allow(non_snake_case)]
pub struct ModeRow {
    pub mode: &'static str,
    /// Contact samples in which this mode carried the most energy.
    pub count: u64,
    /// Energy of the mode summed over the contacts of every sample in the window.
    pub energy_J: f64,
    /// Share of the energy of all modes (the shares sum to 1).
    pub share: f64,
    pub translational_J: f64,
    pub rotational_J: f64,
    /// The share of the dissipated power (energy ledger) this mode stands for.
    pub power_W: Option<f64>,
}

/// One row of `regions.csv`.
#[derive(Clone, Debug, Serialize)]
#[allow(non_snake_case)]
pub struct RegionRow {
    pub region: &'static str,
    pub count: u64,
    pub percent: f64,
    /// Energy by mode (impact, torsion, shearing, rolling), J.
    pub energy_J: [f64; 4],
    pub share: [f64; 4],
}

/// What the analysis found over its window.
#[derive(Clone, Debug, Serialize)]
#[allow(non_snake_case)]
pub struct Results {
    pub window: [f64; 2],
    pub contact_samples: usize,
    pub mean_contacts: f64,
    /// Mean dissipated power over the window from the energy ledger, W.
    pub dissipated_power_W: Option<f64>,
    /// Its parts: contact damping (normal), friction (tangential), lubrication.
    pub ledger_power_W: Option<[f64; 3]>,
    pub modes: Vec<ModeRow>,
    #[serde(skip)]
    pub spectra: [[u64; BINS]; 4],
    pub regions: Option<Vec<RegionRow>>,
    #[serde(skip)]
    pub coarse: Option<Field>,
    #[serde(skip)]
    pub slab: Option<Slab>,
    /// Bead density, kg/m³ (solid fraction = ρ / density).
    #[serde(skip)]
    pub density: f64,
    pub coarse_snapshots: usize,
}

impl Results {
    pub fn collisions_csv(&self) -> String {
        let mut s =
            String::from("mode,count,energy_J,share,translational_J,rotational_J,power_W\n");
        for m in &self.modes {
            s += &format!(
                "{},{},{},{},{},{},{}\n",
                m.mode,
                m.count,
                m.energy_J,
                m.share,
                m.translational_J,
                m.rotational_J,
                m.power_W.map_or(String::new(), |p| p.to_string())
            );
        }
        s
    }

    pub fn spectra_csv(&self) -> String {
        let mut s = String::from("mode,bin_low_J,bin_high_J,count\n");
        for (m, name) in MODES.iter().enumerate() {
            for k in 0..BINS {
                s += &format!(
                    "{name},{:e},{:e},{}\n",
                    bin_low(k),
                    bin_low(k + 1),
                    self.spectra[m][k]
                );
            }
        }
        s
    }

    pub fn regions_csv(&self) -> String {
        let mut s = String::from(
            "region,count,percent,impact_J,torsion_J,shearing_J,rolling_J,impact_share,torsion_share,shearing_share,rolling_share\n",
        );
        for r in self.regions.iter().flatten() {
            s += &format!(
                "{},{},{},{},{},{},{},{},{},{},{}\n",
                r.region,
                r.count,
                r.percent,
                r.energy_J[0],
                r.energy_J[1],
                r.energy_J[2],
                r.energy_J[3],
                r.share[0],
                r.share[1],
                r.share[2],
                r.share[3]
            );
        }
        s
    }

    /// Share of shearing + rolling.
    pub fn tangential_share(&self) -> f64 {
        self.modes[2].share + self.modes[3].share
    }
}

/// `coarse.csv`: one row per grid node of the slab.
pub fn coarse_csv(slab: &Slab, f: &Field, density: f64) -> String {
    let axes = ["x", "y", "z"];
    let [au, av] = slab.plane_axes();
    let mut s = format!(
        "{},{},solid_fraction,vx,vy,vz,speed,wx,wy,wz,spin\n",
        axes[au], axes[av]
    );
    let [nu, nv] = slab.dims();
    for iu in 0..nu {
        for iv in 0..nv {
            let k = iu * nv + iv;
            let (v, w) = (f.velocity(k), f.spin(k));
            s += &format!(
                "{},{},{},{},{},{},{},{},{},{},{}\n",
                slab.coord(0, iu),
                slab.coord(1, iv),
                f.rho[k] / density,
                v.x,
                v.y,
                v.z,
                v.length(),
                w.x,
                w.y,
                w.z,
                w.length()
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_are_log_spaced() {
        assert_eq!(bin_of(0.0), None);
        assert_eq!(bin_of(1e-17), None);
        assert_eq!(bin_of(1.0001e-16), Some(0));
        assert_eq!(bin_of(1.01e-15), Some(3));
        assert_eq!(bin_of(1.0), Some(BINS - 1));
        assert!((bin_low(3) / 1e-15 - 1.0).abs() < 1e-12);
    }
}
