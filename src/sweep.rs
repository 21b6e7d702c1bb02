//! `beadmill sweep`: power curves over a grid of stirrer speeds and viscosities, every point
//! started from one filled checkpoint, each point a `beadmill run` child process (so `--jobs`
//! runs points side by side and `--shard i/n` lets a batch scheduler spread the grid).
//! Writes `power.csv` and the plot `power.svg` (and `power.png` through `rsvg-convert`) from
//! every finished point in the folder.

use anyhow::{bail, Context, Result};
use beadmill::output::{write_atomic, Summary};
use beadmill::plot::{svg_to_png, tick_step};
use beadmill::scene::{self, SceneSource};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// `a:b:step` (inclusive) or a comma list.
pub fn parse_list(text: &str, what: &str) -> Result<Vec<f64>> {
    let num = |s: &str| -> Result<f64> {
        let v: f64 = s
            .trim()
            .parse()
            .with_context(|| format!("{what}: `{s}` is not a number"))?;
        if !v.is_finite() || v < 0.0 {
            bail!("{what}: `{s}` must be a finite number ≥ 0");
        }
        Ok(v)
    };
    if let [a, b, step] = text.split(':').collect::<Vec<_>>()[..] {
        let (a, b, step) = (num(a)?, num(b)?, num(step)?);
        if step <= 0.0 || b < a {
            bail!("{what}: `{text}` must be START:END:STEP with END ≥ START and STEP > 0");
        }
        let n = ((b - a) / step + 1e-9).floor() as usize;
        // Rounded to 12 decimals, so that 0.1 + 4 × 0.05 is the 0.3 a user would type.
        return Ok((0..=n)
            .map(|k| ((a + k as f64 * step) * 1e12).round() / 1e12)
            .collect());
    }
    let v: Vec<f64> = text.split(',').map(num).collect::<Result<_>>()?;
    if v.is_empty() {
        bail!("{what}: empty list");
    }
    Ok(v)
}

/// `i/n` with 1 ≤ i ≤ n.
pub fn parse_shard(text: &str) -> Result<(usize, usize)> {
    let parse = || -> Option<(usize, usize)> {
        let (i, n) = text.split_once('/')?;
        let (i, n) = (i.trim().parse().ok()?, n.trim().parse().ok()?);
        (n >= 1 && (1..=n).contains(&i)).then_some((i, n))
    };
    parse().with_context(|| format!("--shard `{text}`: expected I/N with 1 ≤ I ≤ N, e.g. 2/8"))
}

pub struct Sweep {
    pub scene: String,
    pub rpm: Vec<f64>,
    pub viscosity: Vec<f64>,
    pub out: PathBuf,
    pub jobs: usize,
    pub shard: (usize, usize),
    pub set: Vec<String>,
    pub quiet: bool,
}

/// One `beadmill run` from the shared checkpoint: its output folder, its own overrides.
pub struct Job {
    pub dir: PathBuf,
    pub sets: Vec<String>,
    pub label: String,
}

/// Fills and settles `scene` into the checkpoint `state` unless it exists.
pub fn ensure_fill(exe: &Path, scene: &str, set: &[String], state: &Path) -> Result<()> {
    if state.exists() {
        return Ok(());
    }
    let mut c = Command::new(exe);
    c.args(["fill", scene, "--out"]).arg(state).arg("-q");
    for s in set {
        c.args(["--set", s]);
    }
    if !c.status().context("cannot start beadmill fill")?.success() {
        bail!("filling {scene} failed");
    }
    Ok(())
}

