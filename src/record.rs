//! Recordings for the rerun viewer (`.rrd` files, or streamed to a viewer over gRPC).
//!
//! Entity paths:
//! - `world` — view coordinates (right-handed, z up), static;
//! - `world/chamber` — the fixed walls as a mesh, static;
//! - `world/stirrer` — the rotation of the stirrer about x, per sample, with its mesh
//!   (`world/stirrer/mesh`, static) beneath it;
//! - `world/beads` — the beads as points: positions, radii, colours by the chosen quantity;
//! - `metrics/{stirrer_torque, stirrer_power, kinetic_energy, rotational_energy, contacts,
//!   lubricated_pairs, dissipated_power}` — scalars per sample;
//! - `timing/<stage>` — seconds of wall time per simulated step in each stage, per sample;
//! - `camera/frame` — the rendered frames as PNG images, when asked;
//! - `analysis/mode_share`, `analysis/region_percent` — bar charts of the analysis at the end
//!   of the run, when the scene has `[analysis]`;
//! - `analysis/coarse_speed`, `analysis/coarse_spin` — the coarse-grained maps as images.
//!
//! Timelines: `step` (the step count) and `sim_time` (simulated seconds).

use crate::analysis::regions::Regions;
use crate::analysis::Results;
use crate::dem::{Stage, World};
use crate::render::mesh;
use crate::render::ColourBy;
use anyhow::{Context, Result};
use glam::DVec3;

/// Where a recording goes.
#[derive(Clone, Debug)]
pub enum Sink {
    File(std::path::PathBuf),
    /// A viewer or proxy, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
}

pub struct Recorder {
    rec: rerun::RecordingStream,
    /// Log every k-th bead.
    pub subsample: usize,
    pub colour_by: ColourBy,
    regions: Option<Regions>,
    last_stage_seconds: [f64; Stage::COUNT],
    last_steps: u64,
    last_dissipated: (f64, f64),
    positions: Vec<[f32; 3]>,
    radii: Vec<f32>,
    colours: Vec<[u8; 4]>,
    /// Bead states logged.
    pub samples: usize,
}

impl Recorder {
    pub fn new(
        sink: &Sink,
        name: &str,
        subsample: usize,
        colour_by: ColourBy,
        regions: Option<Regions>,
    ) -> Result<Self> {
        let builder = rerun::RecordingStreamBuilder::new("beadmill").recording_name(name);
        let rec = match sink {
            Sink::File(path) => builder
                .save(path)
                .with_context(|| format!("cannot write the recording {}", path.display()))?,
            Sink::Connect(url) => builder
                .connect_grpc_opts(url.clone())
                .with_context(|| format!("cannot stream to {url}"))?,
        };
        Ok(Recorder {
            rec,
            subsample: subsample.max(1),
            colour_by,
            regions,
            last_stage_seconds: [0.0; Stage::COUNT],
            last_steps: 0,
            last_dissipated: (0.0, 0.0),
            positions: Vec::new(),
            radii: Vec::new(),
            colours: Vec::new(),
            samples: 0,
        })
    }

    /// Logs the static parts: view coordinates and the wall meshes.
    pub fn log_geometry(&self, world: &World, domain: (DVec3, DVec3)) -> Result<()> {
        self.rec
            .log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        let (fixed, turning) = mesh::build(&world.walls, domain);
        for (path, m, colour) in [
            ("world/chamber", &fixed, [140u8, 158, 184, 60u8]),
            ("world/stirrer/mesh", &turning, [200, 204, 214, 255]),
        ] {
            if m.vertices.is_empty() {
                continue;
            }
            let pos: Vec<[f32; 3]> = m.vertices.iter().map(|v| v.pos).collect();
            let nrm: Vec<[f32; 3]> = m.vertices.iter().map(|v| v.normal).collect();
            self.rec.log_static(
                path,
                &rerun::Mesh3D::new(pos)
                    .with_vertex_normals(nrm)
                    .with_albedo_factor(rerun::Rgba32::from_unmultiplied_rgba(
                        colour[0], colour[1], colour[2], colour[3],
                    )),
            )?;
        }
        Ok(())
    }

