//! Offline goal-conditioned supervised learning: GCSL and GCSL with a time-varying policy
//! (Ghosh et al. 2021, *Learning to Reach Goals via Iterated Supervised Learning*, ICLR),
//! the paper's baselines for offline goal reaching ("Offline goal-conditioned policy
//! learning", Fig. 3 and 4), trained on the same trajectories as φ and frozen at test time.
//!
//! Each step relabels a batch in hindsight: a trajectory uniformly, then a pair of its
//! time steps `t1 < t2` uniformly; the input is `[s_{t1}, g = s_{t2}]` (GCSL) or
//! `[s_{t1}, g, h]` with the horizon `h = t2 − t1` (GCSL-TVP), the target the action
//! `a_{t1}`, the loss the cross-entropy of the policy's logits (Table 2: FC128-FC128 SELU,
//! Adam lr 5e-4, batch 256, 100 000 steps). A pair with `t1 = t2` is not drawn: no action
//! leads to a goal one already stands on. Continuous actions are relabelled to the nearest
//! point of a grid over the action box (the authors: 41 torques on Pendulum, 125 actions
//! on Sawyer), and the policy acts with that grid's values.
//!
//! At test time the horizon is the episode's remaining steps, `h = max_steps − t`, scaled
//! like the training horizons (by `horizon_scale`, by default the longest trajectory of
//! the dataset; the authors divided by the episode length). Acting samples the softmax
//! (the authors) or takes the argmax ([`Acting`]).
//!
//! Inputs are the observations and goals min-max scaled to [0, 1] with the dataset's
//! range per dimension (the authors scaled GridWorld's coordinates the same way).
//!
//! **OGBench's GCBC** (Park et al. 2025, *OGBench: Benchmarking Offline Goal-Conditioned
//! RL*, ICLR; its `agents/gcbc.py`) is the same relabelling with three settings of its own,
//! the [`Preset::Ogbench`] preset: a Gaussian head of unit variance on raw continuous actions
//! ([`ActionHead::Gaussian`], loss `½‖μ(s, g) − a‖²` averaged over the batch, i.e. its
//! −log π up to a constant; acting with `μ` clipped to the action box, or a unit-variance
//! draw around it), goals drawn as its `actor_p_trajgoal = 1` does ([`GoalSampling::Future`]:
//! a transition uniformly, then its goal uniformly among the states after it in its
//! trajectory), and raw inputs ([`InputScaling::None`]). Its 512-512-512 GELU network is
//! 512-512-512 ReLU here: the engine's activations backpropagate from their outputs, which
//! GELU's cannot (`docs/deviations.md`).

use super::argmax;
use crate::data::{Actions, Dataset};
use crate::error::{MadError, Result};
use crate::nn::loss::{cross_entropy, softmax};
use crate::nn::tensor_file::TensorRef;
use crate::nn::{Activation, Adam, AdamConfig, AdamKind, FrozenMlp, Init, InputGrad, Matrix, Mlp};
use crate::nn::{MlpConfig, Parameters};
use crate::policy::{EpisodeStart, Policy, TrainedActions, TrainedFor};
use crate::run::checkpoint::{self, take_rng, write_config, Checkpoint, LoopState};
use crate::run::{Inputs, LossWatch, MetricsLog, MetricsRow, ResumeAs, RunDir, Schedule};
use crate::seed::{stream, Stream};
use mad_envs::{Rng, Space, SpaceSample};
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The spec file of a GCSL model directory.
pub const SPEC_FILE: &str = "gcsl.json";
/// Its weights.
pub const WEIGHTS_FILE: &str = "weights.safetensors";

/// Which baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// `π(a | s, g)`.
    Gcsl,
    /// `π(a | s, g, h)`, the time-varying policy.
    Tvp,
}

crate::named!(Variant, "GCSL variant", {
    Gcsl => "gcsl": "π(a | s, g)",
    Tvp => "tvp": "π(a | s, g, h), the time-varying policy",
});

/// How GCSL-TVP sees the horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum HorizonEncoding {
    /// One input `h / horizon_scale` (the authors).
    Fraction,
    /// `bins` inputs, input `i` = 1 when `h / horizon_scale > i / bins` (a thermometer, as
    /// in Ghosh et al.'s code).
    Thermometer {
        /// Number of inputs.
        bins: usize,
    },
}

impl HorizonEncoding {
    fn width(self) -> usize {
        match self {
            HorizonEncoding::Fraction => 1,
            HorizonEncoding::Thermometer { bins } => bins,
        }
    }

    fn write(self, fraction: f32, out: &mut [f32]) {
        match self {
            HorizonEncoding::Fraction => out[0] = fraction,
            HorizonEncoding::Thermometer { bins } => {
                for (i, v) in out.iter_mut().enumerate() {
                    *v = if fraction * bins as f32 > i as f32 {
                        1.0
                    } else {
                        0.0
                    };
                }
            }
        }
    }
}

