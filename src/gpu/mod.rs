//! The GPU engine's first pieces: the spring–dashpot contact (with Coulomb friction and
//! tangential history when asked) and velocity Verlet in WGSL compute (`shaders/contact.wgsl`),
//! over a full neighbour list that the device builds and rebuilds as the beads move (the
//! stretches carried over), one invocation per bead gathering its own pairs (no float atomics,
//! so a device gives the same result at every run), in f32 with each position split into its
//! cell's integer coordinates and an offset within the cell. It runs on any wgpu adapter, the
//! CPU Vulkan driver (lavapipe) included; its agreement with the CPU engine is
//! `tests/gui/gpu.rs`. Gravity, friction, the analytic walls (turning with the stirrer, their
//! torques summed) and the explicit lubrication films are there (docs/gpu.md).

use crate::dem::contact::PairCoeffs;
use crate::dem::lubrication::{LubricationModel, PairFactors, WallFactors};
use crate::dem::walls::{Rotation, Shape, Wall};
use bytemuck::{Pod, Zeroable};
use glam::DVec3;
use wgpu::util::DeviceExt;

/// What stops the GPU kernels.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no graphics adapter: install a Vulkan driver (Debian: libvulkan1 mesa-vulkan-drivers, \
         which gives the CPU driver lavapipe), or run scripts/setup-debian.sh --render"
    )]
    NoAdapter,
    #[error("cannot open the graphics device: {0}")]
    Device(String),
    #[error("the graphics device was lost or the result could not be read back: {0}")]
    ReadBack(String),
    #[error("{0}")]
    Input(String),
    #[error(
        "bead {bead}'s state is no longer finite on the device: the step is too long for the \
         forces (check the scene with `beadmill check`)"
    )]
    NonFinite { bead: u32 },
    #[error(
        "bead {bead}'s centre went into {wall} on the device: the contact is too soft or the \
         step too long for the speeds (check the scene with `beadmill check`)"
    )]
    InWall { bead: u32, wall: String },
    #[error(
        "a bead has {0} beads within reach, more than the {ROW} a row of the neighbour list \
         holds: the beads overlap far more than a contact allows, or the skin is too wide"
    )]
    Crowded(u32),
}

/// A compute device with the kernels compiled.
pub struct Compute {
    device: wgpu::Device,
    queue: wgpu::Queue,
    layout: wgpu::BindGroupLayout,
    contact: wgpu::ComputePipeline,
    drift: wgpu::ComputePipeline,
    kick: wgpu::ComputePipeline,
    turn: wgpu::ComputePipeline,
    wall_contacts: wgpu::ComputePipeline,
    /// The neighbour list's build, in order, each with what it runs over.
    build: Vec<(wgpu::ComputePipeline, Over)>,
    /// "Vulkan llvmpipe (Cpu)" and the like.
    pub adapter: String,
    /// Whether the device times passes (timestamp queries), for [`Stepper::profile`].
    pub timestamps: bool,
}

/// Beads, with the contact's uniform coefficients and the neighbour list's skin.
pub struct Input<'a> {
    pub x: &'a [DVec3],
    pub v: &'a [DVec3],
    /// Spins, rad/s.
    pub w: &'a [DVec3],
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub inv_inertia: &'a [f64],
    /// Normal stiffness, N/m, and damping, kg/s.
    pub kn: f64,
    pub gn: f64,
    pub dt: f64,
    /// Edge of the cells the positions are split by and the neighbours found in, m: at least
    /// the largest reach (two radii and the skin).
    pub cell: f64,
    /// A pair is listed within a_i + a_j + skin, m; the list is rebuilt once a bead has moved
    /// half of it.
    pub skin: f64,
    /// The acceleration of gravity, m/s² (zero without it).
    pub gravity: DVec3,
    /// Coulomb friction with a tangential spring and dashpot: (k_t N/m, γ_t kg/s, μ); None:
    /// frictionless (at the walls too).
    pub friction: Option<(f64, f64, f64)>,
    /// The walls, if any.
    pub walls: Option<Walls<'a>>,
    /// Lubrication films, integrated explicitly (beads all alike), at the walls too where the
    /// model says so.
    pub films: Option<LubricationModel>,
    /// While the turning walls' speed changes (a ramp, a schedule): their angular velocity at
    /// each step to come, rad/s, the first for the first step; after the last they keep it.
    /// Empty: they turn at `walls.rotation.omega` throughout.
    pub speeds: Vec<f64>,
}

/// The most steps of a changing stirrer speed the device takes as a table (64 MiB of it).
pub const MAX_SPEED_STEPS: usize = 1 << 22;

