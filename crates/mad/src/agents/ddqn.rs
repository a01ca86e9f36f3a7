//! Double DQN (van Hasselt, Guez & Silver 2016, *Deep Reinforcement Learning with Double
//! Q-learning*), with the paper's Table 2 settings: a Q-network FC32-FC32-FC32 SELU with a
//! linear head, Adam lr 1e-3, γ = 0.99, a Polyak target update τ = 0.1 after every
//! update, ε multiplied by 0.999 after every step, batches of 100, the Double-DQN target
//! (eq. 4: the online network picks `a*`, the target network values it), one gradient
//! step per env step, uniform replay (prioritized as an option).
//!
//! Where the paper is silent this follows the authors' code, each an option in
//! [`DdqnConfig`] (and listed in `docs/deviations.md`): the squared TD error summed over
//! the batch, ε from 1.0 with no floor, a 500 000-transition buffer, Kaiming-normal
//! initialization with the SELU gain, updates from the 100th transition. One departure
//! from that code is the default: a time-limit truncation bootstraps and a true
//! termination does not, as Gymnasium defines them; the authors' code treated both as
//! terminal ([`Bootstrap::Never`]).
//!
//! [`DdqnConfig::authors_collector`] is the agent that collected the paper's Table 1
//! datasets, as the authors ran it (their `Utils.py` on machin 0.4.2's `DQNPer`
//! defaults): a 16-16 ReLU Q-network, prioritized replay with β annealed, the IS-weighted
//! *mean* squared TD error, ε × 0.9999 per action, τ = 0.005, and one burst of updates
//! after each episode ([`UpdateSchedule::EpisodeBurst`]); each field cites its source.
//!
//! [`train`] is the loop, top to bottom. While learning, [`Ddqn`] is also a [`Policy`]
//! whose `observe` stores and learns, which is how `collect` records the episodes of a
//! learning agent (the paper's Table 1 datasets).

use super::episodes::{recent_return, EpisodeSums};
use super::loop_state::AgentLoop;
use super::schedule::UpdateSchedule;
use super::shaping::{Shaping, ShapingConfig};
use super::store::{ReplayStore, StoreRules};
use super::td::{ddqn_target, td_loss, TdLoss, TdReduction};
use super::{argmax, sizes, validate_common, AgentSpec, Algo, Bootstrap, Progress, TrainSummary};
use crate::data::replay::{
    DrawRules, NewPriority, PrioritizedReplayConfig, Replay, ReplayConfig, TransitionBatch,
};
use crate::data::Actions;
use crate::error::{MadError, Result};
use crate::nn::tensor_file::TensorRef;
use crate::nn::{
    clip_grad_norm, soft_update, Activation, Adam, AdamConfig, AdamKind, FrozenMlp, Init,
    InputGrad, Matrix, Mlp, MlpConfig, Parameters,
};
use crate::policy::{Policy, TrainedActions, TrainedFor};
use crate::run::checkpoint::{write_config, Checkpoint};
use crate::run::{Inputs, LossWatch, MetricsRow, RunDir, SavedCheckpoint, Schedule};
use crate::seed::{stream, Stream};
use mad_envs::{Action, GoalEnv, Rng, Space, SpaceSample, Step};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The Q-network's weights in a model directory.
pub const WEIGHTS_FILE: &str = "q.safetensors";

/// ε-greedy exploration: ε starts at `start` and is multiplied by `decay` after every
/// step, never below `min`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Epsilon {
    /// ε at the first step (the authors: 1.0).
    pub start: f64,
    /// Factor per step (Table 2: 0.999).
    pub decay: f64,
    /// Floor (the authors: none, 0).
    pub min: f64,
}

/// What the agent learns from when it shapes its reward.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapedReward {
    /// The env's reward plus the shaping term (Ng et al.; DDQN-PR).
    #[default]
    Added,
    /// The shaping term alone: the authors' MountainCar collector stored
    /// `"reward": fake_reward`, 100·ΔE, in place of the env's −1.
    Replaces,
}

