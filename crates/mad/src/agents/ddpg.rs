//! DDPG (Lillicrap et al. 2016, *Continuous control with deep reinforcement learning*,
//! Algorithm 1), with the paper's Table 2 settings: a separate actor and critic, each
//! FC32 ×3 SELU; the actor's output is `tanh`, scaled to the action bounds; Adam lr 1e-3
//! for both; γ = 0.99; Polyak τ = 0.1 for both targets after every update; batches of
//! 100; Gaussian exploration noise (the authors: σ = 0.2, in action units, the noisy
//! action clipped to the bounds); the same replay and update schedule as DDQN.
//!
//! Where the paper is silent: the critic regresses on the mean squared TD error
//! (Lillicrap et al.; the sum is an option), the actor ascends the batch mean of
//! `Q(s, μ(s))`, the critic sees `[s, a]` concatenated at its input (Lillicrap et al. feed
//! the action at the second layer), initialization is Kaiming normal with the SELU gain
//! (the authors' choice for every network) and the noise is uncorrelated (no
//! Ornstein-Uhlenbeck process). Truncations bootstrap, terminations do not.
//!
//! [`DdpgConfig::authors_collector`] is the agent that collected the paper's Pendulum
//! dataset, as the authors ran it (their `Utils.py` on machin 0.4.2's `DDPG` defaults):
//! 16-16 ReLU networks, τ = 0.001, actor lr 5e-4, critic lr 1e-3, the summed critic loss,
//! exploration noise uniform in [0, 0.2) added unclipped ([`Noise::MachinUniform`]), the
//! actor's loss on the first row of each batch ([`ActorObjective::FirstRow`]), and one
//! burst of updates after each episode; each field cites its source.
//!
//! [`train`] is the loop, top to bottom, like [`super::ddqn::train`]; while learning,
//! [`Ddpg`] is also a [`Policy`] that stores and learns in `observe`.

use super::episodes::{recent_return, EpisodeSums};
use super::loop_state::AgentLoop;
use super::schedule::UpdateSchedule;
use super::shaping::{Shaping, ShapingConfig};
use super::store::{ReplayStore, StoreRules};
use super::td::TdReduction;
use super::{sizes, validate_common, AgentSpec, Algo, Bootstrap, Progress, TrainSummary};
use crate::data::replay::{DrawRules, Replay, ReplayConfig, TransitionBatch};
use crate::data::Actions;
use crate::error::{MadError, Result};
use crate::nn::tensor_file::TensorRef;
use crate::nn::{
    soft_update, Activation, Adam, AdamConfig, AdamKind, FrozenMlp, Init, InputGrad, Matrix, Mlp,
    MlpConfig, Parameters,
};
use crate::policy::{Policy, TrainedActions, TrainedFor};
use crate::run::checkpoint::{write_config, Checkpoint};
use crate::run::{Inputs, LossWatch, MetricsRow, RunDir, SavedCheckpoint, Schedule};
use crate::seed::{stream, Stream};
use mad_envs::{Action, GoalEnv, Rng, Space, SpaceSample, Step};
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The actor's weights in a model directory.
pub const ACTOR_FILE: &str = "actor.safetensors";
/// The critic's weights in a model directory.
pub const CRITIC_FILE: &str = "critic.safetensors";

/// The exploration noise added to μ(s); its scale is [`DdpgConfig::noise_std`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Noise {
    /// Gaussian N(0, σ²) per dimension, the noisy action clipped to the bounds.
    #[default]
    Gaussian,
    /// Uniform in [0, σ) per dimension, added unclipped (the env clips what it applies;
    /// the unclipped action is stored and recorded): machin 0.4.2's `act_with_noise(...,
    /// noise_param=(0, 0.2), mode="normal")`, as the authors called it. Its
    /// `add_normal_noise_to_action` draws `t.randn` only when the parameters are a tuple
    /// of tuples; for `(mean, σ)` it draws `t.rand(...) * σ + mean`: uniform, and
    /// one-sided.
    MachinUniform,
}

/// What the actor's gradient step ascends.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActorObjective {
    /// The batch mean of Q(s, μ(s)) (Lillicrap et al.).
    #[default]
    BatchMean,
    /// Q(s, μ(s)) of the batch's first row alone: machin 0.4.2's `DDPG.update` writes
    /// `act_value, *_ = self._criticize(state, cur_action)`, which unpacks the
    /// `[batch, 1]` tensor along its rows and keeps row 0, so `-act_value.mean()` is one
    /// transition's (the batch is a random sample, so a random one).
    FirstRow,
}

