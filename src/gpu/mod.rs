//! The GPU engine's first pieces: the spring–dashpot contact (with Coulomb friction and
//! tangential history when asked) and velocity Verlet in WGSL compute (`shaders/contact.wgsl`),
//! over a full neighbour list that the device builds and rebuilds as the beads move (the
//! stretches carried over), one invocation per bead gathering its own pairs (no float atomics,
//! so a device gives the same result at every run), in f32 with each position split into its
//! cell's integer coordinates and an offset within the cell. It runs on any wgpu adapter, the
//! CPU Vulkan driver (lavapipe) included; its agreement with the CPU engine is
//! `tests/gui/gpu.rs`. Gravity and friction are there; films and walls are not yet
//! (docs/gpu.md).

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
    /// The neighbour list's build, in order, each with what it runs over.
    build: Vec<(wgpu::ComputePipeline, Over)>,
    /// "Vulkan llvmpipe (Cpu)" and the like.
    pub adapter: String,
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
    /// frictionless.
    pub friction: Option<(f64, f64, f64)>,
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
    gravity: [f32; 4],
    tangential: [f32; 4],
    list: [f32; 4],
}

const WORKGROUP: u32 = 64;

/// The entries of a bead's row of the neighbour list (at most the shader's MAX_STRIDE): a
/// bead in a dense pack has about 12 to 18 beads within a tenth of a diameter.
pub const ROW: u32 = 32;

/// What a kernel's invocations run over.
#[derive(Clone, Copy)]
enum Over {
    Beads,
    Buckets,
    /// One workgroup.
    Once,
}

/// The number of buffers `shaders/contact.wgsl` binds, the first a uniform, the rest storage.
const BINDINGS: usize = 20;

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
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("beadmill compute"),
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
            build: [
                ("clear", Over::Buckets),
                ("count", Over::Beads),
                ("scan", Over::Once),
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
        if n > 1 << 24 {
            return Err(GpuError::Input(format!("{n} beads: at most 2^24")));
        }
        let reach = 2.0 * c.radius.iter().fold(0.0f64, |m, &a| m.max(a)) + c.skin;
        if !(c.skin >= 0.0 && c.cell >= reach) {
            return Err(GpuError::Input(format!(
                "cells of {:e} m with a skin of {:e} m: a cell must hold the largest reach, \
                 two radii and the skin, {reach:e} m",
                c.cell, c.skin
            )));
        }
        // The position of each bead as its cell and its offset within it.
        let mut cells = Vec::with_capacity(n);
        let mut offsets = Vec::with_capacity(n);
        for (x, a) in c.x.iter().zip(c.radius) {
            let k = (*x / c.cell).floor();
            let o = *x - k * c.cell;
            cells.push([k.x as i32, k.y as i32, k.z as i32, 0]);
            offsets.push([o.x as f32, o.y as f32, o.z as f32, *a as f32]);
        }
        let velocities: Vec<[f32; 4]> =
            c.v.iter()
                .zip(c.mass)
                .map(|(v, m)| [v.x as f32, v.y as f32, v.z as f32, (1.0 / m) as f32])
                .collect();
        // The spatial hash: at least two buckets a bead.
        let buckets = (2 * n).next_power_of_two().max(64) as u32;
        // Dispatches in two dimensions past 65,535 workgroups, one row's width for all.
        let row = (n as u32).max(buckets + 1).div_ceil(WORKGROUP).min(65_535) * WORKGROUP;
        let grid = |count: u32| (row / WORKGROUP, count.div_ceil(row));
        let params = Params {
            kn: c.kn as f32,
            gn: c.gn as f32,
            dt: c.dt as f32,
            cell: c.cell as f32,
            n: n as u32,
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
            list: [c.skin as f32, 0.0, 0.0, 0.0],
        };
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
        let rw = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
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
        let flags = [1u32, 0, 0, 0];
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
            Over::Once => (1, 1),
        };
        let mut step = vec![(&self.drift, beads)];
        step.extend(self.build.iter().map(|(k, o)| (k, over(*o))));
        step.extend([(&self.contact, beads), (&self.kick, beads)]);
        let mut first: Vec<_> = self.build.iter().map(|(k, o)| (k, over(*o))).collect();
        first.push((&self.contact, beads));
        let s = Stepper {
            compute: self,
            n,
            cell: c.cell,
            step,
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
    /// A step's kernels, in order, with their workgroups.
    step: Vec<(&'c wgpu::ComputePipeline, (u32, u32))>,
    /// The buffers of `shaders/contact.wgsl`, indexed by binding.
    buffers: [wgpu::Buffer; BINDINGS],
    bind: wgpu::BindGroup,
}

/// The bindings read back.
const CELLS: usize = 1;
const OFFSETS: usize = 2;
const VELOCITIES: usize = 3;
const LENGTHS: usize = 5;
const PARTNERS: usize = 6;
const FORCES: usize = 7;
const SPINS: usize = 8;
const FLAGS: usize = 19;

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

    /// The list's flags: an error if a row overflowed.
    fn check(&self) -> Result<(), GpuError> {
        match self.flags()?[1] {
            0 => Ok(()),
            found => Err(GpuError::Crowded(found)),
        }
    }

    fn flags(&self) -> Result<[u32; 4], GpuError> {
        let f: Vec<u32> = self.read_raw(&self.buffers[FLAGS], 4)?;
        Ok([f[0], f[1], f[2], f[3]])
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

    /// The positions (from cells and offsets, in f64).
    pub fn positions(&self) -> Result<Vec<DVec3>, GpuError> {
        let cells: Vec<[i32; 4]> = self.read_raw(&self.buffers[CELLS], self.n)?;
        let offsets: Vec<[f32; 4]> = self.read_raw(&self.buffers[OFFSETS], self.n)?;
        Ok(cells
            .iter()
            .zip(&offsets)
            .map(|(k, o)| {
                DVec3::new(k[0] as f64, k[1] as f64, k[2] as f64) * self.cell
                    + DVec3::new(o[0] as f64, o[1] as f64, o[2] as f64)
            })
            .collect())
    }

    /// The velocities (after the last step's second half kick).
    pub fn velocities(&self) -> Result<Vec<DVec3>, GpuError> {
        self.read(&self.buffers[VELOCITIES])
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
