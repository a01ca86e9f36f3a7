//! Learning agents, each one file with its own loop on the shared run machinery
//! ([`crate::run`]) and replay buffers ([`crate::data::replay`]):
//!
//! * [`ddqn`]: Double DQN (van Hasselt et al. 2016) with the paper's Table 2 settings;
//! * [`ddpg`]: DDPG (Lillicrap et al. 2016) with the paper's Table 2 settings;
//! * [`shaping`]: potential-based reward shaping with the learned MAD (the paper's
//!   "Reward Shaping" section: DDQN-PR, DDPG-PR), and the authors' MountainCar energy
//!   shaping for data collection;
//! * [`gcsl`]: the offline baselines GCSL and GCSL-TVP (Ghosh et al. 2021), trained by
//!   hindsight relabelling on a dataset;
//! * [`td`]: the TD target and losses value-based agents share;
//! * [`schedule`]: when the off-policy agents update (every step, or in a burst after
//!   each episode as the authors' collectors did);
//! * [`episodes`]: the per-episode log (`episodes.csv`) both agents write.
//!
//! Two collectors record Table 1's datasets with them ([`CollectorConfig`]): ours
//! ([`CollectorKind::Paper`]: the paper's Table 2 agents around the authors' warm-up
//! protocol) and the authors' own, reproduced as settings ([`CollectorKind::Authors`]:
//! [`ddqn::DdqnConfig::authors_collector`], [`ddpg::DdpgConfig::authors_collector`] and
//! [`authors_collector`]).
//!
//! A trained agent is a model directory (`agent.json` + weights) that
//! [`load_policy`] turns into its greedy policy, usable by [`crate::eval::evaluate`] and
//! [`crate::data::collect::collect`]. While learning, an agent is itself a
//! [`Policy`](crate::policy::Policy) whose `observe` stores and learns, so
//! `collect` records the episodes of an agent as it learns (Table 1's datasets).

pub mod ddpg;
pub mod ddqn;
pub mod episodes;
pub mod gcsl;
mod loop_state;
pub mod schedule;
pub mod shaping;
mod store;
pub mod td;

pub use schedule::UpdateSchedule;

use crate::error::{MadError, Result};
use crate::policy::Policy;
use mad_envs::Space;
use mad_nn::MlpConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Which episode ends the TD target bootstraps through.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Bootstrap {
    /// As Gymnasium defines them: a time-limit truncation bootstraps from `s′` (the state
    /// still has a value), a termination inside the MDP does not.
    Truncation,
    /// Every episode end is terminal, truncations included: the authors' code (it read the
    /// old gym `done` flag). On CartPole-v0 this teaches the agent that the 200th step is a
    /// cliff.
    Never,
}

crate::named!(Bootstrap, "bootstrap rule", {
    Truncation => "truncation": "a time-limit truncation bootstraps, a termination does not (Gymnasium)",
    Never => "never": "every episode end is terminal, truncations included (the authors' code)",
});

impl Bootstrap {
    /// Whether the target bootstraps from the next state of a transition with these flags.
    pub fn from_next(self, terminated: bool, truncated: bool) -> bool {
        match self {
            Bootstrap::Truncation => !terminated,
            Bootstrap::Never => !(terminated || truncated),
        }
    }
}

/// The learning algorithm of a model directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    /// Double DQN: discrete actions.
    Ddqn,
    /// DDPG: continuous actions.
    Ddpg,
}

crate::named!(Algo, "learning algorithm", {
    Ddqn => "ddqn": "Double DQN: discrete actions",
    Ddpg => "ddpg": "DDPG: continuous actions",
});

/// `agent.json` of a trained agent's directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSpec {
    /// The algorithm.
    pub algo: Algo,
    /// The env it was trained on.
    pub env_id: String,
    /// Observation width.
    pub obs_dim: usize,
    /// The env's action space.
    pub action_space: Space,
    /// The network the greedy policy runs: the Q-network (DDQN) or the actor (DDPG).
    pub network: MlpConfig,
    /// Env steps trained.
    pub env_steps: usize,
}

/// The spec file of an agent directory.
pub const SPEC_FILE: &str = "agent.json";