/// Every setting of a DDPG run. The fields after `shaping` came later; a file without
/// them reads as the paper's agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DdpgConfig {
    /// `steps` counts env steps; `threads` must be 1.
    pub schedule: Schedule,
    /// Hidden widths of both networks (Table 2: 32, 32, 32).
    pub hidden: Vec<usize>,
    /// Hidden activation (Table 2: SELU).
    pub activation: Activation,
    /// Weight initialization (the authors: Kaiming normal, SELU gain).
    pub init: Init,
    /// The actor's Adam (Table 2: lr 1e-3).
    pub actor_optimizer: AdamConfig,
    /// The critic's Adam (Table 2: lr 1e-3).
    pub critic_optimizer: AdamConfig,
    /// Discount (Table 2: 0.99).
    pub gamma: f64,
    /// Polyak factor of both targets after every update (Table 2: 0.1).
    pub tau: f64,
    /// Scale σ of the exploration noise, in action units: the Gaussian's standard
    /// deviation, or the width of the uniform one ([`Noise`]).
    pub noise_std: f64,
    /// Transitions per update (Table 2: 100).
    pub batch_size: usize,
    /// Updates start once the replay holds this many transitions.
    pub learning_starts: usize,
    /// Episodes played without updates first (the authors' collector: 40).
    pub warmup_episodes: usize,
    /// Replay buffer.
    pub replay: ReplayConfig,
    /// Reduction of the critic's squared TD error.
    pub reduction: TdReduction,
    /// Which episode ends bootstrap.
    pub bootstrap: Bootstrap,
    /// Learn from a shaped reward (DDPG-PR), or from the env's.
    pub shaping: Option<ShapingConfig>,
    /// The exploration noise's kind (the paper's agent: Gaussian).
    #[serde(default)]
    pub noise: Noise,
    /// What the actor ascends (the paper's agent: the batch mean).
    #[serde(default)]
    pub actor_objective: ActorObjective,
    /// When the updates are taken (the paper's agent: after every step).
    #[serde(default)]
    pub update_schedule: UpdateSchedule,
    /// Store the transition of this step of an episode (from 1) as terminal whatever the
    /// env said; none: the env's flags.
    #[serde(default)]
    pub terminal_at_step: Option<usize>,
}

impl DdpgConfig {
    /// How the agent stores transitions and when it starts learning.
    pub(crate) fn store_rules(&self) -> StoreRules {
        StoreRules {
            learning_starts: self.learning_starts,
            warmup_episodes: self.warmup_episodes,
            terminal_at_step: self.terminal_at_step,
            update_schedule: self.update_schedule,
        }
    }

    /// The paper's settings for a run of `env_steps` steps.
    pub fn paper(env_steps: usize) -> Self {
        let adam = AdamConfig {
            kind: AdamKind::Adam,
            lr: 1e-3,
            betas: (0.9, 0.999),
            eps: 1e-8,
            weight_decay: 0.0,
            amsgrad: false,
        };
        DdpgConfig {
            schedule: Schedule {
                steps: env_steps,
                log_every: 1000,
                checkpoint_every: Some(50_000),
                threads: 1,
            },
            hidden: vec![32, 32, 32],
            activation: Activation::Selu,
            init: Init::KaimingNormalSelu,
            actor_optimizer: adam,
            critic_optimizer: adam,
            gamma: 0.99,
            tau: 0.1,
            noise_std: 0.2,
            batch_size: 100,
            learning_starts: 100,
            warmup_episodes: 0,
            replay: ReplayConfig {
                capacity: 500_000,
                prioritized: None,
                draw: DrawRules::default(),
            },
            reduction: TdReduction::Mean,
            bootstrap: Bootstrap::Truncation,
            shaping: None,
            noise: Noise::Gaussian,
            actor_objective: ActorObjective::BatchMean,
            update_schedule: UpdateSchedule::EveryStep,
            terminal_at_step: None,
        }
    }

