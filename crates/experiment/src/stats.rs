//! The statistics of a report over seeds: the paper's smoothed mean ± std curves, and
//! beyond them the interquartile mean with 95% percentile-bootstrap confidence intervals
//! (Agarwal et al. 2021, "Deep RL at the Edge of the Statistical Precipice", the
//! `rliable` library; stratified across tasks where a statistic spans several, as
//! rliable's aggregate scores do, and over seeds alone otherwise), and the exact paired
//! sign-flip permutation test for few seeds.

use mad::seed::{stream, Stream};
use rand::Rng as _;

/// The mean of the last `window` values at each position (fewer at the start), the
/// paper's "average window of length 100".
pub fn moving_average(values: &[f64], window: usize) -> Vec<f64> {
    let window = window.max(1);
    let mut out = Vec::with_capacity(values.len());
    let mut sum = 0.0;
    for i in 0..values.len() {
        sum += values[i];
        if i >= window {
            sum -= values[i - window];
        }
        out.push(sum / (i + 1).min(window) as f64);
    }
    out
}

/// A curve over seeds: at each x, the mean and (population) standard deviation over runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// The x values (env steps).
    pub x: Vec<f64>,
    /// Mean over runs.
    pub mean: Vec<f64>,
    /// Standard deviation over runs.
    pub std: Vec<f64>,
    /// Runs.
    pub runs: usize,
}

/// Average runs given as `(env_steps, value)` points (sorted by env steps, one per
/// episode end) on `n + 1` common x values, from the latest first point to the earliest
/// last point; each run's value at an x is that of its last episode ended by then.
pub fn band(runs: &[Vec<(f64, f64)>], n: usize) -> Option<Band> {
    let runs: Vec<&Vec<(f64, f64)>> = runs.iter().filter(|r| !r.is_empty()).collect();
    if runs.is_empty() {
        return None;
    }
    let start = runs.iter().map(|r| r[0].0).fold(f64::MIN, f64::max);
    let end = runs
        .iter()
        .map(|r| r[r.len() - 1].0)
        .fold(f64::MAX, f64::min)
        .max(start);
    let n = n.max(1);
    let mut b = Band {
        x: Vec::new(),
        mean: Vec::new(),
        std: Vec::new(),
        runs: runs.len(),
    };
    for k in 0..=n {
        let x = start + (end - start) * k as f64 / n as f64;
        let vals: Vec<f64> = runs
            .iter()
            .map(|r| {
                let i = r.partition_point(|p| p.0 <= x).max(1) - 1;
                r[i].1
            })
            .collect();
        let m = vals.iter().sum::<f64>() / vals.len() as f64;
        let s = (vals.iter().map(|v| (v - m).powi(2)).sum::<f64>() / vals.len() as f64).sqrt();
        b.x.push(x);
        b.mean.push(m);
        b.std.push(s);
    }
    Some(b)
}

/// The mean with `proportion` of the values cut from each end (`scipy.stats.trim_mean`:
/// ⌊proportion·n⌋ from each side, so fewer than 4 values are not trimmed).
pub fn trim_mean(values: &[f64], proportion: f64) -> f64 {
    assert!(!values.is_empty(), "trim_mean of no values");
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let cut = (proportion * v.len() as f64).floor() as usize;
    let kept = &v[cut..v.len() - cut];
    kept.iter().sum::<f64>() / kept.len() as f64
}

/// The interquartile mean: the mean of the middle 50% (rliable's `aggregate_iqm`).
pub fn iqm(values: &[f64]) -> f64 {
    trim_mean(values, 0.25)
}

/// Resamples of [`stratified_bootstrap_ci`] (rliable's default is 50 000; 10 000 keep the
/// Monte Carlo error of a percentile interval's ends well below its width for our
/// sample sizes).
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;
// The floor (fewer resamples move the interval's ends between reports).
const _: () = assert!(BOOTSTRAP_RESAMPLES >= 10_000);

/// A point estimate with its 95% confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The statistic on the data.
    pub value: f64,
    /// 2.5th percentile of the bootstrap distribution.
    pub lo: f64,
    /// 97.5th percentile.
    pub hi: f64,
}

/// The percentile 95% CI of `statistic` by the stratified bootstrap (rliable's
/// `StratifiedBootstrap`): each resample draws, within every stratum (task) separately,
/// as many runs as it has with replacement, and applies `statistic` to the strata's
/// concatenation. With one stratum this is the ordinary bootstrap over seeds. The
/// resamples come from `seed`'s evaluation stream, so reports are reproducible.
pub fn stratified_bootstrap_ci(
    strata: &[Vec<f64>],
    statistic: impl Fn(&[f64]) -> f64,
    seed: u64,
) -> Estimate {
    let all: Vec<f64> = strata.iter().flatten().copied().collect();
    assert!(!all.is_empty(), "a bootstrap over no values");
    let value = statistic(&all);
    let mut rng = stream(seed, Stream::Eval);
    let mut stats = Vec::with_capacity(BOOTSTRAP_RESAMPLES);
    let mut sample = Vec::with_capacity(all.len());
    for _ in 0..BOOTSTRAP_RESAMPLES {
        sample.clear();
        for s in strata.iter().filter(|s| !s.is_empty()) {
            for _ in 0..s.len() {
                sample.push(s[rng.random_range(0..s.len())]);
            }
        }
        stats.push(statistic(&sample));
    }
    stats.sort_by(f64::total_cmp);
    let at = |q: f64| {
        // Linear interpolation between order statistics (numpy's default percentile).
        let pos = q * (stats.len() - 1) as f64;
        let (i, f) = (pos.floor() as usize, pos - pos.floor());
        stats[i] + f * (stats[(i + 1).min(stats.len() - 1)] - stats[i])
    };
    Estimate {
        value,
        lo: at(0.025),
        hi: at(0.975),
    }
}

