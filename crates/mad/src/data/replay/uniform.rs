//! The uniform ring buffer: the paper's replay.

use super::saved::*;
use super::transition::*;
use crate::data::Actions;
use crate::error::{MadError, Result};
use mad_envs::{Rng, Space};
use mad_nn::tensor_file::{Tensor, TensorRef};
use rand::Rng as _;

/// A ring buffer of the last `capacity` transitions (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    pub(super) capacity: usize,
    pub(super) obs_dim: usize,
    /// `len × obs_dim` observations, slot-major.
    pub(super) obs: Vec<f32>,
    /// `len × obs_dim` next observations.
    pub(super) next_obs: Vec<f32>,
    /// One action per slot.
    pub(super) actions: Actions,
    /// One reward per slot.
    pub(super) rewards: Vec<f32>,
    /// One 0/1 flag per slot.
    pub(super) terminated: Vec<u8>,
    /// One 0/1 flag per slot.
    pub(super) truncated: Vec<u8>,
    /// Transitions pushed since the buffer was made; the next goes to slot
    /// `n_pushed % capacity`. An i64 so that a checkpoint can borrow it.
    pub(super) n_pushed: i64,
}

impl ReplayBuffer {
    /// An empty buffer of `capacity` transitions of `obs_dim`-wide observations and
    /// actions of `action_space`.
    ///
    /// # Errors
    /// If `capacity` is 0.
    pub fn new(capacity: usize, obs_dim: usize, action_space: &Space) -> Result<Self> {
        check_capacity(capacity)?;
        let mut buffer = ReplayBuffer {
            capacity,
            obs_dim,
            obs: Vec::new(),
            next_obs: Vec::new(),
            actions: Actions::for_space(action_space),
            rewards: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
            n_pushed: 0,
        };
        buffer.reserve_to_capacity();
        Ok(buffer)
    }

    /// Allocate every array for the full capacity now, so that pushing never reallocates.
    fn reserve_to_capacity(&mut self) {
        let free = self.capacity - self.len();
        self.obs.reserve_exact(free * self.obs_dim);
        self.next_obs.reserve_exact(free * self.obs_dim);
        match &mut self.actions {
            Actions::Discrete(v) => v.reserve_exact(free),
            Actions::Continuous { dim, values } => values.reserve_exact(free * *dim),
        }
        self.rewards.reserve_exact(free);
        self.terminated.reserve_exact(free);
        self.truncated.reserve_exact(free);
    }

    /// Number of transitions held.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// The most transitions it holds.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Width of an observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Store `t`, overwriting the oldest transition when full; returns its slot.
    ///
    /// # Panics
    /// If the observations' width or the action's kind do not match the buffer.
    pub fn push(&mut self, t: Transition<'_>) -> usize {
        let d = self.obs_dim;
        assert!(
            t.obs.len() == d && t.next_obs.len() == d,
            "replay: observations of width {} and {}, the buffer holds {d}",
            t.obs.len(),
            t.next_obs.len()
        );
        let slot = (self.n_pushed as u64 % self.capacity as u64) as usize;
        write_action(&mut self.actions, slot, t.action);
        let (terminated, truncated) = (u8::from(t.terminated), u8::from(t.truncated));
        if slot == self.len() {
            self.obs.extend_from_slice(t.obs);
            self.next_obs.extend_from_slice(t.next_obs);
            self.rewards.push(t.reward);
            self.terminated.push(terminated);
            self.truncated.push(truncated);
        } else {
            self.obs[slot * d..(slot + 1) * d].copy_from_slice(t.obs);
            self.next_obs[slot * d..(slot + 1) * d].copy_from_slice(t.next_obs);
            self.rewards[slot] = t.reward;
            self.terminated[slot] = terminated;
            self.truncated[slot] = truncated;
        }
        self.n_pushed += 1;
        slot
    }

