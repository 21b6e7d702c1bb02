//! The GPU engine's first pieces: the spring–dashpot contact (with Coulomb friction and
//! tangential history when asked) and velocity Verlet in WGSL compute (`shaders/contact.wgsl`), over a full neighbour list, one invocation per bead
//! gathering its own pairs (no float atomics, so a device gives the same result at every run),
//! in f32 with each position split into its cell's integer coordinates and an offset within
//! the cell. It runs on any wgpu adapter, the CPU Vulkan driver (lavapipe) included; its
//! agreement with the CPU engine is `tests/gui/gpu.rs`. Gravity and friction are there; films,
//! walls and the neighbour list's build on the device are not yet (docs/gpu.md).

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
}

/// A compute device with the kernels compiled.
pub struct Compute {
    device: wgpu::Device,
    queue: wgpu::Queue,
    layout: wgpu::BindGroupLayout,
    contact: wgpu::ComputePipeline,
    drift: wgpu::ComputePipeline,
    kick: wgpu::ComputePipeline,
    /// "Vulkan llvmpipe (Cpu)" and the like.
    pub adapter: String,
}

/// Beads and their full neighbour list (every pair listed at both beads), with the contact's
/// uniform coefficients.
pub struct Input<'a> {
    pub x: &'a [DVec3],
    pub v: &'a [DVec3],
    /// Spins, rad/s.
    pub w: &'a [DVec3],
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub inv_inertia: &'a [f64],
    /// `partners[start[i]..start[i + 1]]` are bead i's partners.
    pub start: &'a [u32],
    pub partners: &'a [u32],
    /// Normal stiffness, N/m, and damping, kg/s.
    pub kn: f64,
    pub gn: f64,
    pub dt: f64,
    /// Edge of the cells the positions are split by, m (a bead diameter or so).
    pub cell: f64,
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
    _pad: [u32; 2],
    gravity: [f32; 4],
    tangential: [f32; 4],
}

const WORKGROUP: u32 = 64;

