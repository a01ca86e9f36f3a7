//! What φ is trained to minimise: one module per objective, one interface between them
//! and the training loop ([`crate::embedding::train`]).
//!
//! * [`paper`]: the paper's eq. (relaxed_pf) on trajectory pairs drawn by prioritized
//!   replay (Steccanella & Jonsson 2022), the default and the baseline;
//! * [`qrl`]: QRL's constrained objective (Wang, Torralba, Isola & Zhang, ICML 2023,
//!   "Optimal Goal-Reaching Reinforcement Learning via Quasimetric Learning"): push random
//!   pairs apart subject to d̂ ≤ 1 on every one-step transition, with a dual-ascent
//!   Lagrange multiplier. It needs no pair of states to share a trajectory.
//! * [`td`]: Bellman bounds through a slow target copy of φ: every observed transition
//!   bounds d̂(s, g) ≤ 1 + d̂_target(s′, g) for any goal g, trajectory pairs are fitted
//!   toward min(j − i, 1 + d̂_target(s′, g)), and random pairs are pushed apart so the
//!   largest distance within the bounds (the shortest path) is learned. With `bootstrap`
//!   off it is the paper's trajectory bounds plus QRL's push (`bounds+push`).
//! * [`contrastive`]: a scale-invariant trajectory-pair objective on log distances
//!   (a strong one-sided upper bound, a weak fit) with a push on random pairs, our design
//!   from before we could read Steccanella, Evans, Şimşek & Jonsson 2025 ("Learning the
//!   Minimum Action Distance");
//! * [`maddist`]: that paper's MadDist as their code computes it: a relative fit on
//!   trajectory pairs, a hinge pushing random pairs up to a scale, and a summed hinge
//!   upper bound on pairs a few steps apart, each on its own sub-batch;
//! * [`td_maddist`]: their TDMadDist: two-sided relative regressions toward one-step
//!   bootstrapped targets through a Polyak copy of φ, on trajectory and random goals that
//!   share their start states, with MadDist's summed upper bound.
//!
//! Every objective sees a step the same way: it draws a batch of `(from, to)` dataset rows
//! ([`ObjectiveRun::sample`]), the loop encodes them as `[φ(from); φ(to)]` per worker, the
//! objective turns each worker's codes into a loss and ∂loss/∂φ ([`ObjectiveRun::loss`],
//! summed over the worker's pairs, the loop scales by 1/batch under `reduction: mean`;
//! objectives whose terms carry their own normalisation, MadDist's, run under `sum`).
//! Where pairs of one batch are treated differently the batch says so per pair
//! ([`Batch::kind`], a [`PairKind`]). After the optimizer's
//! step it updates its own state from what the batch showed ([`ObjectiveRun::update`]:
//! replay priorities, a Lagrange multiplier). Its state goes into the run's checkpoints.
//!
//! An objective that bootstraps ([`td`], [`td_maddist`]) asks for a target network
//! ([`ObjectiveRun::target_network`]): the loop then keeps a slow Polyak copy φ̄ of φ
//! (saved in checkpoints as `phi_target`), moved toward φ after the optimizer's step
//! (mad's TD) or before it (the authors' TDMadDist, [`TargetUpdate`]), encodes the
//! batch's bootstrap rows as `[φ̄(bootstrap_from); φ̄(bootstrap_to)]` and hands those
//! codes to [`ObjectiveRun::loss`] beside φ's. The others get `None` and their steps are
//! unchanged.
//!
//! A new objective is one file here, one variant of [`Objective`] and one arm of
//! [`Objective::start`].

pub mod contrastive;
pub mod maddist;
pub mod paper;
pub mod qrl;
pub mod td;
pub mod td_maddist;

use super::EmbeddingConfig;
use crate::data::Dataset;
use crate::error::Result;
use crate::nn::tensor_file::TensorRef;
use crate::nn::Matrix;
use crate::run::checkpoint::SavedCheckpoint;
use mad_envs::Rng;
use serde::{Deserialize, Serialize};

/// Which objective trains φ. Config files from before this setting existed read as
/// [`Objective::Paper`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Objective {
    /// The paper's eq. (relaxed_pf) with the top-level `penalty_weight`, `window`,
    /// `sampler` and `reduction` settings.
    #[default]
    Paper,
    /// QRL's push-apart objective under one-step constraints ([`qrl::QrlConfig`]); the
    /// paper-only settings (`penalty_weight`, `window`, `sampler`, `reduction`) are unused.
    Qrl(qrl::QrlConfig),
    /// Bellman bounds through a target network, trajectory fits and a push
    /// ([`td::TdConfig`]); the paper-only settings are unused.
    Td(td::TdConfig),
    /// Scale-invariant trajectory bounds on log distances and a push
    /// ([`contrastive::ContrastiveConfig`]); the paper-only settings are unused.
    Contrastive(contrastive::ContrastiveConfig),
    /// Steccanella et al. 2025's MadDist: a fit, a push and a summed upper bound, each on
    /// its own sub-batch ([`maddist::MadDistConfig`]); runs under `reduction: sum`, with
    /// `batch_size` the sub-batches' total.
    #[serde(rename = "maddist")]
    MadDist(maddist::MadDistConfig),
    /// Steccanella et al. 2025's TDMadDist: bootstrapped relative regressions through a
    /// target network and MadDist's upper bound ([`td_maddist::TdMadDistConfig`]); runs
    /// under `reduction: sum`, with `batch_size` the sub-batches' total.
    #[serde(rename = "td_maddist")]
    TdMadDist(td_maddist::TdMadDistConfig),
}

