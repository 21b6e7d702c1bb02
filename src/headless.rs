//! `beadmill render`: the simulation drawn offscreen frame by frame (no window, no display),
//! saved as PNG files, optionally piped to ffmpeg for an H.264 video, logged to a rerun
//! recording and written as VTK files. Frame k shows simulated time k / fps × `speed` (the
//! real-time factor: simulated seconds per second of video).

use crate::analysis::regions::Regions;
use crate::dem::World;
use crate::record::{Recorder, Sink};
use crate::render::{Camera, ColourBy, CutPlane, FrameParams, Offscreen, Snapshot, View};
use anyhow::{bail, Context, Result};
use glam::DVec3;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Instant;

/// Everything `render` was asked for.
#[derive(Clone, Debug)]
pub struct Job {
    pub out: PathBuf,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub frames: usize,
    /// Simulated seconds per second of video.
    pub speed: f64,
    pub view: View,
    /// Overrides of the view: yaw and pitch in degrees, distance as a factor of the framing.
    pub orbit: Option<(f32, f32, f32)>,
    pub cut: CutPlane,
    pub colour_by: ColourBy,
    /// Fixed colour range; None = 0 … the 98th percentile of the speeds, followed up at once and
    /// down by at most 5% a frame.
    pub range: Option<(f32, f32)>,
    pub video: Option<PathBuf>,
    pub png: bool,
    pub record: Option<Sink>,
    pub record_frames: bool,
    pub record_subsample: usize,
    pub vtk: Option<PathBuf>,
    pub progress: bool,
    /// Draw the coarse-grained field of this slab on the cut plane (with the bead density,
    /// kg/m³, that tells empty nodes).
    pub field: Option<(crate::analysis::coarse::Slab, f64)>,
}

/// Frames the coarse-grained field on the cut plane averages.
const FIELD_FRAMES: usize = 8;

/// Fails early, naming the Debian package, when ffmpeg is not installed.
pub fn require_ffmpeg() -> Result<()> {
    let ok = Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        bail!("--video needs ffmpeg, which was not found on PATH: install the Debian package `ffmpeg` (or run scripts/setup-debian.sh --render)");
    }
    Ok(())
}

/// An ffmpeg process reading raw RGBA frames on stdin and writing H.264 (yuv420p) MP4 to a
/// temporary file that is renamed into place when the video is complete.
struct Video {
    child: Child,
    tmp: PathBuf,
    dest: PathBuf,
}

