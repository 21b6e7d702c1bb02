//! The GPU stepper as the engine of a run (`numerics.backend = "gpu"`): the beads are stepped
//! on the device, the world keeps the clock and the stirrer's angle, and at each sample the
//! world is brought up to date from the device — positions, velocities, spins, forces, the
//! ledger's work and dissipation, the torques averaged over the steps since the last sample.

use super::paint::{Painted, Painter};
use super::{Compute, GpuError, Input, Stepper};
use crate::analysis::regions::Regions;
use crate::dem::films::FilmStats;
use crate::dem::ledger::Tally;
use crate::dem::{StepError, World};
use crate::run::Engine;

/// Steps are submitted to the device in batches of this many, without waiting.
const QUEUE: usize = 256;

/// A world's beads on the device.
pub struct DeviceEngine {
    compute: Compute,
    stepper: Stepper,
    /// Steps the world's clock has taken that are not yet submitted.
    queued: usize,
    /// Whether the device has stepped the beads since the world last took them.
    stepped: bool,
    /// Steps since the ledger and tallies were last taken, for the torques' means.
    since_tally: u64,
    /// The painting kernels, compiled at the first [`DeviceEngine::paint`].
    painter: Option<Painter>,
    /// The device's implicit solves as last given to the world (they count from the upload).
    solves: FilmStats,
}

/// Opens the first adapter and puts the world's beads on it ([`crate::run::EngineMaker`]).
pub fn engine(world: &World) -> anyhow::Result<Box<dyn Engine>> {
    Ok(Box::new(DeviceEngine::new(Compute::new()?, world)?))
}

/// The engine a scene asks for (`numerics.backend`): None for the CPU's own; for the GPU,
/// what the device does not step (implicit films, beads of several sizes) is refused here,
/// before a run settles or opens anything.
pub fn maker_for(
    scene: &crate::scene::Scene,
    world: &World,
) -> anyhow::Result<Option<crate::run::EngineMaker>> {
    match scene.numerics.backend() {
        crate::scene::Backend::Cpu => Ok(None),
        crate::scene::Backend::Gpu => {
            Input::of_world(world)?;
            Ok(Some(engine))
        }
    }
}

/// The world's beads on the device, its first forces evaluated there. What those first
/// forces dissipated is not the run's (the world was already there): the sums start after.
fn upload(compute: &Compute, world: &World) -> Result<Stepper, GpuError> {
    let mut s = compute.stepper(&Input::of_world(world)?)?;
    s.take_sums()?;
    Ok(s)
}

impl DeviceEngine {
    /// The world's beads on `compute`'s device.
    pub fn new(compute: Compute, world: &World) -> Result<Self, GpuError> {
        let stepper = upload(&compute, world)?;
        Ok(DeviceEngine {
            compute,
            stepper,
            queued: 0,
            stepped: false,
            since_tally: 0,
            painter: None,
            solves: FilmStats::default(),
        })
    }

    /// The beads as they stand after the steps taken, painted for the renderer on the device
    /// (see [`Stepper::paint`]); the world is not brought up to date.
    pub fn paint(
        &mut self,
        by: crate::render::ColourBy,
        regions: Option<&Regions>,
    ) -> Result<Painted, GpuError> {
        self.flush();
        let painter = self
            .painter
            .get_or_insert_with(|| Painter::new(&self.compute.device));
        self.stepper.paint(painter, by, regions)
    }

    /// A device error as the step error of the world's clock now; a bead is named by its id.
    fn failed(world: &World, e: GpuError) -> StepError {
        let (step, time) = (world.steps, world.time);
        match e {
            GpuError::NonFinite { bead } => StepError::NonFinite {
                bead: world
                    .beads
                    .id
                    .get(bead as usize)
                    .map_or(bead as usize, |&id| id as usize),
                what: "state on the device",
                step,
                time,
            },
            e => StepError::Engine {
                message: e.to_string(),
                step,
                time,
            },
        }
    }

