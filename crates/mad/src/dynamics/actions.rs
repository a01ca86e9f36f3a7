//! What ρ's action branch reads ([`ActionInput`]) and Plan-Dist's candidate actions
//! for a Box action space ([`candidate_grid`]), and the action inputs of dataset rows.

use super::model::one_hot;
use super::MAX_CANDIDATES;
use crate::data::Actions;
use crate::error::{MadError, Result};
use crate::nn::Matrix;
use mad_envs::{ActionGrid, EnvError, Space};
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

/// Plan-Dist's candidate actions for a Box action space: the actions of the one
/// [`ActionGrid`] with `bins` values per dimension (every combination, the last dimension
/// varying fastest). For Pendulum's torque in [−2, 2] and 11 bins these are the authors'
/// −2, −1.6, …, 2; the grid is the action table of a [`mad_envs::Discretized`] env with
/// as many bins, and each value the f32 nearest the exact grid point.
///
/// # Errors
/// If `space` is not a Box with finite bounds, `bins < 2`, or the grid would hold more
/// than [`MAX_CANDIDATES`] actions (naming `planning_bins`).
pub fn candidate_grid(space: &Space, bins: usize) -> Result<Vec<Vec<f32>>> {
    Ok(action_grid(space, bins, "planning_bins")?.actions())
}

/// The [`ActionGrid`] of `bins` values per dimension over `space`, at most
/// [`MAX_CANDIDATES`] actions, with errors naming `setting` (where `bins` came from).
///
/// # Errors
/// As [`candidate_grid`], naming `setting`.
pub fn action_grid(space: &Space, bins: usize, setting: &str) -> Result<ActionGrid> {
    ActionGrid::new(space, bins, MAX_CANDIDATES, setting).map_err(|e| match e {
        EnvError::GridSetting { setting, reason } => MadError::setting(setting, reason),
        EnvError::GridSpace { space, reason } => {
            MadError::input("the action space", format!("{space} {reason}"))
        }
        other => other.into(),
    })
}

/// Write the action branch's input for dataset row `row` into `out`: the one-hot row of a
/// discrete action, or the raw action vector.
pub(super) fn write_action_input(actions: &Actions, row: usize, out: &mut [f32]) {
    match actions {
        Actions::Discrete(a) => {
            out.fill(0.0);
            out[a[row] as usize] = 1.0;
        }
        Actions::Continuous { dim, values } => {
            out.copy_from_slice(&values[row * dim..(row + 1) * dim]);
        }
    }
}

/// The action branch's input for dataset rows `rows`, one row each, `width` wide.
pub(super) fn action_inputs(actions: &Actions, rows: &[usize], width: usize) -> Matrix<f32> {
    let mut m = Matrix::zeros(rows.len(), width);
    for (j, &r) in rows.iter().enumerate() {
        write_action_input(actions, r, m.row_mut(j));
    }
    m
}
