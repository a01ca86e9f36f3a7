//! MadDist as its authors wrote it (Steccanella, Evans, Şimşek & Jonsson 2025, "Learning
//! the Minimum Action Distance", arXiv 2506.09276; `MadDistEncoder.training_step` in
//! `Models/DistModels.py` and `DistExpReplay/ErDist.py` of
//! `lorenzosteccanella/MinimumActionDistance`, settings `Runs/configs/dist_mad.py`).
//!
//! Every step draws three sub-batches independently, each from the authors' replay draw
//! ([`TrajectoryDraws`]: a uniform trajectory, a uniform start, a uniform offset within a
//! window), and the loss is
//!
//! `L = w_f · mean_fit ((d̂ + ε)/(d + ε) − 1)²  +  w_p · mean_push relu(1 − d̂/M)²  +  w_c · Σ_bound relu(d̂ − d)²`
//!
//! * **fit** (256 pairs, offsets k ≤ 500, w_f = 0.1): the relative squared error of d̂
//!   against the trajectory distance d = k, two-sided — (d̂ − d)²/d², the 2022 paper's
//!   1/d² weighting written as a ratio;
//! * **push** (256 pairs of two independently drawn states, M = 500, w_p = 1): a squared
//!   hinge lifting every random pair toward M (slope −2(1 − d̂/M)/M); as in their code it
//!   is exactly 0 when every d̂ of its pairs is 0;
//! * **bound** (1024 pairs with k ≤ 6, w_c = 0.001): an absolute squared hinge d̂ ≤ d,
//!   **summed** over its pairs, not averaged (per pair a mean weight of 1.024).
//!
//! The batch the loop sees is the three sub-batches one after the other (fit, push,
//! bound; [`PairKind`] tells them apart), `batch_size` is their total (1536), and the run
//! takes `reduction: sum`: the means are this module's (over the configured sub-batch
//! sizes), so the loss and its gradient are the same at every thread count.
//!
//! Departures (also in `docs/deviations.md`):
//! * a trajectory's states are all its dataset rows; their replay stores transitions and
//!   pairs only their first states, so a trajectory's last state (a successor only) is
//!   never a pair member there and is one here;
//! * the push's "all zero" guard looks at the push pairs of one worker's share of the
//!   batch (with one thread, or the default two, where the first worker holds every push
//!   pair, that is theirs); it matters only for a collapsed φ;
//! * their `scaling_factor` (1 in every config) and the prioritized bound batch (off in
//!   every config) are left out.

use super::{Batch, ObjectiveRun, PairEntries, PairKind, Sums};
use crate::data::pairs::{Pair, PairIndex};
use crate::data::Dataset;
use crate::embedding::distance::Distance;
use crate::error::{MadError, Result};
use crate::limits::{check_size, MAX_BATCH_SIZE};
use crate::nn::{Matrix, Scalar};
use mad_envs::Rng;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// MadDist's settings; the defaults are the authors' (`Runs/configs/dist_mad.py`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
/// A field left out takes its value from [`Default`] (`{"kind": "maddist"}` alone is the
/// authors' objective).
#[serde(default, deny_unknown_fields)]
pub struct MadDistConfig {
    /// Trajectory pairs per step for the fit (theirs: `batch_size_o` 256).
    pub fit_batch: usize,
    /// The largest offset k of a fit pair (theirs: `max_dist_obj` 500).
    pub fit_window: usize,
    /// Weight of the fit's mean (theirs: `weight_objective_1` 0.1).
    pub fit_weight: f64,
    /// ε of the fit's ratio (d̂ + ε)/(d + ε) (theirs: 1e-8).
    pub ratio_eps: f64,
    /// Random pairs per step for the push (theirs: `batch_size_o` 256 again).
    pub push_batch: usize,
    /// The scale M the push lifts random pairs toward, relu(1 − d̂/M)² (theirs:
    /// `max_dist_accuracy` 500).
    pub push_scale: f64,
    /// Weight of the push's mean (theirs: `weight_objective_2` 1.0).
    pub push_weight: f64,
    /// Trajectory pairs per step for the upper bound (theirs: `batch_size_c` 1024).
    pub constraint_batch: usize,
    /// The largest offset k of a bound pair (theirs: `max_dist_con` 6).
    pub constraint_window: usize,
    /// Weight of the bound's *sum* over its pairs (theirs: `weight_constrains` 0.001).
    pub constraint_weight: f64,
}

impl Default for MadDistConfig {
    fn default() -> Self {
        MadDistConfig {
            fit_batch: 256,
            fit_window: 500,
            fit_weight: 0.1,
            ratio_eps: 1e-8,
            push_batch: 256,
            push_scale: 500.0,
            push_weight: 1.0,
            constraint_batch: 1024,
            constraint_window: 6,
            constraint_weight: 0.001,
        }
    }
}

impl MadDistConfig {
    /// The pairs one step draws: fit, push and bound together.
    pub fn pairs_per_step(&self) -> usize {
        self.fit_batch
            .saturating_add(self.push_batch)
            .saturating_add(self.constraint_batch)
    }

