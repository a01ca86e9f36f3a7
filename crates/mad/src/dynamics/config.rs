//! ρ's settings: [`DynamicsConfig`], its presets and the choices it names.

use crate::embedding::loss::Reduction;
use crate::error::{MadError, Result};
use crate::nn::{Activation, AdamConfig, AdamKind, BranchNetConfig, Init, MlpConfig};
use crate::run::Schedule;
use serde::{Deserialize, Serialize};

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

crate::named!(DynamicsPreset, "dynamics preset", {
    Paper => "paper": "the paper: 10 000 steps of 512 transitions",
    Quick => "quick": "1 000 steps of 256, for the demo and tests",
    Authors => "authors": "the authors' code: their branch ends, head, init, loss and pair epochs",
});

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

    /// The settings of `preset` with `overrides` over them, checked; an invalid setting is
    /// named by the override that gave it ([`crate::settings::resolve`]).
    pub fn resolve(preset: DynamicsPreset, overrides: &crate::settings::Overrides) -> Result<Self> {
        crate::settings::resolve(&Self::preset(preset), overrides, Self::validate)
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
        self.schedule.validate_training()?;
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
