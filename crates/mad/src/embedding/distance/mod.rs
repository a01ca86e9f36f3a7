//! The distance head: how the embedding turns two codes into d̂(s, g) = D(φ(s), φ(g)).
//!
//! The paper measures the MAD by the L1 norm of the difference of embeddings (Sec.
//! "Learning a State Embedding": ‖φ(s) − φ(s′)‖₁); L2 and other p-norms are options
//! ([`norm`]). Three quasimetric heads allow d̂(s, g) ≠ d̂(g, s): IQE ([`iqe`], Wang &
//! Isola 2022), MRN ([`mrn`], Liu et al. 2022) and the MAD authors' own d_simple
//! ([`simple`], Steccanella et al. 2025). Every head is read as a distance *from* its first argument *to* its
//! second, so a quasimetric head (d(s, g) ≠ d(g, s)) fits the same interface: training,
//! planning and evaluation all pass `(from, to)` in the order of travel.
//!
//! A new head is one file in this module and one variant of [`Distance`].

pub mod iqe;
pub mod mrn;
pub mod norm;
pub mod simple;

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
    /// The Interval Quasimetric Embedding (Wang & Isola 2022): components of
    /// `component` coordinates, max-mean reduced.
    Iqe {
        /// Coordinates per component (torchqmet's default: 16); divides the code width.
        #[serde(default = "iqe_component")]
        component: usize,
        /// Weight of the max in the max-mean reduction, fixed (ours: 0.5; `torchqmet.IQE`
        /// learns it as sigmoid(ρ) from ρ = −1, i.e. from α ≈ 0.269).
        #[serde(default = "iqe_alpha")]
        alpha: f64,
    },
    /// The Metric Residual Network head (Liu et al. 2022): ‖u(s) − u(g)‖₂ +
    /// max_j relu(v(s)_j − v(g)_j), `v` the code's last `asymmetric_dim` coordinates.
    Mrn {
        /// Width of the asymmetric part (MRN's projection: 16).
        #[serde(default = "mrn_asymmetric_dim")]
        asymmetric_dim: usize,
    },
    /// The MAD authors' head d_simple (Steccanella et al. 2025):
    /// `α max_j relu(φ(s)_j − φ(g)_j) + (1 − α) mean_j relu(φ(s)_j − φ(g)_j)`.
    Simple {
        /// Weight of the max (theirs: 0.9, hard-coded in `MadDistEncoder.dist`).
        #[serde(default = "simple_alpha")]
        alpha: f64,
    },
}

/// torchqmet's IQE default: 16 coordinates per component.
fn iqe_component() -> usize {
    16
}
/// Our fixed IQE max weight (the reference learns it, from sigmoid(−1) ≈ 0.269).
fn iqe_alpha() -> f64 {
    0.5
}
/// The MAD authors' d_simple max weight.
fn simple_alpha() -> f64 {
    simple::DEFAULT_ALPHA
}
/// MRN's projection width.
fn mrn_asymmetric_dim() -> usize {
    16
}

impl Distance {
    /// d̂ from the code `from` to the code `to`.
    pub fn forward<T: Scalar>(self, from: &[T], to: &[T]) -> T {
        match self {
            Distance::L1 => norm::l1(from, to),
            Distance::L2 => norm::l2(from, to),
            Distance::Lp { p } => norm::lp(from, to, p),
            Distance::Iqe { component, alpha } => iqe::iqe(from, to, component, alpha),
            Distance::Mrn { asymmetric_dim } => mrn::mrn(from, to, asymmetric_dim),
            Distance::Simple { alpha } => simple::simple(from, to, alpha),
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
            Distance::Iqe { component, alpha } => {
                iqe::iqe_backward(from, to, component, alpha, scale, g_from, g_to)
            }
            Distance::Mrn { asymmetric_dim } => {
                mrn::mrn_backward(from, to, asymmetric_dim, scale, g_from, g_to)
            }
            Distance::Simple { alpha } => {
                simple::simple_backward(from, to, alpha, scale, g_from, g_to)
            }
        }
    }

    /// Whether d̂(s, g) = d̂(g, s) for every pair of codes.
    pub fn is_symmetric(self) -> bool {
        match self {
            Distance::L1 | Distance::L2 | Distance::Lp { .. } => true,
            Distance::Iqe { .. } | Distance::Mrn { .. } | Distance::Simple { .. } => false,
        }
    }

    /// Check the head's settings for codes of width `embedding_dim`.
    pub fn validate(&self, embedding_dim: usize) -> Result<()> {
        match *self {
            Distance::L1 | Distance::L2 => {}
            Distance::Lp { p } => {
                if !(p.is_finite() && p >= 1.0) {
                    return Err(MadError::setting(
                        "distance.p",
                        format!("must be ≥ 1 (a norm), got {p}"),
                    ));
                }
            }
            Distance::Iqe { component, alpha } => {
                if component == 0 || component > iqe::MAX_COMPONENT {
                    return Err(MadError::setting(
                        "distance.component",
                        format!("must be 1..={}, got {component}", iqe::MAX_COMPONENT),
                    ));
                }
                if embedding_dim % component != 0 {
                    return Err(MadError::setting(
                        "distance.component",
                        format!(
                            "{component} does not divide embedding_dim {embedding_dim}; pick a divisor"
                        ),
                    ));
                }
                if !(0.0..=1.0).contains(&alpha) {
                    return Err(MadError::setting(
                        "distance.alpha",
                        format!("must be in [0, 1], got {alpha}"),
                    ));
                }
            }
            Distance::Simple { alpha } => {
                if !(0.0..=1.0).contains(&alpha) {
                    return Err(MadError::setting(
                        "distance.alpha",
                        format!("must be in [0, 1], got {alpha}"),
                    ));
                }
            }
            Distance::Mrn { asymmetric_dim } => {
                if asymmetric_dim == 0 || asymmetric_dim >= embedding_dim {
                    return Err(MadError::setting(
                        "distance.asymmetric_dim",
                        format!(
                            "must be 1..{embedding_dim} (the code's last coordinates, leaving at least one symmetric one), got {asymmetric_dim}"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// IQE with its published default component size (16) and our fixed α = 0.5 (the
    /// reference learns α, starting from sigmoid(−1) ≈ 0.269).
    pub fn iqe_default() -> Self {
        Distance::Iqe {
            component: iqe::DEFAULT_COMPONENT,
            alpha: 0.5,
        }
    }

    /// The MAD authors' d_simple with their α = 0.9.
    pub fn simple_default() -> Self {
        Distance::Simple {
            alpha: simple::DEFAULT_ALPHA,
        }
    }

    /// MRN with its published default asymmetric width (16).
    pub fn mrn_default() -> Self {
        Distance::Mrn {
            asymmetric_dim: mrn::DEFAULT_ASYMMETRIC,
        }
    }
}
