//! Weights as safetensors with PyTorch's names and layout, so that
//! `model.load_state_dict(safetensors.torch.load_file(path))` works on the PyTorch side.

use super::param::Parameters;
use super::scalar::Scalar;
use crate::error::{MadError, Result};
use crate::io;
use safetensors::tensor::{SafeTensors, TensorView};
use std::collections::HashMap;
use std::path::Path;

/// Save every named tensor of `net` (atomically), with `metadata` in the header.
pub fn save_weights<T: Scalar>(
    path: &Path,
    net: &impl Parameters<T>,
    metadata: Option<HashMap<String, String>>,
) -> Result<()> {
    let buffers = net.param_buffers();
    let mut bytes = Vec::new();
    let mut entries = Vec::new();
    for (buffer, layouts) in buffers.iter().zip(net.layouts()) {
        for l in layouts {
            bytes.push((
                l.clone(),
                T::to_le_bytes(&buffer[l.offset..l.offset + l.numel()]),
            ));
        }
    }
    for (l, data) in &bytes {
        let view = TensorView::new(T::DTYPE, l.shape.clone(), data)
            .map_err(|e| MadError::InvalidConfig(format!("tensor {}: {e}", l.name)))?;
        entries.push((l.name.clone(), view));
    }
    let out = safetensors::tensor::serialize(entries, metadata)
        .map_err(|e| MadError::InvalidConfig(format!("serializing {}: {e}", path.display())))?;
    io::write_atomic(path, &out)
}

/// Load weights saved by [`save_weights`] (or by PyTorch with the same names) into `net`,
/// checking that every tensor is present with the right dtype and shape.
pub fn load_weights<T: Scalar>(path: &Path, net: &mut impl Parameters<T>) -> Result<()> {
    let bytes = io::read(path)?;
    let bad = |reason: String| MadError::BadFile {
        path: path.to_path_buf(),
        reason,
    };
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| bad(format!("not a safetensors file ({e})")))?;
    let layouts = net.layouts();
    let expected: usize = layouts.iter().map(Vec::len).sum();
    if st.len() != expected {
        return Err(bad(format!(
            "holds {} tensors but the network has {expected}; was it saved from another architecture?",
            st.len()
        )));
    }
    for (group, layouts) in net.groups_mut().into_iter().zip(layouts) {
        for l in layouts {
            let t = st
                .tensor(&l.name)
                .map_err(|_| bad(format!("tensor `{}` is missing", l.name)))?;
            if t.dtype() != T::DTYPE {
                return Err(bad(format!(
                    "tensor `{}` is {:?}, expected {:?}",
                    l.name,
                    t.dtype(),
                    T::DTYPE
                )));
            }
            if t.shape() != l.shape.as_slice() {
                return Err(bad(format!(
                    "tensor `{}` has shape {:?}, expected {:?}",
                    l.name,
                    t.shape(),
                    l.shape
                )));
            }
            let values = T::from_le_bytes(t.data());
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "tensor `{}` element {i} is not finite",
                    l.name
                )));
            }
            group.params[l.offset..l.offset + l.numel()].copy_from_slice(&values);
        }
    }
    Ok(())
}

/// Save flat f32/f64 buffers by name (optimizer moments, replay priorities), atomically.
pub fn save_buffers<T: Scalar>(
    path: &Path,
    buffers: &[(String, &[T])],
    metadata: HashMap<String, String>,
) -> Result<()> {
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = buffers
        .iter()
        .map(|(n, b)| (n.clone(), vec![b.len()], T::to_le_bytes(b)))
        .collect();
    let mut entries = Vec::new();
    for (name, shape, data) in &bytes {
        let view = TensorView::new(T::DTYPE, shape.clone(), data)
            .map_err(|e| MadError::InvalidConfig(format!("buffer {name}: {e}")))?;
        entries.push((name.clone(), view));
    }
    let out = safetensors::tensor::serialize(entries, Some(metadata))
        .map_err(|e| MadError::InvalidConfig(format!("serializing {}: {e}", path.display())))?;
    io::write_atomic(path, &out)
}

/// Buffers and header metadata read by [`load_buffers`].
#[derive(Debug, Clone, PartialEq)]
pub struct NamedBuffers<T> {
    /// The buffers by name.
    pub tensors: HashMap<String, Vec<T>>,
    /// The header's metadata.
    pub metadata: HashMap<String, String>,
}

/// Load buffers saved by [`save_buffers`], with the header's metadata.
pub fn load_buffers<T: Scalar>(path: &Path) -> Result<NamedBuffers<T>> {
    let bytes = io::read(path)?;
    let bad = |reason: String| MadError::BadFile {
        path: path.to_path_buf(),
        reason,
    };
    let (_, header) = SafeTensors::read_metadata(&bytes)
        .map_err(|e| bad(format!("not a safetensors file ({e})")))?;
    let metadata = header.metadata().clone().unwrap_or_default();
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| bad(format!("not a safetensors file ({e})")))?;
    let mut out = HashMap::new();
    for (name, t) in st.tensors() {
        if t.dtype() != T::DTYPE {
            return Err(bad(format!(
                "buffer `{name}` is {:?}, expected {:?}",
                t.dtype(),
                T::DTYPE
            )));
        }
        out.insert(name, T::from_le_bytes(t.data()));
    }
    Ok(NamedBuffers {
        tensors: out,
        metadata,
    })
}
