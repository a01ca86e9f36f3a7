//! Temporal-difference targets and losses for value-based agents: the Double-DQN target
//! (van Hasselt et al. 2016) and the regression losses a TD update uses.

use mad_nn::loss::{mse, smooth_l1};
use mad_nn::{Matrix, Scalar};
use serde::{Deserialize, Serialize};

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
    assert_eq!(
        (q_online_next.rows(), q_online_next.cols()),
        (q_target_next.rows(), q_target_next.cols()),
        "ddqn_target: shapes differ"
    );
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
