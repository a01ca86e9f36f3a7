//! Prioritized replay over pairs (Schaul et al. 2016, proportional variant), as the paper
//! trains its embedding, and uniform sampling as an option.
//!
//! * A pair's priority is `p = (δ + ε)^α` with ε = 0.1, α = 0.6 (the paper's values) and δ
//!   how much the pair violates its upper bound, `min(relu(d̂ − d)/d, 1)` (the authors'
//!   code; [`crate::embedding::loss::upper_bound_violation`]). Every pair starts at the largest
//!   possible priority `(1 + ε)^α`, so each is likely to be seen before it is down-weighted.
//! * Sampling is proportional, `P(i) = p_i / Σ p`, stratified over the batch (one draw from
//!   each of B equal slices of the total mass), through a [`SumTree`]: O(log n) per draw and
//!   per update, with exact f64 sums and f64 masses, so a pair's chance is its priority's
//!   share at any dataset size (see [`super::sum_tree`] for why, and for what changed).
//! * Importance-sampling weights `w_i = (N·P(i))^(−β)`, divided by the largest weight in
//!   the batch, multiply the objective term of the loss; β is configurable (the authors
//!   used β = 1 without annealing).
//! * **Memory budget.** A sum tree costs 4.5 to 5 bytes per pair (an f32 priority, plus an
//!   f64 tree over blocks of 32 pairs padded to a power of two; [`SumTree::bytes_for`]).
//!   When that exceeds [`SamplerConfig`]'s budget (default 1 GiB, about 234 M pairs; the
//!   f32 tree of before held 134 M) the sampler falls back to *anchor priorities*,
//!   O(transitions) memory: one priority per
//!   start state `s_i`, an anchor is drawn by priority, then `d` uniformly from its allowed
//!   distances; the anchor's priority is refreshed from the pair just drawn from it, and the
//!   IS weight uses that pair's actual probability `P(anchor)/n_d`. A 1M-transition dataset
//!   of 1000-step trajectories (5×10⁸ pairs, 2.3 GB of tree) runs this way in ~8 MB.

use super::pairs::{Pair, PairIndex};
use super::sum_tree::SumTree;
use mad_envs::Rng;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// How pairs are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SamplerConfig {
    /// Proportional prioritized replay (the paper).
    /// A field left out takes the paper's value ([`SamplerConfig::paper`]).
    Prioritized {
        /// Priority exponent α (paper: 0.6).
        #[serde(default = "paper_alpha")]
        alpha: f64,
        /// Priority offset ε (paper: 0.1).
        #[serde(default = "paper_epsilon")]
        epsilon: f64,
        /// IS-weight exponent β (authors: 1.0, not annealed).
        #[serde(default = "paper_beta")]
        beta: f64,
        /// Largest sum tree to build, in MiB; above it, anchor priorities are used.
        #[serde(default = "default_memory_budget_mib")]
        memory_budget_mib: usize,
    },
    /// Every pair equally likely; all weights 1.
    Uniform,
}

fn paper_alpha() -> f64 {
    0.6
}
fn paper_epsilon() -> f64 {
    0.1
}
fn paper_beta() -> f64 {
    1.0
}
fn default_memory_budget_mib() -> usize {
    1024
}

impl SamplerConfig {
    /// The paper's prioritized replay: α = 0.6, ε = 0.1, β = 1, 1 GiB budget.
    pub fn paper() -> Self {
        SamplerConfig::Prioritized {
            alpha: paper_alpha(),
            epsilon: paper_epsilon(),
            beta: paper_beta(),
            memory_budget_mib: default_memory_budget_mib(),
        }
    }