/// The buffers' bindings in `shaders/contact.wgsl`: (binding, read-only storage, uniform).
const BINDINGS: [(u32, bool, bool); 12] = [
    (0, true, true),
    (1, false, false),
    (2, false, false),
    (3, false, false),
    (4, false, false),
    (5, true, false),
    (6, true, false),
    (7, false, false),
    (8, false, false),
    (9, false, false),
    (10, false, false),
    (11, false, false),
];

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
        let entries: Vec<wgpu::BindGroupLayoutEntry> = BINDINGS
            .iter()
            .map(
                |&(binding, read_only, uniform)| wgpu::BindGroupLayoutEntry {
                    binding,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: if uniform {
                            wgpu::BufferBindingType::Uniform
                        } else {
                            wgpu::BufferBindingType::Storage { read_only }
                        },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            )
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

    /// The beads on the device, their forces computed once.
    pub fn stepper(&self, c: &Input) -> Result<Stepper<'_>, GpuError> {
        let n = c.x.len();
        let lens = [
            c.v.len(),
            c.w.len(),
            c.radius.len(),
            c.mass.len(),
            c.inv_inertia.len(),
        ];
        if lens.iter().any(|&l| l != n) || c.start.len() != n + 1 {
            return Err(GpuError::Input(format!(
                "{n} positions; velocities, spins, radii, masses, inverse inertias {lens:?}; {} \
                 list starts: expected n of each and n + 1 starts",
                c.start.len()
            )));
        }
        if n == 0 {
            return Err(GpuError::Input("no beads".into()));
        }
        if c.start[n] as usize != c.partners.len() || c.partners.iter().any(|&j| j as usize >= n) {
            return Err(GpuError::Input(
                "the neighbour list does not fit the beads".into(),
            ));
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
        let groups = (n as u32).div_ceil(WORKGROUP);
        let (gx, gy) = (groups.min(65_535), groups.div_ceil(65_535));
        let params = Params {
            kn: c.kn as f32,
            gn: c.gn as f32,
            dt: c.dt as f32,
            cell: c.cell as f32,
            n: n as u32,
            row: gx * WORKGROUP,
            _pad: [0; 2],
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
        // A list with no pair still binds a buffer of one element.
        let partners: &[u32] = if c.partners.is_empty() {
            &[0]
        } else {
            c.partners
        };
        let zeros = vec![[0f32; 4]; n];
        let no_stretch = vec![[0f32; 4]; partners.len()];
        let storage = wgpu::BufferUsages::STORAGE;
        // In the order of their bindings (`BINDINGS`).
        let buffers = [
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
            init("start", bytemuck::cast_slice(c.start), storage),
            init("partners", bytemuck::cast_slice(partners), storage),
            init("forces", bytemuck::cast_slice(&zeros), rw),
            init("spins", bytemuck::cast_slice(&spins), rw),
            init("end-of-step spins", bytemuck::cast_slice(&spins), rw),
            init("torques", bytemuck::cast_slice(&zeros), rw),
            init("history", bytemuck::cast_slice(&no_stretch), rw),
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
        let s = Stepper {
            compute: self,
            n,
            cell: c.cell,
            groups: (gx, gy),
            buffers,
            bind,
        };
        s.run(&[&self.contact]);
        Ok(s)
    }
}

/// Beads being stepped on the device: velocity Verlet with the contact, the neighbour list
/// fixed (given at the start).
pub struct Stepper<'c> {
    compute: &'c Compute,
    n: usize,
    cell: f64,
    groups: (u32, u32),
    /// The buffers of `shaders/contact.wgsl`, indexed by binding.
    buffers: [wgpu::Buffer; BINDINGS.len()],
    bind: wgpu::BindGroup,
}

/// The bindings read back.
const CELLS: usize = 1;
const OFFSETS: usize = 2;
const VELOCITIES: usize = 3;
const FORCES: usize = 7;
const SPINS: usize = 8;

impl Stepper<'_> {
    /// Dispatches `kernels` in order, each over every bead, and submits them.
    fn run(&self, kernels: &[&wgpu::ComputePipeline]) {
        let c = self.compute;
        let mut enc = c.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_bind_group(0, &self.bind, &[]);
            for k in kernels {
                pass.set_pipeline(k);
                pass.dispatch_workgroups(self.groups.0, self.groups.1, 1);
            }
        }
        c.queue.submit([enc.finish()]);
    }

    /// `k` steps: each the first half kick and drift, the forces at the new positions, the
    /// second half kick, as `dem::World::step` orders them.
    pub fn steps(&mut self, k: usize) {
        let c = self.compute;
        const PER_SUBMIT: usize = 256;
        let mut left = k;
        while left > 0 {
            let m = left.min(PER_SUBMIT);
            let kernels: Vec<&wgpu::ComputePipeline> = (0..m)
                .flat_map(|_| [&c.drift, &c.contact, &c.kick])
                .collect();
            self.run(&kernels);
            left -= m;
        }
    }

    /// The positions (from cells and offsets, in f64).
    pub fn positions(&self) -> Result<Vec<DVec3>, GpuError> {
        let cells: Vec<[i32; 4]> = self.read_raw(&self.buffers[CELLS])?;
        let offsets: Vec<[f32; 4]> = self.read_raw(&self.buffers[OFFSETS])?;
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
        let raw: Vec<[f32; 4]> = self.read_raw(b)?;
        Ok(raw
            .iter()
            .map(|f| DVec3::new(f[0] as f64, f[1] as f64, f[2] as f64))
            .collect())
    }

    /// A buffer of `n` 16-byte elements, copied back.
    fn read_raw<T: Pod>(&self, b: &wgpu::Buffer) -> Result<Vec<T>, GpuError> {
        let c = self.compute;
        let size = (16 * self.n) as u64;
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