/// How the trained policy picks its action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Acting {
    /// Sample the softmax of the logits (the authors).
    Sample,
    /// The most likely action.
    Greedy,
}

crate::named!(Acting, "GCSL acting", {
    Sample => "sample": "sample the policy: the softmax of the logits (the authors), or a unit-variance Gaussian around the mean",
    Greedy => "greedy": "the most likely action (a Gaussian head: its mean)",
});

/// What the policy outputs for a continuous action space.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionHead {
    /// Logits over a grid of `action_bins` values per dimension (the authors); a discrete
    /// space's actions themselves.
    #[default]
    Grid,
    /// The mean of a unit-variance Gaussian over the raw action (OGBench's GCBC); continuous
    /// action spaces only.
    Gaussian,
}

crate::named!(ActionHead, "GCSL action head", {
    Grid => "grid": "logits over a grid of action_bins values per dimension (the authors)",
    Gaussian => "gaussian": "the mean of a unit-variance Gaussian over the raw action (OGBench's GCBC)",
});

/// How a relabelled pair `(t1, t2)` is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalSampling {
    /// A trajectory uniformly, then `t1 < t2` uniformly among its pairs (Ghosh et al.).
    #[default]
    Pairs,
    /// A transition uniformly over the dataset, then `t2` uniformly in `t1 + 1 ..= T`
    /// (OGBench's `actor_p_trajgoal = 1`, without geometric sampling).
    Future,
}

crate::named!(GoalSampling, "GCSL goal sampling", {
    Pairs => "pairs": "a trajectory, then t1 < t2 uniformly among its pairs (Ghosh et al.)",
    Future => "future": "a transition uniformly, then its goal uniformly after it (OGBench's GCBC)",
});

/// How observations and goals enter the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputScaling {
    /// Min-max scaled to [0, 1] with the dataset's range per dimension (the authors).
    #[default]
    MinMax,
    /// As they are (OGBench's GCBC).
    None,
}

crate::named!(InputScaling, "GCSL input scaling", {
    MinMax => "min-max": "scaled to [0, 1] with the dataset's range per dimension (the authors)",
    None => "none": "raw observations and goals (OGBench's GCBC)",
});

fn is_default<T: Default + PartialEq>(value: &T) -> bool {
    *value == T::default()
}

/// Every setting of a GCSL run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GcslConfig {
    /// Steps, logging, checkpoints; `threads` must be 1.
    pub schedule: Schedule,
    /// GCSL or GCSL-TVP.
    pub variant: Variant,
    /// Hidden widths (Table 2: 128, 128).
    pub hidden: Vec<usize>,
    /// Hidden activation (Table 2: SELU).
    pub activation: Activation,
    /// Initialization (the authors' Kaiming normal with the SELU gain).
    pub init: Init,
    /// Adam (Table 2: lr 5e-4).
    pub optimizer: AdamConfig,
    /// Relabelled samples per step (Table 2: 256).
    pub batch_size: usize,
    /// GCSL-TVP's horizon input.
    pub horizon: HorizonEncoding,
    /// Horizons are divided by this; `null`: the longest trajectory of the dataset.
    pub horizon_scale: Option<usize>,
    /// Grid values per dimension a continuous action is relabelled to (the authors: 41 on
    /// Pendulum, 5 per axis on Sawyer).
    pub action_bins: usize,
    /// How the trained policy acts (saved with the model; `mad eval` can override it).
    pub acting: Acting,
    /// The output for continuous actions: the grid's logits, or a Gaussian's mean.
    #[serde(default)]
    pub head: ActionHead,
    /// How the relabelled pairs are drawn.
    #[serde(default)]
    pub goals: GoalSampling,
    /// How the inputs are scaled.
    #[serde(default)]
    pub inputs: InputScaling,
}

/// Named settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// Table 2: 100 000 steps.
    Paper,
    /// 3 000 steps, for tests and demos.
    Quick,
    /// OGBench's GCBC: a Gaussian head on raw actions and inputs, future goals, 512-512-512
    /// (ReLU for its GELU), Adam lr 3e-4, batch 1024, 1 000 000 steps.
    Ogbench,
}

crate::named!(Preset, "GCSL preset", {
    Paper => "paper": "Table 2: 100 000 steps",
    Quick => "quick": "3 000 steps, for tests and demos",
    Ogbench => "ogbench": "OGBench's GCBC: Gaussian head, future goals, raw inputs, 512x3, batch 1024, 1M steps",
});