    /// The DDPG that collected the paper's Pendulum dataset, as the authors ran it: their
    /// `Utils.py` (`ddpg_pendulum_collect_trajectories`, branch `ecml_paper`) builds
    /// `DDPG(actor, actor_t, critic, critic_t, torch.optim.Adam,
    /// torch.nn.MSELoss(reduction="sum"))` and keeps machin 0.4.2's defaults for the rest
    /// (`machin/frame/algorithms/ddpg.py`, `DDPG.__init__`; `frame/buffers/buffer.py`).
    /// Its step budget is unbounded; the recorded episodes are the collector's
    /// ([`super::CollectorConfig::authors`]).
    pub fn authors_collector() -> Self {
        let adam = |lr| AdamConfig {
            kind: AdamKind::Adam,
            lr,
            betas: (0.9, 0.999),
            eps: 1e-8,
            weight_decay: 0.0,
            amsgrad: false,
        };
        DdpgConfig {
            // Collection keeps no checkpoints.
            schedule: Schedule {
                steps: crate::limits::MAX_ENV_STEPS,
                log_every: 1000,
                checkpoint_every: None,
                threads: 1,
            },
            // Utils.py `Actor` (obs→16→16→act, tanh × action_range) and `Critic`
            // ([s, a]→16→16→1), ReLU between.
            hidden: vec![16, 16],
            activation: Activation::Relu,
            // `torch.nn.Linear` with no init of its own.
            init: Init::PytorchDefault,
            // machin: `actor_learning_rate=0.0005`, `critic_learning_rate=0.001`, each
            // `torch.optim.Adam(params, lr=...)` with torch 1.10's other defaults.
            actor_optimizer: adam(5e-4),
            critic_optimizer: adam(1e-3),
            // machin: `discount=0.99`.
            gamma: 0.99,
            // machin: `update_rate=0.001`, both targets after every `update()`.
            tau: 0.001,
            // Utils.py: `noise_param = (0, 0.2)`, `noise_mode = "normal"` (see `noise`).
            noise_std: 0.2,
            // machin: `batch_size=100`.
            batch_size: 100,
            // machin's `random_unique` draws a smaller batch from fewer transitions; ours
            // waits for a full one, which the 100 warm-up episodes give many times over.
            learning_starts: 100,
            // Utils.py: `if episode > 100: for _ in range(step): ddpg.update()`; every
            // episode is stored.
            warmup_episodes: 100,
            // machin: `replay_size=500000`, a plain `Buffer` drawn `random_unique`.
            replay: ReplayConfig {
                capacity: 500_000,
                prioritized: None,
                draw: DrawRules {
                    unique: true,
                    ..DrawRules::default()
                },
            },
            // Utils.py: `torch.nn.MSELoss(reduction="sum")`, which `DDPG` keeps.
            reduction: TdReduction::Sum,
            // The 200th step is stored terminal (below); a later cut bootstraps.
            bootstrap: Bootstrap::Truncation,
            shaping: None,
            noise: Noise::MachinUniform,
            actor_objective: ActorObjective::FirstRow,
            // Utils.py: one burst per episode, as many updates as it had steps.
            update_schedule: UpdateSchedule::EpisodeBurst,
            // Utils.py: `"terminal": terminal or step == max_steps`, max_steps = 200.
            terminal_at_step: Some(200),
        }
    }

    /// The paper's settings for `env_steps` env steps with `overrides` over them,
    /// checked; an invalid setting is named by the override that gave it
    /// ([`crate::settings::resolve`]).
    pub fn resolve(env_steps: usize, overrides: &crate::settings::Overrides) -> Result<Self> {
        crate::settings::resolve(&Self::paper(env_steps), overrides, Self::validate)
    }

    /// Check the settings, naming the one that is wrong.
    pub fn validate(&self) -> Result<()> {
        validate_common(
            &self.schedule,
            self.gamma,
            self.tau,
            self.batch_size,
            &self.hidden,
        )?;
        self.actor_optimizer
            .validate()
            .map_err(|e| MadError::from_nn("actor_optimizer", e))?;
        self.critic_optimizer
            .validate()
            .map_err(|e| MadError::from_nn("critic_optimizer", e))?;
        self.replay.validate()?;
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(MadError::setting(
                "noise_std",
                format!("must be ≥ 0, got {}", self.noise_std),
            ));
        }
        super::validate_schedule(
            self.terminal_at_step,
            &self.replay,
            self.learning_starts,
            self.batch_size,
        )
    }

    /// The actor: observations to `tanh` outputs, one per action dimension.
    pub fn actor_network(&self, obs_dim: usize, act_dim: usize) -> MlpConfig {
        MlpConfig {
            sizes: sizes(obs_dim, &self.hidden, act_dim),
            hidden_activation: self.activation,
            output_activation: Activation::Tanh,
            bias: true,
            init: self.init,
            name_prefix: String::new(),
        }
    }

    /// The critic: `[s, a]` to one Q-value.
    pub fn critic_network(&self, obs_dim: usize, act_dim: usize) -> MlpConfig {
        MlpConfig {
            sizes: sizes(obs_dim + act_dim, &self.hidden, 1),
            hidden_activation: self.activation,
            output_activation: Activation::Identity,
            bias: true,
            init: self.init,
            name_prefix: String::new(),
        }
    }
}

