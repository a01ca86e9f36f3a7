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

use crate::data::{Actions, Dataset};
use crate::embedding::loss::Reduction;
use crate::embedding::Embedding;
use crate::error::{MadError, Result};
use crate::nn::loss::mse;
use crate::nn::{
    split_even, Activation, Adam, AdamConfig, AdamKind, BranchNet, BranchNetConfig, DataParallel,
    FrozenBranchNet, Init, InputGrad, Matrix, MlpConfig,
};
use crate::run::checkpoint::{self, take_rng, write_config, Checkpoint, LoopState};
use crate::run::{MetricsLog, MetricsRow, RunDir, Schedule};
use crate::seed::{epoch_stream, stream, Stream};
use mad_envs::{Rng, Space, SpaceSample};
use rand::seq::SliceRandom;
use rand::{Rng as _, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// How ρ's output becomes the next embedding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DynamicsOutput {
    /// z′ = f(z, a).
    Direct,
    /// z′ = z + f(z, a) (the default; see the module docs).
    Residual,
}

/// How each branch of ρ ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BranchEnd {
    /// In its last hidden layer's activation (the paper's appendix).
    #[default]
    Activation,
    /// In a linear layer as wide as the embedding (the authors' code: `l3_z`, `l3_a`).
    Linear,
}

/// How training transitions are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TransitionSampling {
    /// Every transition of a batch uniformly, with replacement (ours: the paper does not
    /// say).
    #[default]
    Uniform,
    /// The authors' loader (`dataset_w_c` in a shuffled `DataLoader`): each epoch is a
    /// random order of every pair (s_i, s_j), i < j, of every training trajectory, and a
    /// pair contributes its first transition (s_i, a_i, s_{i+1}); so transition i of a
    /// trajectory of n states appears n − 1 − i times an epoch, drawn without replacement.
    /// An epoch's last batch holds what is left (it may be short), and training ends at
    /// the end of the epoch in which `schedule.steps` is passed (`if a_n_steps >
    /// max_n_steps_action_mod: break` at each epoch's start).
    PairEpochs,
}

/// Named settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DynamicsPreset {
    /// The paper: 10 000 steps of 512 transitions.
    Paper,
    /// 1 000 steps of 256, for the demo and tests.
    Quick,
    /// The authors' code (see the module docs): linear branch ends, a 128-wide head,
    /// their init, AdamW without weight decay with amsgrad, 128 transitions a step drawn
    /// through every pair, the summed squared error, and the epoch that passes 10 000 steps
    /// finished.
    Authors,
}

/// Everything that defines a dynamics run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsConfig {
    /// Hidden widths of the z-branch (appendix: 128, 128).
    pub z_hidden: Vec<usize>,
    /// Hidden widths of the action branch (appendix: 128, 128).
    pub action_hidden: Vec<usize>,
    /// Hidden widths of the joint head (appendix: 128, 128).
    pub head_hidden: Vec<usize>,
    /// Activation (appendix: SELU).
    pub activation: Activation,
    /// How each branch ends (appendix: in its activation; the authors' code: a linear
    /// layer as wide as the embedding). Files without it read as the appendix.
    #[serde(default)]
    pub branch_end: BranchEnd,
    /// Weight initialization (ours: PyTorch's default; the authors': Kaiming-normal SELU
    /// with a linear gain on each output layer). Files without it read as PyTorch's.
    #[serde(default = "default_init")]
    pub init: Init,
    /// Direct or residual output.
    pub output: DynamicsOutput,
    /// Optimizer (paper: AdamW, lr 5e-4).
    pub optimizer: AdamConfig,
    /// Transitions per step (paper: 512).
    pub batch_size: usize,
    /// Mean (ours) or sum (the authors' code) of the squared errors over the batch and the
    /// latent dimensions. Files without it read as the mean.
    #[serde(default = "default_reduction")]
    pub reduction: Reduction,
    /// How transitions are drawn (ours: uniformly). Files without it read as uniform.
    #[serde(default)]
    pub sampling: TransitionSampling,
    /// Fraction of trajectories held out for the prediction metrics (paper: 0, every
    /// sample is trained on).
    pub holdout_fraction: f64,
    /// Rollout length of the H-step metric.
    pub eval_horizon: usize,
    /// Steps (paper: 10 000), logging, checkpoints, threads.
    pub schedule: Schedule,
    /// Planning candidates per dimension of a Box action space, evenly spaced from its
    /// low to its high bound (the authors planned over 11 torques on Pendulum, −2 to 2 by
    /// 0.4); at most [`MAX_CANDIDATES`] in all. Discrete action spaces ignore it.
    #[serde(default = "default_planning_bins")]
    pub planning_bins: usize,
}

/// The authors' 11 Pendulum torques; the default of [`DynamicsConfig::planning_bins`]
/// (also for configs written before it existed).
fn default_planning_bins() -> usize {
    11
}

/// What configs written before [`DynamicsConfig::init`] existed used.
fn default_init() -> Init {
    Init::PytorchDefault
}

/// What configs written before [`DynamicsConfig::reduction`] existed used.
fn default_reduction() -> Reduction {
    Reduction::Mean
}

/// The most candidate actions a Box model plans over: the planner's tables hold one row
/// per candidate, and a grid over many dimensions grows as `bins^D`.
pub const MAX_CANDIDATES: usize = 4096;

