//! The paper's training objective for φ (Steccanella & Jonsson 2022, Sec. "Learning a
//! State Embedding", eq. relaxed_pf), its parts, and the violation that prioritized replay
//! uses as a pair's priority.

use super::distance::Distance;
use mad_nn::{Matrix, Scalar};
use serde::{Deserialize, Serialize};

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
/// `L = Σ_i w_i (d̂_i − d_i)²/d_i² + c Σ_i max(0, d̂_i − d_i)²/d_i²`, `d̂_i = D(φ(s_i), φ(s′_i))`
/// with D the [`Distance`] head, measured from the earlier state to the later one.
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
    distance: Distance,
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
        let dh = distance.forward(a, s);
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
