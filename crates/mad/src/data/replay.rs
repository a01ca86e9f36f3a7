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

use super::sum_tree::SumTree;
use super::Actions;
use crate::error::{MadError, Result};
use mad_envs::{Action, Rng, Space};
use mad_nn::tensor_file::{Tensor, TensorRef};
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// One step of experience, borrowed from the loop that made it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition<'a> {
    /// The observation the action was taken in.
    pub obs: &'a [f32],
    /// The action.
    pub action: Action<'a>,
    /// The reward received (the env's f64 reward, narrowed to f32).
    pub reward: f32,
    /// The observation after the step.
    pub next_obs: &'a [f32],
    /// The step ended the episode inside the MDP: do not bootstrap from `next_obs`.
    pub terminated: bool,
    /// The step hit a time limit: `next_obs` still has a value.
    pub truncated: bool,
}

/// A drawn batch, row `k` from slot `indices[k]`; reused from step to step.
#[derive(Debug, Clone, PartialEq)]
pub struct TransitionBatch {
    /// The slot of each row (for [`PrioritizedReplay::update_priorities`]).
    pub indices: Vec<usize>,
    /// `batch × obs_dim` observations.
    pub obs: Vec<f32>,
    /// One action per row.
    pub actions: Actions,
    /// One reward per row.
    pub rewards: Vec<f32>,
    /// `batch × obs_dim` next observations.
    pub next_obs: Vec<f32>,
    /// Per row: the episode ended inside the MDP.
    pub terminated: Vec<bool>,
    /// Per row: the episode hit a time limit.
    pub truncated: Vec<bool>,
    /// Importance-sampling weights (largest 1), or all 1 for uniform replay.
    pub weights: Vec<f32>,
    /// Scratch: the mass of each prioritized draw.
    masses: Vec<f64>,
}

impl Default for TransitionBatch {
    fn default() -> Self {
        TransitionBatch {
            indices: Vec::new(),
            obs: Vec::new(),
            actions: Actions::Discrete(Vec::new()),
            rewards: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
            weights: Vec::new(),
            masses: Vec::new(),
        }
    }
}

impl TransitionBatch {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.indices.len()
    }

    /// Whether it has no rows.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
}

/// A ring buffer of the last `capacity` transitions (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    /// `len × obs_dim` observations, slot-major.
    obs: Vec<f32>,
    /// `len × obs_dim` next observations.
    next_obs: Vec<f32>,
    /// One action per slot.
    actions: Actions,
    /// One reward per slot.
    rewards: Vec<f32>,
    /// One 0/1 flag per slot.
    terminated: Vec<u8>,
    /// One 0/1 flag per slot.
    truncated: Vec<u8>,
    /// Transitions pushed since the buffer was made; the next goes to slot
    /// `n_pushed % capacity`. An i64 so that a checkpoint can borrow it.
    n_pushed: i64,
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
    fn gather(&self, out: &mut TransitionBatch) {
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
fn check_capacity(capacity: usize) -> Result<()> {
    crate::limits::check_size(
        "replay.capacity",
        capacity,
        crate::limits::MAX_REPLAY_CAPACITY,
    )
}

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

/// How a new transition's priority is set under prioritized replay.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NewPriority {
    /// The largest priority `(|δ| + ε)^α` given so far, 1 before any update (Schaul et
    /// al. 2016, Algorithm 1).
    #[default]
    Largest,
    /// `(p_max + ε)^α`, `p_max` the largest leaf set so far (new transitions included), 0
    /// before any: machin 0.4.2's `PrioritizedBuffer.append`, which normalizes the tree's
    /// largest leaf, a priority already normalized, once more. The first transitions get
    /// 0.063, 0.21, 0.40, ... up to the fixed point ≈ 1.02; after updates, a new
    /// transition ranks below the largest priority when that exceeds it.
    Renormalized,
}

/// How batches are drawn, beyond what [`ReplayConfig`] chooses: ours by default, machin
/// 0.4.2's (the authors' collectors' library) as options. Files written before these
/// rules existed read as the defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrawRules {
    /// Uniform replay: a batch's transitions are distinct (machin 0.4.2's `Buffer` draws
    /// with `random_unique`); false: with replacement (ours).
    pub unique: bool,
    /// Prioritized replay: β grows by this after every batch, up to 1 (machin 0.4.2's
    /// `beta_increment_per_sampling`: 0.001); 0: fixed (ours).
    pub beta_increment: f64,
    /// Prioritized replay: a new transition's priority.
    pub new_priority: NewPriority,
}

