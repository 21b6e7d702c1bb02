//! VTK output for ParaView and friends: one legacy-format PolyData file per sample
//! (`beads_NNNNNN.vtk`: points with radius, diameter, velocity and angular velocity) and a
//! `beads.vtk.series` index that gives ParaView the simulated time of each file.

use crate::dem::World;
use crate::output::write_atomic;
use anyhow::{Context, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Writes the files of a run into one folder.
pub struct VtkSeries {
    dir: PathBuf,
    /// (file name, time) of every file written.
    pub files: Vec<(String, f64)>,
}

impl VtkSeries {
    pub fn create(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            files: Vec::new(),
        })
    }

    /// Writes the current state as the next file of the series.
    pub fn write(&mut self, world: &World) -> Result<()> {
        let name = format!("beads_{:06}.vtk", self.files.len());
        write_atomic(&self.dir.join(&name), polydata(world).as_bytes())
            .with_context(|| format!("cannot write {}", self.dir.join(&name).display()))?;
        self.files.push((name, world.time));
        self.write_index()
    }

    fn write_index(&self) -> Result<()> {
        let entries: Vec<String> = self
            .files
            .iter()
            .map(|(n, t)| format!("    {{ \"name\": \"{n}\", \"time\": {t:e} }}"))
            .collect();
        let text = format!(
            "{{\n  \"file-series-version\": \"1.0\",\n  \"files\": [\n{}\n  ]\n}}\n",
            entries.join(",\n")
        );
        write_atomic(&self.dir.join("beads.vtk.series"), text.as_bytes())?;
        Ok(())
    }
}

/// The beads of `world` as a legacy ASCII VTK PolyData data set (format version 3.0).
pub fn polydata(world: &World) -> String {
    let b = &world.beads;
    let n = b.len();
    let mut s = String::with_capacity(n * 160);
    let _ = write!(
        s,
        "# vtk DataFile Version 3.0\nbeadmill beads at t = {:e} s, step {}\nASCII\nDATASET POLYDATA\nPOINTS {n} double\n",
        world.time, world.steps
    );
    // Points in id order, so that point k is the same bead in every file of a series.
    let slots: Vec<usize> = world.slots_by_id().collect();
    for &k in &slots {
        let x = b.x[k];
        let _ = writeln!(s, "{:e} {:e} {:e}", x.x, x.y, x.z);
    }
    let _ = writeln!(s, "VERTICES {n} {}", 2 * n);
    for i in 0..n {
        let _ = writeln!(s, "1 {i}");
    }
    let _ = writeln!(
        s,
        "POINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default"
    );
    for &k in &slots {
        let _ = writeln!(s, "{:e}", b.radius[k]);
    }
    let _ = writeln!(s, "SCALARS diameter double 1\nLOOKUP_TABLE default");
    for &k in &slots {
        let _ = writeln!(s, "{:e}", 2.0 * b.radius[k]);
    }
    for (name, v) in [("velocity", &b.v), ("angular_velocity", &b.w)] {
        let _ = writeln!(s, "VECTORS {name} double");
        for &k in &slots {
            let q = v[k];
            let _ = writeln!(s, "{:e} {:e} {:e}", q.x, q.y, q.z);
        }
    }
    s
}