/// Every setting of a DDQN run. The fields after `shaping` came later; a file without
/// them reads as the paper's agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DdqnConfig {
    /// `steps` counts env steps; `threads` must be 1.
    pub schedule: Schedule,
    /// Hidden widths (Table 2: 32, 32, 32).
    pub hidden: Vec<usize>,
    /// Hidden activation (Table 2: SELU); the head is linear.
    pub activation: Activation,
    /// Weight initialization (the authors: Kaiming normal, SELU gain).
    pub init: Init,
    /// Adam (Table 2: lr 1e-3).
    pub optimizer: AdamConfig,
    /// Discount (Table 2: 0.99).
    pub gamma: f64,
    /// Polyak factor of the target network after every update (Table 2: 0.1).
    pub tau: f64,
    /// ε-greedy schedule.
    pub epsilon: Epsilon,
    /// Transitions per update (Table 2: 100).
    pub batch_size: usize,
    /// Updates start once the replay holds this many transitions.
    pub learning_starts: usize,
    /// Episodes played without updates first (the authors' collector: 40; Acrobot 200).
    pub warmup_episodes: usize,
    /// Replay buffer.
    pub replay: ReplayConfig,
    /// Regression loss of the TD error (the authors: squared).
    pub loss: TdLoss,
    /// Its reduction over the batch (the authors: sum).
    pub reduction: TdReduction,
    /// Which episode ends bootstrap.
    pub bootstrap: Bootstrap,
    /// Clip the gradient's global norm (none in the paper).
    pub max_grad_norm: Option<f64>,
    /// Learn from a shaped reward (DDQN-PR), or from the env's.
    pub shaping: Option<ShapingConfig>,
    /// Whether the shaping term is added to the env's reward or replaces it.
    #[serde(default)]
    pub shaped_reward: ShapedReward,
    /// When the updates are taken (the paper's agent: after every step).
    #[serde(default)]
    pub update_schedule: UpdateSchedule,
    /// Store the transition of this step of an episode (from 1) as terminal whatever the
    /// env said; none: the env's flags.
    #[serde(default)]
    pub terminal_at_step: Option<usize>,
}

impl DdqnConfig {
    /// How the agent stores transitions and when it starts learning.
    pub(crate) fn store_rules(&self) -> StoreRules {
        StoreRules {
            learning_starts: self.learning_starts,
            warmup_episodes: self.warmup_episodes,
            terminal_at_step: self.terminal_at_step,
            update_schedule: self.update_schedule,
        }
    }

    /// The paper's settings (Table 2, with the authors' choices where it is silent) for a
    /// run of `env_steps` steps.
    pub fn paper(env_steps: usize) -> Self {
        DdqnConfig {
            schedule: Schedule {
                steps: env_steps,
                log_every: 1000,
                checkpoint_every: Some(50_000),
                threads: 1,
            },
            hidden: vec![32, 32, 32],
            activation: Activation::Selu,
            init: Init::KaimingNormalSelu,
            optimizer: AdamConfig {
                kind: AdamKind::Adam,
                lr: 1e-3,
                betas: (0.9, 0.999),
                eps: 1e-8,
                weight_decay: 0.0,
                amsgrad: false,
            },
            gamma: 0.99,
            tau: 0.1,
            epsilon: Epsilon {
                start: 1.0,
                decay: 0.999,
                min: 0.0,
            },
            batch_size: 100,
            learning_starts: 100,
            warmup_episodes: 0,
            replay: ReplayConfig {
                capacity: 500_000,
                prioritized: None,
                draw: DrawRules::default(),
            },
            loss: TdLoss::Mse,
            reduction: TdReduction::Sum,
            bootstrap: Bootstrap::Truncation,
            max_grad_norm: None,
            shaping: None,
            shaped_reward: ShapedReward::Added,
            update_schedule: UpdateSchedule::EveryStep,
            terminal_at_step: None,
        }
    }

