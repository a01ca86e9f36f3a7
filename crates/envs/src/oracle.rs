//! Ground truth: the Minimum Action Distance between states by search over a graph of
//! states. [`GroundTruth::new`] gives the *exact* MAD where an env's state space is finite
//! (GridWorld-v0, GridWorld-v1, every `grid:PATH` map, KeyDoor-v0); evaluations of
//! distances and goal-reaching use it as their oracle. [`GroundTruth::discretized`] gives an
//! *approximate* one for MountainCar-v0 over a grid of cells of its continuous state space
//! (module [`cells`]: what it approximates and how well); only distance evaluations use it.
//!
//! [`GroundTruth::distances_from`] is one breadth-first search through the env's own
//! transition function; the MAD is directed (on KeyDoor the key cannot be dropped,
//! MountainCar cannot brake at will), and [`GroundTruth::symmetric`] says when every move
//! can be undone. Distances are in steps; [`crate::grid::coordinate_l1`] gives a grid's
//! distances in its own coordinate units (GridWorld-v1: 0.5 per step).
//!
//! Pendulum (2-D as well) is not discretised yet; CartPole and Acrobot have 4-D states, where
//! a grid fine enough to follow their dynamics has too many cells for one BFS per state.

pub mod cells;

use crate::key_door::KeyDoorState;
use crate::{grid_v1, EnvError, EnvId, GridMap, GridWorld, KeyDoor};
use cells::{CellGrid, Discretization};
use std::collections::{HashMap, VecDeque};

/// The distance [`GroundTruth::distances_from`] gives an unreachable state.
pub const UNREACHABLE: u32 = u32::MAX;

/// The states of an env and the MAD between them: exact, or over cells.
#[derive(Debug, Clone)]
pub struct GroundTruth {
    /// Observation of each state (a cell's centre on a discretised env).
    pub observations: Vec<Vec<f32>>,
    /// `successors[s · n_actions + a]`: the successor of state `s` under action `a`.
    successors: Vec<usize>,
    n_actions: usize,
    /// How an observation finds its state, and what a distance means.
    lookup: Lookup,
    /// Whether every move can be undone (grids), so d(s → s′) = d(s′ → s).
    pub symmetric: bool,
}

