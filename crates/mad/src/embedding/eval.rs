//! Ground-truth evaluation: how close the learned distance is to the true MAD.
//!
//! Where the MAD can be computed exactly (GridWorld, any `grid:PATH` map, KeyDoor), the
//! oracle [`mad_envs::oracle::GroundTruth`] gives d(s → s′) by breadth-first search. A
//! symmetric distance head (L1, L2), which its training bounds from above by every
//! trajectory in either direction, is compared with the symmetrized MAD
//! `min(d(s → s′), d(s′ → s))` (the same thing on grids; on KeyDoor, where the key cannot be
//! dropped, the reachable direction); pairs unreachable both ways are left out. A
//! quasimetric head (IQE, MRN) on a directed env is compared with the directed MAD
//! instead: every ordered pair `(s, s′)` with s′ reachable from s, d̂(s → s′) against
//! d(s → s′).
//!
//! Figures over all unordered pairs of distinct states (or, above [`MAX_SOURCES`] states,
//! over every pair whose first state is in a seeded sample of that many): Spearman's rank correlation,
//! Pearson's r, the mean and coefficient of variation (std/mean) of d̂/d, mean absolute error,
//! and d̂ against d by distance bin. The same figures for the Manhattan distance between
//! cell coordinates show what the embedding adds over the raw state.

use super::Embedding;
use crate::error::{MadError, Result};
use mad_envs::oracle::{GroundTruth, UNREACHABLE};
use mad_envs::{EnvId, Rng};
use rand::seq::SliceRandom;
use serde::Serialize;

/// Above this many states, pairs are evaluated from a seeded sample of source states.
pub const MAX_SOURCES: usize = 3000;

/// Distance-quality figures of one predictor against the true MAD.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DistanceQuality {
    /// Pairs compared.
    pub n_pairs: usize,
    /// Spearman rank correlation.
    pub spearman: f64,
    /// Pearson correlation.
    pub pearson: f64,
    /// Mean of d̂/d.
    pub ratio_mean: f64,
    /// std/mean of d̂/d (0 for a perfect scaled copy of the MAD).
    pub ratio_cv: f64,
    /// Mean |d̂ − d|.
    pub mean_abs_error: f64,
    /// d̂ against d by bins of d.
    pub bins: Vec<DistanceBin>,
}

/// One bin of true distances.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DistanceBin {
    /// Smallest true distance in the bin.
    pub min_true: u32,
    /// Largest true distance in the bin.
    pub max_true: u32,
    /// Pairs in the bin.
    pub n_pairs: usize,
    /// Mean true distance.
    pub mean_true: f64,
    /// Mean predicted distance.
    pub mean_pred: f64,
    /// Standard deviation of the predicted distance.
    pub std_pred: f64,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let (ma, mb) = (mean(a), mean(b));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

