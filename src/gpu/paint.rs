//! The beads drawn straight from the stepper's buffers (`shaders/paint.wgsl`): on the device
//! that steps them, a kernel writes each bead's instance (centre, radius, the value it is
//! coloured by) into a vertex buffer that the renderer draws, and counts the values into a
//! histogram for the colour range; only the histogram (about a kilobyte) comes back.

use super::stepper::{CELLS, OFFSETS, SPINS, VELOCITIES};
use super::{GpuError, Stepper, WORKGROUP};
use crate::analysis::regions::Regions;
use crate::render::{ColourBy, DeviceBeads, Instance, LEVELS};
use bytemuck::{Pod, Zeroable};

/// The painting kernels, compiled for a device.
pub struct Painter {
    layout: wgpu::BindGroupLayout,
    instances: wgpu::ComputePipeline,
    histogram: wgpu::ComputePipeline,
}

/// `Paint` in the shader.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Params {
    cell: f32,
    n: u32,
    row: u32,
    by: u32,
    radius: f32,
    length: f32,
    _pad: [u32; 2],
}

/// A stepper's beads as the renderer draws them, and what painting them needs.
pub struct Canvas {
    params: wgpu::Buffer,
    instances: wgpu::Buffer,
    /// The largest value's bits, then the histogram.
    levels: wgpu::Buffer,
    readback: wgpu::Buffer,
    bind: wgpu::BindGroup,
}

/// What a painting gives: the beads on the device and the histogram of their values.
pub struct Painted {
    pub beads: DeviceBeads,
    /// Beads per bin of the values, [`LEVELS`] bins from zero to `max`.
    pub levels: Vec<u32>,
    /// The largest value.
    pub max: f32,
}

impl Painter {
    pub fn new(device: &wgpu::Device) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("paint"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/paint.wgsl").into()),
        });
        let entry = |binding: u32, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let read = wgpu::BufferBindingType::Storage { read_only: true };
        let write = wgpu::BufferBindingType::Storage { read_only: false };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("paint"),
            entries: &[
                entry(0, wgpu::BufferBindingType::Uniform),
                entry(1, read),
                entry(2, read),
                entry(3, read),
                entry(4, read),
                entry(5, write),
                entry(6, write),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("paint"),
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
        Painter {
            instances: pipeline("instances_of_beads"),
            histogram: pipeline("histogram"),
            layout,
        }
    }
}

impl Stepper {
    /// The beads painted for the renderer as they stand after the steps submitted, coloured
    /// by `by` (by region within the chamber `regions`; without one every bead is in `1B`).
    /// The instance buffer is the stepper's own, painted over at each call; waits for the
    /// device to have done the steps and the painting, to read the histogram.
    pub fn paint(
        &mut self,
        painter: &Painter,
        by: ColourBy,
        regions: Option<&Regions>,
    ) -> Result<Painted, GpuError> {
        let n = self.n as u32;
        let row = n.div_ceil(WORKGROUP).min(65_535) * WORKGROUP;
        let (radius, length) = regions.map_or((1.0, 1.0), |g| (g.radius, g.length));
        let params = Params {
            cell: self.cell as f32,
            n,
            row,
            by: match by {
                ColourBy::Speed => 0,
                ColourBy::Spin => 1,
                ColourBy::Region => 2,
            },
            radius: radius as f32,
            length: length as f32,
            _pad: [0; 2],
        };
        if self.canvas.is_none() {
            self.canvas = Some(self.canvas(painter));
        }
        let c = self.canvas.as_ref().expect("made above");
        self.queue
            .write_buffer(&c.params, 0, bytemuck::bytes_of(&params));
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&c.levels, 0, None);
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_bind_group(0, &c.bind, &[]);
            for p in [&painter.instances, &painter.histogram] {
                pass.set_pipeline(p);
                pass.dispatch_workgroups(row / WORKGROUP, n.div_ceil(row), 1);
            }
        }
        enc.copy_buffer_to_buffer(&c.levels, 0, &c.readback, 0, None);
        self.queue.submit([enc.finish()]);
        let slice = c.readback.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::ReadBack(format!("{e:?}")))?;
        let levels: Vec<u32> = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::ReadBack(format!("{e:?}")))?;
            bytemuck::cast_slice::<u8, u32>(&view).to_vec()
        };
        c.readback.unmap();
        Ok(Painted {
            beads: DeviceBeads {
                buffer: c.instances.clone(),
                count: n,
            },
            max: f32::from_bits(levels[0]),
            levels: levels[1..].to_vec(),
        })
    }

    fn canvas(&self, painter: &Painter) -> Canvas {
        let d = &self.device;
        let buffer = |label, size: usize, usage| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        let params = buffer(
            "paint",
            std::mem::size_of::<Params>(),
            U::UNIFORM | U::COPY_DST,
        );
        let instances = buffer(
            "painted beads",
            self.n * std::mem::size_of::<Instance>(),
            U::STORAGE | U::VERTEX | U::COPY_SRC,
        );
        let levels = buffer("levels", 4 * (1 + LEVELS), U::STORAGE | U::COPY_SRC | U::COPY_DST);
        let readback = buffer("levels read back", 4 * (1 + LEVELS), U::COPY_DST | U::MAP_READ);
        let bound = [
            &params,
            &self.buffers[CELLS],
            &self.buffers[OFFSETS],
            &self.buffers[VELOCITIES],
            &self.buffers[SPINS],
            &instances,
            &levels,
        ];
        let entries: Vec<wgpu::BindGroupEntry> = bound
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupEntry {
                binding: k as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("paint"),
            layout: &painter.layout,
            entries: &entries,
        });
        Canvas {
            params,
            instances,
            levels,
            readback,
            bind,
        }
    }
}
