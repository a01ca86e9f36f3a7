//! Pendulum-v1 (Gymnasium 1.4) and Pendulum-v0 (gym 0.20, the version the paper used).
//!
//! ## Description
//! Swing a frictionless pendulum up and hold it upright with a bounded torque.
//!
//! ## Action Space
//! `Box(-2, 2, (1,))`: torque. Any value is accepted and clipped to [−2, 2] by the env.
//!
//! ## Observation Space
//! `[cos θ, sin θ, θ̇]`, bounds ±[1, 1, 8].
//!
//! ## Rewards
//! `−(angle_normalize(θ)² + 0.1 θ̇² + 0.001 u²)`, from the state before the step.
//!
//! ## Starting State
//! θ ~ U[−π, π), θ̇ ~ U[−1, 1).
//!
//! ## Episode End
//! Never terminates; truncated after 200 steps.
//!
//! ## Goal
//! The paper's fixed goal is the upright observation `[1, 0, 0]`; success (informational)
//! is an L2 distance of at most [`SUCCESS_RADIUS`].
//!
//! ## Version History
//! * v1: the new velocity is clipped to ±8 **before** it advances the angle.
//! * v0: the angle advances with the **unclipped** velocity, then the velocity is clipped;
//!   the gravity term is written `−15 sin(θ + π)`. The two differ whenever |θ̇| saturates.

use crate::env::{check_state, expect_obs_width, l2_distance};
use crate::{Action, Env, EnvError, EnvSpec, GoalEnv, Rng, Space, Step};
use rand::Rng as _;
use std::f64::consts::PI;

const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f64 = 2.0;
const DT: f64 = 0.05;
const G: f64 = 10.0;
const M: f64 = 1.0;
const L: f64 = 1.0;
/// Goal tolerance in observation coordinates (our choice; the paper defines none).
pub const SUCCESS_RADIUS: f64 = 0.1;

/// Which Pendulum update order to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PendulumVersion {
    /// gym 0.20's Pendulum-v0.
    V0,
    /// Gymnasium's Pendulum-v1.
    V1,
}

/// Pendulum. State `[θ, θ̇]`; θ is never wrapped (0 = upright).
#[derive(Debug, Clone)]
pub struct Pendulum {
    spec: EnvSpec,
    version: PendulumVersion,
    theta: f64,
    theta_dot: f64,
}

/// `((x + π) mod 2π) − π` with floor modulo, in [−π, π).
pub fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Pendulum {
    /// Pendulum of the given version.
    pub fn new(version: PendulumVersion) -> Self {
        let id = match version {
            PendulumVersion::V0 => "Pendulum-v0",
            PendulumVersion::V1 => "Pendulum-v1",
        };
        Pendulum {
            spec: EnvSpec {
                id: id.into(),
                observation_space: Space::box1(vec![-1.0, -1.0, -8.0], vec![1.0, 1.0, 8.0]),
                action_space: Space::box1(vec![-2.0], vec![2.0]),
                max_episode_steps: Some(200),
                action_bins: None,
            },
            version,
            theta: 0.0,
            theta_dot: 0.0,
        }
    }
}

impl Env for Pendulum {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        self.theta = rng.random_range(-PI..PI);
        self.theta_dot = rng.random_range(-1.0..1.0);
        self.observe()
    }

    fn step(&mut self, action: Action<'_>) -> Step {
        let u = match action {
            Action::Continuous([u]) => f64::from(*u).clamp(-MAX_TORQUE, MAX_TORQUE),
            other => panic!("{}: action {other:?} is not a 1-D torque", self.spec.id),
        };
        let (th, thdot) = (self.theta, self.theta_dot);
        let cost = angle_normalize(th).powi(2) + 0.1 * (thdot * thdot) + 0.001 * (u * u);
        match self.version {
            PendulumVersion::V1 => {
                let w = thdot + (3.0 * G / (2.0 * L) * th.sin() + 3.0 / (M * L * L) * u) * DT;
                let w = w.clamp(-MAX_SPEED, MAX_SPEED);
                self.theta = th + w * DT;
                self.theta_dot = w;
            }
            PendulumVersion::V0 => {
                let w =
                    thdot + (-3.0 * G / (2.0 * L) * (th + PI).sin() + 3.0 / (M * L * L) * u) * DT;
                self.theta = th + w * DT;
                self.theta_dot = w.clamp(-MAX_SPEED, MAX_SPEED);
            }
        }
        Step {
            obs: self.observe(),
            reward: -cost,
            terminated: false,
            truncated: false,
        }
    }

    fn state(&self) -> Vec<f64> {
        vec![self.theta, self.theta_dot]
    }

    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(&self.spec.id, state, 2)?;
        self.theta = state[0];
        self.theta_dot = state[1];
        Ok(())
    }

    fn observe(&self) -> Vec<f32> {
        vec![
            self.theta.cos() as f32,
            self.theta.sin() as f32,
            self.theta_dot as f32,
        ]
    }

    /// `θ = atan2(sin θ, cos θ)` in (−π, π] and `θ̇`: the state up to whole turns of θ,
    /// which neither the dynamics nor the reward (`angle_normalize`) can tell apart.
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        expect_obs_width(&self.spec.id, obs, 3);
        let [c, s, w] = [obs[0], obs[1], obs[2]].map(f64::from);
        Some(vec![s.atan2(c), w])
    }
}

impl GoalEnv for Pendulum {
    fn sample_goal(&self, _rng: &mut Rng) -> Vec<f32> {
        vec![1.0, 0.0, 0.0]
    }
    fn fixed_goal(&self) -> Option<Vec<f32>> {
        Some(vec![1.0, 0.0, 0.0])
    }
    fn is_success(&self, achieved: &[f32], desired: &[f32]) -> bool {
        l2_distance(achieved, desired) <= SUCCESS_RADIUS
    }
}