/// Where `tanh` outputs land: `a = center + half_range · u`.
#[derive(Debug, Clone, PartialEq)]
struct ActionScale {
    center: Vec<f32>,
    half_range: Vec<f32>,
    low: Vec<f32>,
    high: Vec<f32>,
}

impl ActionScale {
    fn of(space: &Space, env_id: &str) -> Result<Self> {
        let Space::Box { low, high, .. } = space else {
            return Err(MadError::setting(
                "algo",
                format!("DDPG needs continuous actions; {env_id} has {space:?} (use DDQN)"),
            ));
        };
        if let Some(i) = (0..low.len()).find(|&i| !(low[i].is_finite() && high[i].is_finite())) {
            return Err(MadError::setting(
                "algo",
                format!(
                    "DDPG scales tanh to the action bounds, but dimension {i} of {env_id}'s actions is unbounded"
                ),
            ));
        }
        Ok(ActionScale {
            center: low.iter().zip(high).map(|(l, h)| 0.5 * (l + h)).collect(),
            half_range: low.iter().zip(high).map(|(l, h)| 0.5 * (h - l)).collect(),
            low: low.clone(),
            high: high.clone(),
        })
    }

    /// Write the actions of the `tanh` outputs `u` into `a`.
    fn apply(&self, u: &[f32], a: &mut [f32]) {
        for j in 0..u.len() {
            a[j] = self.center[j] + self.half_range[j] * u[j];
        }
    }
}

/// One row of `metrics.csv`: means over the logging interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DdpgMetrics {
    /// Env steps done.
    pub step: usize,
    /// Episodes finished.
    pub episodes: usize,
    /// The critic's mean TD loss.
    #[serde(rename = "train/critic_loss")]
    pub critic_loss: Option<f64>,
    /// Mean Q(s, μ(s)): minus the actor's loss.
    #[serde(rename = "train/q")]
    pub mean_q: Option<f64>,
    /// Mean env return of the last 20 episodes.
    #[serde(rename = "return/recent")]
    pub recent_return: Option<f64>,
}

impl MetricsRow for DdpgMetrics {
    fn step(&self) -> usize {
        self.step
    }
}

/// Losses of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// The critic's TD loss.
    pub critic_loss: f64,
    /// Mean Q(s, μ(s)) over the batch.
    pub mean_q: f64,
}

/// The losses an update checks for divergence: the critic's TD loss, the actor's mean Q.
const WATCHED: usize = 2;

/// A learning DDPG agent.
#[derive(Debug)]
pub struct Ddpg {
    config: DdpgConfig,
    obs_dim: usize,
    act_dim: usize,
    action_space: Space,
    scale: ActionScale,
    actor: Mlp<f32>,
    actor_target: Mlp<f32>,
    critic: Mlp<f32>,
    critic_target: Mlp<f32>,
    actor_optimizer: Adam<f32>,
    critic_optimizer: Adam<f32>,
    /// The replay buffer, its episode clock and the warm-up state.
    store: ReplayStore,
    /// Draws the replay batches (the `buffer` stream).
    rng: Rng,
    shaping: Option<Shaping>,
    /// The divergence check of each update's loss (DDPG: the critic's and the actor's).
    watch: [LossWatch; WATCHED],
    updates: u64,
    // Scratch reused by every step.
    batch: TransitionBatch,
    x1: Matrix<f32>,
    action: Vec<f32>,
    target: Vec<f32>,
    td_error: Vec<f32>,
    grad_q: Matrix<f32>,
    grad_u: Matrix<f32>,
}

