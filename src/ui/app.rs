//! The window: winit for the window and input, wgpu for the drawing (the shared renderer for
//! the mill, egui-wgpu for the panels), egui for the panels. Each frame takes the newest
//! snapshot from the simulation thread without waiting for it.

use super::panels::{self, Actions, Controls};
use super::sim::{Cmd, SimHandle, Status};
use crate::render::offscreen::ReadBack;
use crate::render::{Camera, ColourBy, FrameParams, Renderer, Snapshot, View, DEPTH_FORMAT};
use anyhow::{anyhow, Context, Result};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use winit::application::ApplicationHandler;
use winit::event::WindowEvent;
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Window, WindowId};

/// How the viewer is started.
#[derive(Clone, Debug)]
pub struct ViewOptions {
    pub scene: String,
    pub set: Vec<String>,
    /// Scale the scene to this many beads (`--beads`).
    pub beads: Option<usize>,
    /// Close after this many frames (scripted use).
    pub frames: Option<usize>,
    /// Save the last frame, panels included, as a PNG.
    pub screenshot: Option<PathBuf>,
    pub width: u32,
    pub height: u32,
    /// The cut plane to start with.
    pub cut: Option<crate::render::CutPlane>,
    /// Start with the coarse-grained field on the cut plane.
    pub field: bool,
}

struct Gpu {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    config: wgpu::SurfaceConfiguration,
    depth: wgpu::TextureView,
    renderer: Renderer,
    generation: u64,
    /// The coarse-grained field the renderer shows (compared by identity with the status's).
    field: Option<Arc<super::sim::LiveField>>,
    egui_state: egui_winit::State,
    egui_renderer: egui_wgpu::Renderer,
}

struct App {
    opts: ViewOptions,
    instance: wgpu::Instance,
    sim: SimHandle,
    gpu: Option<Gpu>,
    snap: Snapshot,
    status: Status,
    controls: Controls,
    camera: Camera,
    range: (f32, f32),
    /// Width / height of the 3-D view between the panels.
    aspect: f32,
    frames: usize,
    fps: f64,
    last_frame: Instant,
    error: Option<anyhow::Error>,
}

fn depth_view(device: &wgpu::Device, w: u32, h: u32) -> wgpu::TextureView {
    device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("depth"),
            size: wgpu::Extent3d {
                width: w.max(1),
                height: h.max(1),
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        })
        .create_view(&Default::default())
}