    /// The DQN that collected the paper's Table 1 datasets, as the authors ran it: their
    /// `Utils.py` (`dqn_*_collect_trajectories`, branch `ecml_paper`) builds
    /// `DQNPer(q_net, q_net_t, torch.optim.Adam, torch.nn.MSELoss(reduction="sum"))` and
    /// keeps machin 0.4.2's defaults for everything else (`machin/frame/algorithms/dqn.py`
    /// and `dqn_per.py`, `DQNPer.__init__`; `frame/buffers/prioritized_buffer.py`,
    /// `PrioritizedBuffer.__init__`). Its step budget is unbounded: it learns for as long
    /// as it collects. Which episodes are recorded, and MountainCar's energy shaping, are
    /// the collector's ([`super::CollectorConfig::authors`]).
    pub fn authors_collector() -> Self {
        DdqnConfig {
            // Collection keeps no checkpoints.
            schedule: Schedule {
                steps: crate::limits::MAX_ENV_STEPS,
                log_every: 1000,
                checkpoint_every: None,
                threads: 1,
            },
            // Utils.py `QNet`: fc1 obs→16, fc2 16→16, fc3 16→actions, ReLU between.
            hidden: vec![16, 16],
            activation: Activation::Relu,
            // `torch.nn.Linear` with no init of its own.
            init: Init::PytorchDefault,
            // machin: `learning_rate=0.001`, passed as `optimizer(params, lr=...)` to
            // `torch.optim.Adam`, whose other defaults (torch 1.10) are these.
            optimizer: AdamConfig {
                kind: AdamKind::Adam,
                lr: 1e-3,
                betas: (0.9, 0.999),
                eps: 1e-8,
                weight_decay: 0.0,
                amsgrad: false,
            },
            // machin: `discount=0.99`.
            gamma: 0.99,
            // machin: `update_rate=0.005`, a soft update after every `update()`.
            tau: 0.005,
            // machin: `self.epsilon = 1`, `epsilon_decay=0.9999` applied in every
            // `act_discrete_with_noise` call (every action, warm-up included), no floor.
            epsilon: Epsilon {
                start: 1.0,
                decay: 0.9999,
                min: 0.0,
            },
            // machin: `batch_size=100`.
            batch_size: 100,
            // machin's `update()` draws from any non-empty buffer; the first burst comes
            // after the warm-up episodes anyway.
            learning_starts: 1,
            // Utils.py: `if episode > 40: for _ in range(step): dqn.update()`; the
            // warm-up episodes are stored (`store_episode` runs every episode).
            warmup_episodes: 40,
            // machin: `replay_size=500000`; `PrioritizedBuffer(epsilon=1e-2, alpha=0.6,
            // beta=0.4, beta_increment_per_sampling=0.001)`, its `append` renormalizing
            // the largest leaf; stratified draws with replacement (it ignores the
            // `random_unique` that `DQNPer.update` asks for).
            replay: ReplayConfig {
                capacity: 500_000,
                prioritized: Some(PrioritizedReplayConfig {
                    alpha: 0.6,
                    beta: 0.4,
                    epsilon: 0.01,
                }),
                draw: DrawRules {
                    unique: false,
                    beta_increment: 0.001,
                    new_priority: NewPriority::Renormalized,
                },
            },
            // `DQNPer.__init__` sets the criterion's reduction to "none" (the authors'
            // "sum" is overridden with a warning); `update` multiplies by the IS weights
            // and takes `.mean()`.
            loss: TdLoss::Mse,
            reduction: TdReduction::Mean,
            // The 200th step is stored terminal (below); a later cut (Acrobot-v1 under
            // the 201-step loop) bootstraps, as machin's `~terminal` reads it.
            bootstrap: Bootstrap::Truncation,
            // machin: `gradient_max=np.inf`.
            max_grad_norm: None,
            shaping: None,
            // Utils.py (MountainCar): `"reward": fake_reward`, the energy gain alone.
            shaped_reward: ShapedReward::Replaces,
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
        self.optimizer
            .validate()
            .map_err(|e| MadError::from_nn("optimizer", e))?;
        self.replay.validate()?;
        let Epsilon { start, decay, min } = self.epsilon;
        for (name, v) in [("start", start), ("decay", decay), ("min", min)] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(MadError::setting(
                    format!("epsilon.{name}"),
                    format!("must lie in [0, 1], got {v}"),
                ));
            }
        }
        if let Some(m) = self.max_grad_norm {
            if !(m.is_finite() && m > 0.0) {
                return Err(MadError::setting(
                    "max_grad_norm",
                    format!("must be positive, got {m}"),
                ));
            }
        }
        super::validate_schedule(
            self.terminal_at_step,
            &self.replay,
            self.learning_starts,
            self.batch_size,
        )
    }

    /// The Q-network for `obs_dim` inputs and `n_actions` outputs.
    pub fn network(&self, obs_dim: usize, n_actions: usize) -> MlpConfig {
        MlpConfig {
            sizes: sizes(obs_dim, &self.hidden, n_actions),
            hidden_activation: self.activation,
            output_activation: Activation::Identity,
            bias: true,
            init: self.init,
            name_prefix: String::new(),
        }
    }
}

