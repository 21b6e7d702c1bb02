//! The GPU engine's first pieces: the spring–dashpot contact (with Coulomb friction and
//! tangential history when asked) and velocity Verlet in WGSL compute (`shaders/contact.wgsl`),
//! over a full neighbour list that the device builds and rebuilds as the beads move (the
//! stretches carried over), one invocation per bead gathering its own pairs (no float atomics,
//! so a device gives the same result at every run), in f32 with each position split into its
//! cell's integer coordinates and an offset within the cell. It runs on any wgpu adapter, the
//! CPU Vulkan driver (lavapipe) included; its agreement with the CPU engine is
//! `tests/gui/gpu.rs`. Gravity, friction, the analytic walls (turning with the stirrer, their
//! torques summed) and the lubrication films, explicit or solved implicitly by conjugate
//! gradients on the device (`shaders/films.wgsl`), are there (docs/gpu.md).

use crate::dem::contact::PairCoeffs;
use crate::dem::lubrication::{LubricationModel, PairFactors, WallFactors};
use crate::dem::walls::{Rotation, Shape, Wall};
use bytemuck::{Pod, Zeroable};
use glam::DVec3;
use wgpu::util::DeviceExt;

mod engine;
mod input;
mod paint;
mod stepper;

pub use engine::{engine, maker_for, DeviceEngine};
pub use input::{speeds, Continued, Input, Walls, MAX_SPEED_STEPS};
pub use paint::{Painted, Painter};
pub use stepper::Stepper;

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
    /// The build plan's own group (`build_plan` in the shader).
    plan_layout: wgpu::BindGroupLayout,
    /// Writes the build's workgroups for its indirect dispatches.
    plan_build: wgpu::ComputePipeline,
    contact: wgpu::ComputePipeline,
    drift: wgpu::ComputePipeline,
    kick: wgpu::ComputePipeline,
    turn: wgpu::ComputePipeline,
    wall_contacts: wgpu::ComputePipeline,
    /// The neighbour list's build, in order, each with its name and what it runs over.
    build: Vec<(&'static str, wgpu::ComputePipeline, Over)>,
    /// The implicit films' kernels (`shaders/films.wgsl`).
    films: FilmKernels,
    /// "Vulkan llvmpipe (Cpu)" and the like.
    pub adapter: String,
    info: wgpu::AdapterInfo,
    /// Whether the device times passes (timestamp queries), for [`Stepper::profile`].
    pub timestamps: bool,
}

/// The implicit films' kernels, in the order a step dispatches them: the films collected, the
/// right-hand side and the first guess, then each solve's start, beginning, iterations (K p,
/// α, the update, β, the direction) and end, and the step's velocities from the drift velocity.
/// The beginnings, α and β plan the iterations' workgroups, so they bind the build plan.
#[derive(Clone)]
struct FilmKernels {
    build: wgpu::ComputePipeline,
    rhs: wgpu::ComputePipeline,
    guess: wgpu::ComputePipeline,
    start: [wgpu::ComputePipeline; 2],
    begin: [wgpu::ComputePipeline; 2],
    kp: wgpu::ComputePipeline,
    alpha: wgpu::ComputePipeline,
    update: wgpu::ComputePipeline,
    beta: wgpu::ComputePipeline,
    direction: wgpu::ComputePipeline,
    end_solve: wgpu::ComputePipeline,
    end: wgpu::ComputePipeline,
}

/// The most iterations the device gives one solve of the implicit films: `ls1-small`'s take
/// at most 9 at 1 Pa s, 28 at 10 Pa s and 94 at 100 Pa s at the default tolerance. Each
/// iteration's dispatches are recorded whether the solve needs them or not (with no
/// workgroups once it has converged), so a step records only a budget of them that follows
/// the iterations the solves have taken ([`Stepper`]).
pub const MAX_ITERATIONS: u64 = 128;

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