impl Ddpg {
    /// A fresh agent for `env` (bounded continuous actions), its networks drawn from
    /// `seed`'s `init` stream (actor first).
    ///
    /// # Errors
    /// If the config is invalid, the env's actions are not bounded boxes, or the shaping
    /// cannot be set up.
    pub fn new(config: &DdpgConfig, env: &dyn GoalEnv, seed: u64) -> Result<Self> {
        config.validate()?;
        let spec = env.spec();
        let scale = ActionScale::of(&spec.action_space, &spec.id)?;
        let (obs_dim, act_dim) = (
            spec.observation_space.flat_dim(),
            spec.action_space.flat_dim(),
        );
        let mut init = stream(seed, Stream::Init);
        let actor = Mlp::<f32>::new(&config.actor_network(obs_dim, act_dim), &mut init);
        let critic = Mlp::<f32>::new(&config.critic_network(obs_dim, act_dim), &mut init);
        let b = config.batch_size;
        Ok(Ddpg {
            config: config.clone(),
            obs_dim,
            act_dim,
            action_space: spec.action_space.clone(),
            scale,
            actor_target: actor.clone(),
            actor,
            critic_target: critic.clone(),
            critic,
            actor_optimizer: Adam::new(config.actor_optimizer),
            critic_optimizer: Adam::new(config.critic_optimizer),
            store: ReplayStore::new(
                Replay::new(&config.replay, obs_dim, &spec.action_space)?,
                config.store_rules(),
            ),
            rng: stream(seed, Stream::Buffer),
            shaping: config
                .shaping
                .as_ref()
                .map(|s| Shaping::new(s, env))
                .transpose()?,
            watch: [LossWatch::default(); WATCHED],
            updates: 0,
            batch: TransitionBatch::default(),
            x1: Matrix::zeros(1, obs_dim),
            action: vec![0.0; act_dim],
            target: vec![0.0; b],
            td_error: vec![0.0; b],
            grad_q: Matrix::zeros(b, 1),
            grad_u: Matrix::zeros(b, act_dim),
        })
    }

    /// Gradient updates taken.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The replay buffer.
    pub fn replay(&self) -> &Replay {
        &self.store.replay
    }

    /// The actor's action μ(obs), without noise.
    pub fn greedy(&mut self, obs: &[f32]) -> &[f32] {
        self.x1.as_mut_slice().copy_from_slice(obs);
        let u = self.actor.forward(&self.x1);
        self.scale.apply(u.row(0), &mut self.action);
        &self.action
    }

    /// μ(obs) plus noise of scale `noise_std`: Gaussian, clipped to the action bounds, or
    /// machin's uniform in [0, σ), not clipped ([`Noise`]).
    pub fn explore(&mut self, obs: &[f32], rng: &mut Rng) -> Vec<f32> {
        let sigma = self.config.noise_std;
        self.greedy(obs);
        let scale = &self.scale;
        match self.config.noise {
            Noise::Gaussian => self
                .action
                .iter()
                .enumerate()
                .map(|(j, &a)| {
                    let z: f64 = StandardNormal.sample(rng);
                    ((f64::from(a) + sigma * z) as f32).clamp(scale.low[j], scale.high[j])
                })
                .collect(),
            Noise::MachinUniform => self
                .action
                .iter()
                .map(|&a| (f64::from(a) + sigma * rng.random::<f64>()) as f32)
                .collect(),
        }
    }

    /// Store a transition with the reward the agent learns from (the env's plus the
    /// shaping term) and its flags (the env's, or terminal at `terminal_at_step`); returns
    /// that reward.
    ///
    /// # Errors
    /// If the shaping's φ rejects an observation.
    pub fn store(&mut self, obs: &[f32], action: &[f32], step: &Step) -> Result<f64> {
        let mut reward = step.reward;
        if let Some(shaping) = &mut self.shaping {
            reward += shaping.term(obs, &step.obs, step.terminated, self.config.gamma)?;
        }
        self.store
            .push(obs, Action::Continuous(action), reward, step);
        Ok(reward)
    }

    /// Whether the agent learns at all yet: enough transitions stored and the warm-up
    /// episodes over.
    pub fn learning_due(&self) -> bool {
        self.store.learning_due()
    }

    /// How many updates are due after the last stored transition: one per step, or, in
    /// bursts, the length of the episode it ended (none inside an episode).
    pub fn updates_due(&self) -> usize {
        self.store.updates_due()
    }

