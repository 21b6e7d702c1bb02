//! The renderer shared by the window and the headless front end: beads as one instanced draw
//! of ray-cast sphere impostors (exact silhouettes and depth), the walls as meshes (the chamber
//! translucent, the stirrer turning with the simulation), a cut plane that hides the beads and
//! walls on its far side (or everything outside a slab), and a colour map for speed, spin or
//! region. Shaders live in `shaders/*.wgsl`. [`Offscreen`] renders into a texture and reads
//! the pixels back, with no window or display.

pub mod camera;
pub mod field;
pub mod mesh;
pub mod offscreen;
pub mod snapshot;

pub use camera::{Camera, View};
pub use field::FieldImage;
pub use offscreen::{adapter_name, Offscreen};
pub use snapshot::{ColourBy, DeviceBeads, Instance, Snapshot, LEVELS};

use glam::{DVec3, Mat4, Vec3};
use wgpu::util::DeviceExt;

/// Format of the depth buffer the renderer draws with.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// How the cut plane hides things.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CutMode {
    Off,
    /// Hide what lies beyond the plane (dot(n, x) > offset).
    HideFar,
    /// Show only the slab |dot(n, x) − offset| ≤ half-thickness.
    Slab {
        half_thickness: f32,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutPlane {
    /// Unit normal (world).
    pub normal: Vec3,
    pub offset: f32,
    pub mode: CutMode,
}

impl Default for CutPlane {
    fn default() -> Self {
        CutPlane {
            normal: Vec3::Y,
            offset: 0.0,
            mode: CutMode::Off,
        }
    }
}

impl CutPlane {
    /// 0, 1 or 2 when the plane is normal to x, y or z (the planes a field can be gridded on).
    pub fn axis(&self) -> Option<usize> {
        [Vec3::X, Vec3::Y, Vec3::Z]
            .iter()
            .position(|a| *a == self.normal)
    }

    /// Whether a bead centre is hidden (the same rule as the shaders).
    pub fn hides(&self, p: Vec3) -> bool {
        let d = self.normal.dot(p) - self.offset;
        match self.mode {
            CutMode::Off => false,
            CutMode::HideFar => d > 0.0,
            CutMode::Slab { half_thickness } => d.abs() > half_thickness,
        }
    }

    /// Parses `AXIS=VALUE` (`y=0`), `AXIS=VALUE:THICKNESS` for a slab, or
    /// `NX,NY,NZ=VALUE` for a free normal; values in metres.
    pub fn parse(s: &str) -> Result<CutPlane, CutPlaneError> {
        let err = |problem: String| CutPlaneError {
            input: s.to_string(),
            problem,
        };
        let (n, rest) = s.split_once('=').ok_or_else(|| {
            err("expected AXIS=OFFSET[:THICKNESS], e.g. y=0 or x=0.1:0.0115".into())
        })?;
        let normal = match n.trim() {
            "x" => Vec3::X,
            "y" => Vec3::Y,
            "z" => Vec3::Z,
            other => {
                let v: Vec<f32> = other
                    .split(',')
                    .map(|c| c.trim().parse::<f32>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| err("normal must be x, y, z or NX,NY,NZ".into()))?;
                if v.len() != 3 || Vec3::from_slice(&v).length() == 0.0 {
                    return Err(err(
                        "normal must be x, y, z or three numbers, not all zero".into()
                    ));
                }
                Vec3::from_slice(&v).normalize()
            }
        };
        let num = |t: &str| {
            t.trim()
                .parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(format!("`{t}` is not a number")))
        };
        let (offset, mode) = match rest.split_once(':') {
            Some((o, t)) => {
                let t = num(t)?;
                if t <= 0.0 {
                    return Err(err("the slab thickness must be positive".into()));
                }
                (
                    num(o)?,
                    CutMode::Slab {
                        half_thickness: 0.5 * t,
                    },
                )
            }
            None => (num(rest)?, CutMode::HideFar),
        };
        Ok(CutPlane {
            normal,
            offset,
            mode,
        })
    }
}

/// A `--cut-plane` that cannot be read.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("cut plane `{input}`: {problem}")]
pub struct CutPlaneError {
    pub input: String,
    pub problem: String,
}

