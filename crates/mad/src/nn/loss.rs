//! Losses with their gradients, each reduced by a mean as PyTorch's defaults do.
//!
//! Every function writes ∂loss/∂input into a caller-owned buffer, so a training step
//! allocates nothing.

use super::matrix::Matrix;
use super::scalar::Scalar;
use serde::{Deserialize, Serialize};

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
fn sign<T: Scalar>(x: T) -> T {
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

/// The norm of φ(s) − φ(s′) that approximates the MAD.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PairDistance {
    /// ‖·‖₁, the paper's choice.
    L1,
    /// ‖·‖₂.
    L2,
    /// ‖·‖_p for p ≥ 1.
    Lp {
        /// The exponent.
        p: f64,
    },
}

impl PairDistance {
    /// ‖a − b‖.
    pub fn distance<T: Scalar>(self, a: &[T], b: &[T]) -> T {
        let diffs = a.iter().zip(b).map(|(&x, &y)| (x - y).abs());
        match self {
            PairDistance::L1 => lane_sum(a, b, |d| d),
            PairDistance::L2 => lane_sum(a, b, |d| d * d).sqrt(),
            PairDistance::Lp { p } => diffs
                .map(|d| d.powf(T::of(p)))
                .sum::<T>()
                .powf(T::of(1.0 / p)),
        }
    }

    /// Add `scale · ∂‖a − b‖/∂a` to `ga` and its negative to `gb` (`dist` = ‖a − b‖).
    /// The derivative of |x| at 0 is 0 (`torch.sign`), and of the L2/Lp norm at 0 is 0.
    pub fn backward<T: Scalar>(
        self,
        a: &[T],
        b: &[T],
        dist: T,
        scale: T,
        ga: &mut [T],
        gb: &mut [T],
    ) {
        for (((&x, &y), ga), gb) in a.iter().zip(b).zip(ga.iter_mut()).zip(gb.iter_mut()) {
            let diff = x - y;
            let g = match self {
                PairDistance::L1 => sign(diff),
                PairDistance::L2 => {
                    if dist > T::zero() {
                        diff / dist
                    } else {
                        T::zero()
                    }
                }
                PairDistance::Lp { p } => {
                    if dist > T::zero() {
                        sign(diff) * (diff.abs() / dist).powf(T::of(p - 1.0))
                    } else {
                        T::zero()
                    }
                }
            };
            *ga = *ga + scale * g;
            *gb = *gb - scale * g;
        }
    }
}

/// `Σ f(|a_i − b_i|)` accumulated in 8 independent lanes, which the compiler can keep in
/// one vector register (a single running sum cannot be vectorized without reordering).
fn lane_sum<T: Scalar>(a: &[T], b: &[T], f: impl Fn(T) -> T) -> T {
    assert_eq!(a.len(), b.len(), "distance: vectors differ in length");
    let mut acc = [T::zero(); 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] = acc[l] + f((x[l] - y[l]).abs());
        }
    }
    let mut total =
        ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
    for (&x, &y) in ra.iter().zip(rb) {
        total = total + f((x - y).abs());
    }
    total
}

/// How per-pair losses are combined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reduction {
    /// Mean over the batch (our default, PyTorch's convention).
    Mean,
    /// Sum over the batch (the authors' code); gradients scale with the batch size.
    Sum,
}

/// The parts of the MAD loss of one batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MadLossValue<T> {
    /// objective + penalty.
    pub loss: T,
    /// Σ w (d̂ − d)²/d², reduced.
    pub objective: T,
    /// c Σ max(0, d̂ − d)²/d², reduced.
    pub penalty: T,
    /// Fraction of pairs with d̂ > d (the upper bound violated).
    pub violation_rate: f64,
}