    /// One critic step, one actor step, then the Polyak updates of both targets.
    ///
    /// # Errors
    /// [`MadError::Diverged`](crate::error::MadError::Diverged) when the critic's TD loss
    /// or the actor's objective is not finite; a network that has not stepped yet is
    /// left as it was.
    pub fn update(&mut self) -> Result<UpdateStats> {
        let c = &self.config;
        let (b, d, m) = (c.batch_size, self.obs_dim, self.act_dim);
        self.store.replay.sample(&mut self.rng, b, &mut self.batch);
        let batch = &self.batch;
        let scale = &self.scale;
        let Actions::Continuous { values: taken, .. } = &batch.actions else {
            unreachable!("a DDPG replay holds continuous actions")
        };

        // Critic target: y = r + γ·Q′(s′, μ′(s′)), without bootstrapping at a termination.
        let u_next = self
            .actor_target
            .forward_with(b, |x| x.as_mut_slice().copy_from_slice(&batch.next_obs));
        let q_next = self.critic_target.forward_with(b, |x| {
            for k in 0..b {
                let row = x.row_mut(k);
                row[..d].copy_from_slice(&batch.next_obs[k * d..(k + 1) * d]);
                scale.apply(u_next.row(k), &mut row[d..]);
            }
        });
        for k in 0..b {
            let cont = c
                .bootstrap
                .from_next(batch.terminated[k], batch.truncated[k]);
            let cont = if cont { c.gamma as f32 } else { 0.0 };
            self.target[k] = batch.rewards[k] + cont * q_next.row(k)[0];
        }

        // Learn the critic: squared TD error, importance-weighted under prioritized replay.
        let q = self.critic.forward_with(b, |x| {
            for k in 0..b {
                let row = x.row_mut(k);
                row[..d].copy_from_slice(&batch.obs[k * d..(k + 1) * d]);
                row[d..].copy_from_slice(&taken[k * m..(k + 1) * m]);
            }
        });
        let weighted = matches!(self.store.replay, Replay::Prioritized(_));
        let per_row = match c.reduction {
            TdReduction::Mean => 1.0 / b as f32,
            TdReduction::Sum => 1.0,
        };
        let mut critic_loss = 0.0f64;
        for k in 0..b {
            let delta = q.row(k)[0] - self.target[k];
            let w = if weighted { batch.weights[k] } else { 1.0 } * per_row;
            critic_loss += f64::from(w * delta * delta);
            self.grad_q.row_mut(k)[0] = 2.0 * w * delta;
            self.td_error[k] = delta;
        }
        self.watch[0].check(
            "the DDPG critic's TD loss",
            self.updates as usize + 1,
            critic_loss,
            || crate::run::lower_lr_hint("critic_optimizer.lr", c.critic_optimizer.lr),
        )?;
        self.critic.zero_grad();
        self.critic.backward(&self.grad_q, InputGrad::Skip);
        self.critic_optimizer.step(&mut self.critic);

        // Learn the actor: ascend the batch mean of Q(s, μ(s)) through the critic (or
        // the first row's, as machin did).
        let u = self
            .actor
            .forward_with(b, |x| x.as_mut_slice().copy_from_slice(&batch.obs));
        let q_mu = self.critic.forward_with(b, |x| {
            for k in 0..b {
                let row = x.row_mut(k);
                row[..d].copy_from_slice(&batch.obs[k * d..(k + 1) * d]);
                scale.apply(u.row(k), &mut row[d..]);
            }
        });
        let mean_q = q_mu.as_slice().iter().map(|&v| f64::from(v)).sum::<f64>() / b as f64;
        self.watch[1].check(
            "the DDPG actor's objective (mean Q(s, μ(s)))",
            self.updates as usize + 1,
            mean_q,
            || crate::run::lower_lr_hint("actor_optimizer.lr", c.actor_optimizer.lr),
        )?;
        let objective = c.actor_objective;
        let dx = self
            .critic
            .backward_with(InputGrad::Compute, |g| match objective {
                ActorObjective::BatchMean => g.as_mut_slice().fill(-1.0 / b as f32),
                ActorObjective::FirstRow => {
                    g.as_mut_slice().fill(0.0);
                    g.row_mut(0)[0] = -1.0;
                }
            })
            .expect("input gradient requested");
        for k in 0..b {
            let (from, to) = (&dx.row(k)[d..], self.grad_u.row_mut(k));
            for j in 0..m {
                to[j] = from[j] * scale.half_range[j];
            }
        }
        self.critic.zero_grad();
        self.actor.zero_grad();
        self.actor.backward(&self.grad_u, InputGrad::Skip);
        self.actor_optimizer.step(&mut self.actor);
        self.store
            .replay
            .update_priorities(&self.batch.indices, &self.td_error);

        // Update the targets.
        soft_update(&mut self.critic_target, &self.critic, c.tau);
        soft_update(&mut self.actor_target, &self.actor, c.tau);
        self.updates += 1;
        Ok(UpdateStats {
            critic_loss,
            mean_q,
        })
    }
}

impl Ddpg {
    /// What the agent trains on: the φ of its shaping, if any.
    fn inputs(&self) -> Inputs {
        Inputs {
            data: None,
            embedding: self
                .shaping
                .as_ref()
                .and_then(Shaping::embedding_fingerprint),
        }
    }

