//! The one even grid over a Box action space, which every finite view of Box actions
//! shares: [`crate::Discretized`]'s action table, Plan-Dist's candidate actions
//! (`mad::dynamics::candidate_grid`) and GCSL's relabelled actions.
//!
//! Each dimension `i` gets `bins` evenly spaced values from `low[i]` to `high[i]`, both
//! ends included (like `numpy.linspace`). Value `k` is `low + k/(bins − 1)·(high − low)`,
//! computed in f64 and rounded to f32 once, which makes each the f32 nearest the exact
//! grid point: −0.8 is `-0.8f32`, not the `-0.79999995` of f32 arithmetic. Action `a` is
//! the mixed-radix index `a = Σ_i k_i · bins^(D−1−i)`: the first dimension varies slowest.

use crate::{EnvError, Space};

/// `bins` values per dimension of a bounded Box, every combination of them.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionGrid {
    low: Vec<f32>,
    high: Vec<f32>,
    bins: usize,
    len: usize,
}

impl ActionGrid {
    /// The grid of `bins` values per dimension over `space`, refused if it holds more than
    /// `max_actions` actions. `setting` names where `bins` came from (`planning_bins`,
    /// `action_bins`), so the error tells the user which setting to change.
    ///
    /// # Errors
    /// [`EnvError::GridSpace`] if `space` is not a Box or has an unbounded dimension;
    /// [`EnvError::GridSetting`] if `bins < 2` or the grid would exceed `max_actions`.
    pub fn new(
        space: &Space,
        bins: usize,
        max_actions: usize,
        setting: &str,
    ) -> Result<Self, EnvError> {
        let Space::Box { low, high, .. } = space else {
            return Err(EnvError::GridSpace {
                space: space.to_string(),
                reason: "is not a box; discrete actions need no grid".into(),
            });
        };
        if bins < 2 {
            return Err(EnvError::GridSetting {
                setting: setting.into(),
                reason: format!("needs at least 2 values per action dimension, got {bins}"),
            });
        }
        if let Some(i) = (0..low.len()).find(|&i| !(low[i].is_finite() && high[i].is_finite())) {
            return Err(EnvError::GridSpace {
                space: space.to_string(),
                reason: format!(
                    "dimension {i} is unbounded ([{}, {}]); an action grid needs finite bounds",
                    low[i], high[i]
                ),
            });
        }
        let len = u32::try_from(low.len())
            .ok()
            .and_then(|dim| bins.checked_pow(dim))
            .filter(|&n| n <= max_actions)
            .ok_or_else(|| EnvError::GridSetting {
                setting: setting.into(),
                reason: format!(
                    "{bins} values in each of the {} action dimensions make more than {max_actions} actions; lower it",
                    low.len()
                ),
            })?;
        Ok(ActionGrid {
            low: low.clone(),
            high: high.clone(),
            bins,
            len,
        })
    }

    /// The number of actions, `bins^D`.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the grid holds no action (never: a Box of no dimensions has one).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The action dimensions D.
    pub fn dims(&self) -> usize {
        self.low.len()
    }

    /// Values per dimension.
    pub fn bins(&self) -> usize {
        self.bins
    }

    /// Value `k` of dimension `i`.
    fn value(&self, i: usize, k: usize) -> f32 {
        let (l, h) = (f64::from(self.low[i]), f64::from(self.high[i]));
        (l + k as f64 / (self.bins - 1) as f64 * (h - l)) as f32
    }

    /// Write action `a`'s continuous values into `out` (D wide).
    ///
    /// # Panics
    /// If `a` is not below [`ActionGrid::len`] or `out` is not D wide (a bug).
    pub fn write_action(&self, a: usize, out: &mut [f32]) {
        assert!(a < self.len, "grid action {a} of {}", self.len);
        assert_eq!(out.len(), self.dims(), "grid action width");
        // Decode `a` in base `bins`, the last dimension as the lowest digit.
        let mut rest = a;
        for (i, v) in out.iter_mut().enumerate().rev() {
            *v = self.value(i, rest % self.bins);
            rest /= self.bins;
        }
    }

    /// Action `a`'s continuous values.
    pub fn action(&self, a: usize) -> Vec<f32> {
        let mut out = vec![0.0; self.dims()];
        self.write_action(a, &mut out);
        out
    }

    /// Every action, in index order.
    pub fn actions(&self) -> Vec<Vec<f32>> {
        (0..self.len).map(|a| self.action(a)).collect()
    }

    /// Every action, in index order, flattened (D values per action).
    pub fn table(&self) -> Vec<f32> {
        let mut table = Vec::with_capacity(self.len * self.dims());
        let mut row = vec![0.0; self.dims()];
        for a in 0..self.len {
            self.write_action(a, &mut row);
            table.extend_from_slice(&row);
        }
        table
    }