/// One row of `metrics.csv`: means over the logging interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DdqnMetrics {
    /// Env steps done.
    pub step: usize,
    /// Episodes finished.
    pub episodes: usize,
    /// ε after the last step.
    pub epsilon: f64,
    /// Mean TD loss of the interval's updates (none before the first).
    #[serde(rename = "train/loss")]
    pub loss: Option<f64>,
    /// Mean Q(s, a) of the sampled transitions.
    #[serde(rename = "train/q")]
    pub mean_q: Option<f64>,
    /// Mean env return of the last 20 episodes.
    #[serde(rename = "return/recent")]
    pub recent_return: Option<f64>,
}

impl MetricsRow for DdqnMetrics {
    fn step(&self) -> usize {
        self.step
    }
}

/// Loss and Q of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// The TD loss.
    pub loss: f64,
    /// Mean Q(s, a) over the batch.
    pub mean_q: f64,
}

/// The losses an update checks for divergence: the TD loss.
const WATCHED: usize = 1;

/// A learning DDQN agent: networks, optimizer, replay and exploration state.
#[derive(Debug)]
pub struct Ddqn {
    config: DdqnConfig,
    obs_dim: usize,
    n_actions: usize,
    action_space: Space,
    q: Mlp<f32>,
    q_target: Mlp<f32>,
    optimizer: Adam<f32>,
    /// The replay buffer, its episode clock and the warm-up state.
    store: ReplayStore,
    /// Draws the replay batches (the `buffer` stream).
    rng: Rng,
    shaping: Option<Shaping>,
    /// The divergence check of each update's loss (DDPG: the critic's and the actor's).
    watch: [LossWatch; WATCHED],
    epsilon: f64,
    updates: u64,
    // Scratch reused by every step.
    batch: TransitionBatch,
    x1: Matrix<f32>,
    actions: Vec<usize>,
    next_actions: Vec<usize>,
    bootstrap: Vec<bool>,
    target: Vec<f32>,
    td_error: Vec<f32>,
    grad: Matrix<f32>,
}

