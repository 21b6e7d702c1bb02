//! `beadmill report DIR`: one self-contained HTML page of a finished run — the summary
//! numbers, the per-stage timing, the analysis tables, a plot of the stirrer power against
//! time, and every SVG plot the run wrote, inlined (no external files or scripts).

use anyhow::{bail, Context, Result};
use beadmill::output::{read_timeseries, write_atomic, Sample, Summary};
use beadmill::plot::{esc, short, tick_step};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub fn write(dir: &Path) -> Result<PathBuf> {
    if !dir.join("summary.json").is_file() {
        bail!(
            "{} has no summary.json: give a folder written by `beadmill run` (a run that finished)",
            dir.display()
        );
    }
    let s = Summary::read(dir)?;
    let mut h = String::new();
    write!(
        h,
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>beadmill: {}</title>\n<style>\
         body{{font-family:sans-serif;max-width:980px;margin:2em auto;color:#222}}\
         table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}\
         th{{background:#f3f3f3}}td:first-child,th:first-child{{text-align:left}}figure{{margin:1em 0}}</style></head><body>\n\
         <h1>{}</h1>\n<p>{} — written by <code>beadmill report {}</code></p>\n",
        esc(&s.scene),
        esc(&s.scene),
        esc(&s.origin),
        esc(&dir.display().to_string())
    )?;

    h += "<h2>Summary</h2>\n<table>\n";
    let window = s.steady_window.map(|[t0, t1]| {
        format!(
            "{} … {} ({} revolutions)",
            short(t0),
            short(t1),
            s.window_revolutions.map_or("?".into(), short)
        )
    });
    let torque = s.stirrer_torque_Nm.map(|v| {
        format!(
            "{v:.4e} ± {:.1e}",
            s.stirrer_torque_se_Nm.unwrap_or(f64::NAN)
        )
    });
    let power = s.stirrer_power_W.map(|v| {
        format!(
            "{} ± {}",
            short(v),
            short(s.stirrer_power_se_W.unwrap_or(f64::NAN))
        )
    });
    let steady = s.steady.map(|b| {
        format!(
            "{} (halves differ by {} ± {} W)",
            if b { "yes" } else { "no: the power drifts" },
            short(s.power_drift_W.unwrap_or(f64::NAN)),
            short(s.power_drift_se_W.unwrap_or(f64::NAN))
        )
    });
    let rows: [(&str, Option<String>); 14] = [
        ("beads", Some(s.beads.to_string())),
        ("effects", Some(s.effects.join(", "))),
        ("steps", Some(s.steps.to_string())),
        ("time step (s)", Some(format!("{:.4e}", s.dt))),
        ("set by", s.dt_bound.clone()),
        ("simulated time (s)", Some(short(s.simulated_time))),
        ("wall time (s)", Some(short(s.wall_time_s))),
        (
            "particle-steps/s",
            Some(format!("{:.3e}", s.particle_steps_per_s)),
        ),
        ("stirrer speed (rpm)", Some(short(s.rpm))),
        ("averaging window (s)", window),
        ("stirrer torque (N m)", torque),
        ("stirrer power (W)", power),
        ("steady", steady),
        (
            "energy balance error",
            Some(format!("{:.2e}", s.energy_balance_error)),
        ),
    ];
    for (k, v) in rows {
        if let Some(v) = v {
            writeln!(h, "<tr><td>{k}</td><td>{}</td></tr>", esc(&v))?;
        }
    }
    h += "</table>\n";

    h += "<h2>Where the time went</h2>\n<table><tr><th>stage</th><th>seconds</th><th>share</th><th>effects</th></tr>\n";
    for st in &s.stages {
        writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{:.1}%</td><td>{}</td></tr>",
            esc(&st.stage),
            short(st.seconds),
            100.0 * st.share,
            esc(&st.effects.join(", "))
        )?;
    }
    h += "</table>\n";

    if let Ok(ts) = read_timeseries(&dir.join("timeseries.csv")) {
        if let Some(svg) = power_svg(&ts) {
            h += "<h2>Stirrer power</h2>\n<figure>";
            h += &svg;
            h += "</figure>\n";
        }
    }

    for (name, heading, meaning) in [
        (
            "collisions.csv",
            "Collisions by mode",
            "Each collision is counted once, with the energies of its relative motion at \
             onset split into the paper's four modes (its Fig. 9 plots the share of this \
             energy); beside them, the power the model's mechanisms dissipated for each mode: \
             what a mode's collisions bring is not what the contacts take out of it.",
        ),
        (
            "dissipation.csv",
            "Dissipation by mechanism",
            "The energy ledger's own terms over the window: they sum to the dissipated power. \
             Impact is the normal dashpots' and the squeeze films', shearing the friction's and \
             the films' shear, rolling the films' rolling resistance; nothing resists torsion.",
        ),
        (
            "regions.csv",
            "Regions",
            "The collisions that began in each of the nine regions, as a share of all (the \
             paper's Fig. 8) and per second.",
        ),
    ] {
        if let Ok(text) = std::fs::read_to_string(dir.join(name)) {
            writeln!(h, "<h2>{heading} (<code>{name}</code>)</h2>")?;
            writeln!(h, "<p>{}</p>", esc(meaning))?;
            h += &csv_table(&text);
        }
    }
    if let Some(a) = &s.analysis {
        if let Some(p) = a.dissipated_power_W {
            writeln!(
                h,
                "<p>Dissipated power over t = {} … {} s (energy ledger): <b>{} W</b>.</p>",
                short(a.window[0]),
                short(a.window[1]),
                short(p)
            )?;
        }
    }

    let mut svgs: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "svg"))
        .collect();
    svgs.sort();
    if !svgs.is_empty() {
        h += "<h2>Plots</h2>\n";
    }
    for p in svgs {
        let svg =
            std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        writeln!(
            h,
            "<figure>{svg}<figcaption><code>{}</code></figcaption></figure>",
            esc(&name)
        )?;
    }
    h += "</body></html>\n";
    let page = dir.join("report.html");
    write_atomic(&page, h.as_bytes())?;
    Ok(page)
}

