//! The drive of the rotating parts: a constant speed or a schedule of (time, speed) steps
//! like the paper's ramp, optionally reached from rest along a linear start-up ramp. Speeds
//! are angular velocities in rad/s about +x; rpm lives at the edges (scene files, reports).

use std::f64::consts::PI;

/// rad/s per rpm.
pub const RAD_PER_S_PER_RPM: f64 = 2.0 * PI / 60.0;

#[derive(Clone, Debug, PartialEq)]
pub struct Drive {
    /// (start time s, ω rad/s), sorted by time; ω before the first start is the first ω.
    steps: Vec<(f64, f64)>,
    /// Seconds over which the speed rises linearly from rest at t = 0 to the schedule's (0: it
    /// starts at full speed).
    ramp: f64,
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
            ramp: 0.0,
        }
    }

    /// This drive started from rest: the speed rises linearly to the schedule's over `seconds`.
    pub fn with_ramp(mut self, seconds: f64) -> Self {
        self.ramp = seconds.max(0.0);
        self
    }

    /// Steps of (time, ω); must be non-empty and sorted by time.
    pub fn schedule(steps: Vec<(f64, f64)>) -> Self {
        assert!(!steps.is_empty() && steps.windows(2).all(|w| w[0].0 <= w[1].0));
        Self { steps, ramp: 0.0 }
    }

    /// ω in force at time `t`.
    pub fn omega_at(&self, t: f64) -> f64 {
        let k = self.steps.partition_point(|s| s.0 <= t);
        let omega = self.steps[k.saturating_sub(1)].1;
        if self.ramp > 0.0 && t < self.ramp {
            omega * (t.max(0.0) / self.ramp)
        } else {
            omega
        }
    }

    /// The largest speed the drive reaches.
    pub fn max_omega(&self) -> f64 {
        self.steps.iter().map(|s| s.1.abs()).fold(0.0, f64::max)
    }

    /// Time of the last change of speed: the end of the ramp or the last step (0 for a
    /// constant drive from full speed).
    pub fn last_change(&self) -> f64 {
        self.steps
            .last()
            .map_or(0.0, |s| s.0.max(0.0))
            .max(self.ramp)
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

    #[test]
    fn a_ramp_rises_linearly_from_rest() {
        let d = Drive::constant(100.0).with_ramp(0.01);
        assert_eq!(d.omega_at(0.0), 0.0);
        assert!((d.omega_at(0.0025) - 25.0).abs() < 1e-12);
        assert_eq!(d.omega_at(0.01), 100.0);
        assert_eq!(d.omega_at(1.0), 100.0);
        assert_eq!(d.last_change(), 0.01);
        assert_eq!(d.max_omega(), 100.0);
    }
}