impl AgentSpec {
    /// Check that the spec describes a network that fits the env's spaces.
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.network.validate().map_err(|e| e.to_string())?;
        let sizes = &self.network.sizes;
        if sizes[0] != self.obs_dim {
            return Err(format!(
                "the network's input width {} differs from obs_dim {}",
                sizes[0], self.obs_dim
            ));
        }
        let out = *sizes.last().expect("validated");
        if let Space::Box { low, high, shape } = &self.action_space {
            if low.len() != high.len() || shape.iter().product::<usize>() != low.len() {
                return Err(format!(
                    "the action space's bounds ({} and {} values) do not match its shape {shape:?}",
                    low.len(),
                    high.len()
                ));
            }
            if let Some(i) = (0..low.len())
                .find(|&i| !(low[i].is_finite() && high[i].is_finite() && low[i] <= high[i]))
            {
                return Err(format!(
                    "action bounds [{}, {}] of dimension {i} are not a finite interval",
                    low[i], high[i]
                ));
            }
        }
        match (self.algo, &self.action_space) {
            (Algo::Ddqn, Space::Discrete { n }) if out == *n => Ok(()),
            (Algo::Ddpg, Space::Box { low, .. }) if out == low.len() => Ok(()),
            (algo, space) => Err(format!(
                "a {algo} network with {out} outputs does not fit the action space {space:?}"
            )),
        }
    }
}

/// Read and check the spec of a trained agent's directory.
///
/// # Errors
/// If the directory is missing or its `agent.json` is malformed.
pub fn load_spec(dir: &Path) -> Result<AgentSpec> {
    let spec: AgentSpec = crate::io::read_model_spec(dir, SPEC_FILE, "agent")?;
    spec.validate()
        .map_err(|reason| MadError::bad_file(dir.join(SPEC_FILE), reason))?;
    Ok(spec)
}

/// Load the greedy policy of a trained agent's directory: argmax Q for DDQN, the actor
/// without noise for DDPG.
///
/// # Errors
/// If the directory is missing, or its spec or weights are malformed.
pub fn load_policy(dir: &Path) -> Result<Box<dyn Policy + Send>> {
    let spec = load_spec(dir)?;
    Ok(match spec.algo {
        Algo::Ddqn => Box::new(ddqn::GreedyQ::load(dir, spec)?),
        Algo::Ddpg => Box::new(ddpg::DeterministicActor::load(dir, spec)?),
    })
}

/// How our collector ([`CollectorKind::Paper`]) records Table 1's datasets on `env_id`: the
/// warm-up episodes played (and stored) before the agent learns and before recording
/// starts — 40, or 200 on Acrobot-v1 — and, on MountainCar-v0, the energy shaping its
/// DQN learns from (r + 100·ΔE).
pub fn paper_collector(env_id: &str) -> (usize, Option<shaping::ShapingConfig>) {
    match env_id {
        "Acrobot-v1" => (200, None),
        "MountainCar-v0" => (
            40,
            Some(shaping::ShapingConfig::MountainCarEnergy { scale: 100.0 }),
        ),
        _ => (40, None),
    }
}

/// The most steps an episode of the authors' collectors takes: their loop `while not
/// terminal and step <= max_steps` (max_steps 200, `step` counted before each action)
/// acts 201 times, so on Acrobot-v1 (limit 500) episodes end at 201 steps; the 200-step
/// envs end first.
pub const AUTHORS_EPISODE_STEPS: usize = 201;

/// What the authors' collector does around its agent on an env, beside the agent's own
/// settings.
#[derive(Debug, Clone, PartialEq)]
pub struct AuthorsProtocol {
    /// Episodes played (and stored) before recording starts.
    pub recording_after: usize,
    /// The shaping the agent learns from (MountainCar-v0 and Acrobot-v1: the energy gain
    /// 100·ΔE, which replaces the env's reward, [`ddqn::ShapedReward::Replaces`]).
    pub shaping: Option<shaping::ShapingConfig>,
}

