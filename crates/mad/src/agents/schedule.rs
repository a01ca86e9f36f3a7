//! When the off-policy agents (DDQN, DDPG) learn, and the episode-step rule of the flags
//! they store: what the authors' collectors did differently from our loops.
//!
//! * [`UpdateSchedule::EveryStep`] (ours, the paper's Table 2 agents): one gradient step
//!   after every env step.
//! * [`UpdateSchedule::EpisodeBurst`] (the authors' collectors, `Utils.py`): nothing while
//!   an episode runs, then as many updates as it had steps (`for _ in range(step):
//!   dqn.update()` after `store_episode`).
//!
//! `EpisodeClock` (crate-private) counts the steps of the episode in progress for both,
//! and rewrites the stored termination flag at a fixed step when asked (the authors
//! stored `"terminal": terminal or step == max_steps`, max_steps 200).

use mad_envs::Step;
use serde::{Deserialize, Serialize};

/// When an agent takes its gradient steps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UpdateSchedule {
    /// One update after every env step (once learning is due).
    #[default]
    EveryStep,
    /// After each episode, one update per step it had (once learning is due); none while
    /// it runs.
    EpisodeBurst,
}

/// The flags a transition is stored with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StoredFlags {
    /// Do not bootstrap from the next observation.
    pub terminated: bool,
    /// The step hit a time limit.
    pub truncated: bool,
}

/// The steps of the episode in progress, and the length of the one the last stored
/// transition ended.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct EpisodeClock {
    /// Steps stored in the episode in progress.
    steps: usize,
    /// The length of the episode the last stored transition ended, if it ended one.
    ended: Option<usize>,
}

impl EpisodeClock {
    /// Count the transition of `step`; returns the flags to store it with: the env's,
    /// except that step number `terminal_at_step` (from 1) of an episode is terminal, and
    /// then not truncated.
    pub fn tick(&mut self, step: &Step, terminal_at_step: Option<usize>) -> StoredFlags {
        self.steps += 1;
        let forced = terminal_at_step == Some(self.steps);
        let flags = StoredFlags {
            terminated: step.terminated || forced,
            truncated: step.truncated && !forced,
        };
        self.ended = None;
        if step.done() {
            self.ended = Some(self.steps);
            self.steps = 0;
        }
        flags
    }

    /// Gradient steps due after the last stored transition under `schedule`, when
    /// `learning` is due at all.
    pub fn updates_due(&self, schedule: UpdateSchedule, learning: bool) -> usize {
        match (learning, schedule) {
            (false, _) => 0,
            (true, UpdateSchedule::EveryStep) => 1,
            (true, UpdateSchedule::EpisodeBurst) => self.ended.unwrap_or(0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(terminated: bool, truncated: bool) -> Step {
        Step {
            obs: vec![0.0],
            reward: 1.0,
            terminated,
            truncated,
        }
    }

    #[test]
    fn a_burst_is_due_once_per_episode_with_its_length() {
        let mut clock = EpisodeClock::default();
        let burst = UpdateSchedule::EpisodeBurst;
        for _ in 0..6 {
            clock.tick(&step(false, false), None);
            assert_eq!(clock.updates_due(burst, true), 0);
            assert_eq!(clock.updates_due(UpdateSchedule::EveryStep, true), 1);
        }
        clock.tick(&step(true, false), None);
        assert_eq!(clock.updates_due(burst, true), 7);
        assert_eq!(clock.updates_due(burst, false), 0);
        // The next episode counts from 1 again.
        clock.tick(&step(false, false), None);
        assert_eq!(clock.updates_due(burst, true), 0);
        clock.tick(&step(false, true), None);
        assert_eq!(clock.updates_due(burst, true), 2);
    }

    #[test]
    fn the_terminal_step_is_stored_terminal_and_not_truncated() {
        let mut clock = EpisodeClock::default();
        for t in 1..200 {
            let flags = clock.tick(&step(false, false), Some(200));
            assert!(!flags.terminated && !flags.truncated, "step {t}");
        }
        // Step 200, cut by a time limit: terminal, so it does not bootstrap.
        let flags = clock.tick(&step(false, true), Some(200));
        assert_eq!(
            flags,
            StoredFlags {
                terminated: true,
                truncated: false
            }
        );
        // Without the rule the env's flags pass through.
        let flags = EpisodeClock::default().tick(&step(false, true), None);
        assert!(!flags.terminated && flags.truncated);
        // An episode that runs past the step (Acrobot-v1 under the authors' 201-step
        // loop): step 200 is terminal, step 201, cut, is a truncation.
        let mut clock = EpisodeClock::default();
        for _ in 1..200 {
            clock.tick(&step(false, false), Some(200));
        }
        assert!(clock.tick(&step(false, false), Some(200)).terminated);
        let last = clock.tick(&step(false, true), Some(200));
        assert!(!last.terminated && last.truncated);
    }
}
