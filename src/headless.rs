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
    pub steps: u64,
    pub wall_s: f64,
    pub render_s: f64,
    pub adapter: String,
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

/// Renders `job.frames` frames of `world` (already settled).
pub fn render(
    job: &Job,
    world: &mut World,
    domain: (DVec3, DVec3),
    regions: Option<Regions>,
    name: &str,
) -> Result<Done> {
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
    let mut off = Offscreen::new(job.width, job.height, &world.walls, domain)?;
    let mut recorder = match &job.record {
        Some(sink) => {
            let r = Recorder::new(sink, name, job.record_subsample, job.colour_by, regions)?;
            r.log_geometry(world, domain)?;
            Some(r)
        }
        None => None,
    };
    let mut vtk = match &job.vtk {
        Some(dir) => Some(crate::vtk::VtkSeries::create(dir)?),
        None => None,
    };
    let mut video = match &job.video {
        Some(p) => Some(Video::start(p, job.width, job.height, job.fps)?),
        None => None,
    };
    let camera = camera_for(job, domain);
    let mut snap = Snapshot::default();
    let frame_dt = job.speed / job.fps;
    let t0 = world.time;
    let bar = job.progress.then(|| {
        let b = indicatif::ProgressBar::new(job.frames as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {elapsed_precise} [{bar:40}] frame {pos}/{len} ETA {eta} {msg}",
            )
            .expect("template")
            .progress_chars("=> "),
        );
        b
    });
    let start = Instant::now();
    let steps0 = world.steps;
    let mut render_s = 0.0;
    let range = job.range;
    let mut auto_hi = 0.0f32;
    let mut fields = std::collections::VecDeque::new();
    crate::run::install_interrupt_handler();
    for k in 0..job.frames {
        if crate::run::STOP.load(std::sync::atomic::Ordering::Relaxed) {
            // Frames written so far are whole files; the unfinished video is removed.
            anyhow::bail!(
                "interrupted after {k} frames; the frames written are complete, no video was kept"
            );
        }
        let target = t0 + k as f64 * frame_dt;
        while world.time + 0.5 * world.dt < target {
            world.step().map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        snap.fill(world, job.colour_by, regions.as_ref());
        let r = match (range, job.colour_by) {
            (Some(r), _) => r,
            (None, ColourBy::Region) => (0.0, 8.0),
            (None, _) => {
                // Follows the 98th percentile up at once and down slowly, so the colours
                // neither saturate when the stirrer starts nor flicker from frame to frame.
                let hi = snap.percentile(0.98).max(0.95 * auto_hi).max(1e-6);
                auto_hi = hi;
                (0.0, hi)
            }
        };
        let frame = FrameParams {
            camera,
            width: job.width,
            height: job.height,
            cut: job.cut,
            range: r,
            stirrer_angle: snap.stirrer_angle as f32,
            background: [0.06, 0.07, 0.09],
            show_walls: true,
            viewport: None,
        };
        if let Some((slab, density)) = &job.field {
            use crate::analysis::coarse;
            fields.push_back(coarse::snapshot(slab, &world.beads));
            if fields.len() > FIELD_FRAMES {
                fields.pop_front();
            }
            let all: Vec<&coarse::Field> = fields.iter().collect();
            if let Some(mean) = coarse::mean(&all) {
                let spin = job.colour_by == ColourBy::Spin;
                let image = crate::render::FieldImage::on_slab(slab, &mean, *density, spin);
                off.renderer
                    .set_field(&off.device, &off.queue, Some(&image));
            }
        }
        let t = Instant::now();
        let pixels = off.render(&frame, &snap.beads)?;
        render_s += t.elapsed().as_secs_f64();
        if job.png {
            save_png(
                &job.out.join(format!("frame_{k:05}.png")),
                pixels,
                job.width,
                job.height,
            )?;
        }
        if let Some(v) = &mut video {
            v.frame(pixels)?;
        }
        if let Some(rec) = &mut recorder {
            rec.log_sample(world, Some(r.1))?;
            if job.record_frames {
                rec.log_frame(png_bytes(pixels, job.width, job.height)?)?;
            }
        }
        if let Some(v) = &mut vtk {
            v.write(world)?;
        }
        if let Some(b) = &bar {
            let el = start.elapsed().as_secs_f64().max(1e-9);
            b.set_position(k as u64 + 1);
            b.set_message(format!(
                "{:.1} frames/s, {:.2e} particle-steps/s, t = {:.4} s",
                (k + 1) as f64 / el,
                world.beads.len() as f64 * (world.steps - steps0) as f64 / el,
                world.time
            ));
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let Some(v) = video {
        v.finish()?;
    }
    if let Some(r) = &recorder {
        r.finish()?;
    }
    Ok(Done {
        frames: job.frames,
        steps: world.steps - steps0,
        wall_s: start.elapsed().as_secs_f64(),
        render_s,
        adapter: off.adapter.clone(),
    })
}
