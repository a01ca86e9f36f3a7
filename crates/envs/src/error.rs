//! The one error type of this crate.

use std::path::PathBuf;

/// Everything that can go wrong when building or driving an environment from user input.
///
/// Bugs (stepping before `reset`, an action of the wrong kind from our own code) panic
/// instead; these variants are for input a user can fix.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    /// An environment id that the registry does not know.
    #[error("unknown environment id `{id}`; valid ids are: {valid}")]
    UnknownId {
        /// The id that was asked for.
        id: String,
        /// The valid ids, comma separated.
        valid: String,
    },
    /// A grid map file could not be read.
    #[error("cannot read grid map `{path}`: {source}")]
    MapUnreadable {
        /// The map file.
        path: PathBuf,
        /// The underlying IO error.
        source: std::io::Error,
    },
    /// A grid map file is malformed.
    #[error("malformed grid map `{path}` at line {line}, column {column}: {reason}")]
    MapMalformed {
        /// The map file (or `<string>` for maps parsed from memory).
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// 1-based column number.
        column: usize,
        /// What is wrong there and how to fix it.
        reason: String,
    },
    /// A state vector passed to `set_state` is not a valid state of the environment.
    #[error("invalid state for {env}: {reason}")]
    InvalidState {
        /// The environment id.
        env: String,
        /// What is wrong with the state.
        reason: String,
    },
    /// An action does not belong to the environment's action space.
    #[error("invalid action for {env}: {reason}")]
    InvalidAction {
        /// The environment id.
        env: String,
        /// What is wrong with the action.
        reason: String,
    },
    /// An impossible wrapper setting (e.g. 0 bins).
    #[error("invalid setting: {0}")]
    InvalidSetting(String),
    /// A setting of an even action grid ([`crate::ActionGrid`]: values per dimension)
    /// that makes no grid, or too large a one.
    #[error("invalid setting `{setting}`: {reason}")]
    GridSetting {
        /// The setting's name, as the caller knows it (`planning_bins`, `action_bins`).
        setting: String,
        /// What is wrong and what is allowed.
        reason: String,
    },
    /// An action space that an even grid cannot cover: not a Box, or a dimension unbounded.
    #[error("the action space {space} {reason}")]
    GridSpace {
        /// The action space.
        space: String,
        /// What keeps it from having a grid.
        reason: String,
    },
}
