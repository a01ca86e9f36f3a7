//! Reading back the named tensors a checkpoint saved of a buffer.

use crate::error::{MadError, Result};
use mad_nn::tensor_file::Tensor;

/// How errors name a saved tensor.
pub(super) fn saved(name: &str) -> String {
    format!("checkpoint buffer `{name}`")
}

pub(super) fn wrong_dtype(name: &str, t: &Tensor, expected: &str) -> MadError {
    MadError::input(
        saved(name),
        format!("is {}, expected {expected}", t.dtype_name()),
    )
}

pub(super) fn expect_len<T>(name: &str, v: Vec<T>, len: usize) -> Result<Vec<T>> {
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

pub(super) fn f32s(name: &str, t: Tensor) -> Result<Vec<f32>> {
    match t {
        Tensor::F32(v) => Ok(v),
        other => Err(wrong_dtype(name, &other, "F32")),
    }
}

pub(super) fn f64s(name: &str, t: Tensor) -> Result<Vec<f64>> {
    match t {
        Tensor::F64(v) => Ok(v),
        other => Err(wrong_dtype(name, &other, "F64")),
    }
}

pub(super) fn i64s(name: &str, t: Tensor) -> Result<Vec<i64>> {
    match t {
        Tensor::I64(v) => Ok(v),
        other => Err(wrong_dtype(name, &other, "I64")),
    }
}

pub(super) fn u8s(name: &str, t: Tensor) -> Result<Vec<u8>> {
    match t {
        Tensor::U8(v) => Ok(v),
        other => Err(wrong_dtype(name, &other, "U8")),
    }
}

/// Check that every flag is 0 or 1.
pub(super) fn flags(name: &str, v: Vec<u8>) -> Result<Vec<u8>> {
    match v.iter().position(|&b| b > 1) {
        None => Ok(v),
        Some(i) => Err(MadError::input(
            saved(name),
            format!("element {i} is {}, a flag must be 0 or 1", v[i]),
        )),
    }
}
