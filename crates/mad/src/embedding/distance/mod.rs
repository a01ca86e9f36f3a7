//! The distance head: how the embedding turns two codes into d̂(s, g) = D(φ(s), φ(g)).
//!
//! The paper measures the MAD by the L1 norm of the difference of embeddings (Sec.
//! "Learning a State Embedding": ‖φ(s) − φ(s′)‖₁); L2 and other p-norms are options
//! ([`norm`]). Every head is read as a distance *from* its first argument *to* its
//! second, so a quasimetric head (d(s, g) ≠ d(g, s)) fits the same interface: training,
//! planning and evaluation all pass `(from, to)` in the order of travel.
//!
//! A new head is one file in this module and one variant of [`Distance`].

pub mod norm;

use crate::error::{MadError, Result};
use mad_nn::Scalar;
use serde::{Deserialize, Serialize};

/// Which distance head d̂ uses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Distance {
    /// ‖φ(s) − φ(g)‖₁, the paper's choice.
    L1,
    /// ‖φ(s) − φ(g)‖₂.
    L2,
    /// ‖φ(s) − φ(g)‖_p for p ≥ 1.
    Lp {
        /// The exponent.
        p: f64,
    },
}

impl Distance {
    /// d̂ from the code `from` to the code `to`.
    pub fn forward<T: Scalar>(self, from: &[T], to: &[T]) -> T {
        match self {
            Distance::L1 => norm::l1(from, to),
            Distance::L2 => norm::l2(from, to),
            Distance::Lp { p } => norm::lp(from, to, p),
        }
    }

    /// Add `scale · ∂d̂/∂from` to `g_from` and `scale · ∂d̂/∂to` to `g_to`, where `value`
    /// is [`Distance::forward`] of the same codes.
    pub fn backward<T: Scalar>(
        self,
        from: &[T],
        to: &[T],
        value: T,
        scale: T,
        g_from: &mut [T],
        g_to: &mut [T],
    ) {
        match self {
            Distance::L1 => norm::l1_backward(from, to, scale, g_from, g_to),
            Distance::L2 => norm::l2_backward(from, to, value, scale, g_from, g_to),
            Distance::Lp { p } => norm::lp_backward(from, to, value, p, scale, g_from, g_to),
        }
    }

    /// Whether d̂(s, g) = d̂(g, s) for every pair of codes.
    pub fn is_symmetric(self) -> bool {
        match self {
            Distance::L1 | Distance::L2 | Distance::Lp { .. } => true,
        }
    }

    /// Check the head's settings for codes of width `embedding_dim`.
    pub fn validate(&self, _embedding_dim: usize) -> Result<()> {
        if let Distance::Lp { p } = *self {
            if !(p.is_finite() && p >= 1.0) {
                return Err(MadError::setting(
                    "distance.p",
                    format!("must be ≥ 1 (a norm), got {p}"),
                ));
            }
        }
        Ok(())
    }
}