impl Default for DrawRules {
    fn default() -> Self {
        DrawRules {
            unique: false,
            beta_increment: 0.0,
            new_priority: NewPriority::Largest,
        }
    }
}

impl DrawRules {
    /// Check the rules against the replay they shape (`prioritized` or uniform), naming
    /// the setting that is wrong.
    pub fn validate(&self, prioritized: bool) -> Result<()> {
        let b = self.beta_increment;
        if !(b.is_finite() && b >= 0.0) {
            return Err(MadError::setting(
                "replay.draw.beta_increment",
                format!("must be ≥ 0, got {b}"),
            ));
        }
        if prioritized && self.unique {
            return Err(MadError::setting(
                "replay.draw.unique",
                "applies to uniform replay; prioritized draws are stratified by priority",
            ));
        }
        if !prioritized && (b != 0.0 || self.new_priority != NewPriority::Largest) {
            return Err(MadError::setting(
                if b != 0.0 {
                    "replay.draw.beta_increment"
                } else {
                    "replay.draw.new_priority"
                },
                "applies to prioritized replay (replay.prioritized is null)",
            ));
        }
        Ok(())
    }
}

/// A [`ReplayBuffer`] drawn by priority (see the module docs).
#[derive(Debug, Clone)]
pub struct PrioritizedReplay {
    buffer: ReplayBuffer,
    config: PrioritizedReplayConfig,
    rules: DrawRules,
    /// One leaf per slot; slots not yet filled are 0 and never drawn.
    tree: SumTree,
    /// The largest priority given so far: new transitions' ([`NewPriority::Largest`]: 1
    /// before any update), or what theirs is normalized from ([`NewPriority::Renormalized`]:
    /// 0 before any transition).
    max_priority: f32,
    /// The IS exponent of the next batch: `config.beta`, plus `rules.beta_increment` per
    /// batch drawn, at most 1 (or `config.beta` if that is larger).
    beta: f64,
    /// Scratch of an update: the new priorities and the touched tree nodes.
    priorities: Vec<f32>,
    nodes: Vec<usize>,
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

/// Write action `a` into `slot` of `store`, which is either `slot` rows long (append) or
/// longer (overwrite).
fn write_action(store: &mut Actions, slot: usize, a: Action<'_>) {
    match (store, a) {
        (Actions::Discrete(v), Action::Discrete(i)) => {
            if slot == v.len() {
                v.push(i as i64);
            } else {
                v[slot] = i as i64;
            }
        }
        (Actions::Continuous { dim, values }, Action::Continuous(x)) if x.len() == *dim => {
            if slot * *dim == values.len() {
                values.extend_from_slice(x);
            } else {
                values[slot * *dim..(slot + 1) * *dim].copy_from_slice(x);
            }
        }
        (store, a) => panic!("action {a:?} does not fit the replay buffer's {store:?}"),
    }
}

fn same_kind(a: &Actions, b: &Actions) -> bool {
    match (a, b) {
        (Actions::Discrete(_), Actions::Discrete(_)) => true,
        (Actions::Continuous { dim: x, .. }, Actions::Continuous { dim: y, .. }) => x == y,
        _ => false,
    }
}

/// How errors name a saved tensor.
fn saved(name: &str) -> String {
    format!("checkpoint buffer `{name}`")
}

fn wrong_dtype(name: &str, t: &Tensor, expected: &str) -> MadError {
    MadError::input(
        saved(name),
        format!("is {}, expected {expected}", t.dtype_name()),
    )
}

fn expect_len<T>(name: &str, v: Vec<T>, len: usize) -> Result<Vec<T>> {
    if v.len() == len {
        Ok(v)
    } else {
        Err(MadError::Shape {
            what: saved(name),
            expected: format!("{len} values"),
            found: format!("{} values", v.len()),
        })
    }
}

fn f32s(name: &str, t: Tensor) -> Result<Vec<f32>> {
    match t {
        Tensor::F32(v) => Ok(v),
        other => Err(wrong_dtype(name, &other, "F32")),
    }
}

fn f64s(name: &str, t: Tensor) -> Result<Vec<f64>> {
    match t {
        Tensor::F64(v) => Ok(v),
        other => Err(wrong_dtype(name, &other, "F64")),
    }
}

fn i64s(name: &str, t: Tensor) -> Result<Vec<i64>> {
    match t {
        Tensor::I64(v) => Ok(v),
        other => Err(wrong_dtype(name, &other, "I64")),
    }
}

fn u8s(name: &str, t: Tensor) -> Result<Vec<u8>> {
    match t {
        Tensor::U8(v) => Ok(v),
        other => Err(wrong_dtype(name, &other, "U8")),
    }
}

/// Check that every flag is 0 or 1.
fn flags(name: &str, v: Vec<u8>) -> Result<Vec<u8>> {
    match v.iter().position(|&b| b > 1) {
        None => Ok(v),
        Some(i) => Err(MadError::input(
            saved(name),
            format!("element {i} is {}, a flag must be 0 or 1", v[i]),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::sum_tree::assert_counts_follow;
    use mad_nn::tensor_file::{tensors_from_bytes, tensors_to_bytes};
    use rand::SeedableRng;
    use std::collections::HashMap;

    const OBS_DIM: usize = 2;

    fn discrete() -> Space {
        Space::Discrete { n: 5 }
    }

    fn continuous() -> Space {
        Space::box1(vec![-1.0; 3], vec![1.0; 3])
    }

    /// Push transition number `k` (its observations, action and reward all encode `k`).
    fn push_kth(push: &mut impl FnMut(Transition<'_>) -> usize, space: &Space, k: usize) -> usize {
        let obs = [k as f32, -(k as f32)];
        let next_obs = [k as f32 + 0.5, 0.0];
        let row = [k as f32 / 100.0; 3];
        let action = match space {
            Space::Discrete { n } => Action::Discrete(k % n),
            Space::Box { .. } => Action::Continuous(&row),
        };
        push(Transition {
            obs: &obs,
            action,
            reward: k as f32,
            next_obs: &next_obs,
            terminated: k % 3 == 0,
            truncated: k % 5 == 0,
        })
    }

    /// The buffer's parts written to safetensors bytes and read back, as a checkpoint does.
    fn saved(parts: &[(String, TensorRef<'_>)]) -> HashMap<String, Tensor> {
        let bytes = tensors_to_bytes(parts, HashMap::new()).unwrap();
        tensors_from_bytes(&bytes).unwrap().tensors
    }

    fn taker(mut tensors: HashMap<String, Tensor>) -> impl FnMut(&str) -> Result<Tensor> {
        move |name| {
            tensors
                .remove(name)
                .ok_or_else(|| MadError::input(name, "missing"))
        }
    }

    /// Each batch row is the transition of its slot.
    fn assert_rows_match(buffer: &ReplayBuffer, batch: &TransitionBatch) {
        for (row, &slot) in batch.indices.iter().enumerate() {
            let t = buffer.get(slot);
            let d = buffer.obs_dim();
            assert_eq!(&batch.obs[row * d..(row + 1) * d], t.obs);
            assert_eq!(&batch.next_obs[row * d..(row + 1) * d], t.next_obs);
            assert_eq!(batch.actions.get(row), t.action);
            assert_eq!(batch.rewards[row], t.reward);
            assert_eq!(batch.terminated[row], t.terminated);
            assert_eq!(batch.truncated[row], t.truncated);
        }
    }

    #[test]
    fn ring_overwrites_the_oldest_first() {
        let space = discrete();
        let mut buffer = ReplayBuffer::new(3, OBS_DIM, &space).unwrap();
        let slots: Vec<usize> = (0..5)
            .map(|k| push_kth(&mut |t| buffer.push(t), &space, k))
            .collect();
        assert_eq!(slots, [0, 1, 2, 0, 1]);
        assert_eq!((buffer.len(), buffer.capacity()), (3, 3));
        // Slot 0 holds transition 3, slot 1 transition 4, slot 2 still transition 2.
        for (slot, k) in [(0, 3), (1, 4), (2, 2)] {
            let t = buffer.get(slot);
            assert_eq!(t.obs, [k as f32, -(k as f32)]);
            assert_eq!(t.action, Action::Discrete(k));
            assert_eq!(t.reward, k as f32);
            assert_eq!(t.terminated, k % 3 == 0);
        }
        // Full, it no longer grows its arrays.
        assert_eq!(buffer.obs.len(), 3 * OBS_DIM);
    }

    #[test]
    fn uniform_sampling_covers_every_filled_slot() {
        let space = continuous();
        let mut buffer = ReplayBuffer::new(10, OBS_DIM, &space).unwrap();
        let mut rng = Rng::seed_from_u64(4);
        let mut batch = TransitionBatch::default();
        for k in 0..4 {
            push_kth(&mut |t| buffer.push(t), &space, k);
        }
        buffer.sample(&mut rng, 100, &mut batch);
        assert!(batch.indices.iter().all(|&slot| slot < 4));
        assert_rows_match(&buffer, &batch);

        for k in 4..23 {
            push_kth(&mut |t| buffer.push(t), &space, k);
        }
        let mut counts = [0usize; 10];
        for _ in 0..500 {
            buffer.sample(&mut rng, 100, &mut batch);
            assert_eq!(batch.len(), 100);
            assert!(batch.weights.iter().all(|&w| w == 1.0));
            batch.indices.iter().for_each(|&slot| counts[slot] += 1);
        }
        assert_rows_match(&buffer, &batch);
        assert_counts_follow(&counts, &[1.0; 10]);
    }

    fn per_config() -> PrioritizedReplayConfig {
        PrioritizedReplayConfig {
            alpha: 0.6,
            beta: 0.4,
            epsilon: 0.01,
        }
    }

    #[test]
    fn prioritized_sampling_follows_priorities() {
        let space = discrete();
        let config = per_config();
        let mut replay =
            PrioritizedReplay::new(16, OBS_DIM, &space, &config, &DrawRules::default()).unwrap();
        for k in 0..12 {
            push_kth(&mut |t| replay.push(t), &space, k);
        }
        let slots: Vec<usize> = (0..12).collect();
        let td_errors: Vec<f32> = (0..12).map(|k| [0.0, -0.5, 2.0, 0.1][k % 4]).collect();
        replay.update_priorities(&slots, &td_errors);
        let mut priorities = vec![0.0f64; 16]; // slots 12..16 are empty
        for (&slot, &delta) in slots.iter().zip(&td_errors) {
            priorities[slot] = (f64::from(delta.abs()) + config.epsilon).powf(config.alpha);
            assert_eq!(replay.priority(slot), priorities[slot] as f32);
        }

        let mut rng = Rng::seed_from_u64(5);
        let mut batch = TransitionBatch::default();
        let mut counts = vec![0usize; 16];
        let total: f64 = slots.iter().map(|&s| f64::from(replay.priority(s))).sum();
        for _ in 0..2000 {
            replay.sample(&mut rng, 32, &mut batch);
            // w = (N·P)^(−β) over the batch's largest, i.e. (p_min / p)^β.
            let weight =
                |slot: usize| (12.0 * f64::from(replay.priority(slot)) / total).powf(-config.beta);
            let max = batch.indices.iter().map(|&s| weight(s)).fold(0.0, f64::max);
            for (&slot, &w) in batch.indices.iter().zip(&batch.weights) {
                counts[slot] += 1;
                assert!((f64::from(w) - weight(slot) / max).abs() < 1e-6);
            }
        }
        assert_rows_match(replay.buffer(), &batch);
        assert_counts_follow(&counts, &priorities);
    }

    #[test]
    fn new_transitions_get_the_largest_priority() {
        let space = discrete();
        let mut replay =
            PrioritizedReplay::new(4, OBS_DIM, &space, &per_config(), &DrawRules::default())
                .unwrap();
        let first = push_kth(&mut |t| replay.push(t), &space, 0);
        assert_eq!(replay.priority(first), 1.0);
        replay.update_priorities(&[first], &[3.0]);
        let high = replay.priority(first);
        assert!(high > 1.0);
        // The largest priority given so far, even after it was lowered again.
        replay.update_priorities(&[first], &[0.0]);
        let second = push_kth(&mut |t| replay.push(t), &space, 1);
        assert_eq!(replay.priority(second), high);
    }

    #[test]
    fn checkpoint_round_trip_draws_the_same_batches() {
        // Uniform, discrete actions, wrapped around the ring.
        let space = discrete();
        let mut buffer = ReplayBuffer::new(7, OBS_DIM, &space).unwrap();
        for k in 0..11 {
            push_kth(&mut |t| buffer.push(t), &space, k);
        }
        let mut restored = ReplayBuffer::restore(
            7,
            OBS_DIM,
            &space,
            "replay",
            taker(saved(&buffer.checkpoint_parts("replay"))),
        )
        .unwrap();
        assert_eq!(restored, buffer);
        let mut rng = Rng::seed_from_u64(6);
        let (mut a, mut b) = (TransitionBatch::default(), TransitionBatch::default());
        for k in 11..20 {
            push_kth(&mut |t| buffer.push(t), &space, k);
            push_kth(&mut |t| restored.push(t), &space, k);
            buffer.sample(&mut rng.clone(), 10, &mut a);
            restored.sample(&mut rng, 10, &mut b);
            assert_eq!(a, b);
        }

        // Prioritized, continuous actions, partly filled, with updated priorities.
        let space = continuous();
        let config = per_config();
        let mut replay =
            PrioritizedReplay::new(50, OBS_DIM, &space, &config, &DrawRules::default()).unwrap();
        let mut rng = Rng::seed_from_u64(7);
        for k in 0..30 {
            push_kth(&mut |t| replay.push(t), &space, k);
            replay.sample(&mut rng, 4, &mut a);
            let td_errors: Vec<f32> = (0..4).map(|_| rng.random_range(-2.0..2.0)).collect();
            replay.update_priorities(&a.indices, &td_errors);
        }
        let parts = saved(&replay.checkpoint_parts("per"));
        let mut restored = PrioritizedReplay::restore(
            50,
            OBS_DIM,
            &space,
            &config,
            &DrawRules::default(),
            "per",
            taker(parts),
        )
        .unwrap();
        for k in 30..40 {
            for r in [&mut replay, &mut restored] {
                push_kth(&mut |t| r.push(t), &space, k);
            }
            replay.sample(&mut rng.clone(), 8, &mut a);
            restored.sample(&mut rng, 8, &mut b);
            assert_eq!(a, b);
            let td_errors: Vec<f32> = (0..8).map(|i| i as f32 * 0.3).collect();
            replay.update_priorities(&a.indices, &td_errors);
            restored.update_priorities(&b.indices, &td_errors);
        }
        assert_eq!(restored.tree.leaves(), replay.tree.leaves());
        assert_eq!(restored.tree.total(), replay.tree.total());
    }

    #[test]
    fn restoring_a_malformed_checkpoint_errors() {
        let space = continuous();
        let config = per_config();
        let mut replay =
            PrioritizedReplay::new(8, OBS_DIM, &space, &config, &DrawRules::default()).unwrap();
        for k in 0..5 {
            push_kth(&mut |t| replay.push(t), &space, k);
        }
        let good = saved(&replay.checkpoint_parts("per"));
        let restore = |tensors: HashMap<String, Tensor>, capacity: usize, space: &Space| {
            PrioritizedReplay::restore(
                capacity,
                OBS_DIM,
                space,
                &config,
                &DrawRules::default(),
                "per",
                taker(tensors),
            )
        };
        assert!(restore(good.clone(), 8, &space).is_ok());

        let with = |name: &str, t: Tensor| {
            let mut tensors = good.clone();
            tensors.insert(name.to_string(), t);
            tensors
        };
        let mut missing = good.clone();
        missing.remove("per_rewards");
        let bad = [
            ("missing rewards", missing),
            ("short obs", with("per_obs", Tensor::F32(vec![0.0; 9]))),
            (
                "long next_obs",
                with("per_next_obs", Tensor::F32(vec![0.0; 11])),
            ),
            (
                "short actions",
                with("per_actions", Tensor::F32(vec![0.0; 14])),
            ),
            (
                "integer actions",
                with("per_actions", Tensor::I64(vec![0; 15])),
            ),
            (
                "f64 rewards",
                with("per_rewards", Tensor::F64(vec![0.0; 5])),
            ),
            (
                "flag of 2",
                with("per_truncated", Tensor::U8(vec![0, 0, 2, 0, 0])),
            ),
            (
                "negative count",
                with("per_n_pushed", Tensor::I64(vec![-1])),
            ),
            ("two counts", with("per_n_pushed", Tensor::I64(vec![5, 5]))),
            ("more pushed", with("per_n_pushed", Tensor::I64(vec![6]))),
            (
                "zero priority",
                with("per_priorities", Tensor::F32(vec![1.0, 0.0, 1.0, 1.0, 1.0])),
            ),
            (
                "priority above the max",
                with("per_priorities", Tensor::F32(vec![2.0; 5])),
            ),
            (
                "priorities of the capacity",
                with("per_priorities", Tensor::F32(vec![1.0; 8])),
            ),
            (
                "NaN max",
                with("per_max_priority", Tensor::F32(vec![f32::NAN])),
            ),
        ];
        for (what, tensors) in bad {
            assert!(restore(tensors, 8, &space).is_err(), "{what}");
        }
        // Another capacity or action space than the saved one.
        assert!(restore(good.clone(), 4, &space).is_err());
        assert!(restore(good.clone(), 8, &discrete()).is_err());
        assert!(restore(good, 0, &space).is_err());
    }

    #[test]
    fn bad_settings_are_errors() {
        assert!(ReplayBuffer::new(0, OBS_DIM, &discrete()).is_err());
        let bad_configs = [
            PrioritizedReplayConfig {
                alpha: -1.0,
                ..per_config()
            },
            PrioritizedReplayConfig {
                beta: f64::NAN,
                ..per_config()
            },
            PrioritizedReplayConfig {
                epsilon: 0.0,
                ..per_config()
            },
        ];
        for config in bad_configs {
            assert!(PrioritizedReplay::new(
                4,
                OBS_DIM,
                &discrete(),
                &config,
                &DrawRules::default()
            )
            .is_err());
        }
    }

    fn machin_rules() -> DrawRules {
        DrawRules {
            unique: false,
            beta_increment: 0.001,
            new_priority: NewPriority::Renormalized,
        }
    }

    #[test]
    fn unique_draws_hold_distinct_slots_and_cover_the_buffer_uniformly() {
        let space = discrete();
        let mut buffer = ReplayBuffer::new(40, OBS_DIM, &space).unwrap();
        for k in 0..30 {
            push_kth(&mut |t| buffer.push(t), &space, k);
        }
        let mut rng = Rng::seed_from_u64(8);
        let mut batch = TransitionBatch::default();
        let mut counts = vec![0usize; 30];
        for _ in 0..3000 {
            buffer.sample_unique(&mut rng, 10, &mut batch);
            let mut slots = batch.indices.clone();
            slots.sort_unstable();
            slots.dedup();
            assert_eq!(slots.len(), 10, "a slot drawn twice: {:?}", batch.indices);
            batch.indices.iter().for_each(|&slot| counts[slot] += 1);
        }
        assert_rows_match(&buffer, &batch);
        assert_counts_follow(&counts, &[1.0; 30]);
        // The whole buffer is a valid batch: every slot once.
        buffer.sample_unique(&mut rng, 30, &mut batch);
        let mut slots = batch.indices.clone();
        slots.sort_unstable();
        assert_eq!(slots, (0..30).collect::<Vec<_>>());
    }

    #[test]
    fn renormalized_new_priorities_follow_machin() {
        let space = discrete();
        let config = per_config();
        let mut replay =
            PrioritizedReplay::new(8, OBS_DIM, &space, &config, &machin_rules()).unwrap();
        // machin 0.4.2: priority = (largest leaf + ε)^α, the largest leaf 0 at first.
        let mut largest = 0.0f64;
        for k in 0..4 {
            let slot = push_kth(&mut |t| replay.push(t), &space, k);
            let want = (largest + config.epsilon).powf(config.alpha);
            assert!((f64::from(replay.priority(slot)) - want).abs() < 1e-6);
            largest = want;
        }
        assert!((f64::from(replay.priority(0)) - 0.01f64.powf(0.6)).abs() < 1e-7);
        // A large TD error sets the largest leaf; a new transition is normalized from it
        // and ranks below it.
        replay.update_priorities(&[0], &[9.0]);
        let top = f64::from(replay.priority(0));
        let slot = push_kth(&mut |t| replay.push(t), &space, 4);
        let p = f64::from(replay.priority(slot));
        assert!((p - (top + config.epsilon).powf(config.alpha)).abs() < 1e-5);
        assert!(p < top);
    }

    #[test]
    fn beta_grows_by_its_increment_per_batch_up_to_one() {
        let space = discrete();
        let config = per_config();
        let mut replay =
            PrioritizedReplay::new(16, OBS_DIM, &space, &config, &machin_rules()).unwrap();
        for k in 0..12 {
            push_kth(&mut |t| replay.push(t), &space, k);
        }
        let slots: Vec<usize> = (0..12).collect();
        let td: Vec<f32> = (0..12).map(|k| k as f32 * 0.25).collect();
        replay.update_priorities(&slots, &td);
        let mut rng = Rng::seed_from_u64(9);
        let mut batch = TransitionBatch::default();
        let total: f64 = slots.iter().map(|&s| f64::from(replay.priority(s))).sum();
        for k in 0..700 {
            let beta = replay.beta();
            assert!(
                (beta - (0.4 + 0.001 * k as f64).min(1.0)).abs() < 1e-9,
                "batch {k}"
            );
            replay.sample(&mut rng, 8, &mut batch);
            // The batch was weighted with the β before its draw.
            let weight =
                |slot: usize| (12.0 * f64::from(replay.priority(slot)) / total).powf(-beta);
            let max = batch.indices.iter().map(|&s| weight(s)).fold(0.0, f64::max);
            for (&slot, &w) in batch.indices.iter().zip(&batch.weights) {
                assert!((f64::from(w) - weight(slot) / max).abs() < 1e-5);
            }
        }
        assert_eq!(replay.beta(), 1.0);

        // A checkpoint keeps the annealed β.
        let mut fresh =
            PrioritizedReplay::new(16, OBS_DIM, &space, &config, &machin_rules()).unwrap();
        push_kth(&mut |t| fresh.push(t), &space, 0);
        fresh.sample(&mut rng, 4, &mut batch);
        let parts = saved(&fresh.checkpoint_parts("per"));
        assert!(parts.contains_key("per_beta"));
        let restored = PrioritizedReplay::restore(
            16,
            OBS_DIM,
            &space,
            &config,
            &machin_rules(),
            "per",
            taker(parts),
        )
        .unwrap();
        assert_eq!(restored.beta(), fresh.beta());
        assert!((restored.beta() - 0.401).abs() < 1e-12);
        // A fixed β saves none.
        let fixed =
            PrioritizedReplay::new(16, OBS_DIM, &space, &config, &DrawRules::default()).unwrap();
        assert!(!saved(&fixed.checkpoint_parts("per")).contains_key("per_beta"));
    }

    #[test]
    fn draw_rules_that_do_not_fit_the_replay_are_refused_by_name() {
        let space = discrete();
        let mut config = ReplayConfig {
            capacity: 10,
            prioritized: None,
            draw: DrawRules {
                beta_increment: 0.001,
                ..DrawRules::default()
            },
        };
        let e = Replay::new(&config, OBS_DIM, &space)
            .unwrap_err()
            .to_string();
        assert!(e.contains("replay.draw.beta_increment"), "{e}");
        config.draw = DrawRules {
            new_priority: NewPriority::Renormalized,
            ..DrawRules::default()
        };
        let e = Replay::new(&config, OBS_DIM, &space)
            .unwrap_err()
            .to_string();
        assert!(e.contains("replay.draw.new_priority"), "{e}");
        config.prioritized = Some(per_config());
        config.draw = DrawRules {
            unique: true,
            ..DrawRules::default()
        };
        let e = Replay::new(&config, OBS_DIM, &space)
            .unwrap_err()
            .to_string();
        assert!(e.contains("replay.draw.unique"), "{e}");
        config.draw = DrawRules {
            beta_increment: -0.1,
            ..DrawRules::default()
        };
        let e = Replay::new(&config, OBS_DIM, &space)
            .unwrap_err()
            .to_string();
        assert!(e.contains("replay.draw.beta_increment"), "{e}");
        // A config file written before the rules existed reads as ours.
        let old: ReplayConfig =
            serde_json::from_str(r#"{"capacity": 10, "prioritized": null}"#).unwrap();
        assert_eq!(old.draw, DrawRules::default());
    }
}