impl Objective {
    /// Check the objective's own settings.
    pub fn validate(&self) -> Result<()> {
        match self {
            Objective::Paper => Ok(()),
            Objective::Qrl(q) => q.validate(),
            Objective::Td(t) => t.validate(),
            Objective::Contrastive(c) => c.validate(),
            Objective::MadDist(m) => m.validate(),
            Objective::TdMadDist(t) => t.validate(),
        }
    }

    /// The pairs a step draws, where the objective fixes them (MadDist and TDMadDist:
    /// the sum of their sub-batches); `None` where `batch_size` decides.
    pub fn pairs_per_step(&self) -> Option<usize> {
        match self {
            Objective::MadDist(m) => Some(m.pairs_per_step()),
            Objective::TdMadDist(t) => Some(t.pairs_per_step()),
            Objective::Paper | Objective::Qrl(_) | Objective::Td(_) | Objective::Contrastive(_) => {
                None
            }
        }
    }

    /// The objective's state for a run of `config` on `dataset`.
    pub fn start(
        &self,
        dataset: &Dataset,
        config: &EmbeddingConfig,
    ) -> Result<Box<dyn ObjectiveRun>> {
        Ok(match self {
            Objective::Paper => Box::new(paper::PaperRun::new(dataset, config)?),
            Objective::Qrl(q) => Box::new(qrl::QrlRun::new(dataset, config.distance, *q)?),
            Objective::Td(t) => Box::new(td::TdRun::new(dataset, config.distance, *t)?),
            Objective::Contrastive(c) => Box::new(contrastive::ContrastiveRun::new(
                dataset,
                config.distance,
                *c,
            )?),
            Objective::MadDist(m) => {
                Box::new(maddist::MadDistRun::new(dataset, config.distance, *m)?)
            }
            Objective::TdMadDist(t) => {
                Box::new(td_maddist::TdMadDistRun::new(dataset, config.distance, *t)?)
            }
        })
    }

    /// A short name for tables and logs.
    pub fn name(&self) -> &'static str {
        match self {
            Objective::Paper => "paper",
            Objective::Qrl(_) => "qrl",
            Objective::Td(t) if !t.bootstrap => "bounds+push",
            Objective::Td(_) => "td",
            Objective::Contrastive(_) => "contrastive",
            Objective::MadDist(_) => "maddist",
            Objective::TdMadDist(_) => "td-maddist",
        }
    }
}

/// What a pair of a batch is for, where an objective treats its pairs differently.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairKind {
    /// Two states of one trajectory, fitted toward their target.
    Trajectory,
    /// Two states drawn independently of each other (no bound from the data).
    Random,
    /// Two states of one trajectory a few steps apart, bounded from above only.
    Constraint,
}

/// One step's pairs: dataset rows, and what each objective attaches to them.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    /// Dataset row of each pair's first state (`from`).
    pub from: Vec<usize>,
    /// Dataset row of each pair's second state (`to`).
    pub to: Vec<usize>,
    /// A per-pair target (the paper: the trajectory distance; QRL: unused, 1; TD and
    /// contrastive: the trajectory distance, or +∞ for a random pair).
    pub target: Vec<f32>,
    /// A per-pair importance weight (1 where the objective has none).
    pub weight: Vec<f32>,
    /// Each pair's kind; empty where the objective treats all its pairs alike (the paper,
    /// QRL, TD and contrastive: the target tells them apart).
    pub kind: Vec<PairKind>,
    /// The first row the target network encodes for each of the batch's first
    /// `bootstrap_from.len()` pairs (TD: the successor s′ of `from`, for every pair;
    /// TDMadDist: for its trajectory and random pairs, which come first); empty for
    /// objectives without a target network.
    pub bootstrap_from: Vec<usize>,
    /// The second row the target network encodes for the same pairs (the goal, `to`).
    pub bootstrap_to: Vec<usize>,
}

impl Batch {
    /// Empty the batch, keeping its buffers.
    pub fn clear(&mut self) {
        self.from.clear();
        self.to.clear();
        self.target.clear();
        self.weight.clear();
        self.kind.clear();
        self.bootstrap_from.clear();
        self.bootstrap_to.clear();
    }

    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.from.len()
    }

    /// Whether it holds no pair.
    pub fn is_empty(&self) -> bool {
        self.from.is_empty()
    }
}