fn csv_table(text: &str) -> String {
    let mut lines = text.lines();
    let mut s = String::from("<table>");
    if let Some(head) = lines.next() {
        s += "<tr>";
        for c in head.split(',') {
            s += &format!("<th>{}</th>", esc(c));
        }
        s += "</tr>\n";
    }
    for l in lines {
        s += "<tr>";
        for c in l.split(',') {
            let shown = c.parse::<f64>().map_or(c.to_string(), |v| {
                if v.fract() == 0.0 && v.abs() < 1e15 {
                    format!("{v}")
                } else {
                    format!("{v:.4}")
                        .parse::<f64>()
                        .ok()
                        .filter(|x| *x != 0.0)
                        .map_or(format!("{v:.3e}"), |_| format!("{v:.4}"))
                }
            });
            s += &format!("<td>{}</td>", esc(&shown));
        }
        s += "</tr>\n";
    }
    s + "</table>\n"
}

/// Stirrer power against time from `timeseries.csv` (None when there is no power).
fn power_svg(ts: &[Sample]) -> Option<String> {
    let pts: Vec<(f64, f64)> = ts.iter().map(|s| (s.t, s.stirrer_power)).collect();
    let pmax = pts.iter().map(|p| p.1).fold(0.0, f64::max);
    let tmax = pts.last()?.0;
    if pts.len() < 2 || pmax <= 0.0 || tmax <= 0.0 {
        return None;
    }
    let (w, hh, left, top, pw, ph) = (720.0, 300.0, 70.0, 20.0, 620.0, 230.0);
    let ystep = tick_step(pmax);
    let ymax = (pmax / ystep).ceil() * ystep;
    let pmin = pts.iter().map(|p| p.1).fold(0.0, f64::min);
    let ymin = (pmin / ystep).floor() * ystep;
    let sx = |t: f64| left + t / tmax * pw;
    let sy = |p: f64| top + ph - (p - ymin) / (ymax - ymin) * ph;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{hh}\" font-family=\"sans-serif\" font-size=\"12\">\
         <rect x=\"{left}\" y=\"{top}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"black\"/>"
    );
    let mut p = ymin;
    while p <= ymax + 1e-12 {
        s += &format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
            left - 5.0,
            sy(p) + 4.0,
            short(p)
        );
        p += ystep;
    }
    let xstep = tick_step(tmax);
    let mut t = 0.0;
    while t <= tmax + 1e-12 {
        s += &format!(
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
            sx(t),
            top + ph + 16.0,
            short(t)
        );
        t += xstep;
    }
    let path: Vec<String> = pts
        .iter()
        .map(|(t, p)| format!("{:.1},{:.1}", sx(*t), sy(*p)))
        .collect();
    s += &format!(
        "<polyline points=\"{}\" fill=\"none\" stroke=\"#1f77b4\"/>\
         <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">t (s)</text>\
         <text transform=\"translate(18 {:.1}) rotate(-90)\" text-anchor=\"middle\">stirrer power (W)</text></svg>",
        path.join(" "),
        left + pw / 2.0,
        hh - 20.0,
        top + ph / 2.0
    );
    Some(s)
}
