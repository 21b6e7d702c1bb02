//! `beadmill tradeoff SCENE --knob NAME=v1,v2,... --out DIR`: what each accuracy knob buys and
//! costs on the user's own scene. Every setting runs from one filled checkpoint
//! (`DIR/fill.state`), one after another with all the cores (so wall times compare), into
//! `DIR/runs/NAME=VALUE/`; each is measured against the reference setting (the first value,
//! or `--reference`) in its result — for a mill the mean stirrer power over the reference's
//! steady window (the same window for every setting), else the final kinetic energy — and, with `--analysis`, in the collision-mode shares and the coarse-grained speed
//! field. Writes `tradeoff.csv`, `tradeoff.md` and a plot of error against wall time with the
//! Pareto front marked (`tradeoff.svg`, and `.png` through rsvg-convert).

use crate::sweep::{ensure_fill, run_jobs, run_power, Job};
use anyhow::{bail, Context, Result};
use beadmill::output::{read_timeseries, write_atomic, Summary};
use beadmill::plot::{esc, short, svg_to_png};
use beadmill::scene::{self, SceneSource};
use std::path::{Path, PathBuf};

pub struct Tradeoff {
    pub scene: String,
    pub knob: String,
    pub reference: Option<String>,
    pub out: PathBuf,
    pub analysis: bool,
    pub set: Vec<String>,
    pub quiet: bool,
    /// Start every setting from this checkpoint instead of a fresh fill.
    pub from: Option<PathBuf>,
}

/// Knobs that change the beads themselves: each of their settings fills its own packing
/// instead of starting from the shared checkpoint.
pub fn changes_beads(name: &str) -> bool {
    name == "bead_scale"
}

/// The scene overrides a knob value stands for.
pub fn knob_override(sc: &scene::Scene, name: &str, value: &str) -> Result<Vec<String>> {
    let num = || -> Result<f64> {
        value
            .trim_end_matches('x')
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v > 0.0)
            .with_context(|| format!("--knob {name}: `{value}` is not a positive number"))
    };
    let one = |s: String| Ok(vec![s]);
    match name {
        "dt" if value.ends_with('x') => {
            // × the automatic step: the contact bound scales as 1 / steps_per_contact.
            let spc = sc.numerics.steps_per_contact.unwrap_or(50.0);
            one(format!("numerics.steps_per_contact={}", spc / num()?))
        }
        "dt" => one(format!("run.dt={}", num()?)),
        "steps_per_contact" => one(format!("numerics.steps_per_contact={}", num()?)),
        "skin" => one(format!("numerics.skin={}", num()?)),
        "skin_steps" => match value.parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => one(format!("numerics.skin_steps={v}")),
            _ => bail!("--knob skin_steps: `{value}` is not zero or a positive number"),
        },
        "film_tolerance" => one(format!("numerics.film_tolerance={}", num()?)),
        "outer_cutoff" | "lubrication.outer_cutoff" => {
            one(format!("effects.lubrication.outer_cutoff={}", num()?))
        }
        "log_terms" | "lubrication.log_terms" => match value {
            "on" | "true" => one("effects.lubrication.log_terms=true".into()),
            "off" | "false" => one("effects.lubrication.log_terms=false".into()),
            _ => bail!("--knob log_terms: values are on and off"),
        },
        "stiffness" => {
            let e = sc.material.youngs_modulus.context(
                "--knob stiffness scales material.youngs_modulus, which this scene does not give",
            )?;
            one(format!("material.youngs_modulus={}", e * num()?))
        }
        "bead_scale" => {
            // Larger beads at the same fill: diameter × s, and the count / s³ when the scene
            // gives a count (a solid fraction stays as it is).
            let s = num()?;
            let d = sc.beads.diameter.context(
                "--knob bead_scale scales beads.diameter: this scene's beads have no single diameter",
            )?;
            let mut v = vec![format!("beads.diameter={}", d * s)];
            if let Some(n) = sc.beads.count {
                let scaled = (n as f64 / (s * s * s)).round() as usize;
                if scaled < 2 {
                    bail!("--knob bead_scale={value}: {n} beads become {scaled}");
                }
                v.push(format!("beads.count={scaled}"));
            }
            Ok(v)
        }
        "precision" => match value {
            "f64" => Ok(vec![]),
            _ => bail!(
                "--knob precision: the CPU engine computes in f64 only (the value `{value}` is not \
                 available); the GPU's f32 is compared by --knob backend=cpu,gpu"
            ),
        },
        "backend" => match value {
            "cpu" | "gpu" => one(format!("numerics.backend=\"{value}\"")),
            _ => bail!("--knob backend: values are cpu and gpu"),
        },
        "lubrication" | "integrator" => match value {
            "explicit" | "implicit" => one(format!("numerics.lubrication=\"{value}\"")),
            _ => bail!("--knob lubrication: values are explicit and implicit"),
        },
        key if key.contains('.') => one(format!("{key}={value}")),
        _ => bail!(
            "unknown knob `{name}`: dt (seconds, or a factor of the automatic step like 0.5x), \
             steps_per_contact, skin, skin_steps (0: one skin), film_tolerance, outer_cutoff, log_terms (on, off), stiffness (factor of \
             youngs_modulus), bead_scale (factor of the bead diameter at the same fill), \
             lubrication (explicit, implicit), backend (cpu, gpu), precision (f64), or any scene \
             key path"
        ),
    }
}

