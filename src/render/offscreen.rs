//! Rendering without a window: a headless wgpu device (the CPU Vulkan driver, lavapipe, on a
//! machine without a GPU), a colour and a depth texture, and a read-back buffer.

use super::{Beads, FrameParams, Instance, Renderer, DEPTH_FORMAT};
use anyhow::{anyhow, Context, Result};
use glam::DVec3;

/// Colour format of offscreen frames: 8-bit sRGB RGBA, what PNG and video expect.
pub const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

pub struct Offscreen {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub renderer: Renderer,
    /// "Vulkan llvmpipe (Cpu)" and the like.
    pub adapter: String,
    width: u32,
    height: u32,
    colour: wgpu::Texture,
    depth: wgpu::Texture,
    readback: ReadBack,
    pixels: Vec<u8>,
}

/// A buffer a frame is copied into and read back from: wgpu pads each row to
/// `COPY_BYTES_PER_ROW_ALIGNMENT`, and the read strips the padding. Shared by the offscreen
/// target and the window's screenshot.
pub struct ReadBack {
    buffer: wgpu::Buffer,
    padded_row: u32,
    width: u32,
    height: u32,
}

impl ReadBack {
    pub fn new(device: &wgpu::Device, width: u32, height: u32) -> Self {
        let padded_row = (4 * width).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size: (padded_row * height) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        ReadBack {
            buffer,
            padded_row,
            width,
            height,
        }
    }

    /// Records the copy of `texture` (8-bit, 4 channels, this size) into the buffer.
    pub fn copy_from(&self, enc: &mut wgpu::CommandEncoder, texture: &wgpu::Texture) {
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
    }

    /// Waits for the submitted copy and writes the pixels into `out` as RGBA, rows top to
    /// bottom, opaque (`bgra`: the texture's channels are in B, G, R order).
    pub fn read(&self, device: &wgpu::Device, bgra: bool, out: &mut Vec<u8>) -> Result<()> {
        let slice = self.buffer.slice(..);
        slice.map_async(wgpu::MapMode::Read, |r| {
            r.expect("map the read-back buffer")
        });
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| anyhow!("graphics device lost: {e:?}"))?;
        out.clear();
        {
            let view = slice
                .get_mapped_range()
                .map_err(|e| anyhow!("cannot read the frame back: {e:?}"))?;
            for y in 0..self.height as usize {
                let row = &view[y * self.padded_row as usize..][..4 * self.width as usize];
                for px in row.chunks_exact(4) {
                    out.extend_from_slice(&if bgra {
                        [px[2], px[1], px[0], 255]
                    } else {
                        [px[0], px[1], px[2], 255]
                    });
                }
            }
        }
        self.buffer.unmap();
        Ok(())
    }
}

/// The graphics adapter `Offscreen` would draw on, as "backend name (type)", or `None` where the
/// machine has none (no Vulkan driver installed).
pub fn adapter_name() -> Option<String> {
    let adapter = pollster::block_on(instance().request_adapter(&adapter_options())).ok()?;
    Some(describe(&adapter.get_info()))
}

fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{:?} {} ({:?})", info.backend, info.name, info.device_type)
}

/// An instance without a window, made as every instance of the program is.
fn instance() -> wgpu::Instance {
    wgpu::Instance::new(crate::gpu::instance_descriptor(
        wgpu::InstanceDescriptor::new_without_display_handle_from_env(),
    ))
}

fn adapter_options() -> wgpu::RequestAdapterOptions<'static, 'static> {
    wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        ..Default::default()
    }
}

impl Offscreen {
    /// A device and targets of `width` × `height` for the walls of a scene.
    pub fn new(
        width: u32,
        height: u32,
        walls: &[crate::dem::Wall],
        domain: (DVec3, DVec3),
    ) -> Result<Self> {
        let adapter = pollster::block_on(instance().request_adapter(&adapter_options())).context(
            "no graphics adapter: install a Vulkan driver (Debian: libvulkan1 mesa-vulkan-drivers, \
             which gives the CPU driver lavapipe), or run scripts/setup-debian.sh --render",
        )?;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("beadmill offscreen"),
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .context("cannot open the graphics device")?;
        Self::on(
            device,
            queue,
            &adapter.get_info(),
            width,
            height,
            walls,
            domain,
        )
    }

    /// [`Offscreen::new`] on a device opened elsewhere (the GPU stepper's, so that it draws
    /// the beads the stepper paints).
    pub fn on(
        device: wgpu::Device,
        queue: wgpu::Queue,
        info: &wgpu::AdapterInfo,
        width: u32,
        height: u32,
        walls: &[crate::dem::Wall],
        domain: (DVec3, DVec3),
    ) -> Result<Self> {
        if width == 0 || height == 0 || width > 8192 || height > 8192 {
            return Err(anyhow!(
                "frame size {width}×{height}: width and height must be 1 … 8192"
            ));
        }
        let name = describe(info);
        let renderer = Renderer::new(&device, &queue, FORMAT, walls, domain);
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let target = |format, usage, label| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let colour = target(
            FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            "frame",
        );
        let depth = target(
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
            "depth",
        );
        let readback = ReadBack::new(&device, width, height);
        Ok(Offscreen {
            device,
            queue,
            renderer,
            adapter: name,
            width,
            height,
            colour,
            depth,
            readback,
            pixels: Vec::with_capacity((4 * width * height) as usize),
        })
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Renders one frame and returns its pixels: RGBA, 8 bits sRGB, rows top to bottom, opaque.
    pub fn render(&mut self, frame: &FrameParams, beads: &[Instance]) -> Result<&[u8]> {
        self.render_beads(frame, Beads::Host(beads))
    }

    /// [`Offscreen::render`] of beads wherever they are (painted on the device: that device
    /// must be this one, [`Offscreen::on`]).
    pub fn render_beads(&mut self, frame: &FrameParams, beads: Beads<'_>) -> Result<&[u8]> {
        let mut frame = *frame;
        frame.width = self.width;
        frame.height = self.height;
        self.renderer
            .prepare(&self.device, &self.queue, &frame, beads);
        let colour_view = self.colour.create_view(&Default::default());
        let depth_view = self.depth.create_view(&Default::default());
        let mut enc = self.device.create_command_encoder(&Default::default());
        self.renderer
            .draw_frame(&mut enc, &colour_view, &depth_view, frame.background);
        self.readback.copy_from(&mut enc, &self.colour);
        self.queue.submit([enc.finish()]);
        self.readback.read(&self.device, false, &mut self.pixels)?;
        Ok(&self.pixels)
    }
}
