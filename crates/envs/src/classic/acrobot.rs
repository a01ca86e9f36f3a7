//! Acrobot-v1 (Sutton, 1996; Gymnasium `classic_control/acrobot.py`, "book" dynamics).
//!
//! ## Description
//! Two links hang from a pivot; torque on the joint between them must swing the tip
//! above a line one link length over the pivot.
//!
//! ## Action Space
//! `Discrete(3)`: torque −1, 0, +1 on the middle joint.
//!
//! ## Observation Space
//! `[cos θ1, sin θ1, cos θ2, sin θ2, θ̇1, θ̇2]`, bounds ±[1, 1, 1, 1, 4π, 9π].
//!
//! ## Rewards
//! −1 per step, 0 on the terminating step.
//!
//! ## Starting State
//! Every state component ~ U[−0.1, 0.1), rounded to `f32` (as Gymnasium stores it).
//!
//! ## Episode End
//! Terminated when `−cos θ1 − cos(θ1 + θ2) > 1`; truncated after 500 steps.
//!
//! ## Goal
//! The paper's fixed goal is the observation `[-0.9661, 0.2581, 0.8875, 0.4607, -1.8354, -5.0]`;
//! success (informational) is an L2 distance of at most [`SUCCESS_RADIUS`].
//!
//! ## Version History
//! v1: Gymnasium 1.4. One RK4 step of 0.2 s per action, no sub-steps; angles wrapped and
//! speeds clamped only after the step.

use crate::env::{check_state, expect_discrete, expect_obs_width, l2_distance};
use crate::{Action, Env, EnvError, EnvSpec, GoalEnv, Rng, Space, Step};
use rand::Rng as _;
use std::f64::consts::PI;

const DT: f64 = 0.2;
const LINK_LENGTH_1: f64 = 1.0;
const LINK_MASS_1: f64 = 1.0;
const LINK_MASS_2: f64 = 1.0;
const LINK_COM_POS_1: f64 = 0.5;
const LINK_COM_POS_2: f64 = 0.5;
const LINK_MOI: f64 = 1.0;
const MAX_VEL_1: f64 = 4.0 * PI;
const MAX_VEL_2: f64 = 9.0 * PI;
const TORQUES: [f64; 3] = [-1.0, 0.0, 1.0];
/// The paper's goal observation for Acrobot ("Experiments").
pub const PAPER_GOAL: [f32; 6] = [-0.9661, 0.2581, 0.8875, 0.4607, -1.8354, -5.0];
/// Goal tolerance in observation coordinates (our choice; the paper defines none).
pub const SUCCESS_RADIUS: f64 = 0.5;

/// Acrobot-v1. State `[θ1, θ2, θ̇1, θ̇2]`.
#[derive(Debug, Clone)]
pub struct Acrobot {
    spec: EnvSpec,
    state: [f64; 4],
}

impl Default for Acrobot {
    fn default() -> Self {
        Self::new()
    }
}

impl Acrobot {
    /// A new env at rest hanging down.
    pub fn new() -> Self {
        let high = [1.0, 1.0, 1.0, 1.0, MAX_VEL_1 as f32, MAX_VEL_2 as f32];
        Acrobot {
            spec: EnvSpec {
                id: "Acrobot-v1".into(),
                observation_space: Space::box1(high.iter().map(|h| -h).collect(), high.to_vec()),
                action_space: Space::Discrete { n: 3 },
                max_episode_steps: Some(500),
                action_bins: None,
            },
            state: [0.0; 4],
        }
    }
}

