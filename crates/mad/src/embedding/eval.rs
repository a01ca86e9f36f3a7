//! Ground-truth evaluation: how close the learned distance is to the true MAD.
//!
//! Where the MAD can be computed exactly (GridWorld, any `grid:PATH` map, KeyDoor), the
//! oracle [`mad_envs::oracle::GroundTruth`] gives d(s → s′) by breadth-first search, and
//! every state of the env is compared ([`Reference::exact`]). On MountainCar-v0 it gives a
//! discretised MAD over cells of the state space ([`mad_envs::oracle::cells`]), and the
//! states compared are a dataset's: the distinct cells its observations fall into, each
//! encoded through the first observation that falls there, at most [`MAX_DATA_STATES`] of
//! them, a seeded sample above that ([`Reference::from_dataset`]).
//!
//! A symmetric distance head (L1, L2), which its training bounds from above by every
//! trajectory in either direction, is compared with the symmetrized MAD
//! `min(d(s → s′), d(s′ → s))` (the same thing on grids; on KeyDoor, where the key cannot be
//! dropped, the reachable direction); pairs unreachable both ways are left out. A
//! quasimetric head (IQE, MRN) on a directed env is compared with the directed MAD
//! instead: every ordered pair `(s, s′)` with s′ reachable from s, d̂(s → s′) against
//! d(s → s′). Pairs at distance 0 (two cells within the discretised MAD's goal tolerance)
//! are left out too.
//!
//! Figures over all unordered pairs of distinct states (or, above [`MAX_SOURCES`] states,
//! over every pair whose first state is in a seeded sample of that many): Spearman's rank correlation,
//! Pearson's r, the mean and coefficient of variation (std/mean) of d̂/d, mean absolute error,
//! and d̂ against d by distance bin. The same figures for the Manhattan distance between
//! cell coordinates (grid cells in steps, or the discretisation's cells) show what the
//! embedding adds over the raw state.

use super::Embedding;
use crate::data::Dataset;
use crate::error::{MadError, Result};
use mad_envs::oracle::cells::Discretization;
use mad_envs::oracle::{GroundTruth, UNREACHABLE};
use mad_envs::{EnvId, Rng};
use rand::seq::SliceRandom;
use serde::Serialize;

/// Above this many states, pairs are evaluated from a seeded sample of source states.
pub const MAX_SOURCES: usize = 3000;

/// At most this many dataset states are compared on a discretised env (all ordered pairs
/// of them: 4 million); above it, a seeded sample of the dataset's distinct cells.
pub const MAX_DATA_STATES: usize = 2000;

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

/// The states an evaluation compares and the ground truth between them.
#[derive(Debug, Clone)]
pub struct Reference {
    env: EnvId,
    truth: GroundTruth,
    /// The ground-truth state (cell) of each compared state.
    states: Vec<usize>,
    /// What φ encodes for each: the state's own observation, or the first dataset
    /// observation in its cell.
    observations: Vec<f32>,
    /// Distinct cells the dataset visits, when the states came from one.
    data_cells: Option<usize>,
}

impl Reference {
    /// Every state of a finite env, against its exact MAD.
    pub fn exact(env: &EnvId) -> Result<Self> {
        let truth = GroundTruth::new(env)?;
        Ok(Reference {
            env: env.clone(),
            states: (0..truth.len()).collect(),
            observations: truth.observations.iter().flatten().copied().collect(),
            truth,
            data_cells: None,
        })
    }

