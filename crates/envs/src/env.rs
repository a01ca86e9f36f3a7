//! The environment API: [`Env`] with Gymnasium's `reset`/`step` semantics, and [`GoalEnv`]
//! for goal-conditioned tasks.

use crate::{Action, EnvError, Rng, Space};

/// What one call of [`Env::step`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the step.
    pub obs: Vec<f32>,
    /// The environment's reward for this transition.
    pub reward: f64,
    /// The episode ended inside the MDP (goal reached, pole fell, ...).
    pub terminated: bool,
    /// The episode was cut by the time limit ([`crate::TimeLimit`]); raw envs never set it.
    pub truncated: bool,
}

impl Step {
    /// `terminated || truncated`: the episode is over either way.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// Static facts about an environment.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvSpec {
    /// Gymnasium-style id, e.g. `MountainCar-v0`.
    pub id: String,
    /// Observation space (always a flat `f32` box here).
    pub observation_space: Space,
    /// Action space.
    pub action_space: Space,
    /// The registered time limit; `None` means no limit.
    pub max_episode_steps: Option<usize>,
    /// Bins per dimension when a Box action space is presented as discrete
    /// ([`crate::Discretized`]); `None` for the env's own action space.
    pub action_bins: Option<usize>,
}

/// A Markov decision process with Gymnasium's semantics.
///
/// Every env of this crate keeps its full internal state as an `f64` vector that
/// [`Env::state`] returns and [`Env::set_state`] restores; `step` is a deterministic
/// function of that state and the action (randomness only enters through `reset`).
pub trait Env {
    /// Id, spaces and time limit.
    fn spec(&self) -> &EnvSpec;

    /// Start an episode, drawing the initial state from `rng`; returns its observation.
    fn reset(&mut self, rng: &mut Rng) -> Vec<f32>;

    /// Apply one action.
    ///
    /// # Panics
    /// If the action is of the wrong kind for the action space, or (for wrapped envs) if
    /// no episode was started: both are bugs in the caller.
    fn step(&mut self, action: Action<'_>) -> Step;

    /// The full internal state (Gymnasium's `env.unwrapped.state`).
    fn state(&self) -> Vec<f64>;

    /// Restore a state previously returned by [`Env::state`] (or any valid state).
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError>;

    /// The observation of the current state.
    fn observe(&self) -> Vec<f32>;

    /// The full state (as [`Env::state`] lays it out) whose observation is `obs`, for
    /// envs whose observation determines their state; `None` (the default) for envs
    /// whose observation does not. What replaying recorded transitions needs: set the
    /// state from observation t, step with action t, compare with observation t + 1.
    ///
    /// The state is built, not validated: [`Env::set_state`] refuses one that is not a
    /// state of the env (an off-lattice point, a wall cell, a hand outside its box).
    /// Components the observation does not carry but that do not affect the dynamics
    /// (SawyerReachXYZ's goal) are taken from the env's current state; each env's impl
    /// says which.
    ///
    /// # Panics
    /// If `obs` is not as wide as the observation space: a bug in the caller, which
    /// checks user data against the space first.
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        let _ = obs;
        None
    }
}

/// A goal-conditioned environment: goals live in "goal coordinates" that every env of
/// this crate takes to be its observation coordinates, so a goal is a state's observation.
pub trait GoalEnv: Env {
    /// The goal reached by an observation (here: the observation itself).
    fn achieved_goal(&self, obs: &[f32]) -> Vec<f32> {
        obs.to_vec()
    }

    /// A goal for a new episode: uniform over the env's goal set for multi-goal envs,
    /// the paper's fixed goal for the classic-control tasks.
    fn sample_goal(&self, rng: &mut Rng) -> Vec<f32>;

    /// The paper's fixed goal, for single-goal tasks.
    fn fixed_goal(&self) -> Option<Vec<f32>>;

