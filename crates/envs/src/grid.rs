//! GridWorld: the paper's 40×40 open grid, and grid maps read from plain-text files.
//!
//! `GridWorld-v0` is our own reading of the paper's text (a 40×40 grid); the authors'
//! code runs another GridWorld, a 41×41 lattice in [−10, 10]² with a stay action, which
//! is `GridWorld-v1` ([`crate::grid_v1`]).
//!
//! ## Description
//! An agent moves between the free cells of a grid. The paper's GridWorld is a 40×40 grid
//! without walls; `grid:PATH` loads any map whose rows are `#` (wall) and `.` (free).
//!
//! ## Action Space
//! `Discrete(4)`: 0 up (y − 1), 1 right (x + 1), 2 down (y + 1), 3 left (x − 1). A move into
//! a wall or off the map leaves the agent where it is.
//!
//! ## Observation Space
//! `[x, y]`: the cell's column and row as integer-valued `f32`, **unscaled**: x in
//! [0, width − 1], y in [0, height − 1], row 0 being the first line of the map.
//!
//! ## Rewards
//! −1 per step (the dataset is reward-free; goal-reaching uses [`GoalEnv`]'s sparse reward).
//!
//! ## Starting State
//! A free cell drawn uniformly.
//!
//! ## Episode End
//! Never terminates by itself; truncated after 50 steps (the paper's goal-reaching
//! episodes). Goal-reaching evaluation ends an episode at success.
//!
//! ## Goal
//! A free cell drawn uniformly; success means standing on it.

use crate::env::{check_state, expect_discrete, state_as_observed};
use crate::{Action, Env, EnvError, EnvSpec, GoalEnv, Rng, Space, Step};
use rand::Rng as _;
use std::path::{Path, PathBuf};

/// Cell offsets of the four moves, in action order (up, right, down, left).
pub const MOVES: [(i64, i64); 4] = [(0, -1), (1, 0), (0, 1), (-1, 0)];
/// Side of the paper's open GridWorld.
pub const PAPER_GRID_SIDE: usize = 40;
/// The paper's goal-reaching episode length on GridWorld.
pub const GRID_EPISODE_STEPS: usize = 50;

/// A rectangular map of free and wall cells.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GridMap {
    /// Number of columns.
    pub width: usize,
    /// Number of rows.
    pub height: usize,
    /// `free[y * width + x]` is true for a free cell.
    pub free: Vec<bool>,
}

/// A marker character found while parsing a map (e.g. KeyDoor's `K` and `D`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Marker {
    /// The character.
    pub symbol: char,
    /// Column.
    pub x: usize,
    /// Row.
    pub y: usize,
}

impl GridMap {
    /// An open map without walls.
    pub fn open(width: usize, height: usize) -> Self {
        GridMap {
            width,
            height,
            free: vec![true; width * height],
        }
    }

    /// Read a map file (`#` wall, `.` free).
    pub fn from_file(path: &Path) -> Result<Self, EnvError> {
        let text = std::fs::read_to_string(path).map_err(|source| EnvError::MapUnreadable {
            path: path.to_path_buf(),
            source,
        })?;
        let (map, _) = Self::parse(&text, path, &[])?;
        Ok(map)
    }

    /// Parse map text; `markers` are extra characters that stand on a free cell and are
    /// returned with their positions. `path` only labels errors.
    pub fn parse(
        text: &str,
        path: &Path,
        markers: &[char],
    ) -> Result<(Self, Vec<Marker>), EnvError> {
        let err = |line: usize, column: usize, reason: String| EnvError::MapMalformed {
            path: path.to_path_buf(),
            line,
            column,
            reason,
        };
        let mut rows: Vec<&str> = text.lines().map(|l| l.trim_end_matches('\r')).collect();
        while rows.last().is_some_and(|r| r.trim().is_empty()) {
            rows.pop();
        }
        if rows.is_empty() {
            return Err(err(
                1,
                1,
                "the map is empty; write rows of `#` (wall) and `.` (free)".into(),
            ));
        }
        let width = rows[0].chars().count();
        let mut free = Vec::with_capacity(width * rows.len());
        let mut found = Vec::new();
        for (y, row) in rows.iter().enumerate() {
            let n = row.chars().count();
            if n != width {
                return Err(err(
                    y + 1,
                    n.min(width) + 1,
                    format!("row has {n} cells but the first row has {width}; every row must be equally long"),
                ));
            }
            for (x, c) in row.chars().enumerate() {
                match c {
                    '#' => free.push(false),
                    '.' => free.push(true),
                    c if markers.contains(&c) => {
                        free.push(true);
                        found.push(Marker { symbol: c, x, y });
                    }
                    c => {
                        let allowed: String = ["`#`", "`.`"]
                            .into_iter()
                            .map(String::from)
                            .chain(markers.iter().map(|m| format!("`{m}`")))
                            .collect::<Vec<_>>()
                            .join(", ");
                        return Err(err(
                            y + 1,
                            x + 1,
                            format!("unknown character {c:?}; allowed: {allowed}"),
                        ));
                    }
                }
            }
        }
        if !free.contains(&true) {
            return Err(err(1, 1, "the map has no free cell (`.`)".into()));
        }
        Ok((
            GridMap {
                width,
                height: rows.len(),
                free,
            },
            found,
        ))
    }

