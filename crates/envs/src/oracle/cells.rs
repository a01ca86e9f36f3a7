//! A discretised ground truth for MountainCar-v0: the state space cut into a grid of
//! cells, one edge per action from each cell to the cell its centre steps into under the
//! env's own (true) step function, and the MAD approximated by breadth-first search over
//! that graph: d(s → g) ≈ the BFS steps from cell(s) to the nearest cell within
//! [`Discretization::tolerance`] cells of cell(g), along each dimension.
//!
//! What it approximates, and how well:
//!
//! * Each edge is a real step, but from the cell's *centre*, not from the state itself; a
//!   path through the graph snaps back to a centre after every step, so it drifts from the
//!   real trajectory by up to half a cell a step, a random walk of a few cells over a
//!   hundred steps. Aimed at one exact cell, a path must then take a detour, or finds
//!   none: on near-optimal (energy-pumping) trajectories a third of the pairs came out
//!   longer than the trajectory itself and a fifth unreachable, at every resolution from
//!   150² to 1200². The goal tolerance absorbs the drift: with 2 cells, 0.3 % of those
//!   pairs exceed their trajectory's length by more than 5 steps (600²; 1.4 % at 300²),
//!   none are unreachable, and pairs of ε-greedy trajectories never exceed it
//!   (`tests/discretized_mad.rs`). The figure is the MAD to a box around g of
//!   (2·tolerance + 1) cells a side: a goal tolerance, as every continuous task needs one.
//! * Snapping can also jump ahead, so the figures are neither upper nor lower bounds of
//!   the MAD; the tests check it against a real trajectory's step count (an upper bound of
//!   the MAD) and against the shortest bang-bang control from the valley to the flag.
//! * Two states within the tolerance of each other are at distance 0 (evaluations leave
//!   such pairs out).
//! * The time limit (200 steps) is not part of the MAD; the graph ignores it.
//!
//! Terminal states: MountainCar ends an episode when position ≥ 0.5 and velocity ≥ 0. A
//! cell whose centre is terminal keeps every action as a self-loop: it can be reached (it
//! is a goal like any other cell) but nothing is reached *from* it, as in the env.
//!
//! Observations map to cells by clamping each component into the observation box first, so
//! the bounds themselves (position −1.2 and 0.6, velocity ±0.07 and their `f32` roundings)
//! fall into the outermost cells.

use crate::classic::mountain_car::{self, MAX_POSITION, MAX_SPEED, MIN_POSITION};
use crate::EnvError;

/// How a continuous state space is cut into cells, and how near a goal counts as reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Discretization {
    /// Cells along each state dimension (MountainCar: position, velocity).
    pub cells: [usize; 2],
    /// Goal tolerance in cells: d(s → g) counts the steps to the nearest cell at most this
    /// many cells from g's along each dimension.
    pub tolerance: usize,
}

/// Above this many cells the graph and one search per evaluated state stop being cheap.
pub const MAX_CELLS: usize = 4_000_000;

impl Discretization {
    /// 600 × 600 cells with a goal tolerance of 2 cells (a goal box of ±0.0075 in
    /// position and ±0.0006 in velocity), chosen by measurement (docs/deviations.md).
    pub const DEFAULT: Discretization = Discretization {
        cells: [600, 600],
        tolerance: 2,
    };

    /// [`Discretization::DEFAULT`]'s cells as [`parse_cells`] reads them (a command-line
    /// default).
    pub const DEFAULT_CELLS: &'static str = "600x600";

    /// An error unless there are at least 2 cells per dimension, at most [`MAX_CELLS`] in
    /// all, and the tolerance box is smaller than the grid.
    pub fn validate(&self) -> Result<(), EnvError> {
        if self.cells.iter().any(|&c| c < 2)
            || self.cells[0].saturating_mul(self.cells[1]) > MAX_CELLS
        {
            return Err(EnvError::InvalidSetting(format!(
                "{}x{} cells: use at least 2 per dimension and at most {MAX_CELLS} in all",
                self.cells[0], self.cells[1]
            )));
        }
        if self.cells.iter().any(|&c| 2 * self.tolerance + 1 >= c) {
            return Err(EnvError::InvalidSetting(format!(
                "a goal tolerance of {} cells covers the whole {}x{} grid",
                self.tolerance, self.cells[0], self.cells[1]
            )));
        }
        Ok(())
    }
}

