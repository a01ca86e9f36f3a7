//! Losses with their gradients, each reduced by a mean as PyTorch's defaults do.
//!
//! Every function writes ∂loss/∂input into a caller-owned buffer, so a training step
//! allocates nothing.

use super::matrix::Matrix;
use super::scalar::Scalar;

fn check_same_shape<T: Scalar>(a: &Matrix<T>, b: &Matrix<T>, what: &str) {
    assert_eq!(
        (a.rows(), a.cols()),
        (b.rows(), b.cols()),
        "{what}: shapes differ"
    );
}

/// Mean squared error over all elements; `grad = 2 (pred − target) / n`.
pub fn mse<T: Scalar>(pred: &Matrix<T>, target: &Matrix<T>, grad: &mut Matrix<T>) -> T {
    check_same_shape(pred, target, "mse");
    grad.reshape(pred.rows(), pred.cols());
    let n = T::of(pred.as_slice().len() as f64);
    let two = T::of(2.0);
    let mut sum = T::zero();
    for ((g, &p), &t) in grad
        .as_mut_slice()
        .iter_mut()
        .zip(pred.as_slice())
        .zip(target.as_slice())
    {
        let e = p - t;
        sum = sum + e * e;
        *g = two * e / n;
    }
    sum / n
}

/// Smooth L1 (Huber with δ = β, PyTorch's `SmoothL1Loss`): `0.5 z²/β` for |z| < β, else `|z| − 0.5β`.
pub fn smooth_l1<T: Scalar>(
    pred: &Matrix<T>,
    target: &Matrix<T>,
    beta: T,
    grad: &mut Matrix<T>,
) -> T {
    check_same_shape(pred, target, "smooth_l1");
    grad.reshape(pred.rows(), pred.cols());
    let n = T::of(pred.as_slice().len() as f64);
    let half = T::of(0.5);
    let mut sum = T::zero();
    for ((g, &p), &t) in grad
        .as_mut_slice()
        .iter_mut()
        .zip(pred.as_slice())
        .zip(target.as_slice())
    {
        let e = p - t;
        let z = e.abs();
        if z < beta {
            sum = sum + half * z * z / beta;
            *g = e / beta / n;
        } else {
            sum = sum + z - half * beta;
            *g = sign(e) / n;
        }
    }
    sum / n
}

/// sign with sign(0) = 0, as `torch.sign`.
pub fn sign<T: Scalar>(x: T) -> T {
    if x > T::zero() {
        T::one()
    } else if x < T::zero() {
        -T::one()
    } else {
        T::zero()
    }
}

/// Row-wise `log_softmax`, computed as `(x − max) − log Σ exp(x − max)`.
pub fn log_softmax<T: Scalar>(x: &Matrix<T>, out: &mut Matrix<T>) {
    out.reshape(x.rows(), x.cols());
    for r in 0..x.rows() {
        let row = x.row(r);
        let max = row.iter().copied().fold(T::neg_infinity(), T::max);
        let lse = row.iter().map(|&v| (v - max).exp()).sum::<T>().ln();
        for (o, &v) in out.row_mut(r).iter_mut().zip(row) {
            *o = (v - max) - lse;
        }
    }
}

/// Row-wise `softmax`.
pub fn softmax<T: Scalar>(x: &Matrix<T>, out: &mut Matrix<T>) {
    log_softmax(x, out);
    out.as_mut_slice().iter_mut().for_each(|v| *v = v.exp());
}

/// Vector–Jacobian product of `log_softmax`: given its output `y` and ∂L/∂y, ∂L/∂x = g − softmax·Σg.
pub fn log_softmax_backward<T: Scalar>(
    y: &Matrix<T>,
    grad_out: &Matrix<T>,
    grad_in: &mut Matrix<T>,
) {
    check_same_shape(y, grad_out, "log_softmax_backward");
    grad_in.reshape(y.rows(), y.cols());
    for r in 0..y.rows() {
        let sum: T = grad_out.row(r).iter().copied().sum();
        for ((gi, &g), &v) in grad_in
            .row_mut(r)
            .iter_mut()
            .zip(grad_out.row(r))
            .zip(y.row(r))
        {
            *gi = g - v.exp() * sum;
        }
    }
}

/// Vector–Jacobian product of `softmax`: ∂L/∂x = y ⊙ (g − Σ g⊙y).
pub fn softmax_backward<T: Scalar>(y: &Matrix<T>, grad_out: &Matrix<T>, grad_in: &mut Matrix<T>) {
    check_same_shape(y, grad_out, "softmax_backward");
    grad_in.reshape(y.rows(), y.cols());
    for r in 0..y.rows() {
        let dot: T = grad_out
            .row(r)
            .iter()
            .zip(y.row(r))
            .map(|(&g, &v)| g * v)
            .sum();
        for ((gi, &g), &v) in grad_in
            .row_mut(r)
            .iter_mut()
            .zip(grad_out.row(r))
            .zip(y.row(r))
        {
            *gi = v * (g - dot);
        }
    }
}

/// Cross-entropy over logits with integer targets, mean over the batch.
/// `grad = (softmax(logits) − onehot(target)) / batch`.
pub fn cross_entropy<T: Scalar>(logits: &Matrix<T>, targets: &[usize], grad: &mut Matrix<T>) -> T {
    assert_eq!(
        logits.rows(),
        targets.len(),
        "cross_entropy: one target per row"
    );
    log_softmax(logits, grad);
    let b = T::of(logits.rows() as f64);
    let mut loss = T::zero();
    for (r, &t) in targets.iter().enumerate() {
        assert!(t < logits.cols(), "cross_entropy: target {t} out of range");
        let row = grad.row_mut(r);
        loss = loss - row[t];
        for (c, v) in row.iter_mut().enumerate() {
            let p = v.exp();
            *v = (if c == t { p - T::one() } else { p }) / b;
        }
    }
    loss / b
}
