//! A TD (Bellman) objective: distances that chain through observed transitions, so that a
//! shortcut seen in one trajectory tightens the bound of every pair whose path uses it.
//!
//! The MAD obeys the Bellman equation `d(s, g) = 1 + min_a d(s′_a, g)` (s ≠ g, d(g, g) = 0).
//! A dataset shows one action per state, so what it gives is the Bellman *inequality*
//! `d(s, g) ≤ 1 + d(s′, g)` for every observed transition (s, s′) and every goal g: a
//! minimum over actions is at most the value of the action taken. (Regressing
//! d̂(s, g) = 1 + d̂(s′, g) instead, toward the one dataset successor of random-walk data,
//! would learn the behaviour policy's expected hitting time, not the MAD.) The largest
//! function with d(g, g) = 0 that satisfies every such inequality is the shortest-path
//! distance of the transition graph, so the objective bounds from above and pushes up:
//!
//! * **trajectory pairs** `(s_i, s_j)` of one trajectory, drawn uniformly among all such
//!   pairs (not by the paper's prioritized replay), with the target
//!   `y = min(j − i, 1 + d̂_target(s_{i+1}, s_j))`, pay the paper's fit `w_fit (d̂ − y)²/y²`
//!   and the bound `w_bound relu(d̂ − y)²`;
//! * **random pairs** `(s, g)`, s a state with a successor s′ and g any dataset state,
//!   pay the Bellman bound `w_bound relu(d̂(s, g) − y)²` with `y = 1 + d̂_target(s′, g)`, and
//!   QRL's push `w_push softplus(offset − d̂(s, g), β)` (Wang et al. 2023, eq. 4's
//!   transform), which makes the largest distance within the bounds the one learned.
//!
//! d̂_target is the same head on a slow copy φ̄ of φ (φ̄ ← τ φ + (1 − τ) φ̄ after every
//! step; τ = 1 is a hard copy every step), as DQN's target network (Mnih et al. 2015) and
//! Polyak averaging (Lillicrap et al. 2016): the bound is a fixed number within a step, so
//! the squared hinge is a plain convex penalty on d̂ and no gradient runs through the
//! target. Bounds propagate one transition per target lag (~1/τ steps), so a distance of
//! D needs about D/τ steps to rise to its value from below.
//!
//! With `bootstrap` off the target network is not kept, y is the trajectory distance and
//! random pairs get only the push: the paper's trajectory bounds plus QRL's push, named
//! `bounds+push` in tables (for a quasimetric head the triangle inequality then does the
//! chaining, as in QRL).
//!
//! `fit_window` W draws the trajectory pairs among those at most W steps apart (as the
//! paper objective's `window`), so the fit spends the whole trajectory half of every batch
//! on the short range and only the push reaches far pairs: a local isometry stretched as
//! far as the local bounds let it go, the principle of maximum variance unfolding
//! (Weinberger & Saul 2006). On cube-single-play the paper objective at W = 16 orders the
//! arm's next step as no φ over all pairs does but keeps no far states apart
//! (`docs/results/ogbench-manip/README.md`); this is its fit with a push beside it.
//!
//! Departures and choices (also in `docs/deviations.md`):
//! * TD-style bootstrapping of the MAD is what Steccanella et al. 2025 ("Learning the
//!   Minimum Action Distance", arXiv 2506.09276) call TDMadDist; this objective was
//!   designed from the Bellman inequality above before their code could be read, and it
//!   is not theirs. Theirs ([`super::td_maddist`]) regresses two-sided toward the
//!   bootstrapped value of the observed successor on random goals too (the equality this
//!   module avoids), has no push, windows its trajectory goals (k ≤ 50), adds a summed
//!   bound on pairs ≤ 6 apart, and moves its target (τ 0.05) before the optimizer step.
//! * The bound is an absolute squared hinge (not the paper's 1/d² weighting): the push's
//!   slope is at most `w_push`, so at equilibrium a bound is exceeded by about
//!   `w_push σ / (2 w_bound)` per transition, the same at every distance, and the learned
//!   distance overshoots the MAD by that fraction (≤ 5 % with the defaults, where σ ≈ 1). A fixed
//!   weight, not QRL's dual ascent: simpler, and the overshoot is stated, not tuned.
//! * Trajectory pairs and random pairs share the batch (`random_fraction` of it random,
//!   interleaved so that every worker gets both); a step encodes `2B` rows through φ and
//!   `2B` through φ̄. The target network's forward pass runs on the calling thread.
//! * The trajectory fit keeps the paper's 1/y² weights, so it only shapes short pairs and
//!   the early steps; the push and the bounds decide the far distances.
//! * Defaults tuned briefly on `maps/maze.txt` (100 random walks of 200 steps, 64 Fourier
//!   features, 5000 steps; Spearman / mean d̂/d): QRL's push offset 15 leaves distances
//!   beyond ~40 almost unpushed (σ(0.1 (15 − 50)) ≈ 0.03), so they rise slowly: τ = 0.02
//!   with offset 15 gave 0.878 / 0.59, offset 100 gave 0.926 / 0.82; τ = 0.005 was slower
//!   still (raw inputs: 0.39 against 0.52 with τ = 0.02); w_bound = 50 instead of 10 gave
//!   0.817 / 0.46 (the stiffer bound holds the rise back).

