//! `timeseries.csv`: one [`Sample`] of the world per row, at every `run.sample_every`.

use super::cell;
use super::ReadError;
use serde::Serialize;
use std::path::Path;

/// Header of `timeseries.csv`. Work and dissipation are cumulative, in J; the last three
/// columns split `dissipated_lubrication` by mechanism (squeeze, shear, rolling resistance),
/// filled when the run tracks it (collision analysis), empty otherwise.
pub const TIMESERIES_HEADER: &str =
    "t,kinetic_energy,rotational_energy,stirrer_torque,stirrer_power,\
wall_torque,contacts,lubricated_pairs,work_stirrer,dissipated_contact,dissipated_friction,\
dissipated_lubrication,mechanical_energy,dissipated_squeeze,dissipated_film_shear,\
dissipated_film_rolling";

/// One row of `timeseries.csv`.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Sample {
    pub t: f64,
    pub kinetic_energy: f64,
    pub rotational_energy: f64,
    pub stirrer_torque: f64,
    pub stirrer_power: f64,
    pub wall_torque: f64,
    pub contacts: u64,
    pub lubricated_pairs: u64,
    pub work_stirrer: f64,
    pub dissipated_contact: f64,
    pub dissipated_friction: f64,
    pub dissipated_lubrication: f64,
    pub mechanical_energy: f64,
    /// The films' dissipation by mechanism, when the run tracks it (collision analysis).
    pub dissipated_squeeze: Option<f64>,
    pub dissipated_film_shear: Option<f64>,
    pub dissipated_film_rolling: Option<f64>,
}

impl Sample {
    /// Reads a row written by [`Sample::csv_row`].
    pub fn parse(row: &str) -> Option<Self> {
        let c: Vec<&str> = row.trim().split(',').collect();
        if c.len() != 16 {
            return None;
        }
        let f = |k: usize| c[k].parse::<f64>().ok();
        let g = |k: usize| -> Option<Option<f64>> {
            if c[k].is_empty() {
                Some(None)
            } else {
                c[k].parse::<f64>().ok().map(Some)
            }
        };
        Some(Self {
            t: f(0)?,
            kinetic_energy: f(1)?,
            rotational_energy: f(2)?,
            stirrer_torque: f(3)?,
            stirrer_power: f(4)?,
            wall_torque: f(5)?,
            contacts: c[6].parse().ok()?,
            lubricated_pairs: c[7].parse().ok()?,
            work_stirrer: f(8)?,
            dissipated_contact: f(9)?,
            dissipated_friction: f(10)?,
            dissipated_lubrication: f(11)?,
            mechanical_energy: f(12)?,
            dissipated_squeeze: g(13)?,
            dissipated_film_shear: g(14)?,
            dissipated_film_rolling: g(15)?,
        })
    }

    /// The row as `timeseries.csv` writes it, with its line break.
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            self.t,
            self.kinetic_energy,
            self.rotational_energy,
            self.stirrer_torque,
            self.stirrer_power,
            self.wall_torque,
            self.contacts,
            self.lubricated_pairs,
            self.work_stirrer,
            self.dissipated_contact,
            self.dissipated_friction,
            self.dissipated_lubrication,
            self.mechanical_energy,
            cell(self.dissipated_squeeze),
            cell(self.dissipated_film_shear),
            cell(self.dissipated_film_rolling)
        )
    }
}

/// Every row of a `timeseries.csv`, checked against the header this beadmill writes; an error
/// names the file and the line.
pub fn read_timeseries(path: &Path) -> Result<Vec<Sample>, ReadError> {
    let text = std::fs::read_to_string(path).map_err(ReadError::io(path))?;
    let at = |line: usize, what: String| ReadError::Line {
        path: path.to_path_buf(),
        line,
        what,
    };
    let mut lines = text.lines();
    if lines.next() != Some(TIMESERIES_HEADER) {
        return Err(at(
            1,
            format!(
                "not the header of a beadmill timeseries.csv (written by another version?): \
                 expected `{TIMESERIES_HEADER}`"
            ),
        ));
    }
    lines
        .enumerate()
        .map(|(k, row)| Sample::parse(row).ok_or_else(|| at(k + 2, format!("bad row `{row}`"))))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What `csv_row` writes `read_timeseries` reads back bit for bit, the empty cells as None;
    /// a short row or a foreign header is refused with its file and line.
    #[test]
    fn rows_read_back_as_written_and_bad_ones_are_named() {
        let d = std::env::temp_dir().join(format!("beadmill-timeseries-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let path = d.join("timeseries.csv");
        let rows = [
            Sample {
                t: 0.1,
                stirrer_power: 1.0 / 3.0,
                contacts: 7,
                ..Sample::default()
            },
            Sample {
                t: 0.2,
                work_stirrer: 1e-300,
                dissipated_squeeze: Some(2.5),
                dissipated_film_shear: Some(-0.0),
                dissipated_film_rolling: Some(1e300),
                ..Sample::default()
            },
        ];
        let mut csv = format!("{TIMESERIES_HEADER}\n");
        for r in &rows {
            csv += &r.csv_row();
        }
        std::fs::write(&path, &csv).unwrap();
        let back = read_timeseries(&path).unwrap();
        assert_eq!(format!("{back:?}"), format!("{rows:?}"));

        std::fs::write(&path, format!("{csv}0.3,1,2\n")).unwrap();
        let e = format!("{:#}", read_timeseries(&path).unwrap_err());
        assert!(e.contains("timeseries.csv:4"), "{e}");
        std::fs::write(&path, "t,power\n0,1\n").unwrap();
        let e = format!("{:#}", read_timeseries(&path).unwrap_err());
        assert!(e.contains("timeseries.csv:1"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
