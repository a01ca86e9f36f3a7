//! CartPole-v0 and CartPole-v1 (Barto, Sutton & Anderson, 1983; Gymnasium
//! `classic_control/cartpole.py`).
//!
//! ## Description
//! A pole is hinged to a cart on a frictionless track; push the cart to keep it upright.
//!
//! ## Action Space
//! `Discrete(2)`: 1 pushes right (+10 N), 0 pushes left (−10 N).
//!
//! ## Observation Space
//! `[x, x_dot, theta, theta_dot]`, bounds ±[4.8, inf, 0.4189, inf] (they limit nothing).
//!
//! ## Rewards
//! +1 on every step, including the terminating one.
//!
//! ## Starting State
//! Every component ~ U[−0.05, 0.05).
//!
//! ## Episode End
//! Terminated when |x| > 2.4 or |theta| > 12° (strict); truncated after 200 steps (v0)
//! or 500 steps (v1). The versions differ only in that limit.
//!
//! ## Goal
//! The paper's fixed goal is the upright state `[0, 0, 0, 0]`; success (informational)
//! is an L2 distance of at most [`SUCCESS_RADIUS`] in observation coordinates.
//!
//! ## Version History
//! v0 and v1: Gymnasium 1.4; explicit Euler integration.

use crate::env::{check_state, expect_discrete, l2_distance, state_as_observed};
use crate::{Action, Env, EnvError, EnvSpec, GoalEnv, Rng, Space, Step};
use rand::Rng as _;

const GRAVITY: f64 = 9.8;
const MASS_CART: f64 = 1.0;
const MASS_POLE: f64 = 0.1;
const TOTAL_MASS: f64 = MASS_POLE + MASS_CART;
/// Half the pole's length, as Gymnasium names it `length`.
const LENGTH: f64 = 0.5;
const POLE_MASS_LENGTH: f64 = MASS_POLE * LENGTH;
const FORCE_MAG: f64 = 10.0;
const TAU: f64 = 0.02;
/// 12 degrees, computed the way Gymnasium writes it.
const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
const X_THRESHOLD: f64 = 2.4;
/// Goal tolerance in observation coordinates (our choice; the paper defines none).
pub const SUCCESS_RADIUS: f64 = 0.05;

/// CartPole-v0 / v1. State `[x, x_dot, theta, theta_dot]`.
#[derive(Debug, Clone)]
pub struct CartPole {
    spec: EnvSpec,
    state: [f64; 4],
}

impl CartPole {
    /// CartPole-v0 (200-step limit).
    pub fn v0() -> Self {
        Self::with_id("CartPole-v0", 200)
    }

    /// CartPole-v1 (500-step limit).
    pub fn v1() -> Self {
        Self::with_id("CartPole-v1", 500)
    }

    fn with_id(id: &str, max_steps: usize) -> Self {
        let high = [
            (X_THRESHOLD * 2.0) as f32,
            f32::INFINITY,
            (THETA_THRESHOLD * 2.0) as f32,
            f32::INFINITY,
        ];
        CartPole {
            spec: EnvSpec {
                id: id.into(),
                observation_space: Space::box1(high.iter().map(|h| -h).collect(), high.to_vec()),
                action_space: Space::Discrete { n: 2 },
                max_episode_steps: Some(max_steps),
                action_bins: None,
            },
            state: [0.0; 4],
        }
    }
}

impl Env for CartPole {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        for s in &mut self.state {
            *s = rng.random_range(-0.05..0.05);
        }
        self.observe()
    }

    fn step(&mut self, action: Action<'_>) -> Step {
        let a = expect_discrete(&self.spec.id, action, 2);
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = if a == 1 { FORCE_MAG } else { -FORCE_MAG };
        let (sin_theta, cos_theta) = theta.sin_cos();
        // The operation order follows Gymnasium's, so rounding matches.
        let temp = (force + POLE_MASS_LENGTH * (theta_dot * theta_dot) * sin_theta) / TOTAL_MASS;
        let theta_acc = (GRAVITY * sin_theta - cos_theta * temp)
            / (LENGTH * (4.0 / 3.0 - MASS_POLE * (cos_theta * cos_theta) / TOTAL_MASS));
        let x_acc = temp - POLE_MASS_LENGTH * theta_acc * cos_theta / TOTAL_MASS;
        // Explicit Euler: every update reads the old values.
        self.state = [
            x + TAU * x_dot,
            x_dot + TAU * x_acc,
            theta + TAU * theta_dot,
            theta_dot + TAU * theta_acc,
        ];
        let [x, _, theta, _] = self.state;
        // Gymnasium's four strict comparisons, kept literally (a NaN state does not terminate).
        #[allow(clippy::manual_range_contains)]
        let terminated = x < -X_THRESHOLD
            || x > X_THRESHOLD
            || theta < -THETA_THRESHOLD
            || theta > THETA_THRESHOLD;
        Step {
            obs: self.observe(),
            reward: 1.0,
            terminated,
            truncated: false,
        }
    }

    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }

    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(&self.spec.id, state, 4)?;
        self.state.copy_from_slice(state);
        Ok(())
    }

    fn observe(&self) -> Vec<f32> {
        self.state.iter().map(|&v| v as f32).collect()
    }

    /// The observation is the state `[x, ẋ, θ, θ̇]`.
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        Some(state_as_observed(&self.spec.id, obs, 4))
    }
}

impl GoalEnv for CartPole {
    fn sample_goal(&self, _rng: &mut Rng) -> Vec<f32> {
        vec![0.0; 4]
    }
    fn fixed_goal(&self) -> Option<Vec<f32>> {
        Some(vec![0.0; 4])
    }
    fn is_success(&self, achieved: &[f32], desired: &[f32]) -> bool {
        l2_distance(achieved, desired) <= SUCCESS_RADIUS
    }
}
