//! A scale-invariant trajectory-pair objective with a push on random pairs, in the spirit
//! of Steccanella, Evans, Şimşek & Jonsson 2025, "Learning the Minimum Action Distance"
//! (arXiv 2506.09276, MadDist): trajectory pairs bound the MAD from above, random pairs
//! ("negatives") are pushed apart, and the distance learned is the largest one within the
//! bounds — for a quasimetric head, the shortest path (the triangle inequality chains the
//! bounds of short pairs, as in QRL).
//!
//! It was designed before that paper's code could be read, so it is ours, not their
//! equation; their MadDist, as their code computes it, is [`super::maddist`] (a linear-scale
//! relative fit, a hinge push toward 500 and a summed one-sided bound on pairs ≤ 6 apart,
//! each on its own sub-batch). On the log scale
//! `r = ln(1 + d̂) − ln(1 + d)` of a trajectory pair `(s_i, s_j)`, `d = j − i`:
//!
//! `L = w_upper Σ_traj relu(r)² + w_fit Σ_traj r² + w_push Σ_random softplus(ln(1 + offset) − ln(1 + d̂))`
//!
//! * the upper bound `relu(r)²` is strong and one-sided: d̂ ≤ d is all a trajectory proves;
//! * the fit `r²` is weak: it lifts d̂ toward the bounds early on, and without it a state
//!   whose pairs are all long would only be pushed;
//! * the push on random pairs `(s, g)` (g any dataset state) has slope ≈ 1/(1 + d̂) while
//!   d̂ ≪ offset, so it is scale-invariant too, and fades beyond the offset.
//!
//! Every term depends on ratios, so errors of a step at distance 2 and of ten steps at 20
//! cost the same, unlike the paper's (d̂ − d)²/d² (which is also relative, but has no
//! push and so stays below random-walk bounds in the middle).
//!
//! The weights are fixed (no dual ascent), so their ratio sets the overshoot: on one pair
//! the push and the bound balance at `r = w_push / (2 w_upper)`, but the push acts on every
//! random pair while only the trajectory pairs whose d equals the MAD bind, so the
//! overshoot is that times how many more pushed pairs there are than binding ones. On the
//! 17-cell snake corridor of the tests (12-step random walks, 6000 steps) w_upper = 10,
//! w_push = 1 gave d̂/d = 2.0; w_upper = 100, w_push = 0.2 (the defaults) gave 1.02, and
//! w_upper = 100, w_push = 1 gave 1.2.
//!
//! Departures and choices (also in `docs/deviations.md`):
//! * the loss above is ours, not the authors' (see the second paragraph and
//!   [`super::maddist`]);
//! * `ln(1 + ·)` rather than `ln(·)`, so that d̂ = 0 (the start of training, or identical
//!   codes) has a finite loss and gradient;
//! * trajectory pairs are drawn scale-invariantly, not by the paper's prioritized replay:
//!   a uniform state s_i with a successor, then d = j − i log-uniform in [1, the
//!   trajectory's end] (P(d) ∝ ln((d + 1)/d) ≈ 1/d: as much mass per octave of d). Short
//!   pairs carry the binding bounds (for a metric head the one-step bounds imply every
//!   longer one by the triangle inequality), and a 200-step random walk has ~100× more
//!   long pairs than one-step ones, so uniform pairs starve the bounds: on
//!   `maps/maze.txt` (5000 steps, Fourier features) uniform pairs gave Spearman 0.48;
//! * a random pair is a uniform state with a successor and a uniform dataset state (not
//!   QRL's pairing within the batch), `random_fraction` of the batch, interleaved with
//!   the trajectory pairs.

