//! SawyerReachXYZ: a kinematic surrogate of multiworld's `SawyerReachXYZEnv-v1`.
//!
//! ## Description
//! A Sawyer arm's hand must reach a 3-D goal. multiworld drives a MuJoCo mocap target and
//! lets the arm follow; here the hand *is* the target (perfect tracking), which keeps the
//! task's geometry, action semantics and goal distribution without a physics engine.
//! Every departure is listed in `docs/deviations.md`.
//!
//! ## Action Space
//! `Box(-1, 1, (3,))`: clipped to [−1, 1]³, scaled by [`ACTION_SCALE`] = 0.02 m, added to
//! the hand position; the result is clipped to the hand box.
//!
//! ## Observation Space
//! The 3-D hand position, inside the hand box [`HAND_LOW`]–[`HAND_HIGH`] (metres).
//!
//! ## Rewards
//! `−‖hand − goal‖₂` against the env's current goal (multiworld's `hand_distance`).
//!
//! ## Starting State
//! The hand at [`HAND_RESET`]; the goal drawn uniformly from the hand box.
//!
//! ## Episode End
//! Never terminates; truncated after 200 steps.
//!
//! ## Goal
//! Uniform in the hand box; success when `‖hand − goal‖₂ <` the env's threshold:
//! [`SUCCESS_THRESHOLD`] = 0.06 m (multiworld's `indicator_threshold`) for
//! `SawyerReachXYZ-v0` and [`SawyerReachXyz::new`], or any other radius through
//! [`SawyerReachXyz::with_threshold`]; the authors' scripts used
//! [`AUTHORS_SUCCESS_THRESHOLD`] = 0.01 m. The threshold changes only the success test (and
//! so where goal-reaching evaluation ends an episode), not the MDP, so the id stays
//! `SawyerReachXYZ-v0` and data and models carry over between thresholds; reports of
//! success rates should say which threshold they used.
//!
//! ## Version History
//! v0: this surrogate (multiworld's original is `SawyerReachXYZEnv-v1`).

use crate::env::{check_state, expect_obs_width, l2_distance};
use crate::{Action, Env, EnvError, EnvSpec, GoalEnv, Rng, Space, Step};
use rand::Rng as _;

/// Metres per unit of action.
pub const ACTION_SCALE: f64 = 0.02;
/// Lower corner of the hand (and goal) box.
pub const HAND_LOW: [f64; 3] = [-0.2, 0.55, 0.05];
/// Upper corner of the hand (and goal) box.
pub const HAND_HIGH: [f64; 3] = [0.2, 0.75, 0.3];
/// Where a reset puts the hand.
pub const HAND_RESET: [f64; 3] = [0.0, 0.6, 0.2];
/// Success radius in metres of `SawyerReachXYZ-v0`: multiworld's `indicator_threshold`.
pub const SUCCESS_THRESHOLD: f64 = 0.06;
/// The success radius in metres of the authors' Sawyer scripts, stricter than multiworld's.
pub const AUTHORS_SUCCESS_THRESHOLD: f64 = 0.01;

/// The surrogate env. State `[hand_x, hand_y, hand_z, goal_x, goal_y, goal_z]`.
#[derive(Debug, Clone)]
pub struct SawyerReachXyz {
    spec: EnvSpec,
    hand: [f64; 3],
    goal: [f64; 3],
    /// Success radius in metres (not part of the state: it never changes).
    threshold: f64,
}

impl Default for SawyerReachXyz {
    fn default() -> Self {
        Self::new()
    }
}