    /// Check the settings, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        for (name, n) in [
            ("objective.fit_batch", self.fit_batch),
            ("objective.push_batch", self.push_batch),
            ("objective.constraint_batch", self.constraint_batch),
        ] {
            check_size(name, n, MAX_BATCH_SIZE)?;
        }
        for (name, w) in [
            ("objective.fit_window", self.fit_window),
            ("objective.constraint_window", self.constraint_window),
        ] {
            if w == 0 {
                return Err(MadError::setting(
                    name,
                    "must be at least 1 (pairs with d = 0 carry no signal)",
                ));
            }
        }
        for (name, v) in [
            ("objective.fit_weight", self.fit_weight),
            ("objective.ratio_eps", self.ratio_eps),
            ("objective.push_weight", self.push_weight),
            ("objective.constraint_weight", self.constraint_weight),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(MadError::setting(name, format!("must be ≥ 0, got {v}")));
            }
        }
        if !(self.push_scale.is_finite() && self.push_scale > 0.0) {
            return Err(MadError::setting(
                "objective.push_scale",
                format!("must be > 0, got {}", self.push_scale),
            ));
        }
        Ok(())
    }
}

/// The authors' replay draws over a dataset's trajectories (`ErDist._sample_indices`,
/// `get_state_batch`): a trajectory uniformly (not by its length), then a state in it.
/// Shared by MadDist and TDMadDist.
#[derive(Debug, Clone)]
pub struct TrajectoryDraws {
    /// First row and number of states of every trajectory with at least two states.
    trajectories: Vec<(usize, usize)>,
}

impl TrajectoryDraws {
    /// The trajectories of `dataset` that hold a pair.
    pub fn new(dataset: &Dataset) -> Result<Self> {
        let trajectories: Vec<(usize, usize)> = (0..dataset.n_trajectories())
            .map(|k| dataset.rows(k))
            .filter(|rows| rows.len() >= 2)
            .map(|rows| (rows.start, rows.len()))
            .collect();
        if trajectories.is_empty() {
            return Err(MadError::input(
                "the dataset",
                "has no pairs to train on (every trajectory needs at least one transition)",
            ));
        }
        Ok(TrajectoryDraws { trajectories })
    }

    /// A pair `(s_i, s_{i+k})`: a uniform trajectory of L states, `i` uniform in
    /// `0..=L−2` (a state with a successor), `k` uniform in `1..=min(window, L−1−i)`.
    /// Late starts get short offsets and short trajectories weigh as much as long ones,
    /// as in the authors' replay.
    pub fn pair(&self, rng: &mut Rng, window: usize) -> Pair {
        let (first, len) = self.trajectories[rng.random_range(0..self.trajectories.len())];
        let i = rng.random_range(0..len - 1);
        let k = rng.random_range(1..=window.min(len - 1 - i));
        Pair {
            row_i: first + i,
            row_j: first + i + k,
            trajectory_distance: k,
        }
    }

    /// A state: a uniform trajectory, then a uniform one of its states.
    pub fn state(&self, rng: &mut Rng) -> usize {
        let (first, len) = self.trajectories[rng.random_range(0..self.trajectories.len())];
        first + rng.random_range(0..len)
    }
}

/// Push one pair onto `batch`.
pub(super) fn push_pair(batch: &mut Batch, from: usize, to: usize, target: f32, kind: PairKind) {
    batch.from.push(from);
    batch.to.push(to);
    batch.target.push(target);
    batch.weight.push(1.0);
    batch.kind.push(kind);
}

/// Draw `n` bound pairs (offsets ≤ `window`) onto `batch`: MadDist's and TDMadDist's
/// upper-bound sub-batch.
pub(super) fn push_constraint_pairs(
    batch: &mut Batch,
    draws: &TrajectoryDraws,
    rng: &mut Rng,
    n: usize,
    window: usize,
) {
    for _ in 0..n {
        let p = draws.pair(rng, window);
        let d = p.trajectory_distance as f32;
        push_pair(batch, p.row_i, p.row_j, d, PairKind::Constraint);
    }
}

/// The parts of MadDist's loss on one worker's pairs, each already weighted (and the fit
/// and push divided by their configured sub-batch sizes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MadDistLossValue<T> {
    /// fit + push + constraint.
    pub loss: T,
    /// (w_f/B_f) Σ_fit ((d̂ + ε)/(d + ε) − 1)².
    pub fit: T,
    /// (w_p/B_p) Σ_push relu(1 − d̂/M)² (0 when every push pair's d̂ is 0).
    pub push: T,
    /// w_c Σ_bound relu(d̂ − d)².
    pub constraint: T,
    /// Σ_bound relu(d̂ − d)², unweighted.
    pub excess: T,
    /// Fit and bound pairs with d̂ > d.
    pub violations: usize,
}