impl Ddqn {
    /// A fresh agent for `env` (its action space must be discrete), its networks drawn
    /// from `seed`'s `init` stream.
    ///
    /// # Errors
    /// If the config is invalid, the env's actions are not discrete, or the shaping
    /// cannot be set up.
    pub fn new(config: &DdqnConfig, env: &dyn GoalEnv, seed: u64) -> Result<Self> {
        config.validate()?;
        let spec = env.spec();
        let Space::Discrete { n } = spec.action_space else {
            return Err(MadError::setting(
                "algo",
                format!(
                    "DDQN needs discrete actions; {} has {:?} (use DDPG, or a discretized env)",
                    spec.id, spec.action_space
                ),
            ));
        };
        let obs_dim = spec.observation_space.flat_dim();
        let q = Mlp::<f32>::new(&config.network(obs_dim, n), &mut stream(seed, Stream::Init));
        let b = config.batch_size;
        Ok(Ddqn {
            config: config.clone(),
            obs_dim,
            n_actions: n,
            action_space: spec.action_space.clone(),
            q_target: q.clone(),
            q,
            optimizer: Adam::new(config.optimizer),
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
            epsilon: config.epsilon.start,
            updates: 0,
            batch: TransitionBatch::default(),
            x1: Matrix::zeros(1, obs_dim),
            actions: vec![0; b],
            next_actions: vec![0; b],
            bootstrap: vec![false; b],
            target: vec![0.0; b],
            td_error: vec![0.0; b],
            grad: Matrix::zeros(b, n),
        })
    }

