//! `beadmill report DIR`: one self-contained HTML page of a finished run — the summary
//! numbers, the per-stage timing, the analysis tables, a plot of the stirrer power against
//! time, and every SVG plot the run wrote, inlined (no external files or scripts).

use anyhow::{bail, Context, Result};
use beadmill::output::write_atomic;
use beadmill::plot::{esc, short, tick_step};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub fn write(dir: &Path) -> Result<PathBuf> {
    let summary_path = dir.join("summary.json");
    if !summary_path.is_file() {
        bail!(
            "{} has no summary.json: give a folder written by `beadmill run` (a run that finished)",
            dir.display()
        );
    }
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(&summary_path)
            .with_context(|| format!("cannot read {}", summary_path.display()))?,
    )
    .with_context(|| format!("{} is not valid JSON", summary_path.display()))?;
    let mut h = String::new();
    let title = summary["scene"].as_str().unwrap_or("run");
    write!(
        h,
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>beadmill: {}</title>\n<style>\
         body{{font-family:sans-serif;max-width:980px;margin:2em auto;color:#222}}\
         table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}\
         th{{background:#f3f3f3}}td:first-child,th:first-child{{text-align:left}}figure{{margin:1em 0}}</style></head><body>\n\
         <h1>{}</h1>\n<p>{} — written by <code>beadmill report {}</code></p>\n",
        esc(title),
        esc(title),
        esc(summary["origin"].as_str().unwrap_or("")),
        esc(&dir.display().to_string())
    )?;

    h += "<h2>Summary</h2>\n<table>\n";
    let num = |k: &str| summary[k].as_f64();
    let rows: [(&str, Option<String>); 14] = [
        ("beads", num("beads").map(|v| format!("{v}"))),
        (
            "effects",
            summary["effects"].as_array().map(|a| {
                a.iter()
                    .filter_map(|v| v.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            }),
        ),
        ("steps", num("steps").map(|v| format!("{v}"))),
        ("time step (s)", num("dt").map(|v| format!("{v:.4e}"))),
        ("set by", summary["dt_bound"].as_str().map(String::from)),
        ("simulated time (s)", num("simulated_time").map(short)),
        ("wall time (s)", num("wall_time_s").map(short)),
        (
            "particle-steps/s",
            num("particle_steps_per_s").map(|v| format!("{v:.3e}")),
        ),
        ("stirrer speed (rpm)", num("rpm").map(short)),
        (
            "averaging window (s)",
            summary["steady_window"].as_array().map(|w| {
                format!(
                    "{} … {} ({} revolutions)",
                    short(w[0].as_f64().unwrap_or(0.0)),
                    short(w[1].as_f64().unwrap_or(0.0)),
                    num("window_revolutions").map_or("?".into(), short)
                )
            }),
        ),
        (
            "stirrer torque (N m)",
            num("stirrer_torque_Nm").map(|v| {
                format!(
                    "{v:.4e} ± {:.1e}",
                    num("stirrer_torque_se_Nm").unwrap_or(f64::NAN)
                )
            }),
        ),
        (
            "stirrer power (W)",
            num("stirrer_power_W").map(|v| {
                format!(
                    "{} ± {}",
                    short(v),
                    short(num("stirrer_power_se_W").unwrap_or(f64::NAN))
                )
            }),
        ),
        (
            "steady",
            summary["steady"].as_bool().map(|b| {
                format!(
                    "{} (halves differ by {} ± {} W)",
                    if b { "yes" } else { "no: the power drifts" },
                    short(num("power_drift_W").unwrap_or(f64::NAN)),
                    short(num("power_drift_se_W").unwrap_or(f64::NAN))
                )
            }),
        ),
        (
            "energy balance error",
            num("energy_balance_error").map(|v| format!("{v:.2e}")),
        ),
    ];
    for (k, v) in rows {
        if let Some(v) = v {
            writeln!(h, "<tr><td>{k}</td><td>{}</td></tr>", esc(&v))?;
        }
    }
    h += "</table>\n";

    if let Some(stages) = summary["stages"].as_array() {
        h += "<h2>Where the time went</h2>\n<table><tr><th>stage</th><th>seconds</th><th>share</th><th>effects</th></tr>\n";
        for s in stages {
            let share = s["share"].as_f64().unwrap_or(0.0);
            writeln!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{:.1}%</td><td>{}</td></tr>",
                esc(s["stage"].as_str().unwrap_or("")),
                short(s["seconds"].as_f64().unwrap_or(0.0)),
                100.0 * share,
                esc(&s["effects"]
                    .as_array()
                    .map(|a| a
                        .iter()
                        .filter_map(|v| v.as_str())
                        .collect::<Vec<_>>()
                        .join(", "))
                    .unwrap_or_default())
            )?;
        }
        h += "</table>\n";
    }

    if let Ok(ts) = std::fs::read_to_string(dir.join("timeseries.csv")) {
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
    if let Some(a) = summary.get("analysis").filter(|a| !a.is_null()) {
        if let Some(p) = a["dissipated_power_W"].as_f64() {
            writeln!(
                h,
                "<p>Dissipated power over t = {} … {} s (energy ledger): <b>{} W</b>.</p>",
                short(a["window"][0].as_f64().unwrap_or(0.0)),
                short(a["window"][1].as_f64().unwrap_or(0.0)),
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
fn power_svg(ts: &str) -> Option<String> {
    let mut lines = ts.lines();
    let head: Vec<&str> = lines.next()?.split(',').collect();
    let (it, ip) = (
        head.iter().position(|c| *c == "t")?,
        head.iter().position(|c| *c == "stirrer_power")?,
    );
    let pts: Vec<(f64, f64)> = lines
        .filter_map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            Some((c.get(it)?.parse().ok()?, c.get(ip)?.parse().ok()?))
        })
        .collect();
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