/// The paper's relaxed MAD loss (Steccanella & Jonsson 2022, Sec. "Learning a State
/// Embedding", eq. relaxed_pf) on a pair batch:
///
/// `L = Σ_i w_i (d̂_i − d_i)²/d_i² + c Σ_i max(0, d̂_i − d_i)²/d_i²`, `d̂_i = ‖φ(s_i) − φ(s′_i)‖`.
///
/// `phi` holds φ(s) in rows `0..B` and φ(s′) in rows `B..2B` (the two halves of a pair batch
/// go through the network in one pass). The importance weights `w` (prioritized replay)
/// multiply the first term only. `dist` receives d̂; `grad` receives ∂L/∂phi.
///
/// # Panics
/// On inconsistent shapes, or a `d ≤ 0` (pairs with d = 0 are excluded upstream).
#[allow(clippy::too_many_arguments)]
pub fn mad_loss<T: Scalar>(
    phi: &Matrix<T>,
    d: &[T],
    w: Option<&[T]>,
    c: T,
    distance: PairDistance,
    reduction: Reduction,
    dist: &mut [T],
    grad: &mut Matrix<T>,
) -> MadLossValue<T> {
    let b = d.len();
    assert_eq!(phi.rows(), 2 * b, "mad_loss: phi must hold 2·B rows");
    assert_eq!(dist.len(), b, "mad_loss: dist buffer length");
    if let Some(w) = w {
        assert_eq!(w.len(), b, "mad_loss: one weight per pair");
    }
    grad.reshape(phi.rows(), phi.cols());
    grad.as_mut_slice().fill(T::zero());
    let norm = match reduction {
        Reduction::Mean => T::one() / T::of(b as f64),
        Reduction::Sum => T::one(),
    };
    let two = T::of(2.0);
    let (mut objective, mut penalty, mut violations) = (T::zero(), T::zero(), 0usize);
    let k = phi.cols();
    let (top, bottom) = grad.as_mut_slice().split_at_mut(b * k);
    for i in 0..b {
        let (a, s) = (phi.row(i), phi.row(b + i));
        let di = d[i];
        assert!(
            di > T::zero(),
            "mad_loss: trajectory distance must be positive"
        );
        let wi = w.map_or(T::one(), |w| w[i]);
        let dh = distance.distance(a, s);
        dist[i] = dh;
        let e = dh - di;
        let inv_d2 = T::one() / (di * di);
        let over = e.max(T::zero());
        objective = objective + wi * e * e * inv_d2;
        penalty = penalty + c * over * over * inv_d2;
        if e > T::zero() {
            violations += 1;
        }
        let dl_ddist = norm * (two * wi * e + two * c * over) * inv_d2;
        distance.backward(
            a,
            s,
            dh,
            dl_ddist,
            &mut top[i * k..(i + 1) * k],
            &mut bottom[i * k..(i + 1) * k],
        );
    }
    MadLossValue {
        loss: (objective + penalty) * norm,
        objective: objective * norm,
        penalty: penalty * norm,
        violation_rate: violations as f64 / b as f64,
    }
}

/// The authors' priority of a pair: how much it violates the upper bound,
/// `min(max(0, d̂ − d)/d, 1)`.
pub fn upper_bound_violation<T: Scalar>(dist: T, d: T) -> T {
    ((dist - d).max(T::zero()) / d).min(T::one())
}

/// The DDQN target `r + γ (1 − terminated) Q_target(s′, argmax_a Q_online(s′, a))`, ties
/// going to the first index (as `torch.argmax`). Returns the argmax per row.
pub fn ddqn_target<T: Scalar>(
    q_online_next: &Matrix<T>,
    q_target_next: &Matrix<T>,
    reward: &[T],
    terminated: &[bool],
    gamma: T,
    target: &mut [T],
) -> Vec<usize> {
    check_same_shape(q_online_next, q_target_next, "ddqn_target");
    (0..q_online_next.rows())
        .map(|r| {
            let row = q_online_next.row(r);
            let a = (1..row.len()).fold(0, |best, j| if row[j] > row[best] { j } else { best });
            let cont = if terminated[r] { T::zero() } else { T::one() };
            target[r] = reward[r] + gamma * cont * q_target_next.row(r)[a];
            a
        })
        .collect()
}

/// Which regression loss a TD update uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TdLoss {
    /// Smooth L1 with β = 1 (Huber), the DQN default.
    SmoothL1,
    /// Mean squared error.
    Mse,
}

/// TD loss on Q(s, a) gathered from `q` by `action`, against a constant `target`;
/// `grad` is ∂loss/∂q (zero for the actions not taken).
pub fn td_loss<T: Scalar>(
    q: &Matrix<T>,
    action: &[usize],
    target: &[T],
    kind: TdLoss,
    grad: &mut Matrix<T>,
) -> T {
    let b = q.rows();
    let q_sa = Matrix::from_vec(b, 1, (0..b).map(|r| q.row(r)[action[r]]).collect());
    let tgt = Matrix::from_vec(b, 1, target.to_vec());
    let mut g = Matrix::zeros(b, 1);
    let loss = match kind {
        TdLoss::SmoothL1 => smooth_l1(&q_sa, &tgt, T::one(), &mut g),
        TdLoss::Mse => mse(&q_sa, &tgt, &mut g),
    };
    grad.reshape(b, q.cols());
    grad.as_mut_slice().fill(T::zero());
    for (r, (&a, &g)) in action.iter().zip(g.as_slice()).enumerate() {
        grad.row_mut(r)[a] = g;
    }
    loss
}