impl Sums {
    /// Summed in f64 from the device's vec4 pairs, one a bead (or a block of beads): torques,
    /// work and gravity's torque, then the three dissipations and the springs' energy.
    fn of(pairs: &[[f32; 4]]) -> Sums {
        pairs.chunks(2).fold(Sums::default(), |s, b| Sums {
            stirrer_torque: s.stirrer_torque + b[0][0] as f64,
            chamber_torque: s.chamber_torque + b[0][1] as f64,
            work: s.work + b[0][2] as f64,
            gravity_torque: s.gravity_torque + b[0][3] as f64,
            dissipated_contact: s.dissipated_contact + b[1][0] as f64,
            dissipated_friction: s.dissipated_friction + b[1][1] as f64,
            dissipated_films: s.dissipated_films + b[1][2] as f64,
            elastic: s.elastic + b[1][3] as f64,
        })
    }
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
    /// The bits of each axis's cell coordinates the buckets keep, and 1 where the beads are
    /// re-sorted at each build.
    grid: [u32; 4],
    /// 1 with implicit films, the square of their tolerance, their most iterations a solve.
    implicit: [f32; 4],
}

impl Params {
    /// The uniforms of `c`'s beads, with the dispatch's row and the buckets' bits per axis.
    fn of(c: &Input, row: u32, bits: [u32; 3]) -> Self {
        let mut params = Params {
            kn: c.kn as f32,
            gn: c.gn as f32,
            dt: c.dt as f32,
            cell: c.cell as f32,
            n: c.x.len() as u32,
            row,
            stride: ROW,
            buckets: 1 << bits.iter().sum::<u32>(),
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
            grid: [bits[0], bits[1], bits[2], c.resort as u32],
            implicit: match c.implicit {
                Some((tol, iterations)) => [
                    1.0,
                    (tol * tol) as f32,
                    iterations.min(MAX_ITERATIONS) as f32,
                    0.0,
                ],
                None => [0.0; 4],
            },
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

/// The bits of each axis's cell coordinates that the buckets keep (`bucket` in the shader):
/// the buckets are the cells of a grid of 2^bits cells an axis, wrapped around, in Morton order,
/// so that the beads sorted by bucket lie near in memory where they lie near in space. Each
/// axis has enough for the beads' extent in cells and half as much again, so that they spread
/// without wrapping; where that would be more than eight buckets a bead (or 2^25 buckets), the
/// widest axes give bits up (beads of cells that wrap onto one bucket are told apart by their
/// cells), and the grid has at least the scan's 256 buckets.
fn grid_bits(cells: &[[i32; 4]]) -> [u32; 3] {
    let budget = (8 * cells.len())
        .next_power_of_two()
        .trailing_zeros()
        .clamp(SCAN_BLOCK.trailing_zeros(), 25);
    let mut bits = [0u32; 3];
    for (a, b) in bits.iter_mut().enumerate() {
        let (lo, hi) = cells.iter().fold((i64::MAX, i64::MIN), |(lo, hi), k| {
            (lo.min(k[a] as i64), hi.max(k[a] as i64))
        });
        let extent = (hi - lo + 1) as u64;
        *b = (extent + extent / 2 + 2)
            .next_power_of_two()
            .trailing_zeros();
    }
    while bits.iter().sum::<u32>() > budget {
        let widest = (0..3).max_by_key(|&a| (bits[a], a)).expect("three axes");
        bits[widest] -= 1;
    }
    while bits.iter().sum::<u32>() < SCAN_BLOCK.trailing_zeros() {
        let narrowest = (0..3).min_by_key(|&a| (bits[a], a)).expect("three axes");
        bits[narrowest] += 1;
    }
    bits
}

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

/// A device and its queue, for the stepper and a renderer to share ([`Compute::on`],
/// `render::Offscreen::on`): the window's, or one [`open`] gives.
#[derive(Clone, Debug)]
pub struct SharedDevice {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
}

/// Opens the first adapter wgpu offers (honouring `WGPU_BACKEND`) as the stepper asks.
pub fn open() -> Result<SharedDevice, GpuError> {
    let instance = wgpu::Instance::new(instance_descriptor(
        wgpu::InstanceDescriptor::new_without_display_handle_from_env(),
    ));
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        ..Default::default()
    }))
    .map_err(|_| GpuError::NoAdapter)?;
    let (device, queue) =
        pollster::block_on(adapter.request_device(&device_descriptor(&adapter, "compute")))
            .map_err(|e| GpuError::Device(e.to_string()))?;
    Ok(SharedDevice {
        device,
        queue,
        info: adapter.get_info(),
    })
}