    /// The states of `data` on a discretised env (MountainCar-v0), against the
    /// discretised MAD: one per distinct cell, at most [`MAX_DATA_STATES`] (a sample drawn
    /// with `rng` above that).
    pub fn from_dataset(
        env: &EnvId,
        discretization: Discretization,
        data: &Dataset,
        rng: &mut Rng,
    ) -> Result<Self> {
        if data.meta.env_id != env.name() {
            return Err(MadError::mismatch(
                "the dataset and the env",
                format!(
                    "the dataset holds {} trajectories, not {env}",
                    data.meta.env_id
                ),
            ));
        }
        let truth = GroundTruth::discretized(env, discretization)?;
        let mut seen = vec![false; truth.len()];
        let mut states = Vec::new();
        let mut rows = Vec::new();
        for row in 0..data.n_rows() {
            let obs = data.observation(row);
            let cell = truth.state_of(obs).ok_or_else(|| {
                MadError::input(
                    "the dataset",
                    format!("observation {row} ({obs:?}) falls into no cell of {env}"),
                )
            })?;
            if !seen[cell] {
                seen[cell] = true;
                states.push(cell);
                rows.push(row);
            }
        }
        let data_cells = states.len();
        if data_cells > MAX_DATA_STATES {
            let mut order: Vec<usize> = (0..data_cells).collect();
            order.shuffle(rng);
            order.truncate(MAX_DATA_STATES);
            order.sort_unstable();
            states = order.iter().map(|&k| states[k]).collect();
            rows = order.iter().map(|&k| rows[k]).collect();
        }
        Ok(Reference {
            env: env.clone(),
            observations: rows
                .iter()
                .flat_map(|&r| data.observation(r).iter().copied())
                .collect(),
            states,
            truth,
            data_cells: Some(data_cells),
        })
    }

    /// The exact reference where `env` is finite; on a discretised env the states of
    /// `data` (which it then needs) over `discretization` cells.
    pub fn for_env(
        env: &EnvId,
        data: Option<&Dataset>,
        discretization: Discretization,
        rng: &mut Rng,
    ) -> Result<Self> {
        if !GroundTruth::discretizes(env) {
            return Self::exact(env);
        }
        match data {
            Some(data) => Self::from_dataset(env, discretization, data, rng),
            None => Err(MadError::input(
                format!("the ground truth of {env}"),
                "its state space is continuous: the discretised MAD is measured between a dataset's states, and none was given",
            )),
        }
    }

    /// Number of compared states.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether no states are compared.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The ground truth.
    pub fn truth(&self) -> &GroundTruth {
        &self.truth
    }

    /// d(compared state `a` → every compared state).
    fn distances_from(&self, a: usize) -> Vec<u32> {
        let all = self.truth.distances_from(self.states[a]);
        self.states.iter().map(|&s| all[s]).collect()
    }
}

/// The evaluation of one embedding on one env.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// The env.
    pub env_id: String,
    /// States compared (every state of a finite env, or the dataset's cells).
    pub n_states: usize,
    /// Whether source states were sampled (more than [`MAX_SOURCES`] states).
    pub sampled_sources: bool,
    /// The cells of a discretised ground truth; absent for an exact one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub discretization: Option<Discretization>,
    /// Distinct cells the dataset visits (of which `n_states` were compared); absent for an
    /// exact ground truth.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub data_cells: Option<usize>,
    /// Whether ordered pairs were compared with the directed MAD (a quasimetric head on a
    /// directed env) rather than unordered pairs with the symmetrized one.
    pub directed: bool,
    /// The learned distance.
    pub learned: DistanceQuality,
    /// Manhattan distance between cell coordinates (in steps on grids, in cells on a
    /// discretised env), the raw-state baseline.
    pub manhattan: DistanceQuality,
}

/// Evaluate `embedding` on a finite `env` against the exact MAD over all its states;
/// `rng` picks sampled sources.
pub fn evaluate(embedding: &mut Embedding, env: &EnvId, rng: &mut Rng) -> Result<EvalReport> {
    check_env(embedding, env)?;
    evaluate_against(embedding, &Reference::exact(env)?, rng)
}

fn check_env(embedding: &Embedding, env: &EnvId) -> Result<()> {
    if embedding.spec.env_id != env.name() {
        return Err(MadError::mismatch(
            "the embedding and the env",
            format!(
                "the model was trained on {} data, not {env}; evaluate it on {} or train on {env}",
                embedding.spec.env_id, embedding.spec.env_id
            ),
        ));
    }
    Ok(())
}

