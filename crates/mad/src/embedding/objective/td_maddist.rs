//! TDMadDist as its authors wrote it (Steccanella, Evans, Şimşek & Jonsson 2025, "Learning
//! the Minimum Action Distance", arXiv 2506.09276; `TDMadDistEncoder.training_step` in
//! `Models/DistModels.py` of `lorenzosteccanella/MinimumActionDistance`, settings
//! `Runs/configs/dist_tdmad.py`).
//!
//! A target copy φ̄ of φ (Polyak, τ = 0.05) gives one-step bootstrapped targets. Each step
//! draws B = 256 triplets `(s, s′, g)` — s = s_i, s′ = s_{i+1} its stored successor, g =
//! s_{i+k} with k ≤ 50 ([`super::maddist::TrajectoryDraws::pair`]) — and B random goals
//! g_r (a uniform trajectory, a uniform state) for the *same* s and s′, and
//!
//! `L = mean_B (d̂(s→g)/(y + ε) − 1)²  +  w_r · mean_B (d̂(s→g_r)/(y_r + ε) − 1)²  +  w_c · Σ_bound relu(d̂ − d)²`
//!
//! with `y = min(1 + d̄(s′→g), k)`, `y_r = 1 + d̄(s′→g_r)` (d̄: the head on φ̄'s codes, no
//! gradient; y ≥ 1, and y = 1 for k = 1 since g = s′), ε = 1e-4, and MadDist's summed upper
//! bound on 1024 pairs with k ≤ 6, w_c = 0.001. Both regressions are **two-sided** and
//! relative; there is no push. On random goals that regresses toward the one observed
//! successor's bootstrapped value — the behaviour policy's hitting distance, not the MAD,
//! under a random policy; only the trajectory goals are capped, by k.
//!
//! **w_r = 2**: their code forms `loss + weight_objective_2 · loss_rand` and returns that
//! plus `loss_rand` again, so with `weight_objective_2 = 1` the random-goal term counts
//! twice. It looks like a bug; the default keeps their effective 2 (`random_weight`).
//!
//! **The target update** runs inside their objective, after the targets are computed and
//! before `optimizer.step()`: φ̄ moves toward the weights the step's gradients were taken
//! at. The loop does the same here ([`super::TargetUpdate::BeforeStep`]); mad's own TD
//! objective moves it after the step.
//!
//! The batch the loop sees is the triplets, the random goals and the bound pairs one after
//! the other ([`PairKind`]); only the first 2B carry bootstrap rows `(s′, g)` /
//! `(s′, g_r)`, so φ̄ encodes 4B rows a step. `batch_size` is the total (1536) and the run
//! takes `reduction: sum` (the means are this module's, over B).
//!
//! Departures (also in `docs/deviations.md`):
//! * φ(s) and φ̄(s′) are encoded once per pair, so twice per triplet (theirs once); the
//!   loss and its gradient are the same;
//! * their target network keeps its own running input statistics (it is put in train
//!   mode with φ); here both use the dataset's (`input_normalization: standardize`);
//! * a trajectory's states are all its dataset rows, as in [`super::maddist`].

use super::maddist::{push_constraint_pairs, push_pair, TrajectoryDraws};
use super::{Batch, ObjectiveRun, PairEntries, PairKind, Sums, TargetNetwork, TargetUpdate};
use crate::data::pairs::PairIndex;
use crate::data::Dataset;
use crate::embedding::distance::Distance;
use crate::error::{MadError, Result};
use crate::limits::{check_size, MAX_BATCH_SIZE};
use crate::nn::{Matrix, Scalar};
use mad_envs::Rng;
use serde::{Deserialize, Serialize};

/// TDMadDist's settings; the defaults are the authors' (`Runs/configs/dist_tdmad.py`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
/// A field left out takes its value from [`Default`] (`{"kind": "td_maddist"}` alone is the
/// authors' objective).
#[serde(default, deny_unknown_fields)]
pub struct TdMadDistConfig {
    /// Triplets (s, s′, g) per step, and as many random goals for the same (s, s′)
    /// (theirs: `batch_size_o` 256).
    pub batch: usize,
    /// The largest offset k of a triplet's goal (theirs: `max_dist_obj` 50).
    pub window: usize,
    /// Polyak rate τ ∈ (0, 1] of the target network (theirs: `tau` 0.05; their function's
    /// own default 0.005 is overridden by the config).
    pub tau: f64,
    /// Weight of the random-goal regression's mean (theirs: effectively 2,
    /// `weight_objective_2` = 1 plus the term added a second time; see the module docs).
    pub random_weight: f64,
    /// ε of the denominators y + ε (theirs: 1e-4).
    pub denominator_eps: f64,
    /// Trajectory pairs per step for the upper bound (theirs: `batch_size_c` 1024).
    pub constraint_batch: usize,
    /// The largest offset k of a bound pair (theirs: `max_dist_con` 6).
    pub constraint_window: usize,
    /// Weight of the bound's *sum* over its pairs (theirs: `weight_constrains` 0.001).
    pub constraint_weight: f64,
}