/// One worker's share of a batch's per-pair entries, in the order of its codes.
#[derive(Debug, Clone, Copy)]
pub struct PairEntries<'a> {
    /// Each pair's target ([`Batch::target`]).
    pub target: &'a [f32],
    /// Each pair's weight ([`Batch::weight`]).
    pub weight: &'a [f32],
    /// Each pair's kind, or empty where the objective draws none ([`Batch::kind`]).
    pub kind: &'a [PairKind],
}

/// When the loop moves the target network φ̄ toward φ in a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetUpdate {
    /// After the optimizer's step, from φ's new weights (mad's TD).
    AfterStep,
    /// Before the optimizer's step (after the loss, whose targets used the old φ̄), from
    /// the weights the step's gradients were taken at: the MAD authors' TDMadDist, whose
    /// `training_step` updates the target inside its objective, before `optimizer.step()`.
    BeforeStep,
}

/// The target network an objective bootstraps through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetNetwork {
    /// The Polyak rate τ of φ̄ ← τ φ + (1 − τ) φ̄.
    pub tau: f64,
    /// When in the step the update happens.
    pub update: TargetUpdate,
}

/// Sums over one worker's pairs (the loop divides by the number of pairs to log means).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sums {
    /// The objective's main term (the paper: the fit Σ w (d̂ − d)²/d²; QRL: the push).
    pub objective: f64,
    /// The constraint's term (the paper: c Σ max(0, d̂ − d)²/d²; QRL: λ Σ relu(d̂ − 1)²).
    pub penalty: f64,
    /// Pairs that violate their bound (the paper: d̂ > d; QRL: d̂ > 1 on a transition).
    pub violations: f64,
    /// The unweighted constraint Σ relu(d̂ − 1)² (QRL's dual update; 0 for the paper).
    pub constraint: f64,
}

impl std::ops::AddAssign for Sums {
    fn add_assign(&mut self, o: Sums) {
        self.objective += o.objective;
        self.penalty += o.penalty;
        self.violations += o.violations;
        self.constraint += o.constraint;
    }
}

/// An objective's side of the training loop (see the module docs).
pub trait ObjectiveRun: Send + Sync {
    /// Draw `batch_size` pairs into `batch` (cleared first).
    fn sample(&mut self, rng: &mut Rng, batch_size: usize, batch: &mut Batch);

    /// The loss of one worker's pairs, summed over them: `phi` holds `[φ(from); φ(to)]`
    /// (`2n` rows) for the worker's `n` pairs, `pairs` their batch entries; `bootstrap`
    /// holds `[φ̄(bootstrap_from); φ̄(bootstrap_to)]` (`2m` rows, no gradient) for the
    /// first `m` of them that the batch gives bootstrap rows for ([`Batch::bootstrap_from`])
    /// where the objective asked for a target network, `None` otherwise.
    /// Writes each pair's d̂(from, to) into `dist` and ∂loss/∂phi into `grad`.
    fn loss(
        &self,
        phi: &Matrix<f32>,
        bootstrap: Option<&Matrix<f32>>,
        pairs: PairEntries<'_>,
        dist: &mut [f32],
        grad: &mut Matrix<f32>,
    ) -> Sums;

    /// After the optimizer's step: update the objective's own state from the batch, every
    /// pair's d̂ (`dist`, in batch order) and the sums over the whole batch. By default
    /// nothing: an objective without state of its own.
    fn update(&mut self, _batch: &Batch, _dist: &[f32], _sums: &Sums) {}

    /// The target network φ̄ ← τ φ + (1 − τ) φ̄, where the objective bootstraps through
    /// one (the loop owns, updates and checkpoints it).
    fn target_network(&self) -> Option<TargetNetwork> {
        None
    }

    /// The mean replay priority, where the objective replays by priority.
    fn mean_priority(&self) -> Option<f64> {
        None
    }

    /// The Lagrange multiplier, where the objective has one.
    fn multiplier(&self) -> Option<f64> {
        None
    }

    /// The state to checkpoint, by buffer name (by default none).
    fn buffers(&self) -> Vec<(&'static str, TensorRef<'_>)> {
        Vec::new()
    }

    /// Restore the state [`ObjectiveRun::buffers`] saved.
    fn restore(&mut self, _saved: &mut SavedCheckpoint) -> Result<()> {
        Ok(())
    }

    /// How many training pairs the data offers (the paper: trajectory pairs; QRL:
    /// one-step transitions).
    fn n_pairs(&self) -> u64;

    /// Whether the paper's O(transitions) anchor approximation is used for priorities.
    fn anchor_priorities(&self) -> bool {
        false
    }
}

/// The softplus with sharpness β, `(1/β) ln(1 + exp(β x))`, computed without overflow.
pub fn softplus(x: f64, beta: f64) -> f64 {
    let z = beta * x;
    if z > 20.0 {
        x
    } else {
        z.exp().ln_1p() / beta
    }
}

/// The logistic function, d softplus(x, β)/dx at `β x`.
pub fn sigmoid(z: f64) -> f64 {
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}