impl DynamicsConfig {
    /// The settings of `preset`.
    pub fn preset(preset: DynamicsPreset) -> Self {
        let paper = DynamicsConfig {
            z_hidden: vec![128, 128],
            action_hidden: vec![128, 128],
            head_hidden: vec![128, 128],
            activation: Activation::Selu,
            branch_end: BranchEnd::Activation,
            init: Init::PytorchDefault,
            output: DynamicsOutput::Residual,
            optimizer: AdamConfig {
                kind: AdamKind::AdamW,
                lr: 5e-4,
                betas: (0.9, 0.999),
                eps: 1e-8,
                weight_decay: 0.01,
                amsgrad: false,
            },
            batch_size: 512,
            reduction: Reduction::Mean,
            sampling: TransitionSampling::Uniform,
            holdout_fraction: 0.0,
            eval_horizon: 5,
            schedule: Schedule {
                steps: 10_000,
                log_every: 100,
                checkpoint_every: Some(1_000),
                threads: 2,
            },
            planning_bins: default_planning_bins(),
        };
        match preset {
            DynamicsPreset::Paper => paper,
            DynamicsPreset::Authors => DynamicsConfig {
                head_hidden: vec![128],
                branch_end: BranchEnd::Linear,
                init: Init::KaimingSeluLinearOutput,
                optimizer: AdamConfig {
                    weight_decay: 0.0,
                    amsgrad: true,
                    ..paper.optimizer
                },
                batch_size: 128,
                reduction: Reduction::Sum,
                sampling: TransitionSampling::PairEpochs,
                ..paper
            },
            DynamicsPreset::Quick => DynamicsConfig {
                batch_size: 256,
                holdout_fraction: 0.1,
                schedule: Schedule {
                    steps: 1_000,
                    log_every: 50,
                    checkpoint_every: Some(500),
                    threads: 2,
                },
                ..paper
            },
        }
    }

    /// Check every setting, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        for (name, hidden) in [
            ("z_hidden", &self.z_hidden),
            ("action_hidden", &self.action_hidden),
            ("head_hidden", &self.head_hidden),
        ] {
            crate::limits::check_widths(name, hidden, false)?;
        }
        if self.eval_horizon == 0 {
            return Err(MadError::setting("eval_horizon", "must be at least 1"));
        }
        if !(0.0..1.0).contains(&self.holdout_fraction) {
            return Err(MadError::setting(
                "holdout_fraction",
                format!("must lie in [0, 1), got {}", self.holdout_fraction),
            ));
        }
        if self.planning_bins < 2 {
            return Err(MadError::setting(
                "planning_bins",
                format!(
                    "needs at least 2 values per action dimension (its bounds), got {}",
                    self.planning_bins
                ),
            ));
        }
        self.schedule.validate()?;
        self.schedule
            .validate_batch("batch_size", self.batch_size)?;
        self.optimizer
            .validate()
            .map_err(|e| MadError::from_nn("optimizer", e))
    }

    /// The network for embeddings of width `d` and action inputs of width `action_width`
    /// ([`ActionInput::width`]: the number of discrete actions, or a Box action's size).
    pub fn network(&self, d: usize, action_width: usize) -> BranchNetConfig {
        let mlp = |sizes: Vec<usize>, out: Activation, prefix: &str| MlpConfig {
            sizes,
            hidden_activation: self.activation,
            output_activation: out,
            bias: true,
            init: self.init,
            name_prefix: prefix.into(),
        };
        let chain = |first: usize, hidden: &[usize], last: Option<usize>| {
            let mut v = vec![first];
            v.extend(hidden);
            v.extend(last);
            v
        };
        // A branch ends in its activation, or in a linear layer of width d.
        let (branch_out, branch_act) = match self.branch_end {
            BranchEnd::Activation => (None, self.activation),
            BranchEnd::Linear => (Some(d), Activation::Identity),
        };
        let (zl, al) = match branch_out {
            Some(w) => (w, w),
            None => (
                *self.z_hidden.last().expect("validated"),
                *self.action_hidden.last().expect("validated"),
            ),
        };
        BranchNetConfig {
            left: mlp(chain(d, &self.z_hidden, branch_out), branch_act, "z_"),
            right: mlp(
                chain(action_width, &self.action_hidden, branch_out),
                branch_act,
                "a_",
            ),
            head: mlp(
                chain(zl + al, &self.head_hidden, Some(d)),
                Activation::Identity,
                "out_",
            ),
        }
    }
}

/// What ρ's action branch reads, and so what the planner's action indices `0..n_actions`
/// stand for.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ActionInput {
    /// A one-hot vector over the `n_actions` actions of a discrete (or discretized) space;
    /// every model written before Box actions were supported is of this kind.
    #[default]
    OneHot,
    /// The raw action vector of a Box space, as the authors fed Pendulum's torque to ρ;
    /// the planner chooses among `candidates`.
    Raw {
        /// Values per action (the Box's flat size).
        dim: usize,
        /// The actions Plan-Dist plans over, `n_actions` rows of `dim` values each.
        candidates: Vec<Vec<f32>>,
    },
}

impl ActionInput {
    /// Whether this is [`ActionInput::OneHot`] (which `dynamics.json` leaves out, so a
    /// discrete model's spec reads as it did before raw actions existed).
    pub fn is_one_hot(&self) -> bool {
        matches!(self, ActionInput::OneHot)
    }

    /// Width of one row of the action branch's input, with `n_actions` actions.
    pub fn width(&self, n_actions: usize) -> usize {
        match self {
            ActionInput::OneHot => n_actions,
            ActionInput::Raw { dim, .. } => *dim,
        }
    }

    /// The action branch's input for every planning action, one row each: the identity
    /// for one-hot actions, the candidates for raw ones.
    pub fn planning_inputs(&self, n_actions: usize) -> Matrix<f32> {
        match self {
            ActionInput::OneHot => one_hot(n_actions),
            ActionInput::Raw { dim, candidates } => {
                Matrix::from_vec(candidates.len(), *dim, candidates.concat())
            }
        }
    }

