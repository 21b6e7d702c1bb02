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
use beadmill::output::write_atomic;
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
}

/// The scene override a knob value stands for.
pub fn knob_override(sc: &scene::Scene, name: &str, value: &str) -> Result<String> {
    let num = || -> Result<f64> {
        value
            .trim_end_matches('x')
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v > 0.0)
            .with_context(|| format!("--knob {name}: `{value}` is not a positive number"))
    };
    Ok(match name {
        "dt" if value.ends_with('x') => {
            // × the automatic step: the contact bound scales as 1 / steps_per_contact.
            let spc = sc.numerics.steps_per_contact.unwrap_or(50.0);
            format!("numerics.steps_per_contact={}", spc / num()?)
        }
        "dt" => format!("run.dt={}", num()?),
        "steps_per_contact" => format!("numerics.steps_per_contact={}", num()?),
        "skin" => format!("numerics.skin={}", num()?),
        "outer_cutoff" | "lubrication.outer_cutoff" => format!("effects.lubrication.outer_cutoff={}", num()?),
        "stiffness" => {
            let e = sc.material.youngs_modulus.context("--knob stiffness scales material.youngs_modulus, which this scene does not give")?;
            format!("material.youngs_modulus={}", e * num()?)
        }
        "lubrication" | "integrator" => match value {
            "explicit" | "implicit" => format!("numerics.lubrication=\"{value}\""),
            _ => bail!("--knob lubrication: values are explicit and implicit"),
        },
        key if key.contains('.') => format!("{key}={value}"),
        _ => bail!(
            "unknown knob `{name}`: dt (seconds, or a factor of the automatic step like 0.5x), steps_per_contact, \
             skin, outer_cutoff, stiffness (factor of youngs_modulus), lubrication (explicit, implicit), or any \
             scene key path"
        ),
    })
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

/// Mean stirrer power over [t0, t1] from a `timeseries.csv`.
fn mean_power(path: &Path, t0: f64, t1: f64) -> Result<f64> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let (mut sum, mut n) = (0.0, 0usize);
    for l in text.lines().skip(1) {
        let c: Vec<&str> = l.split(',').collect();
        if let (Some(t), Some(p)) = (
            c.first().and_then(|x| x.parse::<f64>().ok()),
            c.get(4).and_then(|x| x.parse::<f64>().ok()),
        ) {
            if t >= t0 - 1e-12 && t <= t1 + 1e-12 {
                sum += p;
                n += 1;
            }
        }
    }
    if n == 0 {
        bail!("{}: no samples in the window {t0} … {t1} s", path.display());
    }
    Ok(sum / n as f64)
}

fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}", path.display()))
}

fn modes(dir: &Path) -> Option<Vec<f64>> {
    let text = std::fs::read_to_string(dir.join("collisions.csv")).ok()?;
    text.lines()
        .skip(1)
        .map(|l| l.split(',').nth(3)?.parse().ok())
        .collect()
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
    let sets: Vec<String> = values
        .iter()
        .map(|v| knob_override(&sc, name, v))
        .collect::<Result<_>>()?;
    for s in &sets {
        let mut all = t.set.clone();
        all.push(s.clone());
        scene::load(&source, &all)?.build(&source)?;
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
    let state = t.out.join("fill.state");
    ensure_fill(&exe, &t.scene, &t.set, &state)?;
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
            sets: vec![s.clone()],
            label: format!("{name}={v}"),
        })
        .collect();
    let failed = run_jobs(
        &exe, &t.scene, &state, &common, jobs, 1, t.quiet, "tradeoff",
    )?;
    if !failed.is_empty() {
        bail!("{} setting(s) failed:\n{}", failed.len(), failed.join("\n"));
    }
    let mut rows = Vec::new();
    let stirred = sc.stirrer.is_some() || sc.geometry.rpm.is_some();
    // Every setting is measured over the same window: the reference's steady window (or the
    // second half of its run when it did not settle).
    let window = if stirred {
        let (_, _, _, t0, t1) = run_power(&dirs[reference])?;
        Some((t0, t1))
    } else {
        None
    };
    for (v, d) in values.iter().zip(&dirs) {
        let s = read_json(&d.join("summary.json"))?;
        let metric = match window {
            Some((t0, t1)) => mean_power(&d.join("timeseries.csv"), t0, t1)?,
            None => s["kinetic_energy_J"].as_f64().unwrap_or(f64::NAN),
        };
        rows.push(Row {
            value: v.clone(),
            wall_s: s["wall_time_s"].as_f64().unwrap_or(f64::NAN),
            psteps: s["particle_steps_per_s"].as_f64().unwrap_or(f64::NAN),
            dt: s["dt"].as_f64().unwrap_or(f64::NAN),
            metric,
            error: 0.0,
            mode_error: None,
            field_error: None,
            pareto: false,
        });
    }
    let m_ref = rows[reference].metric;
    let (modes_ref, field_ref) = (modes(&dirs[reference]), field(&dirs[reference]));
    for (k, r) in rows.iter_mut().enumerate() {
        r.error = ((r.metric - m_ref) / m_ref).abs();
        if let (Some(a), Some(b)) = (&modes_ref, modes(&dirs[k])) {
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