    /// The sums since the last take into the world's ledger, the torques averaged over the
    /// steps since then, and the contacts and films of the last step into its tallies.
    fn take(&mut self, world: &mut World, sums: super::Sums, (contacts, films): (u64, u64)) {
        let e = &mut world.energy;
        e.work_walls += sums.work;
        e.dissipated_contact += sums.dissipated_contact;
        e.dissipated_friction += sums.dissipated_friction;
        e.dissipated_lubrication += sums.dissipated_films;
        let steps = self.since_tally as f64;
        world.last = Tally {
            stirrer_torque: sums.stirrer_torque / steps,
            wall_torque: sums.chamber_torque / steps,
            elastic: sums.elastic,
            contacts,
            lubricated_pairs: films,
            ..Tally::default()
        };
        self.since_tally = 0;
    }

    fn flush(&mut self) {
        self.stepper.submit(self.queued);
        self.queued = 0;
    }
}

impl Engine for DeviceEngine {
    fn name(&self) -> String {
        format!("gpu: {}", self.compute.adapter)
    }

    fn step(&mut self, world: &mut World) {
        world.advance_clock();
        self.queued += 1;
        self.stepped = true;
        self.since_tally += 1;
        if self.queued >= QUEUE {
            self.flush();
        }
    }

    fn sync(&mut self, world: &mut World) -> Result<(), StepError> {
        self.flush();
        if self.stepped {
            let s = &mut self.stepper;
            let read = || -> Result<_, GpuError> {
                s.check()?;
                Ok((
                    s.positions()?,
                    s.velocities()?,
                    s.spins()?,
                    s.forces()?,
                    s.torques()?,
                ))
            };
            let (x, v, w, mut f, t) = read().map_err(|e| Self::failed(world, e))?;
            // The device's forces are the contacts' and the walls'; the world's hold gravity
            // too.
            if let Some(g) = world.effects.gravity {
                for (f, m) in f.iter_mut().zip(&world.beads.mass) {
                    *f += g * *m;
                }
            }
            world.take_beads_from(x, v, w, f, t);
            self.stepped = false;
        }
        if self.since_tally == 0 {
            return Ok(());
        }
        // Each bead's sums, added up on the host in f64.
        let s = &mut self.stepper;
        let taken = s.take_sums().and_then(|sums| Ok((sums, s.counts()?)));
        let (sums, counts) = taken.map_err(|e| Self::failed(world, e))?;
        self.take(world, sums, counts);
        // The device's solves into the world's, its budget of iterations following them.
        let followed = self.stepper.follow_solves();
        if let Some(now) = followed.map_err(|e| Self::failed(world, e))? {
            let was = self.solves;
            world.add_film_stats(&FilmStats {
                solves: now.solves - was.solves,
                iterations: now.iterations - was.iterations,
                unconverged: now.unconverged - was.unconverged,
                ..now
            });
            self.solves = now;
        }
        Ok(())
    }

    fn tally(&mut self, world: &mut World) -> Result<(), StepError> {
        if self.since_tally == 0 {
            return Ok(());
        }
        self.flush();
        let s = &mut self.stepper;
        s.check()
            .and_then(|_| s.follow_solves().map(|_| ()))
            .map_err(|e| Self::failed(world, e))?;
        // The sums added up on the device, a few bytes a block of beads.
        let painter = self
            .painter
            .get_or_insert_with(|| Painter::new(&self.compute.device));
        let (sums, counts) = self
            .stepper
            .take_block_sums(painter)
            .map_err(|e| Self::failed(world, e))?;
        self.take(world, sums, counts);
        Ok(())
    }

    fn springs(&mut self, world: &mut World) -> anyhow::Result<()> {
        let (pairs, walls) = self.stepper.springs()?;
        world.set_springs(&pairs, &walls)?;
        Ok(())
    }

    fn reload(&mut self, world: &World) -> anyhow::Result<()> {
        self.stepper = upload(&self.compute, world)?;
        self.queued = 0;
        self.stepped = false;
        self.since_tally = 0;
        self.solves = FilmStats::default();
        Ok(())
    }

    fn guards(&mut self, world: &World) -> Result<(f64, f64), StepError> {
        let g = self
            .stepper
            .take_guards()
            .map_err(|e| Self::failed(world, e))?;
        Ok((g.deepest_overlap, g.fastest))
    }

    fn list(&self) -> anyhow::Result<(usize, u64)> {
        // The full list holds each pair at both of its beads.
        Ok((self.stepper.entries()? / 2, self.stepper.builds()? as u64))
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}