    /// Check the raw candidates against `n_actions`, naming the field that is wrong.
    fn validate(&self, n_actions: usize) -> std::result::Result<(), String> {
        let ActionInput::Raw { dim, candidates } = self else {
            return Ok(());
        };
        if *dim == 0 {
            return Err("action_input.dim must be at least 1".into());
        }
        if candidates.is_empty() || candidates.len() > MAX_CANDIDATES {
            return Err(format!(
                "action_input.candidates holds {} actions; the planner needs 1 to {MAX_CANDIDATES}",
                candidates.len()
            ));
        }
        if candidates.len() != n_actions {
            return Err(format!(
                "n_actions is {n_actions} but action_input.candidates holds {} actions",
                candidates.len()
            ));
        }
        for (k, c) in candidates.iter().enumerate() {
            if c.len() != *dim {
                return Err(format!(
                    "action_input.candidates[{k}] has {} values, but action_input.dim is {dim}",
                    c.len()
                ));
            }
            if let Some(v) = c.iter().find(|v| !v.is_finite()) {
                return Err(format!(
                    "action_input.candidates[{k}] holds {v} (candidates must be finite)"
                ));
            }
        }
        Ok(())
    }
}

/// Plan-Dist's candidate actions for a Box action space: `bins` evenly spaced values from
/// each dimension's low to its high bound, every combination of them, the last dimension
/// varying fastest. For Pendulum's torque in [−2, 2] and 11 bins these are the authors'
/// −2, −1.6, …, 2. Value k is `low + k/(bins − 1)·(high − low)`, computed in f64 and
/// rounded once as [`mad_envs::Discretized`] does (so the grid is the action table of a
/// discretized env with as many bins), which makes each the f32 nearest the exact grid
/// point: −0.8 is `-0.8f32`, not the `-0.79999995` of f32 arithmetic.
///
/// # Errors
/// If `space` is not a Box with finite bounds, `bins < 2`, or the grid would hold more
/// than [`MAX_CANDIDATES`] actions.
pub fn candidate_grid(space: &Space, bins: usize) -> Result<Vec<Vec<f32>>> {
    let Space::Box { low, high, .. } = space else {
        return Err(MadError::input(
            "the action space",
            format!("{space} is not a box; discrete actions need no candidate grid"),
        ));
    };
    if bins < 2 {
        return Err(MadError::setting(
            "planning_bins",
            format!("needs at least 2 values per action dimension, got {bins}"),
        ));
    }
    if let Some(i) = (0..low.len()).find(|&i| !(low[i].is_finite() && high[i].is_finite())) {
        return Err(MadError::input(
            "the action space",
            format!(
                "dimension {i} of {space} is unbounded ([{}, {}]); planning candidates need finite bounds",
                low[i], high[i]
            ),
        ));
    }
    let total = u32::try_from(low.len())
        .ok()
        .and_then(|dim| bins.checked_pow(dim))
        .filter(|&t| t <= MAX_CANDIDATES)
        .ok_or_else(|| {
            MadError::setting(
                "planning_bins",
                format!(
                    "{bins} values in each of the {} action dimensions make more than {MAX_CANDIDATES} candidates; lower it",
                    low.len()
                ),
            )
        })?;
    let value = |i: usize, k: usize| {
        let (l, h) = (f64::from(low[i]), f64::from(high[i]));
        (l + k as f64 / (bins - 1) as f64 * (h - l)) as f32
    };
    Ok((0..total)
        .map(|code| {
            // Decode `code` in base `bins`, the last dimension as the lowest digit.
            let mut rest = code;
            let mut c = vec![0.0; low.len()];
            for (i, v) in c.iter_mut().enumerate().rev() {
                *v = value(i, rest % bins);
                rest /= bins;
            }
            c
        })
        .collect())
}

/// What a trained model needs to be used: `dynamics.json` beside its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsSpec {
    /// The env of the data.
    pub env_id: String,
    /// Embedding width.
    pub latent_dim: usize,
    /// Number of actions the planner chooses among: the discrete actions, or the raw
    /// candidates.
    pub n_actions: usize,
    /// Bins per dimension when the env's Box actions were discretized.
    pub action_bins: Option<usize>,
    /// What the action branch reads (`action_input`; absent for one-hot actions, as in
    /// every spec written before raw actions existed).
    #[serde(default, skip_serializing_if = "ActionInput::is_one_hot")]
    pub action_input: ActionInput,
    /// The network.
    pub network: BranchNetConfig,
    /// Direct or residual.
    pub output: DynamicsOutput,
}

impl DynamicsSpec {
    /// Check that the spec describes one usable network, naming the field that does not.
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.network
            .validate()
            .map_err(|e| format!("network: {e}"))?;
        let (z_in, a_in) = (self.network.left.sizes[0], self.network.right.sizes[0]);
        let out = *self.network.head.sizes.last().expect("validated sizes");
        if z_in != self.latent_dim || out != self.latent_dim {
            return Err(format!(
                "latent_dim is {} but the network maps {z_in} to {out} dimensions",
                self.latent_dim
            ));
        }
        if self.n_actions == 0 {
            return Err("n_actions must be at least 1".into());
        }
        self.action_input.validate(self.n_actions)?;
        match &self.action_input {
            ActionInput::OneHot if a_in != self.n_actions => {
                return Err(format!(
                    "n_actions is {} but the action branch takes {a_in} inputs",
                    self.n_actions
                ));
            }
            ActionInput::Raw { dim, .. } if a_in != *dim => {
                return Err(format!(
                    "action_input.dim is {dim} but the action branch takes {a_in} inputs"
                ));
            }
            ActionInput::Raw { .. } if self.action_bins.is_some() => {
                return Err(
                    "action_bins is set, but a discretized env has discrete actions, not raw ones"
                        .into(),
                );
            }
            _ => {}
        }
        if self.action_bins == Some(0) || self.action_bins == Some(1) {
            return Err("action_bins must be at least 2 (or null)".into());
        }
        Ok(())
    }
}