    /// Check the settings, naming what is wrong.
    pub fn validate(&self) -> crate::Result<()> {
        use crate::MadError;
        if let SamplerConfig::Prioritized {
            alpha,
            epsilon,
            beta,
            memory_budget_mib,
        } = *self
        {
            use crate::limits::MAX_SAMPLER_MEMORY_MIB;
            if memory_budget_mib > MAX_SAMPLER_MEMORY_MIB {
                return Err(MadError::setting(
                    "sampler.memory_budget_mib",
                    format!(
                        "{memory_budget_mib} MiB is more than the {MAX_SAMPLER_MEMORY_MIB} allowed (`mad::limits`); 0 always uses anchor priorities"
                    ),
                ));
            }
            if !(alpha.is_finite() && alpha >= 0.0) {
                return Err(MadError::setting(
                    "sampler.alpha",
                    format!("must be ≥ 0, got {alpha}"),
                ));
            }
            if !(epsilon.is_finite() && epsilon > 0.0) {
                return Err(MadError::setting(
                    "sampler.epsilon",
                    format!("must be > 0 (priorities must stay positive), got {epsilon}"),
                ));
            }
            if !(beta.is_finite() && beta >= 0.0) {
                return Err(MadError::setting(
                    "sampler.beta",
                    format!("must be ≥ 0, got {beta}"),
                ));
            }
        }
        Ok(())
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
    masses: Vec<f64>,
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
                // Saturating: a budget of 2⁴⁴ MiB must not wrap to 0 bytes (validate bounds
                // it, but the arithmetic stays right for any budget).
                let budget = (memory_budget_mib as u64).saturating_mul(1 << 20);
                if SumTree::bytes_for(index.len()) <= budget {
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
                let total = tree.total();
                tree.draw_stratified(rng, batch_size, &mut out.masses, &mut out.leaves);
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
                let total = tree.total();
                tree.draw_stratified(rng, batch_size, &mut out.masses, &mut out.leaves);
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
            Mode::PerPair(t) | Mode::PerAnchor { tree: t, .. } => t.total() / t.len() as f64,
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::sum_tree::assert_counts_follow;
    use rand::SeedableRng;

    /// Pairs of trajectories of 10 and 20 transitions (55 + 210 pairs).
    fn index() -> PairIndex {
        PairIndex::new(&crate::data::pairs::tests::dataset(&[10, 20]), None)
    }

    #[test]
    fn a_memory_budget_of_2_pow_44_mib_is_refused_not_wrapped_to_zero() {
        let budget = |memory_budget_mib| SamplerConfig::Prioritized {
            alpha: 0.6,
            epsilon: 0.1,
            beta: 1.0,
            memory_budget_mib,
        };
        for huge in [1usize << 44, (1 << 44) - 1, usize::MAX] {
            let e = budget(huge).validate().unwrap_err().to_string();
            assert!(e.contains("`sampler.memory_budget_mib`"), "{e}");
        }
        // The largest allowed budget holds the tree over every pair, as 1 MiB does here.
        let top = budget(crate::limits::MAX_SAMPLER_MEMORY_MIB);
        top.validate().unwrap();
        assert!(!PairSampler::new(index(), top).uses_anchor_priorities());
        assert!(PairSampler::new(index(), budget(0)).uses_anchor_priorities());
    }

    #[test]
    fn prioritized_draws_follow_priorities_with_normalized_weights() {
        let index = index();
        let n = index.len() as usize;
        let number = |pair: &Pair| (0..n as u64).find(|&k| index.pair(k) == *pair).unwrap();
        let mut sampler = PairSampler::new(index.clone(), SamplerConfig::paper());
        assert!(!sampler.uses_anchor_priorities());
        let priorities: Vec<f32> = (0..n).map(|k| 0.25 + (k % 4) as f32).collect();
        sampler.set_priorities(&priorities).unwrap();
        assert_eq!(sampler.priorities(), priorities.as_slice());

        let mut rng = Rng::seed_from_u64(1);
        let mut batch = PairBatch::default();
        let mut counts = vec![0usize; n];
        let total: f64 = priorities.iter().map(|&p| f64::from(p)).sum();
        for _ in 0..4000 {
            sampler.sample(&mut rng, 64, &mut batch);
            // β = 1: w ∝ 1/p, the largest weight (smallest priority) scaled to 1.
            let min_p = batch
                .pairs
                .iter()
                .map(|p| priorities[number(p) as usize])
                .fold(f32::MAX, f32::min);
            for (pair, &w) in batch.pairs.iter().zip(&batch.weights) {
                let k = number(pair) as usize;
                counts[k] += 1;
                let want = f64::from(min_p) / f64::from(priorities[k]);
                assert!(
                    (f64::from(w) - want).abs() < 1e-6,
                    "weight {w}, want {want}"
                );
            }
        }
        let p: Vec<f64> = priorities.iter().map(|&p| f64::from(p)).collect();
        assert_counts_follow(&counts, &p);
        assert!((sampler.mean_priority() - total / n as f64).abs() < 1e-12);
    }

    #[test]
    fn update_sets_the_paper_priorities_of_the_drawn_pairs() {
        let mut sampler = PairSampler::new(index(), SamplerConfig::paper());
        let mut rng = Rng::seed_from_u64(2);
        let mut batch = PairBatch::default();
        sampler.sample(&mut rng, 8, &mut batch);
        let violations = [0.0, 0.5, 1.0, 0.25, 0.0, 0.75, 1.0, 0.1];
        sampler.update(&mut batch, &violations);
        for &leaf in &batch.leaves {
            // A pair drawn twice keeps its later priority.
            let last = batch.leaves.iter().rposition(|&l| l == leaf).unwrap();
            let want = (f64::from(violations[last]) + 0.1).powf(0.6) as f32;
            assert_eq!(sampler.priorities()[leaf], want);
        }
        assert!(sampler.set_priorities(&[1.0; 3]).is_err());
        assert!(sampler
            .set_priorities(&vec![0.0; sampler.priorities().len()])
            .is_err());
    }
}