    /// The transition in `slot`.
    pub fn get(&self, slot: usize) -> Transition<'_> {
        assert!(slot < self.len(), "replay slot {slot} of {}", self.len());
        let rows = slot * self.obs_dim..(slot + 1) * self.obs_dim;
        Transition {
            obs: &self.obs[rows.clone()],
            action: self.actions.get(slot),
            reward: self.rewards[slot],
            next_obs: &self.next_obs[rows],
            terminated: self.terminated[slot] != 0,
            truncated: self.truncated[slot] != 0,
        }
    }

    /// Draw `batch_size` transitions uniformly, with replacement, into `out`; every
    /// weight is 1.
    ///
    /// # Panics
    /// If the buffer is empty.
    pub fn sample(&self, rng: &mut Rng, batch_size: usize, out: &mut TransitionBatch) {
        assert!(!self.is_empty(), "cannot sample an empty replay buffer");
        out.indices.clear();
        out.indices
            .extend((0..batch_size).map(|_| rng.random_range(0..self.len())));
        out.weights.clear();
        out.weights.resize(batch_size, 1.0);
        self.gather(out);
    }

    /// Draw `batch_size` distinct transitions uniformly (without replacement) into `out`;
    /// every weight is 1. Floyd's algorithm: one draw per row and no scratch beyond the
    /// batch, so a steady-state draw allocates nothing; the rows come in no particular
    /// order, which a batch's loss does not see.
    ///
    /// # Panics
    /// If the buffer holds fewer than `batch_size` transitions.
    pub fn sample_unique(&self, rng: &mut Rng, batch_size: usize, out: &mut TransitionBatch) {
        let n = self.len();
        assert!(
            batch_size <= n,
            "cannot draw {batch_size} distinct transitions from {n}"
        );
        out.indices.clear();
        for j in n - batch_size..n {
            let t = rng.random_range(0..=j);
            let pick = if out.indices.contains(&t) { j } else { t };
            out.indices.push(pick);
        }
        out.weights.clear();
        out.weights.resize(batch_size, 1.0);
        self.gather(out);
    }

    /// Fill `out`'s rows from the slots in `out.indices`.
    pub(super) fn gather(&self, out: &mut TransitionBatch) {
        let d = self.obs_dim;
        out.obs.clear();
        out.next_obs.clear();
        out.rewards.clear();
        out.terminated.clear();
        out.truncated.clear();
        for &slot in &out.indices {
            out.obs
                .extend_from_slice(&self.obs[slot * d..(slot + 1) * d]);
            out.next_obs
                .extend_from_slice(&self.next_obs[slot * d..(slot + 1) * d]);
            out.rewards.push(self.rewards[slot]);
            out.terminated.push(self.terminated[slot] != 0);
            out.truncated.push(self.truncated[slot] != 0);
        }
        if !same_kind(&self.actions, &out.actions) {
            out.actions = match &self.actions {
                Actions::Discrete(_) => Actions::Discrete(Vec::new()),
                Actions::Continuous { dim, .. } => Actions::Continuous {
                    dim: *dim,
                    values: Vec::new(),
                },
            };
        }
        match (&self.actions, &mut out.actions) {
            (Actions::Discrete(from), Actions::Discrete(to)) => {
                to.clear();
                to.extend(out.indices.iter().map(|&slot| from[slot]));
            }
            (Actions::Continuous { dim, values: from }, Actions::Continuous { values: to, .. }) => {
                to.clear();
                for &slot in &out.indices {
                    to.extend_from_slice(&from[slot * dim..(slot + 1) * dim]);
                }
            }
            _ => unreachable!("the batch's actions were reshaped above"),
        }
    }

    /// The contents as named flat tensors, each name `{prefix}_...`, to add to a
    /// checkpoint with `Checkpoint::buffer`.
    pub fn checkpoint_parts(&self, prefix: &str) -> Vec<(String, TensorRef<'_>)> {
        let actions = match &self.actions {
            Actions::Discrete(v) => TensorRef::I64(v),
            Actions::Continuous { values, .. } => TensorRef::F32(values),
        };
        vec![
            (
                format!("{prefix}_n_pushed"),
                TensorRef::I64(std::slice::from_ref(&self.n_pushed)),
            ),
            (format!("{prefix}_obs"), TensorRef::F32(&self.obs)),
            (format!("{prefix}_next_obs"), TensorRef::F32(&self.next_obs)),
            (format!("{prefix}_actions"), actions),
            (format!("{prefix}_rewards"), TensorRef::F32(&self.rewards)),
            (
                format!("{prefix}_terminated"),
                TensorRef::U8(&self.terminated),
            ),
            (
                format!("{prefix}_truncated"),
                TensorRef::U8(&self.truncated),
            ),
        ]
    }

    /// Rebuild a buffer saved by [`ReplayBuffer::checkpoint_parts`] under `prefix`, for
    /// the same `capacity`, `obs_dim` and `action_space`. `take(name)` hands over the
    /// saved tensor of that name (`SavedCheckpoint::take_buffer`).
    ///
    /// # Errors
    /// If `take` fails, or a tensor has the wrong dtype, length or values.
    pub fn restore(
        capacity: usize,
        obs_dim: usize,
        action_space: &Space,
        prefix: &str,
        mut take: impl FnMut(&str) -> Result<Tensor>,
    ) -> Result<Self> {
        check_capacity(capacity)?;
        let mut part = |name: &str| {
            let name = format!("{prefix}_{name}");
            take(&name).map(|tensor| (name, tensor))
        };

        let (name, n_pushed) = part("n_pushed")?;
        let n_pushed = expect_len(&name, i64s(&name, n_pushed)?, 1)?[0];
        if n_pushed < 0 {
            return Err(MadError::input(
                saved(&name),
                format!("is {n_pushed}, not a count"),
            ));
        }
        let len = (n_pushed as u64).min(capacity as u64) as usize;

        let (name, obs) = part("obs")?;
        let obs = expect_len(&name, f32s(&name, obs)?, len * obs_dim)?;
        let (name, next_obs) = part("next_obs")?;
        let next_obs = expect_len(&name, f32s(&name, next_obs)?, len * obs_dim)?;
        let (name, actions) = part("actions")?;
        let actions = match (Actions::for_space(action_space), actions) {
            (Actions::Discrete(_), Tensor::I64(v)) => Actions::Discrete(expect_len(&name, v, len)?),
            (Actions::Continuous { dim, .. }, Tensor::F32(v)) => Actions::Continuous {
                dim,
                values: expect_len(&name, v, len * dim)?,
            },
            (Actions::Discrete(_), other) => return Err(wrong_dtype(&name, &other, "I64")),
            (Actions::Continuous { .. }, other) => return Err(wrong_dtype(&name, &other, "F32")),
        };
        let (name, rewards) = part("rewards")?;
        let rewards = expect_len(&name, f32s(&name, rewards)?, len)?;
        let (name, terminated) = part("terminated")?;
        let terminated = flags(&name, expect_len(&name, u8s(&name, terminated)?, len)?)?;
        let (name, truncated) = part("truncated")?;
        let truncated = flags(&name, expect_len(&name, u8s(&name, truncated)?, len)?)?;

        let mut buffer = ReplayBuffer {
            capacity,
            obs_dim,
            obs,
            next_obs,
            actions,
            rewards,
            terminated,
            truncated,
            n_pushed,
        };
        buffer.reserve_to_capacity();
        Ok(buffer)
    }
}

/// `capacity` is 1 to [`crate::limits::MAX_REPLAY_CAPACITY`] transitions (checked before the
/// buffer allocates them all).
pub(super) fn check_capacity(capacity: usize) -> Result<()> {
    crate::limits::check_size(
        "replay.capacity",
        capacity,
        crate::limits::MAX_REPLAY_CAPACITY,
    )
}