/// What one frame shows, besides the beads.
#[derive(Clone, Copy, Debug)]
pub struct FrameParams {
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    pub cut: CutPlane,
    /// Values mapped to the two ends of the colour map.
    pub range: (f32, f32),
    /// Stirrer angle, rad.
    pub stirrer_angle: f32,
    pub background: [f64; 3],
    pub show_walls: bool,
    /// Part of the target to draw into (x, y, width, height in pixels); None = all of it.
    /// The aspect ratio follows it.
    pub viewport: Option<[f32; 4]>,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Globals {
    view: [[f32; 4]; 4],
    proj: [[f32; 4]; 4],
    cut: [f32; 4],
    params: [f32; 4],
    stirrer: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Part {
    colour: [f32; 4],
    flags: [f32; 4],
}

struct MeshDraw {
    buffer: wgpu::Buffer,
    count: u32,
    bind: wgpu::BindGroup,
    translucent: bool,
}

/// The beads a frame draws.
#[derive(Clone, Copy, Debug)]
pub enum Beads<'a> {
    /// Copied out on the host: uploaded into the renderer's own instance buffer.
    Host(&'a [Instance]),
    /// Painted by the GPU stepper into a buffer of the renderer's device: drawn from there.
    Device(&'a DeviceBeads),
}

impl Snapshot {
    /// The snapshot's beads, wherever they are.
    pub fn drawn(&self) -> Beads<'_> {
        match &self.on_device {
            Some(d) => Beads::Device(d),
            None => Beads::Host(&self.beads),
        }
    }
}

/// GPU state for drawing a mill: pipelines, the colour map, the wall meshes, and an instance
/// buffer that grows when needed and is otherwise rewritten in place each frame (or the
/// stepper's, when the beads are painted on the device).
pub struct Renderer {
    globals: wgpu::Buffer,
    globals_bind: wgpu::BindGroup,
    spheres: wgpu::RenderPipeline,
    walls_opaque: wgpu::RenderPipeline,
    walls_translucent: wgpu::RenderPipeline,
    instances: wgpu::Buffer,
    capacity: usize,
    /// The stepper's painted beads, drawn instead of `instances` this frame.
    painted: Option<wgpu::Buffer>,
    count: u32,
    meshes: Vec<MeshDraw>,
    show_walls: bool,
    viewport: Option<[f32; 4]>,
    field_pipeline: wgpu::RenderPipeline,
    field_layout: wgpu::BindGroupLayout,
    /// The coarse-grained field on the cut plane, when one is set.
    field: Option<wgpu::BindGroup>,
}

/// The colour map as a 256 × 1 sRGB texture (the same map as [`crate::plot::colour`]).
fn colour_map_texture(device: &wgpu::Device, queue: &wgpu::Queue) -> wgpu::Texture {
    let texels: Vec<u8> = (0..256)
        .flat_map(|k| {
            let [r, g, b] = crate::plot::colour(k as f64 / 255.0);
            [r, g, b, 255]
        })
        .collect();
    device.create_texture_with_data(
        queue,
        &wgpu::TextureDescriptor {
            label: Some("colour map"),
            size: wgpu::Extent3d {
                width: 256,
                height: 1,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        &texels,
    )
}

impl Renderer {
    /// A renderer drawing into targets of `format`, with the meshes of `walls` bounded by
    /// `domain`.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        format: wgpu::TextureFormat,
        walls: &[crate::dem::Wall],
        domain: (DVec3, DVec3),
    ) -> Self {
        let sphere_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("spheres.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/spheres.wgsl").into()),
        });
        let wall_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("walls.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/walls.wgsl").into()),
        });
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: std::mem::size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let visible = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let globals_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[
                uniform_entry(0),
                texture_entry(1, true),
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: visible,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let cmap = colour_map_texture(device, queue);
        let cmap_view = cmap.create_view(&wgpu::TextureViewDescriptor::default());
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("colour map"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let globals_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &globals_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: globals.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&cmap_view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&sampler),
                },
            ],
        });
        let part_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("part"),
            entries: &[uniform_entry(0)],
        });
        let sphere_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("spheres"),
            bind_group_layouts: &[Some(&globals_layout)],
            immediate_size: 0,
        });
        let wall_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("walls"),
            bind_group_layouts: &[Some(&globals_layout), Some(&part_layout)],
            immediate_size: 0,
        });
        let depth = |write: bool| wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(write),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        };
        let instance_attrs = wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32];
        let spheres = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("spheres"),
            layout: Some(&sphere_layout),
            vertex: wgpu::VertexState {
                module: &sphere_shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: std::mem::size_of::<Instance>() as u64,
                    step_mode: wgpu::VertexStepMode::Instance,
                    attributes: &instance_attrs,
                })],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(depth(true)),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &sphere_shader,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let vertex_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let wall_pipeline = |translucent: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(if translucent {
                    "walls, translucent"
                } else {
                    "walls"
                }),
                layout: Some(&wall_layout),
                vertex: wgpu::VertexState {
                    module: &wall_shader,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<mesh::Vertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &vertex_attrs,
                    })],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(depth(!translucent)),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &wall_shader,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format,
                        blend: translucent.then_some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let walls_opaque = wall_pipeline(false);
        let walls_translucent = wall_pipeline(true);
        let (field_pipeline, field_layout) = field_pipeline(device, &globals_layout, format);

        let (fixed, turning) = mesh::build(walls, domain);
        let mut meshes = Vec::new();
        for (m, colour, turns, translucent) in [
            (&turning, [0.78, 0.80, 0.84, 1.0], 1.0, false),
            (&fixed, [0.55, 0.62, 0.72, 0.18], 0.0, true),
        ] {
            if m.vertices.is_empty() {
                continue;
            }
            let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("wall mesh"),
                contents: bytemuck::cast_slice(&m.vertices),
                usage: wgpu::BufferUsages::VERTEX,
            });
            let part = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("part"),
                contents: bytemuck::bytes_of(&Part {
                    colour,
                    flags: [turns, 0.0, 0.0, 0.0],
                }),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("part"),
                layout: &part_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: part.as_entire_binding(),
                }],
            });
            meshes.push(MeshDraw {
                buffer,
                count: m.vertices.len() as u32,
                bind,
                translucent,
            });
        }
        let capacity = 1024;
        let instances = Self::instance_buffer(device, capacity);
        Renderer {
            globals,
            globals_bind,
            spheres,
            walls_opaque,
            walls_translucent,
            instances,
            capacity,
            painted: None,
            count: 0,
            meshes,
            show_walls: true,
            viewport: None,
            field_pipeline,
            field_layout,
            field: None,
        }
    }

    /// Sets (or, with None, removes) the coarse-grained field drawn on the cut plane. Its
    /// texture is made anew on each call: the field changes a few times a second at most.
    pub fn set_field(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        field: Option<&FieldImage>,
    ) {
        self.field = field.filter(|f| f.size[0] > 0 && f.size[1] > 0).map(|f| {
            let texture = device.create_texture_with_data(
                queue,
                &wgpu::TextureDescriptor {
                    label: Some("field"),
                    size: wgpu::Extent3d {
                        width: f.size[0],
                        height: f.size[1],
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: wgpu::TextureFormat::R32Float,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                },
                wgpu::util::TextureDataOrder::LayerMajor,
                bytemuck::cast_slice(&f.values),
            );
            let corners: [[f32; 4]; 4] = f.corners.map(|c| c.extend(1.0).to_array());
            let quad = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("field quad"),
                contents: bytemuck::cast_slice(&corners),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("field"),
                layout: &self.field_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: quad.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::TextureView(&view),
                    },
                ],
            })
        });
    }

    fn instance_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("bead instances"),
            size: (capacity * std::mem::size_of::<Instance>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Uploads the frame's uniforms and the beads copied out on the host (beads painted on the
    /// device are drawn where they are). The instance buffer is reallocated only when the bead
    /// count outgrows it.
    pub fn prepare(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frame: &FrameParams,
        beads: Beads<'_>,
    ) {
        match beads {
            Beads::Host(beads) => {
                if beads.len() > self.capacity {
                    self.capacity = beads.len().next_power_of_two();
                    self.instances = Self::instance_buffer(device, self.capacity);
                }
                if !beads.is_empty() {
                    queue.write_buffer(&self.instances, 0, bytemuck::cast_slice(beads));
                }
                self.painted = None;
                self.count = beads.len() as u32;
            }
            Beads::Device(d) => {
                self.painted = Some(d.buffer.clone());
                self.count = d.count;
            }
        }
        self.show_walls = frame.show_walls;
        self.viewport = frame.viewport;
        let aspect = match frame.viewport {
            Some([_, _, w, h]) => w / h.max(1.0),
            None => frame.width as f32 / frame.height.max(1) as f32,
        };
        let (mode, half) = match frame.cut.mode {
            CutMode::Off => (0.0, 0.0),
            CutMode::HideFar => (1.0, 0.0),
            CutMode::Slab { half_thickness } => (2.0, half_thickness),
        };
        let (s, c) = frame.stirrer_angle.sin_cos();
        let g = Globals {
            view: frame.camera.view().to_cols_array_2d(),
            proj: frame.camera.projection(aspect).to_cols_array_2d(),
            cut: frame.cut.normal.extend(frame.cut.offset).to_array(),
            params: [mode, half, frame.range.0, frame.range.1],
            stirrer: [c, s, 0.0, 0.0],
        };
        queue.write_buffer(&self.globals, 0, bytemuck::bytes_of(&g));
    }

    /// A pass into `view` and `depth` that clears both (to `background`, linear RGB) and draws
    /// the frame prepared by [`Renderer::prepare`].
    pub fn draw_frame(
        &self,
        enc: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        depth: &wgpu::TextureView,
        background: [f64; 3],
    ) {
        let [r, g, b] = background;
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("mill"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        self.draw(&mut pass);
    }

    /// Records the draws into a pass whose targets have this renderer's format and
    /// [`DEPTH_FORMAT`]: beads and the stirrer first, then the translucent chamber.
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_bind_group(0, &self.globals_bind, &[]);
        if let Some([x, y, w, h]) = self.viewport {
            pass.set_viewport(x, y, w.max(1.0), h.max(1.0), 0.0, 1.0);
        }
        if self.count > 0 {
            pass.set_pipeline(&self.spheres);
            let beads = self.painted.as_ref().unwrap_or(&self.instances);
            pass.set_vertex_buffer(0, beads.slice(..));
            pass.draw(0..6, 0..self.count);
        }
        for translucent in [false, true] {
            if translucent {
                if let Some(bind) = &self.field {
                    pass.set_pipeline(&self.field_pipeline);
                    pass.set_bind_group(1, bind, &[]);
                    pass.draw(0..6, 0..1);
                }
            }
            if !self.show_walls {
                continue;
            }
            for m in self.meshes.iter().filter(|m| m.translucent == translucent) {
                pass.set_pipeline(if translucent {
                    &self.walls_translucent
                } else {
                    &self.walls_opaque
                });
                pass.set_bind_group(1, &m.bind, &[]);
                pass.set_vertex_buffer(0, m.buffer.slice(..));
                pass.draw(0..m.count, 0..1);
            }
        }
    }
}

