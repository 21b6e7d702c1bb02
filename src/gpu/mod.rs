//! The GPU engine's first kernel: the normal spring–dashpot contact evaluated in WGSL compute
//! (`shaders/contact.wgsl`) over a full neighbour list, one invocation per bead gathering its
//! own pairs (no float atomics, so the result is the same at every run on a device), in f32
//! with each position split into its cell's integer coordinates and an offset within the cell.
//! It runs on any wgpu adapter, the CPU Vulkan driver (lavapipe) included; its agreement with
//! the CPU law is `tests/gui/gpu.rs`. The stepper around it (integration, friction with
//! history, films, walls) is not built yet (docs/gpu.md).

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

/// A compute device with the contact kernel compiled.
pub struct Compute {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::ComputePipeline,
    /// "Vulkan llvmpipe (Cpu)" and the like.
    pub adapter: String,
}

/// Beads and their full neighbour list (every pair listed at both beads) for
/// [`Compute::normal_contact_forces`], with the contact's uniform coefficients.
pub struct ContactInput<'a> {
    pub x: &'a [DVec3],
    pub v: &'a [DVec3],
    pub radius: &'a [f64],
    /// `partners[start[i]..start[i + 1]]` are bead i's partners.
    pub start: &'a [u32],
    pub partners: &'a [u32],
    /// Normal stiffness, N/m, and damping, kg/s.
    pub kn: f64,
    pub gn: f64,
    pub dt: f64,
    /// Edge of the cells the positions are split by, m (a bead diameter or so).
    pub cell: f64,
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
}

const WORKGROUP: u32 = 64;

impl Compute {
    /// The first adapter wgpu offers (honouring `WGPU_BACKEND`), with the kernel compiled.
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
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("normal contact"),
            layout: None,
            module: &module,
            entry_point: Some("normal_contact"),
            compilation_options: Default::default(),
            cache: None,
        });
        Ok(Self {
            device,
            queue,
            pipeline,
            adapter: name,
        })
    }

    /// Each bead's total normal contact force, summed over its partners on the device.
    pub fn normal_contact_forces(&self, c: &ContactInput) -> Result<Vec<DVec3>, GpuError> {
        let n = c.x.len();
        if c.v.len() != n || c.radius.len() != n || c.start.len() != n + 1 {
            return Err(GpuError::Input(format!(
                "{n} positions, {} velocities, {} radii, {} list starts: expected n, n, n, n + 1",
                c.v.len(),
                c.radius.len(),
                c.start.len()
            )));
        }
        if c.start[n] as usize != c.partners.len() || c.partners.iter().any(|&j| j as usize >= n) {
            return Err(GpuError::Input(
                "the neighbour list does not fit the beads".into(),
            ));
        }
        if n == 0 {
            return Ok(Vec::new());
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
                .map(|v| [v.x as f32, v.y as f32, v.z as f32, 0.0])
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
        };
        let d = &self.device;
        let init = |label, contents: &[u8], usage| {
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        let storage = wgpu::BufferUsages::STORAGE;
        // A list with no pair still binds a buffer of one element.
        let partners: &[u32] = if c.partners.is_empty() {
            &[0]
        } else {
            c.partners
        };
        let buffers = [
            init(
                "params",
                bytemuck::bytes_of(&params),
                wgpu::BufferUsages::UNIFORM,
            ),
            init("cells", bytemuck::cast_slice(&cells), storage),
            init("offsets", bytemuck::cast_slice(&offsets), storage),
            init("velocities", bytemuck::cast_slice(&velocities), storage),
            init("start", bytemuck::cast_slice(c.start), storage),
            init("partners", bytemuck::cast_slice(partners), storage),
        ];
        let size = (16 * n) as u64;
        let forces = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("forces"),
            size,
            usage: storage | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("forces read-back"),
            size,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupEntry {
                binding: k as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        entries.push(wgpu::BindGroupEntry {
            binding: buffers.len() as u32,
            resource: forces.as_entire_binding(),
        });
        let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("contact"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let mut enc = d.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(gx, gy, 1);
        }
        enc.copy_buffer_to_buffer(&forces, 0, &readback, 0, size);
        self.queue.submit([enc.finish()]);
        let slice = readback.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        d.poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::ReadBack(format!("{e:?}")))?;
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::ReadBack(format!("{e:?}")))?;
            bytemuck::cast_slice::<u8, [f32; 4]>(&view)
                .iter()
                .map(|f| DVec3::new(f[0] as f64, f[1] as f64, f[2] as f64))
                .collect()
        };
        readback.unmap();
        Ok(out)
    }
}
