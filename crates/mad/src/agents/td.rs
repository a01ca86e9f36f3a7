//! Temporal-difference targets and losses for value-based agents: the Double-DQN target
//! (van Hasselt et al. 2016, eq. 4) and the regression losses a TD update uses. Both write
//! into buffers the caller keeps, so a training step allocates nothing.

use mad_nn::{Matrix, Scalar};
use serde::{Deserialize, Serialize};

/// The DDQN target `r + γ · bootstrap · Q_target(s′, argmax_a Q_online(s′, a))`, ties going
/// to the first index (as `torch.argmax`). `bootstrap[r]` is false where the transition
/// ended the episode inside the MDP (see [`super::EpisodeEnd`]); the argmax per row goes to
/// `argmax`.
///
/// # Panics
/// If the shapes or lengths differ.
pub fn ddqn_target<T: Scalar>(
    q_online_next: &Matrix<T>,
    q_target_next: &Matrix<T>,
    reward: &[T],
    bootstrap: &[bool],
    gamma: T,
    target: &mut [T],
    argmax: &mut [usize],
) {
    let b = q_online_next.rows();
    assert_eq!(
        (b, q_online_next.cols()),
        (q_target_next.rows(), q_target_next.cols()),
        "ddqn_target: shapes differ"
    );
    assert!(
        reward.len() == b && bootstrap.len() == b && target.len() == b && argmax.len() == b,
        "ddqn_target: one reward, flag, target and argmax per row"
    );
    for r in 0..b {
        let row = q_online_next.row(r);
        let a = (1..row.len()).fold(0, |best, j| if row[j] > row[best] { j } else { best });
        let cont = if bootstrap[r] { T::one() } else { T::zero() };
        target[r] = reward[r] + gamma * cont * q_target_next.row(r)[a];
        argmax[r] = a;
    }
}

/// Which regression loss a TD update uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TdLoss {
    /// Smooth L1 with β = 1 (Huber), the DQN default.
    SmoothL1,
    /// Squared error.
    Mse,
}

/// How a TD loss is reduced over the batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TdReduction {
    /// Mean over the batch (PyTorch's default).
    Mean,
    /// Sum over the batch: the authors' DDQN (`((q − y)²).sum()`), 100× the mean's gradient
    /// at batch 100.
    Sum,
}

/// TD loss of `Q(s, a)`, gathered from `q` by `action`, against the constant `target`,
/// each row weighted by `weights` (importance sampling; `None` is all 1). Writes
/// ∂loss/∂q into `grad` (zero for the actions not taken) and the TD errors
/// `Q(s, a) − target` into `td_error`; returns the loss.
///
/// # Panics
/// If the lengths differ from the batch's.
#[allow(clippy::too_many_arguments)]
pub fn td_loss<T: Scalar>(
    q: &Matrix<T>,
    action: &[usize],
    target: &[T],
    weights: Option<&[T]>,
    kind: TdLoss,
    reduction: TdReduction,
    grad: &mut Matrix<T>,
    td_error: &mut [T],
) -> T {
    let b = q.rows();
    assert!(
        action.len() == b && target.len() == b && td_error.len() == b,
        "td_loss: one action, target and TD error per row"
    );
    if let Some(w) = weights {
        assert_eq!(w.len(), b, "td_loss: one weight per row");
    }
    let scale = match reduction {
        TdReduction::Mean if b > 0 => T::one() / T::of(b as f64),
        _ => T::one(),
    };
    grad.reshape(b, q.cols());
    grad.as_mut_slice().fill(T::zero());
    let (half, two) = (T::of(0.5), T::of(2.0));
    let mut loss = T::zero();
    for r in 0..b {
        let delta = q.row(r)[action[r]] - target[r];
        td_error[r] = delta;
        let w = weights.map_or(T::one(), |w| w[r]) * scale;
        let (l, g) = match kind {
            TdLoss::Mse => (delta * delta, two * delta),
            TdLoss::SmoothL1 if delta.abs() < T::one() => (half * delta * delta, delta),
            TdLoss::SmoothL1 => (delta.abs() - half, delta.signum()),
        };
        loss = loss + w * l;
        grad.row_mut(r)[action[r]] = w * g;
    }
    loss
}
