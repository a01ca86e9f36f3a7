//! What ρ's action branch reads ([`ActionInput`]) and Plan-Dist's candidate actions
//! for a Box action space ([`candidate_grid`]).

use super::model::one_hot;
use super::MAX_CANDIDATES;
use crate::error::{MadError, Result};
use crate::nn::Matrix;
use mad_envs::Space;
use serde::{Deserialize, Serialize};

/// What ρ's action branch reads, and so what the planner's action indices `0..n_actions`
/// stand for.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ActionInput {
    /// A one-hot vector over the `n_actions` actions of a discrete (or discretized) space;
    /// every model written before Box actions were supported is of this kind.
    #[default]
    OneHot,
    /// The raw action vector of a Box space, as the authors fed Pendulum's torque to ρ;
    /// the planner chooses among `candidates`.
    Raw {
        /// Values per action (the Box's flat size).
        dim: usize,
        /// The actions Plan-Dist plans over, `n_actions` rows of `dim` values each.
        candidates: Vec<Vec<f32>>,
    },
}

impl ActionInput {
    /// Whether this is [`ActionInput::OneHot`] (which `dynamics.json` leaves out, so a
    /// discrete model's spec reads as it did before raw actions existed).
    pub fn is_one_hot(&self) -> bool {
        matches!(self, ActionInput::OneHot)
    }

    /// Width of one row of the action branch's input, with `n_actions` actions.
    pub fn width(&self, n_actions: usize) -> usize {
        match self {
            ActionInput::OneHot => n_actions,
            ActionInput::Raw { dim, .. } => *dim,
        }
    }

    /// The action branch's input for every planning action, one row each: the identity
    /// for one-hot actions, the candidates for raw ones.
    pub fn planning_inputs(&self, n_actions: usize) -> Matrix<f32> {
        match self {
            ActionInput::OneHot => one_hot(n_actions),
            ActionInput::Raw { dim, candidates } => {
                Matrix::from_vec(candidates.len(), *dim, candidates.concat())
            }
        }
    }

    /// Check the raw candidates against `n_actions`, naming the field that is wrong.
    pub(super) fn validate(&self, n_actions: usize) -> std::result::Result<(), String> {
        let ActionInput::Raw { dim, candidates } = self else {
            return Ok(());
        };
        if *dim == 0 {
            return Err("action_input.dim must be at least 1".into());
        }
        if candidates.is_empty() || candidates.len() > MAX_CANDIDATES {
            return Err(format!(
                "action_input.candidates holds {} actions; the planner needs 1 to {MAX_CANDIDATES}",
                candidates.len()
            ));
        }
        if candidates.len() != n_actions {
            return Err(format!(
                "n_actions is {n_actions} but action_input.candidates holds {} actions",
                candidates.len()
            ));
        }
        for (k, c) in candidates.iter().enumerate() {
            if c.len() != *dim {
                return Err(format!(
                    "action_input.candidates[{k}] has {} values, but action_input.dim is {dim}",
                    c.len()
                ));
            }
            if let Some(v) = c.iter().find(|v| !v.is_finite()) {
                return Err(format!(
                    "action_input.candidates[{k}] holds {v} (candidates must be finite)"
                ));
            }
        }
        Ok(())
    }
}

/// Plan-Dist's candidate actions for a Box action space: `bins` evenly spaced values from
/// each dimension's low to its high bound, every combination of them, the last dimension
/// varying fastest. For Pendulum's torque in [−2, 2] and 11 bins these are the authors'
/// −2, −1.6, …, 2. Value k is `low + k/(bins − 1)·(high − low)`, computed in f64 and
/// rounded once as [`mad_envs::Discretized`] does (so the grid is the action table of a
/// discretized env with as many bins), which makes each the f32 nearest the exact grid
/// point: −0.8 is `-0.8f32`, not the `-0.79999995` of f32 arithmetic.
///
/// # Errors
/// If `space` is not a Box with finite bounds, `bins < 2`, or the grid would hold more
/// than [`MAX_CANDIDATES`] actions.
pub fn candidate_grid(space: &Space, bins: usize) -> Result<Vec<Vec<f32>>> {
    let Space::Box { low, high, .. } = space else {
        return Err(MadError::input(
            "the action space",
            format!("{space} is not a box; discrete actions need no candidate grid"),
        ));
    };
    if bins < 2 {
        return Err(MadError::setting(
            "planning_bins",
            format!("needs at least 2 values per action dimension, got {bins}"),
        ));
    }
    if let Some(i) = (0..low.len()).find(|&i| !(low[i].is_finite() && high[i].is_finite())) {
        return Err(MadError::input(
            "the action space",
            format!(
                "dimension {i} of {space} is unbounded ([{}, {}]); planning candidates need finite bounds",
                low[i], high[i]
            ),
        ));
    }
    let total = u32::try_from(low.len())
        .ok()
        .and_then(|dim| bins.checked_pow(dim))
        .filter(|&t| t <= MAX_CANDIDATES)
        .ok_or_else(|| {
            MadError::setting(
                "planning_bins",
                format!(
                    "{bins} values in each of the {} action dimensions make more than {MAX_CANDIDATES} candidates; lower it",
                    low.len()
                ),
            )
        })?;
    let value = |i: usize, k: usize| {
        let (l, h) = (f64::from(low[i]), f64::from(high[i]));
        (l + k as f64 / (bins - 1) as f64 * (h - l)) as f32
    };
    Ok((0..total)
        .map(|code| {
            // Decode `code` in base `bins`, the last dimension as the lowest digit.
            let mut rest = code;
            let mut c = vec![0.0; low.len()];
            for (i, v) in c.iter_mut().enumerate().rev() {
                *v = value(i, rest % bins);
                rest /= bins;
            }
            c
        })
        .collect())
}