    /// Whether `achieved` counts as reaching `desired` (see each env's docs for the rule).
    fn is_success(&self, achieved: &[f32], desired: &[f32]) -> bool;

    /// Goal-conditioned reward: sparse `0` on success and `-1` otherwise, unless an env
    /// documents a dense reward (SawyerReachXYZ: `-‖hand − goal‖₂`).
    fn compute_reward(&self, achieved: &[f32], desired: &[f32]) -> f64 {
        if self.is_success(achieved, desired) {
            0.0
        } else {
            -1.0
        }
    }
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn spec(&self) -> &EnvSpec {
        (**self).spec()
    }
    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        (**self).reset(rng)
    }
    fn step(&mut self, action: Action<'_>) -> Step {
        (**self).step(action)
    }
    fn state(&self) -> Vec<f64> {
        (**self).state()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        (**self).set_state(state)
    }
    fn observe(&self) -> Vec<f32> {
        (**self).observe()
    }
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        (**self).state_from_observation(obs)
    }
}

impl<E: GoalEnv + ?Sized> GoalEnv for Box<E> {
    crate::env::forward_goal_env!(as_ref());
}

/// The body of a `GoalEnv` impl that forwards every method to `self.<inner>`; wrappers
/// use it so the forwarding is written once.
macro_rules! forward_goal_env {
    ($($inner:tt)+) => {
        fn achieved_goal(&self, obs: &[f32]) -> Vec<f32> {
            self.$($inner)+.achieved_goal(obs)
        }
        fn sample_goal(&self, rng: &mut $crate::Rng) -> Vec<f32> {
            self.$($inner)+.sample_goal(rng)
        }
        fn fixed_goal(&self) -> Option<Vec<f32>> {
            self.$($inner)+.fixed_goal()
        }
        fn is_success(&self, achieved: &[f32], desired: &[f32]) -> bool {
            self.$($inner)+.is_success(achieved, desired)
        }
        fn compute_reward(&self, achieved: &[f32], desired: &[f32]) -> f64 {
            self.$($inner)+.compute_reward(achieved, desired)
        }
    };
}
pub(crate) use forward_goal_env;

/// Euclidean distance between two goal vectors (shared by the success tests).
pub fn l2_distance(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len(), "goal vectors differ in length");
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let d = f64::from(*x) - f64::from(*y);
            d * d
        })
        .sum::<f64>()
        .sqrt()
}

/// Check a state vector's length and finiteness; shared by every env's `set_state`.
pub(crate) fn check_state(id: &str, state: &[f64], len: usize) -> Result<(), EnvError> {
    if state.len() != len {
        return Err(EnvError::InvalidState {
            env: id.to_string(),
            reason: format!("expected {len} components, got {}", state.len()),
        });
    }
    if let Some(i) = state.iter().position(|v| !v.is_finite()) {
        return Err(EnvError::InvalidState {
            env: id.to_string(),
            reason: format!("component {i} is {} (must be finite)", state[i]),
        });
    }
    Ok(())
}

/// Check that `obs` has the observation width `len`, panicking with the env id otherwise
/// (a bug: callers check user data against the space first).
pub(crate) fn expect_obs_width(id: &str, obs: &[f32], len: usize) {
    assert_eq!(
        obs.len(),
        len,
        "{id}: an observation has {len} components, got {}",
        obs.len()
    );
}

/// An observation whose components are the state's, widened to `f64`.
pub(crate) fn state_as_observed(id: &str, obs: &[f32], len: usize) -> Vec<f64> {
    expect_obs_width(id, obs, len);
    obs.iter().map(|&v| f64::from(v)).collect()
}

/// Unwrap a discrete action, panicking with the env id on a continuous one (a bug).
pub(crate) fn expect_discrete(id: &str, action: Action<'_>, n: usize) -> usize {
    match action {
        Action::Discrete(a) if a < n => a,
        other => panic!("{id}: action {other:?} is not in Discrete({n})"),
    }
}