/// Runs `jobs` (each `beadmill run SCENE --from STATE` with the common and its own
/// overrides; without a state, each fills and settles its own beads), `parallel` at a time with the cores shared out, a progress bar on a terminal.
/// Returns the failures, one line each.
#[allow(clippy::too_many_arguments)]
pub fn run_jobs(
    exe: &Path,
    scene: &str,
    state: Option<&Path>,
    common: &[String],
    jobs: Vec<Job>,
    parallel: usize,
    quiet: bool,
    what: &str,
) -> Result<Vec<String>> {
    let threads = (std::thread::available_parallelism().map_or(1, |p| p.get()) / parallel).max(1);
    let bar = (!quiet && std::io::IsTerminal::is_terminal(&std::io::stderr())).then(|| {
        let b = indicatif::ProgressBar::new(jobs.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{what} {{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} runs, ETA {{eta}}"
            ))
            .unwrap()
            .progress_chars("=> "),
        );
        b
    });
    let mut running: Vec<(Child, String)> = Vec::new();
    let mut failed = Vec::new();
    let mut queue = jobs.into_iter();
    loop {
        while running.len() < parallel {
            let Some(job) = queue.next() else { break };
            let mut c = Command::new(exe);
            c.arg("--threads").arg(threads.to_string());
            c.args(["run", scene]);
            // A run interrupted or killed in an earlier sweep goes on from its checkpoint.
            if job.dir.join("resume.json").is_file() {
                c.arg("--resume");
            } else if let Some(state) = state {
                c.arg("--from").arg(state);
            }
            c.arg("--out").arg(&job.dir).arg("-q");
            for s in common.iter().chain(&job.sets) {
                c.args(["--set", s]);
            }
            c.stdout(Stdio::null()).stderr(Stdio::piped());
            running.push((c.spawn().context("cannot start beadmill run")?, job.label));
        }
        if running.is_empty() {
            break;
        }
        let (child, label) = running.remove(0);
        let out = child.wait_with_output()?;
        if !out.status.success() {
            failed.push(format!(
                "{label}: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(failed)
}

/// The power a finished run drew over its window, from its `summary.json`.
#[derive(Clone, Copy, Debug)]
pub struct RunPower {
    pub torque: f64,
    pub torque_se: f64,
    pub power: f64,
    pub power_se: f64,
    pub steady: bool,
    pub window: [f64; 2],
}

/// The mean power of a finished run over its window, with its standard error and verdict.
pub fn run_power(dir: &Path) -> Result<RunPower> {
    let s = Summary::read(dir)?;
    let power = (|| {
        Some(RunPower {
            torque: s.stirrer_torque_Nm?,
            torque_se: s.stirrer_torque_se_Nm?,
            power: s.stirrer_power_W?,
            power_se: s.stirrer_power_se_W?,
            steady: s.steady?,
            window: s.steady_window?,
        })
    })();
    power.with_context(|| {
        format!(
            "{}: no stirrer power (a run without a turning stirrer)",
            dir.join("summary.json").display()
        )
    })
}

fn point_dir(out: &Path, rpm: f64, eta: f64) -> PathBuf {
    out.join("points").join(format!("rpm{rpm}_eta{eta}"))
}

pub fn run(sw: Sweep) -> Result<()> {
    // Validate the scene (with the overrides and one grid point) before anything is written.
    let source = SceneSource::resolve(&sw.scene)?;
    let mut probe = sw.set.clone();
    probe.push(format!("stirrer.rpm={}", sw.rpm[0]));
    let sc = scene::load(&source, &probe)?;
    sc.build(&source)?;
    let exe = std::env::current_exe().context("cannot find the beadmill executable")?;
    std::fs::create_dir_all(&sw.out)
        .with_context(|| format!("cannot create {}", sw.out.display()))?;

    // One fill for every point.
    let state = sw.out.join("fill.state");
    ensure_fill(&exe, &sw.scene, &sw.set, &state)?;

    let grid: Vec<(f64, f64)> = sw
        .viscosity
        .iter()
        .flat_map(|&e| sw.rpm.iter().map(move |&r| (r, e)))
        .collect();
    let (i, n) = sw.shard;
    let mine: Vec<(f64, f64)> = grid
        .iter()
        .enumerate()
        .filter(|(k, _)| k % n == i - 1)
        .map(|(_, p)| *p)
        .filter(|&(r, e)| !point_dir(&sw.out, r, e).join("summary.json").exists())
        .collect();
    let jobs: Vec<Job> = mine
        .iter()
        .map(|&(r, e)| Job {
            dir: point_dir(&sw.out, r, e),
            sets: vec![
                format!("stirrer.rpm={r}"),
                format!("effects.lubrication.viscosity={e}"),
            ],
            label: format!("{r} rpm, {e} Pa s"),
        })
        .collect();
    let failed = run_jobs(
        &exe,
        &sw.scene,
        Some(&state),
        &sw.set,
        jobs,
        sw.jobs,
        sw.quiet,
        "sweep",
    )?;
    let (rows, points, missing) = collect(&sw.out, &grid)?;
    write_atomic(&sw.out.join("power.csv"), rows.as_bytes())?;
    let mut wrote = vec!["power.csv"];
    if !points.is_empty() {
        let svg = sw.out.join("power.svg");
        write_atomic(&svg, plot_svg(&points).as_bytes())?;
        wrote.push("power.svg");
        if svg_to_png(&svg, &sw.out.join("power.png")) {
            wrote.push("power.png");
        } else {
            eprintln!("note: no power.png: `rsvg-convert` (Debian package librsvg2-bin) was not found or failed");
        }
    }
    println!(
        "{} of {} points done; wrote {} in {}",
        grid.len() - missing,
        grid.len(),
        wrote.join(", "),
        sw.out.display()
    );
    if !failed.is_empty() {
        bail!("{} points failed:\n{}", failed.len(), failed.join("\n"));
    }
    Ok(())
}

/// (rpm, viscosity, power W) of one finished point.
type Point = (f64, f64, f64);

/// `power.csv` from every finished point of the grid, the points, and how many are still
/// missing.
fn collect(out: &Path, grid: &[(f64, f64)]) -> Result<(String, Vec<Point>, usize)> {
    let mut points = Vec::new();
    let mut csv = String::from(
        "rpm,viscosity,stirrer_torque_Nm,stirrer_torque_se_Nm,stirrer_power_W,stirrer_power_se_W,\
         steady,window_start_s,window_end_s\n",
    );
    let mut missing = 0;
    for &(r, e) in grid {
        let dir = point_dir(out, r, e);
        if !dir.join("summary.json").exists() {
            missing += 1;
            continue;
        }
        let p = run_power(&dir)?;
        points.push((r, e, p.power));
        csv.push_str(&format!(
            "{r},{e},{},{},{},{},{},{},{}\n",
            p.torque, p.torque_se, p.power, p.power_se, p.steady, p.window[0], p.window[1]
        ));
    }
    Ok((csv, points, missing))
}

/// An SVG plot of net power against speed, one line per viscosity (the paper's Fig. 7).
pub fn plot_svg(points: &[Point]) -> String {
    let (w, h, left, right, top, bottom) = (720.0, 480.0, 80.0, 170.0, 30.0, 60.0);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let rmin = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let rmax = points.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let pmax = points.iter().map(|p| p.2).fold(0.0, f64::max);
    let (rmin, rmax) = if rmax > rmin {
        (rmin, rmax)
    } else {
        (rmin - 1.0, rmin + 1.0)
    };
    let ystep = tick_step(pmax);
    let ymax = (pmax / ystep).ceil().max(1.0) * ystep;
    let sx = |r: f64| left + (r - rmin) / (rmax - rmin) * pw;
    let sy = |p: f64| top + ph - p / ymax * ph;
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"13\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <rect x=\"{left}\" y=\"{top}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"black\"/>\n"
    );
    let xstep = tick_step(rmax - rmin);
    let mut r = (rmin / xstep).ceil() * xstep;
    while r <= rmax + 1e-9 {
        let x = sx(r);
        svg += &format!(
            "<line x1=\"{x:.1}\" y1=\"{:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#ddd\"/>\
             <text x=\"{x:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{r}</text>\n",
            top,
            top + ph,
            top + ph + 18.0
        );
        r += xstep;
    }
    let mut p = 0.0;
    while p <= ymax + 1e-12 {
        let y = sy(p);
        svg += &format!(
            "<line x1=\"{left}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>\n",
            left + pw,
            left - 6.0,
            y + 4.0,
            (p * 1e6).round() / 1e6
        );
        p += ystep;
    }
    svg += &format!(
        "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">stirrer speed (rpm)</text>\n\
         <text transform=\"translate(20 {:.1}) rotate(-90)\" text-anchor=\"middle\">net power (W)</text>\n",
        left + pw / 2.0,
        h - 15.0,
        top + ph / 2.0
    );
    let colours = [
        "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#17becf",
    ];
    let mut etas: Vec<f64> = points.iter().map(|p| p.1).collect();
    etas.sort_by(f64::total_cmp);
    etas.dedup();
    for (k, eta) in etas.iter().enumerate() {
        let c = colours[k % colours.len()];
        let mut line: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.1 == *eta)
            .map(|p| (p.0, p.2))
            .collect();
        line.sort_by(|a, b| a.0.total_cmp(&b.0));
        let path: Vec<String> = line
            .iter()
            .map(|(r, p)| format!("{:.1},{:.1}", sx(*r), sy(*p)))
            .collect();
        svg += &format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{c}\" stroke-width=\"2\"/>\n",
            path.join(" ")
        );
        for (r, p) in &line {
            svg += &format!(
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3.5\" fill=\"{c}\"/>\n",
                sx(*r),
                sy(*p)
            );
        }
        let ly = top + 20.0 + 22.0 * k as f64;
        svg += &format!(
            "<line x1=\"{:.1}\" y1=\"{ly:.1}\" x2=\"{:.1}\" y2=\"{ly:.1}\" stroke=\"{c}\" stroke-width=\"2\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\">{eta} Pa s</text>\n",
            left + pw + 15.0,
            left + pw + 40.0,
            left + pw + 48.0,
            ly + 4.0
        );
    }
    svg + "</svg>\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_and_shards_parse() {
        assert_eq!(
            parse_list("1000:4000:1500", "rpm").unwrap(),
            vec![1000.0, 2500.0, 4000.0]
        );
        assert_eq!(
            parse_list("0,0.1,1", "viscosity").unwrap(),
            vec![0.0, 0.1, 1.0]
        );
        assert!(parse_list("4000:1000:500", "rpm").is_err());
        assert!(parse_list("1,x", "rpm").is_err());
        assert!(parse_list("-1", "rpm").is_err());
        assert_eq!(parse_shard("2/8").unwrap(), (2, 8));
        assert!(parse_shard("0/8").is_err());
        assert!(parse_shard("9/8").is_err());
    }

    #[test]
    fn the_plot_has_a_line_per_viscosity_and_round_ticks() {
        let svg = plot_svg(&[
            (1000.0, 0.0, 0.5),
            (4000.0, 0.0, 8.8),
            (1000.0, 1.0, 1.0),
            (4000.0, 1.0, 12.0),
        ]);
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert_eq!(svg.matches("<circle").count(), 4);
        assert!(svg.contains(">1 Pa s<") && svg.contains("net power (W)"));
    }
}