use super::{
    sigmoid, softplus, Batch, ObjectiveRun, PairEntries, Sums, TargetNetwork, TargetUpdate,
};
use crate::data::pair_sampler::{PairBatch, PairSampler, SamplerConfig};
use crate::data::pairs::PairIndex;
use crate::data::Dataset;
use crate::embedding::distance::Distance;
use crate::error::{MadError, Result};
use crate::nn::{Matrix, Scalar};
use mad_envs::Rng;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// The TD objective's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
/// A field left out takes its value from [`Default`] (`{"kind": "td"}` alone is the
/// default objective).
#[serde(default, deny_unknown_fields)]
pub struct TdConfig {
    /// Bootstrap through the target network (`false`: trajectory bounds and the push only,
    /// `bounds+push`).
    pub bootstrap: bool,
    /// Polyak rate τ ∈ (0, 1] of the target network (ours: 0.02, a lag of ~50 steps per
    /// transition the bounds travel; 1 is a hard copy every step).
    pub tau: f64,
    /// Weight of the paper's fit (d̂ − y)²/y² on trajectory pairs (paper: 1).
    pub fit_weight: f64,
    /// Weight of the bound relu(d̂ − y)² on every pair (> 0; ours: 10, see the module docs).
    pub bound_weight: f64,
    /// Weight of the push on random pairs (0: none).
    pub push_weight: f64,
    /// The push transform's offset (QRL: 15; ours: 100, see the module docs).
    pub push_offset: f64,
    /// The push transform's sharpness β (QRL: 0.1).
    pub push_beta: f64,
    /// Fraction of each batch that is random pairs (ours: 0.5).
    pub random_fraction: f64,
    /// Draw trajectory pairs only up to this many steps apart (`None`, the default: every
    /// pair of a trajectory). The fit and its bound then shape the short range alone and
    /// the push on random pairs the far one; with an L1 head the triangle inequality
    /// still bounds far pairs by the chained short ones. Files without it read as none,
    /// and none is not written, so older runs' files stay as they were.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fit_window: Option<usize>,
}

impl Default for TdConfig {
    fn default() -> Self {
        TdConfig {
            bootstrap: true,
            tau: 0.02,
            fit_weight: 1.0,
            bound_weight: 10.0,
            push_weight: 1.0,
            push_offset: 100.0,
            push_beta: 0.1,
            random_fraction: 0.5,
            fit_window: None,
        }
    }
}

impl TdConfig {
    /// The paper's trajectory bounds plus QRL's push: no bootstrapping.
    pub fn bounds_push() -> Self {
        TdConfig {
            bootstrap: false,
            ..TdConfig::default()
        }
    }

    /// Check the settings, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        if !(self.tau.is_finite() && self.tau > 0.0 && self.tau <= 1.0) {
            return Err(MadError::setting(
                "objective.tau",
                format!("must be in (0, 1], got {}", self.tau),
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
        for (name, v) in [
            ("objective.bound_weight", self.bound_weight),
            ("objective.push_beta", self.push_beta),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(MadError::setting(name, format!("must be > 0, got {v}")));
            }
        }
        if !(self.random_fraction.is_finite() && (0.0..=1.0).contains(&self.random_fraction)) {
            return Err(MadError::setting(
                "objective.random_fraction",
                format!("must be in [0, 1], got {}", self.random_fraction),
            ));
        }
        if self.fit_window == Some(0) {
            return Err(MadError::setting(
                "objective.fit_window",
                "must be at least 1 step (pairs with d = 0 carry no signal), or left out for every pair",
            ));
        }
        Ok(())
    }
}

/// The parts of the TD loss on one batch, summed over its pairs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TdLossValue<T> {
    /// fit + push + bound.
    pub loss: T,
    /// w_fit Σ (d̂ − y)²/y² over trajectory pairs.
    pub fit: T,
    /// w_push Σ softplus(offset − d̂, β) over random pairs.
    pub push: T,
    /// w_bound Σ relu(d̂ − y)² over pairs with a finite y.
    pub bound: T,
    /// Σ relu(d̂ − y)², unweighted.
    pub excess: T,
    /// Pairs with d̂ > y.
    pub violations: usize,
}

