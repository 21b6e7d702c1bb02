//! `beadmill calibrate` (paper §4.1): fit the friction coefficient μ to measured dry net power
//! against speed, then for each liquid the simulation viscosity at one speed, both by least
//! squares over a sweep of candidates, and report the residual curves (paper Figs 5–6).
//!
//! The data file is CSV with the header `rpm,liquid,power_W`: one row per measurement, `liquid`
//! = `dry` for the dry mill, any other name for a liquid (its real viscosity is not needed:
//! the fit finds the simulation's).

use crate::sweep::{ensure_fill, run_jobs, run_power, Job};
use anyhow::{bail, Context, Result};
use beadmill::output::write_atomic;
use beadmill::scene::{self, SceneSource};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One measured point.
#[derive(Clone, Debug, PartialEq)]
pub struct Measured {
    pub rpm: f64,
    pub liquid: String,
    pub power: f64,
}

/// Reads the measurements, naming the line of anything wrong.
pub fn read_data(path: &Path) -> Result<Vec<Measured>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    let Some((_, header)) = lines.next() else {
        bail!("{}: empty", path.display())
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols != ["rpm", "liquid", "power_W"] {
        bail!(
            "{}: the header must be `rpm,liquid,power_W`, found `{header}`",
            path.display()
        );
    }
    let mut out = Vec::new();
    for (n, line) in lines {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let at = |what: &str| format!("{}:{}: {what}", path.display(), n + 1);
        if f.len() != 3 {
            bail!(at(&format!("expected 3 fields, found {}", f.len())));
        }
        let num = |s: &str, name: &str| -> Result<f64> {
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
                _ => bail!(at(&format!("{name} `{s}` must be a number ≥ 0"))),
            }
        };
        if f[1].is_empty() {
            bail!(at("the liquid is empty (use `dry` for the dry mill)"));
        }
        out.push(Measured {
            rpm: num(f[0], "rpm")?,
            liquid: f[1].to_string(),
            power: num(f[2], "power_W")?,
        });
    }
    if !out.iter().any(|m| m.liquid == "dry") {
        bail!(
            "{}: no `dry` rows: μ is fitted on dry data first",
            path.display()
        );
    }
    Ok(out)
}

pub struct Calibrate {
    pub scene: String,
    pub data: PathBuf,
    pub out: PathBuf,
    pub friction: Vec<f64>,
    pub viscosity: Vec<f64>,
    /// Speed at which each liquid's viscosity is fitted (default: its first measured speed).
    pub at: Option<f64>,
    pub jobs: usize,
    pub set: Vec<String>,
    pub quiet: bool,
}

/// `calibration.json`; field names carry their units.
#[derive(Serialize)]
#[allow(non_snake_case)]
struct Report {
    friction: f64,
    friction_ssr_W2: f64,
    viscosity_Pa_s: BTreeMap<String, f64>,
    viscosity_fitted_at_rpm: BTreeMap<String, f64>,
}

fn dir_for(out: &Path, group: &str, mu: f64, eta: f64, rpm: f64) -> PathBuf {
    out.join(group).join(format!("mu{mu}_eta{eta}_rpm{rpm}"))
}

fn job(out: &Path, group: &str, mu: f64, eta: f64, rpm: f64) -> Job {
    Job {
        dir: dir_for(out, group, mu, eta, rpm),
        sets: vec![
            format!("material.friction={mu}"),
            format!("effects.lubrication.viscosity={eta}"),
            format!("stirrer.rpm={rpm}"),
        ],
        label: format!("μ = {mu}, {eta} Pa s, {rpm} rpm"),
    }
}