/// File names of a dynamics directory.
pub const SPEC_FILE: &str = "dynamics.json";
/// The weights.
pub const WEIGHTS_FILE: &str = "weights.safetensors";

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DynamicsMetrics {
    /// Steps done.
    pub step: usize,
    /// Mean training MSE over the logging interval.
    #[serde(rename = "train/loss")]
    pub loss: f64,
    /// Held-out one-step MSE per latent dimension (absent without a holdout).
    #[serde(rename = "eval/one_step_mse")]
    pub one_step_mse: Option<f64>,
    /// Held-out H-step MSE per latent dimension (absent without a holdout).
    #[serde(rename = "eval/h_step_mse")]
    pub h_step_mse: Option<f64>,
}

impl MetricsRow for DynamicsMetrics {
    fn step(&self) -> usize {
        self.step
    }
}

/// A trained latent dynamics model, frozen for planning.
#[derive(Debug, Clone)]
pub struct LatentDynamics {
    /// How it was built.
    pub spec: DynamicsSpec,
    net: FrozenBranchNet<f32>,
    out: Matrix<f32>,
}

fn one_hot(n: usize) -> Matrix<f32> {
    Matrix::from_vec(
        n,
        n,
        (0..n * n)
            .map(|i| if i % (n + 1) == 0 { 1.0 } else { 0.0 })
            .collect(),
    )
}

impl LatentDynamics {
    /// Freeze a trained network, its action branch evaluated once for every planning
    /// action ([`ActionInput::planning_inputs`]).
    pub fn new(spec: DynamicsSpec, net: &BranchNet<f32>) -> Self {
        let frozen = FrozenBranchNet::new(net, &spec.action_input.planning_inputs(spec.n_actions));
        LatentDynamics {
            spec,
            net: frozen,
            out: Matrix::default(),
        }
    }

    /// The env action that planning action `k` stands for: the discrete action `k`, or
    /// the `k`-th raw candidate.
    pub fn action(&self, k: usize) -> SpaceSample {
        match &self.spec.action_input {
            ActionInput::OneHot => SpaceSample::Discrete(k),
            ActionInput::Raw { candidates, .. } => SpaceSample::Continuous(candidates[k].clone()),
        }
    }

    /// Check that the model's actions are actions of an env with this action space: as
    /// many discrete actions, or Box actions of the same size that hold every candidate.
    pub fn check_action_space(&self, space: &Space) -> Result<()> {
        let mismatch =
            |reason: String| MadError::mismatch("the dynamics model and the env", reason);
        match (&self.spec.action_input, space) {
            (ActionInput::OneHot, Space::Discrete { n }) if *n == self.spec.n_actions => Ok(()),
            (ActionInput::OneHot, _) => Err(mismatch(format!(
                "the dynamics model knows {} discrete actions but the env's action space is {space}",
                self.spec.n_actions
            ))),
            (ActionInput::Raw { dim, candidates }, Space::Box { .. }) if space.flat_dim() == *dim => {
                match candidates.iter().position(|c| !space.contains(c)) {
                    None => Ok(()),
                    Some(k) => Err(mismatch(format!(
                        "planning candidate {k} ({:?}) lies outside the env's action space {space}",
                        candidates[k]
                    ))),
                }
            }
            (ActionInput::Raw { dim, .. }, _) => Err(mismatch(format!(
                "the dynamics model takes actions of {dim} values but the env's action space is {space}"
            ))),
        }
    }

    /// Load a directory written by [`train`].
    pub fn load(dir: &Path) -> Result<Self> {
        let spec: DynamicsSpec = crate::io::read_model_spec(dir, SPEC_FILE, "dynamics")?;
        spec.validate()
            .map_err(|reason| MadError::bad_file(dir.join(SPEC_FILE), reason))?;
        let net = crate::io::load_network(
            &dir.join(WEIGHTS_FILE),
            &spec.network.tensor_shapes(),
            || BranchNet::<f32>::new(&spec.network, &mut Rng::seed_from_u64(0)),
        )?;
        Ok(LatentDynamics::new(spec, &net))
    }

    /// Next embeddings of `parents[parent_idx[r]]` under `actions[r]`, computing the
    /// action-independent part once per parent row.
    pub fn step_tree(
        &mut self,
        parents: &Matrix<f32>,
        parent_idx: &[usize],
        actions: &[usize],
    ) -> &Matrix<f32> {
        self.raw_step_tree(parents, parent_idx, actions);
        if self.spec.output == DynamicsOutput::Residual {
            for (r, &p) in parent_idx.iter().enumerate() {
                for (o, &z) in self.out.row_mut(r).iter_mut().zip(parents.row(p)) {
                    *o += z;
                }
            }
        }
        &self.out
    }

    /// The network's output f(z, a) alone, as [`LatentDynamics::step_tree`] computes it
    /// before the residual z is added (the predicted step of a residual model; a direct
    /// model's next embedding). The authors' code fed this back as the next latent
    /// ([`crate::planner::Selection::AuthorsCode`]).
    pub fn raw_step_tree(
        &mut self,
        parents: &Matrix<f32>,
        parent_idx: &[usize],
        actions: &[usize],
    ) -> &Matrix<f32> {
        let f = self.net.forward_tree(parents, parent_idx, actions);
        self.out.copy_from(f);
        &self.out
    }

