//! Prioritized replay over pairs (Schaul et al. 2016, proportional variant), as the paper
//! trains its embedding, and uniform sampling as an option.
//!
//! * A pair's priority is `p = (δ + ε)^α` with ε = 0.1, α = 0.6 (the paper's values) and δ
//!   how much the pair violates its upper bound, `min(relu(d̂ − d)/d, 1)` (the authors'
//!   code; [`crate::nn::loss::upper_bound_violation`]). Every pair starts at the largest
//!   possible priority `(1 + ε)^α`, so each is likely to be seen before it is down-weighted.
//! * Sampling is proportional, `P(i) = p_i / Σ p`, stratified over the batch (one draw from
//!   each of B equal slices of the total mass), through a sum tree: O(log n) per draw and
//!   per update.
//! * Importance-sampling weights `w_i = (N·P(i))^(−β)`, divided by the largest weight in
//!   the batch, multiply the objective term of the loss; β is configurable (the authors
//!   used β = 1 without annealing).
//! * **Memory budget.** A sum tree costs 8 bytes per pair (f32 nodes, padded to a power of
//!   two). When that exceeds [`SamplerConfig`]'s budget (default 1 GiB, about 134 M pairs)
//!   the sampler falls back to *anchor priorities*, O(transitions) memory: one priority per
//!   start state `s_i`, an anchor is drawn by priority, then `d` uniformly from its allowed
//!   distances; the anchor's priority is refreshed from the pair just drawn from it, and the
//!   IS weight uses that pair's actual probability `P(anchor)/n_d`. A 1M-transition dataset
//!   of 1000-step trajectories (5×10⁸ pairs, 4 GB of tree) runs this way in ~8 MB.

use super::pairs::{Pair, PairIndex};
use mad_envs::Rng;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// How pairs are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SamplerConfig {
    /// Proportional prioritized replay (the paper).
    Prioritized {
        /// Priority exponent α (paper: 0.6).
        alpha: f64,
        /// Priority offset ε (paper: 0.1).
        epsilon: f64,
        /// IS-weight exponent β (authors: 1.0, not annealed).
        beta: f64,
        /// Largest sum tree to build, in MiB; above it, anchor priorities are used.
        memory_budget_mib: usize,
    },
    /// Every pair equally likely; all weights 1.
    Uniform,
}

impl SamplerConfig {
    /// The paper's prioritized replay: α = 0.6, ε = 0.1, β = 1, 1 GiB budget.
    pub fn paper() -> Self {
        SamplerConfig::Prioritized {
            alpha: 0.6,
            epsilon: 0.1,
            beta: 1.0,
            memory_budget_mib: 1024,
        }
    }

    /// Check the settings, naming what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        if let SamplerConfig::Prioritized {
            alpha,
            epsilon,
            beta,
            ..
        } = *self
        {
            if !(alpha.is_finite() && alpha >= 0.0) {
                return Err(format!("sampler.alpha must be ≥ 0, got {alpha}"));
            }
            if !(epsilon.is_finite() && epsilon > 0.0) {
                return Err(format!(
                    "sampler.epsilon must be > 0 (priorities must stay positive), got {epsilon}"
                ));
            }
            if !(beta.is_finite() && beta >= 0.0) {
                return Err(format!("sampler.beta must be ≥ 0, got {beta}"));
            }
        }
        Ok(())
    }
}

/// A binary sum tree over `n` non-negative priorities.
#[derive(Debug, Clone)]
pub struct SumTree {
    n: usize,
    cap: usize,
    /// `nodes[1]` is the root; leaves live at `cap..cap + n`.
    nodes: Vec<f32>,
}

impl SumTree {
    /// `n` leaves, all set to `value`.
    pub fn new(n: usize, value: f32) -> Self {
        let cap = n.next_power_of_two().max(1);
        let mut nodes = vec![0.0f32; 2 * cap];
        nodes[cap..cap + n].fill(value);
        let mut t = SumTree { n, cap, nodes };
        t.rebuild();
        t
    }

    /// Bytes a tree over `n` leaves needs.
    pub fn bytes_for(n: u64) -> u64 {
        2 * n.next_power_of_two().max(1) * 4
    }

    fn rebuild(&mut self) {
        for i in (1..self.cap).rev() {
            self.nodes[i] = self.nodes[2 * i] + self.nodes[2 * i + 1];
        }
    }

    /// Number of leaves.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the tree has no leaves.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Σ of all priorities.
    pub fn total(&self) -> f32 {
        self.nodes[1]
    }