/// A bind group of `buffers` bound in order, the first at binding 0.
fn bind_in_order(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    buffers: &[&wgpu::Buffer],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = buffers
        .iter()
        .enumerate()
        .map(|(k, b)| wgpu::BindGroupEntry {
            binding: k as u32,
            resource: b.as_entire_binding(),
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &entries,
    })
}

/// The compute pipeline of `module`'s `entry` over `layout`.
fn compute_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    entry: &str,
) -> wgpu::ComputePipeline {
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: Some(layout),
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

/// How every instance of the program is made from `desc`, for drawing and computing alike.
///
/// Its backends are Vulkan, Metal and DX12, or those `WGPU_BACKEND` names: OpenGL only when
/// asked. Enumerating it loads the system's EGL, which leaves threads whose exit races EGL's own
/// exit handlers: a run that had written all its files then died of a double free, about one
/// run in seventy on a loaded machine (docs/gpu.md).
///
/// And wgpu checks each indirect dispatch's arguments against the limits with a dispatch of
/// its own; the build's come from `plan_build`, copies of grids the host sized within them
/// (`Over`), so the check would only double the dispatches it saves.
pub fn instance_descriptor(mut desc: wgpu::InstanceDescriptor) -> wgpu::InstanceDescriptor {
    desc.backends = wgpu::Backends::PRIMARY.with_env();
    desc.flags
        .remove(wgpu::InstanceFlags::VALIDATION_INDIRECT_CALL);
    desc
}

/// What the stepper asks of a device: the adapter's limits, and its timestamps where it has
/// them (for [`Stepper::profile`]).
pub fn device_descriptor<'a>(adapter: &wgpu::Adapter, what: &'a str) -> wgpu::DeviceDescriptor<'a> {
    wgpu::DeviceDescriptor {
        label: Some(what),
        required_features: adapter.features() & wgpu::Features::TIMESTAMP_QUERY,
        required_limits: adapter.limits(),
        ..Default::default()
    }
}

/// The vec4s of a bead's state that move with it when the beads are re-sorted, before its
/// walls' stretches (the shader's RECORD), and those of the implicit films' step besides (its
/// FILM_RECORD).
const RECORD: usize = 13;
const FILM_RECORD: usize = 6;

/// The build's kernels that re-sort the beads, dispatched only where asked (`Input::resort`).
const SORTING: [&str; 2] = ["order_buckets", "unshuffle"];

/// Values kept per slot on the device, `per` of them a bead, put in the order of the input
/// (`ids[s]` is the bead in slot s).
fn in_input_order<T: Copy>(ids: &[usize], per_slot: &[T], per: usize) -> Vec<T> {
    let mut out = per_slot.to_vec();
    for (s, &id) in ids.iter().enumerate() {
        out[id * per..(id + 1) * per].copy_from_slice(&per_slot[s * per..(s + 1) * per]);
    }
    out
}

/// Values in the order of the input, `per` a bead, put in the device's slots.
fn in_slot_order<T: Copy>(ids: &[usize], per_id: &[T], per: usize) -> Vec<T> {
    let mut out = per_id.to_vec();
    for (s, &id) in ids.iter().enumerate() {
        out[s * per..(s + 1) * per].copy_from_slice(&per_id[id * per..(id + 1) * per]);
    }
    out
}

/// The number of buffers `shaders/contact.wgsl` and `shaders/films.wgsl` bind, the first a
/// uniform, the rest storage.
const BINDINGS: usize = 32;

/// The kernels' source: the films' file uses the contact file's declarations.
const SOURCE: &str = concat!(
    include_str!("../../shaders/contact.wgsl"),
    include_str!("../../shaders/films.wgsl")
);

impl Compute {
    /// The first adapter wgpu offers (honouring `WGPU_BACKEND`), with the kernels compiled.
    pub fn new() -> Result<Self, GpuError> {
        Ok(Self::on(open()?))
    }

    /// The device the kernels run on, to draw on it too.
    pub fn shared(&self) -> SharedDevice {
        SharedDevice {
            device: self.device.clone(),
            queue: self.queue.clone(),
            info: self.info.clone(),
        }
    }

