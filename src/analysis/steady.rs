//! The stirrer's mean power over a run, its statistical uncertainty, and a steady verdict.
//!
//! Every run with a turning stirrer reports a power; whether the power has settled is a
//! separate verdict, so a result is never lost merely because it is noisy.
//!
//! - **Window.** From the last change of speed to the end of the run, less an initial
//!   transient cut by MSER-5 (White 1997): the series of interval powers between samples is
//!   batched by 5, and the cut d ≤ half the batches that minimises the squared standard error
//!   of the remaining batch means, Σ(Yᵢ − Ȳ)²/(n − d)², is taken.
//! - **Mean.** The stirrer's work over the window divided by its duration (the work is summed
//!   every step, so the mean is exact whatever the sampling); the torque is that power over ω.
//! - **Uncertainty.** The standard error of the mean by blocking (Flyvbjerg & Petersen 1989):
//!   the interval powers are averaged in pairs again and again, and the largest standard error
//!   over the levels that still hold at least [`MIN_BLOCKS`] blocks is taken, so correlations
//!   shorter than a block do not shrink it.
//! - **Steady.** The two halves of the window agree: their mean powers differ by less than
//!   twice their combined standard error. A trend (a bed still heating up, or a power decaying
//!   as films lock the beads) fails it.

/// Fewest blocks a blocking level may have to count in the standard error.
pub const MIN_BLOCKS: usize = 8;
/// Intervals per batch of the MSER transient cut.
pub const MSER_BATCH: usize = 5;

/// The mean power of a run and what goes with it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Power {
    /// The window the means are taken over, s.
    pub t0: f64,
    pub t1: f64,
    /// Stirrer revolutions in the window.
    pub revolutions: f64,
    /// Mean power the stirrer supplies, W, and its standard error.
    pub mean_power: f64,
    pub power_se: f64,
    /// Mean torque, N m, and its standard error.
    pub mean_torque: f64,
    pub torque_se: f64,
    /// Mean power of the second half of the window minus the first's, W, and the standard
    /// error of that difference.
    pub drift: f64,
    pub drift_se: f64,
    /// Whether the two halves agree within twice `drift_se`.
    pub steady: bool,
}

/// `samples`: (t, cumulative work of the stirrer, J), in time order; `since`: the time of the
/// last change of speed; `omega`: the speed after it, rad/s. None without at least two
/// intervals after `since` or without a speed.
pub fn analyse(samples: &[(f64, f64)], since: f64, omega: f64) -> Option<Power> {
    if omega == 0.0 || !omega.is_finite() {
        return None;
    }
    let after: Vec<(f64, f64)> = samples
        .iter()
        .copied()
        .filter(|s| s.0 >= since - 1e-12 * since.abs())
        .collect();
    if after.len() < 3 {
        return None;
    }
    // Interval powers (the last interval may be shorter: it is weighted by its duration in the
    // means, which are taken from the work itself).
    let rates: Vec<f64> = after
        .windows(2)
        .map(|w| (w[1].1 - w[0].1) / (w[1].0 - w[0].0))
        .collect();
    let cut = mser_cut(&rates);
    let window = &after[cut..];
    let (t0, t1) = (window[0].0, window[window.len() - 1].0);
    let mean = |w: &[(f64, f64)]| (w[w.len() - 1].1 - w[0].1) / (w[w.len() - 1].0 - w[0].0);
    let mean_power = mean(window);
    let power_se = blocking_se(&rates[cut..]);
    // The halves of the window, split at a sample.
    let mid = window.len() / 2;
    let (drift, drift_se) = if mid >= 1 && window.len() - mid >= 2 {
        let (a, b) = (&window[..=mid], &window[mid..]);
        let se = (blocking_se(&rates[cut..cut + mid]).powi(2)
            + blocking_se(&rates[cut + mid..]).powi(2))
        .sqrt();
        (mean(b) - mean(a), se)
    } else {
        (0.0, f64::INFINITY)
    };
    Some(Power {
        t0,
        t1,
        revolutions: (t1 - t0) * omega.abs() / (2.0 * std::f64::consts::PI),
        mean_power,
        power_se,
        mean_torque: mean_power / omega,
        torque_se: power_se / omega.abs(),
        drift,
        drift_se,
        // (1e-9 of the mean: the rounding of a noiseless power.)
        steady: drift.abs() <= 2.0 * drift_se + 1e-9 * mean_power.abs(),
    })
}

/// The MSER-5 truncation: the number of leading intervals to drop.
pub fn mser_cut(rates: &[f64]) -> usize {
    let batches: Vec<f64> = rates
        .chunks_exact(MSER_BATCH)
        .map(|c| c.iter().sum::<f64>() / MSER_BATCH as f64)
        .collect();
    let n = batches.len();
    if n < 4 {
        return 0;
    }
    let mut best = (f64::INFINITY, 0);
    for d in 0..=n / 2 {
        let rest = &batches[d..];
        let m = rest.iter().sum::<f64>() / rest.len() as f64;
        let ss: f64 = rest.iter().map(|y| (y - m) * (y - m)).sum();
        let score = ss / (rest.len() * rest.len()) as f64;
        if score < best.0 {
            best = (score, d);
        }
    }
    best.1 * MSER_BATCH
}