/// Whether batch slot `i` holds a random pair when a fraction `f` of the batch does: the
/// slots where ⌊(i + 1) f⌋ steps up, spread evenly over the batch.
pub fn is_random_slot(i: usize, f: f64) -> bool {
    ((i + 1) as f64 * f).floor() > (i as f64 * f).floor()
}

/// The TD loss (see the module docs), summed over the `n` pairs of `phi = [φ(s); φ(g)]`
/// (`2n` rows). `target[i]` is pair i's trajectory distance, or +∞ for a random pair;
/// `bootstrap = [φ̄(s′); φ̄(g)]` (`2n` rows, held fixed) tightens each y to
/// `min(target, 1 + d̂(φ̄(s′), φ̄(g)))`. `dist` receives d̂(s, g), `grad` ∂loss/∂phi.
///
/// # Panics
/// On inconsistent shapes.
pub fn td_loss<T: Scalar>(
    phi: &Matrix<T>,
    bootstrap: Option<&Matrix<T>>,
    target: &[T],
    distance: Distance,
    config: &TdConfig,
    dist: &mut [T],
    grad: &mut Matrix<T>,
) -> TdLossValue<T> {
    let n = target.len();
    assert_eq!(phi.rows(), 2 * n, "td_loss: phi must hold 2·n rows");
    assert_eq!(dist.len(), n, "td_loss: one distance per pair");
    if let Some(b) = bootstrap {
        assert_eq!(b.rows(), 2 * n, "td_loss: bootstrap must hold 2·n rows");
    }
    grad.reshape(phi.rows(), phi.cols());
    grad.as_mut_slice().fill(T::zero());
    let k = phi.cols();
    let (top, bottom) = grad.as_mut_slice().split_at_mut(n * k);
    let (mut fit, mut push, mut excess, mut violations) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for i in 0..n {
        let (s, g) = (phi.row(i), phi.row(n + i));
        let dh = distance.forward(s, g);
        dist[i] = dh;
        let d = dh.f64();
        let trajectory = target[i].f64();
        let y = match bootstrap {
            Some(b) => trajectory.min(1.0 + distance.forward(b.row(i), b.row(n + i)).f64()),
            None => trajectory,
        };
        // ∂loss/∂d̂ of this pair, from each term that applies to it.
        let mut slope = 0.0f64;
        if trajectory.is_finite() {
            let e = d - y;
            fit += config.fit_weight * e * e / (y * y);
            slope += 2.0 * config.fit_weight * e / (y * y);
        } else {
            let x = config.push_offset - d;
            push += config.push_weight * softplus(x, config.push_beta);
            slope -= config.push_weight * sigmoid(config.push_beta * x);
        }
        if y.is_finite() && d > y {
            let over = d - y;
            excess += over * over;
            violations += 1;
            slope += 2.0 * config.bound_weight * over;
        }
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
    let bound = config.bound_weight * excess;
    TdLossValue {
        loss: T::of(fit + push + bound),
        fit: T::of(fit),
        push: T::of(push),
        bound: T::of(bound),
        excess: T::of(excess),
        violations,
    }
}

/// The TD objective's state: the trajectory pairs (within `fit_window`) and the transitions. It keeps nothing
/// that changes; the target network is the loop's.
pub struct TdRun {
    sampler: PairSampler,
    pairs: PairBatch,
    /// Dataset rows `r` whose next row `r + 1` is the same trajectory's next state.
    starts: Vec<usize>,
    n_rows: usize,
    config: TdConfig,
    distance: Distance,
}

impl TdRun {
    /// Index the trajectory pairs and transitions of `dataset`.
    pub fn new(dataset: &Dataset, distance: Distance, config: TdConfig) -> Result<Self> {
        config.validate()?;
        let index = PairIndex::new(dataset, config.fit_window);
        if index.is_empty() {
            return Err(MadError::input(
                "the dataset",
                "has no pairs to train on (every trajectory needs at least one transition)",
            ));
        }
        let mut starts = Vec::with_capacity(dataset.n_transitions());
        for k in 0..dataset.n_trajectories() {
            let rows = dataset.rows(k);
            starts.extend(rows.start..rows.end - 1);
        }
        Ok(TdRun {
            sampler: PairSampler::new(index, SamplerConfig::Uniform),
            pairs: PairBatch::default(),
            starts,
            n_rows: dataset.n_rows(),
            config,
            distance,
        })
    }
}

/// Fill `batch` with `batch_size` slots, a fraction `random_fraction` of them random pairs
/// `(s, g)` (s from `starts`, g any of `n_rows`) and the rest trajectory pairs drawn
/// uniformly by `sampler` (target: their trajectory distance; random pairs: +∞). The
/// trajectory pairs are drawn first, then the random ones. With `bootstrap`, each slot's
/// bootstrap rows are (`from + 1`, `to`). Shared by the TD and contrastive objectives.
#[allow(clippy::too_many_arguments)]
pub(super) fn sample_mixed(
    rng: &mut Rng,
    batch_size: usize,
    random_fraction: f64,
    sampler: &PairSampler,
    pairs: &mut PairBatch,
    starts: &[usize],
    n_rows: usize,
    bootstrap: bool,
    batch: &mut Batch,
) {
    batch.clear();
    let n_random = (0..batch_size)
        .filter(|&i| is_random_slot(i, random_fraction))
        .count();
    sampler.sample(rng, batch_size - n_random, pairs);
    let mut trajectory = pairs.pairs.iter();
    for i in 0..batch_size {
        let (from, to, d) = if is_random_slot(i, random_fraction) {
            let s = starts[rng.random_range(0..starts.len())];
            (s, rng.random_range(0..n_rows), f32::INFINITY)
        } else {
            let p = trajectory.next().expect("one pair per trajectory slot");
            (p.row_i, p.row_j, p.trajectory_distance as f32)
        };
        batch.from.push(from);
        batch.to.push(to);
        batch.target.push(d);
        batch.weight.push(1.0);
        if bootstrap {
            batch.bootstrap_from.push(from + 1);
            batch.bootstrap_to.push(to);
        }
    }
}

impl ObjectiveRun for TdRun {
    fn sample(&mut self, rng: &mut Rng, batch_size: usize, batch: &mut Batch) {
        sample_mixed(
            rng,
            batch_size,
            self.config.random_fraction,
            &self.sampler,
            &mut self.pairs,
            &self.starts,
            self.n_rows,
            self.config.bootstrap,
            batch,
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
        let target = pairs.target;
        let v = td_loss(
            phi,
            bootstrap,
            target,
            self.distance,
            &self.config,
            dist,
            grad,
        );
        Sums {
            objective: f64::from(v.fit + v.push),
            penalty: f64::from(v.bound),
            violations: v.violations as f64,
            constraint: f64::from(v.excess),
        }
    }

    fn target_network(&self) -> Option<TargetNetwork> {
        self.config.bootstrap.then_some(TargetNetwork {
            tau: self.config.tau,
            update: TargetUpdate::AfterStep,
        })
    }

    fn n_pairs(&self) -> u64 {
        self.sampler.index().len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fit_window_draws_trajectory_pairs_within_it_and_random_pairs_anywhere() {
        let line: Vec<f32> = (0..40).map(|i| i as f32).collect();
        let data = crate::data::pairs::tests::dataset_of(&[line.clone(), line]);
        let draw = |window: Option<usize>| {
            let config = TdConfig {
                bootstrap: false,
                fit_window: window,
                ..TdConfig::default()
            };
            let mut run = TdRun::new(&data, Distance::L1, config).unwrap();
            let mut rng = <Rng as rand::SeedableRng>::seed_from_u64(3);
            let mut batch = Batch::default();
            run.sample(&mut rng, 2000, &mut batch);
            let finite: Vec<f32> = batch
                .target
                .iter()
                .copied()
                .filter(|d| d.is_finite())
                .collect();
            (run.n_pairs(), finite, batch.target.len())
        };
        let (n, finite, len) = draw(Some(3));
        // 39 + 38 + 37 pairs at d = 1, 2, 3 in each of the two trajectories.
        assert_eq!(n, 2 * (39 + 38 + 37));
        assert_eq!((finite.len(), len), (1000, 2000));
        assert!(
            finite.iter().all(|&d| (1.0..=3.0).contains(&d)),
            "{finite:?}"
        );
        assert!(finite.contains(&3.0));
        let (n_all, all, _) = draw(None);
        assert_eq!(n_all, 2 * 39 * 40 / 2);
        assert!(all.iter().any(|&d| d > 3.0));
        let zero = TdConfig {
            fit_window: Some(0),
            ..TdConfig::default()
        };
        let e = zero.validate().unwrap_err().to_string();
        assert!(e.contains("objective.fit_window"), "{e}");
    }

    #[test]
    fn random_slots_are_spread_at_the_asked_fraction() {
        let slots: Vec<bool> = (0..8).map(|i| is_random_slot(i, 0.5)).collect();
        assert_eq!(slots, [false, true, false, true, false, true, false, true]);
        assert_eq!((0..100).filter(|&i| is_random_slot(i, 0.25)).count(), 25);
        assert!((0..10).all(|i| !is_random_slot(i, 0.0)));
        assert!((0..10).all(|i| is_random_slot(i, 1.0)));
    }
}