use super::td::is_random_slot;
use super::{sigmoid, softplus, Batch, ObjectiveRun, PairEntries, Sums};
use crate::data::Dataset;
use crate::embedding::distance::Distance;
use crate::error::{MadError, Result};
use crate::nn::{Matrix, Scalar};
use mad_envs::Rng;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// The contrastive objective's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
/// A field left out takes its value from [`Default`] (`{"kind": "contrastive"}` alone is the
/// default objective).
#[serde(default, deny_unknown_fields)]
pub struct ContrastiveConfig {
    /// Weight of the upper bound relu(ln(1 + d̂) − ln(1 + d))² on trajectory pairs (> 0;
    /// ours: 100).
    pub upper_weight: f64,
    /// Weight of the fit (ln(1 + d̂) − ln(1 + d))² on trajectory pairs (ours: 0.1).
    pub fit_weight: f64,
    /// Weight of the push on random pairs (ours: 0.2; 0: none).
    pub push_weight: f64,
    /// Beyond this distance the push fades (ours: 100; it should exceed most distances).
    pub push_offset: f64,
    /// Fraction of each batch that is random pairs (ours: 0.5).
    pub random_fraction: f64,
}

impl Default for ContrastiveConfig {
    fn default() -> Self {
        ContrastiveConfig {
            upper_weight: 100.0,
            fit_weight: 0.1,
            push_weight: 0.2,
            push_offset: 100.0,
            random_fraction: 0.5,
        }
    }
}

impl ContrastiveConfig {
    /// Check the settings, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        if !(self.upper_weight.is_finite() && self.upper_weight > 0.0) {
            return Err(MadError::setting(
                "objective.upper_weight",
                format!("must be > 0, got {}", self.upper_weight),
            ));
        }
        for (name, v) in [
            ("objective.fit_weight", self.fit_weight),
            ("objective.push_weight", self.push_weight),
            ("objective.push_offset", self.push_offset),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(MadError::setting(name, format!("must be ≥ 0, got {v}")));
            }
        }
        if !(self.random_fraction.is_finite() && (0.0..=1.0).contains(&self.random_fraction)) {
            return Err(MadError::setting(
                "objective.random_fraction",
                format!("must be in [0, 1], got {}", self.random_fraction),
            ));
        }
        Ok(())
    }
}

/// The parts of the contrastive loss on one batch, summed over its pairs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContrastiveLossValue<T> {
    /// upper + fit + push.
    pub loss: T,
    /// w_upper Σ relu(r)² over trajectory pairs.
    pub upper: T,
    /// w_fit Σ r² over trajectory pairs.
    pub fit: T,
    /// w_push Σ softplus(ln(1 + offset) − ln(1 + d̂)) over random pairs.
    pub push: T,
    /// Trajectory pairs with d̂ > d.
    pub violations: usize,
}

/// The contrastive loss (see the module docs), summed over the `n` pairs of
/// `phi = [φ(s); φ(g)]` (`2n` rows); `target[i]` is pair i's trajectory distance, or +∞
/// for a random pair. `dist` receives d̂(s, g), `grad` ∂loss/∂phi.
///
/// # Panics
/// On inconsistent shapes.
pub fn contrastive_loss<T: Scalar>(
    phi: &Matrix<T>,
    target: &[T],
    distance: Distance,
    config: &ContrastiveConfig,
    dist: &mut [T],
    grad: &mut Matrix<T>,
) -> ContrastiveLossValue<T> {
    let n = target.len();
    assert_eq!(
        phi.rows(),
        2 * n,
        "contrastive_loss: phi must hold 2·n rows"
    );
    assert_eq!(dist.len(), n, "contrastive_loss: one distance per pair");
    grad.reshape(phi.rows(), phi.cols());
    grad.as_mut_slice().fill(T::zero());
    let k = phi.cols();
    let (top, bottom) = grad.as_mut_slice().split_at_mut(n * k);
    let log_offset = config.push_offset.ln_1p();
    let (mut upper, mut fit, mut push, mut violations) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for i in 0..n {
        let (s, g) = (phi.row(i), phi.row(n + i));
        let dh = distance.forward(s, g);
        dist[i] = dh;
        let d = dh.f64();
        let trajectory = target[i].f64();
        // ∂loss/∂ln(1 + d̂); ∂ln(1 + d̂)/∂d̂ = 1/(1 + d̂).
        let mut slope = 0.0f64;
        if trajectory.is_finite() {
            let r = d.ln_1p() - trajectory.ln_1p();
            fit += config.fit_weight * r * r;
            slope += 2.0 * config.fit_weight * r;
            if r > 0.0 {
                violations += 1;
                upper += config.upper_weight * r * r;
                slope += 2.0 * config.upper_weight * r;
            }
        } else {
            let x = log_offset - d.ln_1p();
            push += config.push_weight * softplus(x, 1.0);
            slope -= config.push_weight * sigmoid(x);
        }
        if slope != 0.0 {
            distance.backward(
                s,
                g,
                dh,
                T::of(slope / (1.0 + d)),
                &mut top[i * k..(i + 1) * k],
                &mut bottom[i * k..(i + 1) * k],
            );
        }
    }
    ContrastiveLossValue {
        loss: T::of(upper + fit + push),
        upper: T::of(upper),
        fit: T::of(fit),
        push: T::of(push),
        violations,
    }
}