    /// The kernels compiled on a device opened elsewhere (the window's, so that it draws the
    /// beads from the stepper's buffers), with [`device_descriptor`]'s limits and features
    /// and an instance from [`instance_descriptor`].
    pub fn on(shared: SharedDevice) -> Self {
        let SharedDevice {
            device,
            queue,
            info,
        } = shared;
        let name = format!("{:?} {} ({:?})", info.backend, info.name, info.device_type);
        let timestamps = device.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("contact"),
            source: wgpu::ShaderSource::Wgsl(SOURCE.into()),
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
        let plan_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("build plan"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: false },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let planning_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("build plan"),
            bind_group_layouts: &[Some(&layout), Some(&plan_layout)],
            immediate_size: 0,
        });
        let plan_build = compute_pipeline(&device, &planning_layout, &module, "plan_build");
        let pipeline = |entry: &str| compute_pipeline(&device, &pipeline_layout, &module, entry);
        let planning = |entry: &str| compute_pipeline(&device, &planning_layout, &module, entry);
        let films = FilmKernels {
            build: pipeline("films_build"),
            rhs: pipeline("films_rhs"),
            guess: pipeline("films_guess"),
            start: [
                pipeline("films_start_drift"),
                pipeline("films_start_velocity"),
            ],
            begin: [planning("cg_begin_drift"), planning("cg_begin_velocity")],
            kp: pipeline("cg_kp"),
            alpha: planning("cg_alpha"),
            update: pipeline("cg_update"),
            beta: planning("cg_beta"),
            direction: pipeline("cg_direction"),
            end_solve: pipeline("cg_end"),
            end: pipeline("films_end"),
        };
        Self {
            films,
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
                ("order_buckets", Over::Buckets),
                ("rows", Over::Beads),
                ("commit", Over::Beads),
                ("unshuffle", Over::Beads),
                ("built", Over::Once),
            ]
            .into_iter()
            .map(|(entry, over)| (entry, pipeline(entry), over))
            .collect(),
            plan_build,
            device,
            queue,
            layout,
            plan_layout,
            adapter: name,
            info,
            timestamps,
        }
    }
}

#[cfg(test)]
mod tests {
    /// The buckets' grid. The stirred full mill's beads fill its chamber, 200 × 84 × 84 mm, in
    /// cells of 2.7 mm (1.8 mm and the skin of 0.9 mm): 75 × 32 × 32 cells, which get 7, 6 and
    /// 6 bits (each axis its extent and half again, 2¹⁹ buckets, none shared). Spread four times
    /// as far along x, the 128,000 beads would ask for 9, 6 and 6 bits: the widest axis gives
    /// one up, to eight buckets a bead, 2²⁰. Two beads far apart get the scan's 256 buckets,
    /// wrapped.
    #[test]
    fn the_buckets_hold_the_beads_extent_within_their_budget() {
        let beads = |nx: i32| -> Vec<[i32; 4]> {
            (0..128_000)
                .map(|k| [k % nx, (k / nx) % 32 - 16, (k / (32 * nx)) % 32 - 16, k])
                .collect()
        };
        assert_eq!(super::grid_bits(&beads(75)), [7, 6, 6]);
        let long = super::grid_bits(&beads(300));
        assert_eq!(long.iter().sum::<u32>(), 20, "{long:?}");
        let two = super::grid_bits(&[[0, 0, 0, 0], [1000, -3, 7, 1]]);
        assert_eq!(two.iter().sum::<u32>(), 8, "{two:?}");
    }

    /// No instance of the program enumerates OpenGL unless `WGPU_BACKEND` names it (see
    /// [`super::instance_descriptor`]); Vulkan, where lavapipe and the GPUs' drivers are, stays.
    #[test]
    fn instances_leave_opengl_out_unless_asked() {
        if std::env::var_os("WGPU_BACKEND").is_some() {
            eprintln!("skipped: WGPU_BACKEND is set");
            return;
        }
        let b = super::instance_descriptor(
            wgpu::InstanceDescriptor::new_without_display_handle_from_env(),
        )
        .backends;
        assert!(!b.contains(wgpu::Backends::GL), "{b:?}");
        assert!(b.contains(wgpu::Backends::VULKAN), "{b:?}");
    }
}
