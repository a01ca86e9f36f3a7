//! The one error type of the `mad` library.

use std::path::PathBuf;

/// Errors from bad input to the library: files, shapes, settings.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MadError {
    /// Reading or writing a file failed.
    #[error("{action} `{path}`: {source}")]
    Io {
        /// What was being done ("reading", "writing", ...).
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The IO error.
        source: std::io::Error,
    },
    /// A file exists but its contents are not what they must be.
    #[error("`{path}`: {reason}")]
    BadFile {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the field or array and how to fix it.
        reason: String,
    },
    /// An impossible setting.
    #[error("invalid setting: {0}")]
    InvalidConfig(String),
    /// An environment error.
    #[error(transparent)]
    Env(#[from] mad_envs::EnvError),
}

/// Shorthand for library results.
pub type Result<T, E = MadError> = std::result::Result<T, E>;