/// The turning walls' angular velocity at each step from `time` on, while `drive` changes it:
/// as `dem::World::step` takes it, the speed at the end of each step.
pub fn speeds(drive: &crate::dem::Drive, time: f64, dt: f64) -> Result<Vec<f64>, GpuError> {
    let end = drive.last_change();
    let mut out = Vec::new();
    let mut t = time;
    while t < end {
        t += dt;
        out.push(drive.omega_at(t));
        if out.len() > MAX_SPEED_STEPS {
            return Err(GpuError::Input(format!(
                "the stirrer's speed changes for {:.3e} s, more than the {MAX_SPEED_STEPS} \
                 steps the device takes as a table: start the device after the last change",
                end - time
            )));
        }
    }
    Ok(out)
}

impl<'a> Input<'a> {
    /// A world as the device steps it: its beads and walls, its contact and friction, its
    /// films, gravity and skin, the stirrer at its angle turning at its present speed.
    /// Refused: what the device does not step yet (implicit films) and what it takes as
    /// uniform (the contact's and films' coefficients, so beads of one size).
    pub fn of_world(w: &'a crate::dem::World) -> Result<Self, GpuError> {
        let e = &w.effects;
        if e.lubrication.is_some() && w.lubrication_implicit() {
            return Err(GpuError::Input(
                "the GPU engine integrates the films explicitly only: set \
                 numerics.lubrication = \"explicit\" (at its smaller time step) or run on the CPU"
                    .into(),
            ));
        }
        let b = &w.beads;
        if b.is_empty() {
            return Err(GpuError::Input("no beads".into()));
        }
        if (e.contact.is_some() || e.lubrication.is_some()) && !b.monodisperse() {
            return Err(GpuError::Input(
                "the GPU engine takes one set of contact coefficients: beads of one size and \
                 density only"
                    .into(),
            ));
        }
        let (a, m) = (b.radius[0], b.mass[0]);
        let none = PairCoeffs::default();
        let (pair, wall) = match &e.contact {
            Some(cm) => (cm.pair(a, a, m, m), cm.wall(a, m)),
            None => (none, none),
        };
        let skin = w.skin();
        let outer = e.lubrication.map_or(0.0, |l| l.outer_cutoff);
        Ok(Input {
            x: &b.x,
            v: &b.v,
            w: &b.w,
            radius: &b.radius,
            mass: &b.mass,
            inv_inertia: &b.inv_inertia,
            kn: pair.kn,
            gn: pair.gn,
            dt: w.dt,
            cell: 2.0 * b.max_radius() * (1.0 + outer) + skin,
            skin,
            gravity: e.gravity.unwrap_or(DVec3::ZERO),
            friction: e.frictional().then_some((pair.kt, pair.gt, pair.mu)),
            walls: (!w.walls.is_empty()).then_some(Walls {
                walls: &w.walls,
                law: wall,
                rotation: w.rotation,
            }),
            films: e.lubrication,
            speeds: if w.walls.iter().any(|w| w.rotating) {
                speeds(&w.drive, w.time, w.dt)?
            } else {
                Vec::new()
            },
        })
    }
}

/// The analytic walls of a scene, at most [`MAX_WALLS`].
pub struct Walls<'a> {
    pub walls: &'a [Wall],
    /// The bead–wall contact's coefficients (`ContactModel::wall`; all beads alike).
    pub law: PairCoeffs,
    /// The turning walls' angle at the start and their angular velocity about x.
    pub rotation: Rotation,
}

/// "None" in the guards' flags.
const NONE: u32 = u32::MAX;

/// The walls a bead's mask can hold.
pub const MAX_WALLS: usize = 32;

/// A wall as `shaders/contact.wgsl` reads it.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GpuWall {
    kind: u32,
    rotating: u32,
    holes: u32,
    _pad: u32,
    cell: [i32; 4],
    offset: [f32; 4],
    normal: [f32; 4],
    size: [f32; 4],
}

/// What the device's guards saw over the steps ([`Stepper::take_guards`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Guards {
    /// The deepest overlap between two beads or a bead and a wall, as a fraction of the
    /// smaller diameter (`summary.json`'s `max_overlap`).
    pub deepest_overlap: f64,
    /// The highest bead speed at the end of a step, m/s (`max_speed`).
    pub fastest: f64,
}

/// The stirrer's angle as a 64-bit fraction of a turn and its exact increment a step.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Turning {
    hi: u32,
    lo: u32,
    step_hi: u32,
    step_lo: u32,
    dir: [f32; 2],
    omega: f32,
    taken: u32,
}

/// Turns as a 64-bit fixed-point fraction of a turn, wrapped into [0, 1) (a negative step is
/// its two's complement, so adding it turns backwards): rounded once, to 2⁻⁶⁴ of a turn.
fn turns(x: f64) -> u64 {
    ((x * 2f64.powi(64)).round() as i128).rem_euclid(1 << 64) as u64
}