/// The authors' collector on `env_id` with `algo` (their `Utils.py`, branch
/// `ecml_paper`, as their `Repr_learning/<Env>_PER.py` scripts call it):
/// * DQN (`dqn_cart_pole_collect_trajectories`, `dqn_mountain_car_collect_trajectories`)
///   records from episode 41 (`if episode > 40: trajectories.append`);
/// * on MountainCar-v0 it stores `fake_reward = 100·ΔE` as the reward;
/// * on Acrobot-v1 their script calls `dqn_mountain_car_collect_trajectories` too, so the
///   same: recording from episode 41 and `fake_reward` of the first two observation
///   numbers (cos θ₁, sin θ₁). `Utils.py` also has a `dqn_acrobot_collect_trajectories`
///   (the env's reward, recording from episode 201) that no script of theirs calls;
///   `warmup_episodes: 200` with the energy shaping off is that one;
/// * DDPG (`ddpg_pendulum_collect_trajectories`) records from episode 101.
pub fn authors_collector(env_id: &str, algo: Algo) -> AuthorsProtocol {
    let recording_after = match algo {
        Algo::Ddpg => 100,
        Algo::Ddqn => 40,
    };
    let energy = matches!(env_id, "MountainCar-v0" | "Acrobot-v1");
    let shaping = (algo == Algo::Ddqn && energy)
        .then_some(shaping::ShapingConfig::MountainCarEnergy { scale: 100.0 });
    AuthorsProtocol {
        recording_after,
        shaping,
    }
}

/// Which collector protocol records a dataset.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum CollectorKind {
    /// Ours: the paper's Table 2 agent (one update per step), learning after the
    /// warm-up episodes it records after ([`paper_collector`]).
    #[default]
    Paper,
    /// The authors' collectors reproduced: their agents' settings
    /// ([`ddqn::DdqnConfig::authors_collector`], [`ddpg::DdpgConfig::authors_collector`]),
    /// which learn after their own warm-up, recording after [`authors_collector`]'s, in
    /// episodes of at most [`AUTHORS_EPISODE_STEPS`] steps.
    Authors,
}

crate::named!(CollectorKind, "collector", {
    Paper => "paper": "ours: the paper's Table 2 agent, learning after its warm-up episodes",
    Authors => "authors": "the authors' collectors reproduced (machin 0.4.2's settings)",
});

impl CollectorKind {
    /// The dataset's collector name for a collection by `policy`: the policy's name for
    /// ours (unchanged), `{policy}-authors` for the authors'.
    pub fn dataset_collector(self, policy: &str) -> String {
        match self {
            CollectorKind::Paper => policy.to_string(),
            CollectorKind::Authors => format!("{policy}-authors"),
        }
    }
}

/// The behaviour policy that records a dataset: uniform random actions, or a learning
/// agent with its settings (recorded while it learns, as Table 1's datasets were).
#[derive(Debug, Clone, PartialEq)]
pub enum Behaviour {
    /// Uniform random actions.
    Random,
    /// A DDQN; its `warmup_episodes` and `shaping` are the collector's.
    Ddqn(ddqn::DdqnConfig),
    /// A DDPG; its `warmup_episodes` and `shaping` are the collector's.
    Ddpg(ddpg::DdpgConfig),
}

/// A dataset collector: the behaviour and a collection protocol around a learning agent
/// ([`CollectorKind`]), each part overridable.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectorConfig {
    /// Who acts.
    pub behaviour: Behaviour,
    /// Warm-up episodes played before recording; `None`: the protocol's number for the
    /// env. A random policy plays none. Ours learns from the first recorded episode on;
    /// the authors' agents learn after their own `warmup_episodes`.
    pub warmup_episodes: Option<usize>,
    /// MountainCar's energy-shaping scale; `None`: the protocol's (100 there, off
    /// elsewhere); `Some(0.0)`: off.
    pub energy_shaping: Option<f64>,
    /// Whose protocol.
    pub kind: CollectorKind,
}

impl CollectorConfig {
    /// Our collector with `behaviour` (the agents' paper settings, an unbounded step
    /// budget, since an agent learns for as long as it collects).
    pub fn paper(behaviour: Behaviour) -> Self {
        CollectorConfig {
            behaviour,
            warmup_episodes: None,
            energy_shaping: None,
            kind: CollectorKind::Paper,
        }
    }

    /// The authors' collector with `behaviour` (normally the agents'
    /// `authors_collector()` settings).
    pub fn authors(behaviour: Behaviour) -> Self {
        CollectorConfig {
            kind: CollectorKind::Authors,
            ..CollectorConfig::paper(behaviour)
        }
    }