impl GcslConfig {
    /// The preset's settings for `variant`.
    pub fn preset(preset: Preset, variant: Variant) -> Self {
        let (steps, log_every, checkpoint_every) = match preset {
            Preset::Paper => (100_000, 1000, 10_000),
            Preset::Quick => (3000, 100, 1000),
            Preset::Ogbench => (1_000_000, 1000, 10_000),
        };
        let paper = GcslConfig {
            schedule: Schedule {
                steps,
                log_every,
                checkpoint_every: Some(checkpoint_every),
                threads: 1,
            },
            variant,
            hidden: vec![128, 128],
            activation: Activation::Selu,
            init: Init::KaimingNormalSelu,
            optimizer: AdamConfig {
                kind: AdamKind::Adam,
                lr: 5e-4,
                betas: (0.9, 0.999),
                eps: 1e-8,
                weight_decay: 0.0,
                amsgrad: false,
            },
            batch_size: 256,
            horizon: HorizonEncoding::Fraction,
            horizon_scale: None,
            action_bins: 41,
            acting: Acting::Sample,
            head: ActionHead::Grid,
            goals: GoalSampling::Pairs,
            inputs: InputScaling::MinMax,
        };
        match preset {
            Preset::Paper | Preset::Quick => paper,
            // impls/agents/gcbc.py's get_config(), evaluated at temperature 0 (main.py).
            Preset::Ogbench => GcslConfig {
                hidden: vec![512, 512, 512],
                activation: Activation::Relu,
                init: Init::KaimingNormal,
                optimizer: AdamConfig {
                    lr: 3e-4,
                    ..paper.optimizer
                },
                batch_size: 1024,
                acting: Acting::Greedy,
                head: ActionHead::Gaussian,
                goals: GoalSampling::Future,
                inputs: InputScaling::None,
                ..paper
            },
        }
    }

    /// The settings of `preset` (for GCSL unless the overrides set `variant`) with
    /// `overrides` over them, checked; an invalid setting is named by the override that
    /// gave it ([`crate::settings::resolve`]).
    pub fn resolve(preset: Preset, overrides: &crate::settings::Overrides) -> Result<Self> {
        crate::settings::resolve(
            &Self::preset(preset, Variant::Gcsl),
            overrides,
            Self::validate,
        )
    }

    /// Check the settings, naming the one that is wrong.
    pub fn validate(&self) -> Result<()> {
        super::validate_run(&self.schedule, self.batch_size, &self.hidden)?;
        self.schedule.validate_training()?;
        self.optimizer
            .validate()
            .map_err(|e| MadError::from_nn("optimizer", e))?;
        if let HorizonEncoding::Thermometer { bins } = self.horizon {
            // The bins are network inputs: bounded as a layer's width, before any is built.
            crate::limits::check_size("horizon.bins", bins, crate::limits::MAX_WIDTH)?;
        }
        if self.horizon_scale == Some(0) {
            return Err(MadError::setting(
                "horizon_scale",
                "must be at least 1 (or null)",
            ));
        }
        if self.action_bins < 2 {
            return Err(MadError::setting(
                "action_bins",
                format!(
                    "needs at least 2 values per action dimension, got {}",
                    self.action_bins
                ),
            ));
        }
        Ok(())
    }
}

/// `gcsl.json`: everything the trained policy needs besides its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GcslSpec {
    /// GCSL or GCSL-TVP.
    pub variant: Variant,
    /// The env of the dataset.
    pub env_id: String,
    /// Observation (and goal) width.
    pub obs_dim: usize,
    /// Per-dimension minimum of the dataset's observations.
    pub input_low: Vec<f32>,
    /// Per-dimension range (1 where constant).
    pub input_range: Vec<f32>,
    /// Horizons are divided by this.
    pub horizon_scale: usize,
    /// The horizon input (GCSL-TVP).
    pub horizon: HorizonEncoding,
    /// The action of each output: `null` for a discrete space (output `k` is action `k`),
    /// else the grid of continuous actions.
    pub actions: Option<Vec<Vec<f32>>>,
    /// How it acts.
    pub acting: Acting,
    /// The dataset's `action_bins`: the policy acts in the env discretized with this many
    /// values per dimension (`mad collect --discretize`), or in the env itself.
    pub action_bins: Option<usize>,
    /// The network.
    pub network: MlpConfig,
    /// Steps trained.
    pub steps: usize,
    /// A Gaussian head's output is the action's mean ([`ActionHead`]).
    #[serde(default, skip_serializing_if = "is_default")]
    pub head: ActionHead,
    /// A Gaussian head's action box, `[low, high]` per dimension: its means are clipped to it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_box: Option<[Vec<f32>; 2]>,
}

impl GcslSpec {
    fn input_dim(&self) -> usize {
        2 * self.obs_dim
            + match self.variant {
                Variant::Gcsl => 0,
                Variant::Tvp => self.horizon.width(),
            }
    }