fn to_f32(v: [f64; 3]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

impl SawyerReachXyz {
    /// A new env with the hand at its reset position and multiworld's success radius
    /// [`SUCCESS_THRESHOLD`] (`SawyerReachXYZ-v0`).
    pub fn new() -> Self {
        SawyerReachXyz {
            spec: EnvSpec {
                id: "SawyerReachXYZ-v0".into(),
                observation_space: Space::box1(to_f32(HAND_LOW), to_f32(HAND_HIGH)),
                action_space: Space::box1(vec![-1.0; 3], vec![1.0; 3]),
                max_episode_steps: Some(200),
                action_bins: None,
            },
            hand: HAND_RESET,
            goal: HAND_RESET,
            threshold: SUCCESS_THRESHOLD,
        }
    }

    /// The same env with success radius `threshold` metres, e.g.
    /// [`AUTHORS_SUCCESS_THRESHOLD`]; the id stays `SawyerReachXYZ-v0` (same MDP). Wrap
    /// it in [`crate::TimeLimit::new`] for the registered 200-step limit.
    ///
    /// # Errors
    /// [`EnvError::InvalidSetting`] unless `threshold` is finite and positive.
    pub fn with_threshold(threshold: f64) -> Result<Self, EnvError> {
        // The box's diagonal: a radius that wide counts every goal as reached from every
        // hand position, so every episode would end at its reset without a step.
        let diagonal = HAND_LOW
            .iter()
            .zip(&HAND_HIGH)
            .map(|(lo, hi)| (hi - lo) * (hi - lo))
            .sum::<f64>()
            .sqrt();
        if !(threshold.is_finite() && threshold > 0.0 && threshold < diagonal) {
            return Err(EnvError::InvalidSetting(format!(
                "the Sawyer success threshold must be a distance in metres > 0 and below the \
                 {diagonal:.3} m diagonal of the hand's box (wider counts every goal as reached \
                 at reset), got {threshold} (multiworld's is {SUCCESS_THRESHOLD}, the authors' \
                 {AUTHORS_SUCCESS_THRESHOLD})"
            )));
        }
        Ok(SawyerReachXyz {
            threshold,
            ..Self::new()
        })
    }

    /// The success radius in metres.
    pub fn success_threshold(&self) -> f64 {
        self.threshold
    }

    /// Set the goal that the env's own reward measures against.
    pub fn set_goal(&mut self, goal: [f64; 3]) {
        self.goal = goal;
    }

    fn uniform_in_box(rng: &mut Rng) -> [f64; 3] {
        std::array::from_fn(|i| rng.random_range(HAND_LOW[i]..=HAND_HIGH[i]))
    }
}

impl Env for SawyerReachXyz {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        self.hand = HAND_RESET;
        self.goal = Self::uniform_in_box(rng);
        self.observe()
    }

    fn step(&mut self, action: Action<'_>) -> Step {
        let a = match action {
            Action::Continuous(a) if a.len() == 3 => a,
            other => panic!("{}: action {other:?} is not a 3-D vector", self.spec.id),
        };
        for i in 0..3 {
            let delta = f64::from(a[i]).clamp(-1.0, 1.0) * ACTION_SCALE;
            self.hand[i] = (self.hand[i] + delta).clamp(HAND_LOW[i], HAND_HIGH[i]);
        }
        let obs = self.observe();
        Step {
            reward: -l2_distance(&obs, &to_f32(self.goal)),
            obs,
            terminated: false,
            truncated: false,
        }
    }

    fn state(&self) -> Vec<f64> {
        self.hand.iter().chain(&self.goal).copied().collect()
    }

    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(&self.spec.id, state, 6)?;
        for (i, &v) in state.iter().enumerate() {
            let (lo, hi) = (HAND_LOW[i % 3], HAND_HIGH[i % 3]);
            if !(lo..=hi).contains(&v) {
                return Err(EnvError::InvalidState {
                    env: self.spec.id.clone(),
                    reason: format!("component {i} = {v} lies outside the hand box [{lo}, {hi}]"),
                });
            }
        }
        self.hand.copy_from_slice(&state[..3]);
        self.goal.copy_from_slice(&state[3..]);
        Ok(())
    }

    fn observe(&self) -> Vec<f32> {
        to_f32(self.hand)
    }

    /// The hand from the observation, and the env's current goal: the goal is not
    /// observed, and it changes no transition, only the reward (measured against it).
    /// A coordinate equal to a face of the hand box rounded to `f32` is that face (the
    /// hand clipped against it), so every observation inside the box is a state.
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        expect_obs_width(&self.spec.id, obs, 3);
        let hand = (0..3).map(|i| {
            let face = [HAND_LOW[i], HAND_HIGH[i]]
                .into_iter()
                .find(|&f| f as f32 == obs[i]);
            face.unwrap_or(f64::from(obs[i]))
        });
        Some(hand.chain(self.goal).collect())
    }
}

impl GoalEnv for SawyerReachXyz {
    fn sample_goal(&self, rng: &mut Rng) -> Vec<f32> {
        to_f32(Self::uniform_in_box(rng))
    }
    fn fixed_goal(&self) -> Option<Vec<f32>> {
        None
    }
    fn is_success(&self, achieved: &[f32], desired: &[f32]) -> bool {
        l2_distance(achieved, desired) < self.threshold
    }
    fn compute_reward(&self, achieved: &[f32], desired: &[f32]) -> f64 {
        -l2_distance(achieved, desired)
    }
}
