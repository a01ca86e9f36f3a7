//! Ground truth: the exact Minimum Action Distance between states, where it can be
//! computed by search over an env's finite state space (GridWorld-v0, GridWorld-v1, every
//! `grid:PATH` map, KeyDoor-v0). Evaluations of distances and goal-reaching use it as their
//! oracle.
//!
//! [`GroundTruth::distances_from`] is one breadth-first search through the env's own
//! transition function; the MAD is directed (on KeyDoor the key cannot be dropped), and
//! [`GroundTruth::symmetric`] says when every move can be undone. Distances are in steps;
//! [`crate::grid::coordinate_l1`] gives a grid's distances in its own coordinate units
//! (GridWorld-v1: 0.5 per step).

use crate::key_door::KeyDoorState;
use crate::{grid_v1, EnvError, EnvId, GridMap, GridWorld, KeyDoor};
use std::collections::{HashMap, VecDeque};

/// The distance [`GroundTruth::distances_from`] gives an unreachable state.
pub const UNREACHABLE: u32 = u32::MAX;

/// The states of an env and the exact MAD between them.
#[derive(Debug, Clone)]
pub struct GroundTruth {
    /// Observation of each state.
    pub observations: Vec<Vec<f32>>,
    /// `succ[s]`: the successor of state `s` under each action.
    successors: Vec<Vec<usize>>,
    /// State of each observation (bit patterns of its components).
    index: HashMap<Vec<u32>, usize>,
    /// Whether every move can be undone (grids), so d(s → s′) = d(s′ → s).
    pub symmetric: bool,
}

impl GroundTruth {
    /// Enumerate the states of `env` (a grid world, map or KeyDoor).
    pub fn new(env: &EnvId) -> Result<Self, EnvError> {
        match env {
            EnvId::GridWorldV0 => Ok(Self::grid(GridWorld::paper().map())),
            EnvId::GridWorldV1 => Ok(Self::lattice()),
            EnvId::GridMap(p) => Ok(Self::grid(GridWorld::from_file(p)?.map())),
            EnvId::KeyDoorV0 => Ok(Self::key_door(&KeyDoor::new())),
            other => Err(EnvError::InvalidSetting(format!(
                "the exact MAD is only computed for GridWorld-v0, GridWorld-v1, KeyDoor-v0 and grid:PATH maps, not {other}"
            ))),
        }
    }

    /// GridWorld-v1's 41 × 41 lattice, row by row from (−10, −10); staying and clipped
    /// moves at the boundary are self-loops, so every move can be undone.
    fn lattice() -> Self {
        let side = grid_v1::LATTICE_SIDE;
        let points: Vec<(usize, usize)> = (0..side)
            .flat_map(|j| (0..side).map(move |i| (i, j)))
            .collect();
        let successors = points
            .iter()
            .map(|&(i, j)| {
                (0..grid_v1::MOVES.len())
                    .map(|a| {
                        let (ni, nj) = grid_v1::moved(i, j, a);
                        nj * side + ni
                    })
                    .collect()
            })
            .collect();
        let observations = points
            .iter()
            .map(|&(i, j)| vec![grid_v1::coordinate(i), grid_v1::coordinate(j)])
            .collect();
        GroundTruth::with_index(observations, successors, true)
    }

    fn grid(map: &GridMap) -> Self {
        let cells = map.free_cells();
        let id: HashMap<(usize, usize), usize> =
            cells.iter().enumerate().map(|(i, &c)| (c, i)).collect();
        let successors = cells
            .iter()
            .map(|&(x, y)| (0..4).map(|a| id[&map.moved(x, y, a)]).collect())
            .collect();
        let observations = cells
            .iter()
            .map(|&(x, y)| vec![x as f32, y as f32])
            .collect();
        GroundTruth::with_index(observations, successors, true)
    }

    fn key_door(env: &KeyDoor) -> Self {
        let states = env.reachable_states();
        let id: HashMap<KeyDoorState, usize> =
            states.iter().enumerate().map(|(i, &s)| (s, i)).collect();
        let successors = states
            .iter()
            .map(|&s| (0..4).map(|a| id[&env.transition(s, a)]).collect())
            .collect();
        let observations = states
            .iter()
            .map(|s| vec![s.x as f32, s.y as f32, f32::from(u8::from(s.has_key))])
            .collect();
        GroundTruth::with_index(observations, successors, false)
    }

