//! Replay buffers of transitions for the off-policy agents (DDQN, DDPG).
//!
//! * [`ReplayBuffer`]: a ring buffer of fixed capacity that overwrites its oldest
//!   transition when full, sampled uniformly with replacement: the paper's replay (500 000
//!   transitions, batches of 100).
//! * [`PrioritizedReplay`]: proportional prioritized replay (Schaul et al. 2016,
//!   *Prioritized Experience Replay*, ICLR, Algorithm 1), an option. Transition `i` is
//!   drawn with probability `P(i) = p_i / Σ p`, `p_i = (|δ_i| + ε)^α`, by stratified draws
//!   over a [`SumTree`]; a new transition gets the largest priority given so far (1 before
//!   any update), so it is likely to be replayed once before its TD error is known; the
//!   importance-sampling weights `w_i = (N·P(i))^(−β)` are divided by the batch's largest.
//!   Departure from the paper: β is fixed by default, not annealed to 1 over training.
//!
//! [`DrawRules`] reproduce how machin 0.4.2 (the library of the authors' dataset
//! collectors) draws instead: uniform batches without replacement (its `Buffer`'s
//! `random_unique`), β grown by a fixed increment after every prioritized batch (its
//! `PrioritizedBuffer`'s `beta_increment_per_sampling`), and a new transition's priority
//! the normalization `(p_max + ε)^α` of the largest leaf so far (its `append` passes the
//! tree's largest, already normalized, leaf through `_normalize_priority` again; 0 before
//! any, so the first transition gets `ε^α`).
//!
//! Everything is stored in flat arrays, one row per slot, allocated once up front: actions
//! as in the datasets ([`Actions`]: i64 indices or f32 rows), flags as bytes. Rewards are
//! f32 like the datasets': the benchmarks' rewards (−1 per step, 0/1 on success, a bounded
//! cost) are held exactly or to f32's 7 digits, below anything a TD target resolves. The
//! sum tree's sums are f64 so that a transition's chance is its priority's share exactly
//! (see [`super::sum_tree`]).
//!
//! Both buffers save their contents as named flat tensors for a checkpoint
//! ([`ReplayBuffer::checkpoint_parts`]) and rebuild from them ([`ReplayBuffer::restore`]),
//! so a resumed run draws the same batches as one that never stopped:
//!
//! ```ignore
//! let mut checkpoint = Checkpoint::new().module("q", &q);
//! for (name, part) in replay.checkpoint_parts("replay") {
//!     checkpoint = checkpoint.buffer(&name, part);
//! }
//! // ... and on resume:
//! let replay = ReplayBuffer::restore(capacity, obs_dim, &action_space, "replay", |name| {
//!     saved.take_buffer(name)
//! })?;
//! ```

mod draw;
mod prioritized;
mod saved;
#[cfg(test)]
mod tests;
mod transition;
mod uniform;

use crate::error::Result;
pub use draw::{DrawRules, NewPriority};
use mad_envs::{Rng, Space};
use mad_nn::tensor_file::{Tensor, TensorRef};
pub use prioritized::{PrioritizedReplay, PrioritizedReplayConfig};
use serde::{Deserialize, Serialize};
pub use transition::{Transition, TransitionBatch};
use uniform::check_capacity;
pub use uniform::ReplayBuffer;

/// Which replay an agent uses, and how large it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayConfig {
    /// Transitions held (the authors: 500 000).
    pub capacity: usize,
    /// Proportional prioritized replay with these settings, or uniform (`null`, the paper).
    pub prioritized: Option<PrioritizedReplayConfig>,
    /// How batches are drawn (ours unless set; absent from files written before it
    /// existed, which read as ours).
    #[serde(default)]
    pub draw: DrawRules,
}

impl ReplayConfig {
    /// Check the settings, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        check_capacity(self.capacity)?;
        self.draw.validate(self.prioritized.is_some())?;
        self.prioritized.as_ref().map_or(Ok(()), |p| p.validate())
    }
}