    /// Priority of leaf `i`.
    pub fn get(&self, i: usize) -> f32 {
        self.nodes[self.cap + i]
    }

    /// Set leaf `i` and its ancestors.
    pub fn set(&mut self, i: usize, value: f32) {
        let mut at = self.cap + i;
        self.nodes[at] = value;
        while at > 1 {
            at /= 2;
            self.nodes[at] = self.nodes[2 * at] + self.nodes[2 * at + 1];
        }
    }

    /// The leaf where the running sum of priorities passes `mass` (0 ≤ mass < total).
    pub fn find(&self, mut mass: f32) -> usize {
        let mut at = 1;
        while at < self.cap {
            let left = self.nodes[2 * at];
            if mass < left {
                at *= 2;
            } else {
                mass -= left;
                at = 2 * at + 1;
            }
        }
        // Rounding can step past the last real leaf or onto an empty one; walk back.
        let mut leaf = (at - self.cap).min(self.n - 1);
        while self.get(leaf) <= 0.0 && leaf > 0 {
            leaf -= 1;
        }
        leaf
    }

    /// [`SumTree::find`] for many masses at once, descending level by level so that the
    /// memory loads of different queries overlap (a tree of millions of pairs does not fit
    /// in cache, and one descent is a chain of dependent misses). Same result as `find`.
    pub fn find_many(&self, masses: &mut [f32], out: &mut [usize]) {
        assert_eq!(masses.len(), out.len(), "find_many: one output per mass");
        out.fill(1);
        let mut width = 1;
        while width < self.cap {
            for (at, mass) in out.iter_mut().zip(masses.iter_mut()) {
                let left = self.nodes[2 * *at];
                if *mass < left {
                    *at *= 2;
                } else {
                    *mass -= left;
                    *at = 2 * *at + 1;
                }
            }
            width *= 2;
        }
        for at in out.iter_mut() {
            let mut leaf = (*at - self.cap).min(self.n - 1);
            while self.get(leaf) <= 0.0 && leaf > 0 {
                leaf -= 1;
            }
            *at = leaf;
        }
    }

    /// Set many leaves (later entries win over earlier ones for the same leaf), then
    /// recompute each touched ancestor once, level by level. Same tree as repeated `set`.
    pub fn set_many(&mut self, leaves: &[usize], values: &[f32], scratch: &mut Vec<usize>) {
        assert_eq!(leaves.len(), values.len(), "set_many: one value per leaf");
        scratch.clear();
        for (&leaf, &v) in leaves.iter().zip(values) {
            self.nodes[self.cap + leaf] = v;
            scratch.push((self.cap + leaf) / 2);
        }
        while !scratch.is_empty() && scratch[0] >= 1 {
            scratch.sort_unstable();
            scratch.dedup();
            for &at in scratch.iter() {
                self.nodes[at] = self.nodes[2 * at] + self.nodes[2 * at + 1];
            }
            if scratch[0] == 1 {
                break;
            }
            scratch.iter_mut().for_each(|at| *at /= 2);
        }
    }

    /// All leaf priorities (for checkpoints).
    pub fn leaves(&self) -> &[f32] {
        &self.nodes[self.cap..self.cap + self.n]
    }

    /// Restore leaf priorities saved by [`SumTree::leaves`].
    pub fn set_leaves(&mut self, leaves: &[f32]) {
        assert_eq!(leaves.len(), self.n, "set_leaves: wrong count");
        self.nodes[self.cap..self.cap + self.n].copy_from_slice(leaves);
        self.rebuild();
    }
}

#[derive(Debug, Clone)]
enum Mode {
    Uniform,
    /// One leaf per pair (leaf = pair number).
    PerPair(SumTree),
    /// One leaf per anchor (dataset row that starts at least one pair).
    PerAnchor {
        tree: SumTree,
        /// Row of each anchor.
        rows: Vec<usize>,
        /// Allowed distances of each anchor (≥ 1).
        n_distances: Vec<u32>,
    },
}

/// A drawn batch: the pairs, their importance weights, and what to refresh afterwards.
#[derive(Debug, Clone, Default)]
pub struct PairBatch {
    /// The pairs.
    pub pairs: Vec<Pair>,
    /// Importance-sampling weights (max 1), or all 1 for uniform sampling.
    pub weights: Vec<f32>,
    /// The tree leaf of each draw.
    leaves: Vec<usize>,
    /// Scratch: the mass of each draw.
    masses: Vec<f32>,
    /// Scratch: new priorities and touched nodes of an update.
    priorities: Vec<f32>,
    nodes: Vec<usize>,
}

