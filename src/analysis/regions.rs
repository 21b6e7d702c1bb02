//! The nine regions of the paper's Fig. 8: three radial rings of equal empty-chamber volume
//! (1 inner … 3 outer) times three axial thirds (B back = motor side at x = 0, C centre,
//! F front), named `1B` … `3F`. The chamber is a cylinder along x from 0 to `length`.

use glam::DVec3;

pub const NAMES: [&str; 9] = ["1B", "1C", "1F", "2B", "2C", "2F", "3B", "3C", "3F"];

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Regions {
    pub radius: f64,
    pub length: f64,
}

impl Regions {
    /// Ring 0..3 and third 0..3 of a point; points beyond the wall count in the outer ring,
    /// points beyond the end plates in the end thirds.
    pub fn ring_third(&self, p: DVec3) -> (usize, usize) {
        let r2 = (p.y * p.y + p.z * p.z) / (self.radius * self.radius);
        let ring = if r2 < 1.0 / 3.0 {
            0
        } else if r2 < 2.0 / 3.0 {
            1
        } else {
            2
        };
        let third = ((p.x / self.length * 3.0).floor().max(0.0) as usize).min(2);
        (ring, third)
    }

    /// Index into [`NAMES`].
    pub fn index(&self, p: DVec3) -> usize {
        let (ring, third) = self.ring_third(p);
        3 * ring + third
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_ring_and_third() {
        let g = Regions {
            radius: 0.042,
            length: 0.2,
        };
        assert_eq!(NAMES[g.index(DVec3::new(0.01, 0.0, 0.001))], "1B");
        assert_eq!(NAMES[g.index(DVec3::new(0.1, 0.03, 0.0))], "2C");
        assert_eq!(NAMES[g.index(DVec3::new(0.19, 0.0, -0.04))], "3F");
        assert_eq!(NAMES[g.index(DVec3::new(0.25, 0.0, -0.05))], "3F");
    }

    /// The ring boundaries R/√3 and R√(2/3) split the empty cross-section into equal areas:
    /// counted on a fine grid of the disk, each region holds a ninth within 0.2%.
    #[test]
    fn rings_split_the_empty_chamber_into_equal_volumes() {
        let g = Regions {
            radius: 0.042,
            length: 0.2,
        };
        let n = 1200;
        let mut count = [0usize; 9];
        for iy in 0..n {
            for iz in 0..n {
                let y = (iy as f64 + 0.5) / n as f64 * 2.0 * g.radius - g.radius;
                let z = (iz as f64 + 0.5) / n as f64 * 2.0 * g.radius - g.radius;
                if y * y + z * z < g.radius * g.radius {
                    for x in [0.03, 0.1, 0.17] {
                        count[g.index(DVec3::new(x, y, z))] += 1;
                    }
                }
            }
        }
        let total: usize = count.iter().sum();
        for (k, c) in count.iter().enumerate() {
            let share = *c as f64 / total as f64;
            assert!((share * 9.0 - 1.0).abs() < 2e-3, "{}: {share}", NAMES[k]);
        }
    }
}
