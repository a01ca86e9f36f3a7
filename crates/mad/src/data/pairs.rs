//! Every pair of states of every trajectory, indexed arithmetically.
//!
//! The paper's training signal (Sec. "Learning a State Embedding"): for states `s_i`, `s_j`
//! of one trajectory with `i < j`, the trajectory distance `d = j − i` is an upper bound
//! on the MAD from `s_i` to `s_j`. A trajectory with `L` transitions (`L + 1` states) has
//! `Σ_{d=1}^{min(W, L)} (L + 1 − d)` pairs with `1 ≤ d ≤ W`; they are numbered by
//! trajectory, then by `d`, then by `i`, so that a pair's number maps back to
//! `(trajectory, i, d)` with a prefix-sum search over trajectories and one over `d`:
//! O(log) time, and O(trajectories) memory, never a list of O(L²) tuples.
//!
//! Pairs with `d = 0` (a state with itself) are left out: the loss weights each pair by
//! `1/d²` (see `docs/deviations.md`).

use crate::data::Dataset;

/// A pair of dataset rows and their trajectory distance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pair {
    /// Dataset row of the earlier state `s_i`.
    pub row_i: usize,
    /// Dataset row of the later state `s_j`.
    pub row_j: usize,
    /// `j − i` ≥ 1.
    pub trajectory_distance: usize,
}

/// The pair numbering of a dataset (see the module docs).
#[derive(Debug, Clone)]
pub struct PairIndex {
    /// First dataset row of each trajectory.
    first_rows: Vec<usize>,
    /// Transitions `L` of each trajectory.
    lengths: Vec<usize>,
    /// `offsets[k]`: number of pairs in trajectories before `k`; last entry = total.
    offsets: Vec<u64>,
    window: Option<usize>,
}

/// Pairs with distance ≤ `d` in a trajectory of `len` transitions: `d(L+1) − d(d+1)/2`.
fn pairs_up_to(len: usize, d: usize) -> u64 {
    let (l, d) = (len as u64, d.min(len) as u64);
    d * (l + 1) - d * (d + 1) / 2
}

impl PairIndex {
    /// Index the pairs of `dataset` with `d ≤ window` (`None`: every pair).
    pub fn new(dataset: &Dataset, window: Option<usize>) -> Self {
        let mut first_rows = Vec::with_capacity(dataset.n_trajectories());
        let mut lengths = Vec::with_capacity(dataset.n_trajectories());
        let mut offsets = Vec::with_capacity(dataset.n_trajectories() + 1);
        let mut total = 0u64;
        offsets.push(0);
        for k in 0..dataset.n_trajectories() {
            let rows = dataset.rows(k);
            let len = rows.len() - 1;
            first_rows.push(rows.start);
            lengths.push(len);
            total += pairs_up_to(len, window.unwrap_or(len));
            offsets.push(total);
        }
        PairIndex {
            first_rows,
            lengths,
            offsets,
            window,
        }
    }

    /// Number of pairs.
    pub fn len(&self) -> u64 {
        *self.offsets.last().expect("offsets start with 0")
    }

    /// Whether there are no pairs.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The window, if any.
    pub fn window(&self) -> Option<usize> {
        self.window
    }