    /// Check that the parts fit together.
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.network
            .validate()
            .map_err(|e| format!("network: {e}"))?;
        let sizes = &self.network.sizes;
        if sizes[0] != self.input_dim() {
            return Err(format!(
                "the network takes {} inputs, but {:?} on {}-wide observations needs {}",
                sizes[0],
                self.variant,
                self.obs_dim,
                self.input_dim()
            ));
        }
        if self.input_low.len() != self.obs_dim || self.input_range.len() != self.obs_dim {
            return Err(format!(
                "input_low and input_range need obs_dim = {} values",
                self.obs_dim
            ));
        }
        if self
            .input_low
            .iter()
            .chain(&self.input_range)
            .any(|v| !v.is_finite())
            || self.input_range.iter().any(|&r| r <= 0.0)
        {
            return Err("input_low must be finite and input_range finite and positive".into());
        }
        if self.horizon_scale == 0 {
            return Err("horizon_scale must be at least 1".into());
        }
        if let HorizonEncoding::Thermometer { bins } = self.horizon {
            if bins == 0 || bins > crate::limits::MAX_WIDTH {
                return Err(format!(
                    "horizon.bins must be 1 to {} (`mad::limits::MAX_WIDTH`), got {bins}",
                    crate::limits::MAX_WIDTH
                ));
            }
        }
        let outputs = *sizes.last().expect("validated");
        match (self.head, &self.action_box) {
            (ActionHead::Grid, None) => {}
            (ActionHead::Gaussian, Some([low, high])) => {
                if self.actions.is_some() {
                    return Err(
                        "a Gaussian head has no action grid (`actions` must be null)".into(),
                    );
                }
                if low.len() != outputs
                    || high.len() != outputs
                    || low
                        .iter()
                        .zip(high)
                        .any(|(l, h)| !(l.is_finite() && h.is_finite() && l <= h))
                {
                    return Err(format!(
                        "action_box must hold {outputs} finite [low, high] pairs with low <= high"
                    ));
                }
            }
            (ActionHead::Grid, Some(_)) => {
                return Err("action_box belongs to a Gaussian head; this one is a grid".into())
            }
            (ActionHead::Gaussian, None) => {
                return Err("a Gaussian head needs its action_box".into())
            }
        }
        if let Some(grid) = &self.actions {
            if grid.len() != outputs
                || grid
                    .iter()
                    .any(|a| a.is_empty() || a.iter().any(|v| !v.is_finite()))
            {
                return Err(format!(
                    "actions must hold one finite action per output ({outputs}), got {}",
                    grid.len()
                ));
            }
        }
        Ok(())
    }

    /// Write `[s, g, (h)]`, scaled, into `row`.
    fn write_input(&self, obs: &[f32], goal: &[f32], horizon: usize, row: &mut [f32]) {
        let d = self.obs_dim;
        for (k, (o, g)) in obs.iter().zip(goal).enumerate() {
            row[k] = (o - self.input_low[k]) / self.input_range[k];
            row[d + k] = (g - self.input_low[k]) / self.input_range[k];
        }
        if self.variant == Variant::Tvp {
            let fraction = horizon as f32 / self.horizon_scale as f32;
            self.horizon.write(fraction, &mut row[2 * d..]);
        }
    }
}

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GcslMetrics {
    /// Steps done.
    pub step: usize,
    /// Mean loss over the interval: the cross-entropy, or a Gaussian head's `½‖μ − a‖²`.
    #[serde(rename = "train/loss")]
    pub loss: f64,
    /// Fraction of relabelled samples whose target is the policy's most likely action
    /// (empty for a Gaussian head, whose loss is its error).
    #[serde(rename = "train/accuracy")]
    pub accuracy: Option<f64>,
}

impl MetricsRow for GcslMetrics {
    fn step(&self) -> usize {
        self.step
    }
}

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct GcslSummary {
    /// The trained policy.
    pub policy: GcslPolicy,
    /// Loss over the last logging interval.
    pub final_loss: f64,
    /// The step training resumed from (0 for a fresh run).
    pub resumed_from: usize,
}

/// What each dataset row's action becomes: a class index (a discrete action, or the
/// nearest point of the continuous action grid), or the raw action for a Gaussian head.
enum Targets<'a> {
    /// Output index per row, and the grid of continuous actions (if any).
    Classes(Vec<usize>, Option<Vec<Vec<f32>>>),
    /// The dataset's raw actions, row-major, and the action box.
    Raw(&'a [f32], [Vec<f32>; 2]),
}

/// The targets of every dataset row, and the number of outputs.
fn relabelled_actions(
    dataset: &Dataset,
    bins: usize,
    head: ActionHead,
) -> Result<(Targets<'_>, usize)> {
    match (dataset.actions(), &dataset.meta.action_space, head) {
        (Actions::Discrete(a), Space::Discrete { n }, ActionHead::Grid) => {
            if let Some(i) = a.iter().position(|&x| x < 0 || x as usize >= *n) {
                return Err(MadError::input(
                    format!("action {i} of the dataset"),
                    format!("is {}, outside Discrete({n})", a[i]),
                ));
            }
            Ok((Targets::Classes(a.iter().map(|&x| x as usize).collect(), None), *n))
        }
        (Actions::Discrete(_), Space::Discrete { .. }, ActionHead::Gaussian) => Err(MadError::setting(
            "head",
            "gaussian needs a continuous (Box) action space; this dataset's actions are discrete: use grid",
        )),
        (Actions::Continuous { dim, values }, space @ Space::Box { low, high, .. }, head) => {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(MadError::input(
                    format!("action {} of the dataset", i / dim),
                    "is not finite",
                ));
            }
            if head == ActionHead::Gaussian {
                if low.iter().chain(high).any(|v| !v.is_finite()) {
                    return Err(MadError::input(
                        "the dataset's action space",
                        format!("{space} is unbounded; a Gaussian head clips its mean to a finite box"),
                    ));
                }
                let bounds = [low.to_vec(), high.to_vec()];
                return Ok((Targets::Raw(values, bounds), *dim));
            }
            let grid = crate::dynamics::action_grid(space, bins, "action_bins")?;
            let targets = values.chunks(*dim).map(|a| grid.nearest(a)).collect();
            Ok((Targets::Classes(targets, Some(grid.actions())), grid.len()))
        }
        (_, space, _) => Err(MadError::input(
            "the dataset's actions",
            format!("do not match its action space {space}"),
        )),
    }
}