/// IQM over seeds with its 95% bootstrap CI.
pub fn iqm_ci(values: &[f64], seed: u64) -> Estimate {
    stratified_bootstrap_ci(&[values.to_vec()], iqm, seed)
}

/// The mean of paired differences `d[i] = a[i] − b[i]` (seed by seed: the same seed gives
/// both methods the same data and goals; the caller pairs them by seed) with its 95%
/// bootstrap CI over seeds.
pub fn paired_difference_ci(differences: &[f64], seed: u64) -> Estimate {
    stratified_bootstrap_ci(
        &[differences.to_vec()],
        |v| v.iter().sum::<f64>() / v.len() as f64,
        seed,
    )
}

/// The most paired values [`sign_flip_p`] enumerates (2^20 sign patterns).
pub const MAX_SIGN_FLIP_PAIRS: usize = 20;

/// The two-sided p-value of the paired sign-flip permutation test of "no difference":
/// under that hypothesis each paired difference is as likely to have either sign, so
/// the p-value is the fraction of the 2^n sign patterns whose mean difference is at
/// least as far from 0 as the observed one, enumerated exactly (Fisher's randomization
/// test; with n pairs the smallest possible p is 2 / 2^n). `differences` is not empty
/// and holds at most [`MAX_SIGN_FLIP_PAIRS`] values.
pub fn sign_flip_p(differences: &[f64]) -> f64 {
    let n = differences.len();
    assert!(
        (1..=MAX_SIGN_FLIP_PAIRS).contains(&n),
        "sign-flip test over {n} pairs"
    );
    let observed: f64 = differences.iter().sum::<f64>().abs();
    // Sums that differ only by rounding count as ties (a pattern equal to the observed
    // one must count, whatever order its terms are added in).
    let tolerance = 1e-12 * differences.iter().map(|d| d.abs()).sum::<f64>();
    let patterns = 1u64 << n;
    let at_least = (0..patterns)
        .filter(|&signs| {
            let sum: f64 = differences
                .iter()
                .enumerate()
                .map(|(i, d)| if signs >> i & 1 == 1 { -d } else { *d })
                .sum();
            sum.abs() >= observed - tolerance
        })
        .count();
    at_least as f64 / patterns as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_and_trimmed_means_match_their_definitions() {
        assert_eq!(
            moving_average(&[1.0, 3.0, 5.0, 7.0], 2),
            [1.0, 2.0, 4.0, 6.0]
        );
        // scipy.stats.trim_mean([1, 2, 3, 4, 100, 5, 6, 7], 0.25) == 4.5
        assert_eq!(iqm(&[1.0, 2.0, 3.0, 4.0, 100.0, 5.0, 6.0, 7.0]), 4.5);
        assert_eq!(iqm(&[1.0, 10.0]), 5.5, "too few values to trim");
    }

    #[test]
    fn the_bootstrap_interval_brackets_the_estimate_and_shrinks_with_more_seeds() {
        let few: Vec<f64> = (0..5).map(|i| i as f64).collect();
        let many: Vec<f64> = (0..80).map(|i| (i % 5) as f64).collect();
        let a = iqm_ci(&few, 0);
        let b = iqm_ci(&many, 0);
        assert!(a.lo <= a.value && a.value <= a.hi);
        assert!(b.hi - b.lo < a.hi - a.lo);
        assert_eq!(iqm_ci(&few, 0), a, "deterministic per seed");
        let d = paired_difference_ci(&[4.0, 4.5, 6.5, 5.0], 0);
        assert!(d.lo > 0.0, "{d:?}");
        let z = paired_difference_ci(&[0.0; 6], 0);
        assert_eq!((z.lo, z.value, z.hi), (0.0, 0.0, 0.0));
    }

    #[test]
    fn the_sign_flip_test_enumerates_every_sign_pattern() {
        // All differences positive: only the observed pattern and its mirror are as
        // extreme, 2 of 2^n.
        assert_eq!(sign_flip_p(&[1.0, 2.0, 3.0]), 2.0 / 8.0);
        assert_eq!(sign_flip_p(&[0.5; 10]), 2.0 / 1024.0);
        // [1, −1] sums to 0: every pattern is at least as far from 0.
        assert_eq!(sign_flip_p(&[1.0, -1.0]), 1.0);
        // [3, −1, 2]: sums over sign patterns ±3 ±1 ±2 are 6, 4, 2, 0, 0, −2, −4, −6;
        // |sum| ≥ |4| for 6, 4, −4, −6: 4 of 8.
        assert_eq!(sign_flip_p(&[3.0, -1.0, 2.0]), 0.5);
    }

    #[test]
    fn bands_average_runs_on_common_steps() {
        let a = vec![(10.0, 1.0), (20.0, 3.0)];
        let b = vec![(10.0, 3.0), (30.0, 5.0)];
        let band = band(&[a, b], 2).unwrap();
        assert_eq!(band.x, [10.0, 15.0, 20.0]);
        assert_eq!(band.mean, [2.0, 2.0, 3.0]);
        assert_eq!(band.std, [1.0, 1.0, 0.0]);
    }
}
