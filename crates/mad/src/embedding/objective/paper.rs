//! The paper's objective (Steccanella & Jonsson 2022, Sec. "Learning a State Embedding",
//! eq. relaxed_pf): pairs `(s_i, s_j)` of one trajectory, their trajectory distance
//! `d = j − i` an upper bound on the MAD, drawn by prioritized replay
//! ([`crate::data::pair_sampler`]), and the loss
//! `Σ w (d̂ − d)²/d² + c Σ max(0, d̂ − d)²/d²` ([`crate::embedding::loss::mad_loss`]).
//! After each step the sampled pairs' priorities are refreshed from their upper-bound
//! violations ([`crate::embedding::loss::upper_bound_violation`]).
//!
//! This is the loop φ was trained by before objectives were selectable, step for step: the
//! same draws from the same RNG, the same loss, the same priority updates.

use super::{Batch, ObjectiveRun, PairEntries, Sums};
use crate::data::pair_sampler::{PairBatch, PairSampler};
use crate::data::pairs::PairIndex;
use crate::data::Dataset;
use crate::embedding::distance::Distance;
use crate::embedding::loss::{mad_loss, upper_bound_violation, Reduction};
use crate::embedding::EmbeddingConfig;
use crate::error::{MadError, Result};
use crate::nn::tensor_file::TensorRef;
use crate::nn::Matrix;
use crate::run::checkpoint::SavedCheckpoint;
use mad_envs::Rng;

/// The paper objective's state: the pair replay.
pub struct PaperRun {
    sampler: PairSampler,
    pairs: PairBatch,
    violations: Vec<f32>,
    n_pairs: u64,
    c: f32,
    distance: Distance,
}

impl PaperRun {
    /// Index the dataset's trajectory pairs (within `config.window`) for replay.
    pub fn new(dataset: &Dataset, config: &EmbeddingConfig) -> Result<Self> {
        let index = PairIndex::new(dataset, config.window);
        if index.is_empty() {
            return Err(MadError::input(
                "the dataset",
                "has no pairs to train on (every trajectory needs at least one transition)",
            ));
        }
        let n_pairs = index.len();
        Ok(PaperRun {
            sampler: PairSampler::new(index, config.sampler),
            pairs: PairBatch::default(),
            violations: Vec::new(),
            n_pairs,
            c: config.penalty_weight as f32,
            distance: config.distance,
        })
    }
}

impl ObjectiveRun for PaperRun {
    fn sample(&mut self, rng: &mut Rng, batch_size: usize, batch: &mut Batch) {
        self.sampler.sample(rng, batch_size, &mut self.pairs);
        batch.clear();
        for (p, &w) in self.pairs.pairs.iter().zip(&self.pairs.weights) {
            batch.from.push(p.row_i);
            batch.to.push(p.row_j);
            batch.target.push(p.trajectory_distance as f32);
            batch.weight.push(w);
        }
    }

    fn loss(
        &self,
        phi: &Matrix<f32>,
        _bootstrap: Option<&Matrix<f32>>,
        pairs: PairEntries<'_>,
        dist: &mut [f32],
        grad: &mut Matrix<f32>,
    ) -> Sums {
        let target = pairs.target;
        let weight = pairs.weight;
        let v = mad_loss(
            phi,
            target,
            Some(weight),
            self.c,
            self.distance,
            Reduction::Sum,
            dist,
            grad,
        );
        Sums {
            objective: f64::from(v.objective),
            penalty: f64::from(v.penalty),
            violations: v.violation_rate * target.len() as f64,
            constraint: 0.0,
        }
    }

    fn update(&mut self, batch: &Batch, dist: &[f32], _sums: &Sums) {
        // Refresh the sampled pairs' priorities from how much they violate the bound.
        self.violations.clear();
        self.violations.extend(
            dist.iter()
                .zip(&batch.target)
                .map(|(&dh, &d)| upper_bound_violation(dh, d)),
        );
        self.sampler.update(&mut self.pairs, &self.violations);
    }

    fn mean_priority(&self) -> Option<f64> {
        Some(self.sampler.mean_priority())
    }

    fn buffers(&self) -> Vec<(&'static str, TensorRef<'_>)> {
        vec![("priorities", TensorRef::F32(self.sampler.priorities()))]
    }

    fn restore(&mut self, saved: &mut SavedCheckpoint) -> Result<()> {
        let priorities = saved.take_f32("priorities")?;
        self.sampler
            .set_priorities(&priorities)
            .map_err(|reason| MadError::bad_file(saved.dir(), reason))
    }

    fn n_pairs(&self) -> u64 {
        self.n_pairs
    }

    fn anchor_priorities(&self) -> bool {
        self.sampler.uses_anchor_priorities()
    }
}