/// One row of the study.
#[derive(Clone, Debug)]
pub struct Row {
    pub value: String,
    pub wall_s: f64,
    pub psteps: f64,
    pub dt: f64,
    pub metric: f64,
    pub error: f64,
    pub mode_error: Option<f64>,
    pub field_error: Option<f64>,
    pub pareto: bool,
}

/// Mean stirrer power over [t0, t1] from a `timeseries.csv`: the stirrer's work over the
/// window (its cumulative `work_stirrer`, interpolated linearly to t0 and t1) divided by the
/// window's length. Unlike a mean of the sampled instantaneous power it does not depend on
/// which samples fall inside the window, nor on the torque's spikes between samples.
pub fn mean_power(path: &Path, t0: f64, t1: f64) -> Result<f64> {
    let rows: Vec<(f64, f64)> = read_timeseries(path)?
        .iter()
        .map(|s| (s.t, s.work_stirrer))
        .collect();
    let work_at = |t: f64| -> Option<f64> {
        let k = rows.windows(2).position(|w| w[0].0 <= t && t <= w[1].0)?;
        let ((ta, wa), (tb, wb)) = (rows[k], rows[k + 1]);
        Some(if tb > ta {
            wa + (wb - wa) * (t - ta) / (tb - ta)
        } else {
            wa
        })
    };
    // Runs end within a step of each other: clip the window to this run's samples, allowing
    // it to lose at most a tenth.
    let (first, last) = match (rows.first(), rows.last()) {
        (Some(a), Some(b)) => (a.0, b.0),
        _ => bail!("{}: no samples", path.display()),
    };
    let (a, b) = (t0.max(first), t1.min(last));
    match (b - a >= 0.9 * (t1 - t0) && t1 > t0, work_at(a), work_at(b)) {
        (true, Some(w0), Some(w1)) => Ok((w1 - w0) / (b - a)),
        _ => bail!(
            "{}: the samples do not cover the window {t0} … {t1} s",
            path.display()
        ),
    }
}

/// The collision-mode shares of a run's analysis, when it had one.
fn modes(s: &Summary) -> Option<Vec<f64>> {
    let a = s.analysis.as_ref()?;
    Some(a.modes.iter().map(|m| m.share).collect())
}

fn field(dir: &Path) -> Option<Vec<(f64, f64)>> {
    let text = std::fs::read_to_string(dir.join("coarse.csv")).ok()?;
    text.lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            Some((c.get(2)?.parse().ok()?, c.get(6)?.parse().ok()?))
        })
        .collect()
}

