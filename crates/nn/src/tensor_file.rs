//! Tensors as safetensors bytes, with PyTorch's names and layout, so that
//! `model.load_state_dict(safetensors.torch.load(data))` works on the PyTorch side.
//!
//! Only bytes cross this module's boundary: reading and writing files (atomically) is the
//! caller's job, at the edge of the program.

use super::error::NnError;
use super::param::Parameters;
use super::scalar::Scalar;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::HashMap;

/// A borrowed flat tensor of one of the dtypes checkpoints hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TensorRef<'a> {
    /// 32-bit floats (weights, moments, priorities, observations).
    F32(&'a [f32]),
    /// 64-bit floats (sum-tree totals, returns).
    F64(&'a [f64]),
    /// 64-bit integers (discrete actions).
    I64(&'a [i64]),
    /// Bytes (flags).
    U8(&'a [u8]),
}

/// An owned flat tensor read back by [`tensors_from_bytes`].
#[derive(Debug, Clone, PartialEq)]
pub enum Tensor {
    /// 32-bit floats.
    F32(Vec<f32>),
    /// 64-bit floats.
    F64(Vec<f64>),
    /// 64-bit integers.
    I64(Vec<i64>),
    /// Bytes.
    U8(Vec<u8>),
}

impl Tensor {
    /// The dtype's name as safetensors writes it.
    pub fn dtype_name(&self) -> &'static str {
        match self {
            Tensor::F32(_) => "F32",
            Tensor::F64(_) => "F64",
            Tensor::I64(_) => "I64",
            Tensor::U8(_) => "U8",
        }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            Tensor::F32(v) => v.len(),
            Tensor::F64(v) => v.len(),
            Tensor::I64(v) => v.len(),
            Tensor::U8(v) => v.len(),
        }
    }

    /// Whether it has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl TensorRef<'_> {
    fn len(self) -> usize {
        match self {
            TensorRef::F32(x) => x.len(),
            TensorRef::F64(x) => x.len(),
            TensorRef::I64(x) => x.len(),
            TensorRef::U8(x) => x.len(),
        }
    }

    fn dtype_and_bytes(self) -> (Dtype, Vec<u8>) {
        fn le<const N: usize, T: Copy>(xs: &[T], f: impl Fn(T) -> [u8; N]) -> Vec<u8> {
            xs.iter().flat_map(|&x| f(x)).collect()
        }
        match self {
            TensorRef::F32(x) => (Dtype::F32, le(x, f32::to_le_bytes)),
            TensorRef::F64(x) => (Dtype::F64, le(x, f64::to_le_bytes)),
            TensorRef::I64(x) => (Dtype::I64, le(x, i64::to_le_bytes)),
            TensorRef::U8(x) => (Dtype::U8, x.to_vec()),
        }
    }
}

fn serialize(
    entries: Vec<(String, Dtype, Vec<usize>, Vec<u8>)>,
    metadata: Option<HashMap<String, String>>,
) -> Result<Vec<u8>, NnError> {
    let mut views = Vec::with_capacity(entries.len());
    for (name, dtype, shape, data) in &entries {
        let view = TensorView::new(*dtype, shape.clone(), data)
            .map_err(|e| NnError::tensors(format!("tensor `{name}`: {e}")))?;
        views.push((name.clone(), view));
    }
    safetensors::tensor::serialize(views, metadata)
        .map_err(|e| NnError::tensors(format!("cannot serialize tensors: {e}")))
}

/// Every named tensor of `net` as safetensors bytes, with `metadata` in the header.
pub fn weights_to_bytes<T: Scalar>(
    net: &(impl Parameters<T> + ?Sized),
    metadata: Option<HashMap<String, String>>,
) -> Result<Vec<u8>, NnError> {
    let mut entries = Vec::new();
    for (buffer, layouts) in net.param_buffers().iter().zip(net.layouts()) {
        for l in layouts {
            let data = T::to_le_bytes(&buffer[l.offset..l.offset + l.numel()]);
            entries.push((l.name.clone(), T::DTYPE, l.shape.clone(), data));
        }
    }
    serialize(entries, metadata)
}

/// Check that the safetensors `bytes` hold exactly the `expected` tensors (names and
/// shapes, as [`crate::MlpConfig::tensor_shapes`] gives them) of `T`'s dtype, reading only
/// the header: a loader calls it before it builds the network a spec describes, so a spec
/// that lists an enormous layer is an error rather than an allocation.
pub fn check_header<T: Scalar>(
    bytes: &[u8],
    expected: &[(String, Vec<usize>)],
) -> Result<(), NnError> {
    let st = SafeTensors::deserialize(bytes)
        .map_err(|e| NnError::tensors(format!("not a safetensors file ({e})")))?;
    if st.len() != expected.len() {
        return Err(NnError::tensors(format!(
            "holds {} tensors but the spec's network has {}; was it saved from another architecture?",
            st.len(),
            expected.len()
        )));
    }
    for (name, shape) in expected {
        let t = st
            .tensor(name)
            .map_err(|_| NnError::tensors(format!("tensor `{name}` (the spec's) is missing")))?;
        if t.dtype() != T::DTYPE {
            return Err(NnError::tensors(format!(
                "tensor `{name}` is {:?}, expected {:?}",
                t.dtype(),
                T::DTYPE
            )));
        }
        if t.shape() != shape.as_slice() {
            return Err(NnError::tensors(format!(
                "tensor `{name}` has shape {:?} but the spec's network needs {shape:?}",
                t.shape()
            )));
        }
    }
    Ok(())
}

/// Load weights written by [`weights_to_bytes`] (or by PyTorch with the same names) into
/// `net`, checking that every tensor is present, with the right dtype and shape, and finite.
/// On an error `net` may be partly overwritten.
pub fn load_weights_from_bytes<T: Scalar>(
    bytes: &[u8],
    net: &mut impl Parameters<T>,
) -> Result<(), NnError> {
    let st = SafeTensors::deserialize(bytes)
        .map_err(|e| NnError::tensors(format!("not a safetensors file ({e})")))?;
    let layouts = net.layouts();
    let expected: usize = layouts.iter().map(Vec::len).sum();
    if st.len() != expected {
        return Err(NnError::tensors(format!(
            "holds {} tensors but the network has {expected}; was it saved from another architecture?",
            st.len()
        )));
    }
    for (group, layouts) in net.groups_mut().into_iter().zip(layouts) {
        for l in layouts {
            let t = st
                .tensor(&l.name)
                .map_err(|_| NnError::tensors(format!("tensor `{}` is missing", l.name)))?;
            if t.dtype() != T::DTYPE {
                return Err(NnError::tensors(format!(
                    "tensor `{}` is {:?}, expected {:?}",
                    l.name,
                    t.dtype(),
                    T::DTYPE
                )));
            }
            if t.shape() != l.shape.as_slice() {
                return Err(NnError::tensors(format!(
                    "tensor `{}` has shape {:?}, expected {:?}",
                    l.name,
                    t.shape(),
                    l.shape
                )));
            }
            let values = T::from_le_bytes(t.data());
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(NnError::tensors(format!(
                    "tensor `{}` element {i} is not finite",
                    l.name
                )));
            }
            group.params[l.offset..l.offset + l.numel()].copy_from_slice(&values);
        }
    }
    Ok(())
}