/// Evaluate `embedding` over the states of `reference`; `rng` picks sampled sources.
pub fn evaluate_against(
    embedding: &mut Embedding,
    reference: &Reference,
    rng: &mut Rng,
) -> Result<EvalReport> {
    let env = &reference.env;
    check_env(embedding, env)?;
    let truth = &reference.truth;
    let n = reference.len();
    let z = embedding.encode(&reference.observations)?;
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
        (0..n).map(|s| reference.distances_from(s)).collect()
    };
    let (mut d_true, mut learned, mut manhattan) = (Vec::new(), Vec::new(), Vec::new());
    // A quasimetric head on a directed env: ordered pairs against the directed MAD.
    let directed = !truth.symmetric && !embedding.spec.distance.is_symmetric();
    for &a in &sources {
        let searched;
        let from_a = if reverse.is_empty() {
            searched = reference.distances_from(a);
            &searched
        } else {
            &reverse[a]
        };
        for b in 0..n {
            if b == a || (!sampled && !directed && b < a) {
                continue;
            }
            let d = if truth.symmetric || directed {
                from_a[b]
            } else {
                from_a[b].min(reverse[b][a])
            };
            if d == UNREACHABLE || d == 0 {
                continue;
            }
            d_true.push(d);
            learned.push(f64::from(embedding.distance(z.row(a), z.row(b))));
            manhattan.push(truth.manhattan(reference.states[a], reference.states[b]));
        }
    }
    Ok(EvalReport {
        env_id: env.name(),
        n_states: n,
        sampled_sources: sampled,
        discretization: truth.discretization(),
        data_cells: reference.data_cells,
        directed,
        learned: quality(&learned, &d_true, 10),
        manhattan: quality(&manhattan, &d_true, 10),
    })
}

/// Pairs [`steps_across`] draws of each kind.
const SCALE_PAIRS: usize = 2000;

/// How many steps of the data, as φ measures them, separate two of its states: the median
/// d̂ between random pairs of dataset states over the median d̂ of one recorded step (each
/// on [`SCALE_PAIRS`] pairs drawn by `rng`). A ratio, so it does not depend on d̂'s units:
/// about the MAD's median over the data where φ is calibrated in steps, and whatever φ's
/// scale, the typical distance in steps. It is what the planner's horizon is chosen from
/// when none is given (`planner::auto_horizon`): an env with a fine time step (a ball
/// moving 0.03 units a step) has many steps across its data, a grid few. `None` for data
/// with no recorded step whose d̂ is positive.
pub fn steps_across(
    embedding: &mut Embedding,
    data: &Dataset,
    rng: &mut Rng,
) -> Result<Option<f64>> {
    use rand::Rng as _;
    let n = data.n_rows();
    // Rows with a successor in their trajectory: every row but each trajectory's last.
    let last: std::collections::HashSet<usize> = data.ends().iter().map(|&e| e - 1).collect();
    if n < 2 || last.len() == n {
        return Ok(None);
    }
    let mut pair_obs = Vec::with_capacity(4 * SCALE_PAIRS * data.obs_dim());
    for _ in 0..SCALE_PAIRS {
        let (i, j) = (rng.random_range(0..n), rng.random_range(0..n));
        pair_obs.extend_from_slice(data.observation(i));
        pair_obs.extend_from_slice(data.observation(j));
    }
    let mut drawn = 0;
    while drawn < SCALE_PAIRS {
        let k = rng.random_range(0..n);
        if last.contains(&k) {
            continue;
        }
        pair_obs.extend_from_slice(data.observation(k));
        pair_obs.extend_from_slice(data.observation(k + 1));
        drawn += 1;
    }
    let z = embedding.encode(&pair_obs)?;
    let d = |p: usize| f64::from(embedding.distance(z.row(2 * p), z.row(2 * p + 1)));
    let random: Vec<f64> = (0..SCALE_PAIRS).map(d).collect();
    let steps: Vec<f64> = (SCALE_PAIRS..2 * SCALE_PAIRS).map(d).collect();
    let (across, step) = (
        crate::order_stats::median(&random),
        crate::order_stats::median(&steps),
    );
    Ok((step > 0.0 && across.is_finite()).then(|| across / step))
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