impl Video {
    fn start(dest: &Path, width: u32, height: u32, fps: f64) -> Result<Self> {
        let name = dest
            .file_name()
            .map_or("video.mp4".into(), |n| n.to_string_lossy().to_string());
        let tmp = dest.with_file_name(format!(".{name}.{}.tmp.mp4", std::process::id()));
        let child = Command::new("ffmpeg")
            .args([
                "-y",
                "-loglevel",
                "error",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgba",
                "-s",
            ])
            .arg(format!("{width}x{height}"))
            .arg("-r")
            .arg(format!("{fps}"))
            .args([
                "-i",
                "-",
                "-c:v",
                "libx264",
                "-preset",
                "veryfast",
                "-crf",
                "20",
                "-pix_fmt",
                "yuv420p",
                "-movflags",
                "+faststart",
            ])
            .arg(&tmp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .spawn()
            .context("cannot start ffmpeg")?;
        Ok(Video {
            child,
            tmp,
            dest: dest.to_path_buf(),
        })
    }

    fn frame(&mut self, rgba: &[u8]) -> Result<()> {
        self.child
            .stdin
            .as_mut()
            .expect("ffmpeg stdin")
            .write_all(rgba)
            .context("ffmpeg stopped reading frames")
    }

    fn finish(mut self) -> Result<()> {
        drop(self.child.stdin.take());
        let status = self.child.wait().context("ffmpeg did not finish")?;
        if !status.success() {
            let _ = std::fs::remove_file(&self.tmp);
            bail!("ffmpeg failed ({status}); no video was written");
        }
        std::fs::rename(&self.tmp, &self.dest)
            .with_context(|| format!("cannot move the video to {}", self.dest.display()))
    }
}

impl Drop for Video {
    fn drop(&mut self) {
        if self.child.stdin.is_some() {
            let _ = self.child.kill();
            let _ = self.child.wait();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Encodes RGBA pixels as PNG bytes.
pub fn png_bytes(rgba: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    let mut buf = Vec::new();
    image::write_buffer_with_format(
        &mut std::io::Cursor::new(&mut buf),
        rgba,
        width,
        height,
        image::ExtendedColorType::Rgba8,
        image::ImageFormat::Png,
    )
    .context("PNG encoding failed")?;
    Ok(buf)
}

/// Saves RGBA pixels as a PNG file, atomically.
pub fn save_png(path: &Path, rgba: &[u8], width: u32, height: u32) -> Result<()> {
    crate::output::write_atomic(path, &png_bytes(rgba, width, height)?)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// What a finished render did.
#[derive(Clone, Debug)]
pub struct Done {
    pub frames: usize,
    pub render_s: f64,
    pub adapter: String,
    /// The run the frames show: steps, wall time, power, energy balance (also in
    /// `summary.json` beside the frames).
    pub summary: crate::output::Summary,
}

/// The camera of a job for a domain.
pub fn camera_for(job: &Job, domain: (DVec3, DVec3)) -> Camera {
    let mut cam = Camera::framing(domain.0.as_vec3(), domain.1.as_vec3(), job.view);
    if let Some((yaw, pitch, dist)) = job.orbit {
        cam.yaw = yaw.to_radians();
        cam.pitch = pitch.to_radians();
        cam.distance *= dist;
    }
    cam
}

/// Draws a frame at each sample of a run ([`crate::run::Observer`]): PNG files, the video's
/// frames and the recording's samples (with the frames as images when asked).
pub struct Frames {
    job: Job,
    off: Offscreen,
    camera: Camera,
    regions: Option<Regions>,
    recorder: Option<Recorder>,
    video: Option<Video>,
    snap: Snapshot,
    /// The upper end of the automatic colour range, as the last frame left it.
    auto_hi: f32,
    /// The last coarse-grained fields, for the mean drawn on the cut plane.
    fields: std::collections::VecDeque<crate::analysis::coarse::Field>,
    written: usize,
    render_s: f64,
}

impl Frames {
    /// Opens what the job writes into (its folder, the video, the recording) for `world`; the
    /// first frame drawn is frame `first` (a render resumed after that many).
    pub fn new(
        job: &Job,
        world: &World,
        domain: (DVec3, DVec3),
        regions: Option<Regions>,
        name: &str,
        first: usize,
    ) -> Result<Self> {
        if job.video.is_some() {
            require_ffmpeg()?;
            if job.width % 2 == 1 || job.height % 2 == 1 {
                bail!(
                    "--video needs an even width and height (H.264 in yuv420p), got {}×{}",
                    job.width,
                    job.height
                );
            }
        }
        std::fs::create_dir_all(&job.out)
            .with_context(|| format!("cannot create {}", job.out.display()))?;
        let off = Offscreen::new(job.width, job.height, &world.walls, domain)?;
        let recorder = match &job.record {
            Some(sink) => {
                let r = Recorder::new(sink, name, job.record_subsample, job.colour_by, regions)?;
                r.log_geometry(world, domain)?;
                Some(r)
            }
            None => None,
        };
        let video = match &job.video {
            Some(p) => Some(Video::start(p, job.width, job.height, job.fps)?),
            None => None,
        };
        Ok(Self {
            job: job.clone(),
            off,
            camera: camera_for(job, domain),
            regions,
            recorder,
            video,
            snap: Snapshot::default(),
            auto_hi: 0.0,
            fields: Default::default(),
            written: first,
            render_s: 0.0,
        })
    }

    /// The adapter that draws.
    pub fn adapter(&self) -> &str {
        &self.off.adapter
    }

    /// Seconds spent drawing so far.
    pub fn render_s(&self) -> f64 {
        self.render_s
    }

    /// Frames written so far.
    pub fn written(&self) -> usize {
        self.written
    }

    fn draw(&mut self, world: &World) -> Result<()> {
        let job = &self.job;
        let k = self.written;
        self.snap.fill(world, job.colour_by, self.regions.as_ref());
        let r = match (job.range, job.colour_by) {
            (Some(r), _) => r,
            (None, ColourBy::Region) => (0.0, 8.0),
            (None, _) => {
                // Follows the 98th percentile up at once and down slowly, so the colours
                // neither saturate when the stirrer starts nor flicker from frame to frame.
                let hi = self
                    .snap
                    .percentile(0.98)
                    .max(0.95 * self.auto_hi)
                    .max(1e-6);
                self.auto_hi = hi;
                (0.0, hi)
            }
        };
        let frame = FrameParams {
            camera: self.camera,
            width: job.width,
            height: job.height,
            cut: job.cut,
            range: r,
            stirrer_angle: self.snap.stirrer_angle as f32,
            background: [0.06, 0.07, 0.09],
            show_walls: true,
            viewport: None,
        };
        if let Some((slab, density)) = &job.field {
            use crate::analysis::coarse;
            self.fields.push_back(coarse::snapshot(slab, &world.beads));
            if self.fields.len() > FIELD_FRAMES {
                self.fields.pop_front();
            }
            let all: Vec<&coarse::Field> = self.fields.iter().collect();
            if let Some(mean) = coarse::mean(&all) {
                let spin = job.colour_by == ColourBy::Spin;
                let image = crate::render::FieldImage::on_slab(slab, &mean, *density, spin);
                self.off
                    .renderer
                    .set_field(&self.off.device, &self.off.queue, Some(&image));
            }
        }
        let t = Instant::now();
        let pixels = self.off.render(&frame, &self.snap.beads)?;
        self.render_s += t.elapsed().as_secs_f64();
        if job.png {
            save_png(
                &job.out.join(format!("frame_{k:05}.png")),
                pixels,
                job.width,
                job.height,
            )?;
        }
        if let Some(v) = &mut self.video {
            v.frame(pixels)?;
        }
        if let Some(rec) = &mut self.recorder {
            rec.log_sample(world, Some(r.1))?;
            if job.record_frames {
                rec.log_frame(png_bytes(pixels, job.width, job.height)?)?;
            }
        }
        self.written += 1;
        Ok(())
    }
}

impl crate::run::Observer for Frames {
    fn sample(&mut self, world: &World) -> Result<()> {
        // The run's last step is a sample too; a frame more than asked is not drawn.
        if self.written < self.job.frames {
            self.draw(world)?;
        }
        Ok(())
    }

    /// Completes the video (renamed into place) and the recording.
    fn finish(&mut self, _world: &World, _summary: &crate::output::Summary) -> Result<()> {
        if let Some(v) = self.video.take() {
            v.finish()?;
        }
        if let Some(r) = &self.recorder {
            r.finish()?;
        }
        Ok(())
    }
}

/// Renders `job.frames` frames of a built scene: a run whose samples are the frames (one
/// every `speed / fps` simulated seconds, the first at t = 0), so that the frames come with
/// the run's `timeseries.csv`, `summary.json` and `beads.csv` in the same folder, and with its
/// guards. Starts as [`crate::run::run`] does: from a checkpoint, settling the scene's beads,
/// or where an interrupted render into the same folder stopped (PNG frames only). `done.frames`
/// counts the frames this call drew.
#[allow(clippy::too_many_arguments)]
pub fn render(
    job: &Job,
    scene: &crate::scene::Scene,
    origin: &str,
    built: crate::scene::Built,
    start: crate::run::Start,
    domain: (DVec3, DVec3),
    regions: Option<Regions>,
) -> Result<Done> {
    let frame_dt = job.speed / job.fps;
    let dt = built.world.dt;
    if frame_dt < dt {
        bail!(
            "--speed {} at --fps {} puts {frame_dt:.3e} s between frames, less than the time step \
             ({dt:.3e} s): frames would repeat a state; use --speed {:.3e} or more",
            job.speed,
            job.fps,
            dt * job.fps
        );
    }
    // Only PNG frames can be continued: a video or a recording would restart.
    let resumable = job.video.is_none() && job.record.is_none();
    let first = match start {
        crate::run::Start::Resume => {
            if !resumable {
                bail!(
                    "--resume continues PNG frames only: a video or a recording cannot be \
                     continued; render again without --resume"
                );
            }
            crate::run::resumed_samples(&job.out)?
        }
        _ => 0,
    };
    // What the device does not step is refused before anything is opened or written.
    let engine = crate::gpu::maker_for(scene, &built.world)?;
    let mut frames = Frames::new(job, &built.world, domain, regions, &scene.name, first)?;
    let mut vtk = match &job.vtk {
        Some(dir) => Some(crate::vtk::VtkSeries::create(dir)?),
        None => None,
    };
    let mut timed = scene.clone();
    timed.run.sample_every = frame_dt;
    timed.run.duration = (job.frames - 1) as f64 * frame_dt;
    let options = crate::run::Options {
        progress: job.progress,
        log_progress: false,
        checkpoint_every: None,
        resumable,
        engine,
    };
    crate::run::install_interrupt_handler();
    let mut observers: Vec<&mut dyn crate::run::Observer> = vec![&mut frames];
    if let Some(v) = &mut vtk {
        observers.push(v);
    }
    let summary = crate::run::run(
        &timed,
        origin,
        built,
        start,
        &job.out,
        options,
        &mut observers,
    )?;
    if frames.written() != job.frames {
        bail!(
            "{} frames drawn of the {} asked: the run's samples did not fall on the frames",
            frames.written(),
            job.frames
        );
    }
    Ok(Done {
        frames: frames.written() - first,
        render_s: frames.render_s(),
        adapter: frames.adapter().to_string(),
        summary,
    })
}
