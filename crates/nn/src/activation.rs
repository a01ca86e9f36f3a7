//! Activation functions with PyTorch's definitions and kink conventions.
//!
//! * SELU: `scale·x` for x > 0, `scale·α·expm1(x)` for x ≤ 0 (Klambauer et al. 2017).
//! * ELU (α = 1): `x` for x > 0, `expm1(x)` otherwise. ReLU, Tanh as usual.
//! * Derivatives at a kink come from the `x ≤ 0` branch: relu′(0) = 0, selu′(0) = scale·α,
//!   elu′(0) = 1. Backward passes compute every derivative from the activation's *output*,
//!   so no pre-activation needs to be stored.

use super::scalar::{Scalar, ELU_ALPHA, SELU_ALPHA, SELU_SCALE};
use serde::{Deserialize, Serialize};

/// An elementwise activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// No activation.
    Identity,
    /// Scaled ELU (the paper's choice for every network).
    Selu,
    /// Rectified linear unit.
    Relu,
    /// Hyperbolic tangent.
    Tanh,
    /// Exponential linear unit with α = 1.
    Elu,
}

impl Activation {
    /// f(x), computed with the type's own `exp_m1` (the reference path).
    pub fn value<T: Scalar>(self, x: T) -> T {
        let zero = T::zero();
        match self {
            Activation::Identity => x,
            Activation::Selu => {
                if x > zero {
                    T::of(SELU_SCALE) * x
                } else {
                    T::of(SELU_SCALE) * T::of(SELU_ALPHA) * x.exp_m1()
                }
            }
            Activation::Elu => {
                if x > zero {
                    x
                } else {
                    T::of(ELU_ALPHA) * x.exp_m1()
                }
            }
            Activation::Relu => {
                if x < zero {
                    zero
                } else {
                    x
                }
            }
            Activation::Tanh => x.tanh(),
        }
    }

    /// f′(x) with PyTorch's one-sided convention at kinks.
    pub fn derivative<T: Scalar>(self, x: T) -> T {
        let (zero, one) = (T::zero(), T::one());
        match self {
            Activation::Identity => one,
            Activation::Selu => {
                if x > zero {
                    T::of(SELU_SCALE)
                } else {
                    T::of(SELU_SCALE) * T::of(SELU_ALPHA) * x.exp()
                }
            }
            Activation::Elu => {
                if x > zero {
                    one
                } else {
                    T::of(ELU_ALPHA) * x.exp()
                }
            }
            Activation::Relu => {
                if x > zero {
                    one
                } else {
                    zero
                }
            }
            Activation::Tanh => {
                let t = x.tanh();
                one - t * t
            }
        }
    }
}
