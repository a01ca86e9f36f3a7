//! The time limit as a wrapper, as Gymnasium's `TimeLimit`: the raw env never truncates.

use crate::{Action, Env, EnvError, EnvSpec, GoalEnv, Rng, Step};

/// Truncates an episode after `max_episode_steps` steps.
///
/// The counter starts at 0 on `reset` and goes up by one per step;
/// `truncated = elapsed >= max_episode_steps` after the increment, independent of
/// `terminated` (both are true when the goal is reached on the last allowed step).
/// Stepping before the first `reset`/`set_state`, or after the episode ended, panics:
/// that is a bug in the caller (Gymnasium's `OrderEnforcing`).
#[derive(Debug, Clone)]
pub struct TimeLimit<E> {
    env: E,
    /// The inner env's spec with this wrapper's limit in `max_episode_steps`: what every
    /// reader of the spec (a dataset's row bound, an evaluation's horizon) must see.
    spec: EnvSpec,
    max_episode_steps: usize,
    elapsed_steps: usize,
    episode_open: bool,
}

impl<E: Env> TimeLimit<E> {
    /// Wrap `env` with its registered limit.
    ///
    /// # Panics
    /// If the env registers no limit; use [`TimeLimit::with_limit`] then.
    pub fn new(env: E) -> Self {
        let max = env
            .spec()
            .max_episode_steps
            .expect("env registers no time limit; use TimeLimit::with_limit");
        Self::with_limit(env, max)
    }

    /// Wrap `env` with an explicit limit (e.g. a shorter goal-reaching horizon).
    pub fn with_limit(env: E, max_episode_steps: usize) -> Self {
        let mut spec = env.spec().clone();
        spec.max_episode_steps = Some(max_episode_steps);
        TimeLimit {
            env,
            spec,
            max_episode_steps,
            elapsed_steps: 0,
            episode_open: false,
        }
    }

    /// Steps taken in the current episode.
    pub fn elapsed_steps(&self) -> usize {
        self.elapsed_steps
    }

    /// Set the step counter (conformance tests and resumed episodes need it).
    pub fn set_elapsed_steps(&mut self, t: usize) {
        self.elapsed_steps = t;
    }

    /// The limit this wrapper enforces.
    pub fn max_episode_steps(&self) -> usize {
        self.max_episode_steps
    }

    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.env
    }

    /// The wrapped env, mutably.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }

    /// Unwrap.
    pub fn into_inner(self) -> E {
        self.env
    }
}

impl<E: Env> Env for TimeLimit<E> {
    /// The inner env's spec, with this wrapper's limit as `max_episode_steps`.
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        self.elapsed_steps = 0;
        self.episode_open = true;
        self.env.reset(rng)
    }

    fn step(&mut self, action: Action<'_>) -> Step {
        assert!(
            self.episode_open,
            "{}: step() called before reset() or after the episode ended",
            self.env.spec().id
        );
        let mut step = self.env.step(action);
        self.elapsed_steps += 1;
        step.truncated = self.elapsed_steps >= self.max_episode_steps;
        if step.done() {
            self.episode_open = false;
        }
        step
    }

    fn state(&self) -> Vec<f64> {
        self.env.state()
    }

    /// Restores the inner state and opens an episode; the step counter is left as it is.
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        self.env.set_state(state)?;
        self.episode_open = true;
        Ok(())
    }

    fn observe(&self) -> Vec<f32> {
        self.env.observe()
    }
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        self.env.state_from_observation(obs)
    }
}

impl<E: GoalEnv> GoalEnv for TimeLimit<E> {
    crate::env::forward_goal_env!(env);
}
