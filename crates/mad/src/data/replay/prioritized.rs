//! Proportional prioritized replay (Schaul et al. 2016): its settings and its buffer.

use super::draw::{DrawRules, NewPriority};
use super::saved::*;
use super::transition::*;
use super::uniform::*;
use crate::data::sum_tree::SumTree;
use crate::error::{MadError, Result};
use mad_envs::{Rng, Space};
use mad_nn::tensor_file::{Tensor, TensorRef};
use serde::{Deserialize, Serialize};

/// Settings of proportional prioritized replay (Schaul et al. 2016).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrioritizedReplayConfig {
    /// Priority exponent α; 0 is uniform (Schaul et al., proportional variant: 0.6).
    pub alpha: f64,
    /// IS-weight exponent β; 1 corrects the bias fully (Schaul et al. anneal it from 0.4
    /// to 1; here it is fixed).
    pub beta: f64,
    /// Priority offset ε > 0, so that a transition of zero TD error is still drawn.
    pub epsilon: f64,
}

impl PrioritizedReplayConfig {
    /// Check the settings, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        let PrioritizedReplayConfig {
            alpha,
            beta,
            epsilon,
        } = *self;
        if !(alpha.is_finite() && alpha >= 0.0) {
            return Err(MadError::setting(
                "replay.alpha",
                format!("must be ≥ 0, got {alpha}"),
            ));
        }
        if !(beta.is_finite() && beta >= 0.0) {
            return Err(MadError::setting(
                "replay.beta",
                format!("must be ≥ 0, got {beta}"),
            ));
        }
        if !(epsilon.is_finite() && epsilon > 0.0) {
            return Err(MadError::setting(
                "replay.epsilon",
                format!("must be > 0 (priorities must stay positive), got {epsilon}"),
            ));
        }
        Ok(())
    }
}

/// A [`ReplayBuffer`] drawn by priority (see the module docs).
#[derive(Debug, Clone)]
pub struct PrioritizedReplay {
    pub(super) buffer: ReplayBuffer,
    pub(super) config: PrioritizedReplayConfig,
    pub(super) rules: DrawRules,
    /// One leaf per slot; slots not yet filled are 0 and never drawn.
    pub(super) tree: SumTree,
    /// The largest priority given so far: new transitions' ([`NewPriority::Largest`]: 1
    /// before any update), or what theirs is normalized from ([`NewPriority::Renormalized`]:
    /// 0 before any transition).
    pub(super) max_priority: f32,
    /// The IS exponent of the next batch: `config.beta`, plus `rules.beta_increment` per
    /// batch drawn, at most 1 (or `config.beta` if that is larger).
    pub(super) beta: f64,
    /// Scratch of an update: the new priorities and the touched tree nodes.
    pub(super) priorities: Vec<f32>,
    pub(super) nodes: Vec<usize>,
}

impl PrioritizedReplay {
    /// An empty buffer (see [`ReplayBuffer::new`]) drawn by `config` and `rules`.
    ///
    /// # Errors
    /// If `capacity` is 0 or the config or rules are invalid.
    pub fn new(
        capacity: usize,
        obs_dim: usize,
        action_space: &Space,
        config: &PrioritizedReplayConfig,
        rules: &DrawRules,
    ) -> Result<Self> {
        config.validate()?;
        rules.validate(true)?;
        Ok(PrioritizedReplay {
            buffer: ReplayBuffer::new(capacity, obs_dim, action_space)?,
            config: *config,
            rules: *rules,
            tree: SumTree::new(capacity, 0.0),
            max_priority: match rules.new_priority {
                NewPriority::Largest => 1.0,
                NewPriority::Renormalized => 0.0,
            },
            beta: config.beta,
            priorities: Vec::new(),
            nodes: Vec::new(),
        })
    }

    /// The transitions.
    pub fn buffer(&self) -> &ReplayBuffer {
        &self.buffer
    }

    /// Number of transitions held.
    pub fn len(&self) -> usize {
        self.buffer.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.buffer.is_empty()
    }

    /// The most transitions it holds.
    pub fn capacity(&self) -> usize {
        self.buffer.capacity()
    }

    /// The IS exponent β the next batch is weighted with.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// Store `t` with a new transition's priority ([`NewPriority`]), overwriting the
    /// oldest transition when full; returns its slot.
    pub fn push(&mut self, t: Transition<'_>) -> usize {
        let slot = self.buffer.push(t);
        let p = match self.rules.new_priority {
            NewPriority::Largest => self.max_priority,
            NewPriority::Renormalized => {
                let PrioritizedReplayConfig { alpha, epsilon, .. } = self.config;
                let p = (f64::from(self.max_priority) + epsilon).powf(alpha) as f32;
                self.max_priority = self.max_priority.max(p);
                p
            }
        };
        self.tree.set(slot, p);
        slot
    }

    /// The priority `(|δ| + ε)^α` of `slot`.
    pub fn priority(&self, slot: usize) -> f32 {
        self.tree.get(slot)
    }

