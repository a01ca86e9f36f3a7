//! StochasticGrid: a grid whose moves slip and whose teleporters send the agent to one of
//! several exits at random, with its exact transition model, so that expected distances are
//! known: the ground truth for planning under stochastic transitions (the long-horizon
//! issue's "stochastic mazes"; OGBench's `pointmaze-teleport-*` in miniature).
//!
//! ## Description
//! An agent moves between the free cells of a [`GridMap`]. With probability `1 − slip` a
//! move goes where it was aimed; with probability `slip` it goes in one of the four
//! directions drawn uniformly (the aimed one included). A move into a wall stays put. A
//! move that lands on a teleporter continues to one of its exits, drawn uniformly.
//!
//! MAD counts a transition that happens with any positive probability as one step
//! (paper, Sec. 3), so it sees a teleporter as one step from each of its exits, a dead-end
//! pocket among them included: [`StochasticGrid::optimistic_steps`] is that distance,
//! [`StochasticGrid::expected_steps`] the expected number of steps of the best policy
//! (stochastic shortest paths, by value iteration), which is what an agent pays.
//!
//! ## Action Space
//! `Discrete(4)`: 0 up (y − 1), 1 right (x + 1), 2 down (y + 1), 3 left (x − 1).
//!
//! ## Observation Space
//! `[x, y]`, the cell, unscaled, as [`crate::GridWorld`].
//!
//! ## Randomness and state
//! Every env of this crate steps deterministically from its state. Here the state is
//! `[x, y, seed_hi, seed_lo, draws]`: the cell, a 64-bit seed drawn at `reset` (as two
//! 32-bit halves, exact in `f64`) and the number of draws made since. Each step's draws
//! are SplitMix64 of `seed + draws`, so restoring the state restores the future.
//!
//! ## Episode End
//! Never terminates by itself; truncated after [`STOCHASTIC_GRID_EPISODE_STEPS`] steps.

use crate::env::{check_state, expect_discrete};
use crate::grid::{cell_coord, GridMap, MOVES};
use crate::{Action, Env, EnvError, EnvSpec, GoalEnv, Rng, Space, Step};
use rand::Rng as _;

/// [`StochasticGrid::teleport_example`]'s map: the teleporter stands at (2, 1).
pub const TELEPORT_EXAMPLE_MAP: &str = "\
#############
#.....#.....#
#.....#.....#
#...........#
#.....#.....#
###########.#
#...........#
#############";

/// Goal-reaching episode length.
pub const STOCHASTIC_GRID_EPISODE_STEPS: usize = 200;
/// Value iteration stops when no value changes by more than this.
pub const VALUE_ITERATION_TOLERANCE: f64 = 1e-9;

/// A teleporter: landing on `at` continues to one of `exits`, uniformly.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Teleporter {
    /// The teleporter's cell.
    pub at: (usize, usize),
    /// Where it sends the agent, each with probability 1 / `exits.len()`.
    pub exits: Vec<(usize, usize)>,
}

/// The grid with slippery moves and teleporters (see the module docs).
#[derive(Debug, Clone)]
pub struct StochasticGrid {
    spec: EnvSpec,
    map: GridMap,
    slip: f64,
    teleporters: Vec<Teleporter>,
    free_cells: Vec<(usize, usize)>,
    x: usize,
    y: usize,
    seed: u64,
    draws: u64,
}