/// A fraction of a cell in [0, 1) as the high and low words of a 64-bit fraction.
fn fraction(f: f64) -> (u32, u32) {
    let hi = (f * 2f64.powi(32)).floor();
    let lo = ((f * 2f64.powi(32) - hi) * 2f64.powi(32)).floor();
    (hi as u32, lo as u32)
}

/// A point as the integer coordinates of its cell and its offset within it.
fn split(x: DVec3, cell: f64) -> ([i32; 4], DVec3) {
    let k = (x / cell).floor();
    ([k.x as i32, k.y as i32, k.z as i32, 0], x - k * cell)
}

fn gpu_wall(w: &Wall, cell: f64) -> GpuWall {
    let (kind, point, normal, size, holes) = match w.shape {
        Shape::Plane { point, normal } => (0, point, normal, [0.0; 4], 0),
        Shape::CylinderInside { radius } => {
            (1, DVec3::ZERO, DVec3::ZERO, [radius, 0.0, 0.0, 0.0], 0)
        }
        Shape::CylinderOutside { radius } => {
            (2, DVec3::ZERO, DVec3::ZERO, [radius, 0.0, 0.0, 0.0], 0)
        }
        Shape::Disk {
            centre,
            half_thickness,
            radius,
            holes,
            hole_radius,
            pitch_radius,
        } => (
            3,
            DVec3::new(centre, 0.0, 0.0),
            DVec3::ZERO,
            [half_thickness, radius, hole_radius, pitch_radius],
            holes,
        ),
    };
    let (k, o) = split(point, cell);
    GpuWall {
        kind,
        rotating: w.rotating as u32,
        holes,
        _pad: 0,
        cell: k,
        offset: [o.x as f32, o.y as f32, o.z as f32, 0.0],
        normal: [normal.x as f32, normal.y as f32, normal.z as f32, 0.0],
        size: size.map(|v| v as f32),
    }
}

/// What the walls and gravity did, summed over beads and over the steps since the last
/// [`Stepper::take_sums`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sums {
    /// The torque about x of the contacts on the turning walls, N m, summed over steps (the
    /// stirrer's torque times the steps).
    pub stirrer_torque: f64,
    /// The same on the fixed walls, as the chamber feels it.
    pub chamber_torque: f64,
    /// The work the walls' motion did on the beads, J.
    pub work: f64,
    /// Gravity's torque about x on the beads, N m, summed over steps (at each second half
    /// kick).
    pub gravity_torque: f64,
    /// Dissipated by the contacts' normal dashpots (and the clip), J.
    pub dissipated_contact: f64,
    /// Dissipated by friction (the tangential slip and dashpot, and the springs of contacts
    /// that parted), J.
    pub dissipated_friction: f64,
    /// Dissipated by the films, J.
    pub dissipated_films: f64,
    /// The energy the contacts' springs hold after the last step, J (not a sum over steps).
    pub elastic: f64,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Params {
    kn: f32,
    gn: f32,
    dt: f32,
    cell: f32,
    n: u32,
    row: u32,
    stride: u32,
    buckets: u32,
    walls: u32,
    _pad: [u32; 3],
    gravity: [f32; 4],
    tangential: [f32; 4],
    list: [f32; 4],
    wall_normal: [f32; 4],
    wall_tangential: [f32; 4],
    film: [f32; 4],
    pair_factors: [[f32; 4]; 2],
    wall_factors: [[f32; 4]; 2],
}

impl Params {
    /// The uniforms of `c`'s beads, with the dispatch's row and the hash's buckets.
    fn of(c: &Input, row: u32, buckets: u32) -> Self {
        let mut params = Params {
            kn: c.kn as f32,
            gn: c.gn as f32,
            dt: c.dt as f32,
            cell: c.cell as f32,
            n: c.x.len() as u32,
            row,
            stride: ROW,
            buckets,
            gravity: [
                c.gravity.x as f32,
                c.gravity.y as f32,
                c.gravity.z as f32,
                0.0,
            ],
            tangential: match c.friction {
                Some((kt, gt, mu)) => [kt as f32, gt as f32, mu as f32, 1.0],
                None => [0.0; 4],
            },
            list: [
                c.skin as f32,
                c.films.map_or(0.0, |l| l.outer_cutoff) as f32,
                0.0,
                0.0,
            ],
            walls: c.walls.as_ref().map_or(0, |w| w.walls.len()) as u32,
            _pad: [0; 3],
            wall_normal: match &c.walls {
                // (the turning walls' speed is `Turning::omega`, changing with the stirrer's)
                Some(w) => [w.law.kn as f32, w.law.gn as f32, 0.0, 0.0],
                None => [0.0; 4],
            },
            wall_tangential: match &c.walls {
                Some(w) => [w.law.kt as f32, w.law.gt as f32, w.law.mu as f32, 0.0],
                None => [0.0; 4],
            },
            film: match c.films {
                Some(l) => [
                    l.viscosity as f32,
                    l.inner_cutoff as f32,
                    l.outer_cutoff as f32,
                    (l.walls as u32) as f32,
                ],
                None => [0.0; 4],
            },
            pair_factors: [[0.0; 4]; 2],
            wall_factors: [[0.0; 4]; 2],
        };
        if let Some(l) = c.films {
            let a = c.radius[0];
            let p = PairFactors::new(a, a).with_log_weight(l.log_weight());
            let w = WallFactors::new(a).with_log_weight(l.log_weight());
            params.pair_factors = [
                [p.xa_sing, p.xa_log, p.ya, p.yb11].map(|v| v as f32),
                [p.yb21, p.yc11, p.yc12, p.yc22].map(|v| v as f32),
            ];
            params.wall_factors = [
                [w.xa_sing, w.xa_log, w.ya, w.yb].map(|v| v as f32),
                [w.yc, a, 0.0, 0.0].map(|v| v as f32),
            ];
        }
        params
    }
}