/// Draw one relabelled pair `(trajectory, t1, t2)` with `t1 < t2` as `goals` says.
/// `usable` lists the trajectories with a transition, `ends` their cumulative
/// transition counts (for [`GoalSampling::Future`]).
fn draw_pair(
    dataset: &Dataset,
    usable: &[usize],
    ends: &[usize],
    goals: GoalSampling,
    rng: &mut Rng,
) -> (usize, usize, usize) {
    match goals {
        GoalSampling::Pairs => {
            let k = usable[rng.random_range(0..usable.len())];
            let t_len = dataset.trajectory(k).len();
            let i = rng.random_range(0..=t_len);
            let mut j = rng.random_range(0..t_len);
            if j >= i {
                j += 1;
            }
            (k, i.min(j), i.max(j))
        }
        GoalSampling::Future => {
            let total = *ends.last().expect("a usable trajectory");
            let u = rng.random_range(0..total);
            let slot = ends.partition_point(|&end| end <= u);
            let t1 = u - if slot == 0 { 0 } else { ends[slot - 1] };
            let k = usable[slot];
            let t_len = dataset.trajectory(k).len();
            (k, t1, rng.random_range(t1 + 1..=t_len))
        }
    }
}

/// Train GCSL (or GCSL-TVP) on `dataset` into `run` (a resuming run continues from its
/// latest checkpoint, which must match `config` and `seed`). Writes `metrics.csv`,
/// `config.json`, `gcsl.json` and the weights.
///
/// # Errors
/// On invalid settings, a dataset without transitions or with malformed actions, a
/// mismatched checkpoint, or a failed write.
pub fn train(
    dataset: &Dataset,
    config: &GcslConfig,
    seed: u64,
    run: RunDir,
    mut on_progress: impl FnMut(usize, f64),
) -> Result<GcslSummary> {
    config.validate()?;
    let schedule = config.schedule;
    let usable: Vec<usize> = (0..dataset.n_trajectories())
        .filter(|&k| !dataset.trajectory(k).is_empty())
        .collect();
    if usable.is_empty() {
        return Err(MadError::input(
            "the dataset",
            "has no transitions to relabel (every trajectory needs at least one)",
        ));
    }
    let (targets, n_outputs) = relabelled_actions(dataset, config.action_bins, config.head)?;
    let ends: Vec<usize> = usable
        .iter()
        .scan(0, |total, &k| {
            *total += dataset.trajectory(k).len();
            Some(*total)
        })
        .collect();
    let obs_dim = dataset.obs_dim();
    let (input_low, input_range) = match config.inputs {
        InputScaling::MinMax => min_max(dataset),
        InputScaling::None => (vec![0.0; obs_dim], vec![1.0; obs_dim]),
    };
    let (grid, action_box) = match &targets {
        Targets::Classes(_, grid) => (grid.clone(), None),
        Targets::Raw(_, bounds) => (None, Some(bounds.clone())),
    };
    let longest = usable
        .iter()
        .map(|&k| dataset.trajectory(k).len())
        .max()
        .unwrap_or(1);
    let mut spec = GcslSpec {
        variant: config.variant,
        env_id: dataset.meta.env_id.clone(),
        obs_dim,
        input_low,
        input_range,
        horizon_scale: config.horizon_scale.unwrap_or(longest),
        horizon: config.horizon,
        actions: grid,
        acting: config.acting,
        action_bins: dataset.meta.action_bins,
        network: MlpConfig {
            sizes: Vec::new(),
            hidden_activation: config.activation,
            output_activation: Activation::Identity,
            bias: true,
            init: config.init,
            name_prefix: String::new(),
        },
        steps: schedule.steps,
        head: config.head,
        action_box,
    };
    spec.network.sizes = super::sizes(spec.input_dim(), &config.hidden, n_outputs);

    let mut net = Mlp::<f32>::new(&spec.network, &mut stream(seed, Stream::Init));
    let mut optimizer = Adam::<f32>::new(config.optimizer);
    let mut rng = stream(seed, Stream::Buffer);
    let mut watch = LossWatch::default();
    let inputs = Inputs {
        data: Some(dataset.fingerprint()),
        embedding: None,
    };
    // Nothing in the directory changes before a resume is accepted (or there is none).
    let out = run.path();
    let metrics_path = out.join("metrics.csv");
    let mut start = 0;
    let mut metrics = if run.resuming() {
        let resume_as = ResumeAs {
            seed,
            config,
            inputs: &inputs,
            model_file: SPEC_FILE,
        };
        let (mut saved, mut state) = checkpoint::resume(out, resume_as)?;
        saved.load_module("policy", &mut net)?;
        saved.load_optimizer("policy", &mut optimizer, &net)?;
        LossWatch::restore(&mut saved, std::slice::from_mut(&mut watch))?;
        rng = take_rng(&mut state, saved.dir(), "buffer")?;
        start = state.step;
        MetricsLog::resume(&metrics_path, start)?
    } else {
        MetricsLog::<GcslMetrics>::new(&metrics_path)
    };
    write_config(out, seed, config, &inputs)?;

    let b = config.batch_size;
    let (mut batch_rows, mut batch_targets) = (vec![0usize; b], vec![0usize; b]);
    let mut grad = Matrix::zeros(b, n_outputs);
    let (mut interval_loss, mut interval_hits, mut interval_steps) = (0.0f64, 0usize, 0usize);
    let mut last_loss = f64::NAN;
    for step in start..schedule.steps {
        // Relabel in hindsight: a pair t1 < t2 of a trajectory; goal s_t2, horizon t2 − t1.
        let out_rows = net.forward_with(b, |x| {
            for (r, row) in batch_rows.iter_mut().enumerate() {
                let (k, t1, t2) = draw_pair(dataset, &usable, &ends, config.goals, &mut rng);
                let traj = dataset.trajectory(k);
                spec.write_input(
                    traj.observation(t1),
                    traj.observation(t2),
                    t2 - t1,
                    x.row_mut(r),
                );
                *row = traj.first_row + t1;
            }
        });

        // Learn: the cross-entropy, or the Gaussian's −log π up to a constant; one Adam step.
        let loss = match &targets {
            Targets::Classes(classes, _) => {
                for (t, &i) in batch_targets.iter_mut().zip(&batch_rows) {
                    *t = classes[i];
                }
                interval_hits += (0..b)
                    .filter(|&r| argmax(out_rows.row(r)) == batch_targets[r])
                    .count();
                cross_entropy(out_rows, &batch_targets, &mut grad)
            }
            Targets::Raw(actions, _) => gaussian_nll(out_rows, actions, &batch_rows, &mut grad),
        };
        watch.check("GCSL's loss", step + 1, f64::from(loss), || {
            crate::run::lower_lr_hint("optimizer.lr", config.optimizer.lr)
        })?;
        net.zero_grad();
        net.backward(&grad, InputGrad::Skip);
        optimizer.step(&mut net);

        // Log.
        interval_loss += f64::from(loss);
        interval_steps += 1;
        let done = step + 1;
        if schedule.log_due(done) {
            last_loss = interval_loss / interval_steps as f64;
            metrics.push(GcslMetrics {
                step: done,
                loss: last_loss,
                accuracy: matches!(targets, Targets::Classes(..))
                    .then(|| interval_hits as f64 / (interval_steps * b) as f64),
            });
            (interval_loss, interval_hits, interval_steps) = (0.0, 0, 0);
            on_progress(done, last_loss);
        }
        // A stop waits for the next log step, where the interval's sums are empty, so
        // the resumed run logs the rows an uninterrupted one would.
        let stopping = schedule.log_due(done) && run.stopping(done, schedule.steps);
        if schedule.checkpoint_due(done) || stopping {
            metrics.save()?;
            let state = LoopState {
                step: done,
                seed,
                config: config.clone(),
                rngs: BTreeMap::from([("buffer".to_string(), rng.clone())]),
                inputs: inputs.clone(),
            };
            let watched = LossWatch::to_buffer(&[watch]);
            Checkpoint::new()
                .module("policy", &net)
                .optimizer("policy", &optimizer)
                .buffer(LossWatch::BUFFER, TensorRef::F64(&watched))
                .save(out, done, &state)?;
        }
        if stopping {
            return Err(run.interrupted(done));
        }
    }

    // Save the model.
    metrics.save()?;
    spec.steps = schedule.steps;
    crate::io::save_weights(&out.join(WEIGHTS_FILE), &net)?;
    crate::io::write_json(&out.join(SPEC_FILE), &spec)?;
    run.finish()?;
    Ok(GcslSummary {
        policy: GcslPolicy::new(spec, &net),
        final_loss: last_loss,
        resumed_from: start,
    })
}