pub fn run(t: Tradeoff) -> Result<Vec<Row>> {
    let (name, values) = t
        .knob
        .split_once('=')
        .with_context(|| format!("--knob `{}`: expected NAME=v1,v2,...", t.knob))?;
    let values: Vec<String> = values
        .split(',')
        .map(|v| v.trim().to_string())
        .filter(|v| !v.is_empty())
        .collect();
    if values.len() < 2 {
        bail!("--knob {name}: give at least two values to compare");
    }
    let source = SceneSource::resolve(&t.scene)?;
    let sc = scene::load(&source, &t.set)?;
    sc.build(&source)?; // refuse a bad scene before anything runs
    let sets: Vec<Vec<String>> = values
        .iter()
        .map(|v| knob_override(&sc, name, v))
        .collect::<Result<_>>()?;
    for s in &sets {
        let mut all = t.set.clone();
        all.extend(s.iter().cloned());
        scene::load(&source, &all)?.build(&source)?;
    }
    if t.from.is_some() && changes_beads(name) {
        bail!("--knob {name} changes the beads, so every setting fills its own: --from does not apply");
    }
    let reference = match &t.reference {
        Some(r) => values
            .iter()
            .position(|v| v == r)
            .with_context(|| format!("--reference {r} is not among the values"))?,
        None => 0,
    };
    std::fs::create_dir_all(&t.out)
        .with_context(|| format!("cannot create {}", t.out.display()))?;
    let exe = std::env::current_exe()?;
    let state = match &t.from {
        Some(p) => p.clone(),
        None => t.out.join("fill.state"),
    };
    if changes_beads(name) {
        // Each run fills and settles its own beads.
    } else if t.from.is_none() {
        ensure_fill(&exe, &t.scene, &t.set, &state)?;
    } else if !state.exists() {
        bail!("--from {}: no such checkpoint", state.display());
    }
    let mut common = t.set.clone();
    if t.analysis {
        common.extend([
            "analysis.collisions=true".to_string(),
            "analysis.coarse_grain={}".to_string(),
        ]);
    }
    let dirs: Vec<PathBuf> = values
        .iter()
        .map(|v| t.out.join("runs").join(format!("{name}={v}")))
        .collect();
    let jobs = values
        .iter()
        .zip(&sets)
        .zip(&dirs)
        .filter(|(_, d)| !d.join("summary.json").exists())
        .map(|((v, s), d)| Job {
            dir: d.clone(),
            sets: s.clone(),
            label: format!("{name}={v}"),
        })
        .collect();
    let from = (!changes_beads(name)).then_some(state.as_path());
    let failed = run_jobs(&exe, &t.scene, from, &common, jobs, 1, t.quiet, "tradeoff")?;
    if !failed.is_empty() {
        bail!("{} setting(s) failed:\n{}", failed.len(), failed.join("\n"));
    }
    let mut rows = Vec::new();
    let stirred = sc.stirrer.is_some() || sc.geometry.rpm.is_some();
    // Every setting is measured over the same window: the reference's.
    let window = if stirred {
        let [t0, t1] = run_power(&dirs[reference])?.window;
        Some((t0, t1))
    } else {
        None
    };
    let summaries = dirs
        .iter()
        .map(|d| Summary::read(d))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    for ((v, d), s) in values.iter().zip(&dirs).zip(&summaries) {
        let metric = match window {
            Some((t0, t1)) => mean_power(&d.join("timeseries.csv"), t0, t1)?,
            None => s.kinetic_energy_J,
        };
        rows.push(Row {
            value: v.clone(),
            wall_s: s.wall_time_s,
            psteps: s.particle_steps_per_s,
            dt: s.dt,
            metric,
            error: 0.0,
            mode_error: None,
            field_error: None,
            pareto: false,
        });
    }
    let m_ref = rows[reference].metric;
    let (modes_ref, field_ref) = (modes(&summaries[reference]), field(&dirs[reference]));
    for (k, r) in rows.iter_mut().enumerate() {
        r.error = ((r.metric - m_ref) / m_ref).abs();
        if let (Some(a), Some(b)) = (&modes_ref, modes(&summaries[k])) {
            r.mode_error = Some(
                a.iter()
                    .zip(&b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max),
            );
        }
        if let (Some(a), Some(b)) = (&field_ref, field(&dirs[k])) {
            let (mut num, mut den) = (0.0, 0.0);
            for ((pa, va), (pb, vb)) in a.iter().zip(&b) {
                if *pa > 0.05 && *pb > 0.05 {
                    num += (va - vb) * (va - vb);
                    den += va * va;
                }
            }
            r.field_error = (den > 0.0).then(|| (num / den).sqrt());
        }
    }
    for k in 0..rows.len() {
        rows[k].pareto = !rows.iter().enumerate().any(|(j, o)| {
            j != k
                && o.wall_s <= rows[k].wall_s
                && o.error <= rows[k].error
                && (o.wall_s < rows[k].wall_s || o.error < rows[k].error)
        });
    }
    let what = if stirred {
        "steady power"
    } else {
        "final kinetic energy"
    };
    let opt = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:e}"));
    let mut csv = String::from("knob,value,wall_time_s,particle_steps_per_s,dt,metric,metric_value,error,mode_share_error,field_error,pareto,reference\n");
    let mut md = format!(
        "| {name} | wall time (s) | particle-steps/s | dt (s) | {what} | error | mode shares (max abs) | speed field (rms rel) | Pareto |\n|---|---|---|---|---|---|---|---|---|\n"
    );
    for (k, r) in rows.iter().enumerate() {
        csv += &format!(
            "{name},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.value,
            r.wall_s,
            r.psteps,
            r.dt,
            what.replace(' ', "_"),
            r.metric,
            r.error,
            opt(r.mode_error),
            opt(r.field_error),
            r.pareto,
            k == reference
        );
        md += &format!(
            "| {}{} | {} | {:.3e} | {:.3e} | {} | {:.2}% | {} | {} | {} |\n",
            r.value,
            if k == reference { " (reference)" } else { "" },
            short(r.wall_s),
            r.psteps,
            r.dt,
            short(r.metric),
            100.0 * r.error,
            r.mode_error.map_or("–".into(), |e| format!("{e:.4}")),
            r.field_error
                .map_or("–".into(), |e| format!("{:.2}%", 100.0 * e)),
            if r.pareto { "yes" } else { "" }
        );
    }
    write_atomic(&t.out.join("tradeoff.csv"), csv.as_bytes())?;
    write_atomic(&t.out.join("tradeoff.md"), md.as_bytes())?;
    let svg = t.out.join("tradeoff.svg");
    write_atomic(&svg, plot(name, what, &rows).as_bytes())?;
    svg_to_png(&svg, &t.out.join("tradeoff.png"));
    if !t.quiet {
        print!("{md}");
    }
    Ok(rows)
}