impl Default for TdMadDistConfig {
    fn default() -> Self {
        TdMadDistConfig {
            batch: 256,
            window: 50,
            tau: 0.05,
            random_weight: 2.0,
            denominator_eps: 1e-4,
            constraint_batch: 1024,
            constraint_window: 6,
            constraint_weight: 0.001,
        }
    }
}

impl TdMadDistConfig {
    /// The pairs one step draws: triplets, random goals and bound pairs.
    pub fn pairs_per_step(&self) -> usize {
        self.batch
            .saturating_mul(2)
            .saturating_add(self.constraint_batch)
    }

    /// Check the settings, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        check_size("objective.batch", self.batch, MAX_BATCH_SIZE)?;
        check_size(
            "objective.constraint_batch",
            self.constraint_batch,
            MAX_BATCH_SIZE,
        )?;
        for (name, w) in [
            ("objective.window", self.window),
            ("objective.constraint_window", self.constraint_window),
        ] {
            if w == 0 {
                return Err(MadError::setting(
                    name,
                    "must be at least 1 (pairs with d = 0 carry no signal)",
                ));
            }
        }
        if !(self.tau.is_finite() && self.tau > 0.0 && self.tau <= 1.0) {
            return Err(MadError::setting(
                "objective.tau",
                format!("must be in (0, 1], got {}", self.tau),
            ));
        }
        for (name, v) in [
            ("objective.random_weight", self.random_weight),
            ("objective.constraint_weight", self.constraint_weight),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(MadError::setting(name, format!("must be ≥ 0, got {v}")));
            }
        }
        if !(self.denominator_eps.is_finite() && self.denominator_eps > 0.0) {
            return Err(MadError::setting(
                "objective.denominator_eps",
                format!("must be > 0, got {}", self.denominator_eps),
            ));
        }
        Ok(())
    }
}

/// The parts of TDMadDist's loss on one worker's pairs, each already weighted (and the
/// regressions divided by the configured B).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TdMadDistLossValue<T> {
    /// trajectory + random + constraint.
    pub loss: T,
    /// (1/B) Σ_triplets (d̂(s→g)/(y + ε) − 1)².
    pub trajectory: T,
    /// (w_r/B) Σ_random (d̂(s→g_r)/(y_r + ε) − 1)².
    pub random: T,
    /// w_c Σ_bound relu(d̂ − d)².
    pub constraint: T,
    /// Σ_bound relu(d̂ − d)², unweighted.
    pub excess: T,
    /// Triplets with d̂ > y and bound pairs with d̂ > d.
    pub violations: usize,
}

