//! Analyses of a run, computed only when the scene's `[analysis]` asks:
//! - [`steady`]: the stirrer's mean power, its uncertainty and a steady verdict (always, for
//!   mills);
//! - [`typology`]: collision typology and energy by mode (impact, torsion, shearing, rolling);
//! - [`events`]: collisions and contacts as events, detected at every step;
//! - [`regions`]: the nine regions of the chamber;
//! - [`coarse`]: Gaussian coarse-grained velocity fields on a slab.
//!
//! [`Analysis`] is an observer: the run calls [`Analysis::observe`] after every step, and
//! [`Analysis::finish`] writes the tables and plots over the chosen window.

pub mod coarse;
pub mod events;
pub mod plots;
pub mod regions;
pub mod steady;
pub mod typology;

use crate::dem::{World, MECHANISMS};
use crate::output::{cell, write_atomic};
use coarse::{Field, Slab};
use events::{Events, RegionEvents};
use regions::Regions;
use serde::{Deserialize, Serialize};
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
    /// Simulated seconds per block of collision events (the resolution of the window).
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

/// Contacts of one region at one instant (the viewer's live occupancy).
#[derive(Clone, Copy, Debug, Default)]
pub struct RegionTally {
    pub contacts: u64,
    /// Contacts whose largest mode energy is each mode.
    pub dominant: [u64; 4],
    pub energy: [f64; 4],
}

/// All bead–bead contacts at one instant: an occupancy census (a long contact weighs by its
/// lifetime), which the viewer shows live; the run's tables count events ([`events`]).
#[derive(Clone, Debug)]
pub struct ContactSample {
    pub t: f64,
    /// Per region (index 0 holds everything when regions are not asked).
    pub regions: [RegionTally; 9],
}

/// The bin of an energy (None below the first bin; the last bin takes everything above).
pub fn bin_of(e: f64) -> Option<usize> {
    if e.is_nan() || e <= 0.0 {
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
    let mut s = ContactSample {
        t: world.time,
        regions: [RegionTally::default(); 9],
    };
    let body = |i: usize| Body::of(&world.beads, i);
    world.for_each_contact(|i, j| {
        let (p, q) = (body(i), body(j));
        let modes = typology::decompose(&p, &q);
        let t = &mut s.regions[events::region_of(regions, &p, &q) as usize];
        t.contacts += 1;
        t.dominant[modes.dominant()] += 1;
        for m in 0..4 {
            t.energy[m] += modes.total(m);
        }
    });
    s
}

/// What an analysis has gathered so far: saved with an interrupted run's progress, so that
/// `run --resume` ends with the tables of an uninterrupted run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Progress {
    events: Option<Events>,
    snapshots: Vec<(f64, Field)>,
    next_coarse: f64,
    elapsed_s: f64,
}

/// The observer.
pub struct Analysis {
    pub config: Config,
    /// Collision and contact events (when collisions or regions are asked).
    pub events: Option<Events>,
    /// (t, field) per coarse-graining snapshot.
    pub snapshots: Vec<(f64, Field)>,
    next_coarse: f64,
    pub elapsed: Duration,
}

impl Analysis {
    pub fn new(config: Config) -> Self {
        let events = config
            .contacts_needed()
            .then(|| Events::new(config.every, config.regions));
        Self {
            config,
            events,
            snapshots: Vec::new(),
            next_coarse: 0.0,
            elapsed: Duration::ZERO,
        }
    }

    /// What it has gathered so far.
    pub fn progress(&self) -> Progress {
        Progress {
            events: self.events.clone(),
            snapshots: self.snapshots.clone(),
            next_coarse: self.next_coarse,
            elapsed_s: self.elapsed.as_secs_f64(),
        }
    }

    /// Goes on from `progress`, saved by a run of the same `config`; None if it was saved
    /// by an analysis that asked for other things.
    pub fn resume(config: Config, progress: Progress) -> Option<Self> {
        if config.contacts_needed() != progress.events.is_some() {
            return None;
        }
        Some(Self {
            config,
            events: progress.events,
            snapshots: progress.snapshots,
            next_coarse: progress.next_coarse,
            elapsed: Duration::from_secs_f64(progress.elapsed_s),
        })
    }