/// The contrastive objective's state: the transitions and their trajectories' ends.
pub struct ContrastiveRun {
    /// Dataset rows with a successor in their trajectory (every pair's first state).
    starts: Vec<usize>,
    /// The last row of each start's trajectory.
    ends: Vec<usize>,
    n_pairs: u64,
    n_rows: usize,
    config: ContrastiveConfig,
    distance: Distance,
}

impl ContrastiveRun {
    /// Index the trajectory pairs of `dataset`.
    pub fn new(dataset: &Dataset, distance: Distance, config: ContrastiveConfig) -> Result<Self> {
        config.validate()?;
        let (mut starts, mut ends) = (Vec::new(), Vec::new());
        let mut n_pairs = 0u64;
        for k in 0..dataset.n_trajectories() {
            let rows = dataset.rows(k);
            let len = rows.len() as u64;
            n_pairs += len * len.saturating_sub(1) / 2;
            starts.extend(rows.start..rows.end.saturating_sub(1));
            ends.resize(starts.len(), rows.end.saturating_sub(1));
        }
        if starts.is_empty() {
            return Err(MadError::input(
                "the dataset",
                "has no pairs to train on (every trajectory needs at least one transition)",
            ));
        }
        Ok(ContrastiveRun {
            starts,
            ends,
            n_pairs,
            n_rows: dataset.n_rows(),
            config,
            distance,
        })
    }
}

impl ObjectiveRun for ContrastiveRun {
    fn sample(&mut self, rng: &mut Rng, batch_size: usize, batch: &mut Batch) {
        batch.clear();
        for i in 0..batch_size {
            let k = rng.random_range(0..self.starts.len());
            let from = self.starts[k];
            let (to, target) = if is_random_slot(i, self.config.random_fraction) {
                (rng.random_range(0..self.n_rows), f32::INFINITY)
            } else {
                // d log-uniform in [1, max_d]: ⌊(max_d + 1)^u⌋, u uniform in [0, 1).
                let max_d = self.ends[k] - from;
                let u: f64 = rng.random();
                let d = ((max_d as f64 + 1.0).powf(u).floor() as usize).clamp(1, max_d);
                (from + d, d as f32)
            };
            batch.from.push(from);
            batch.to.push(to);
            batch.target.push(target);
            batch.weight.push(1.0);
        }
    }

    fn loss(
        &self,
        phi: &Matrix<f32>,
        _bootstrap: Option<&Matrix<f32>>,
        pairs: PairEntries<'_>,
        dist: &mut [f32],
        grad: &mut Matrix<f32>,
    ) -> Sums {
        let target = pairs.target;
        let v = contrastive_loss(phi, target, self.distance, &self.config, dist, grad);
        Sums {
            objective: f64::from(v.fit + v.push),
            penalty: f64::from(v.upper),
            violations: v.violations as f64,
            constraint: 0.0,
        }
    }

    fn n_pairs(&self) -> u64 {
        self.n_pairs
    }
}