    /// The index of the grid action nearest `action` in each dimension (values outside the
    /// bounds go to the nearest end). The fraction along dimension `j` divides by
    /// `high − low` taken in f32, as GCSL's relabelling always has.
    pub fn nearest(&self, action: &[f32]) -> usize {
        let last = (self.bins - 1) as f64;
        (0..self.dims()).fold(0, |acc, j| {
            let t = (f64::from(action[j]) - f64::from(self.low[j]))
                / f64::from(self.high[j] - self.low[j]);
            let k = (t * last).round().clamp(0.0, last) as usize;
            acc * self.bins + k
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The grids as `Discretized::new` and `candidate_grid` computed them before they
    /// shared this one.
    fn old_discretized_table(low: &[f32], high: &[f32], bins: usize) -> Vec<f32> {
        let dims = low.len();
        let n = bins.pow(dims as u32);
        let mut table = Vec::with_capacity(n * dims);
        for a in 0..n {
            let mut rest = a;
            let mut row = vec![0.0f32; dims];
            for i in (0..dims).rev() {
                let b = rest % bins;
                rest /= bins;
                let frac = b as f64 / (bins - 1) as f64;
                row[i] =
                    (f64::from(low[i]) + frac * (f64::from(high[i]) - f64::from(low[i]))) as f32;
            }
            table.extend_from_slice(&row);
        }
        table
    }

    fn old_candidate_grid(low: &[f32], high: &[f32], bins: usize) -> Vec<Vec<f32>> {
        let value = |i: usize, k: usize| {
            let (l, h) = (f64::from(low[i]), f64::from(high[i]));
            (l + k as f64 / (bins - 1) as f64 * (h - l)) as f32
        };
        (0..bins.pow(low.len() as u32))
            .map(|code| {
                let mut rest = code;
                let mut c = vec![0.0; low.len()];
                for (i, v) in c.iter_mut().enumerate().rev() {
                    *v = value(i, rest % bins);
                    rest /= bins;
                }
                c
            })
            .collect()
    }

    #[test]
    fn the_grid_is_bit_identical_to_the_old_tables() {
        let boxes: [(&[f32], &[f32]); 4] = [
            (&[-2.0], &[2.0]),
            (&[-1.0, -1.0, -1.0], &[1.0, 1.0, 1.0]),
            (&[-1.0, 0.0], &[1.0, 2.0]),
            (&[-0.3, 1e-3, -7.25], &[0.7, 0.1, 3.5]),
        ];
        for (low, high) in boxes {
            let space = Space::box1(low.to_vec(), high.to_vec());
            for bins in [2usize, 3, 5, 7, 11, 41] {
                if bins.pow(low.len() as u32) > 1 << 20 {
                    continue;
                }
                let grid = ActionGrid::new(&space, bins, 1 << 20, "bins").unwrap();
                let flat: Vec<u32> = grid.table().iter().map(|v| v.to_bits()).collect();
                assert_eq!(grid.actions().concat(), grid.table());
                let old: Vec<u32> = old_discretized_table(low, high, bins)
                    .iter()
                    .map(|v| v.to_bits())
                    .collect();
                assert_eq!(flat, old, "{space} with {bins} bins");
                let old: Vec<u32> = old_candidate_grid(low, high, bins)
                    .concat()
                    .iter()
                    .map(|v| v.to_bits())
                    .collect();
                assert_eq!(flat, old, "{space} with {bins} bins");
            }
        }
    }

    #[test]
    fn nearest_inverts_the_grid_and_clamps_outside_it() {
        let space = Space::box1(vec![-1.0, 0.0], vec![1.0, 2.0]);
        let grid = ActionGrid::new(&space, 5, 4096, "action_bins").unwrap();
        for a in 0..grid.len() {
            assert_eq!(grid.nearest(&grid.action(a)), a);
        }
        assert_eq!(grid.nearest(&[-9.0, 9.0]), 4);
        assert_eq!(grid.nearest(&[9.0, -9.0]), 20);
    }

    #[test]
    fn errors_name_the_setting_the_caller_passed() {
        let cube = Space::box1(vec![-1.0; 3], vec![1.0; 3]);
        let err = ActionGrid::new(&cube, 17, 4096, "planning_bins").unwrap_err();
        assert!(
            matches!(&err, EnvError::GridSetting { setting, .. } if setting == "planning_bins"),
            "{err}"
        );
        let err = ActionGrid::new(&cube, 1, 4096, "action_bins").unwrap_err();
        assert!(
            matches!(&err, EnvError::GridSetting { setting, .. } if setting == "action_bins"),
            "{err}"
        );
        assert!(err.to_string().contains("at least 2"), "{err}");
        let err = ActionGrid::new(&Space::Discrete { n: 3 }, 5, 4096, "action_bins").unwrap_err();
        assert!(matches!(err, EnvError::GridSpace { .. }), "{err}");
    }
}
