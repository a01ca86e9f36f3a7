//! The latent transition model ρ(φ(s), a) ≈ φ(s′) (Steccanella & Jonsson 2022, Sec.
//! "Learning Transition Models"), trained on the same trajectories with φ frozen.
//!
//! Architecture (the paper's appendix): a z-branch 128-128 over φ(s), an action branch
//! 128-128 over the action, and a joint head 128-128 → d over their concatenation,
//! SELU throughout. The output is either the next embedding itself (`direct`) or the step
//! taken in latent space, `z′ = z + f(z, a)` (`residual`, the default and the authors'
//! code): one action moves the state by at most one unit of MAD, so the displacement is
//! a small, well-scaled target, while the direct form must reproduce all of z through
//! the network. Loss: mean squared error; AdamW, lr 5e-4, batch 512, 10 000 steps.
//!
//! **The authors' recipe** ([`DynamicsPreset::Authors`], from `Problem_formulation/Models.py`
//! and `train_action.py` of their code): both branches end in a linear layer as wide as
//! the embedding (a → 128 → 128 → 64 and z → 128 → 128 → 64), the head is 128 → 128 → 64,
//! Kaiming-normal SELU weights with a linear gain on each output layer, AdamW without
//! weight decay and with amsgrad, batches of 128, the squared error *summed* over the
//! batch, and transitions drawn as their loader draws them: epochs over every pair
//! (s_i, s_j), i < j, of every trajectory, each pair giving its first transition, so a
//! transition is drawn in proportion to the number of states after it
//! ([`TransitionSampling::PairEpochs`]); the run ends with the epoch in which the step
//! budget is passed.
//!
//! Metrics: training loss, and on held-out trajectories the one-step error and the error
//! after an open-loop rollout of [`DynamicsConfig::eval_horizon`] steps, both as the mean
//! squared error per latent dimension. The paper trains on all samples, so the `paper`
//! preset holds nothing out (and reports no held-out error); the `quick` preset holds out
//! a seeded 10 % of the trajectories (`docs/deviations.md`).
//!
//! **Actions** ([`ActionInput`]). The action branch reads a one-hot vector over a discrete
//! action space (a discretized Box included), or, for a Box action space, the raw action
//! vector itself, as the authors' code fed Pendulum's torque to ρ. Plan-Dist needs a finite
//! set of actions to sample from, so a Box model also stores its planning candidates: an
//! even grid of [`DynamicsConfig::planning_bins`] values per dimension, for Pendulum the
//! authors' 11 torques −2, −1.6, …, 2 ([`candidate_grid`]). Either way the planner indexes
//! actions `0..n_actions`.

mod actions;
mod config;
mod eval;
mod model;
mod train;

pub use actions::{action_grid, candidate_grid, ActionInput};
pub use config::{
    BranchEnd, DynamicsConfig, DynamicsOutput, DynamicsPreset, TransitionSampling, MAX_CANDIDATES,
};
pub use model::{DynamicsSpec, LatentDynamics, SPEC_FILE, WEIGHTS_FILE};
pub use train::{planned_steps, train, DynamicsMetrics, DynamicsSummary};