/// One uniform draw in [0, 1) from `seed + k` (SplitMix64's finalizer).
fn uniform(seed: u64, k: u64) -> f64 {
    let mut z = seed.wrapping_add(k.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

impl StochasticGrid {
    /// A stochastic grid over `map` registered under `id`; `slip` in [0, 1].
    pub fn new(
        id: String,
        map: GridMap,
        slip: f64,
        teleporters: Vec<Teleporter>,
    ) -> Result<Self, EnvError> {
        let invalid = |reason: String| EnvError::InvalidState {
            env: id.clone(),
            reason,
        };
        if !(0.0..=1.0).contains(&slip) {
            return Err(invalid(format!(
                "slip = {slip} is not a probability in [0, 1]"
            )));
        }
        let free = |(x, y): (usize, usize)| map.is_free(x as i64, y as i64);
        for t in &teleporters {
            if !free(t.at) {
                return Err(invalid(format!("teleporter {:?} is not a free cell", t.at)));
            }
            if t.exits.is_empty() {
                return Err(invalid(format!("teleporter {:?} has no exit", t.at)));
            }
            for &e in &t.exits {
                if !free(e) || teleporters.iter().any(|u| u.at == e) {
                    return Err(invalid(format!(
                        "teleporter {:?}'s exit {e:?} is not a free, non-teleporter cell",
                        t.at
                    )));
                }
            }
        }
        let free_cells: Vec<_> = map
            .free_cells()
            .into_iter()
            .filter(|c| !teleporters.iter().any(|t| t.at == *c))
            .collect();
        if free_cells.is_empty() {
            return Err(invalid("the map has no free cell to stand on".into()));
        }
        let spec = EnvSpec {
            id: id.clone(),
            observation_space: Space::box1(
                vec![0.0, 0.0],
                vec![(map.width - 1) as f32, (map.height - 1) as f32],
            ),
            action_space: Space::Discrete { n: 4 },
            max_episode_steps: Some(STOCHASTIC_GRID_EPISODE_STEPS),
            action_bins: None,
        };
        let (x, y) = free_cells[0];
        Ok(StochasticGrid {
            spec,
            map,
            slip,
            teleporters,
            free_cells,
            x,
            y,
            seed: 0,
            draws: 0,
        })
    }

    /// The teleport maze in miniature: two rooms joined by a door, and a dead-end corridor
    /// below them reached only from the right room's far side. A teleporter in the left
    /// room sends the agent to the right room's corner, to the corridor's far end, or to the
    /// left room's corner, each with probability 1/3. MAD sees the right room one step
    /// through it; an agent pays for the other two exits. Slip 0.1.
    pub fn teleport_example() -> Self {
        let map = GridMap::parse(TELEPORT_EXAMPLE_MAP, &crate::grid::memory_path(), &[])
            .expect("the built-in map parses")
            .0;
        let teleporter = Teleporter {
            at: (2, 1),
            exits: vec![(11, 1), (1, 6), (1, 4)],
        };
        Self::new("StochasticGrid-teleport".into(), map, 0.1, vec![teleporter])
            .expect("the built-in grid is valid")
    }

    /// The map.
    pub fn map(&self) -> &GridMap {
        &self.map
    }

    /// The cells an agent can stand on (free cells that are not teleporters), row by row.
    pub fn cells(&self) -> &[(usize, usize)] {
        &self.free_cells
    }

    fn teleported(&self, cell: (usize, usize)) -> Option<&Teleporter> {
        self.teleporters.iter().find(|t| t.at == cell)
    }

    /// The exact outcomes of move `a` from `cell`: `(cell, probability)`, merged per cell.
    pub fn outcomes(&self, cell: (usize, usize), a: usize) -> Vec<((usize, usize), f64)> {
        let mut out: Vec<((usize, usize), f64)> = Vec::new();
        let mut add = |c: (usize, usize), p: f64| match out.iter_mut().find(|(d, _)| *d == c) {
            Some((_, q)) => *q += p,
            None => out.push((c, p)),
        };
        for (m, p_move) in (0..MOVES.len()).map(|m| {
            let p = self.slip / MOVES.len() as f64 + if m == a { 1.0 - self.slip } else { 0.0 };
            (m, p)
        }) {
            if p_move == 0.0 {
                continue;
            }
            let landed = self.map.moved(cell.0, cell.1, m);
            match self.teleported(landed) {
                Some(t) => {
                    let share = p_move / t.exits.len() as f64;
                    for &e in &t.exits {
                        add(e, share);
                    }
                }
                None => add(landed, p_move),
            }
        }
        out
    }

    fn index(&self, cell: (usize, usize)) -> Option<usize> {
        self.free_cells.iter().position(|&c| c == cell)
    }

    /// The exact model over [`Self::cells`]: `model[s][a]` lists `(s', p)`.
    fn model(&self) -> Vec<Vec<Vec<(usize, f64)>>> {
        self.free_cells
            .iter()
            .map(|&c| {
                (0..MOVES.len())
                    .map(|a| {
                        self.outcomes(c, a)
                            .into_iter()
                            .filter_map(|(o, p)| self.index(o).map(|j| (j, p)))
                            .collect()
                    })
                    .collect()
            })
            .collect()
    }

    /// The MAD to `goal` from every cell of [`Self::cells`]: the fewest steps when every
    /// outcome of positive probability may be chosen ([`optimistic_cost_to_go`]);
    /// `f64::INFINITY` where the goal cannot be reached.
    pub fn optimistic_steps(&self, goal: (usize, usize)) -> Vec<f64> {
        match self.index(goal) {
            Some(g) => optimistic_cost_to_go(&self.model(), g),
            None => vec![f64::INFINITY; self.free_cells.len()],
        }
    }

    /// The expected steps to `goal` of the best policy from every cell of [`Self::cells`]
    /// ([`expected_cost_to_go`]); `f64::INFINITY` where the goal cannot be reached.
    pub fn expected_steps(&self, goal: (usize, usize)) -> Vec<f64> {
        match self.index(goal) {
            Some(g) => expected_cost_to_go(&self.model(), g),
            None => vec![f64::INFINITY; self.free_cells.len()],
        }
    }
}

/// MAD with unit costs over a model's support: `model[s][a]` lists `(s', p)`, and every
/// listed outcome counts as one step whatever its probability (BFS backwards from
/// `goal`); `f64::INFINITY` where no outcome chain reaches the goal.
pub fn optimistic_cost_to_go(model: &[Vec<Vec<(usize, f64)>>], goal: usize) -> Vec<f64> {
    let n = model.len();
    let mut preds: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (s, per_action) in model.iter().enumerate() {
        for outs in per_action {
            for &(t, _) in outs {
                preds[t].push(s);
            }
        }
    }
    let mut d = vec![f64::INFINITY; n];
    d[goal] = 0.0;
    let mut queue = std::collections::VecDeque::from([goal]);
    while let Some(t) = queue.pop_front() {
        for &s in &preds[t] {
            if d[s].is_infinite() {
                d[s] = d[t] + 1.0;
                queue.push_back(s);
            }
        }
    }
    d
}

/// Value iteration for a stochastic shortest path with unit costs: `model[s][a]` lists
/// `(s', p)`; V(goal) = 0 and V(s) = 1 + min_a Σ p(s' | s, a) V(s'), to
/// [`VALUE_ITERATION_TOLERANCE`]. States from which no outcome chain reaches the goal
/// ([`optimistic_cost_to_go`] infinite) stay infinite, and no action that may lead to them
/// is taken.
pub fn expected_cost_to_go(model: &[Vec<Vec<(usize, f64)>>], goal: usize) -> Vec<f64> {
    let reachable = optimistic_cost_to_go(model, goal);
    let n = model.len();
    let mut v: Vec<f64> = (0..n)
        .map(|i| {
            if reachable[i].is_finite() {
                0.0
            } else {
                f64::INFINITY
            }
        })
        .collect();
    for _ in 0..1_000_000 {
        let mut delta = 0.0f64;
        for s in 0..n {
            if s == goal || !reachable[s].is_finite() {
                continue;
            }
            let best = model[s]
                .iter()
                .filter(|outs| !outs.is_empty())
                .map(|outs| 1.0 + outs.iter().map(|&(j, p)| p * v[j]).sum::<f64>())
                .fold(f64::INFINITY, f64::min);
            delta = delta.max((best - v[s]).abs());
            v[s] = best;
        }
        if delta <= VALUE_ITERATION_TOLERANCE {
            break;
        }
    }
    v
}

impl Env for StochasticGrid {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        (self.x, self.y) = self.free_cells[rng.random_range(0..self.free_cells.len())];
        self.seed = rng.random();
        self.draws = 0;
        self.observe()
    }

    fn step(&mut self, action: Action<'_>) -> Step {
        let a = expect_discrete(&self.spec.id, action, MOVES.len());
        let slip = uniform(self.seed, self.draws);
        let direction = uniform(self.seed, self.draws + 1);
        let exit = uniform(self.seed, self.draws + 2);
        self.draws += 3;
        let m = if slip < self.slip {
            ((direction * MOVES.len() as f64) as usize).min(MOVES.len() - 1)
        } else {
            a
        };
        let mut cell = self.map.moved(self.x, self.y, m);
        if let Some(t) = self.teleported(cell) {
            cell = t.exits[((exit * t.exits.len() as f64) as usize).min(t.exits.len() - 1)];
        }
        (self.x, self.y) = cell;
        Step {
            obs: self.observe(),
            reward: -1.0,
            terminated: false,
            truncated: false,
        }
    }

    fn state(&self) -> Vec<f64> {
        vec![
            self.x as f64,
            self.y as f64,
            (self.seed >> 32) as f64,
            (self.seed & 0xFFFF_FFFF) as f64,
            self.draws as f64,
        ]
    }

    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(&self.spec.id, state, 5)?;
        let x = cell_coord(&self.spec.id, state[0], self.map.width, "x")?;
        let y = cell_coord(&self.spec.id, state[1], self.map.height, "y")?;
        if self.index((x, y)).is_none() {
            return Err(EnvError::InvalidState {
                env: self.spec.id.clone(),
                reason: format!("cell ({x}, {y}) is a wall or a teleporter"),
            });
        }
        let half =
            |v: f64, name: &str| cell_coord(&self.spec.id, v, 1usize << 32, name).map(|h| h as u64);
        let (hi, lo) = (half(state[2], "seed_hi")?, half(state[3], "seed_lo")?);
        if state[4].fract() != 0.0 || state[4] < 0.0 || state[4] > 2f64.powi(53) {
            return Err(EnvError::InvalidState {
                env: self.spec.id.clone(),
                reason: format!("draws = {} is not a whole count", state[4]),
            });
        }
        (self.x, self.y, self.seed, self.draws) = (x, y, (hi << 32) | lo, state[4] as u64);
        Ok(())
    }

    fn observe(&self) -> Vec<f32> {
        vec![self.x as f32, self.y as f32]
    }
}

impl GoalEnv for StochasticGrid {
    fn sample_goal(&self, rng: &mut Rng) -> Vec<f32> {
        let (x, y) = self.free_cells[rng.random_range(0..self.free_cells.len())];
        vec![x as f32, y as f32]
    }
    fn fixed_goal(&self) -> Option<Vec<f32>> {
        None
    }
    fn is_success(&self, achieved: &[f32], desired: &[f32]) -> bool {
        achieved == desired
    }
}