/// Draws pair batches from a [`PairIndex`].
#[derive(Debug, Clone)]
pub struct PairSampler {
    index: PairIndex,
    config: SamplerConfig,
    mode: Mode,
}

impl PairSampler {
    /// A sampler over `index`.
    ///
    /// # Panics
    /// If the index has no pairs, or the config is invalid (validate first).
    pub fn new(index: PairIndex, config: SamplerConfig) -> Self {
        config.validate().expect("invalid SamplerConfig");
        assert!(!index.is_empty(), "no pairs to sample");
        let mode = match config {
            SamplerConfig::Uniform => Mode::Uniform,
            SamplerConfig::Prioritized {
                alpha,
                epsilon,
                memory_budget_mib,
                ..
            } => {
                let initial = (1.0 + epsilon).powf(alpha) as f32;
                if SumTree::bytes_for(index.len()) <= memory_budget_mib as u64 * (1 << 20) {
                    Mode::PerPair(SumTree::new(index.len() as usize, initial))
                } else {
                    let mut rows = Vec::new();
                    let mut n_distances = Vec::new();
                    for k in 0..index.n_trajectories() {
                        let len = index.trajectory_len(k);
                        for i in 0..len {
                            let max_d = index.window().unwrap_or(len).min(len - i);
                            rows.push(index.first_row(k) + i);
                            n_distances.push(max_d as u32);
                        }
                    }
                    Mode::PerAnchor {
                        tree: SumTree::new(rows.len(), initial),
                        rows,
                        n_distances,
                    }
                }
            }
        };
        PairSampler {
            index,
            config,
            mode,
        }
    }

    /// Whether the O(transitions) anchor approximation is in use.
    pub fn uses_anchor_priorities(&self) -> bool {
        matches!(self.mode, Mode::PerAnchor { .. })
    }

    /// The pair index.
    pub fn index(&self) -> &PairIndex {
        &self.index
    }

    /// Draw `batch_size` pairs into `out` (reusing its buffers).
    pub fn sample(&self, rng: &mut Rng, batch_size: usize, out: &mut PairBatch) {
        out.pairs.clear();
        out.weights.clear();
        out.leaves.clear();
        let n_pairs = self.index.len();
        let beta = match self.config {
            SamplerConfig::Prioritized { beta, .. } => beta,
            SamplerConfig::Uniform => 0.0,
        };
        match &self.mode {
            Mode::Uniform => {
                for _ in 0..batch_size {
                    let n = rng.random_range(0..n_pairs);
                    out.pairs.push(self.index.pair(n));
                    out.weights.push(1.0);
                    out.leaves.push(0);
                }
                return;
            }
            Mode::PerPair(tree) => {
                let total = f64::from(tree.total());
                stratified_many(tree, rng, batch_size, &mut out.masses, &mut out.leaves);
                for &leaf in &out.leaves {
                    out.pairs.push(self.index.pair(leaf as u64));
                    let p = f64::from(tree.get(leaf)) / total;
                    out.weights.push((n_pairs as f64 * p).powf(-beta) as f32);
                }
            }
            Mode::PerAnchor {
                tree,
                rows,
                n_distances,
            } => {
                let total = f64::from(tree.total());
                stratified_many(tree, rng, batch_size, &mut out.masses, &mut out.leaves);
                for &leaf in &out.leaves {
                    let d = rng.random_range(1..=n_distances[leaf] as usize);
                    out.pairs.push(Pair {
                        row_i: rows[leaf],
                        row_j: rows[leaf] + d,
                        trajectory_distance: d,
                    });
                    let p = f64::from(tree.get(leaf)) / total / f64::from(n_distances[leaf]);
                    out.weights.push((n_pairs as f64 * p).powf(-beta) as f32);
                }
            }
        }
        let max = out.weights.iter().copied().fold(0.0f32, f32::max);
        if max > 0.0 {
            out.weights.iter_mut().for_each(|w| *w /= max);
        }
    }

    /// Refresh the priorities of the last batch from each pair's upper-bound violation δ.
    pub fn update(&mut self, batch: &mut PairBatch, violations: &[f32]) {
        assert_eq!(
            violations.len(),
            batch.leaves.len(),
            "one violation per sampled pair"
        );
        let (alpha, epsilon) = match self.config {
            SamplerConfig::Prioritized { alpha, epsilon, .. } => (alpha, epsilon),
            SamplerConfig::Uniform => return,
        };
        let tree = match &mut self.mode {
            Mode::Uniform => return,
            Mode::PerPair(t) => t,
            Mode::PerAnchor { tree, .. } => tree,
        };
        batch.priorities.clear();
        batch.priorities.extend(
            violations
                .iter()
                .map(|&v| (f64::from(v) + epsilon).powf(alpha) as f32),
        );
        tree.set_many(&batch.leaves, &batch.priorities, &mut batch.nodes);
    }