/// MadDist's loss (see the module docs) over the `n` pairs of `phi = [φ(from); φ(to)]`
/// (`2n` rows), pair `i` of kind `kind[i]` with trajectory distance `target[i]` (unused for
/// a push pair). `dist` receives d̂(from → to), `grad` ∂loss/∂phi.
///
/// # Panics
/// On inconsistent shapes.
pub fn maddist_loss<T: Scalar>(
    phi: &Matrix<T>,
    target: &[T],
    kind: &[PairKind],
    distance: Distance,
    config: &MadDistConfig,
    dist: &mut [T],
    grad: &mut Matrix<T>,
) -> MadDistLossValue<T> {
    let n = target.len();
    assert_eq!(phi.rows(), 2 * n, "maddist_loss: phi must hold 2·n rows");
    assert_eq!(kind.len(), n, "maddist_loss: one kind per pair");
    assert_eq!(dist.len(), n, "maddist_loss: one distance per pair");
    grad.reshape(phi.rows(), phi.cols());
    grad.as_mut_slice().fill(T::zero());
    let k = phi.cols();
    for (i, d) in dist.iter_mut().enumerate() {
        *d = distance.forward(phi.row(i), phi.row(n + i));
    }
    // Their push returns 0 (no gradient) when every d̂ of its batch is 0.
    let push_live = (0..n).any(|i| kind[i] == PairKind::Random && dist[i] != T::zero());
    let fit_w = config.fit_weight / config.fit_batch as f64;
    let push_w = config.push_weight / config.push_batch as f64;
    let (eps, m) = (config.ratio_eps, config.push_scale);
    let (top, bottom) = grad.as_mut_slice().split_at_mut(n * k);
    let (mut fit, mut push, mut excess, mut violations) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for i in 0..n {
        let d_hat = dist[i].f64();
        let d = target[i].f64();
        // ∂loss/∂d̂ of this pair.
        let slope = match kind[i] {
            PairKind::Trajectory => {
                violations += usize::from(d_hat > d);
                let r = (d_hat + eps) / (d + eps) - 1.0;
                fit += fit_w * r * r;
                2.0 * fit_w * r / (d + eps)
            }
            PairKind::Random if push_live => {
                let h = (1.0 - d_hat / m).max(0.0);
                push += push_w * h * h;
                -2.0 * push_w * h / m
            }
            PairKind::Random => 0.0,
            PairKind::Constraint => {
                let over = (d_hat - d).max(0.0);
                violations += usize::from(over > 0.0);
                excess += over * over;
                2.0 * config.constraint_weight * over
            }
        };
        if slope != 0.0 {
            distance.backward(
                phi.row(i),
                phi.row(n + i),
                dist[i],
                T::of(slope),
                &mut top[i * k..(i + 1) * k],
                &mut bottom[i * k..(i + 1) * k],
            );
        }
    }
    let constraint = config.constraint_weight * excess;
    MadDistLossValue {
        loss: T::of(fit + push + constraint),
        fit: T::of(fit),
        push: T::of(push),
        constraint: T::of(constraint),
        excess: T::of(excess),
        violations,
    }
}

/// MadDist's state: the trajectories it draws from. Nothing in it changes.
pub struct MadDistRun {
    draws: TrajectoryDraws,
    n_pairs: u64,
    config: MadDistConfig,
    distance: Distance,
}

impl MadDistRun {
    /// Index the trajectories of `dataset`.
    pub fn new(dataset: &Dataset, distance: Distance, config: MadDistConfig) -> Result<Self> {
        config.validate()?;
        Ok(MadDistRun {
            draws: TrajectoryDraws::new(dataset)?,
            n_pairs: PairIndex::new(dataset, Some(config.fit_window)).len(),
            config,
            distance,
        })
    }
}

impl ObjectiveRun for MadDistRun {
    fn sample(&mut self, rng: &mut Rng, batch_size: usize, batch: &mut Batch) {
        let c = self.config;
        assert_eq!(
            batch_size,
            c.pairs_per_step(),
            "MadDist draws its sub-batches (validated: batch_size is their total)"
        );
        batch.clear();
        // Fit: trajectory pairs within the fit window.
        for _ in 0..c.fit_batch {
            let p = self.draws.pair(rng, c.fit_window);
            let d = p.trajectory_distance as f32;
            push_pair(batch, p.row_i, p.row_j, d, PairKind::Trajectory);
        }
        // Push: two independently drawn states.
        for _ in 0..c.push_batch {
            let from = self.draws.state(rng);
            let to = self.draws.state(rng);
            push_pair(batch, from, to, f32::INFINITY, PairKind::Random);
        }
        // Bound: trajectory pairs a few steps apart.
        push_constraint_pairs(
            batch,
            &self.draws,
            rng,
            c.constraint_batch,
            c.constraint_window,
        );
    }

    fn loss(
        &self,
        phi: &Matrix<f32>,
        _bootstrap: Option<&Matrix<f32>>,
        pairs: PairEntries<'_>,
        dist: &mut [f32],
        grad: &mut Matrix<f32>,
    ) -> Sums {
        let v = maddist_loss(
            phi,
            pairs.target,
            pairs.kind,
            self.distance,
            &self.config,
            dist,
            grad,
        );
        Sums {
            objective: f64::from(v.fit + v.push),
            penalty: f64::from(v.constraint),
            violations: v.violations as f64,
            constraint: f64::from(v.excess),
        }
    }

    fn n_pairs(&self) -> u64 {
        self.n_pairs
    }
}