/// How observations map to states.
#[derive(Debug, Clone)]
enum Lookup {
    /// A finite env: the state of each observation (bit patterns of its components), and
    /// the coordinate units per step (1 on the grids, 0.5 on GridWorld-v1).
    Exact {
        index: HashMap<Vec<u32>, usize>,
        unit: f64,
    },
    /// A discretised env: the cell an observation falls into, and the goal tolerance.
    Cells {
        grid: CellGrid,
        discretization: Discretization,
    },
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
                "the exact MAD is only computed for GridWorld-v0, GridWorld-v1, KeyDoor-v0 and grid:PATH maps, not {other}{}",
                if Self::discretizes(other) { " (it has a discretised one)" } else { "" }
            ))),
        }
    }

    /// Whether [`GroundTruth::discretized`] knows `env`.
    pub fn discretizes(env: &EnvId) -> bool {
        env.true_mad() == crate::TrueMad::Discretized
    }

    /// The MAD of a continuous env approximated over cells (MountainCar-v0; see
    /// [`cells`]). States are cells, observations their centres; any observation maps to
    /// the cell it falls into.
    pub fn discretized(env: &EnvId, discretization: Discretization) -> Result<Self, EnvError> {
        discretization.validate()?;
        match env {
            EnvId::MountainCarV0 => {
                let graph = cells::mountain_car(discretization.cells);
                Ok(GroundTruth {
                    observations: graph.observations,
                    successors: graph.successors,
                    n_actions: 3,
                    lookup: Lookup::Cells {
                        grid: graph.grid,
                        discretization,
                    },
                    symmetric: false,
                })
            }
            other => Err(EnvError::InvalidSetting(format!(
                "a discretised MAD is only computed for MountainCar-v0, not {other}"
            ))),
        }
    }

    /// Coordinate units per step on a finite env (1 on the grids, 0.5 on GridWorld-v1's
    /// lattice); `None` on a discretised one.
    pub fn step_unit(&self) -> Option<f64> {
        match &self.lookup {
            Lookup::Exact { unit, .. } => Some(*unit),
            Lookup::Cells { .. } => None,
        }
    }

    /// The cells of a discretised ground truth; `None` for an exact one.
    pub fn discretization(&self) -> Option<Discretization> {
        match &self.lookup {
            Lookup::Exact { .. } => None,
            Lookup::Cells { discretization, .. } => Some(*discretization),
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
        GroundTruth::with_index(observations, successors, true, grid_v1::STEP_SIZE)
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
        GroundTruth::with_index(observations, successors, true, 1.0)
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
        GroundTruth::with_index(observations, successors, false, 1.0)
    }

    fn with_index(
        observations: Vec<Vec<f32>>,
        successors: Vec<Vec<usize>>,
        symmetric: bool,
        unit: f64,
    ) -> Self {
        let index = observations
            .iter()
            .enumerate()
            .map(|(i, o)| (key(o), i))
            .collect();
        let n_actions = successors.first().map_or(0, Vec::len);
        assert!(
            successors.iter().all(|s| s.len() == n_actions),
            "every state has one successor per action"
        );
        GroundTruth {
            observations,
            successors: successors.concat(),
            n_actions,
            lookup: Lookup::Exact { index, unit },
            symmetric,
        }
    }

    /// The state whose observation is `obs`, if any: on a finite env `None` for an
    /// observation that is no state of it (e.g. an off-lattice point on GridWorld-v1); on a
    /// discretised one the cell `obs` falls into (clamped into the observation box), `None`
    /// only for a wrong length or a non-finite component.
    pub fn state_of(&self, obs: &[f32]) -> Option<usize> {
        match &self.lookup {
            Lookup::Exact { index, .. } => index.get(&key(obs)).copied(),
            Lookup::Cells { grid, .. } => {
                let x: Vec<f64> = obs.iter().map(|&v| f64::from(v)).collect();
                if x.len() == 2 {
                    grid.cell_of(&x)
                } else {
                    None
                }
            }
        }
    }

    /// The raw-state baseline between states `a` and `b`: the L1 distance of their
    /// coordinates in steps on a finite env (GridWorld-v1: 0.5 coordinate units a step), in
    /// cells along each dimension on a discretised one.
    pub fn manhattan(&self, a: usize, b: usize) -> f64 {
        match &self.lookup {
            Lookup::Exact { unit, .. } => {
                crate::grid::coordinate_l1(&self.observations[a], &self.observations[b]) / unit
            }
            Lookup::Cells { grid, .. } => {
                let (ca, cb) = (grid.coordinates(a), grid.coordinates(b));
                (0..2).map(|d| ca[d].abs_diff(cb[d]) as f64).sum()
            }
        }
    }

    /// The MAD from the state observed as `from` to the one observed as `to`; `None`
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

    /// d(source → every state), [`UNREACHABLE`] where unreachable. On a discretised env
    /// the distance to cell `c` is the one to the nearest cell within the goal tolerance of
    /// `c` (0 for every cell that near the source).
    pub fn distances_from(&self, source: usize) -> Vec<u32> {
        let mut dist = vec![UNREACHABLE; self.len()];
        dist[source] = 0;
        let mut queue = VecDeque::from([source]);
        while let Some(s) = queue.pop_front() {
            for &n in &self.successors[s * self.n_actions..(s + 1) * self.n_actions] {
                if dist[n] == UNREACHABLE {
                    dist[n] = dist[s] + 1;
                    queue.push_back(n);
                }
            }
        }
        if let Lookup::Cells {
            grid,
            discretization,
        } = &self.lookup
        {
            grid.dilate_min(&mut dist, discretization.tolerance);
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