    /// Mean priority over all leaves (a training metric).
    pub fn mean_priority(&self) -> f64 {
        match &self.mode {
            Mode::Uniform => 1.0,
            Mode::PerPair(t) | Mode::PerAnchor { tree: t, .. } => {
                f64::from(t.total()) / t.len() as f64
            }
        }
    }

    /// Leaf priorities for a checkpoint (empty for uniform sampling).
    pub fn priorities(&self) -> &[f32] {
        match &self.mode {
            Mode::Uniform => &[],
            Mode::PerPair(t) | Mode::PerAnchor { tree: t, .. } => t.leaves(),
        }
    }

    /// Restore priorities saved by [`PairSampler::priorities`].
    pub fn set_priorities(&mut self, p: &[f32]) -> Result<(), String> {
        match &mut self.mode {
            Mode::Uniform if p.is_empty() => Ok(()),
            Mode::PerPair(t) | Mode::PerAnchor { tree: t, .. } if t.len() == p.len() => {
                if p.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                    return Err("checkpoint priorities must be positive and finite".into());
                }
                t.set_leaves(p);
                Ok(())
            }
            _ => Err(format!(
                "checkpoint holds {} priorities, the sampler needs {}",
                p.len(),
                self.priorities().len()
            )),
        }
    }
}

/// `n` stratified draws: draw `b` is uniform in slice `b` of `n` equal slices of the mass.
fn stratified_many(
    tree: &SumTree,
    rng: &mut Rng,
    n: usize,
    masses: &mut Vec<f32>,
    leaves: &mut Vec<usize>,
) {
    let total = tree.total();
    let slice = total / n as f32;
    masses.clear();
    masses.extend(
        (0..n)
            .map(|b| (slice * (b as f32 + rng.random::<f32>())).min(total * (1.0 - f32::EPSILON))),
    );
    leaves.resize(n, 0);
    tree.find_many(masses, leaves);
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn sum_tree_finds_by_mass_and_updates() {
        let mut t = SumTree::new(5, 1.0);
        assert_eq!(t.total(), 5.0);
        assert_eq!(t.find(0.0), 0);
        assert_eq!(t.find(4.99), 4);
        t.set(2, 3.0);
        assert_eq!(t.total(), 7.0);
        assert_eq!(t.find(2.5), 2);
        assert_eq!(t.find(4.9), 2);
        assert_eq!(t.find(5.1), 3);
    }

    #[test]
    fn batched_find_and_set_match_the_scalar_ones() {
        let mut rng = Rng::seed_from_u64(3);
        let n = 1000;
        let mut a = SumTree::new(n, 1.0);
        let mut b = a.clone();
        let mut scratch = Vec::new();
        for _ in 0..20 {
            let leaves: Vec<usize> = (0..64).map(|_| rng.random_range(0..n)).collect();
            let values: Vec<f32> = (0..64).map(|_| rng.random_range(0.1f32..2.0)).collect();
            for (&l, &v) in leaves.iter().zip(&values) {
                a.set(l, v);
            }
            b.set_many(&leaves, &values, &mut scratch);
            assert_eq!(a.nodes, b.nodes);
            let mut masses: Vec<f32> = (0..64).map(|_| rng.random::<f32>() * a.total()).collect();
            let want: Vec<usize> = masses.iter().map(|&m| a.find(m)).collect();
            let mut got = vec![0; 64];
            b.find_many(&mut masses, &mut got);
            assert_eq!(got, want);
        }
    }

    #[test]
    fn sampling_frequencies_follow_priorities() {
        let mut t = SumTree::new(4, 1.0);
        t.set(0, 4.0); // P = 4/7, 1/7, 1/7, 1/7
        let mut rng = Rng::seed_from_u64(0);
        let mut counts = [0usize; 4];
        let n = 70_000;
        for _ in 0..n {
            let m = rng.random::<f32>() * t.total();
            counts[t.find(m)] += 1;
        }
        let p0 = counts[0] as f64 / n as f64;
        assert!((p0 - 4.0 / 7.0).abs() < 0.01, "{p0}");
        for c in &counts[1..] {
            assert!((*c as f64 / n as f64 - 1.0 / 7.0).abs() < 0.01);
        }
    }
}