/// A uniform buffer at `binding`, seen by both shader stages.
fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A 2-D float texture at `binding`, seen by both shader stages.
fn texture_entry(binding: u32, filterable: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

/// The pipeline of the field overlay and the layout of its bind group (corners, values): no
/// depth test or write, drawn over the opaque parts.
fn field_pipeline(
    device: &wgpu::Device,
    globals_layout: &wgpu::BindGroupLayout,
    format: wgpu::TextureFormat,
) -> (wgpu::RenderPipeline, wgpu::BindGroupLayout) {
    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("field.wgsl"),
        source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/field.wgsl").into()),
    });
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("field"),
        entries: &[uniform_entry(0), texture_entry(1, false)],
    });
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("field"),
        bind_group_layouts: &[Some(globals_layout), Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("field"),
        layout: Some(&pipeline_layout),
        vertex: wgpu::VertexState {
            module: &shader,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(false),
            depth_compare: Some(wgpu::CompareFunction::Always),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &shader,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    });
    (pipeline, layout)
}

/// The projection of a world point to pixel coordinates (x right, y down) of a frame.
pub fn project(frame: &FrameParams, p: Vec3) -> Option<(f32, f32)> {
    let aspect = frame.width as f32 / frame.height.max(1) as f32;
    let m: Mat4 = frame.camera.projection(aspect) * frame.camera.view();
    let c = m * p.extend(1.0);
    (c.w > 0.0).then(|| {
        (
            (c.x / c.w * 0.5 + 0.5) * frame.width as f32,
            (0.5 - c.y / c.w * 0.5) * frame.height as f32,
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cut_planes_parse_and_hide_the_far_side() {
        let c = CutPlane::parse("y=0.01").unwrap();
        assert!(c.hides(Vec3::new(0.0, 0.02, 0.0)));
        assert!(!c.hides(Vec3::new(0.0, 0.0, 0.0)));
        let s = CutPlane::parse("x=0.1:0.0115").unwrap();
        assert!(!s.hides(Vec3::new(0.105, 0.0, 0.0)));
        assert!(s.hides(Vec3::new(0.11, 0.0, 0.0)));
        let f = CutPlane::parse("1,1,0=0").unwrap();
        assert!((f.normal.length() - 1.0).abs() < 1e-6);
        for bad in ["y", "q=1", "0,0,0=1", "y=abc", "x=0:-1"] {
            assert!(CutPlane::parse(bad).is_err(), "{bad}");
        }
    }
}