/// Error against wall time, log-log, the Pareto front joined.
fn plot(name: &str, what: &str, rows: &[Row]) -> String {
    let (w, h, left, top, pw, ph) = (640.0, 420.0, 80.0, 30.0, 500.0, 320.0);
    let floor = rows
        .iter()
        .map(|r| r.error)
        .filter(|e| *e > 0.0)
        .fold(f64::INFINITY, f64::min)
        .min(1e-3)
        / 3.0;
    let e = |r: &Row| r.error.max(floor);
    let (t0, t1) = rows.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| {
        (a.min(r.wall_s), b.max(r.wall_s))
    });
    let (e0, e1) = rows.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| {
        (a.min(e(r)), b.max(e(r)))
    });
    let (lt0, lt1) = ((t0 * 0.8).log10(), (t1 * 1.25).log10());
    let (le0, le1) = ((e0 * 0.5).log10(), (e1 * 2.0).max(e0 * 10.0).log10());
    let sx = |t: f64| left + (t.log10() - lt0) / (lt1 - lt0) * pw;
    let sy = |v: f64| top + ph - (v.log10() - le0) / (le1 - le0) * ph;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"13\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <rect x=\"{left}\" y=\"{top}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"black\"/>\n"
    );
    let mut front: Vec<&Row> = rows.iter().filter(|r| r.pareto).collect();
    front.sort_by(|a, b| a.wall_s.total_cmp(&b.wall_s));
    let path: Vec<String> = front
        .iter()
        .map(|r| format!("{:.1},{:.1}", sx(r.wall_s), sy(e(r))))
        .collect();
    s += &format!(
        "<polyline points=\"{}\" fill=\"none\" stroke=\"#2ca02c\" stroke-width=\"2\"/>\n",
        path.join(" ")
    );
    for r in rows {
        let c = if r.pareto { "#2ca02c" } else { "#1f77b4" };
        s += &format!(
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"5\" fill=\"{c}\"/><text x=\"{:.1}\" y=\"{:.1}\">{}</text>\n",
            sx(r.wall_s),
            sy(e(r)),
            sx(r.wall_s) + 8.0,
            sy(e(r)) - 6.0,
            esc(&r.value)
        );
    }
    for k in (le0.ceil() as i32)..=(le1.floor() as i32) {
        let y = sy(10f64.powi(k));
        s += &format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">1e{k}</text>\n",
            left - 6.0,
            y + 4.0
        );
    }
    s += &format!(
        "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">wall time (s), {} … {}</text>\n\
         <text transform=\"translate(18 {:.1}) rotate(-90)\" text-anchor=\"middle\">relative error in {} (reference at the floor)</text>\n\
         <text x=\"{left}\" y=\"20\">knob {}: green = Pareto front</text>\n",
        left + pw / 2.0,
        h - 30.0,
        short(t0),
        short(t1),
        top + ph / 2.0,
        esc(what),
        esc(name)
    );
    s + "</svg>\n"
}