    /// Logs one sample of the world: beads, stirrer angle, scalars and stage timings.
    pub fn log_sample(&mut self, world: &World, scale_max: Option<f32>) -> Result<()> {
        let rec = &self.rec;
        rec.set_time_sequence("step", world.steps as i64);
        rec.set_duration_secs("sim_time", world.time);
        let b = &world.beads;
        self.positions.clear();
        self.radii.clear();
        let mut values = Vec::with_capacity(b.len() / self.subsample + 1);
        // Every k-th bead by id, so that a subsampled recording follows the same beads.
        for i in world.slots_by_id().step_by(self.subsample) {
            let x = b.x[i];
            self.positions.push([x.x as f32, x.y as f32, x.z as f32]);
            self.radii.push(b.radius[i] as f32);
            values.push(match self.colour_by {
                ColourBy::Speed => b.v[i].length() as f32,
                ColourBy::Spin => b.w[i].length() as f32,
                ColourBy::Region => self.regions.map_or(0.0, |g| g.index(x) as f32),
            });
        }
        let hi = scale_max
            .unwrap_or_else(|| values.iter().copied().fold(0.0, f32::max))
            .max(1e-12);
        self.colours.clear();
        self.colours.extend(values.iter().map(|v| {
            let [r, g, b] = crate::plot::colour((*v / hi) as f64);
            [r, g, b, 255]
        }));
        rec.log(
            "world/beads",
            &rerun::Points3D::new(self.positions.iter().copied())
                .with_radii(self.radii.iter().copied())
                .with_colors(
                    self.colours
                        .iter()
                        .map(|c| rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], c[3])),
                ),
        )?;
        rec.log(
            "world/stirrer",
            &rerun::Transform3D::from_rotation(rerun::RotationAxisAngle::new(
                [1.0, 0.0, 0.0],
                rerun::Angle::from_radians(world.rotation.angle as f32),
            )),
        )?;
        let e = &world.energy;
        let dissipated = e.dissipated_contact + e.dissipated_friction + e.dissipated_lubrication;
        let power = if world.time > self.last_dissipated.0 {
            (dissipated - self.last_dissipated.1) / (world.time - self.last_dissipated.0)
        } else {
            0.0
        };
        self.last_dissipated = (world.time, dissipated);
        for (path, v) in [
            ("metrics/stirrer_torque", world.last.stirrer_torque),
            (
                "metrics/stirrer_power",
                world.last.stirrer_torque * world.rotation.omega,
            ),
            ("metrics/kinetic_energy", b.kinetic_energy()),
            ("metrics/rotational_energy", b.rotational_energy()),
            (
                "metrics/contacts",
                (world.last.contacts + world.last.wall_contacts) as f64,
            ),
            (
                "metrics/lubricated_pairs",
                world.last.lubricated_pairs as f64,
            ),
            ("metrics/dissipated_power", power),
        ] {
            rec.log(path, &rerun::Scalars::single(v))?;
        }
        let steps = world.steps.saturating_sub(self.last_steps).max(1) as f64;
        for s in Stage::ALL {
            let secs = world.timers.seconds(s);
            let per_step = (secs - self.last_stage_seconds[s as usize]).max(0.0) / steps;
            self.last_stage_seconds[s as usize] = secs;
            rec.log(
                format!("timing/{}", s.name()),
                &rerun::Scalars::single(per_step),
            )?;
        }
        self.last_steps = world.steps;
        self.samples += 1;
        Ok(())
    }

    /// Logs a rendered frame (PNG bytes) at the current time.
    pub fn log_frame(&self, png: Vec<u8>) -> Result<()> {
        self.rec.log(
            "camera/frame",
            &rerun::EncodedImage::from_file_contents(png),
        )?;
        Ok(())
    }

    /// Logs the analysis results at the current time.
    pub fn log_analysis(&self, r: &Results, maps: &[(String, Vec<u8>, [u32; 2])]) -> Result<()> {
        let shares: Vec<f64> = r.modes.iter().map(|m| 100.0 * m.share).collect();
        self.rec
            .log("analysis/mode_share", &rerun::BarChart::new(shares))?;
        if let Some(rows) = &r.regions {
            let p: Vec<f64> = rows.iter().map(|x| x.percent).collect();
            self.rec
                .log("analysis/region_percent", &rerun::BarChart::new(p))?;
        }
        for (name, rgba, size) in maps {
            self.rec.log(
                format!("analysis/{name}"),
                &rerun::Image::from_rgba32(rgba.clone(), *size),
            )?;
        }
        Ok(())
    }

    /// Flushes everything to the sink (waits for the network or the disk).
    pub fn finish(&self) -> Result<()> {
        self.rec
            .flush_blocking()
            .map_err(|e| anyhow::anyhow!("the recording could not be completed: {e}"))?;
        Ok(())
    }
}

impl crate::run::Observer for Recorder {
    fn sample(&mut self, world: &World) -> Result<()> {
        self.log_sample(world, None)
    }

    fn finish(&mut self, _world: &World, summary: &crate::output::Summary) -> Result<()> {
        if let Some(r) = &summary.analysis {
            let maps = match (&r.slab, &r.coarse) {
                (Some(slab), Some(f)) => crate::analysis::plots::coarse_rgba(slab, f, r.density),
                _ => Vec::new(),
            };
            self.log_analysis(r, &maps)?;
        }
        Recorder::finish(self)
    }
}