    /// Check the collector's own settings: a random policy has no protocol to change, and
    /// no warm-up or shaping to set.
    pub fn validate(&self) -> Result<()> {
        if self.behaviour == Behaviour::Random {
            if self.kind == CollectorKind::Authors {
                return Err(MadError::setting(
                    "collector",
                    "the authors' collectors are learning agents (DQN with prioritized \
                     replay, DDPG); a random policy has no authors' settings: collect with a \
                     ddqn or ddpg policy, or with ours",
                ));
            }
            if self.warmup_episodes.is_some() || self.energy_shaping.is_some() {
                return Err(MadError::setting(
                    if self.warmup_episodes.is_some() { "warmup_episodes" } else { "energy_shaping" },
                    "applies to learning agents (a ddqn or ddpg policy); a random policy records from its first episode and learns nothing",
                ));
            }
        }
        if let Some(w) = self.warmup_episodes {
            crate::limits::check_size("warmup_episodes", w.max(1), crate::limits::MAX_EPISODES)?;
        }
        if let Some(scale) = self.energy_shaping {
            if !scale.is_finite() || scale < 0.0 {
                return Err(MadError::setting(
                    "energy_shaping",
                    format!("must be finite and ≥ 0 (0 turns it off), got {scale}"),
                ));
            }
        }
        match &self.behaviour {
            Behaviour::Random => Ok(()),
            Behaviour::Ddqn(c) => c.validate(),
            Behaviour::Ddpg(c) => c.validate(),
        }
    }

    /// The episode length limit to collect under, given the env's registered one: the
    /// env's own for ours; for the authors', the env's or [`AUTHORS_EPISODE_STEPS`],
    /// whichever is shorter.
    pub fn episode_limit(&self, registered: Option<usize>) -> Option<usize> {
        match self.kind {
            CollectorKind::Paper => registered,
            CollectorKind::Authors => {
                Some(registered.map_or(AUTHORS_EPISODE_STEPS, |l| l.min(AUTHORS_EPISODE_STEPS)))
            }
        }
    }

    /// The policy for `env` (`env_id` picks the protocol's per-env choices) and the
    /// number of warm-up episodes to play before recording.
    ///
    /// # Errors
    /// If the agent's settings are invalid or do not fit `env`, or the authors'
    /// collector is asked to drive a random policy.
    pub fn make(
        &self,
        env: &dyn mad_envs::GoalEnv,
        env_id: &str,
        seed: u64,
    ) -> Result<(Box<dyn Policy>, usize)> {
        let algo = match &self.behaviour {
            Behaviour::Random if self.kind == CollectorKind::Authors => {
                return Err(MadError::setting(
                    "collector",
                    "the authors' collectors are learning agents (DQN with prioritized \
                     replay, DDPG); a random policy has no authors' settings",
                ))
            }
            Behaviour::Random => {
                let policy = crate::policy::RandomPolicy::new(env.spec().action_space.clone());
                return Ok((Box::new(policy), 0));
            }
            Behaviour::Ddqn(_) => Algo::Ddqn,
            Behaviour::Ddpg(_) => Algo::Ddpg,
        };
        let (protocol_warmup, protocol_shaping) = match self.kind {
            CollectorKind::Paper => paper_collector(env_id),
            CollectorKind::Authors => {
                let p = authors_collector(env_id, algo);
                (p.recording_after, p.shaping)
            }
        };
        let warmup = self.warmup_episodes.unwrap_or(protocol_warmup);
        let shaping = match self.energy_shaping {
            Some(0.0) => None,
            Some(scale) => Some(shaping::ShapingConfig::MountainCarEnergy { scale }),
            None => protocol_shaping,
        };
        // Ours learns from the first recorded episode on; the authors' agents keep the
        // learning warm-up of their settings (40 or 100 episodes) whatever the recording
        // warm-up (their `dqn_acrobot_collect_trajectories` learned from episode 41 and
        // recorded from 201).
        let learning_warmup = |own: usize| match self.kind {
            CollectorKind::Paper => warmup,
            CollectorKind::Authors => own,
        };
        Ok(match &self.behaviour {
            Behaviour::Random => unreachable!("returned above"),
            Behaviour::Ddqn(c) => {
                let mut c = c.clone();
                c.warmup_episodes = learning_warmup(c.warmup_episodes);
                c.shaping = shaping;
                (Box::new(ddqn::Ddqn::new(&c, env, seed)?), warmup)
            }
            Behaviour::Ddpg(c) => {
                let mut c = c.clone();
                c.warmup_episodes = learning_warmup(c.warmup_episodes);
                c.shaping = shaping;
                (Box::new(ddpg::Ddpg::new(&c, env, seed)?), warmup)
            }
        })
    }
}