/// Time derivative of `[θ1, θ2, θ̇1, θ̇2]` under torque `a`; the expression order is
/// Gymnasium's `_dsdt` so that rounding matches.
fn derivs(s: [f64; 4], a: f64) -> [f64; 4] {
    let (m1, m2) = (LINK_MASS_1, LINK_MASS_2);
    let l1 = LINK_LENGTH_1;
    let (lc1, lc2) = (LINK_COM_POS_1, LINK_COM_POS_2);
    let (i1, i2) = (LINK_MOI, LINK_MOI);
    let g = 9.8;
    let [theta1, theta2, dtheta1, dtheta2] = s;
    let d1 =
        m1 * (lc1 * lc1) + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * theta2.cos()) + i1 + i2;
    let d2 = m2 * (lc2 * lc2 + l1 * lc2 * theta2.cos()) + i2;
    let phi2 = m2 * lc2 * g * (theta1 + theta2 - PI / 2.0).cos();
    let phi1 = -m2 * l1 * lc2 * (dtheta2 * dtheta2) * theta2.sin()
        - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * theta2.sin()
        + (m1 * lc1 + m2 * l1) * g * (theta1 - PI / 2.0).cos()
        + phi2;
    let ddtheta2 = (a + d2 / d1 * phi1 - m2 * l1 * lc2 * (dtheta1 * dtheta1) * theta2.sin() - phi2)
        / (m2 * (lc2 * lc2) + i2 - (d2 * d2) / d1);
    let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    [dtheta1, dtheta2, ddtheta1, ddtheta2]
}

fn axpy(y: [f64; 4], h: f64, k: [f64; 4]) -> [f64; 4] {
    std::array::from_fn(|i| y[i] + h * k[i])
}

/// Wrap into [lo, hi] by whole periods, as Gymnasium's `wrap` (a loop, not fmod).
fn wrap(mut x: f64, lo: f64, hi: f64) -> f64 {
    let diff = hi - lo;
    while x > hi {
        x -= diff;
    }
    while x < lo {
        x += diff;
    }
    x
}

impl Env for Acrobot {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        // Gymnasium samples in f64 and stores the state as float32.
        for s in &mut self.state {
            *s = f64::from(rng.random_range(-0.1f64..0.1) as f32);
        }
        self.observe()
    }

    fn step(&mut self, action: Action<'_>) -> Step {
        let torque = TORQUES[expect_discrete(&self.spec.id, action, 3)];
        // One classical RK4 step over [0, DT] (Gymnasium's `rk4` with t = [0, dt]).
        let y0 = self.state;
        let dt2 = DT / 2.0;
        let k1 = derivs(y0, torque);
        let k2 = derivs(axpy(y0, dt2, k1), torque);
        let k3 = derivs(axpy(y0, dt2, k2), torque);
        let k4 = derivs(axpy(y0, DT, k3), torque);
        let mut ns: [f64; 4] =
            std::array::from_fn(|i| y0[i] + DT / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        ns[0] = wrap(ns[0], -PI, PI);
        ns[1] = wrap(ns[1], -PI, PI);
        ns[2] = ns[2].clamp(-MAX_VEL_1, MAX_VEL_1);
        ns[3] = ns[3].clamp(-MAX_VEL_2, MAX_VEL_2);
        self.state = ns;
        let terminated = -ns[0].cos() - (ns[1] + ns[0]).cos() > 1.0;
        Step {
            obs: self.observe(),
            reward: if terminated { 0.0 } else { -1.0 },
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
        let [t1, t2, d1, d2] = self.state;
        [t1.cos(), t1.sin(), t2.cos(), t2.sin(), d1, d2]
            .iter()
            .map(|&v| v as f32)
            .collect()
    }

    /// `θᵢ = atan2(sin θᵢ, cos θᵢ)` in (−π, π] and the two velocities: the state up to
    /// whole turns of the angles, which the dynamics and the goal test cannot tell apart
    /// (the env itself keeps the angles wrapped to [−π, π)).
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        expect_obs_width(&self.spec.id, obs, 6);
        let o = obs.iter().map(|&v| f64::from(v)).collect::<Vec<_>>();
        Some(vec![o[1].atan2(o[0]), o[3].atan2(o[2]), o[4], o[5]])
    }
}

impl GoalEnv for Acrobot {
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