const WORKGROUP: u32 = 64;

/// The buckets a workgroup of the scan takes (the shader's SCAN).
const SCAN_BLOCK: u32 = 256;

/// The entries of a bead's row of the neighbour list (at most the shader's MAX_STRIDE): a
/// bead in a dense pack has about 12 to 18 beads within a tenth of a diameter.
pub const ROW: u32 = 32;

/// What a kernel's invocations run over.
#[derive(Clone, Copy)]
enum Over {
    Beads,
    Buckets,
    /// A workgroup for each block of the scan's 256 buckets.
    Blocks,
    /// One workgroup.
    Once,
}

/// The number of buffers `shaders/contact.wgsl` binds, the first a uniform, the rest storage.
const BINDINGS: usize = 29;

impl Compute {
    /// The first adapter wgpu offers (honouring `WGPU_BACKEND`), with the kernels compiled.
    pub fn new() -> Result<Self, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|_| GpuError::NoAdapter)?;
        let info = adapter.get_info();
        let name = format!("{:?} {} ({:?})", info.backend, info.name, info.device_type);
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("beadmill compute"),
            required_features: adapter.features() & wgpu::Features::TIMESTAMP_QUERY,
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("contact"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/contact.wgsl").into()),
        });
        let entries: Vec<wgpu::BindGroupLayoutEntry> = (0..BINDINGS as u32)
            .map(|binding| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: if binding == 0 {
                        wgpu::BufferBindingType::Uniform
                    } else {
                        wgpu::BufferBindingType::Storage { read_only: false }
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("beads"),
            entries: &entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("beads"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Ok(Self {
            contact: pipeline("contact"),
            drift: pipeline("drift"),
            kick: pipeline("kick"),
            turn: pipeline("turn"),
            wall_contacts: pipeline("wall_contacts"),
            build: [
                ("clear", Over::Buckets),
                ("count", Over::Beads),
                ("scan_blocks", Over::Blocks),
                ("scan_totals", Over::Once),
                ("scan_add", Over::Blocks),
                ("place", Over::Beads),
                ("rows", Over::Beads),
                ("commit", Over::Beads),
                ("built", Over::Once),
            ]
            .into_iter()
            .map(|(entry, over)| (pipeline(entry), over))
            .collect(),
            device,
            queue,
            layout,
            adapter: name,
            timestamps,
        })
    }

    /// Each bead's total contact force, summed over its partners on the device (the dashpots
    /// see the velocities `v`; with friction the tangential springs start unstretched).
    pub fn contact_forces(&self, input: &Input) -> Result<Vec<DVec3>, GpuError> {
        let s = self.stepper(input)?;
        s.read(&s.buffers[FORCES])
    }

    /// The beads on the device, their neighbour list built and their forces computed once.
    pub fn stepper(&self, c: &Input) -> Result<Stepper<'_>, GpuError> {
        let n = c.x.len();
        let lens = [
            c.v.len(),
            c.w.len(),
            c.radius.len(),
            c.mass.len(),
            c.inv_inertia.len(),
        ];
        if lens.iter().any(|&l| l != n) {
            return Err(GpuError::Input(format!(
                "{n} positions; velocities, spins, radii, masses, inverse inertias {lens:?}: \
                 expected n of each"
            )));
        }
        if n == 0 {
            return Err(GpuError::Input("no beads".into()));
        }
        if c.x.iter().chain(c.v).chain(c.w).any(|v| !v.is_finite()) {
            return Err(GpuError::Input(
                "a position, velocity or spin is not finite".into(),
            ));
        }
        if n > 1 << 24 {
            return Err(GpuError::Input(format!("{n} beads: at most 2^24")));
        }
        let walls = c.walls.as_ref().map_or(&[][..], |w| w.walls);
        if walls.len() > MAX_WALLS {
            return Err(GpuError::Input(format!(
                "{} walls: at most {MAX_WALLS}",
                walls.len()
            )));
        }
        let a_max = c.radius.iter().fold(0.0f64, |m, &a| m.max(a));
        if c.films.is_some() && c.radius.iter().any(|&a| a != c.radius[0]) {
            return Err(GpuError::Input(
                "the GPU films take one set of resistance factors: beads of one size only".into(),
            ));
        }
        let outer = c.films.map_or(0.0, |l| l.outer_cutoff);
        let reach = 2.0 * a_max * (1.0 + outer) + c.skin;
        if !(c.skin >= 0.0 && c.cell >= reach) {
            return Err(GpuError::Input(format!(
                "cells of {:e} m with a skin of {:e} m: a cell must hold the largest reach, \
                 two radii (and the films' reach beyond them) and the skin, {reach:e} m",
                c.cell, c.skin
            )));
        }
        // The position of each bead as its cell and its offset within it.
        let mut cells = Vec::with_capacity(n);
        let mut offsets = Vec::with_capacity(n);
        let mut fractions = Vec::with_capacity(2 * n);
        for (x, a) in c.x.iter().zip(c.radius) {
            let (k, o) = split(*x, c.cell);
            cells.push(k);
            offsets.push([o.x as f32, o.y as f32, o.z as f32, *a as f32]);
            let f = (o / c.cell)
                .to_array()
                .map(|f| fraction(f.clamp(0.0, 1.0 - f64::EPSILON)));
            fractions.push([f[0].0, f[1].0, f[2].0, 0]);
            fractions.push([f[0].1, f[1].1, f[2].1, 0]);
        }
        let velocities: Vec<[f32; 4]> =
            c.v.iter()
                .zip(c.mass)
                .map(|(v, m)| [v.x as f32, v.y as f32, v.z as f32, (1.0 / m) as f32])
                .collect();
        // The spatial hash: at least two buckets a bead, and whole blocks of the scan's 256.
        let buckets = (2 * n).next_power_of_two().max(SCAN_BLOCK as usize) as u32;
        let blocks = buckets / SCAN_BLOCK;
        // Dispatches in two dimensions past 65,535 workgroups, one row's width for all.
        let row = (n as u32).max(buckets).div_ceil(WORKGROUP).min(65_535) * WORKGROUP;
        let grid = |count: u32| (row / WORKGROUP, count.div_ceil(row));
        let params = Params::of(c, row, buckets);
        let rotation = c.walls.as_ref().map_or(Rotation::default(), |w| w.rotation);
        let step = |omega: f64| turns(omega * c.dt / std::f64::consts::TAU);
        let (at, by) = (
            turns(rotation.angle / std::f64::consts::TAU),
            step(rotation.omega),
        );
        let turning = Turning {
            hi: (at >> 32) as u32,
            lo: at as u32,
            step_hi: (by >> 32) as u32,
            step_lo: by as u32,
            dir: [rotation.angle.cos() as f32, rotation.angle.sin() as f32],
            omega: rotation.omega as f32,
            taken: 0,
        };
        let mut speeds: Vec<[u32; 4]> = c
            .speeds
            .iter()
            .map(|&omega| {
                let by = step(omega);
                [(by >> 32) as u32, by as u32, (omega as f32).to_bits(), 1]
            })
            .collect();
        if speeds.is_empty() {
            speeds.push([0; 4]);
        }
        let mut gpu_walls: Vec<GpuWall> = walls.iter().map(|w| gpu_wall(w, c.cell)).collect();
        if gpu_walls.is_empty() {
            // A scene without walls still binds a buffer of one.
            gpu_walls.push(GpuWall::zeroed());
        }
        let spins: Vec<[f32; 4]> =
            c.w.iter()
                .zip(c.inv_inertia)
                .map(|(w, ii)| [w.x as f32, w.y as f32, w.z as f32, *ii as f32])
                .collect();
        let d = &self.device;
        let init = |label, contents: &[u8], usage| {
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        let rw = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST;
        let zeroed = |label, size: usize| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage: rw,
                mapped_at_creation: false,
            })
        };
        let zeros = vec![[0f32; 4]; n];
        let entries = n * ROW as usize;
        // The list starts stale: the first build runs with the first forces.
        let flags = [1u32, 0, 0, NONE, NONE, NONE, 0, 0];
        // In the order of their bindings.
        let buffers: [wgpu::Buffer; BINDINGS] = [
            init(
                "params",
                bytemuck::bytes_of(&params),
                wgpu::BufferUsages::UNIFORM,
            ),
            init("cells", bytemuck::cast_slice(&cells), rw),
            init("offsets", bytemuck::cast_slice(&offsets), rw),
            init("velocities", bytemuck::cast_slice(&velocities), rw),
            init(
                "end-of-step velocities",
                bytemuck::cast_slice(&velocities),
                rw,
            ),
            zeroed("row lengths", 8 * n),
            zeroed("partners", 4 * entries),
            init("forces", bytemuck::cast_slice(&zeros), rw),
            init("spins", bytemuck::cast_slice(&spins), rw),
            init("end-of-step spins", bytemuck::cast_slice(&spins), rw),
            init("torques", bytemuck::cast_slice(&zeros), rw),
            zeroed("history", 16 * entries),
            zeroed("new partners", 4 * entries),
            zeroed("new history", 16 * entries),
            zeroed("bucket starts", 4 * (buckets as usize + 1)),
            zeroed("bucket counts", 4 * buckets as usize),
            zeroed("beads by bucket", 4 * n),
            init("cells at the build", bytemuck::cast_slice(&cells), rw),
            init("offsets at the build", bytemuck::cast_slice(&offsets), rw),
            init("list flags", bytemuck::cast_slice(&flags), rw),
            init("walls", bytemuck::cast_slice(&gpu_walls), rw),
            zeroed("wall history", 16 * n * walls.len().max(1)),
            zeroed("wall masks", 4 * n),
            zeroed("sums", 32 * n),
            init("turning", bytemuck::bytes_of(&turning), rw),
            init("fractions", bytemuck::cast_slice(&fractions), rw),
            zeroed("scan blocks", 4 * blocks as usize),
            zeroed("guards seen", 8 * n),
            init("speeds", bytemuck::cast_slice(&speeds), rw),
        ];
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupEntry {
                binding: k as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("beads"),
            layout: &self.layout,
            entries: &entries,
        });
        let beads = grid(n as u32);
        let over = |o: Over| match o {
            Over::Beads => beads,
            Over::Buckets => grid(buckets),
            Over::Blocks => (blocks.min(65_535), blocks.div_ceil(65_535)),
            Over::Once => (1, 1),
        };
        // Without walls neither the stirrer's turning nor the wall contacts are dispatched.
        let mut forces = vec![(&self.contact, beads)];
        let mut step = vec![(&self.drift, beads)];
        let mut stages = vec!["drift"];
        if !walls.is_empty() {
            forces.push((&self.wall_contacts, beads));
            step.push((&self.turn, (1, 1)));
            stages.push("walls");
        }
        step.extend(self.build.iter().map(|(k, o)| (k, over(*o))));
        stages.extend(self.build.iter().map(|_| "neighbours"));
        step.extend(forces.iter().copied());
        stages.push("pairs");
        if !walls.is_empty() {
            stages.push("walls");
        }
        step.push((&self.kick, beads));
        stages.push("kick");
        let mut first: Vec<_> = self.build.iter().map(|(k, o)| (k, over(*o))).collect();
        first.extend(forces);
        let s = Stepper {
            compute: self,
            walls: walls.to_vec(),
            n,
            cell: c.cell,
            step,
            stages,
            buffers,
            bind,
        };
        s.run(&first, 1);
        s.check()?;
        Ok(s)
    }
}