#[cfg(test)]
mod tests {
    use super::*;
    use beadmill::output::{Sample, TIMESERIES_HEADER};

    fn ls1_small() -> scene::Scene {
        scene::load(&SceneSource::resolve("ls1-small").unwrap(), &[]).unwrap()
    }

    #[test]
    fn knobs_become_the_overrides_they_stand_for() {
        let sc = ls1_small();
        // Twice the diameter at the same fill: an eighth of the beads.
        assert_eq!(
            knob_override(&sc, "bead_scale", "2").unwrap(),
            vec!["beads.diameter=0.0036", "beads.count=500"]
        );
        assert!(changes_beads("bead_scale") && !changes_beads("dt"));
        assert_eq!(
            knob_override(&sc, "log_terms", "off").unwrap(),
            vec!["effects.lubrication.log_terms=false"]
        );
        assert_eq!(
            knob_override(&sc, "dt", "0.5x").unwrap(),
            vec!["numerics.steps_per_contact=100"]
        );
        assert_eq!(
            knob_override(&sc, "film_tolerance", "1e-4").unwrap(),
            vec!["numerics.film_tolerance=0.0001"]
        );
        assert!(knob_override(&sc, "film_tolerance", "0").is_err());
        assert!(knob_override(&sc, "precision", "f64").unwrap().is_empty());
        let e = knob_override(&sc, "precision", "f32")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("f64 only") && e.contains("backend=cpu,gpu"),
            "{e}"
        );
        assert_eq!(
            knob_override(&sc, "backend", "gpu").unwrap(),
            vec!["numerics.backend=\"gpu\""]
        );
        assert!(knob_override(&sc, "backend", "tpu").is_err());
        assert!(knob_override(&sc, "bead_scale", "30").is_err());
        assert!(knob_override(&sc, "log_terms", "maybe").is_err());
    }

    /// The window's mean power is the stirrer's work over it, interpolated between samples:
    /// exact for a constant power whatever the samples' spacing, and not the mean of the
    /// sampled power spikes.
    #[test]
    fn the_mean_power_is_the_work_over_the_window() {
        let d = std::env::temp_dir().join(format!("beadmill-meanpower-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let path = d.join("timeseries.csv");
        let mut csv = format!("{TIMESERIES_HEADER}\n");
        for k in 0..=40 {
            let t = 0.1 + 0.001 * k as f64 + if k % 3 == 0 { 3e-5 } else { 0.0 };
            // 2 W throughout; the sampled power shows a spike every fifth sample.
            let spike = if k % 5 == 0 { 50.0 } else { 2.0 };
            let row = Sample {
                t,
                stirrer_power: spike,
                work_stirrer: 2.0 * (t - 0.1),
                ..Sample::default()
            };
            csv += &row.csv_row();
        }
        std::fs::write(&path, csv).unwrap();
        let p = mean_power(&path, 0.105, 0.1301).unwrap();
        assert!((p - 2.0).abs() < 1e-9, "{p}");
        assert!(mean_power(&path, 0.12, 0.2).is_err(), "beyond the samples");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