    /// Takes the step's events and whatever snapshots are due (call after every step).
    pub fn observe(&mut self, world: &World) {
        let t = world.time;
        let tol = 1e-9 * world.dt;
        let due_coarse = self.config.coarse.is_some() && t + tol >= self.next_coarse;
        if self.events.is_none() && !due_coarse {
            return;
        }
        let start = Instant::now();
        if let Some(ev) = &mut self.events {
            ev.observe(world);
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

    /// The results over the window [t0, t1]: the event blocks whose middle lies in it.
    pub fn results(&self, window: [f64; 2]) -> Results {
        let inside = |t: f64| t >= window[0] - 1e-15 && t <= window[1] + 1e-15;
        let blocks: Vec<&events::Block> = self
            .events
            .iter()
            .flat_map(|e| &e.blocks)
            .filter(|b| b.t1 > b.t0 && inside(0.5 * (b.t0 + b.t1)))
            .collect();
        let mut total = [RegionEvents::default(); 9];
        let mut spectra = [[0u64; BINS]; 5];
        let mut contacts = 0;
        for b in &blocks {
            for (t, r) in total.iter_mut().zip(&b.regions) {
                t.add(r);
            }
            for (s, bs) in spectra.iter_mut().zip(&b.spectra) {
                for (c, bc) in s.iter_mut().zip(bs) {
                    *c += bc;
                }
            }
            contacts += b.contacts;
        }
        let mut all = RegionEvents::default();
        for r in &total {
            all.add(r);
        }
        let span = match (blocks.first(), blocks.last()) {
            (Some(a), Some(b)) => [a.t0, b.t1],
            _ => window,
        };
        let seconds = span[1] - span[0];
        let per_second = |n: u64| (seconds > 0.0).then(|| n as f64 / seconds);
        let ledger: Option<[f64; 5]> = match (blocks.first(), blocks.last()) {
            (Some(a), Some(b)) if seconds > 0.0 => Some(std::array::from_fn(|k| {
                (b.ledger1[k] - a.ledger0[k]) / seconds
            })),
            _ => None,
        };
        let power = ledger.map(|d| d.iter().sum::<f64>());
        // (without the split, the films' columns would all read as shear)
        let (film, split) = self
            .events
            .as_ref()
            .map_or((None, false), |e| (e.film, e.mechanisms));
        let mechanisms = ledger.filter(|_| split || film.is_none());
        let dissipation = mechanisms.map(|d| {
            (0..5)
                .map(|k| MechanismRow {
                    mechanism: MECHANISMS[k].to_string(),
                    mode: MODES[MECHANISM_MODE[k]].to_string(),
                    power_W: d[k],
                    share: power.filter(|p| *p > 0.0).map_or(0.0, |p| d[k] / p),
                })
                .collect::<Vec<_>>()
        });
        let energy: f64 = all.energy.iter().sum();
        let modes = (0..4)
            .map(|m| {
                let dissipated: Option<f64> = mechanisms.map(|d| {
                    (0..5)
                        .filter(|&k| MECHANISM_MODE[k] == m)
                        .map(|k| d[k])
                        .sum::<f64>()
                        + 0.0
                });
                ModeRow {
                    mode: MODES[m].to_string(),
                    count: all.dominant[m],
                    energy_J: all.energy[m],
                    share: if energy > 0.0 {
                        all.energy[m] / energy
                    } else {
                        0.0
                    },
                    mean_duration_s: (all.ended[m] > 0)
                        .then(|| all.duration[m] / all.ended[m] as f64),
                    dissipated_W: dissipated,
                    dissipated_share: match (dissipated, power) {
                        (Some(d), Some(p)) if p > 0.0 => Some(d / p),
                        _ => None,
                    },
                }
            })
            .collect();
        let region_rows = self.config.regions.map(|_| {
            (0..9)
                .map(|r| {
                    let t = &total[r];
                    let e: f64 = t.energy.iter().sum();
                    RegionRow {
                        region: regions::NAMES[r].to_string(),
                        count: t.events,
                        percent: 100.0 * t.events as f64 / all.events.max(1) as f64,
                        per_second: per_second(t.events),
                        energy_J: t.energy,
                        share: std::array::from_fn(|m| if e > 0.0 { t.energy[m] / e } else { 0.0 }),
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
            span,
            collision: match film {
                Some(g) => format!("film: the gap below its outer cut-off, {g} (a_i + a_j)"),
                None => "contact: the spheres overlap".into(),
            },
            collisions: all.events,
            collisions_per_s: per_second(all.events),
            contacts,
            contacts_per_s: per_second(contacts),
            dissipated_power_W: power,
            dissipation,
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
            put("dissipation.csv", r.dissipation_csv())?;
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

/// The paper's mode that each mechanism of [`MECHANISMS`] dissipates for: normal damping and
/// the squeeze film for impact, friction and the films' shear for shearing, the films' rolling
/// resistance for rolling. Nothing resists torsion in this model (no twisting resistance, no
/// film torque about the normal), so nothing dissipates for it.
pub const MECHANISM_MODE: [usize; 5] = [0, 0, 2, 2, 3];

/// One row of `collisions.csv`: the collisions whose onset energy is largest in a mode, the
/// mode's onset energy over all collisions, and what the model dissipates for that mode.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct ModeRow {
    pub mode: String,
    /// Collisions in which this mode carried the most energy at onset.
    pub count: u64,
    /// Energy of the mode at onset, summed over the collisions that began in the window.
    pub energy_J: f64,
    /// Share of the onset energy of all modes (the paper's quantity; the shares sum to 1).
    pub share: f64,
    /// Mean duration of the collisions counted here that have ended, s.
    pub mean_duration_s: Option<f64>,
    /// Power the mechanisms of this mode dissipated over the window (MECHANISM_MODE), W,
    /// and its share of the total.
    pub dissipated_W: Option<f64>,
    pub dissipated_share: Option<f64>,
}

/// One row of `dissipation.csv`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct MechanismRow {
    pub mechanism: String,
    /// The paper's mode it dissipates for.
    pub mode: String,
    pub power_W: f64,
    pub share: f64,
}

/// One row of `regions.csv`: the collisions that began in a region.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct RegionRow {
    pub region: String,
    pub count: u64,
    /// Percent of all collisions (the paper's Fig. 8).
    pub percent: f64,
    /// Collisions per second.
    pub per_second: Option<f64>,
    /// Onset energy by mode (impact, torsion, shearing, rolling), J.
    pub energy_J: [f64; 4],
    pub share: [f64; 4],
}

/// What the analysis found over its window.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct Results {
    pub window: [f64; 2],
    /// The time the event blocks in the window cover.
    pub span: [f64; 2],
    /// What counts as a collision.
    pub collision: String,
    pub collisions: u64,
    pub collisions_per_s: Option<f64>,
    /// Solid contacts that began (the collisions themselves when dry).
    pub contacts: u64,
    pub contacts_per_s: Option<f64>,
    /// Mean dissipated power over the span from the energy ledger, W.
    pub dissipated_power_W: Option<f64>,
    /// Its parts by mechanism.
    pub dissipation: Option<Vec<MechanismRow>>,
    pub modes: Vec<ModeRow>,
    /// Per mode and for the sum of the modes: collisions by onset energy bin.
    #[serde(skip, default = "no_spectra")]
    pub spectra: [[u64; BINS]; 5],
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

fn no_spectra() -> [[u64; BINS]; 5] {
    [[0; BINS]; 5]
}

impl Results {
    pub fn collisions_csv(&self) -> String {
        let mut s = String::from(
            "mode,count,energy_J,share,mean_duration_s,dissipated_W,dissipated_share\n",
        );
        for m in &self.modes {
            s += &format!(
                "{},{},{},{},{},{},{}\n",
                m.mode,
                m.count,
                m.energy_J,
                m.share,
                cell(m.mean_duration_s),
                cell(m.dissipated_W),
                cell(m.dissipated_share)
            );
        }
        s
    }

    pub fn dissipation_csv(&self) -> String {
        let mut s = String::from("mechanism,mode,power_W,share\n");
        for r in self.dissipation.iter().flatten() {
            s += &format!(
                "{},{},{},{}\n",
                r.mechanism,
                r.mode,
                r.power_W + 0.0,
                r.share + 0.0
            );
        }
        s
    }

    pub fn spectra_csv(&self) -> String {
        let mut s = String::from("mode,bin_low_J,bin_high_J,count\n");
        for (m, name) in MODES.iter().chain(["total"].iter()).enumerate() {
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
            "region,count,percent,per_second,impact_J,torsion_J,shearing_J,rolling_J,impact_share,torsion_share,shearing_share,rolling_share\n",
        );
        for r in self.regions.iter().flatten() {
            s += &format!(
                "{},{},{},{},{},{},{},{},{},{},{},{}\n",
                r.region,
                r.count,
                r.percent,
                cell(r.per_second),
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

    /// Share of shearing + rolling in the collisions' onset energy.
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
