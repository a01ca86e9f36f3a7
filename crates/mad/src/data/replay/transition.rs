//! One step of experience, a drawn batch, and writing an action into a store.

use crate::data::Actions;
use mad_envs::Action;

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
    pub(super) masses: Vec<f64>,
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

/// Write action `a` into `slot` of `store`, which is either `slot` rows long (append) or
/// longer (overwrite).
pub(super) fn write_action(store: &mut Actions, slot: usize, a: Action<'_>) {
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

pub(super) fn same_kind(a: &Actions, b: &Actions) -> bool {
    match (a, b) {
        (Actions::Discrete(_), Actions::Discrete(_)) => true,
        (Actions::Continuous { dim: x, .. }, Actions::Continuous { dim: y, .. }) => x == y,
        _ => false,
    }
}