/// What an agent's loop reports to its caller (for a progress bar).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Env steps done.
    pub step: usize,
    /// Of how many.
    pub total: usize,
    /// Episodes finished.
    pub episodes: usize,
    /// Mean env return of the last 20 episodes, once there is one.
    pub recent_return: Option<f64>,
    /// ε (DDQN) or the noise's standard deviation (DDPG).
    pub exploration: f64,
}

/// What a finished training run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSummary {
    /// Every finished episode, in order.
    pub episodes: Vec<episodes::EpisodeRow>,
    /// The env step training resumed from (0 for a fresh run).
    pub resumed_from: usize,
    /// Gradient updates taken.
    pub updates: u64,
}

/// Hidden layers `hidden` between `input` and `output` units.
pub(crate) fn sizes(input: usize, hidden: &[usize], output: usize) -> Vec<usize> {
    let mut s = Vec::with_capacity(hidden.len() + 2);
    s.push(input);
    s.extend_from_slice(hidden);
    s.push(output);
    s
}

/// The index of the largest value, the first on ties (as `torch.argmax`).
pub(crate) fn argmax(row: &[f32]) -> usize {
    (1..row.len()).fold(0, |best, j| if row[j] > row[best] { j } else { best })
}

/// Check the settings every trainer here shares, naming the one that is wrong.
pub(crate) fn validate_run(
    schedule: &crate::run::Schedule,
    batch_size: usize,
    hidden: &[usize],
) -> Result<()> {
    schedule.validate()?;
    if schedule.threads != 1 {
        return Err(MadError::setting(
            "schedule.threads",
            format!(
                "the agents run on one thread (batches of ~100 rows are too small to split); got {}",
                schedule.threads
            ),
        ));
    }
    crate::limits::check_size("batch_size", batch_size, crate::limits::MAX_BATCH_SIZE)?;
    crate::limits::check_widths("hidden", hidden, true)
}

/// [`validate_run`], and the discount and Polyak factor of the off-policy agents.
pub(crate) fn validate_common(
    schedule: &crate::run::Schedule,
    gamma: f64,
    tau: f64,
    batch_size: usize,
    hidden: &[usize],
) -> Result<()> {
    validate_run(schedule, batch_size, hidden)?;
    if !(gamma.is_finite() && (0.0..=1.0).contains(&gamma)) {
        return Err(MadError::setting(
            "gamma",
            format!("must lie in [0, 1], got {gamma}"),
        ));
    }
    if !(tau.is_finite() && tau > 0.0 && tau <= 1.0) {
        return Err(MadError::setting(
            "tau",
            format!("must lie in (0, 1] (1 copies the online network), got {tau}"),
        ));
    }
    Ok(())
}

/// Check the schedule settings both off-policy agents share: `terminal_at_step` counts
/// from 1, and batches drawn without replacement need a full batch stored before the
/// first update.
pub(crate) fn validate_schedule(
    terminal_at_step: Option<usize>,
    replay: &crate::data::replay::ReplayConfig,
    learning_starts: usize,
    batch_size: usize,
) -> Result<()> {
    if terminal_at_step == Some(0) {
        return Err(MadError::setting(
            "terminal_at_step",
            "counts an episode's steps from 1; 0 names none (use null for the env's flags)",
        ));
    }
    // The buffer never holds more than its capacity: learning would never start.
    if learning_starts > replay.capacity {
        return Err(MadError::setting(
            "replay.capacity",
            format!(
                "{} transitions can never reach learning_starts {learning_starts}: the agent \
                 would never update; raise replay.capacity or lower learning_starts",
                replay.capacity
            ),
        ));
    }
    if replay.draw.unique && batch_size > replay.capacity {
        return Err(MadError::setting(
            "replay.capacity",
            format!(
                "batches drawn without replacement (replay.draw.unique) need batch_size \
                 {batch_size} distinct transitions, more than the {} the buffer holds",
                replay.capacity
            ),
        ));
    }
    if replay.draw.unique && learning_starts < batch_size {
        return Err(MadError::setting(
            "learning_starts",
            format!(
                "batches drawn without replacement (replay.draw.unique) need a full batch \
                 stored first: learning_starts {learning_starts} < batch_size {batch_size}"
            ),
        ));
    }
    Ok(())
}