/// TDMadDist's loss (see the module docs) over the `n` pairs of `phi = [φ(from); φ(to)]`
/// (`2n` rows), pair `i` of kind `kind[i]` with trajectory distance `target[i]` (unused
/// for a random goal). `bootstrap = [φ̄(s′); φ̄(goal)]` holds `2m` rows for the first `m`
/// pairs, which must include every trajectory and random pair. `dist` receives
/// d̂(from → to), `grad` ∂loss/∂phi.
///
/// # Panics
/// On inconsistent shapes, or a trajectory or random pair without bootstrap rows.
#[allow(clippy::too_many_arguments)]
pub fn td_maddist_loss<T: Scalar>(
    phi: &Matrix<T>,
    bootstrap: &Matrix<T>,
    target: &[T],
    kind: &[PairKind],
    distance: Distance,
    config: &TdMadDistConfig,
    dist: &mut [T],
    grad: &mut Matrix<T>,
) -> TdMadDistLossValue<T> {
    let n = target.len();
    assert_eq!(phi.rows(), 2 * n, "td_maddist_loss: phi must hold 2·n rows");
    assert_eq!(kind.len(), n, "td_maddist_loss: one kind per pair");
    assert_eq!(dist.len(), n, "td_maddist_loss: one distance per pair");
    assert!(
        bootstrap.rows() % 2 == 0 && bootstrap.rows() <= 2 * n,
        "td_maddist_loss: bootstrap must hold 2·m rows for the first m ≤ n pairs"
    );
    let m = bootstrap.rows() / 2;
    grad.reshape(phi.rows(), phi.cols());
    grad.as_mut_slice().fill(T::zero());
    let k = phi.cols();
    let (top, bottom) = grad.as_mut_slice().split_at_mut(n * k);
    let eps = config.denominator_eps;
    let b = config.batch as f64;
    let bootstrapped = |i: usize| -> f64 {
        assert!(
            i < m,
            "td_maddist_loss: pair {i} needs bootstrap rows (only the first {m} have them)"
        );
        1.0 + distance
            .forward(bootstrap.row(i), bootstrap.row(m + i))
            .f64()
    };
    let (mut trajectory, mut random, mut excess, mut violations) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for i in 0..n {
        let (s, g) = (phi.row(i), phi.row(n + i));
        let dh = distance.forward(s, g);
        dist[i] = dh;
        let d_hat = dh.f64();
        // ∂loss/∂d̂ of this pair.
        let slope = match kind[i] {
            PairKind::Trajectory => {
                let y = bootstrapped(i).min(target[i].f64());
                violations += usize::from(d_hat > y);
                let r = d_hat / (y + eps) - 1.0;
                trajectory += r * r / b;
                2.0 * r / ((y + eps) * b)
            }
            PairKind::Random => {
                let y = bootstrapped(i);
                let r = d_hat / (y + eps) - 1.0;
                random += config.random_weight * r * r / b;
                2.0 * config.random_weight * r / ((y + eps) * b)
            }
            PairKind::Constraint => {
                let over = (d_hat - target[i].f64()).max(0.0);
                violations += usize::from(over > 0.0);
                excess += over * over;
                2.0 * config.constraint_weight * over
            }
        };
        if slope != 0.0 {
            distance.backward(
                s,
                g,
                dh,
                T::of(slope),
                &mut top[i * k..(i + 1) * k],
                &mut bottom[i * k..(i + 1) * k],
            );
        }
    }
    let constraint = config.constraint_weight * excess;
    TdMadDistLossValue {
        loss: T::of(trajectory + random + constraint),
        trajectory: T::of(trajectory),
        random: T::of(random),
        constraint: T::of(constraint),
        excess: T::of(excess),
        violations,
    }
}

/// TDMadDist's state: the trajectories it draws from. The target network is the loop's.
pub struct TdMadDistRun {
    draws: TrajectoryDraws,
    n_pairs: u64,
    config: TdMadDistConfig,
    distance: Distance,
}

impl TdMadDistRun {
    /// Index the trajectories of `dataset`.
    pub fn new(dataset: &Dataset, distance: Distance, config: TdMadDistConfig) -> Result<Self> {
        config.validate()?;
        Ok(TdMadDistRun {
            draws: TrajectoryDraws::new(dataset)?,
            n_pairs: PairIndex::new(dataset, Some(config.window)).len(),
            config,
            distance,
        })
    }
}

impl ObjectiveRun for TdMadDistRun {
    fn sample(&mut self, rng: &mut Rng, batch_size: usize, batch: &mut Batch) {
        let c = self.config;
        assert_eq!(
            batch_size,
            c.pairs_per_step(),
            "TDMadDist draws its sub-batches (validated: batch_size is their total)"
        );
        batch.clear();
        // Triplets (s, s′, g): pair (s, g), bootstrap rows (s′, g).
        for _ in 0..c.batch {
            let p = self.draws.pair(rng, c.window);
            let d = p.trajectory_distance as f32;
            push_pair(batch, p.row_i, p.row_j, d, PairKind::Trajectory);
            batch.bootstrap_from.push(p.row_i + 1);
            batch.bootstrap_to.push(p.row_j);
        }
        // Random goals for the same s (and s′).
        for i in 0..c.batch {
            let s = batch.from[i];
            let goal = self.draws.state(rng);
            push_pair(batch, s, goal, f32::INFINITY, PairKind::Random);
            batch.bootstrap_from.push(s + 1);
            batch.bootstrap_to.push(goal);
        }
        // Bound: trajectory pairs a few steps apart (no bootstrap rows).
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
        bootstrap: Option<&Matrix<f32>>,
        pairs: PairEntries<'_>,
        dist: &mut [f32],
        grad: &mut Matrix<f32>,
    ) -> Sums {
        let bootstrap = bootstrap.expect("TDMadDist asks the loop for a target network");
        let v = td_maddist_loss(
            phi,
            bootstrap,
            pairs.target,
            pairs.kind,
            self.distance,
            &self.config,
            dist,
            grad,
        );
        Sums {
            objective: f64::from(v.trajectory + v.random),
            penalty: f64::from(v.constraint),
            violations: v.violations as f64,
            constraint: f64::from(v.excess),
        }
    }

    fn target_network(&self) -> Option<TargetNetwork> {
        Some(TargetNetwork {
            tau: self.config.tau,
            update: TargetUpdate::BeforeStep,
        })
    }

    fn n_pairs(&self) -> u64 {
        self.n_pairs
    }
}