    /// The scalars a checkpoint keeps beside the networks: updates, episodes seen.
    fn scalars(&self) -> [f64; 2] {
        [self.updates as f64, self.store.episodes_seen as f64]
    }

    /// Add the agent's networks, optimizers, replay and `scalars` to `checkpoint`.
    fn add_to<'a>(
        &'a self,
        checkpoint: Checkpoint<'a>,
        scalars: &'a [f64],
        watched: &'a [f64],
    ) -> Checkpoint<'a> {
        let mut checkpoint = checkpoint
            .module("actor", &self.actor)
            .module("actor_target", &self.actor_target)
            .module("critic", &self.critic)
            .module("critic_target", &self.critic_target)
            .optimizer("actor", &self.actor_optimizer)
            .optimizer("critic", &self.critic_optimizer)
            .buffer("agent_scalars", TensorRef::F64(scalars))
            .buffer(LossWatch::BUFFER, TensorRef::F64(watched));
        for (name, part) in self.store.replay.checkpoint_parts("replay") {
            checkpoint = checkpoint.buffer(&name, part);
        }
        checkpoint
    }

    /// Restore what [`Ddpg::add_to`] saved, and the batch RNG.
    fn restore(&mut self, saved: &mut SavedCheckpoint, rng: Rng) -> Result<()> {
        saved.load_module("actor", &mut self.actor)?;
        saved.load_module("actor_target", &mut self.actor_target)?;
        saved.load_module("critic", &mut self.critic)?;
        saved.load_module("critic_target", &mut self.critic_target)?;
        saved.load_optimizer("actor", &mut self.actor_optimizer, &self.actor)?;
        saved.load_optimizer("critic", &mut self.critic_optimizer, &self.critic)?;
        let s = saved.take_f64("agent_scalars", 2)?;
        LossWatch::restore(saved, &mut self.watch)?;
        (self.updates, self.store.episodes_seen) = (s[0] as u64, s[1] as usize);
        self.store.replay = Replay::restore(
            &self.config.replay,
            self.obs_dim,
            &self.action_space,
            "replay",
            |name| saved.take_buffer(name),
        )?;
        self.rng = rng;
        Ok(())
    }

    /// Write the model directory: `agent.json`, the actor (the policy) and the critic.
    pub fn save_model(&self, dir: &Path, env_id: &str, env_steps: usize) -> Result<()> {
        crate::io::create_dir(dir)?;
        crate::io::save_weights(&dir.join(ACTOR_FILE), &self.actor)?;
        crate::io::save_weights(&dir.join(CRITIC_FILE), &self.critic)?;
        let spec = AgentSpec {
            algo: Algo::Ddpg,
            env_id: env_id.into(),
            obs_dim: self.obs_dim,
            action_space: self.action_space.clone(),
            network: self.actor.config().clone(),
            env_steps,
        };
        crate::io::write_json(&dir.join(super::SPEC_FILE), &spec)
    }
}

impl Policy for Ddpg {
    fn name(&self) -> String {
        "ddpg".into()
    }
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Result<SpaceSample> {
        Ok(SpaceSample::Continuous(self.explore(obs, rng)))
    }
    fn observe(&mut self, obs: &[f32], action: &SpaceSample, step: &Step) -> Result<()> {
        let SpaceSample::Continuous(a) = action else {
            panic!("a DDPG agent observed a discrete action (a bug in the caller)")
        };
        self.store(obs, a, step)?;
        for _ in 0..self.updates_due() {
            self.update()?;
        }
        Ok(())
    }
}

