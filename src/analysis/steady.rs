//! Steady state of the stirrer torque, and means over the steady window only.
//!
//! Criterion: after the last change of speed, the torque samples are cut into blocks of one
//! stirrer revolution. The reference is the mean over the last half of the blocks. Going back
//! from the last block, blocks are taken into the window while their mean lies within
//! `TOLERANCE` of the reference; the first block after the change (the transient) is never
//! taken. The torque is steady when the window holds at least `MIN_BLOCKS` revolutions.

/// Relative tolerance of a block mean around the reference.
pub const TOLERANCE: f64 = 0.10;
/// Revolutions the steady window must span.
pub const MIN_BLOCKS: usize = 2;

/// The steady window and the means over it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Steady {
    pub t0: f64,
    pub t1: f64,
    pub revolutions: usize,
    pub mean_torque: f64,
    pub mean_power: f64,
}

/// `samples`: (t, torque, power), in time order. `since`: time of the last change of speed;
/// `period`: one revolution, s. None when the torque has not settled.
pub fn detect(samples: &[(f64, f64, f64)], since: f64, period: f64) -> Option<Steady> {
    if !(period > 0.0 && period.is_finite()) {
        return None;
    }
    let after: Vec<&(f64, f64, f64)> = samples.iter().filter(|s| s.0 >= since).collect();
    let t_end = after.last()?.0;
    let nblocks = ((t_end - since) / period).floor() as usize;
    if nblocks < MIN_BLOCKS + 1 {
        return None;
    }
    // Blocks end at t_end and run backwards, so the last block is whole.
    let block_of = |t: f64| ((t_end - t) / period).floor() as usize; // 0 = last block
    let mut sums = vec![(0.0, 0usize); nblocks];
    for s in &after {
        let b = block_of(s.0);
        if b < nblocks {
            sums[b].0 += s.1;
            sums[b].1 += 1;
        }
    }
    if sums.iter().any(|s| s.1 == 0) {
        return None;
    }
    let means: Vec<f64> = sums.iter().map(|s| s.0 / s.1 as f64).collect();
    let half = (nblocks / 2).max(1);
    let reference = means[..half].iter().sum::<f64>() / half as f64;
    // Never the oldest block: it holds the transient right after the change.
    let mut taken = 0;
    while taken < nblocks - 1 && (means[taken] - reference).abs() <= TOLERANCE * reference.abs() {
        taken += 1;
    }
    if taken < MIN_BLOCKS {
        return None;
    }
    let t0 = t_end - taken as f64 * period;
    let window: Vec<&&(f64, f64, f64)> = after.iter().filter(|s| s.0 >= t0).collect();
    let n = window.len() as f64;
    Some(Steady {
        t0,
        t1: t_end,
        revolutions: taken,
        mean_torque: window.iter().map(|s| s.1).sum::<f64>() / n,
        mean_power: window.iter().map(|s| s.2).sum::<f64>() / n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(f: impl Fn(f64) -> f64) -> Vec<(f64, f64, f64)> {
        (0..=1000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                (t, f(t), 2.0 * f(t))
            })
            .collect()
    }

    #[test]
    fn settles_after_a_transient() {
        // Torque relaxing to 1 with time constant 0.05 s, plus a ripple; period 0.1 s.
        let s = series(|t| 1.0 - (-t / 0.05).exp() + 0.05 * (t * 200.0).sin());
        let st = detect(&s, 0.0, 0.1).expect("steady");
        assert!(st.t0 > 0.099 && st.t0 <= 0.3, "window starts at {}", st.t0);
        assert!((st.mean_torque - 1.0).abs() < 0.02);
        assert!((st.mean_power - 2.0).abs() < 0.04);
        assert!(st.revolutions >= 7);
    }

    #[test]
    fn a_ramp_is_not_steady() {
        assert!(detect(&series(|t| 1.0 + 10.0 * t), 0.0, 0.1).is_none());
    }

    #[test]
    fn too_short_is_not_steady() {
        assert!(detect(&series(|_| 1.0), 0.0, 0.5).is_none());
    }
}