/// A unit-variance Gaussian's `−log π(a | s, g)` without its constant, `½‖μ − a‖²`, averaged
/// over the batch (OGBench's GCBC loss); its gradient with respect to the means into `grad`.
fn gaussian_nll(
    means: &Matrix<f32>,
    actions: &[f32],
    rows: &[usize],
    grad: &mut Matrix<f32>,
) -> f32 {
    let (b, d) = (means.rows(), means.cols());
    let mut total = 0.0f64;
    for (r, &row) in rows.iter().enumerate() {
        let target = &actions[row * d..(row + 1) * d];
        for ((g, &mu), &a) in grad.row_mut(r).iter_mut().zip(means.row(r)).zip(target) {
            let e = mu - a;
            total += 0.5 * f64::from(e) * f64::from(e);
            *g = e / b as f32;
        }
    }
    (total / b as f64) as f32
}

/// Per-dimension minimum and range of the dataset's observations (range 1 where constant).
fn min_max(dataset: &Dataset) -> (Vec<f32>, Vec<f32>) {
    let d = dataset.obs_dim();
    let (mut low, mut high) = (vec![f32::INFINITY; d], vec![f32::NEG_INFINITY; d]);
    for row in dataset.observations().chunks(d) {
        for k in 0..d {
            low[k] = low[k].min(row[k]);
            high[k] = high[k].max(row[k]);
        }
    }
    let range = low
        .iter()
        .zip(&high)
        .map(|(l, h)| if h - l > 1e-8 { h - l } else { 1.0 })
        .collect();
    (low, range)
}