    fn with_index(
        observations: Vec<Vec<f32>>,
        successors: Vec<Vec<usize>>,
        symmetric: bool,
    ) -> Self {
        let index = observations
            .iter()
            .enumerate()
            .map(|(i, o)| (key(o), i))
            .collect();
        GroundTruth {
            observations,
            successors,
            index,
            symmetric,
        }
    }

    /// The state whose observation is `obs`, if any (`None` for an observation that is no
    /// state of the env, e.g. an off-lattice point on GridWorld-v1).
    pub fn state_of(&self, obs: &[f32]) -> Option<usize> {
        self.index.get(&key(obs)).copied()
    }

    /// The exact MAD from the state observed as `from` to the one observed as `to`; `None`
    /// when either is not a state of the env or `to` is unreachable from `from`.
    pub fn distance(&self, from: &[f32], to: &[f32]) -> Option<u32> {
        let (a, b) = (self.state_of(from)?, self.state_of(to)?);
        Some(self.distances_from(a)[b]).filter(|&d| d != UNREACHABLE)
    }

    /// Number of states.
    pub fn len(&self) -> usize {
        self.observations.len()
    }

    /// Whether there are no states.
    pub fn is_empty(&self) -> bool {
        self.observations.is_empty()
    }

    /// d(source → every state), `u32::MAX` where unreachable.
    pub fn distances_from(&self, source: usize) -> Vec<u32> {
        let mut dist = vec![UNREACHABLE; self.len()];
        dist[source] = 0;
        let mut queue = VecDeque::from([source]);
        while let Some(s) = queue.pop_front() {
            for &n in &self.successors[s] {
                if dist[n] == UNREACHABLE {
                    dist[n] = dist[s] + 1;
                    queue.push_back(n);
                }
            }
        }
        dist
    }
}

/// The index key of an observation: its components' bit patterns, with −0 read as +0 so
/// that a computed `-0.0` finds the origin.
fn key(obs: &[f32]) -> Vec<u32> {
    obs.iter().map(|&v| (v + 0.0).to_bits()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bfs_on_the_open_grid_is_manhattan() {
        let t = GroundTruth::new(&EnvId::GridWorldV0).unwrap();
        assert_eq!(t.len(), 1600);
        let d = t.distances_from(0);
        for (s, o) in t.observations.iter().enumerate() {
            assert_eq!(d[s], (o[0] + o[1]) as u32);
        }
        assert_eq!(t.distance(&[3.0, 4.0], &[10.0, 1.0]), Some(10));
        assert_eq!(t.distance(&[3.5, 4.0], &[10.0, 1.0]), None);
    }

    #[test]
    fn key_door_distances_go_through_the_key() {
        let env = KeyDoor::new();
        let t = GroundTruth::new(&EnvId::KeyDoorV0).unwrap();
        let ((kx, ky), (dx, dy)) = env.key_and_door();
        let find = |x: usize, y: usize, k: bool| {
            t.state_of(&[x as f32, y as f32, f32::from(u8::from(k))])
                .unwrap()
        };
        let start = find(dx - 1, dy, false);
        let through = find(dx + 1, dy, true);
        let d = t.distances_from(start);
        // To the key and back to the door, then one step past it.
        let to_key = (dx - 1 - kx) + (dy as i64 - ky as i64).unsigned_abs() as usize;
        assert_eq!(d[through] as usize, 2 * to_key + 2);
        // Without the key nothing lies beyond the door, and the key cannot be dropped.
        assert_eq!(t.distances_from(through)[start], UNREACHABLE);
        assert!(!t.symmetric);
    }

    #[test]
    fn bfs_on_the_lattice_is_manhattan_in_steps() {
        let t = GroundTruth::new(&EnvId::GridWorldV1).unwrap();
        assert_eq!(t.len(), 41 * 41);
        assert!(t.symmetric);
        let origin = t.state_of(&[0.0, 0.0]).unwrap();
        assert_eq!(t.state_of(&[-0.0, 0.0]), Some(origin));
        let d = t.distances_from(origin);
        for (s, o) in t.observations.iter().enumerate() {
            assert_eq!(f64::from(d[s]), 2.0 * f64::from(o[0].abs() + o[1].abs()));
        }
    }

    #[test]
    fn only_finite_envs_have_ground_truth() {
        assert!(GroundTruth::new(&EnvId::MountainCarV0).is_err());
    }
}