impl Default for Discretization {
    fn default() -> Self {
        Discretization::DEFAULT
    }
}

/// Parse `NxM` (N cells along the first dimension, M along the second) or `N` for N × N.
pub fn parse_cells(s: &str) -> Result<[usize; 2], EnvError> {
    let bad = || {
        EnvError::InvalidSetting(format!(
            "cells {s:?}: expected NxM (e.g. 600x600) or N, at least 2 per dimension"
        ))
    };
    let n: Vec<usize> = s
        .split('x')
        .map(|p| p.trim().parse::<usize>().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    let cells = match n[..] {
        [a] => [a, a],
        [a, b] => [a, b],
        _ => return Err(bad()),
    };
    if cells.iter().any(|&c| c < 2) {
        return Err(bad());
    }
    Ok(cells)
}

/// A uniform grid of cells over a 2-D box; cell `c` is `(i, j)` with `c = j · n₀ + i`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CellGrid {
    low: [f64; 2],
    high: [f64; 2],
    cells: [usize; 2],
}

impl CellGrid {
    /// Number of cells.
    pub(crate) fn len(&self) -> usize {
        self.cells[0] * self.cells[1]
    }

    /// The cell of a point, each component clamped into the box first; `None` for a
    /// non-finite component.
    pub(crate) fn cell_of(&self, x: &[f64]) -> Option<usize> {
        let mut ij = [0; 2];
        for d in 0..2 {
            if !x[d].is_finite() {
                return None;
            }
            let n = self.cells[d];
            let t = (x[d].clamp(self.low[d], self.high[d]) - self.low[d])
                / (self.high[d] - self.low[d]);
            ij[d] = ((t * n as f64) as usize).min(n - 1);
        }
        Some(ij[1] * self.cells[0] + ij[0])
    }

    /// `(i, j)` of cell `c`.
    pub(crate) fn coordinates(&self, c: usize) -> [usize; 2] {
        let n0 = self.cells[0];
        [c % n0, c / n0]
    }

    /// The centre of cell `c`.
    pub(crate) fn centre(&self, c: usize) -> [f64; 2] {
        let ij = self.coordinates(c);
        std::array::from_fn(|d| {
            let w = (self.high[d] - self.low[d]) / self.cells[d] as f64;
            self.low[d] + (ij[d] as f64 + 0.5) * w
        })
    }

    /// Replace each cell's value by the smallest within `r` cells of it along each
    /// dimension (a separable min filter over the (2r + 1)² box).
    pub(crate) fn dilate_min(&self, values: &mut [u32], r: usize) {
        if r == 0 {
            return;
        }
        let [n0, n1] = self.cells;
        // The windowed minimum along one line of `len` cells, the k-th at `values[at(k)]`.
        let mut line = Vec::with_capacity(n0.max(n1));
        let mut along = |values: &mut [u32], len: usize, at: &dyn Fn(usize) -> usize| {
            line.clear();
            line.extend((0..len).map(|k| values[at(k)]));
            for k in 0..len {
                let window = &line[k.saturating_sub(r)..=(k + r).min(len - 1)];
                values[at(k)] = *window.iter().min().expect("a window holds a cell");
            }
        };
        for j in 0..n1 {
            along(values, n0, &|i| j * n0 + i);
        }
        for i in 0..n0 {
            along(values, n1, &|j| j * n0 + i);
        }
    }
}

/// MountainCar's cell graph: the grid, the centre of each cell as an observation, and
/// `successors[c · 3 + a]`, the cell that cell `c`'s centre steps into under action `a`
/// (`c` itself for every action of a terminal cell).
pub(crate) struct CellGraph {
    pub(crate) grid: CellGrid,
    pub(crate) observations: Vec<Vec<f32>>,
    pub(crate) successors: Vec<usize>,
}