    /// Draw `batch_size` transitions by priority (stratified) into `out`, with their
    /// importance-sampling weights; then β grows by the rules' increment.
    ///
    /// # Panics
    /// If the buffer is empty.
    pub fn sample(&mut self, rng: &mut Rng, batch_size: usize, out: &mut TransitionBatch) {
        assert!(!self.is_empty(), "cannot sample an empty replay buffer");
        self.tree
            .draw_stratified(rng, batch_size, &mut out.masses, &mut out.indices);
        let (n, total, beta) = (self.len() as f64, self.tree.total(), self.beta);
        out.weights.clear();
        out.weights.extend(out.indices.iter().map(|&slot| {
            let p = f64::from(self.tree.get(slot)) / total;
            (n * p).powf(-beta) as f32
        }));
        let max = out.weights.iter().copied().fold(0.0f32, f32::max);
        if max > 0.0 {
            out.weights.iter_mut().for_each(|w| *w /= max);
        }
        if self.rules.beta_increment > 0.0 {
            self.beta = (self.beta + self.rules.beta_increment).min(1.0_f64.max(self.config.beta));
        }
        self.buffer.gather(out);
    }

    /// Set the priorities of `indices` (a batch's slots) from their TD errors, `p =
    /// (|δ| + ε)^α`. A slot given twice keeps its later priority.
    ///
    /// # Panics
    /// If the lengths differ, a slot is not filled, or a TD error is not finite.
    pub fn update_priorities(&mut self, indices: &[usize], td_errors: &[f32]) {
        assert_eq!(indices.len(), td_errors.len(), "one TD error per index");
        let PrioritizedReplayConfig { alpha, epsilon, .. } = self.config;
        self.priorities.clear();
        for (&slot, &delta) in indices.iter().zip(td_errors) {
            assert!(slot < self.len(), "replay slot {slot} of {}", self.len());
            assert!(
                delta.is_finite(),
                "TD error {delta} of slot {slot} is not finite"
            );
            let p = (f64::from(delta.abs()) + epsilon).powf(alpha) as f32;
            self.max_priority = self.max_priority.max(p);
            self.priorities.push(p);
        }
        self.tree
            .set_many(indices, &self.priorities, &mut self.nodes);
    }

    /// [`ReplayBuffer::checkpoint_parts`], plus `{prefix}_priorities` (one per transition),
    /// `{prefix}_max_priority`, and `{prefix}_beta` when β anneals (a fixed β has no state).
    pub fn checkpoint_parts(&self, prefix: &str) -> Vec<(String, TensorRef<'_>)> {
        let mut parts = self.buffer.checkpoint_parts(prefix);
        parts.push((
            format!("{prefix}_priorities"),
            TensorRef::F32(&self.tree.leaves()[..self.len()]),
        ));
        parts.push((
            format!("{prefix}_max_priority"),
            TensorRef::F32(std::slice::from_ref(&self.max_priority)),
        ));
        if self.rules.beta_increment > 0.0 {
            parts.push((
                format!("{prefix}_beta"),
                TensorRef::F64(std::slice::from_ref(&self.beta)),
            ));
        }
        parts
    }

    /// Rebuild a buffer saved by [`PrioritizedReplay::checkpoint_parts`] (see
    /// [`ReplayBuffer::restore`]) with the same config and rules; every sum of the tree is
    /// recomputed from the saved priorities, so draws continue exactly.
    ///
    /// # Errors
    /// As [`ReplayBuffer::restore`], and if a priority is not positive and finite or
    /// exceeds the saved largest one, or a saved β is not in `[0, 1]` nor the config's.
    pub fn restore(
        capacity: usize,
        obs_dim: usize,
        action_space: &Space,
        config: &PrioritizedReplayConfig,
        rules: &DrawRules,
        prefix: &str,
        mut take: impl FnMut(&str) -> Result<Tensor>,
    ) -> Result<Self> {
        let mut replay = PrioritizedReplay::new(capacity, obs_dim, action_space, config, rules)?;
        replay.buffer = ReplayBuffer::restore(capacity, obs_dim, action_space, prefix, &mut take)?;
        let len = replay.len();

        let name = format!("{prefix}_max_priority");
        let max = expect_len(&name, f32s(&name, take(&name)?)?, 1)?[0];
        // Only a renormalizing buffer that holds nothing yet has a largest priority of 0.
        let empty_ok = rules.new_priority == NewPriority::Renormalized && len == 0;
        if !(max.is_finite() && (max > 0.0 || (empty_ok && max == 0.0))) {
            return Err(MadError::input(
                saved(&name),
                format!("is {max}, not a priority"),
            ));
        }
        let name = format!("{prefix}_priorities");
        let mut priorities = expect_len(&name, f32s(&name, take(&name)?)?, len)?;
        if let Some(i) = priorities
            .iter()
            .position(|p| !(p.is_finite() && *p > 0.0 && *p <= max))
        {
            return Err(MadError::input(
                saved(&name),
                format!(
                    "element {i} is {}; priorities are positive, finite and at most the \
                     largest one ({max})",
                    priorities[i]
                ),
            ));
        }
        priorities.resize(capacity, 0.0);
        replay.tree.set_leaves(&priorities);
        replay.max_priority = max;
        if rules.beta_increment > 0.0 {
            let name = format!("{prefix}_beta");
            let beta = expect_len(&name, f64s(&name, take(&name)?)?, 1)?[0];
            let top = 1.0_f64.max(config.beta);
            if !(beta.is_finite() && beta >= config.beta && beta <= top) {
                return Err(MadError::input(
                    saved(&name),
                    format!("is {beta}, outside [{}, {top}]", config.beta),
                ));
            }
            replay.beta = beta;
        }
        Ok(replay)
    }
}
