//! Reading the PyTorch reference set (`conformance/nn` at the workspace root): where the
//! set is, its JSON tensors, the tolerances its README gives, and comparisons that name
//! the tensor and element that differ.

use mad_nn::{Matrix, Parameters, Scalar};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The reference set that ships with the repository.
pub fn default_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../conformance/nn")
}

/// The set: `MAD_NN_CONFORMANCE_DIR` if set, else the repository's.
pub fn dir() -> PathBuf {
    std::env::var_os("MAD_NN_CONFORMANCE_DIR").map_or_else(default_dir, PathBuf::from)
}

/// One file of the set, parsed.
pub fn load(name: &str) -> Value {
    let path = dir().join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{} is missing or unreadable ({e}); set MAD_NN_CONFORMANCE_DIR to another copy of the set",
            path.display()
        )
    });
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Tolerance: `|got - want| <= atol + rtol * |want|`, as `(atol, rtol)`.
#[derive(Debug, Clone, Copy)]
pub struct Tol(pub f64, pub f64);
/// f64 against PyTorch's f64.
pub const F64: Tol = Tol(1e-10, 1e-9);
/// f32 against PyTorch's f32.
pub const F32_VS_F32: Tol = Tol(1e-6, 1e-5);
/// f32 against PyTorch's f64.
pub const F32_VS_F64: Tol = Tol(1e-4, 1e-4);
/// f32 optimizer steps on prescribed gradients.
pub const OPT_F32: Tol = Tol(1e-6, 1e-6);
/// Parameters after several f32 training steps.
pub const E2E_PARAMS: Tol = Tol(1e-6, 1e-5);
/// Losses along several f32 training steps.
pub const E2E_LOSS: Tol = Tol(1e-4, 1e-4);

/// A tensor's values, flattened row-major, with its shape (the leaf count is checked).
pub fn tensor(v: &Value) -> (Vec<usize>, Vec<f64>) {
    if let Some(x) = v.as_f64() {
        return (vec![], vec![x]);
    }
    let shape: Vec<usize> = v["shape"]
        .as_array()
        .unwrap_or_else(|| panic!("not a tensor: {v}"))
        .iter()
        .map(|s| s.as_u64().unwrap() as usize)
        .collect();
    let mut out = Vec::new();
    fn flatten(v: &Value, out: &mut Vec<f64>) {
        match v {
            Value::Array(a) => a.iter().for_each(|x| flatten(x, out)),
            Value::Bool(b) => out.push(f64::from(u8::from(*b))),
            x => out.push(x.as_f64().unwrap()),
        }
    }
    flatten(&v["data"], &mut out);
    assert_eq!(
        out.len(),
        shape.iter().product::<usize>(),
        "tensor leaf count vs shape"
    );
    (shape, out)
}

/// A tensor's values, flattened.
pub fn values(v: &Value) -> Vec<f64> {
    tensor(v).1
}

/// A 1-D or 2-D tensor as a matrix (a vector becomes a column).
pub fn matrix<T: Scalar>(v: &Value) -> Matrix<T> {
    let (shape, data) = tensor(v);
    let (rows, cols) = match shape.as_slice() {
        [r, c] => (*r, *c),
        [n] => (*n, 1),
        s => panic!("expected a matrix, got shape {s:?}"),
    };
    Matrix::from_vec(rows, cols, data.into_iter().map(T::of).collect())
}

/// f64 values as the scalar type under test.
pub fn of<T: Scalar>(xs: &[f64]) -> Vec<T> {
    xs.iter().map(|&x| T::of(x)).collect()
}

/// A tensor of indices.
pub fn indices(v: &Value) -> Vec<usize> {
    values(v).into_iter().map(|x| x as usize).collect()
}

/// Assert `got` matches `want` within `tol`, naming the first element that does not.
#[track_caller]
pub fn close<T: Scalar>(what: &str, got: &[T], want: &[f64], tol: Tol) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let g = g.f64();
        assert!(
            (g - w).abs() <= tol.0 + tol.1 * w.abs(),
            "{what}[{i}]: got {g:e}, PyTorch {w:e} (|diff| {:e})",
            (g - w).abs()
        );
    }
}

/// Load `params` into `net`, checking that our tensor names come in `param_order`.
pub fn load_params<T: Scalar>(net: &mut impl Parameters<T>, block: &Value) {
    let order: Vec<&str> = block["param_order"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    let layouts = net.layouts();
    let ours: Vec<String> = layouts.iter().flatten().map(|l| l.name.clone()).collect();
    assert_eq!(
        ours, order,
        "parameter names and order differ from PyTorch's"
    );
    for (group, layouts) in net.groups_mut().into_iter().zip(layouts) {
        for l in layouts {
            let (shape, data) = tensor(&block["params"][&l.name]);
            assert_eq!(shape, l.shape, "{}: shape", l.name);
            group.params[l.offset..l.offset + l.numel()].copy_from_slice(&of::<T>(&data));
        }
    }
}

/// Compare every gradient of `net` with `grads` (a name → tensor map).
pub fn check_grads<T: Scalar>(what: &str, net: &mut impl Parameters<T>, grads: &Value, tol: Tol) {
    let layouts = net.layouts();
    for (group, layouts) in net.groups_mut().into_iter().zip(layouts) {
        for l in layouts {
            let want = values(&grads[&l.name]);
            close(
                &format!("{what} grad {}", l.name),
                &group.grads[l.offset..l.offset + l.numel()],
                &want,
                tol,
            );
        }
    }
}

/// Compare every parameter of `net` with `params` (a name → tensor map).
pub fn check_params<T: Scalar>(what: &str, net: &impl Parameters<T>, params: &Value, tol: Tol) {
    for (buffer, layouts) in net.param_buffers().into_iter().zip(net.layouts()) {
        for l in layouts {
            let want = values(&params[&l.name]);
            close(
                &format!("{what} param {}", l.name),
                &buffer[l.offset..l.offset + l.numel()],
                &want,
                tol,
            );
        }
    }
}