/// A trained GCSL policy, conditioned on the episode's goal (and remaining steps).
#[derive(Debug, Clone)]
pub struct GcslPolicy {
    spec: GcslSpec,
    net: FrozenMlp<f32>,
    x: Matrix<f32>,
    probs: Matrix<f32>,
    goal: Option<Vec<f32>>,
    max_steps: usize,
    t: usize,
}

impl GcslPolicy {
    fn new(spec: GcslSpec, net: &Mlp<f32>) -> Self {
        GcslPolicy {
            x: Matrix::zeros(1, spec.input_dim()),
            probs: Matrix::zeros(1, net.output_dim()),
            net: net.freeze(),
            goal: None,
            max_steps: spec.horizon_scale,
            t: 0,
            spec,
        }
    }

    /// Load a model directory written by [`train`].
    ///
    /// # Errors
    /// If it is missing or its spec or weights are malformed.
    pub fn load(dir: &Path) -> Result<Self> {
        let spec: GcslSpec = crate::io::read_model_spec(dir, SPEC_FILE, "gcsl")?;
        spec.validate()
            .map_err(|reason| MadError::bad_file(dir.join(SPEC_FILE), reason))?;
        let net = crate::io::load_network(
            &dir.join(WEIGHTS_FILE),
            &spec.network.tensor_shapes(),
            || {
                Mlp::<f32>::new(
                    &spec.network,
                    &mut <Rng as rand::SeedableRng>::seed_from_u64(0),
                )
            },
        )?;
        Ok(GcslPolicy::new(spec, &net))
    }

    /// The spec.
    pub fn spec(&self) -> &GcslSpec {
        &self.spec
    }

    /// Act by sampling or greedily from now on.
    pub fn set_acting(&mut self, acting: Acting) {
        self.spec.acting = acting;
    }
}

impl Policy for GcslPolicy {
    fn name(&self) -> String {
        match self.spec.variant {
            Variant::Gcsl => "gcsl".into(),
            Variant::Tvp => "gcsl-tvp".into(),
        }
    }

    /// The dataset's env, with output `k` as discrete action `k` (of the env, or of its
    /// discretisation when the data was collected so), or the action grid's `k`-th entry.
    fn trained_for(&self) -> Option<TrainedFor> {
        let n_outputs = *self.spec.network.sizes.last().expect("validated");
        Some(TrainedFor {
            env_id: self.spec.env_id.clone(),
            obs_dim: self.spec.obs_dim,
            actions: match (&self.spec.actions, &self.spec.action_box) {
                (Some(grid), _) => TrainedActions::Candidates(grid.clone()),
                (None, Some([low, high])) => TrainedActions::Space(Space::Box {
                    low: low.clone(),
                    high: high.clone(),
                    shape: vec![low.len()],
                }),
                (None, None) => TrainedActions::Space(Space::Discrete { n: n_outputs }),
            },
        })
    }