    /// Next embeddings for rows `z` under planning actions `actions` (one per row).
    pub fn step(&mut self, z: &Matrix<f32>, actions: &[usize]) -> &Matrix<f32> {
        let f = self.net.forward(z, actions);
        self.out.copy_from(f);
        if self.spec.output == DynamicsOutput::Residual {
            add_residual(&mut self.out, z);
        }
        &self.out
    }
}

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct DynamicsSummary {
    /// The trained model.
    pub model: LatentDynamics,
    /// Last logged training loss.
    pub final_loss: f64,
    /// Held-out one-step error (absent without a holdout).
    pub one_step_mse: Option<f64>,
    /// Held-out H-step error (absent without a holdout or long enough trajectories).
    pub h_step_mse: Option<f64>,
    /// Step resumed from.
    pub resumed_from: usize,
    /// Steps trained in all ([`planned_steps`]).
    pub steps: usize,
}

/// `pred += z`: the residual form's next embedding from its predicted step.
fn add_residual(pred: &mut Matrix<f32>, z: &Matrix<f32>) {
    for (p, &zi) in pred.as_mut_slice().iter_mut().zip(z.as_slice()) {
        *p += zi;
    }
}

/// How ρ reads the dataset's actions, checked against its action space: the spec's
/// [`ActionInput`] and the number of planning actions (a raw model's candidates come
/// from [`candidate_grid`] over the action space with `planning_bins` per dimension).
fn action_input_for(dataset: &Dataset, planning_bins: usize) -> Result<(ActionInput, usize)> {
    let bad =
        |reason: String| MadError::input(format!("the {} dataset", dataset.meta.env_id), reason);
    let space = &dataset.meta.action_space;
    match (dataset.actions(), space) {
        (Actions::Discrete(a), Space::Discrete { n }) => {
            if let Some(r) = a
                .iter()
                .position(|&x| usize::try_from(x).map_or(true, |x| x >= *n))
            {
                return Err(bad(format!("action row {r} is {}, outside {space}", a[r])));
            }
            Ok((ActionInput::OneHot, *n))
        }
        (Actions::Continuous { dim, values }, Space::Box { .. }) => {
            if *dim == 0 || *dim != space.flat_dim() {
                return Err(bad(format!(
                    "has actions of {dim} values, but its action space {space} has {}",
                    space.flat_dim()
                )));
            }
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "action row {}, column {} is {} (actions must be finite)",
                    i / dim,
                    i % dim,
                    values[i]
                )));
            }
            let candidates = candidate_grid(space, planning_bins)?;
            let n_actions = candidates.len();
            Ok((
                ActionInput::Raw {
                    dim: *dim,
                    candidates,
                },
                n_actions,
            ))
        }
        (Actions::Discrete(_), _) => Err(bad(format!(
            "has discrete actions, but its action space is {space}"
        ))),
        (Actions::Continuous { dim, .. }, _) => Err(bad(format!(
            "has actions of {dim} values, but its action space is {space}"
        ))),
    }
}

/// Write the action branch's input for dataset row `row` into `out`: the one-hot row of a
/// discrete action, or the raw action vector.
fn write_action_input(actions: &Actions, row: usize, out: &mut [f32]) {
    match actions {
        Actions::Discrete(a) => {
            out.fill(0.0);
            out[a[row] as usize] = 1.0;
        }
        Actions::Continuous { dim, values } => {
            out.copy_from_slice(&values[row * dim..(row + 1) * dim]);
        }
    }
}

/// The action branch's input for dataset rows `rows`, one row each, `width` wide.
fn action_inputs(actions: &Actions, rows: &[usize], width: usize) -> Matrix<f32> {
    let mut m = Matrix::zeros(rows.len(), width);
    for (j, &r) in rows.iter().enumerate() {
        write_action_input(actions, r, m.row_mut(j));
    }
    m
}

/// Transitions (row t → t + 1) of the given trajectories.
fn transitions(dataset: &Dataset, trajectories: &[usize]) -> Vec<usize> {
    trajectories
        .iter()
        .flat_map(|&k| {
            let rows = dataset.rows(k);
            rows.start..rows.end - 1
        })
        .collect()
}

struct Worker {
    z: Matrix<f32>,
    a: Matrix<f32>,
    target: Matrix<f32>,
    /// ρ's prediction (reused across steps).
    pred: Matrix<f32>,
    grad: Matrix<f32>,
    scale: f32,
    /// Rows of this step's batch that hold a transition (the rest of a short last batch
    /// of an epoch are masked).
    valid: usize,
}

/// `Σ (pred − target)²` over the first `valid` rows; `grad` = `2 (pred − target) · norm`
/// there and 0 on the masked rows below them.
fn masked_squared_error(
    pred: &Matrix<f32>,
    target: &Matrix<f32>,
    valid: usize,
    norm: f32,
    grad: &mut Matrix<f32>,
) -> f64 {
    grad.reshape(pred.rows(), pred.cols());
    grad.as_mut_slice().fill(0.0);
    let mut squares = 0.0;
    for r in 0..valid {
        for ((g, &p), &t) in grad
            .row_mut(r)
            .iter_mut()
            .zip(pred.row(r))
            .zip(target.row(r))
        {
            let e = p - t;
            squares += f64::from(e * e);
            *g = 2.0 * e * norm;
        }
    }
    squares
}

/// The seeded split of a dataset's trajectories into held-out and trained ones (the
/// prediction metrics' holdout).
fn split_trajectories(
    dataset: &Dataset,
    holdout_fraction: f64,
    seed: u64,
) -> (Vec<usize>, Vec<usize>) {
    let mut split_rng = stream(seed, Stream::Eval);
    let mut order: Vec<usize> = (0..dataset.n_trajectories()).collect();
    order.shuffle(&mut split_rng);
    let n_hold = ((dataset.n_trajectories() as f64 * holdout_fraction).round() as usize)
        .min(dataset.n_trajectories().saturating_sub(1));
    let trained = order.split_off(n_hold);
    (order, trained)
}

