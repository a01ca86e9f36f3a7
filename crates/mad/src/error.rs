//! The one error type of the `mad` library.
//!
//! Every variant carries what is wrong in named fields, so that a front end (the CLI,
//! the Python bindings) can add its own hints: messages here never name a command or a
//! flag.

use std::path::PathBuf;

/// Errors from bad input to the library: files, shapes, settings, directories.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MadError {
    /// Reading or writing a file failed.
    #[error("{action} `{}`", path.display())]
    Io {
        /// What was being done ("reading", "writing", ...).
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The IO error (the message's cause).
        source: std::io::Error,
    },
    /// A file exists but its contents are not what they must be.
    #[error("`{}`: {reason}", path.display())]
    BadFile {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the field or array and how to fix it.
        reason: String,
    },
    /// A setting is out of range or contradicts another.
    #[error("invalid setting `{setting}`: {reason}")]
    InvalidSetting {
        /// The setting's name, as it appears in the config (`optimizer.lr`).
        setting: String,
        /// What is wrong and what is allowed.
        reason: String,
    },
    /// A setting the caller gave (a file's field, a typed flag, a keyword argument) is out
    /// of range or contradicts another, named by where it came from
    /// ([`crate::settings::Overrides::attribute`]).
    #[error("invalid {source_label}: {reason}")]
    SettingFrom {
        /// Where the setting came from, with its name: ``--steps 0 (setting `schedule.steps`)``.
        source_label: String,
        /// The setting's name, as it appears in the config (`schedule.steps`).
        setting: String,
        /// What is wrong and what is allowed.
        reason: String,
    },
    /// Data of the wrong shape.
    #[error("{what}: expected {expected}, found {found}")]
    Shape {
        /// The data.
        what: String,
        /// The shape it must have.
        expected: String,
        /// The shape it has.
        found: String,
    },
    /// A value that is not allowed (a NaN observation, an out-of-range index).
    #[error("{what} {reason}")]
    InvalidInput {
        /// The value.
        what: String,
        /// What is wrong with it.
        reason: String,
    },
    /// Two inputs that must belong together do not (an embedding and a dataset of
    /// different envs, a dynamics model trained on another embedding).
    #[error("{what}: {reason}")]
    Mismatch {
        /// What was combined.
        what: String,
        /// How they differ.
        reason: String,
    },
    /// A model directory that does not exist.
    #[error("model directory `{}` does not exist (expected a {kind} model)", path.display())]
    NoModel {
        /// The directory.
        path: PathBuf,
        /// What kind of model was expected (`embedding`, `dynamics`).
        kind: &'static str,
    },
    /// An output directory already holds a run or a model, and nothing said what to do
    /// with it.
    #[error("`{}` already holds a run; continue it or replace it, or write elsewhere", path.display())]
    OutputExists {
        /// The directory.
        path: PathBuf,
    },
    /// Another run holds the output directory's lock: two runs writing one directory at
    /// once would lose one of them.
    #[error("`{}` is in use by another run ({holder}), which holds its lock `{}`; wait for it to end, or, if no run is live there, remove that lock file", path.display(), lock.display())]
    RunLocked {
        /// The run directory.
        path: PathBuf,
        /// Its lock file.
        lock: PathBuf,
        /// Who holds it (`process 123 on node7`), as its lock file says.
        holder: String,
    },
    /// Resuming was asked for but the directory holds no checkpoint.
    #[error("`{}` holds no checkpoint to resume from", path.display())]
    NoCheckpoint {
        /// The run directory.
        path: PathBuf,
    },
    /// Resuming was asked for but the run in the directory has finished: its model is
    /// there, and there is nothing to resume.
    #[error("`{}` holds a finished run (its model `{model}` is there): it is already finished; nothing to resume", path.display())]
    AlreadyFinished {
        /// The run directory.
        path: PathBuf,
        /// The model file that marks it finished.
        model: String,
    },
    /// The checkpoint was made by a run with other settings, another seed, or on other
    /// inputs (data, φ).
    #[error("the checkpoint `{}` does not match this run: {reason}", path.display())]
    CheckpointMismatch {
        /// The checkpoint directory.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
    /// The caller stopped a run before it finished (see `run::RunDir::with_stop`).
    #[error("the run in `{}` was stopped after step {step} and saved a checkpoint there; resuming it continues from that step", path.display())]
    Interrupted {
        /// The run directory.
        path: PathBuf,
        /// The step it stopped after (its checkpoint's).
        step: usize,
    },
    /// The caller stopped a run that was to replace a directory's contents before it
    /// finished: the directory keeps what it held, and the stopped run's staging directory
    /// is removed (nothing to resume).
    #[error("the run replacing `{}` was stopped after step {step}; `{}` keeps what it held, and nothing of the stopped run is kept", path.display(), path.display())]
    StoppedOverwrite {
        /// The directory it was to replace.
        path: PathBuf,
        /// The step it stopped after.
        step: usize,
    },
    /// A training loss stopped being finite, or exploded past its bound: the run fails
    /// instead of saving NaN or useless weights (see `run::LossWatch`).
    #[error("{what} is {value:e} at step {step}{}: the run diverged and stops; nothing from this step is saved (an earlier checkpoint, if any, is kept). {hint}", exploded(*.bound))]
    Diverged {
        /// The quantity that diverged, e.g. "φ's loss".
        what: String,
        /// The step (or update) at which it first diverged.
        step: usize,
        /// Its value (NaN, ±∞, or a finite value past `bound`).
        value: f64,
        /// The magnitude a finite value passed (`run::LossWatch::bound`); `None` for a
        /// value that is not finite.
        bound: Option<f64>,
        /// What to change, naming the setting.
        hint: String,
    },
    /// The caller's hook failed after a stage of the chain (`chain::Hooks::finished`):
    /// the chain stops there, with that stage's output written.
    #[error("after the chain's {stage} stage")]
    Hook {
        /// The stage that had finished (`collect`, `embedding`, `dynamics`, `plan`).
        stage: &'static str,
        /// The caller's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// An environment error.
    #[error(transparent)]
    Env(#[from] mad_envs::EnvError),
}

impl MadError {
    /// A [`MadError::InvalidSetting`].
    pub fn setting(setting: impl Into<String>, reason: impl Into<String>) -> Self {
        MadError::InvalidSetting {
            setting: setting.into(),
            reason: reason.into(),
        }
    }

    /// A [`MadError::InvalidInput`].
    pub fn input(what: impl Into<String>, reason: impl Into<String>) -> Self {
        MadError::InvalidInput {
            what: what.into(),
            reason: reason.into(),
        }
    }

    /// A [`MadError::Mismatch`].
    pub fn mismatch(what: impl Into<String>, reason: impl Into<String>) -> Self {
        MadError::Mismatch {
            what: what.into(),
            reason: reason.into(),
        }
    }

    /// A [`MadError::BadFile`].
    pub fn bad_file(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        MadError::BadFile {
            path: path.into(),
            reason: reason.into(),
        }
    }

    /// An engine error about a setting nested under `prefix` (`optimizer`, `network`).
    pub fn from_nn(prefix: &str, e: mad_nn::NnError) -> Self {
        match e {
            mad_nn::NnError::InvalidSetting { setting, reason } => {
                MadError::setting(format!("{prefix}.{setting}"), reason)
            }
            other => MadError::setting(prefix, other.to_string()),
        }
    }
}

/// The words a [`MadError::Diverged`] of a finite value adds: the bound it passed.
fn exploded(bound: Option<f64>) -> String {
    match bound {
        Some(b) => format!(
            ", past {b:e} ({} times its first value or 1, whichever is larger)",
            crate::run::DIVERGENCE_FACTOR
        ),
        None => String::new(),
    }
}

/// Shorthand for library results.
pub type Result<T, E = MadError> = std::result::Result<T, E>;
