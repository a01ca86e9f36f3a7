//! Library errors as Python exceptions of a fitting type, with the library's message.

use mad::envs::EnvError;
use mad::MadError;
use pyo3::exceptions::{
    PyFileExistsError, PyFileNotFoundError, PyFloatingPointError, PyKeyboardInterrupt, PyOSError,
    PyRuntimeError, PyValueError,
};
use pyo3::PyErr;
use std::io::ErrorKind;

/// The exception a [`MadError`] becomes:
///
/// | error | exception |
/// | --- | --- |
/// | a missing file or model directory | `FileNotFoundError` |
/// | an output directory that holds a run, or that another run holds now | `FileExistsError` |
/// | another IO failure | `OSError` |
/// | a bad file, setting, shape, value or pairing | `ValueError` |
/// | a run stopped by Ctrl-C | `KeyboardInterrupt` |
/// | a run whose loss stopped being finite | `FloatingPointError` |
pub fn to_py(e: MadError) -> PyErr {
    let message = e.to_string();
    match &e {
        MadError::Io { source, .. } if source.kind() == ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(message)
        }
        MadError::Io { .. } => PyOSError::new_err(message),
        MadError::NoModel { .. } | MadError::NoCheckpoint { .. } => {
            PyFileNotFoundError::new_err(message)
        }
        MadError::OutputExists { .. } | MadError::RunLocked { .. } => {
            PyFileExistsError::new_err(message)
        }
        MadError::Interrupted { .. } | MadError::StoppedOverwrite { .. } => {
            PyKeyboardInterrupt::new_err(message)
        }
        MadError::Diverged { .. } => PyFloatingPointError::new_err(message),
        MadError::Env(env) => env_to_py(env, message),
        _ => PyValueError::new_err(message),
    }
}

fn env_to_py(e: &EnvError, message: String) -> PyErr {
    match e {
        EnvError::MapUnreadable { source, .. } if source.kind() == ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(message)
        }
        _ => PyValueError::new_err(message),
    }
}

/// An [`EnvError`] as an exception.
pub fn env_err(e: EnvError) -> PyErr {
    let message = e.to_string();
    env_to_py(&e, message)
}

/// `ValueError(message)`.
pub fn value_err(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// `RuntimeError(message)`, for calls in the wrong order (step before reset).
pub fn state_err(message: impl Into<String>) -> PyErr {
    PyRuntimeError::new_err(message.into())
}

/// `Result<T, MadError>` → `PyResult<T>`.
pub trait IntoPy<T> {
    /// Convert the error.
    fn py(self) -> pyo3::PyResult<T>;
}

impl<T> IntoPy<T> for Result<T, MadError> {
    fn py(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}

impl<T> IntoPy<T> for Result<T, EnvError> {
    fn py(self) -> pyo3::PyResult<T> {
        self.map_err(env_err)
    }
}

/// Run a binding's body, turning a panic that slips through into `RuntimeError` with its
/// message: the last line of defence (pyo3 would raise `PanicException`, a
/// `BaseException` that `except Exception` does not catch). Bad input is checked before it
/// reaches the library, so a panic here is a bug to fix where it happens.
pub fn guard<T>(body: impl FnOnce() -> pyo3::PyResult<T>) -> pyo3::PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(body)) {
        Ok(result) => result,
        Err(payload) => {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic without a message".to_string());
            Err(PyRuntimeError::new_err(format!(
                "internal error in mad (please report it): {message}"
            )))
        }
    }
}
