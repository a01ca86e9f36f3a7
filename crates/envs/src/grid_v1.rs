//! GridWorld-v1: the GridWorld of the authors' code (their `PointmassEnv`), the domain of
//! the paper's Fig. 4.
//!
//! This follows `Envs/PointmassEnv.py` of the authors' repository
//! (`lorenzosteccanella/SRL`) and the 50-step episodes of its planning scripts
//! (`PointmassEnv(max_n_steps_episode=50)`), not the paper's text, which describes a
//! 40×40 grid (that is our [`crate::GridWorld`], `GridWorld-v0`). Departures from the
//! authors' env are listed in `docs/deviations.md`.
//!
//! ## Description
//! A point moves on the lattice of multiples of [`STEP_SIZE`] = 0.5 inside the square
//! [−10, 10]² ([`EXTENT`]): 41 × 41 = 1681 positions ([`LATTICE_SIDE`]). There are no walls.
//! The authors' dataset for it is 100 random-policy trajectories of 50 steps from the
//! origin (`mad collect --env GridWorld-v1 --episodes 100` collects one like it; theirs
//! stop early where the walk meets the goal drawn at reset).
//!
//! ## Action Space
//! `Discrete(5)`, in the authors' order: 0 up (y + 0.5), 1 right (x + 0.5), 2 down
//! (y − 0.5), 3 left (x − 0.5), 4 stay. A move that would leave [−10, 10] is clipped to
//! the boundary, so it leaves the point where it is (the authors' `np.clip`).
//!
//! ## Observation Space
//! `[x, y]` in the env's coordinates: `f32` in [−10, 10], always an exact multiple of 0.5
//! (x to the right, y up).
//!
//! ## Rewards
//! −1 per step, as on GridWorld-v0 (the authors' env returns 0: GCSL ignores it);
//! goal-reaching uses [`GoalEnv`]'s sparse reward.
//!
//! ## Starting State
//! Always the origin (0, 0); `reset` draws nothing from its RNG.
//!
//! ## Episode End
//! Never terminates by itself; truncated after 50 steps ([`EPISODE_STEPS`]). Goal-reaching
//! evaluation ends an episode at success (the authors' `done` on reaching the goal).
//!
//! ## Goal
//! Uniform over the 440 integer points (x, y ∈ {−10, …, 10}) other than the origin
//! ([`N_GOALS`]; the authors' rounding gives the edges ±10 half weight); success means
//! standing exactly on it. Distances in the authors' units
//! (L1 in coordinates, 0.5 per step) are [`crate::grid::coordinate_l1`].
//!
//! ## Version History
//! v1: the authors' `PointmassEnv`. v0 ([`crate::GridWorld`]) is our reading of the paper.

use crate::env::{check_state, expect_discrete, state_as_observed};
use crate::{Action, Env, EnvError, EnvSpec, GoalEnv, Rng, Space, Step};
use rand::Rng as _;

/// Positions lie in [−`EXTENT`, `EXTENT`] on both axes (the authors' `wh = 10`).
pub const EXTENT: f64 = 10.0;
/// Length of one move in coordinates (the authors' `0.5 * direction`).
pub const STEP_SIZE: f64 = 0.5;
/// Lattice points per axis: 2·10 / 0.5 + 1.
pub const LATTICE_SIDE: usize = 41;
/// Lattice offsets of the five actions, in action order (up, right, down, left, stay).
pub const MOVES: [(i64, i64); 5] = [(0, 1), (1, 0), (0, -1), (-1, 0), (0, 0)];
/// The registered episode length (the authors' planning scripts' `max_n_steps_episode`).
pub const EPISODE_STEPS: usize = 50;
/// Number of goals: the 21 × 21 integer points less the origin.
pub const N_GOALS: usize = 21 * 21 - 1;

/// Lattice index of the origin on each axis.
const ORIGIN: usize = (LATTICE_SIDE - 1) / 2;

/// The coordinate of lattice index `i` (0 ↦ −10, 40 ↦ 10); exact in `f32`.
pub fn coordinate(i: usize) -> f32 {
    assert!(
        i < LATTICE_SIDE,
        "lattice index {i} is not below {LATTICE_SIDE}"
    );
    // i − 20 is a small integer, so the product and the result are exact (and 0 is +0).
    (i as f32 - ORIGIN as f32) * STEP_SIZE as f32
}

/// The lattice index of coordinate `v`, `None` unless `v` is a multiple of 0.5 in
/// [−10, 10].
pub fn lattice_index(v: f64) -> Option<usize> {
    let scaled = v / STEP_SIZE + ORIGIN as f64;
    (v.is_finite() && scaled.fract() == 0.0 && (0.0..LATTICE_SIDE as f64).contains(&scaled))
        .then_some(scaled as usize)
}

