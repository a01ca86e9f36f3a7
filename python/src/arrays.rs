//! numpy arrays in and out, with the shape checks that keep the library's assertions
//! from ever firing on a caller's input.
//!
//! Inputs arrive as C-contiguous `float32` (the Python half converts with
//! `numpy.ascontiguousarray` after checking the dtype); outputs move a Rust `Vec` into
//! numpy without copying it.

use crate::errors::value_err;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// A batch of rows of one width, borrowed from a numpy array of shape `[n, width]` (or
/// `[width]`, read as one row).
pub struct Rows<'a> {
    /// `n × width` values, row-major.
    pub values: &'a [f32],
    /// Number of rows.
    pub n: usize,
}

/// Borrow `array` as rows of `width` finite values; `what` names it in errors.
pub fn rows<'a>(
    array: &'a PyReadonlyArrayDyn<'_, f32>,
    width: usize,
    what: &str,
) -> PyResult<Rows<'a>> {
    let shape = array.shape();
    let n = match shape {
        [w] if *w == width => 1,
        [n, w] if *w == width => *n,
        _ => {
            return Err(value_err(format!(
                "{what}: expected shape [n, {width}] or [{width}], got {shape:?}"
            )))
        }
    };
    let values = array
        .as_slice()
        .map_err(|_| value_err(format!("{what}: the array must be C-contiguous")))?;
    finite(values, width, what)?;
    Ok(Rows { values, n })
}

/// Fail on the first NaN or infinity, naming its row and column.
pub fn finite(values: &[f32], width: usize, what: &str) -> PyResult<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(value_err(format!(
            "{what}: row {}, column {} is {} (values must be finite)",
            i / width.max(1),
            i % width.max(1),
            values[i]
        ))),
        None => Ok(()),
    }
}

/// A `[n, width]` array that takes ownership of `values`.
pub fn matrix<'py, T: numpy::Element>(
    py: Python<'py>,
    values: Vec<T>,
    n: usize,
    width: usize,
) -> PyResult<Bound<'py, PyArray2<T>>> {
    debug_assert_eq!(values.len(), n * width);
    PyArray1::from_vec(py, values).reshape([n, width])
}

/// A `[n]` array that takes ownership of `values`.
pub fn vector<T: numpy::Element>(py: Python<'_>, values: Vec<T>) -> Bound<'_, PyArray1<T>> {
    PyArray1::from_vec(py, values)
}