    /// The current ε.
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }

    /// Gradient updates taken.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The replay buffer.
    pub fn replay(&self) -> &Replay {
        &self.store.replay
    }

    /// The action of largest Q at `obs` (the first on ties).
    pub fn greedy(&mut self, obs: &[f32]) -> usize {
        self.x1.as_mut_slice().copy_from_slice(obs);
        argmax(self.q.forward(&self.x1).row(0))
    }

    /// ε-greedy: a uniform action with probability ε, else the greedy one; then ε decays.
    pub fn explore(&mut self, obs: &[f32], rng: &mut Rng) -> usize {
        let a = if rng.random::<f64>() < self.epsilon {
            rng.random_range(0..self.n_actions)
        } else {
            self.greedy(obs)
        };
        let e = self.config.epsilon;
        self.epsilon = (self.epsilon * e.decay).max(e.min);
        a
    }

    /// Store the transition `obs --action--> step` with the reward the agent learns from
    /// (the env's, plus or replaced by the shaping term) and its flags (the env's, or
    /// terminal at `terminal_at_step`); returns that reward.
    ///
    /// # Errors
    /// If the shaping's φ rejects an observation (not finite).
    pub fn store(&mut self, obs: &[f32], action: usize, step: &Step) -> Result<f64> {
        let mut reward = step.reward;
        if let Some(shaping) = &mut self.shaping {
            let term = shaping.term(obs, &step.obs, step.terminated, self.config.gamma)?;
            reward = match self.config.shaped_reward {
                ShapedReward::Added => reward + term,
                ShapedReward::Replaces => term,
            };
        }
        self.store.push(obs, Action::Discrete(action), reward, step);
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

    /// One gradient step on a replayed batch, then the Polyak update of the target.
    ///
    /// # Errors
    /// [`MadError::Diverged`](crate::error::MadError::Diverged) when the TD loss is not
    /// finite; the network, its optimizer and the priorities are left as they were.
    pub fn update(&mut self) -> Result<UpdateStats> {
        let c = &self.config;
        let b = c.batch_size;
        self.store.replay.sample(&mut self.rng, b, &mut self.batch);
        let batch = &self.batch;

        // Double-DQN target: the online network picks a*, the target network values it.
        self.q
            .forward_with(b, |x| x.as_mut_slice().copy_from_slice(&batch.next_obs));
        self.q_target
            .forward_with(b, |x| x.as_mut_slice().copy_from_slice(&batch.next_obs));
        for (k, flag) in self.bootstrap.iter_mut().enumerate() {
            *flag = c
                .bootstrap
                .from_next(batch.terminated[k], batch.truncated[k]);
        }
        ddqn_target(
            self.q.output(),
            self.q_target.output(),
            &batch.rewards,
            &self.bootstrap,
            c.gamma as f32,
            &mut self.target,
            &mut self.next_actions,
        );

        // TD loss on Q(s, a), importance-weighted under prioritized replay.
        let Actions::Discrete(taken) = &batch.actions else {
            unreachable!("a DDQN replay holds discrete actions")
        };
        for (a, &t) in self.actions.iter_mut().zip(taken) {
            *a = t as usize;
        }
        let q = self
            .q
            .forward_with(b, |x| x.as_mut_slice().copy_from_slice(&batch.obs));
        let weights =
            matches!(self.store.replay, Replay::Prioritized(_)).then_some(&batch.weights[..]);
        let loss = td_loss(
            q,
            &self.actions,
            &self.target,
            weights,
            c.loss,
            c.reduction,
            &mut self.grad,
            &mut self.td_error,
        );
        let mean_q = (0..b)
            .map(|k| f64::from(q.row(k)[self.actions[k]]))
            .sum::<f64>()
            / b as f64;
        self.watch[0].check(
            "the DDQN's TD loss",
            self.updates as usize + 1,
            f64::from(loss),
            || crate::run::lower_lr_hint("optimizer.lr", c.optimizer.lr),
        )?;

        // Learn: one Adam step.
        self.q.zero_grad();
        self.q.backward(&self.grad, InputGrad::Skip);
        if let Some(max) = c.max_grad_norm {
            clip_grad_norm(&mut self.q.groups_mut(), max);
        }
        self.optimizer.step(&mut self.q);
        self.store
            .replay
            .update_priorities(&self.batch.indices, &self.td_error);

        // Update the target network.
        soft_update(&mut self.q_target, &self.q, c.tau);
        self.updates += 1;
        Ok(UpdateStats {
            loss: f64::from(loss),
            mean_q,
        })
    }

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

    /// The scalars a checkpoint keeps beside the networks: ε, updates, episodes seen.
    fn scalars(&self) -> [f64; 3] {
        [
            self.epsilon,
            self.updates as f64,
            self.store.episodes_seen as f64,
        ]
    }

    /// Add the agent's networks, optimizer, replay and `scalars` to `checkpoint`.
    fn add_to<'a>(
        &'a self,
        checkpoint: Checkpoint<'a>,
        scalars: &'a [f64],
        watched: &'a [f64],
    ) -> Checkpoint<'a> {
        let mut checkpoint = checkpoint
            .module("q", &self.q)
            .module("q_target", &self.q_target)
            .optimizer("q", &self.optimizer)
            .buffer("agent_scalars", TensorRef::F64(scalars))
            .buffer(LossWatch::BUFFER, TensorRef::F64(watched));
        for (name, part) in self.store.replay.checkpoint_parts("replay") {
            checkpoint = checkpoint.buffer(&name, part);
        }
        checkpoint
    }

    /// Restore what [`Ddqn::add_to`] saved, and the batch RNG.
    fn restore(&mut self, saved: &mut SavedCheckpoint, rng: Rng) -> Result<()> {
        saved.load_module("q", &mut self.q)?;
        saved.load_module("q_target", &mut self.q_target)?;
        saved.load_optimizer("q", &mut self.optimizer, &self.q)?;
        let s = saved.take_f64("agent_scalars", 3)?;
        LossWatch::restore(saved, &mut self.watch)?;
        (self.epsilon, self.updates, self.store.episodes_seen) = (s[0], s[1] as u64, s[2] as usize);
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

    /// Write the greedy policy's model directory: `agent.json` and the Q-network.
    pub fn save_model(&self, dir: &Path, env_id: &str, env_steps: usize) -> Result<()> {
        crate::io::create_dir(dir)?;
        crate::io::save_weights(&dir.join(WEIGHTS_FILE), &self.q)?;
        let spec = AgentSpec {
            algo: Algo::Ddqn,
            env_id: env_id.into(),
            obs_dim: self.obs_dim,
            action_space: self.action_space.clone(),
            network: self.q.config().clone(),
            env_steps,
        };
        crate::io::write_json(&dir.join(super::SPEC_FILE), &spec)
    }
}