    /// Pair number `n` (< [`PairIndex::len`]).
    pub fn pair(&self, n: u64) -> Pair {
        assert!(n < self.len(), "pair {n} out of range");
        // The trajectory: the last k with offsets[k] <= n.
        let k = self.offsets.partition_point(|&o| o <= n) - 1;
        let local = n - self.offsets[k];
        let len = self.lengths[k];
        let max_d = self.window.unwrap_or(len).min(len);
        // The distance: the smallest d with pairs_up_to(len, d) > local.
        let (mut lo, mut hi) = (1usize, max_d);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if pairs_up_to(len, mid) > local {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        let d = lo;
        let i = (local - pairs_up_to(len, d - 1)) as usize;
        let row_i = self.first_rows[k] + i;
        Pair {
            row_i,
            row_j: row_i + d,
            trajectory_distance: d,
        }
    }

    /// The number of the pair starting at trajectory state `i` of trajectory `k` with
    /// distance `d` (the inverse of [`PairIndex::pair`]).
    pub fn number(&self, k: usize, i: usize, d: usize) -> u64 {
        self.offsets[k] + pairs_up_to(self.lengths[k], d - 1) + i as u64
    }

    /// Number of trajectories.
    pub fn n_trajectories(&self) -> usize {
        self.lengths.len()
    }

    /// Transitions of trajectory `k`.
    pub fn trajectory_len(&self, k: usize) -> usize {
        self.lengths[k]
    }

    /// First dataset row of trajectory `k`.
    pub fn first_row(&self, k: usize) -> usize {
        self.first_rows[k]
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::data::{Actions, DatasetMeta, Provenance, Trajectory};
    use mad_envs::Space;

    /// Trajectories of the given lengths over a 1-D observation (its step index), for tests.
    pub(crate) fn dataset(lengths: &[usize]) -> Dataset {
        let trajectories: Vec<Vec<f32>> = lengths
            .iter()
            .map(|&l| (0..=l).map(|i| i as f32).collect())
            .collect();
        dataset_of(&trajectories)
    }

    /// Trajectories of these 1-D observations (each at least two), for tests.
    pub(crate) fn dataset_of(trajectories: &[Vec<f32>]) -> Dataset {
        dataset_of_width(1, trajectories)
    }

    /// Trajectories of `obs_dim`-wide observations, row-major (each at least two states),
    /// for tests.
    pub(crate) fn dataset_of_width(obs_dim: usize, trajectories: &[Vec<f32>]) -> Dataset {
        let meta = DatasetMeta::new(
            "GridWorld-v0",
            Space::box1(vec![0.0; obs_dim], vec![1e6; obs_dim]),
            Space::Discrete { n: 4 },
            Provenance {
                collector: "test".into(),
                seed: None,
                mad_version: "0".into(),
                notes: String::new(),
            },
        );
        let mut d = Dataset::new(meta);
        for observations in trajectories {
            let l = observations.len() / obs_dim - 1;
            d.push(&Trajectory {
                obs_dim,
                observations: observations.clone(),
                actions: Actions::Discrete(vec![0; l]),
                rewards: vec![0.0; l],
                terminated: false,
                truncated: true,
            })
            .unwrap();
        }
        d
    }

    /// Every pair exactly once, in order, for several windows.
    #[test]
    fn enumerates_every_pair_once() {
        let d = dataset(&[1, 5, 3, 8]);
        for window in [None, Some(1), Some(2), Some(4), Some(100)] {
            let index = PairIndex::new(&d, window);
            let mut expected = Vec::new();
            for k in 0..d.n_trajectories() {
                let rows = d.rows(k);
                let len = rows.len() - 1;
                for dist in 1..=window.unwrap_or(len).min(len) {
                    for i in 0..=(len - dist) {
                        expected.push(Pair {
                            row_i: rows.start + i,
                            row_j: rows.start + i + dist,
                            trajectory_distance: dist,
                        });
                    }
                }
            }
            assert_eq!(index.len() as usize, expected.len(), "{window:?}");
            for (n, want) in expected.iter().enumerate() {
                let got = index.pair(n as u64);
                assert_eq!(&got, want, "{window:?} pair {n}");
                let k = (0..d.n_trajectories())
                    .find(|&k| d.rows(k).contains(&got.row_i))
                    .unwrap();
                let i = got.row_i - d.rows(k).start;
                assert_eq!(index.number(k, i, got.trajectory_distance), n as u64);
            }
        }
    }

    #[test]
    fn counts_match_the_closed_form() {
        // A trajectory of 200 transitions has 201·200/2 pairs without a window.
        let d = dataset(&[200, 200]);
        assert_eq!(PairIndex::new(&d, None).len(), 2 * 201 * 200 / 2);
        // With W = 40: Σ_{d=1}^{40} (201 − d).
        let w: u64 = (1..=40).map(|x| 201 - x).sum();
        assert_eq!(PairIndex::new(&d, Some(40)).len(), 2 * w);
    }
}