impl App {
    fn init_gpu(&mut self, event_loop: &ActiveEventLoop) -> Result<()> {
        let attrs = Window::default_attributes()
            .with_title(format!("beadmill — {}", self.status.scene))
            .with_inner_size(winit::dpi::PhysicalSize::new(
                self.opts.width,
                self.opts.height,
            ));
        let window = Arc::new(
            event_loop
                .create_window(attrs)
                .context("cannot open a window")?,
        );
        let surface = self
            .instance
            .create_surface(window.clone())
            .context("cannot draw into the window")?;
        let adapter = pollster::block_on(self.instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: Some(&surface),
            ..Default::default()
        }))
        .context("no graphics adapter for the window: install a Vulkan driver (Debian: mesa-vulkan-drivers)")?;
        let (device, queue) = pollster::block_on(
            adapter.request_device(&crate::gpu::device_descriptor(&adapter, "beadmill viewer")),
        )?;
        self.sim.share_device(crate::gpu::SharedDevice {
            device: device.clone(),
            queue: queue.clone(),
            info: adapter.get_info(),
        });
        let caps = surface.get_capabilities(&adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| f.is_srgb())
            .or(caps.formats.first().copied())
            .ok_or_else(|| anyhow!("the window surface offers no format"))?;
        let size = window.inner_size();
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            color_space: wgpu::SurfaceColorSpace::Auto,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: wgpu::PresentMode::AutoVsync,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps.alpha_modes[0],
            view_formats: vec![],
        };
        surface.configure(&device, &config);
        let renderer = Renderer::new(
            &device,
            &queue,
            format,
            &self.status.walls,
            self.status.domain,
        );
        let egui_state = egui_winit::State::new(
            egui::Context::default(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            window.theme(),
            Some(device.limits().max_texture_dimension_2d as usize),
        );
        let egui_renderer =
            egui_wgpu::Renderer::new(&device, format, egui_wgpu::RendererOptions::default());
        let depth = depth_view(&device, config.width, config.height);
        self.gpu = Some(Gpu {
            window,
            surface,
            device,
            queue,
            config,
            depth,
            renderer,
            generation: self.status.generation,
            field: None,
            egui_state,
            egui_renderer,
        });
        Ok(())
    }

    /// One frame: the newest snapshot and status, the panels and their commands, the drawing.
    fn frame(&mut self, event_loop: &ActiveEventLoop) -> Result<()> {
        self.sim.take_snapshot(&mut self.snap);
        self.status = self.sim.status();
        if self.gpu.is_none() {
            return Ok(());
        }
        self.follow_scene();
        self.tick();
        let before = self.controls.clone();
        let (out, central, actions) = self.panels();
        self.act(&before, actions, central);
        let last = self.opts.frames.is_some_and(|n| self.frames + 1 >= n);
        if !self.draw(out, central, last)? {
            return Ok(());
        }
        self.frames += 1;
        let gpu = self.gpu.as_ref().expect("a window");
        if last {
            event_loop.exit();
        } else {
            gpu.window.request_redraw();
        }
        Ok(())
    }

    /// A new scene (loaded, or reset with other walls): a renderer for its walls, the camera
    /// framing its domain, the controls at its values.
    fn follow_scene(&mut self) {
        let gpu = self.gpu.as_mut().expect("a window");
        if gpu.generation == self.status.generation {
            return;
        }
        gpu.renderer = Renderer::new(
            &gpu.device,
            &gpu.queue,
            gpu.config.format,
            &self.status.walls,
            self.status.domain,
        );
        gpu.generation = self.status.generation;
        gpu.field = None;
        self.camera = Camera::framing_aspect(
            self.status.domain.0.as_vec3(),
            self.status.domain.1.as_vec3(),
            View::Perspective,
            self.aspect,
        );
        self.controls = Controls::from_status(&self.status);
    }

    /// The frame rate (smoothed) and the colour range (following the beads when automatic).
    fn tick(&mut self) {
        let now = Instant::now();
        let dt = now.duration_since(self.last_frame).as_secs_f64();
        self.last_frame = now;
        self.fps = if self.fps == 0.0 {
            1.0 / dt.max(1e-6)
        } else {
            0.9 * self.fps + 0.1 / dt.max(1e-6)
        };
        self.range = if self.controls.auto_range {
            match self.controls.colour_by {
                ColourBy::Region => (0.0, 8.0),
                _ => {
                    let hi = self.snap.percentile(0.98).max(1e-6);
                    (0.0, (0.95 * self.range.1).max(hi))
                }
            }
        } else {
            self.controls.range
        };
    }

    /// The panels and the mouse on the 3-D view: egui's output, the view's rectangle between
    /// the panels, and the buttons pressed.
    fn panels(&mut self) -> (egui::FullOutput, egui::Rect, Actions) {
        let gpu = self.gpu.as_mut().expect("a window");
        let mut actions = Actions::default();
        let raw = gpu.egui_state.take_egui_input(&gpu.window);
        let presets: Vec<&str> = crate::scene::presets::ALL.iter().map(|p| p.name).collect();
        let (status, fps, range) = (&self.status, self.fps, self.range);
        let controls = &mut self.controls;
        let camera = &mut self.camera;
        let mut central = egui::Rect::NOTHING;
        let out = gpu.egui_state.egui_ctx().run_ui(raw, |ui| {
            egui::Panel::left("controls")
                .default_size(250.0)
                .show(ui, |ui| {
                    egui::ScrollArea::vertical().show(ui, |ui| {
                        actions = panels::controls_panel(ui, controls, status, &presets);
                    });
                });
            egui::Panel::right("readouts")
                .default_size(280.0)
                .show(ui, |ui| {
                    panels::readouts_panel(ui, status, fps, controls.colour_by, range);
                });
            egui::CentralPanel::default()
                .frame(egui::Frame::NONE)
                .show(ui, |ui| {
                    let rect = ui.max_rect();
                    central = rect;
                    let r = ui.allocate_rect(rect, egui::Sense::click_and_drag());
                    let d = r.drag_delta();
                    let pan = r.dragged_by(egui::PointerButton::Secondary)
                        || r.dragged_by(egui::PointerButton::Middle)
                        || (r.dragged_by(egui::PointerButton::Primary)
                            && ui.input(|i| i.modifiers.shift));
                    if pan {
                        camera.pan(d.x, d.y, rect.height());
                    } else if r.dragged_by(egui::PointerButton::Primary) {
                        camera.orbit(d.x, d.y);
                    }
                    if r.hovered() {
                        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
                        if scroll != 0.0 {
                            camera.zoom(scroll / 50.0);
                        }
                    }
                });
        });
        (out, central, actions)
    }

    /// Sends what the controls changed since `before` and the buttons pressed to the
    /// simulation; frames the camera when a view was asked for.
    fn act(&mut self, before: &Controls, actions: Actions, central: egui::Rect) {
        for c in self.controls.commands(before) {
            self.sim.send(c);
        }
        if actions.step {
            self.sim.send(Cmd::Step);
        }
        if actions.reset {
            self.sim.send(Cmd::Reset);
        }
        if central.is_positive() {
            self.aspect = central.width() / central.height();
        }
        if let Some(v) = actions.view {
            self.camera = Camera::framing_aspect(
                self.status.domain.0.as_vec3(),
                self.status.domain.1.as_vec3(),
                v,
                self.aspect,
            );
        }
        if let Some(name) = actions.load {
            self.sim.send(Cmd::Load(name));
        }
    }

    /// Draws the mill into the 3-D view and the panels over it, and presents the frame (into a
    /// screenshot too on the `last` frame when one is asked for). False when the surface was
    /// lost and has been configured again (nothing drawn).
    fn draw(&mut self, out: egui::FullOutput, central: egui::Rect, last: bool) -> Result<bool> {
        let gpu = self.gpu.as_mut().expect("a window");
        gpu.egui_state
            .handle_platform_output(&gpu.window, out.platform_output);
        let frame = match gpu.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f)
            | wgpu::CurrentSurfaceTexture::Suboptimal(f) => f,
            _ => {
                gpu.surface.configure(&gpu.device, &gpu.config);
                gpu.window.request_redraw();
                return Ok(false);
            }
        };
        let params = FrameParams {
            camera: self.camera,
            width: gpu.config.width,
            height: gpu.config.height,
            cut: self.controls.cut(),
            range: self.range,
            stirrer_angle: self.snap.stirrer_angle as f32,
            background: [0.06, 0.07, 0.09],
            show_walls: self.controls.show_walls,
            viewport: central.is_positive().then(|| {
                let k = out.pixels_per_point;
                let (w, h) = (gpu.config.width as f32, gpu.config.height as f32);
                let x0 = (central.min.x * k).clamp(0.0, w - 1.0);
                let y0 = (central.min.y * k).clamp(0.0, h - 1.0);
                [
                    x0,
                    y0,
                    (central.width() * k).min(w - x0),
                    (central.height() * k).min(h - y0),
                ]
            }),
        };
        let wanted = self.status.field.clone().filter(|_| {
            self.controls.field_plane().is_some() && self.controls.colour_by != ColourBy::Region
        });
        let same = match (&wanted, &gpu.field) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (None, None) => true,
            _ => false,
        };
        if !same {
            gpu.renderer
                .set_field(&gpu.device, &gpu.queue, wanted.as_deref().map(|f| &f.image));
            gpu.field = wanted;
        }
        gpu.renderer
            .prepare(&gpu.device, &gpu.queue, &params, self.snap.drawn());
        let prims = gpu
            .egui_state
            .egui_ctx()
            .tessellate(out.shapes, out.pixels_per_point);
        for (id, delta) in &out.textures_delta.set {
            for d in delta {
                gpu.egui_renderer
                    .update_texture(&gpu.device, &gpu.queue, *id, d);
            }
        }
        let sd = egui_wgpu::ScreenDescriptor {
            size_in_pixels: [gpu.config.width, gpu.config.height],
            pixels_per_point: out.pixels_per_point,
        };
        // The screenshot is drawn into a copyable texture as well, with the same passes.
        let shot = (last && self.opts.screenshot.is_some()).then(|| {
            gpu.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("screenshot"),
                size: wgpu::Extent3d {
                    width: gpu.config.width,
                    height: gpu.config.height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: gpu.config.format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            })
        });
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        let cmds = gpu
            .egui_renderer
            .update_buffers(&gpu.device, &gpu.queue, &mut enc, &prims, &sd);
        let surface_view = frame.texture.create_view(&Default::default());
        let shot_view = shot.as_ref().map(|t| t.create_view(&Default::default()));
        let views: Vec<&wgpu::TextureView> = std::iter::once(&surface_view)
            .chain(shot_view.as_ref())
            .collect();
        for view in views {
            gpu.renderer
                .draw_frame(&mut enc, view, &gpu.depth, params.background);
            let mut pass = enc
                .begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("panels"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Load,
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    ..Default::default()
                })
                .forget_lifetime();
            gpu.egui_renderer.render(&mut pass, &prims, &sd);
        }
        let readback = shot.as_ref().map(|t| {
            let r = ReadBack::new(&gpu.device, gpu.config.width, gpu.config.height);
            r.copy_from(&mut enc, t);
            r
        });
        gpu.queue.submit(cmds.into_iter().chain([enc.finish()]));
        gpu.queue.present(frame);
        for id in &out.textures_delta.free {
            gpu.egui_renderer.free_texture(id);
        }
        if let (Some(r), Some(path)) = (readback, &self.opts.screenshot) {
            let bgra = matches!(
                gpu.config.format,
                wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
            );
            let mut rgba = Vec::new();
            r.read(&gpu.device, bgra, &mut rgba)?;
            crate::headless::save_png(path, &rgba, gpu.config.width, gpu.config.height)?;
        }
        Ok(true)
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gpu.is_none() {
            if let Err(e) = self.init_gpu(event_loop) {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(gpu) = self.gpu.as_mut() else { return };
        let _ = gpu.egui_state.on_window_event(&gpu.window, &event);
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                gpu.config.width = size.width.max(1);
                gpu.config.height = size.height.max(1);
                gpu.surface.configure(&gpu.device, &gpu.config);
                gpu.depth = depth_view(&gpu.device, gpu.config.width, gpu.config.height);
                gpu.window.request_redraw();
            }
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.frame(event_loop) {
                    self.error = Some(e);
                    event_loop.exit();
                }
            }
            _ => {}
        }
    }
}