/// The steps a run of `config` on `dataset` with master seed `seed` takes:
/// `schedule.steps`, or with [`TransitionSampling::PairEpochs`] as many as finish the
/// epoch in which they are passed.
pub fn planned_steps(dataset: &Dataset, config: &DynamicsConfig, seed: u64) -> usize {
    match config.sampling {
        TransitionSampling::Uniform => config.schedule.steps,
        TransitionSampling::PairEpochs => {
            let (_, trained) = split_trajectories(dataset, config.holdout_fraction, seed);
            PairCounts::new(dataset, &trained).total_steps(config.schedule.steps, config.batch_size)
        }
    }
}

/// The transitions of [`TransitionSampling::PairEpochs`]: every transition row of the
/// trained trajectories with the number of pairs (s_i, s_j), i < j, it starts, n − 1 − i
/// for the i-th of a trajectory of n states.
struct PairCounts {
    rows: Vec<usize>,
    counts: Vec<u64>,
    /// Σ counts: the pairs of an epoch.
    total: u64,
}

impl PairCounts {
    fn new(dataset: &Dataset, trajectories: &[usize]) -> Self {
        let (mut rows, mut counts) = (Vec::new(), Vec::new());
        for &k in trajectories {
            let r = dataset.rows(k);
            for row in r.start..r.end - 1 {
                rows.push(row);
                counts.push((r.end - 1 - row) as u64);
            }
        }
        let total = counts.iter().sum();
        PairCounts {
            rows,
            counts,
            total,
        }
    }

    /// Steps of one epoch of batches of `batch` pairs (the last one may be short).
    fn steps_per_epoch(&self, batch: usize) -> usize {
        usize::try_from(self.total.div_ceil(batch as u64)).unwrap_or(usize::MAX)
    }

    /// The authors' stop: whole epochs, until the step count exceeds `steps`.
    fn total_steps(&self, steps: usize, batch: usize) -> usize {
        let per_epoch = self.steps_per_epoch(batch).max(1);
        per_epoch.saturating_mul(steps / per_epoch + 1)
    }

    /// Epoch `index`, from its first pair.
    fn epoch(&self, seed: u64, index: u64) -> PairEpoch {
        PairEpoch::new(
            &self.counts,
            self.total,
            index,
            epoch_stream(seed, Stream::Buffer, index),
        )
    }

    /// The epoch a run resuming after `step` steps is in, with the pairs of its steps
    /// before `step` drawn again (an epoch's draws depend on nothing but its index).
    fn epoch_at(&self, seed: u64, step: usize, batch: usize) -> PairEpoch {
        let per_epoch = self.steps_per_epoch(batch).max(1);
        let mut e = self.epoch(seed, (step / per_epoch) as u64);
        for _ in 0..(step % per_epoch) * batch {
            e.draw();
        }
        e
    }
}

/// One epoch of pair draws: transitions drawn without replacement from the multiset in
/// which transition t appears `counts[t]` times, which is a uniformly random order of the
/// epoch's pairs. A Fenwick tree over the counts left makes each draw O(log n) with exact
/// integer sums.
struct PairEpoch {
    index: u64,
    /// Fenwick tree (1-based) over the counts left.
    tree: Vec<u64>,
    remaining: u64,
    rng: Rng,
}

impl PairEpoch {
    fn new(counts: &[u64], total: u64, index: u64, rng: Rng) -> Self {
        let n = counts.len();
        let mut tree = vec![0u64; n + 1];
        for i in 1..=n {
            tree[i] += counts[i - 1];
            let parent = i + (i & i.wrapping_neg());
            if parent <= n {
                tree[parent] += tree[i];
            }
        }
        PairEpoch {
            index,
            tree,
            remaining: total,
            rng,
        }
    }

    /// The index of the next transition, or `None` once the epoch is over.
    fn draw(&mut self) -> Option<usize> {
        if self.remaining == 0 {
            return None;
        }
        let n = self.tree.len() - 1;
        let mut rest = self.rng.random_range(0..self.remaining);
        // The leaf whose prefix sum first exceeds `rest`.
        let mut pos = 0;
        let mut step = 1usize << (usize::BITS - 1 - n.leading_zeros());
        while step > 0 {
            if pos + step <= n && self.tree[pos + step] <= rest {
                pos += step;
                rest -= self.tree[pos];
            }
            step >>= 1;
        }
        let mut i = pos + 1;
        while i <= n {
            self.tree[i] -= 1;
            i += i & i.wrapping_neg();
        }
        self.remaining -= 1;
        Some(pos)
    }

    /// Fill `batch` with the dataset rows of the next transitions; how many there were
    /// (fewer than `batch.len()` at the epoch's end).
    fn fill(&mut self, rows: &[usize], batch: &mut [usize]) -> usize {
        let mut n = 0;
        while n < batch.len() {
            match self.draw() {
                Some(t) => batch[n] = rows[t],
                None => break,
            }
            n += 1;
        }
        n
    }
}

