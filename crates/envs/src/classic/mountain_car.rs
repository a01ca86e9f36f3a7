//! MountainCar-v0 (Moore, 1990; Gymnasium `classic_control/mountain_car.py`).
//!
//! ## Description
//! A car in a valley must build momentum to reach the flag on the right hill.
//!
//! ## Action Space
//! `Discrete(3)`: 0 accelerates left, 1 does nothing, 2 accelerates right.
//!
//! ## Observation Space
//! `Box([-1.2, -0.07], [0.6, 0.07])`: position and velocity.
//!
//! ## Rewards
//! −1 on every step, including the terminating one.
//!
//! ## Starting State
//! Position ~ U[−0.6, −0.4), velocity 0.
//!
//! ## Episode End
//! Terminated when position ≥ 0.5 and velocity ≥ 0; truncated after 200 steps.
//! The left wall at −1.2 is inelastic (velocity set to 0); the right bound is not.
//!
//! ## Goal
//! The paper's fixed goal is the observation `[0.50427865, 0.02712902]`. Success (an
//! informational figure: the paper scores this task by the env's return) is an L2 distance
//! in observation coordinates of at most [`SUCCESS_RADIUS`].
//!
//! ## Version History
//! v0: Gymnasium 1.4 (the dynamics are unchanged since gym 0.x).

use crate::env::{check_state, expect_discrete, l2_distance, state_as_observed};
use crate::{Action, Env, EnvError, EnvSpec, GoalEnv, Rng, Space, Step};
use rand::Rng as _;

const FORCE: f64 = 0.001;
const GRAVITY: f64 = 0.0025;
pub(crate) const MIN_POSITION: f64 = -1.2;
pub(crate) const MAX_POSITION: f64 = 0.6;
pub(crate) const MAX_SPEED: f64 = 0.07;
const GOAL_POSITION: f64 = 0.5;
const GOAL_VELOCITY: f64 = 0.0;
/// The paper's goal state for MountainCar (Steccanella & Jonsson 2022, "Experiments").
pub const PAPER_GOAL: [f32; 2] = [0.504_278_65, 0.027_129_02];
/// Goal tolerance in observation coordinates (our choice; the paper defines none).
pub const SUCCESS_RADIUS: f64 = 0.05;

/// The state `[position, velocity]` after action `a` (0, 1 or 2) from `state`: the step
/// function itself, for [`crate::oracle::cells`] to search through.
pub(crate) fn transition(state: [f64; 2], a: usize) -> [f64; 2] {
    let [position, velocity] = state;
    // Both terms are summed first and the cosine uses the old position (Gymnasium).
    let mut v = velocity + ((a as f64 - 1.0) * FORCE + (3.0 * position).cos() * (-GRAVITY));
    v = v.clamp(-MAX_SPEED, MAX_SPEED);
    let p = (position + v).clamp(MIN_POSITION, MAX_POSITION);
    if p == MIN_POSITION && v < 0.0 {
        v = 0.0;
    }
    [p, v]
}

/// Whether `state` ends an episode: position ≥ 0.5 and velocity ≥ 0.
pub(crate) fn is_terminal(state: [f64; 2]) -> bool {
    state[0] >= GOAL_POSITION && state[1] >= GOAL_VELOCITY
}

/// MountainCar-v0. State `[position, velocity]`.
#[derive(Debug, Clone)]
pub struct MountainCar {
    spec: EnvSpec,
    position: f64,
    velocity: f64,
}

impl Default for MountainCar {
    fn default() -> Self {
        Self::new()
    }
}

impl MountainCar {
    /// A new env in state `[-0.5, 0]` (call `reset` to start an episode).
    pub fn new() -> Self {
        MountainCar {
            spec: EnvSpec {
                id: "MountainCar-v0".into(),
                observation_space: Space::box1(
                    vec![MIN_POSITION as f32, -MAX_SPEED as f32],
                    vec![MAX_POSITION as f32, MAX_SPEED as f32],
                ),
                action_space: Space::Discrete { n: 3 },
                max_episode_steps: Some(200),
                action_bins: None,
            },
            position: -0.5,
            velocity: 0.0,
        }
    }
}

impl Env for MountainCar {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        self.position = rng.random_range(-0.6..-0.4);
        self.velocity = 0.0;
        self.observe()
    }

    fn step(&mut self, action: Action<'_>) -> Step {
        let a = expect_discrete(&self.spec.id, action, 3);
        let [p, v] = transition([self.position, self.velocity], a);
        self.position = p;
        self.velocity = v;
        Step {
            obs: self.observe(),
            reward: -1.0,
            terminated: is_terminal([p, v]),
            truncated: false,
        }
    }

    fn state(&self) -> Vec<f64> {
        vec![self.position, self.velocity]
    }

    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(&self.spec.id, state, 2)?;
        self.position = state[0];
        self.velocity = state[1];
        Ok(())
    }

    fn observe(&self) -> Vec<f32> {
        vec![self.position as f32, self.velocity as f32]
    }

    /// The observation is the state `[position, velocity]`.
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        Some(state_as_observed(&self.spec.id, obs, 2))
    }
}

impl GoalEnv for MountainCar {
    fn sample_goal(&self, _rng: &mut Rng) -> Vec<f32> {
        PAPER_GOAL.to_vec()
    }
    fn fixed_goal(&self) -> Option<Vec<f32>> {
        Some(PAPER_GOAL.to_vec())
    }
    fn is_success(&self, achieved: &[f32], desired: &[f32]) -> bool {
        l2_distance(achieved, desired) <= SUCCESS_RADIUS
    }
}