/// Ranks (1-based), ties sharing their average rank.
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && v[order[j + 1]] == v[order[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &order[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

/// Figures of `pred` against `truth` (both per pair, truth ≥ 1).
pub fn quality(pred: &[f64], truth: &[u32], n_bins: usize) -> DistanceQuality {
    assert_eq!(pred.len(), truth.len(), "one prediction per pair");
    let t: Vec<f64> = truth.iter().map(|&d| f64::from(d)).collect();
    let ratios: Vec<f64> = pred.iter().zip(&t).map(|(p, d)| p / d).collect();
    let ratio_mean = mean(&ratios);
    let ratio_std = (ratios.iter().map(|r| (r - ratio_mean).powi(2)).sum::<f64>()
        / ratios.len().max(1) as f64)
        .sqrt();
    let max_true = truth.iter().copied().max().unwrap_or(1);
    let width = (max_true as usize).div_ceil(n_bins.max(1)).max(1) as u32;
    let mut bins: Vec<(Vec<f64>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); n_bins.max(1)];
    for (&p, &d) in pred.iter().zip(truth) {
        let b = (((d - 1) / width) as usize).min(bins.len() - 1);
        bins[b].0.push(f64::from(d));
        bins[b].1.push(p);
    }
    let bins = bins
        .into_iter()
        .enumerate()
        .filter(|(_, (d, _))| !d.is_empty())
        .map(|(i, (d, p))| {
            let mp = mean(&p);
            DistanceBin {
                min_true: i as u32 * width + 1,
                max_true: (i as u32 + 1) * width,
                n_pairs: d.len(),
                mean_true: mean(&d),
                mean_pred: mp,
                std_pred: (p.iter().map(|x| (x - mp).powi(2)).sum::<f64>() / p.len() as f64).sqrt(),
            }
        })
        .collect();
    DistanceQuality {
        n_pairs: pred.len(),
        spearman: pearson(&ranks(pred), &ranks(&t)),
        pearson: pearson(pred, &t),
        ratio_mean,
        ratio_cv: ratio_std / ratio_mean,
        mean_abs_error: pred.iter().zip(&t).map(|(p, d)| (p - d).abs()).sum::<f64>()
            / t.len().max(1) as f64,
        bins,
    }
}

/// The evaluation of one embedding on one env.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// The env.
    pub env_id: String,
    /// States enumerated.
    pub n_states: usize,
    /// Whether source states were sampled (more than [`MAX_SOURCES`] states).
    pub sampled_sources: bool,
    /// Whether ordered pairs were compared with the directed MAD (a quasimetric head on a
    /// directed env) rather than unordered pairs with the symmetrized one.
    pub directed: bool,
    /// The learned distance.
    pub learned: DistanceQuality,
    /// Manhattan distance between cell coordinates in steps, the raw-state baseline.
    pub manhattan: DistanceQuality,
}

/// Evaluate `embedding` on `env` against the exact MAD; `rng` picks sampled sources.
pub fn evaluate(embedding: &mut Embedding, env: &EnvId, rng: &mut Rng) -> Result<EvalReport> {
    if embedding.spec.env_id != env.name() {
        return Err(MadError::mismatch(
            "the embedding and the env",
            format!(
                "the model was trained on {} data, not {env}; evaluate it on {} or train on {env}",
                embedding.spec.env_id, embedding.spec.env_id
            ),
        ));
    }
    let truth = GroundTruth::new(env)?;
    let n = truth.len();
    let flat: Vec<f32> = truth.observations.iter().flatten().copied().collect();
    let z = embedding.encode(&flat)?;
    let mut sources: Vec<usize> = (0..n).collect();
    let sampled = n > MAX_SOURCES;
    if sampled {
        sources.shuffle(rng);
        sources.truncate(MAX_SOURCES);
        sources.sort_unstable();
    }
    // On grids one search per source suffices; a directed env needs both directions.
    let reverse: Vec<Vec<u32>> = if truth.symmetric || !embedding.spec.distance.is_symmetric() {
        Vec::new()
    } else {
        (0..n).map(|s| truth.distances_from(s)).collect()
    };
    let (mut d_true, mut learned, mut manhattan) = (Vec::new(), Vec::new(), Vec::new());
    // Coordinates per step: 1 on the grids, 0.5 on the authors' lattice.
    let unit = if *env == EnvId::GridWorldV1 {
        mad_envs::grid_v1::STEP_SIZE
    } else {
        1.0
    };
    // A quasimetric head on a directed env: ordered pairs against the directed MAD.
    let directed = !truth.symmetric && !embedding.spec.distance.is_symmetric();
    for &a in &sources {
        let from_a = truth.distances_from(a);
        for b in 0..n {
            if b == a || (!sampled && !directed && b < a) {
                continue;
            }
            let d = if truth.symmetric || directed {
                from_a[b]
            } else {
                from_a[b].min(reverse[b][a])
            };
            if d == UNREACHABLE {
                continue;
            }
            d_true.push(d);
            learned.push(f64::from(embedding.distance(z.row(a), z.row(b))));
            let (oa, ob) = (&truth.observations[a], &truth.observations[b]);
            manhattan.push(mad_envs::grid::coordinate_l1(oa, ob) / unit);
        }
    }
    Ok(EvalReport {
        env_id: env.name(),
        n_states: n,
        sampled_sources: sampled,
        directed,
        learned: quality(&learned, &d_true, 10),
        manhattan: quality(&manhattan, &d_true, 10),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quality_of_a_perfect_and_a_scaled_predictor() {
        let truth: Vec<u32> = (1..=50).collect();
        let exact: Vec<f64> = truth.iter().map(|&d| f64::from(d)).collect();
        let q = quality(&exact, &truth, 5);
        assert!((q.spearman - 1.0).abs() < 1e-12 && (q.pearson - 1.0).abs() < 1e-12);
        assert!(q.ratio_cv.abs() < 1e-12 && q.mean_abs_error == 0.0);
        let scaled: Vec<f64> = exact.iter().map(|d| 1.7 * d).collect();
        let q = quality(&scaled, &truth, 5);
        assert!((q.ratio_mean - 1.7).abs() < 1e-12 && q.ratio_cv < 1e-12);
        assert_eq!(q.bins.len(), 5);
        let reversed: Vec<f64> = exact.iter().rev().copied().collect();
        assert!((quality(&reversed, &truth, 5).spearman + 1.0).abs() < 1e-12);
    }

    #[test]
    fn ranks_average_ties() {
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), vec![3.5, 1.0, 3.5, 2.0]);
    }
}
