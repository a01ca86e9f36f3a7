//! KeyDoor: the paper's Fig. 1 domain, two rooms joined by a locked door.
//!
//! ## Description
//! The agent walks a grid of two rooms. Stepping on the key (`K`) picks it up; the door
//! (`D`) is a wall unless the agent holds the key. So the MAD between two cells depends
//! on whether the key is held, which is what the paper's Fig. 1 embedding shows.
//!
//! Layout ([`LAYOUT`], x to the right, y down, row 0 on top):
//! ```text
//! #############
//! #.....#.....#
//! #.....#.....#
//! #..K..D.....#
//! #.....#.....#
//! #.....#.....#
//! #############
//! ```
//! Key at (3, 3), door at (6, 3); left room x ∈ 1..=5, right room x ∈ 7..=11, y ∈ 1..=5.
//!
//! ## Action Space
//! `Discrete(4)`: up, right, down, left (as [`crate::grid::MOVES`]); blocked moves stay put.
//!
//! ## Observation Space
//! `[x, y, has_key]` as integer-valued `f32` (unscaled), has_key ∈ {0, 1}.
//!
//! ## Rewards
//! −1 per step (goal-reaching uses [`GoalEnv`]'s sparse reward).
//!
//! ## Starting State
//! A free cell of the left room other than the key, drawn uniformly, without the key.
//!
//! ## Episode End
//! Never terminates by itself; truncated after 50 steps.
//!
//! ## Goal
//! A state drawn uniformly from the states reachable from a start (cell × has_key);
//! success means matching all three components.

use crate::env::{check_state, expect_discrete, state_as_observed};
use crate::grid::{cell_coord, memory_path, GridMap, GRID_EPISODE_STEPS};
use crate::{Action, Env, EnvError, EnvSpec, GoalEnv, Rng, Space, Step};
use rand::Rng as _;

/// The map; `K` is the key and `D` the door.
pub const LAYOUT: &str = "\
#############
#.....#.....#
#.....#.....#
#..K..D.....#
#.....#.....#
#.....#.....#
#############
";

/// A KeyDoor state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct KeyDoorState {
    /// Column.
    pub x: usize,
    /// Row.
    pub y: usize,
    /// Whether the key has been picked up.
    pub has_key: bool,
}

/// The KeyDoor env. State `[x, y, has_key]`.
#[derive(Debug, Clone)]
pub struct KeyDoor {
    spec: EnvSpec,
    map: GridMap,
    key: (usize, usize),
    door: (usize, usize),
    starts: Vec<KeyDoorState>,
    reachable: Vec<KeyDoorState>,
    state: KeyDoorState,
}

impl Default for KeyDoor {
    fn default() -> Self {
        Self::new()
    }
}

impl KeyDoor {
    /// The paper's layout ([`LAYOUT`]).
    pub fn new() -> Self {
        let (map, markers) = GridMap::parse(LAYOUT, &memory_path(), &['K', 'D'])
            .expect("the built-in KeyDoor layout parses");
        let find = |c: char| {
            let m = markers
                .iter()
                .find(|m| m.symbol == c)
                .expect("layout has K and D");
            (m.x, m.y)
        };
        let (key, door) = (find('K'), find('D'));
        let starts: Vec<KeyDoorState> = map
            .free_cells()
            .into_iter()
            .filter(|&(x, _)| x < door.0)
            .filter(|&c| c != key)
            .map(|(x, y)| KeyDoorState {
                x,
                y,
                has_key: false,
            })
            .collect();
        let mut env = KeyDoor {
            spec: EnvSpec {
                id: "KeyDoor-v0".into(),
                observation_space: Space::box1(
                    vec![0.0, 0.0, 0.0],
                    vec![(map.width - 1) as f32, (map.height - 1) as f32, 1.0],
                ),
                action_space: Space::Discrete { n: 4 },
                max_episode_steps: Some(GRID_EPISODE_STEPS),
                action_bins: None,
            },
            state: starts[0],
            reachable: Vec::new(),
            starts,
            map,
            key,
            door,
        };
        env.reachable = env.reachable_states();
        env
    }

    /// The successor of `s` under move `a`: the door blocks unless the key is held, and
    /// entering the key cell picks the key up.
    pub fn transition(&self, s: KeyDoorState, a: usize) -> KeyDoorState {
        let (nx, ny) = self.map.moved(s.x, s.y, a);
        if (nx, ny) == self.door && !s.has_key {
            return s;
        }
        KeyDoorState {
            x: nx,
            y: ny,
            has_key: s.has_key || (nx, ny) == self.key,
        }
    }

    /// Every state reachable from a start state, in breadth-first order.
    pub fn reachable_states(&self) -> Vec<KeyDoorState> {
        let mut seen = std::collections::HashSet::new();
        let mut queue: std::collections::VecDeque<KeyDoorState> =
            self.starts.iter().copied().collect();
        seen.extend(self.starts.iter().copied());
        let mut order = Vec::new();
        while let Some(s) = queue.pop_front() {
            order.push(s);
            for a in 0..4 {
                let n = self.transition(s, a);
                if seen.insert(n) {
                    queue.push_back(n);
                }
            }
        }
        order
    }

    /// The current state.
    pub fn current(&self) -> KeyDoorState {
        self.state
    }

    /// The map (the door counts as a free cell).
    pub fn map(&self) -> &GridMap {
        &self.map
    }

    /// Key and door cells.
    pub fn key_and_door(&self) -> ((usize, usize), (usize, usize)) {
        (self.key, self.door)
    }
}

impl Env for KeyDoor {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        self.state = self.starts[rng.random_range(0..self.starts.len())];
        self.observe()
    }

    fn step(&mut self, action: Action<'_>) -> Step {
        let a = expect_discrete(&self.spec.id, action, 4);
        self.state = self.transition(self.state, a);
        Step {
            obs: self.observe(),
            reward: -1.0,
            terminated: false,
            truncated: false,
        }
    }

    fn state(&self) -> Vec<f64> {
        let s = self.state;
        vec![s.x as f64, s.y as f64, f64::from(u8::from(s.has_key))]
    }

    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(&self.spec.id, state, 3)?;
        let x = cell_coord(&self.spec.id, state[0], self.map.width, "x")?;
        let y = cell_coord(&self.spec.id, state[1], self.map.height, "y")?;
        let has_key = match state[2] {
            0.0 => false,
            1.0 => true,
            v => {
                return Err(EnvError::InvalidState {
                    env: self.spec.id.clone(),
                    reason: format!("has_key = {v} must be 0 or 1"),
                })
            }
        };
        if !self.map.is_free(x as i64, y as i64) {
            return Err(EnvError::InvalidState {
                env: self.spec.id.clone(),
                reason: format!("cell ({x}, {y}) is a wall"),
            });
        }
        self.state = KeyDoorState { x, y, has_key };
        Ok(())
    }

    fn observe(&self) -> Vec<f32> {
        let s = self.state;
        vec![s.x as f32, s.y as f32, f32::from(u8::from(s.has_key))]
    }

    /// The observation is the state `[x, y, has_key]`.
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        Some(state_as_observed(&self.spec.id, obs, 3))
    }
}

impl GoalEnv for KeyDoor {
    fn sample_goal(&self, rng: &mut Rng) -> Vec<f32> {
        let s = self.reachable[rng.random_range(0..self.reachable.len())];
        vec![s.x as f32, s.y as f32, f32::from(u8::from(s.has_key))]
    }
    fn fixed_goal(&self) -> Option<Vec<f32>> {
        None
    }
    fn is_success(&self, achieved: &[f32], desired: &[f32]) -> bool {
        achieved == desired
    }
}