pub fn run(c: Calibrate) -> Result<()> {
    let data = read_data(&c.data)?;
    let source = SceneSource::resolve(&c.scene)?;
    let mut probe = c.set.clone();
    probe.push(format!("stirrer.rpm={}", data[0].rpm));
    scene::load(&source, &probe)?.build(&source)?;
    let exe = std::env::current_exe().context("cannot find the beadmill executable")?;
    std::fs::create_dir_all(&c.out)
        .with_context(|| format!("cannot create {}", c.out.display()))?;
    let state = c.out.join("fill.state");
    ensure_fill(&exe, &c.scene, &c.set, &state)?;
    let run_all = |jobs: Vec<Job>, what: &str| -> Result<()> {
        let todo = jobs
            .into_iter()
            .filter(|j| !j.dir.join("summary.json").exists())
            .collect();
        let failed = run_jobs(
            &exe,
            &c.scene,
            Some(&state),
            &c.set,
            todo,
            c.jobs,
            c.quiet,
            what,
        )?;
        if !failed.is_empty() {
            bail!("{} runs failed:\n{}", failed.len(), failed.join("\n"));
        }
        Ok(())
    };
    let out = c.out.as_path();
    let power = |group: &str, mu: f64, eta: f64, rpm: f64| {
        run_power(&dir_for(out, group, mu, eta, rpm)).map(|p| p.power)
    };

    // μ on the dry data.
    let dry: Vec<&Measured> = data.iter().filter(|m| m.liquid == "dry").collect();
    run_all(
        c.friction
            .iter()
            .flat_map(|&mu| {
                dry.iter()
                    .map(move |m| job(out, "friction", mu, 0.0, m.rpm))
            })
            .collect(),
        "friction",
    )?;
    let mut fit = String::from("friction,ssr_W2\n");
    let mut best = (f64::NAN, f64::INFINITY);
    for &mu in &c.friction {
        let mut ssr = 0.0;
        for m in &dry {
            ssr += (power("friction", mu, 0.0, m.rpm)? - m.power).powi(2);
        }
        fit += &format!("{mu},{ssr}\n");
        if ssr < best.1 {
            best = (mu, ssr);
        }
    }
    write_atomic(&c.out.join("friction.csv"), fit.as_bytes())?;
    let mu = best.0;
    let mut residuals = String::from("liquid,rpm,viscosity,measured_W,simulated_W,residual_W\n");
    for m in &dry {
        let p = power("friction", mu, 0.0, m.rpm)?;
        residuals += &format!("dry,{},0,{},{p},{}\n", m.rpm, m.power, p - m.power);
    }

    // Each liquid's viscosity at one speed, then its residual curve.
    let mut liquids: Vec<&str> = data
        .iter()
        .filter(|m| m.liquid != "dry")
        .map(|m| m.liquid.as_str())
        .collect();
    liquids.dedup();
    liquids.sort();
    liquids.dedup();
    let mut report = Report {
        friction: mu,
        friction_ssr_W2: best.1,
        viscosity_Pa_s: BTreeMap::new(),
        viscosity_fitted_at_rpm: BTreeMap::new(),
    };
    let mut vfit = String::from("liquid,viscosity,rpm,measured_W,simulated_W\n");
    for liquid in liquids {
        let rows: Vec<&Measured> = data.iter().filter(|m| m.liquid == liquid).collect();
        let target = match c.at {
            Some(at) => *rows
                .iter()
                .find(|m| m.rpm == at)
                .with_context(|| format!("{liquid}: no measurement at {at} rpm"))?,
            None => rows[0],
        };
        let group = format!("viscosity/{liquid}");
        run_all(
            c.viscosity
                .iter()
                .map(|&eta| job(out, &group, mu, eta, target.rpm))
                .collect(),
            liquid,
        )?;
        let mut best_eta = (f64::NAN, f64::INFINITY);
        for &eta in &c.viscosity {
            let p = power(&group, mu, eta, target.rpm)?;
            vfit += &format!("{liquid},{eta},{},{},{p}\n", target.rpm, target.power);
            let r2 = (p - target.power).powi(2);
            if r2 < best_eta.1 {
                best_eta = (eta, r2);
            }
        }
        let eta = best_eta.0;
        run_all(
            rows.iter()
                .map(|m| job(out, &group, mu, eta, m.rpm))
                .collect(),
            liquid,
        )?;
        for m in &rows {
            let p = power(&group, mu, eta, m.rpm)?;
            residuals += &format!("{liquid},{},{eta},{},{p},{}\n", m.rpm, m.power, p - m.power);
        }
        report.viscosity_Pa_s.insert(liquid.to_string(), eta);
        report
            .viscosity_fitted_at_rpm
            .insert(liquid.to_string(), target.rpm);
    }
    write_atomic(&c.out.join("viscosity.csv"), vfit.as_bytes())?;
    write_atomic(&c.out.join("residuals.csv"), residuals.as_bytes())?;
    write_atomic(
        &c.out.join("calibration.json"),
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    println!(
        "friction μ = {mu} (sum of squared residuals {:.4e} W²)",
        best.1
    );
    for (l, e) in &report.viscosity_Pa_s {
        println!(
            "{l}: simulation viscosity {e} Pa s (fitted at {} rpm)",
            report.viscosity_fitted_at_rpm[l]
        );
    }
    println!(
        "wrote calibration.json, friction.csv, viscosity.csv and residuals.csv in {}",
        c.out.display()
    );
    Ok(())
}
