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
    Sample => "sample": "sample the softmax of the logits (the authors)",
    Greedy => "greedy": "the most likely action",
});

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
}

/// Named settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// Table 2: 100 000 steps.
    Paper,
    /// 3 000 steps, for tests and demos.
    Quick,
}

crate::named!(Preset, "GCSL preset", {
    Paper => "paper": "Table 2: 100 000 steps",
    Quick => "quick": "3 000 steps, for tests and demos",
});

impl GcslConfig {
    /// The preset's settings for `variant`.
    pub fn preset(preset: Preset, variant: Variant) -> Self {
        let (steps, log_every, checkpoint_every) = match preset {
            Preset::Paper => (100_000, 1000, 10_000),
            Preset::Quick => (3000, 100, 1000),
        };
        GcslConfig {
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
    /// Mean cross-entropy over the interval.
    #[serde(rename = "train/loss")]
    pub loss: f64,
    /// Fraction of relabelled samples whose target is the policy's most likely action.
    #[serde(rename = "train/accuracy")]
    pub accuracy: f64,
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

/// Every dataset row's output index, the continuous action grid (if any), and the number
/// of outputs.
type Relabelled = (Vec<usize>, Option<Vec<Vec<f32>>>, usize);

/// The output index of every dataset row's action: the action itself when discrete, the
/// nearest grid point's index when continuous (the grid is returned).
fn relabelled_actions(dataset: &Dataset, bins: usize) -> Result<Relabelled> {
    match (dataset.actions(), &dataset.meta.action_space) {
        (Actions::Discrete(a), Space::Discrete { n }) => {
            if let Some(i) = a.iter().position(|&x| x < 0 || x as usize >= *n) {
                return Err(MadError::input(
                    format!("action {i} of the dataset"),
                    format!("is {}, outside Discrete({n})", a[i]),
                ));
            }
            Ok((a.iter().map(|&x| x as usize).collect(), None, *n))
        }
        (Actions::Continuous { dim, values }, space @ Space::Box { .. }) => {
            let grid = crate::dynamics::action_grid(space, bins, "action_bins")?;
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(MadError::input(
                    format!("action {} of the dataset", i / dim),
                    "is not finite",
                ));
            }
            let targets = values.chunks(*dim).map(|a| grid.nearest(a)).collect();
            Ok((targets, Some(grid.actions()), grid.len()))
        }
        (_, space) => Err(MadError::input(
            "the dataset's actions",
            format!("do not match its action space {space}"),
        )),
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
    let (targets, grid, n_outputs) = relabelled_actions(dataset, config.action_bins)?;
    let obs_dim = dataset.obs_dim();
    let (input_low, input_range) = min_max(dataset);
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
    let mut batch_targets = vec![0usize; b];
    let mut grad = Matrix::zeros(b, n_outputs);
    let (mut interval_loss, mut interval_hits, mut interval_steps) = (0.0f64, 0usize, 0usize);
    let mut last_loss = f64::NAN;
    for step in start..schedule.steps {
        // Relabel in hindsight: a trajectory, then t1 < t2 in it; goal s_t2, horizon t2 − t1.
        let logits = net.forward_with(b, |x| {
            for (r, target) in batch_targets.iter_mut().enumerate() {
                let traj = dataset.trajectory(usable[rng.random_range(0..usable.len())]);
                let t_len = traj.len();
                let i = rng.random_range(0..=t_len);
                let mut j = rng.random_range(0..t_len);
                if j >= i {
                    j += 1;
                }
                let (t1, t2) = (i.min(j), i.max(j));
                spec.write_input(
                    traj.observation(t1),
                    traj.observation(t2),
                    t2 - t1,
                    x.row_mut(r),
                );
                *target = targets[traj.first_row + t1];
            }
        });
        interval_hits += (0..b)
            .filter(|&r| argmax(logits.row(r)) == batch_targets[r])
            .count();

        // Learn: cross-entropy, one Adam step.
        let loss = cross_entropy(logits, &batch_targets, &mut grad);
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
                accuracy: interval_hits as f64 / (interval_steps * b) as f64,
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
            actions: match &self.spec.actions {
                None => TrainedActions::Space(Space::Discrete { n: n_outputs }),
                Some(grid) => TrainedActions::Candidates(grid.clone()),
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