/// A uniform or a prioritized buffer, as [`ReplayConfig`] chose.
#[derive(Debug, Clone)]
pub enum Replay {
    /// Uniform draws.
    Uniform {
        /// The transitions.
        buffer: ReplayBuffer,
        /// Draw a batch without replacement ([`DrawRules::unique`]).
        unique: bool,
    },
    /// Proportional prioritized draws.
    Prioritized(PrioritizedReplay),
}

impl Replay {
    /// An empty buffer for transitions of `obs_dim`-wide observations and actions of
    /// `action_space`.
    ///
    /// # Errors
    /// If the config is invalid.
    pub fn new(config: &ReplayConfig, obs_dim: usize, action_space: &Space) -> Result<Self> {
        config.validate()?;
        Ok(match &config.prioritized {
            None => Replay::Uniform {
                buffer: ReplayBuffer::new(config.capacity, obs_dim, action_space)?,
                unique: config.draw.unique,
            },
            Some(p) => Replay::Prioritized(PrioritizedReplay::new(
                config.capacity,
                obs_dim,
                action_space,
                p,
                &config.draw,
            )?),
        })
    }

    /// The transitions.
    pub fn buffer(&self) -> &ReplayBuffer {
        match self {
            Replay::Uniform { buffer, .. } => buffer,
            Replay::Prioritized(b) => b.buffer(),
        }
    }

    /// Number of transitions held.
    pub fn len(&self) -> usize {
        self.buffer().len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Store a transition.
    pub fn push(&mut self, t: Transition<'_>) -> usize {
        match self {
            Replay::Uniform { buffer, .. } => buffer.push(t),
            Replay::Prioritized(b) => b.push(t),
        }
    }

    /// Draw a batch (see [`ReplayBuffer::sample`], [`ReplayBuffer::sample_unique`],
    /// [`PrioritizedReplay::sample`]).
    ///
    /// # Panics
    /// If the buffer is empty, or holds fewer than `batch_size` transitions for a draw
    /// without replacement.
    pub fn sample(&mut self, rng: &mut Rng, batch_size: usize, out: &mut TransitionBatch) {
        match self {
            Replay::Uniform {
                buffer,
                unique: false,
            } => buffer.sample(rng, batch_size, out),
            Replay::Uniform {
                buffer,
                unique: true,
            } => buffer.sample_unique(rng, batch_size, out),
            Replay::Prioritized(b) => b.sample(rng, batch_size, out),
        }
    }

    /// Give the batch's transitions new priorities from their TD errors (uniform replay
    /// ignores them).
    pub fn update_priorities(&mut self, indices: &[usize], td_errors: &[f32]) {
        if let Replay::Prioritized(b) = self {
            b.update_priorities(indices, td_errors);
        }
    }

    /// The contents as named flat tensors (see [`ReplayBuffer::checkpoint_parts`]).
    pub fn checkpoint_parts(&self, prefix: &str) -> Vec<(String, TensorRef<'_>)> {
        match self {
            Replay::Uniform { buffer, .. } => buffer.checkpoint_parts(prefix),
            Replay::Prioritized(b) => b.checkpoint_parts(prefix),
        }
    }

    /// Rebuild a buffer saved by [`Replay::checkpoint_parts`] with the same config.
    ///
    /// # Errors
    /// As [`ReplayBuffer::restore`] and [`PrioritizedReplay::restore`].
    pub fn restore(
        config: &ReplayConfig,
        obs_dim: usize,
        action_space: &Space,
        prefix: &str,
        take: impl FnMut(&str) -> Result<Tensor>,
    ) -> Result<Self> {
        config.validate()?;
        Ok(match &config.prioritized {
            None => Replay::Uniform {
                buffer: ReplayBuffer::restore(
                    config.capacity,
                    obs_dim,
                    action_space,
                    prefix,
                    take,
                )?,
                unique: config.draw.unique,
            },
            Some(p) => Replay::Prioritized(PrioritizedReplay::restore(
                config.capacity,
                obs_dim,
                action_space,
                p,
                &config.draw,
                prefix,
                take,
            )?),
        })
    }
}