    fn start_episode(&mut self, start: &EpisodeStart<'_>) -> Result<()> {
        let goal = start.goal.ok_or_else(|| {
            MadError::input(
                "a GCSL episode",
                "has no goal: the policy is goal-conditioned",
            )
        })?;
        if goal.len() != self.spec.obs_dim {
            return Err(MadError::Shape {
                what: "goal".into(),
                expected: format!(
                    "{} values (an observation of {})",
                    self.spec.obs_dim, self.spec.env_id
                ),
                found: format!("{}", goal.len()),
            });
        }
        self.goal = Some(goal.to_vec());
        self.max_steps = start.max_steps.unwrap_or(self.spec.horizon_scale);
        self.t = 0;
        Ok(())
    }

    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Result<SpaceSample> {
        let goal = self
            .goal
            .as_deref()
            .ok_or_else(|| MadError::input("a GCSL policy", "acted before an episode started"))?;
        if obs.len() != self.spec.obs_dim {
            return Err(MadError::Shape {
                what: "observation".into(),
                expected: format!("{} values ({})", self.spec.obs_dim, self.spec.env_id),
                found: format!("{}", obs.len()),
            });
        }
        let horizon = self.max_steps.saturating_sub(self.t);
        self.t += 1;
        self.spec.write_input(obs, goal, horizon, self.x.row_mut(0));
        let logits = self.net.forward(&self.x);
        if let Some([low, high]) = &self.spec.action_box {
            // A Gaussian head: its mean, or a unit-variance draw around it, in the box.
            let action = logits
                .row(0)
                .iter()
                .zip(low.iter().zip(high))
                .map(|(&mu, (&l, &h))| {
                    let a = match self.spec.acting {
                        Acting::Greedy => mu,
                        Acting::Sample => {
                            let z: f64 = StandardNormal.sample(rng);
                            mu + z as f32
                        }
                    };
                    a.clamp(l, h)
                })
                .collect();
            return Ok(SpaceSample::Continuous(action));
        }
        let k = match self.spec.acting {
            Acting::Greedy => argmax(logits.row(0)),
            Acting::Sample => {
                softmax(logits, &mut self.probs);
                let u: f32 = rng.random();
                let row = self.probs.row(0);
                let mut acc = 0.0;
                row.iter()
                    .position(|&p| {
                        acc += p;
                        u < acc
                    })
                    .unwrap_or(row.len() - 1)
            }
        };
        Ok(match &self.spec.actions {
            None => SpaceSample::Discrete(k),
            Some(grid) => SpaceSample::Continuous(grid[k].clone()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::pairs::tests::dataset;
    use crate::seed::{stream, Stream};

    /// `Future` draws a transition uniformly over the dataset, then its goal uniformly
    /// after it; `Pairs` draws a trajectory first, then one of its pairs uniformly.
    #[test]
    fn goal_sampling_draws_the_documented_distributions() {
        let d = dataset(&[1, 3]);
        let usable = [0, 1];
        let ends = [1, 4];
        let mut rng = stream(7, Stream::Buffer);
        let n = 120_000;
        let mut future = BTreeMap::new();
        let mut pairs = BTreeMap::new();
        for _ in 0..n {
            let f = draw_pair(&d, &usable, &ends, GoalSampling::Future, &mut rng);
            assert!(f.1 < f.2 && f.2 <= d.trajectory(f.0).len(), "{f:?}");
            *future.entry(f).or_insert(0usize) += 1;
            let p = draw_pair(&d, &usable, &ends, GoalSampling::Pairs, &mut rng);
            assert!(p.1 < p.2 && p.2 <= d.trajectory(p.0).len(), "{p:?}");
            *pairs.entry(p).or_insert(0usize) += 1;
        }
        let share = |m: &BTreeMap<(usize, usize, usize), usize>, key| {
            m.get(&key).copied().unwrap_or(0) as f64 / n as f64
        };
        // Future: each of the 4 transitions 1/4, then uniform over the states after it.
        let want_future = [
            ((0, 0, 1), 0.25),
            ((1, 0, 1), 0.25 / 3.0),
            ((1, 0, 3), 0.25 / 3.0),
            ((1, 1, 2), 0.25 / 2.0),
            ((1, 2, 3), 0.25),
        ];
        // Pairs: each trajectory 1/2, then its pairs uniformly (1 and 6 of them).
        let want_pairs = [
            ((0, 0, 1), 0.5),
            ((1, 0, 1), 0.5 / 6.0),
            ((1, 2, 3), 0.5 / 6.0),
        ];
        for (key, want) in want_future {
            let got = share(&future, key);
            assert!(
                (got - want).abs() < 0.006,
                "future {key:?}: {got} against {want}"
            );
        }
        for (key, want) in want_pairs {
            let got = share(&pairs, key);
            assert!(
                (got - want).abs() < 0.006,
                "pairs {key:?}: {got} against {want}"
            );
        }
        assert_eq!(future.len(), 1 + 6);
    }

    /// The Gaussian loss is ½‖μ − a‖² averaged over the batch, with its exact gradient.
    #[test]
    fn gaussian_nll_is_half_the_squared_error_with_its_gradient() {
        let means = Matrix::from_vec(2, 2, vec![1.0f32, -1.0, 0.5, 2.0]);
        let actions = [9.0f32, 9.0, 0.0, 0.0, 1.0, 1.0];
        let mut grad = Matrix::zeros(2, 2);
        let loss = gaussian_nll(&means, &actions, &[1, 2], &mut grad);
        // Rows 1 and 2: errors (1, −1) and (−0.5, 1).
        let want = (0.5 * (1.0 + 1.0) + 0.5 * (0.25 + 1.0)) / 2.0;
        assert!(
            (f64::from(loss) - want).abs() < 1e-6,
            "{loss} against {want}"
        );
        assert_eq!(grad.row(0), &[0.5, -0.5]);
        assert_eq!(grad.row(1), &[-0.25, 0.5]);
    }
}