/// Train ρ on `dataset` with the frozen `embedding`, into `run`.
#[allow(clippy::too_many_lines)]
pub fn train(
    dataset: &Dataset,
    embedding: &mut Embedding,
    config: &DynamicsConfig,
    seed: u64,
    run: RunDir,
    mut on_progress: impl FnMut(usize, f64),
) -> Result<DynamicsSummary> {
    config.validate()?;
    let schedule = config.schedule;
    if embedding.spec.env_id != dataset.meta.env_id {
        return Err(MadError::mismatch(
            "the embedding and the dataset",
            format!(
                "the embedding was trained on {} data but the dataset is {}; use an embedding of the same env",
                embedding.spec.env_id, dataset.meta.env_id
            ),
        ));
    }
    // One-hot discrete actions, or raw Box actions with a grid of planning candidates.
    let (action_input, n_actions) = action_input_for(dataset, config.planning_bins)?;
    let action_width = action_input.width(n_actions);

    // Encode every observation once: φ is frozen.
    let codes = embedding.encode(dataset.observations())?;
    let d = codes.cols();

    let (held, trained) = split_trajectories(dataset, config.holdout_fraction, seed);
    let train_rows = transitions(dataset, &trained);
    let held_rows = transitions(dataset, &held);
    if train_rows.is_empty() {
        return Err(MadError::input(
            "the dataset",
            "has no transitions to train on",
        ));
    }
    let pairs = match config.sampling {
        TransitionSampling::Uniform => None,
        TransitionSampling::PairEpochs => Some(PairCounts::new(dataset, &trained)),
    };
    let total_steps = pairs.as_ref().map_or(schedule.steps, |p| {
        p.total_steps(schedule.steps, config.batch_size)
    });

    let spec = DynamicsSpec {
        env_id: dataset.meta.env_id.clone(),
        latent_dim: d,
        n_actions,
        action_bins: dataset.meta.action_bins,
        action_input,
        network: config.network(d, action_width),
        output: config.output,
    };
    let mut rng = stream(seed, Stream::Buffer);
    let net = BranchNet::<f32>::new(&spec.network, &mut stream(seed, Stream::Init));
    let mut rho = DataParallel::new(net, schedule.threads);
    let mut optimizer = Adam::<f32>::new(config.optimizer);
    let out_dir = run.path();
    let metrics_path = out_dir.join("metrics.csv");
    let mut metrics = MetricsLog::<DynamicsMetrics>::new(&metrics_path);
    let mut start = 0;
    if run.resuming() {
        let (saved, mut state) = checkpoint::resume(out_dir, seed, config)?;
        saved.load_module("rho", &mut rho.master)?;
        saved.load_optimizer("rho", &mut optimizer, &rho.master)?;
        rng = take_rng(&mut state, saved.dir(), "buffer")?;
        start = state.step;
        metrics = MetricsLog::resume(&metrics_path, start)?;
    }
    write_config(out_dir, seed, config)?;

    let blocks = split_even(config.batch_size, schedule.threads);
    let mut workers: Vec<Worker> = blocks
        .iter()
        .map(|b| Worker {
            z: Matrix::zeros(b.len(), d),
            a: Matrix::zeros(b.len(), action_width),
            target: Matrix::zeros(b.len(), d),
            pred: Matrix::default(),
            grad: Matrix::zeros(0, 0),
            scale: b.len() as f32 / config.batch_size as f32,
            valid: b.len(),
        })
        .collect();
    let residual = config.output == DynamicsOutput::Residual;
    let (mut interval_loss, mut interval_steps) = (0.0, 0usize);
    let (mut last_loss, mut one_step, mut h_step) = (f64::NAN, None, None);
    let mut batch_rows = vec![0usize; config.batch_size];
    let mut epoch = pairs
        .as_ref()
        .map(|p| p.epoch_at(seed, start, config.batch_size));
    let sum = config.reduction == Reduction::Sum;

    for step in start..total_steps {
        // Sample transitions: uniformly, or the next ones of the epoch over every pair.
        let valid = match (&pairs, &mut epoch) {
            (Some(p), Some(e)) => {
                if e.remaining == 0 {
                    *e = p.epoch(seed, e.index + 1);
                }
                e.fill(&p.rows, &mut batch_rows)
            }
            _ => {
                for r in batch_rows.iter_mut() {
                    *r = train_rows[rng.random_range(0..train_rows.len())];
                }
                config.batch_size
            }
        };
        for (wk, block) in workers.iter_mut().zip(&blocks) {
            wk.valid = valid.saturating_sub(block.start).min(block.len());
            for (j, b) in block.clone().enumerate() {
                // An epoch's short last batch repeats its first row in the unused slots,
                // whose errors are masked out of the loss.
                let row = batch_rows[if b < valid { b } else { 0 }];
                wk.z.row_mut(j).copy_from_slice(codes.row(row));
                wk.target.row_mut(j).copy_from_slice(codes.row(row + 1));
                write_action_input(dataset.actions(), row, wk.a.row_mut(j));
            }
        }

        // Learn: the squared error of ρ(z, a) against z′ (mean or sum over the batch),
        // gradients summed over workers, one AdamW step. Each worker returns its share of
        // the batch's mean squared error, the logged loss whatever the reduction.
        let norm = if sum { 1.0 } else { 1.0 / (valid * d) as f32 };
        let losses = rho.gradients(&mut workers, |net, wk| {
            wk.pred.copy_from(net.forward(&wk.z, &wk.a));
            if residual {
                add_residual(&mut wk.pred, &wk.z);
            }
            if !sum && wk.valid == wk.z.rows() && valid == config.batch_size {
                // The mean over a full batch: the paper preset's arithmetic, unchanged.
                let l = mse(&wk.pred, &wk.target, &mut wk.grad);
                let scale = wk.scale;
                wk.grad.as_mut_slice().iter_mut().for_each(|g| *g *= scale);
                net.backward(&wk.grad, InputGrad::Skip);
                return f64::from(l) * f64::from(scale);
            }
            let squares = masked_squared_error(&wk.pred, &wk.target, wk.valid, norm, &mut wk.grad);
            net.backward(&wk.grad, InputGrad::Skip);
            squares / (valid * d) as f64
        });
        let step_loss = losses.iter().sum::<f64>();
        crate::run::ensure_finite("ρ's loss", step + 1, step_loss, || {
            crate::run::lower_lr_hint("optimizer.lr", config.optimizer.lr)
        })?;
        optimizer.step(&mut rho.master);
        interval_loss += step_loss;
        interval_steps += 1;

        // Log, with held-out prediction errors.
        let done = step + 1;
        if schedule.log_due(done) {
            last_loss = interval_loss / interval_steps as f64;
            (interval_loss, interval_steps) = (0.0, 0);
            (one_step, h_step) = held_out_errors(
                dataset,
                &codes,
                &held_rows,
                &mut rho.master.clone(),
                residual,
                config.eval_horizon,
            );
            metrics.push(DynamicsMetrics {
                step: done,
                loss: last_loss,
                one_step_mse: one_step,
                h_step_mse: h_step,
            });
            on_progress(done, last_loss);
        }
        // A stop waits for the next log step, where the interval's sums are empty, so
        // the resumed run logs the rows an uninterrupted one would.
        let stopping = schedule.log_due(done) && run.stopping(done, total_steps);
        if schedule.checkpoint_due(done) || stopping {
            metrics.save()?;
            let state = LoopState {
                step: done,
                seed,
                config: config.clone(),
                rngs: BTreeMap::from([("buffer".to_string(), rng.clone())]),
            };
            Checkpoint::new()
                .module("rho", &rho.master)
                .optimizer("rho", &optimizer)
                .save(out_dir, done, &state)?;
        }
        if stopping {
            return Err(run.interrupted(done));
        }
    }

    metrics.save()?;
    crate::io::save_weights(&out_dir.join(WEIGHTS_FILE), &rho.master)?;
    crate::io::write_json(&out_dir.join(SPEC_FILE), &spec)?;
    run.finish()?;
    Ok(DynamicsSummary {
        model: LatentDynamics::new(spec, &rho.master),
        final_loss: last_loss,
        one_step_mse: one_step,
        h_step_mse: h_step,
        resumed_from: start,
        steps: total_steps,
    })
}

