//! The drive of the rotating parts: a constant speed or a schedule of (time, speed) steps
//! like the paper's ramp. Speeds are angular velocities in rad/s about +x; rpm lives at the
//! edges (scene files, reports).

use std::f64::consts::PI;

/// rad/s per rpm.
pub const RAD_PER_S_PER_RPM: f64 = 2.0 * PI / 60.0;

#[derive(Clone, Debug, PartialEq)]
pub struct Drive {
    /// (start time s, ω rad/s), sorted by time; ω before the first start is the first ω.
    steps: Vec<(f64, f64)>,
}

impl Default for Drive {
    fn default() -> Self {
        Drive::constant(0.0)
    }
}

impl Drive {
    pub fn constant(omega: f64) -> Self {
        Self {
            steps: vec![(0.0, omega)],
        }
    }

    /// Steps of (time, ω); must be non-empty and sorted by time.
    pub fn schedule(steps: Vec<(f64, f64)>) -> Self {
        assert!(!steps.is_empty() && steps.windows(2).all(|w| w[0].0 <= w[1].0));
        Self { steps }
    }

    /// ω in force at time `t`.
    pub fn omega_at(&self, t: f64) -> f64 {
        let k = self.steps.partition_point(|s| s.0 <= t);
        self.steps[k.saturating_sub(1)].1
    }

    /// The largest speed the drive reaches.
    pub fn max_omega(&self) -> f64 {
        self.steps.iter().map(|s| s.1.abs()).fold(0.0, f64::max)
    }

    /// Time of the last change of speed (0 for a constant drive).
    pub fn last_change(&self) -> f64 {
        self.steps.last().map_or(0.0, |s| s.0.max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::Drive;

    #[test]
    fn schedule_steps_at_their_times() {
        let d = Drive::schedule(vec![(0.0, 10.0), (0.05, 20.0), (0.1, 30.0)]);
        assert_eq!(d.omega_at(0.0), 10.0);
        assert_eq!(d.omega_at(0.049), 10.0);
        assert_eq!(d.omega_at(0.05), 20.0);
        assert_eq!(d.omega_at(1.0), 30.0);
        assert_eq!(d.max_omega(), 30.0);
        assert_eq!(d.last_change(), 0.1);
        assert_eq!(Drive::constant(5.0).omega_at(-1.0), 5.0);
    }
}
