//! The replay store both off-policy agents (DDQN, DDPG) fill, and the warm-up rule that
//! decides when they start learning from it. Each agent keeps its own loop and its own
//! reward (shaped or not); what they share is how a transition is stored (its flags from
//! [`EpisodeClock`], `terminal_at_step` applied) and when learning is due: enough
//! transitions stored (`learning_starts`) and the warm-up episodes over
//! (`warmup_episodes`, played and stored before the agent learns, as the authors'
//! collectors did). Nothing here draws from an RNG.

use super::schedule::{EpisodeClock, UpdateSchedule};
use crate::data::replay::{Replay, Transition};
use mad_envs::{Action, Step};

/// The settings of an agent's config that say how it stores and when it learns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct StoreRules {
    /// Transitions stored before the first update (at least 1).
    pub learning_starts: usize,
    /// Episodes played and stored before the first update.
    pub warmup_episodes: usize,
    /// Store this step of an episode (from 1) as terminal.
    pub terminal_at_step: Option<usize>,
    /// When the updates are due.
    pub update_schedule: UpdateSchedule,
}

/// A replay buffer with the episode clock and warm-up state of the agent filling it.
#[derive(Debug)]
pub(crate) struct ReplayStore {
    /// The transitions.
    pub replay: Replay,
    rules: StoreRules,
    /// Episodes ended by stored transitions (a checkpoint keeps it).
    pub episodes_seen: usize,
    /// The last stored transition was part of a warm-up episode.
    warming_up: bool,
    /// Steps of the episode in progress, for the burst and `terminal_at_step`.
    clock: EpisodeClock,
}

impl ReplayStore {
    /// An empty store under `rules`.
    pub fn new(replay: Replay, rules: StoreRules) -> Self {
        ReplayStore {
            replay,
            rules,
            episodes_seen: 0,
            warming_up: rules.warmup_episodes > 0,
            clock: EpisodeClock::default(),
        }
    }

    /// Store the transition `obs --action--> step` with the reward the agent learns from
    /// and its flags (the env's, or terminal at `terminal_at_step`).
    pub fn push(&mut self, obs: &[f32], action: Action<'_>, reward: f64, step: &Step) {
        let flags = self.clock.tick(step, self.rules.terminal_at_step);
        self.replay.push(Transition {
            obs,
            action,
            reward: reward as f32,
            next_obs: &step.obs,
            terminated: flags.terminated,
            truncated: flags.truncated,
        });
        // The transition belongs to a warm-up episode if fewer episodes ended before it.
        self.warming_up = self.episodes_seen < self.rules.warmup_episodes;
        if step.done() {
            self.episodes_seen += 1;
        }
    }

    /// Whether the agent learns at all yet: enough transitions stored and the warm-up
    /// episodes over.
    pub fn learning_due(&self) -> bool {
        self.replay.len() >= self.rules.learning_starts.max(1) && !self.warming_up
    }

    /// How many updates are due after the last stored transition: one per step, or, in
    /// bursts, the length of the episode it ended (none inside an episode).
    pub fn updates_due(&self) -> usize {
        self.clock
            .updates_due(self.rules.update_schedule, self.learning_due())
    }
}