/// Opens the window and runs until it is closed (or `frames` have been drawn).
pub fn run(opts: ViewOptions) -> Result<()> {
    // The scene first: what is wrong with it is said before anything needs a display.
    let sim = SimHandle::start(&opts.scene, &opts.set, opts.beads)?;
    let event_loop = EventLoop::new().context(
        "cannot open a window: no display (set DISPLAY, or use `beadmill render` for frames without a screen; \
         under CI, run through xvfb-run)",
    )?;
    event_loop.set_control_flow(ControlFlow::Poll);
    // The GPU stepper shares the window's device (it paints the beads where it steps them).
    let instance = wgpu::Instance::new(crate::gpu::instance_descriptor(
        wgpu::InstanceDescriptor::new_with_display_handle_from_env(Box::new(
            event_loop.owned_display_handle(),
        )),
    ));
    let status = sim.status();
    // The panels take about 530 px of the width.
    let aspect = (opts.width as f32 - 530.0).max(200.0) / opts.height.max(1) as f32;
    let camera = Camera::framing_aspect(
        status.domain.0.as_vec3(),
        status.domain.1.as_vec3(),
        View::Perspective,
        aspect,
    );
    let mut controls = Controls::from_status(&status);
    if let Some(c) = opts.cut {
        controls.set_cut(c);
        controls.field = opts.field;
        if controls.field_plane().is_some() {
            sim.send(Cmd::Field(controls.field_plane()));
        }
    }
    let mut app = App {
        controls,
        opts,
        instance,
        sim,
        gpu: None,
        snap: Snapshot::default(),
        status,
        camera,
        range: (0.0, 1e-6),
        aspect,
        frames: 0,
        fps: 0.0,
        last_frame: Instant::now(),
        error: None,
    };
    event_loop
        .run_app(&mut app)
        .context("the window's event loop failed")?;
    match app.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