impl Policy for Ddqn {
    fn name(&self) -> String {
        "ddqn".into()
    }
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Result<SpaceSample> {
        Ok(SpaceSample::Discrete(self.explore(obs, rng)))
    }
    fn observe(&mut self, obs: &[f32], action: &SpaceSample, step: &Step) -> Result<()> {
        let SpaceSample::Discrete(a) = action else {
            panic!("a DDQN agent observed a continuous action (a bug in the caller)")
        };
        self.store(obs, *a, step)?;
        for _ in 0..self.updates_due() {
            self.update()?;
        }
        Ok(())
    }
}

/// Train DDQN on `env` for `config.schedule.steps` env steps into `run` (a resuming run
/// continues from the latest checkpoint there, which must match `config` and `seed`).
/// Writes `metrics.csv`, `episodes.csv`, `config.json`, and the model (`agent.json`,
/// `q.safetensors`). Checkpoints are taken at the first episode end after each
/// `checkpoint_every` steps, so a resumed run starts a fresh episode exactly where the
/// uninterrupted one did.
///
/// # Errors
/// On invalid settings, a mismatched checkpoint, or a failed write.
pub fn train(
    env: &mut dyn GoalEnv,
    config: &DdqnConfig,
    seed: u64,
    run: RunDir,
    mut on_progress: impl FnMut(Progress),
) -> Result<TrainSummary> {
    let mut agent = Ddqn::new(config, env, seed)?;
    let env_id = env.spec().id.clone();
    let schedule = config.schedule;
    let out = run.path();
    let inputs = agent.inputs();
    let (mut lp, saved) = AgentLoop::<DdqnMetrics>::open(&run, seed, config, inputs.clone())?;
    if let Some((mut saved, agent_rng)) = saved {
        agent.restore(&mut saved, agent_rng)?;
    }
    write_config(out, seed, config, &inputs)?;

    let shaped = config.shaping.is_some();
    let mut obs = env.reset(&mut lp.env_rng);
    let mut sums = EpisodeSums::default();
    let mut checkpoint_pending = false;
    for step in lp.start..schedule.steps {
        // Act: ε-greedy.
        let action = agent.explore(&obs, &mut lp.act_rng);

        // Step and store.
        let s = env.step(Action::Discrete(action));
        let learned = agent.store(&obs, action, &s)?;
        sums.add(s.reward, learned);

        // Learn, and update the target network: after this step, or in a burst at the
        // episode's end.
        for _ in 0..agent.updates_due() {
            let u = agent.update()?;
            lp.interval.add(u.loss, u.mean_q);
        }

        // Log.
        let done = step + 1;
        if schedule.log_due(done) {
            let (loss, mean_q) = lp.interval.take_means();
            let (n_episodes, recent) = (
                lp.episodes.rows().len(),
                recent_return(lp.episodes.rows(), 20),
            );
            lp.metrics.push(DdqnMetrics {
                step: done,
                episodes: n_episodes,
                epsilon: agent.epsilon(),
                loss,
                mean_q,
                recent_return: recent,
            });
            on_progress(Progress {
                step: done,
                total: schedule.steps,
                episodes: n_episodes,
                recent_return: recent,
                exploration: agent.epsilon(),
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

/// The greedy policy of a trained Q-network: `argmax_a Q(s, a)`.
#[derive(Debug, Clone)]
pub struct GreedyQ {
    spec: AgentSpec,
    net: FrozenMlp<f32>,
    x: Matrix<f32>,
}

impl GreedyQ {
    /// Load the Q-network of a model directory whose spec was read already.
    ///
    /// # Errors
    /// If the weights are missing or do not fit the spec.
    pub fn load(dir: &Path, spec: AgentSpec) -> Result<Self> {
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
        Ok(GreedyQ {
            x: Matrix::zeros(1, spec.obs_dim),
            spec,
            net: net.freeze(),
        })
    }

    /// The spec it was loaded with.
    pub fn spec(&self) -> &AgentSpec {
        &self.spec
    }
}

impl Policy for GreedyQ {
    fn name(&self) -> String {
        "ddqn".into()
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
        Ok(SpaceSample::Discrete(argmax(
            self.net.forward(&self.x).row(0),
        )))
    }
}