/// Beads being stepped on the device: velocity Verlet with the contact, the neighbour list
/// rebuilt on the device when it goes stale.
pub struct Stepper<'c> {
    compute: &'c Compute,
    n: usize,
    cell: f64,
    /// The walls, to name one in a message.
    walls: Vec<Wall>,
    /// A step's kernels, in order, with their workgroups.
    step: Vec<(&'c wgpu::ComputePipeline, (u32, u32))>,
    /// The stage of the step each kernel belongs to, for [`Stepper::profile`].
    stages: Vec<&'static str>,
    /// The buffers of `shaders/contact.wgsl`, indexed by binding.
    buffers: [wgpu::Buffer; BINDINGS],
    bind: wgpu::BindGroup,
}

/// The bindings read back.
const CELLS: usize = 1;
const VELOCITIES: usize = 3;
const LENGTHS: usize = 5;
const PARTNERS: usize = 6;
const FORCES: usize = 7;
const SPINS: usize = 8;
const TORQUES: usize = 10;
const FLAGS: usize = 19;
const SUMS: usize = 23;
const FRACTIONS: usize = 25;
const TURNING: usize = 24;
const SEEN: usize = 27;

impl Stepper<'_> {
    /// Dispatches `kernels` in order, `times` over, and submits them.
    fn run(&self, kernels: &[(&wgpu::ComputePipeline, (u32, u32))], times: usize) {
        let c = self.compute;
        let mut enc = c.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_bind_group(0, &self.bind, &[]);
            for _ in 0..times {
                for (k, (gx, gy)) in kernels {
                    pass.set_pipeline(k);
                    pass.dispatch_workgroups(*gx, *gy, 1);
                }
            }
        }
        c.queue.submit([enc.finish()]);
    }

    /// `k` steps: each the first half kick and drift, the neighbour list rebuilt if a bead
    /// has moved half the skin since its last build, the forces at the new positions, the
    /// second half kick, as `dem::World::step` orders them. Fails if a row of the list
    /// overflowed on the way.
    pub fn steps(&mut self, k: usize) -> Result<(), GpuError> {
        const PER_SUBMIT: usize = 256;
        let mut left = k;
        while left > 0 {
            let m = left.min(PER_SUBMIT);
            self.run(&self.step, m);
            left -= m;
        }
        self.check()
    }

    /// `k` steps as [`Stepper::steps`] takes them, each kernel in a pass of its own timed on the
    /// device (timestamp queries at the pass's start and end): the device's seconds per step
    /// in each stage — drift, walls (the stirrer's turn and the wall contacts), neighbours (the
    /// list's nine kernels, which do nothing unless it is stale: a build's cost is spread over
    /// the steps between builds), pairs (contact and films) and kick — in the order of the
    /// step. None where the device has no timestamp queries.
    pub fn profile(&mut self, k: usize) -> Result<Option<Vec<(&'static str, f64)>>, GpuError> {
        let c = self.compute;
        if !c.timestamps || k == 0 {
            return Ok(None);
        }
        let m = self.step.len();
        let queries = c.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("stages"),
            ty: wgpu::QueryType::Timestamp,
            count: 2 * m as u32,
        });
        let resolved = c.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("stage times"),
            size: 16 * m as u64,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let tick = c.queue.get_timestamp_period() as f64 * 1e-9;
        let mut seconds = vec![0.0; m];
        for _ in 0..k {
            let mut enc = c.device.create_command_encoder(&Default::default());
            for (i, (kernel, (gx, gy))) in self.step.iter().enumerate() {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: None,
                    timestamp_writes: Some(wgpu::ComputePassTimestampWrites {
                        query_set: &queries,
                        beginning_of_pass_write_index: Some(2 * i as u32),
                        end_of_pass_write_index: Some(2 * i as u32 + 1),
                    }),
                });
                pass.set_bind_group(0, &self.bind, &[]);
                pass.set_pipeline(kernel);
                pass.dispatch_workgroups(*gx, *gy, 1);
            }
            enc.resolve_query_set(&queries, 0..2 * m as u32, &resolved, 0);
            c.queue.submit([enc.finish()]);
            let t: Vec<u64> = self.read_raw(&resolved, 2 * m)?;
            for (i, s) in seconds.iter_mut().enumerate() {
                *s += t[2 * i + 1].saturating_sub(t[2 * i]) as f64 * tick;
            }
        }
        self.check()?;
        let mut by_stage: Vec<(&'static str, f64)> = Vec::new();
        for (stage, s) in self.stages.iter().zip(&seconds) {
            let per_step = s / k as f64;
            match by_stage.iter_mut().find(|(n, _)| n == stage) {
                Some(e) => e.1 += per_step,
                None => by_stage.push((stage, per_step)),
            }
        }
        Ok(Some(by_stage))
    }

    /// The flags: an error if a row overflowed, a bead's state is not finite or a bead's
    /// centre went into a wall (the lowest such bead named, by its index in the input).
    fn check(&self) -> Result<(), GpuError> {
        let f = self.flags()?;
        if f[3] != NONE {
            return Err(GpuError::NonFinite { bead: f[3] });
        }
        if f[4] != NONE {
            return Err(GpuError::InWall {
                bead: f[4],
                wall: self
                    .walls
                    .get(f[5] as usize)
                    .map_or_else(|| format!("wall {}", f[5]), |w| w.describe()),
            });
        }
        match f[1] {
            0 => Ok(()),
            found => Err(GpuError::Crowded(found)),
        }
    }

    /// The turning walls' angle, rad in [0, 2π) (from its 64-bit fraction of a turn), and their
    /// angular velocity about x now, rad/s.
    pub fn stirrer(&self) -> Result<(f64, f64), GpuError> {
        let t: Vec<Turning> = self.read_raw(&self.buffers[TURNING], 1)?;
        let turns = (((t[0].hi as u64) << 32) | t[0].lo as u64) as f64 * 2f64.powi(-64);
        Ok((turns * std::f64::consts::TAU, t[0].omega as f64))
    }

    /// The guards of `summary.json` the device keeps per bead, over every step since the last
    /// call (or since the start, the first forces included); they start again from zero.
    pub fn take_guards(&mut self) -> Result<Guards, GpuError> {
        let per_bead: Vec<[f32; 2]> = self.read_raw(&self.buffers[SEEN], self.n)?;
        let c = self.compute;
        let mut enc = c.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&self.buffers[SEEN], 0, None);
        c.queue.submit([enc.finish()]);
        Ok(per_bead.iter().fold(Guards::default(), |g, b| Guards {
            deepest_overlap: g.deepest_overlap.max(b[0] as f64),
            fastest: g.fastest.max(b[1] as f64),
        }))
    }

    fn flags(&self) -> Result<[u32; 8], GpuError> {
        let f: Vec<u32> = self.read_raw(&self.buffers[FLAGS], 8)?;
        Ok(std::array::from_fn(|k| f[k]))
    }

    /// What the walls and gravity did and what was dissipated since the last call (or since
    /// the start, the first forces included), summed in f64 over the beads, with the springs'
    /// energy now; the device's sums start again from zero (each bead's in f32: take them every
    /// few hundred steps).
    pub fn take_sums(&mut self) -> Result<Sums, GpuError> {
        let per_bead: Vec<[f32; 4]> = self.read_raw(&self.buffers[SUMS], 2 * self.n)?;
        let c = self.compute;
        let mut enc = c.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&self.buffers[SUMS], 0, None);
        c.queue.submit([enc.finish()]);
        Ok(per_bead.chunks(2).fold(Sums::default(), |s, b| Sums {
            stirrer_torque: s.stirrer_torque + b[0][0] as f64,
            chamber_torque: s.chamber_torque + b[0][1] as f64,
            work: s.work + b[0][2] as f64,
            gravity_torque: s.gravity_torque + b[0][3] as f64,
            dissipated_contact: s.dissipated_contact + b[1][0] as f64,
            dissipated_friction: s.dissipated_friction + b[1][1] as f64,
            dissipated_films: s.dissipated_films + b[1][2] as f64,
            elastic: s.elastic + b[1][3] as f64,
        }))
    }

    /// How many times the neighbour list has been built (the first build included).
    pub fn builds(&self) -> Result<u32, GpuError> {
        Ok(self.flags()?[2])
    }

    /// Each bead's row of the neighbour list, in increasing order.
    pub fn neighbours(&self) -> Result<Vec<Vec<u32>>, GpuError> {
        let lengths: Vec<[u32; 2]> = self.read_raw(&self.buffers[LENGTHS], self.n)?;
        let partners: Vec<u32> = self.read_raw(&self.buffers[PARTNERS], self.n * ROW as usize)?;
        Ok(lengths
            .iter()
            .zip(partners.chunks(ROW as usize))
            .map(|(l, row)| row[..l[0] as usize].to_vec())
            .collect())
    }

    /// The positions (each from its cell and its 64-bit fraction of it, in f64).
    pub fn positions(&self) -> Result<Vec<DVec3>, GpuError> {
        let cells: Vec<[i32; 4]> = self.read_raw(&self.buffers[CELLS], self.n)?;
        let fractions: Vec<[u32; 4]> = self.read_raw(&self.buffers[FRACTIONS], 2 * self.n)?;
        Ok(cells
            .iter()
            .zip(fractions.chunks(2))
            .map(|(k, f)| {
                let at = |a: usize| {
                    (k[a] as f64
                        + (f[0][a] as f64 + f[1][a] as f64 * 2f64.powi(-32)) * 2f64.powi(-32))
                        * self.cell
                };
                DVec3::new(at(0), at(1), at(2))
            })
            .collect())
    }

    /// The velocities (after the last step's second half kick).
    pub fn velocities(&self) -> Result<Vec<DVec3>, GpuError> {
        self.read(&self.buffers[VELOCITIES])
    }

    /// Each bead's force at the last step (contacts and walls, without gravity).
    pub fn forces(&self) -> Result<Vec<DVec3>, GpuError> {
        self.read(&self.buffers[FORCES])
    }

    /// Each bead's torque at the last step.
    pub fn torques(&self) -> Result<Vec<DVec3>, GpuError> {
        self.read(&self.buffers[TORQUES])
    }

    /// The spins (after the last step's second half kick).
    pub fn spins(&self) -> Result<Vec<DVec3>, GpuError> {
        self.read(&self.buffers[SPINS])
    }

    fn read(&self, b: &wgpu::Buffer) -> Result<Vec<DVec3>, GpuError> {
        let raw: Vec<[f32; 4]> = self.read_raw(b, self.n)?;
        Ok(raw
            .iter()
            .map(|f| DVec3::new(f[0] as f64, f[1] as f64, f[2] as f64))
            .collect())
    }

    /// The first `count` elements of a buffer, copied back.
    fn read_raw<T: Pod>(&self, b: &wgpu::Buffer, count: usize) -> Result<Vec<T>, GpuError> {
        let c = self.compute;
        let size = (std::mem::size_of::<T>() * count) as u64;
        let readback = c.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut enc = c.device.create_command_encoder(&Default::default());
        enc.copy_buffer_to_buffer(b, 0, &readback, 0, size);
        c.queue.submit([enc.finish()]);
        let slice = readback.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        c.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::ReadBack(format!("{e:?}")))?;
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::ReadBack(format!("{e:?}")))?;
            bytemuck::cast_slice::<u8, T>(&view).to_vec()
        };
        readback.unmap();
        Ok(out)
    }
}
