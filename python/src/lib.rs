//! `mad._mad`: the Rust half of the `mad` Python package.
//!
//! This crate only translates: numpy arrays in and out, library errors into Python
//! exceptions, long calls run with the GIL released and stoppable by Ctrl-C. Every
//! algorithm lives in the `mad` crate; the Python half (`python/mad/`) builds the
//! Gymnasium-facing classes on top of these.
//!
//! * [`envs`]: one env and a vector of envs, stepped in Rust;
//! * [`data`]: datasets as numpy arrays, collection, statistics;
//! * [`models`]: φ, ρ, Plan-Dist, training and evaluation;
//! * [`gcsl`]: the GCSL baselines (and GCBC), training and acting;
//! * [`settings`]: the library's named settings and its one precedence of preset and overrides.
//!
//! Nothing here may panic on bad input: every check that the library would make with an
//! assertion is made first and raised as an exception. pyo3 turns any panic that slips
//! through into a `PanicException` instead of aborting the interpreter.

mod arrays;
mod data;
mod envs;
mod errors;
mod gcsl;
mod interrupt;
mod models;
mod progress;
mod settings;

use pyo3::prelude::*;

/// The extension module. Its contents are re-exported, with Gymnasium classes on top, by
/// the pure-Python package `mad`.
#[pymodule]
fn _mad(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    envs::register(m)?;
    data::register(m)?;
    models::register(m)?;
    gcsl::register(m)?;
    settings::register(m)?;
    Ok(())
}