    /// Whether `(x, y)` is on the map and free.
    pub fn is_free(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.free[y as usize * self.width + x as usize]
    }

    /// Every free cell, row by row.
    pub fn free_cells(&self) -> Vec<(usize, usize)> {
        (0..self.height)
            .flat_map(|y| (0..self.width).map(move |x| (x, y)))
            .filter(|&(x, y)| self.free[y * self.width + x])
            .collect()
    }

    /// The cell reached from `(x, y)` by move `a` (staying put when blocked).
    pub fn moved(&self, x: usize, y: usize, a: usize) -> (usize, usize) {
        let (dx, dy) = MOVES[a];
        let (nx, ny) = (x as i64 + dx, y as i64 + dy);
        if self.is_free(nx, ny) {
            (nx as usize, ny as usize)
        } else {
            (x, y)
        }
    }
}

/// Parse an integer cell coordinate stored in an `f64` state.
pub(crate) fn cell_coord(id: &str, v: f64, limit: usize, name: &str) -> Result<usize, EnvError> {
    if v.fract() != 0.0 || v < 0.0 || v >= limit as f64 {
        return Err(EnvError::InvalidState {
            env: id.to_string(),
            reason: format!("{name} = {v} is not an integer cell coordinate in [0, {limit})"),
        });
    }
    Ok(v as usize)
}

/// A grid world over a [`GridMap`]. State `[x, y]`.
#[derive(Debug, Clone)]
pub struct GridWorld {
    spec: EnvSpec,
    map: GridMap,
    free_cells: Vec<(usize, usize)>,
    x: usize,
    y: usize,
}

impl GridWorld {
    /// The paper's 40×40 open grid (`GridWorld-v0`).
    pub fn paper() -> Self {
        Self::from_map(
            "GridWorld-v0".into(),
            GridMap::open(PAPER_GRID_SIDE, PAPER_GRID_SIDE),
        )
    }

    /// A grid world over `map`, registered under `id`.
    pub fn from_map(id: String, map: GridMap) -> Self {
        let spec = EnvSpec {
            id,
            observation_space: Space::box1(
                vec![0.0, 0.0],
                vec![(map.width - 1) as f32, (map.height - 1) as f32],
            ),
            action_space: Space::Discrete { n: 4 },
            max_episode_steps: Some(GRID_EPISODE_STEPS),
            action_bins: None,
        };
        let free_cells = map.free_cells();
        let (x, y) = free_cells[0];
        GridWorld {
            spec,
            map,
            free_cells,
            x,
            y,
        }
    }

    /// The map `grid:PATH` names.
    pub fn from_file(path: &Path) -> Result<Self, EnvError> {
        let map = GridMap::from_file(path)?;
        Ok(Self::from_map(format!("grid:{}", path.display()), map))
    }

    /// The map.
    pub fn map(&self) -> &GridMap {
        &self.map
    }
}

impl Env for GridWorld {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        (self.x, self.y) = self.free_cells[rng.random_range(0..self.free_cells.len())];
        self.observe()
    }

    fn step(&mut self, action: Action<'_>) -> Step {
        let a = expect_discrete(&self.spec.id, action, 4);
        (self.x, self.y) = self.map.moved(self.x, self.y, a);
        Step {
            obs: self.observe(),
            reward: -1.0,
            terminated: false,
            truncated: false,
        }
    }

    fn state(&self) -> Vec<f64> {
        vec![self.x as f64, self.y as f64]
    }

    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(&self.spec.id, state, 2)?;
        let x = cell_coord(&self.spec.id, state[0], self.map.width, "x")?;
        let y = cell_coord(&self.spec.id, state[1], self.map.height, "y")?;
        if !self.map.is_free(x as i64, y as i64) {
            return Err(EnvError::InvalidState {
                env: self.spec.id.clone(),
                reason: format!("cell ({x}, {y}) is a wall"),
            });
        }
        (self.x, self.y) = (x, y);
        Ok(())
    }

    fn observe(&self) -> Vec<f32> {
        vec![self.x as f32, self.y as f32]
    }

    /// The observation is the state, the cell `[x, y]`.
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        Some(state_as_observed(&self.spec.id, obs, 2))
    }
}

impl GoalEnv for GridWorld {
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

/// The label used for maps parsed from memory in error messages.
pub fn memory_path() -> PathBuf {
    PathBuf::from("<string>")
}

/// The L1 distance between two grid observations in the env's own coordinate units, for
/// reporting distances the way the authors did.
///
/// On `GridWorld-v0` and the open regions of `grid:PATH` maps one step is one unit, so
/// this equals the step count there; on `GridWorld-v1` one step is 0.5
/// ([`crate::grid_v1::STEP_SIZE`]), so it is half the step count on the open lattice —
/// the units of the authors' distance plots (their Fig. 4). The exact MAD in steps is
/// [`crate::oracle::GroundTruth::distance`].
///
/// # Panics
/// If `a` and `b` differ in length (a bug in the caller).
pub fn coordinate_l1(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len(), "observations differ in length");
    a.iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).abs())
        .sum()
}