/// Train DDPG on `env` for `config.schedule.steps` env steps into `run`; the files, the
/// checkpoint rule and resume are those of [`super::ddqn::train`].
///
/// # Errors
/// On invalid settings, a mismatched checkpoint, or a failed write.
pub fn train(
    env: &mut dyn GoalEnv,
    config: &DdpgConfig,
    seed: u64,
    run: RunDir,
    mut on_progress: impl FnMut(Progress),
) -> Result<TrainSummary> {
    let mut agent = Ddpg::new(config, env, seed)?;
    let env_id = env.spec().id.clone();
    let schedule = config.schedule;
    let out = run.path();
    let inputs = agent.inputs();
    let (mut lp, saved) = AgentLoop::<DdpgMetrics>::open(&run, seed, config, inputs.clone())?;
    if let Some((mut saved, agent_rng)) = saved {
        agent.restore(&mut saved, agent_rng)?;
    }
    write_config(out, seed, config, &inputs)?;

    let shaped = config.shaping.is_some();
    let mut obs = env.reset(&mut lp.env_rng);
    let mut sums = EpisodeSums::default();
    let mut checkpoint_pending = false;
    for step in lp.start..schedule.steps {
        // Act: μ(s) plus exploration noise.
        let action = agent.explore(&obs, &mut lp.act_rng);

        // Step and store.
        let s = env.step(Action::Continuous(&action));
        let learned = agent.store(&obs, &action, &s)?;
        sums.add(s.reward, learned);

        // Learn the critic and the actor, and update both targets: after this step, or in
        // a burst at the episode's end.
        for _ in 0..agent.updates_due() {
            let u = agent.update()?;
            lp.interval.add(u.critic_loss, u.mean_q);
        }

        // Log.
        let done = step + 1;
        if schedule.log_due(done) {
            let (critic_loss, mean_q) = lp.interval.take_means();
            let (n_episodes, recent) = (
                lp.episodes.rows().len(),
                recent_return(lp.episodes.rows(), 20),
            );
            lp.metrics.push(DdpgMetrics {
                step: done,
                episodes: n_episodes,
                critic_loss,
                mean_q,
                recent_return: recent,
            });
            on_progress(Progress {
                step: done,
                total: schedule.steps,
                episodes: n_episodes,
                recent_return: recent,
                exploration: config.noise_std,
            });
        }
        // A stop request waits for the episode's end, where agents checkpoint.
        let stopping = run.stopping(done, schedule.steps);
        checkpoint_pending |= schedule.checkpoint_due(done) || stopping;
        if !s.done() {
            obs = s.obs;
            continue;
        }
        let row = sums.finish(lp.episodes.rows().len(), done, shaped);
        lp.episodes.push(row);
        if checkpoint_pending && done < schedule.steps {
            let scalars = agent.scalars();
            let watched = LossWatch::to_buffer(&agent.watch);
            let parts = agent.add_to(Checkpoint::new(), &scalars, &watched);
            lp.save_checkpoint(out, done, seed, config, &agent.rng, parts)?;
            checkpoint_pending = false;
            if stopping {
                return Err(run.interrupted(done));
            }
        }
        obs = env.reset(&mut lp.env_rng);
    }

    // Save the model.
    lp.save_logs()?;
    agent.save_model(out, &env_id, schedule.steps)?;
    run.finish()?;
    Ok(TrainSummary {
        episodes: lp.episodes.rows().to_vec(),
        resumed_from: lp.start,
        updates: agent.updates(),
    })
}

/// The deterministic policy of a trained actor: `μ(s)`, scaled to the action bounds.
#[derive(Debug, Clone)]
pub struct DeterministicActor {
    spec: AgentSpec,
    scale: ActionScale,
    net: FrozenMlp<f32>,
    x: Matrix<f32>,
}

impl DeterministicActor {
    /// Load the actor of a model directory whose spec was read already.
    ///
    /// # Errors
    /// If the weights are missing or do not fit the spec, or the action space is not a
    /// bounded box.
    pub fn load(dir: &Path, spec: AgentSpec) -> Result<Self> {
        let net =
            crate::io::load_network(&dir.join(ACTOR_FILE), &spec.network.tensor_shapes(), || {
                Mlp::<f32>::new(
                    &spec.network,
                    &mut <Rng as rand::SeedableRng>::seed_from_u64(0),
                )
            })?;
        Ok(DeterministicActor {
            scale: ActionScale::of(&spec.action_space, &spec.env_id)?,
            x: Matrix::zeros(1, spec.obs_dim),
            spec,
            net: net.freeze(),
        })
    }
}

impl Policy for DeterministicActor {
    fn name(&self) -> String {
        "ddpg".into()
    }
    fn trained_for(&self) -> Option<TrainedFor> {
        Some(TrainedFor {
            env_id: self.spec.env_id.clone(),
            obs_dim: self.spec.obs_dim,
            actions: TrainedActions::Space(self.spec.action_space.clone()),
        })
    }
    fn act(&mut self, obs: &[f32], _rng: &mut Rng) -> Result<SpaceSample> {
        if obs.len() != self.spec.obs_dim {
            return Err(MadError::Shape {
                what: "observation".into(),
                expected: format!("{} values ({})", self.spec.obs_dim, self.spec.env_id),
                found: format!("{}", obs.len()),
            });
        }
        self.x.as_mut_slice().copy_from_slice(obs);
        let u = self.net.forward(&self.x);
        let mut a = vec![0.0; u.cols()];
        self.scale.apply(u.row(0), &mut a);
        Ok(SpaceSample::Continuous(a))
    }
}