/// The cell graph of MountainCar-v0 over its observation box (position [−1.2, 0.6],
/// velocity ±0.07), stepped through the env's own step function.
pub(crate) fn mountain_car(cells: [usize; 2]) -> CellGraph {
    let grid = CellGrid {
        low: [MIN_POSITION, -MAX_SPEED],
        high: [MAX_POSITION, MAX_SPEED],
        cells,
    };
    let n = grid.len();
    let mut successors = Vec::with_capacity(3 * n);
    let mut observations = Vec::with_capacity(n);
    for c in 0..n {
        let centre = grid.centre(c);
        observations.push(centre.iter().map(|&x| x as f32).collect());
        let terminal = mountain_car::is_terminal(centre);
        for a in 0..3 {
            successors.push(if terminal {
                c
            } else {
                grid.cell_of(&mountain_car::transition(centre, a))
                    .expect("MountainCar's step keeps its state finite")
            });
        }
    }
    CellGraph {
        grid,
        observations,
        successors,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> CellGrid {
        CellGrid {
            low: [MIN_POSITION, -MAX_SPEED],
            high: [MAX_POSITION, MAX_SPEED],
            cells: [n, n],
        }
    }

    #[test]
    fn the_bounds_fall_into_the_outermost_cells() {
        let g = grid(300);
        let corner = |i: usize, j: usize| j * 300 + i;
        assert_eq!(g.cell_of(&[-1.2, -0.07]), Some(corner(0, 0)));
        assert_eq!(g.cell_of(&[0.6, 0.07]), Some(corner(299, 299)));
        // The f32 roundings of the bounds lie just outside the f64 box: clamped.
        let (p, v) = (f64::from(0.6_f32), f64::from(0.07_f32));
        assert!(p > 0.6 && v > 0.07);
        assert_eq!(g.cell_of(&[p, -v]), Some(corner(299, 0)));
        assert_eq!(g.cell_of(&[f64::from(-1.2_f32), v]), Some(corner(0, 299)));
        // Beyond the box: clamped too; not a number: no cell.
        assert_eq!(g.cell_of(&[5.0, -1.0]), Some(corner(299, 0)));
        assert_eq!(g.cell_of(&[f64::NAN, 0.0]), None);
        // Zero velocity starts the upper half of an even number of velocity cells.
        assert_eq!(g.coordinates(g.cell_of(&[0.0, 0.0]).unwrap())[1], 150);
        assert_eq!(g.coordinates(g.cell_of(&[0.0, -1e-9]).unwrap())[1], 149);
    }

    #[test]
    fn a_centre_maps_back_to_its_cell() {
        let g = grid(7);
        for c in 0..49 {
            assert_eq!(g.cell_of(&g.centre(c)), Some(c));
        }
    }

    #[test]
    fn cells_parse_and_bad_settings_are_refused() {
        assert_eq!(parse_cells("300x200").unwrap(), [300, 200]);
        assert_eq!(parse_cells("64").unwrap(), [64, 64]);
        for bad in ["", "x", "1x300", "300x", "3x3x3", "-4"] {
            let e = parse_cells(bad).unwrap_err().to_string();
            assert!(e.contains("NxM"), "{bad}: {e}");
        }
        assert!(Discretization::DEFAULT.validate().is_ok());
        assert_eq!(
            parse_cells(Discretization::DEFAULT_CELLS).unwrap(),
            Discretization::DEFAULT.cells
        );
        let huge = Discretization {
            cells: [5000, 5000],
            tolerance: 0,
        };
        assert!(huge.validate().unwrap_err().to_string().contains("at most"));
        let wide = Discretization {
            cells: [5, 100],
            tolerance: 2,
        };
        assert!(wide.validate().unwrap_err().to_string().contains("whole"));
    }

    #[test]
    fn dilation_is_the_min_over_the_box() {
        let g = grid(6);
        let mut v: Vec<u32> = (0..36).map(|c| 100 + c).collect();
        v[2 * 6 + 3] = 7;
        g.dilate_min(&mut v, 1);
        for c in 0..36u32 {
            let [i, j] = g.coordinates(c as usize);
            let near = i.abs_diff(3) <= 1 && j.abs_diff(2) <= 1;
            let own_box_min = 100 + (j.saturating_sub(1) * 6 + i.saturating_sub(1)) as u32;
            assert_eq!(
                v[c as usize],
                if near { 7 } else { own_box_min },
                "cell {c}"
            );
        }
    }

    #[test]
    fn terminal_cells_only_loop() {
        let graph = mountain_car([60, 60]);
        let goal = graph.grid.cell_of(&[0.55, 0.01]).unwrap();
        assert_eq!(graph.successors[3 * goal..3 * goal + 3], [goal; 3]);
        // Past the flag but rolling back: not terminal, it moves.
        let back = graph.grid.cell_of(&[0.55, -0.03]).unwrap();
        assert!(graph.successors[3 * back..3 * back + 3]
            .iter()
            .all(|&s| s != back));
    }
}