/// Mean squared error per latent dimension of one-step predictions on `rows`, and of
/// `horizon`-step open-loop rollouts from the rows where the trajectory is long enough
/// (at most 2 000 of each, in a fixed order). The network reads the dataset's own actions
/// (one-hot or raw), so raw models are measured on the actions taken, not on candidates.
fn held_out_errors(
    dataset: &Dataset,
    codes: &Matrix<f32>,
    rows: &[usize],
    net: &mut BranchNet<f32>,
    residual: bool,
    horizon: usize,
) -> (Option<f64>, Option<f64>) {
    if rows.is_empty() {
        return (None, None);
    }
    let d = codes.cols();
    let action_width = net.right.config().sizes[0];
    let take: Vec<usize> = rows
        .iter()
        .step_by(rows.len().div_ceil(2000))
        .copied()
        .collect();
    let gather = |rs: &[usize]| {
        let mut m = Matrix::zeros(rs.len(), d);
        for (j, &r) in rs.iter().enumerate() {
            m.row_mut(j).copy_from_slice(codes.row(r));
        }
        m
    };
    let mse_rows = |pred: &Matrix<f32>, rs: &[usize], offset: usize| -> f64 {
        let mut s = 0.0;
        for (j, &r) in rs.iter().enumerate() {
            for (p, t) in pred.row(j).iter().zip(codes.row(r + offset)) {
                s += f64::from(p - t).powi(2);
            }
        }
        s / (rs.len() * d) as f64
    };
    // ρ's next embeddings of `z` under the actions of dataset rows `rs`.
    let mut predict = |z: &Matrix<f32>, rs: &[usize]| {
        let a = action_inputs(dataset.actions(), rs, action_width);
        let mut next = net.forward(z, &a).clone();
        if residual {
            add_residual(&mut next, z);
        }
        next
    };
    let one = mse_rows(&predict(&gather(&take), &take), &take, 1);
    // Rows whose trajectory has `horizon` more transitions.
    let end_of = |r: usize| {
        let k = dataset.ends().partition_point(|&e| e <= r);
        dataset.ends()[k] - 1
    };
    let starts: Vec<usize> = take
        .iter()
        .copied()
        .filter(|&r| r + horizon <= end_of(r))
        .collect();
    if starts.is_empty() {
        return (Some(one), None);
    }
    let mut z = gather(&starts);
    for h in 0..horizon {
        let rows_h: Vec<usize> = starts.iter().map(|&r| r + h).collect();
        z = predict(&z, &rows_h);
    }
    (Some(one), Some(mse_rows(&z, &starts, horizon)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_epoch_draws_every_pair_once() {
        // Three trajectories of 4, 2 and 6 states: transition i of n states starts
        // n − 1 − i pairs.
        let counts: Vec<u64> = vec![3, 2, 1, 1, 5, 4, 3, 2, 1];
        let total: u64 = counts.iter().sum();
        let mut drawn = vec![0u64; counts.len()];
        let mut epoch = PairEpoch::new(&counts, total, 0, epoch_stream(5, Stream::Buffer, 0));
        while let Some(t) = epoch.draw() {
            drawn[t] += 1;
        }
        assert_eq!(drawn, counts);
        assert_eq!(epoch.draw(), None);
        // Another epoch is another order of the same pairs.
        let order = |index| {
            let mut e = PairEpoch::new(
                &counts,
                total,
                index,
                epoch_stream(5, Stream::Buffer, index),
            );
            std::iter::from_fn(|| e.draw()).collect::<Vec<_>>()
        };
        assert_eq!(order(1), order(1));
        assert_ne!(order(0), order(1));
    }

    #[test]
    fn pair_epochs_end_with_the_epoch_that_passes_the_step_budget() {
        let counts = PairCounts {
            rows: vec![0; 3],
            counts: vec![300, 200, 100],
            total: 600,
        };
        // 600 pairs in batches of 128: 5 steps an epoch, the last of 88 pairs.
        assert_eq!(counts.steps_per_epoch(128), 5);
        // The authors stop at an epoch's start once more than the budget has passed.
        assert_eq!(counts.total_steps(4, 128), 5);
        assert_eq!(counts.total_steps(5, 128), 10);
        assert_eq!(counts.total_steps(9, 128), 10);
        assert_eq!(counts.total_steps(10_000, 128), 10_005);
    }
}