/// Flat named tensors of mixed dtypes (optimizer moments, replay buffers, RNG-free loop
/// state) as safetensors bytes.
pub fn tensors_to_bytes(
    tensors: &[(String, TensorRef<'_>)],
    metadata: HashMap<String, String>,
) -> Result<Vec<u8>, NnError> {
    let entries = tensors
        .iter()
        .map(|(name, t)| {
            let (dtype, data) = t.dtype_and_bytes();
            (name.clone(), dtype, vec![t.len()], data)
        })
        .collect();
    // safetensors 0.8 writes an unreadable header for no tensors with an empty metadata
    // map (`{},"__metadata__":{}}`), so an empty map is written as none.
    serialize(entries, (!metadata.is_empty()).then_some(metadata))
}

/// Tensors and header metadata read by [`tensors_from_bytes`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NamedTensors {
    /// The tensors by name, flattened.
    pub tensors: HashMap<String, Tensor>,
    /// The header's metadata.
    pub metadata: HashMap<String, String>,
}

/// Read tensors written by [`tensors_to_bytes`] (any of the [`Tensor`] dtypes).
pub fn tensors_from_bytes(bytes: &[u8]) -> Result<NamedTensors, NnError> {
    let bad =
        |e: safetensors::SafeTensorError| NnError::tensors(format!("not a safetensors file ({e})"));
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(bad)?;
    let metadata = header.metadata().clone().unwrap_or_default();
    let st = SafeTensors::deserialize(bytes).map_err(bad)?;
    let mut tensors = HashMap::new();
    for (name, t) in st.tensors() {
        let data = t.data();
        fn from<const N: usize, T>(data: &[u8], f: impl Fn([u8; N]) -> T) -> Vec<T> {
            data.chunks_exact(N)
                .map(|c| f(c.try_into().expect("chunks of N bytes")))
                .collect()
        }
        let tensor = match t.dtype() {
            Dtype::F32 => Tensor::F32(from(data, f32::from_le_bytes)),
            Dtype::F64 => Tensor::F64(from(data, f64::from_le_bytes)),
            Dtype::I64 => Tensor::I64(from(data, i64::from_le_bytes)),
            Dtype::U8 => Tensor::U8(data.to_vec()),
            other => {
                return Err(NnError::tensors(format!(
                    "tensor `{name}` has dtype {other:?}; expected F32, F64, I64 or U8"
                )))
            }
        };
        tensors.insert(name, tensor);
    }
    Ok(NamedTensors { tensors, metadata })
}