/// The lattice point reached from `(i, j)` by action `a`, clipped to the square.
pub fn moved(i: usize, j: usize, a: usize) -> (usize, usize) {
    let (di, dj) = MOVES[a];
    let clip = |v: usize, d: i64| (v as i64 + d).clamp(0, LATTICE_SIDE as i64 - 1) as usize;
    (clip(i, di), clip(j, dj))
}

/// The authors' GridWorld (`GridWorld-v1`). State `[x, y]` in coordinates.
#[derive(Debug, Clone)]
pub struct GridWorldV1 {
    spec: EnvSpec,
    /// Lattice indices of the position (x, y).
    i: usize,
    j: usize,
}

impl Default for GridWorldV1 {
    fn default() -> Self {
        Self::new()
    }
}

impl GridWorldV1 {
    /// A new env at the origin.
    pub fn new() -> Self {
        let e = EXTENT as f32;
        GridWorldV1 {
            spec: EnvSpec {
                id: "GridWorld-v1".into(),
                observation_space: Space::box1(vec![-e, -e], vec![e, e]),
                action_space: Space::Discrete { n: MOVES.len() },
                max_episode_steps: Some(EPISODE_STEPS),
                action_bins: None,
            },
            i: ORIGIN,
            j: ORIGIN,
        }
    }

    /// Every goal, row by row from (−10, −10): the integer points other than the origin.
    pub fn goals() -> Vec<[f32; 2]> {
        (0..N_GOALS).map(goal_point).collect()
    }
}

/// Goal `k` of [`GridWorldV1::goals`]: integer point `k` of the 21 × 21 square in row
/// order, skipping the origin (point 220).
fn goal_point(k: usize) -> [f32; 2] {
    const SIDE: usize = 21;
    let origin = (SIDE * SIDE) / 2;
    let p = if k < origin { k } else { k + 1 };
    let integer = |v: usize| v as f32 - EXTENT as f32;
    [integer(p % SIDE), integer(p / SIDE)]
}

impl Env for GridWorldV1 {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, _rng: &mut Rng) -> Vec<f32> {
        // The authors' `reset` always puts the point at the origin.
        (self.i, self.j) = (ORIGIN, ORIGIN);
        self.observe()
    }

    fn step(&mut self, action: Action<'_>) -> Step {
        let a = expect_discrete(&self.spec.id, action, MOVES.len());
        (self.i, self.j) = moved(self.i, self.j, a);
        Step {
            obs: self.observe(),
            reward: -1.0,
            terminated: false,
            truncated: false,
        }
    }

    fn state(&self) -> Vec<f64> {
        self.observe().into_iter().map(f64::from).collect()
    }

    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(&self.spec.id, state, 2)?;
        let index = |v: f64, name: &str| {
            lattice_index(v).ok_or_else(|| EnvError::InvalidState {
                env: self.spec.id.clone(),
                reason: format!(
                    "{name} = {v} is not a lattice coordinate (a multiple of {STEP_SIZE} in [{}, {EXTENT}])",
                    -EXTENT
                ),
            })
        };
        let (i, j) = (index(state[0], "x")?, index(state[1], "y")?);
        (self.i, self.j) = (i, j);
        Ok(())
    }

    fn observe(&self) -> Vec<f32> {
        vec![coordinate(self.i), coordinate(self.j)]
    }

    /// The observation is the state, the point `[x, y]` (lattice coordinates are exact
    /// in `f32`).
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        Some(state_as_observed(&self.spec.id, obs, 2))
    }
}

impl GoalEnv for GridWorldV1 {
    fn sample_goal(&self, rng: &mut Rng) -> Vec<f32> {
        goal_point(rng.random_range(0..N_GOALS)).to_vec()
    }
    fn fixed_goal(&self) -> Option<Vec<f32>> {
        None
    }
    fn is_success(&self, achieved: &[f32], desired: &[f32]) -> bool {
        achieved == desired
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lattice_indices_and_coordinates_agree() {
        for i in 0..LATTICE_SIDE {
            assert_eq!(lattice_index(f64::from(coordinate(i))), Some(i));
        }
        assert_eq!(coordinate(0), -10.0);
        assert_eq!(coordinate(ORIGIN).to_bits(), 0.0f32.to_bits());
        assert_eq!(coordinate(40), 10.0);
        for bad in [10.5, -10.5, 0.25, f64::NAN, f64::INFINITY] {
            assert_eq!(lattice_index(bad), None, "{bad}");
        }
        assert_eq!(lattice_index(-0.0), Some(ORIGIN));
    }

    #[test]
    fn goals_are_the_integer_points_but_the_origin() {
        let goals = GridWorldV1::goals();
        assert_eq!(goals.len(), N_GOALS);
        assert_eq!(goals[0], [-10.0, -10.0]);
        assert_eq!(goals[N_GOALS - 1], [10.0, 10.0]);
        assert!(!goals.contains(&[0.0, 0.0]));
        let mut sorted = goals.clone();
        sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
        sorted.dedup();
        assert_eq!(sorted.len(), N_GOALS);
        assert!(goals.iter().flatten().all(|v| v.fract() == 0.0));
    }
}