/// The standard error of the mean of `x` by blocking: the largest over the pair-averaging
/// levels that keep at least [`MIN_BLOCKS`] blocks (the plain one when fewer values).
pub fn blocking_se(x: &[f64]) -> f64 {
    let se = |v: &[f64]| {
        let n = v.len() as f64;
        if v.len() < 2 {
            return f64::INFINITY;
        }
        let m = v.iter().sum::<f64>() / n;
        (v.iter().map(|y| (y - m) * (y - m)).sum::<f64>() / (n * (n - 1.0))).sqrt()
    };
    let mut level: Vec<f64> = x.to_vec();
    let mut best = se(&level);
    while level.len() / 2 >= MIN_BLOCKS {
        level = level.chunks_exact(2).map(|p| 0.5 * (p[0] + p[1])).collect();
        best = best.max(se(&level));
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// Cumulative work of a power series p(t) sampled every `dt` for `n` samples.
    fn work(mut p: impl FnMut(f64, &mut SplitMix64) -> f64, dt: f64, n: usize) -> Vec<(f64, f64)> {
        let mut rng = SplitMix64::new(3);
        let mut w = 0.0;
        let mut out = vec![(0.0, 0.0)];
        for k in 1..=n {
            let t = k as f64 * dt;
            w += p(t, &mut rng) * dt;
            out.push((t, w));
        }
        out
    }

    #[test]
    fn a_transient_is_cut_and_a_noisy_steady_power_is_reported_with_its_error() {
        // 100 W relaxing from 300 W with τ = 5 ms, plus white noise of σ = 20 W per interval.
        let dt = 1e-4;
        let s = work(
            |t, r| 100.0 + 200.0 * (-t / 5e-3).exp() + 20.0 * r.normal(),
            dt,
            2000,
        );
        let p = analyse(&s, 0.0, 100.0).unwrap();
        // The cut leaves the transient's tail below the noise: within 3 τ, and not beyond half.
        assert!(p.t0 >= 0.01 && p.t0 <= 0.1, "window from {}", p.t0);
        // White noise: SE = σ/√N over N ≈ 1000–1900 intervals, 0.46–0.63 W.
        assert!(p.power_se > 0.3 && p.power_se < 0.9, "se {}", p.power_se);
        assert!(
            (p.mean_power - 100.0).abs() < 4.0 * p.power_se,
            "{}",
            p.mean_power
        );
        assert!(p.steady);
        assert!((p.mean_torque - p.mean_power / 100.0).abs() < 1e-12);
    }

    #[test]
    fn correlated_noise_widens_the_error_and_a_trend_is_not_steady() {
        // AR(1) noise with correlation 0.95 per interval: the blocked SE must exceed the naive
        // one by about √((1 + 0.95)/(1 − 0.95)) ≈ 6.
        let dt = 1e-4;
        let mut e = 0.0;
        let s = work(
            |_, r| {
                e = 0.95 * e + 10.0 * r.normal();
                100.0 + e
            },
            dt,
            4096,
        );
        let rates: Vec<f64> = s.windows(2).map(|w| (w[1].1 - w[0].1) / dt).collect();
        let naive = {
            let n = rates.len() as f64;
            let m = rates.iter().sum::<f64>() / n;
            (rates.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n * (n - 1.0))).sqrt()
        };
        let blocked = blocking_se(&rates);
        assert!(blocked > 3.5 * naive, "blocked {blocked}, naive {naive}");
        // A power rising by 20% over the run is a trend, whatever its noise.
        let s = work(|t, r| 100.0 + 100.0 * t + 2.0 * r.normal(), dt, 2000);
        let p = analyse(&s, 0.0, 100.0).unwrap();
        assert!(!p.steady, "drift {} ± {}", p.drift, p.drift_se);
        assert!(p.drift > 0.0);
    }

    #[test]
    fn the_mean_is_the_work_over_the_window_after_the_last_change() {
        // 50 W until 0.1 s, then 80 W: only the second part counts.
        let s = work(|t, _| if t <= 0.1 { 50.0 } else { 80.0 }, 1e-3, 300);
        let p = analyse(&s, 0.1, 10.0).unwrap();
        assert!(p.t0 >= 0.1);
        assert!((p.mean_power - 80.0).abs() < 1e-9, "{}", p.mean_power);
        assert!(p.drift.abs() < 1e-9, "{}", p.drift);
        assert!(p.steady);
        assert!(analyse(&s, 0.1, 0.0).is_none());
    }
}
