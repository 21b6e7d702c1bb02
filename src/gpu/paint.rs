//! What a window's frame takes from the stepper without reading the beads back
//! (`shaders/paint.wgsl`): on the device that steps them, a kernel writes each bead's instance
//! (centre, radius, the value it is coloured by) into a vertex buffer that the renderer draws
//! and counts the values into a histogram for the colour range, and another adds the beads'
//! sums up by blocks of 256 beads; only the histogram (about a kilobyte) and the blocks' sums
//! (48 bytes a block) come back.

use super::stepper::{CELLS, OFFSETS, SEEN, SPINS, SUMS, VELOCITIES};
use super::{bind_in_order, compute_pipeline, GpuError, Stepper, Sums, WORKGROUP};
use crate::analysis::regions::Regions;
use crate::render::{ColourBy, DeviceBeads, Instance, LEVELS};
use bytemuck::{Pod, Zeroable};

/// The painting kernels, compiled for a device.
pub struct Painter {
    layout: wgpu::BindGroupLayout,
    instances: wgpu::ComputePipeline,
    histogram: wgpu::ComputePipeline,
    block_sums: wgpu::ComputePipeline,
}

/// Beads in a block of [`Stepper::take_block_sums`].
const BLOCK: usize = 256;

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
    /// Three vec4 a block of beads: its sums, then its counts.
    blocks: wgpu::Buffer,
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
                entry(7, read),
                entry(8, read),
                entry(9, write),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("paint"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = |entry: &str| compute_pipeline(device, &pipeline_layout, &module, entry);
        Painter {
            instances: pipeline("instances_of_beads"),
            histogram: pipeline("histogram"),
            block_sums: pipeline("block_sums"),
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
        let (n, row) = self.paint_grid();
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
        self.make_canvas(painter);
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
        self.queue.submit([enc.finish()]);
        let levels: Vec<u32> = self.read_raw(&c.levels, 1 + LEVELS)?;
        Ok(Painted {
            beads: DeviceBeads {
                buffer: c.instances.clone(),
                count: n,
            },
            max: f32::from_bits(levels[0]),
            levels: levels[1..].to_vec(),
        })
    }

    /// What [`Stepper::take_sums`] and [`Stepper::counts`] give — the walls' work, the
    /// torques and the dissipation since the last take (which start again from zero), the
    /// contacts and films at the last step — added up on the device by blocks of 256 beads, so
    /// that 48 bytes a block come back rather than 48 a bead. Each block's f32 sum is pairwise,
    /// within a few 2⁻²⁴ of its magnitude (the blocks then summed in f64); the counts are exact.
    pub fn take_block_sums(&mut self, painter: &Painter) -> Result<(Sums, (u64, u64)), GpuError> {
        let blocks = self.n.div_ceil(BLOCK);
        self.make_canvas(painter);
        let c = self.canvas.as_ref().expect("made above");
        let mut enc = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_bind_group(0, &c.bind, &[]);
            pass.set_pipeline(&painter.block_sums);
            pass.dispatch_workgroups((blocks as u32).div_ceil(WORKGROUP), 1, 1);
        }
        enc.clear_buffer(&self.buffers[SUMS], 0, None);
        self.queue.submit([enc.finish()]);
        let b: Vec<[f32; 4]> = self.read_raw(&c.blocks, 3 * blocks)?;
        let sums: Vec<[f32; 4]> = b.chunks(3).flat_map(|k| [k[0], k[1]]).collect();
        let (contacts, films) = b.chunks(3).fold((0.0, 0.0), |(c, f), k| {
            (c + k[2][2] as f64, f + k[2][3] as f64)
        });
        Ok((
            Sums::of(&sums),
            (contacts.round() as u64, films.round() as u64),
        ))
    }

    /// The beads and the rows of a two-dimensional dispatch over them.
    fn paint_grid(&self) -> (u32, u32) {
        let n = self.n as u32;
        (n, n.div_ceil(WORKGROUP).min(65_535) * WORKGROUP)
    }

    /// The canvas, made at the first call. Its parameters start as those of beads coloured by
    /// speed without regions: the block sums, which may come first, read only the bead count.
    fn make_canvas(&mut self, painter: &Painter) {
        if self.canvas.is_none() {
            self.canvas = Some(self.canvas(painter));
        }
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
        let levels = buffer(
            "levels",
            4 * (1 + LEVELS),
            U::STORAGE | U::COPY_SRC | U::COPY_DST,
        );
        let blocks = buffer(
            "block sums",
            48 * self.n.div_ceil(BLOCK),
            U::STORAGE | U::COPY_SRC,
        );
        let (n, row) = self.paint_grid();
        let first = Params {
            cell: self.cell as f32,
            n,
            row,
            by: 0,
            radius: 1.0,
            length: 1.0,
            _pad: [0; 2],
        };
        self.queue
            .write_buffer(&params, 0, bytemuck::bytes_of(&first));
        let bound = [
            &params,
            &self.buffers[CELLS],
            &self.buffers[OFFSETS],
            &self.buffers[VELOCITIES],
            &self.buffers[SPINS],
            &instances,
            &levels,
            &self.buffers[SUMS],
            &self.buffers[SEEN],
            &blocks,
        ];
        let bind = bind_in_order(d, "paint", &painter.layout, &bound);
        Canvas {
            params,
            instances,
            levels,
            blocks,
            bind,
        }
    }
}
