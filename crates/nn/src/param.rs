//! Parameter initialization, optimizer groups and tensor names.

use super::scalar::Scalar;
use crate::Rng;
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// How linear layers are initialized (all drawn from the caller's RNG).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// PyTorch's `nn.Linear` default: weight and bias ~ U(−1/√fan_in, 1/√fan_in).
    PytorchDefault,
    /// He/Kaiming normal for ReLU (fan_in): weight ~ N(0, 2/fan_in), bias 0.
    KaimingNormal,
    /// `torch.nn.init.kaiming_normal_(w, nonlinearity="selu")`, the authors' encoder
    /// initialization: weight ~ N(0, (3/4)²/fan_in) (PyTorch's SELU gain is 3/4), bias 0.
    KaimingNormalSelu,
    /// LeCun normal, the initialization SELU's self-normalization assumes:
    /// weight ~ N(0, 1/fan_in), bias 0.
    LecunNormal,
    /// The authors' φ and ρ (`Problem_formulation/Models.py`): every hidden layer's weight
    /// by `kaiming_normal_(w, nonlinearity="selu")`, N(0, (3/4)²/fan_in); the output
    /// layer's by `nonlinearity="linear"`, N(0, 1/fan_in); biases, which that code leaves
    /// to `nn.Linear`, PyTorch's default U(−1/√fan_in, 1/√fan_in).
    KaimingSeluLinearOutput,
}

/// Which tensor of a linear layer [`Init::fill_linear`] fills.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinearPart {
    /// The weight of a hidden layer.
    HiddenWeight,
    /// The weight of the network's output layer.
    OutputWeight,
    /// A bias.
    Bias,
}

impl Init {
    /// Fill one tensor (`part`) of a linear layer with `fan_in` inputs.
    pub fn fill_linear<T: Scalar>(
        self,
        xs: &mut [T],
        fan_in: usize,
        part: LinearPart,
        rng: &mut Rng,
    ) {
        use LinearPart::{Bias, HiddenWeight, OutputWeight};
        let fan_in = fan_in as f64;
        let uniform = |xs: &mut [T], rng: &mut Rng| {
            let bound = 1.0 / fan_in.sqrt();
            xs.iter_mut()
                .for_each(|x| *x = T::of(rng.random_range(-bound..bound)));
        };
        match (self, part) {
            (Init::PytorchDefault, _) | (Init::KaimingSeluLinearOutput, Bias) => uniform(xs, rng),
            (Init::KaimingNormal | Init::KaimingNormalSelu | Init::LecunNormal, Bias) => {
                xs.fill(T::zero())
            }
            (Init::KaimingNormal, _) => normal(xs, (2.0 / fan_in).sqrt(), rng),
            (Init::KaimingNormalSelu, _) | (Init::KaimingSeluLinearOutput, HiddenWeight) => {
                normal(xs, 0.75 / fan_in.sqrt(), rng)
            }
            (Init::LecunNormal, _) | (Init::KaimingSeluLinearOutput, OutputWeight) => {
                normal(xs, (1.0 / fan_in).sqrt(), rng)
            }
        }
    }
}

fn normal<T: Scalar>(xs: &mut [T], std: f64, rng: &mut Rng) {
    for x in xs {
        let z: f64 = StandardNormal.sample(rng);
        *x = T::of(z * std);
    }
}

/// Parameters and their gradients, as one optimizer sees them.
#[derive(Debug)]
pub struct ParamGroup<'a, T> {
    /// The parameter values.
    pub params: &'a mut [T],
    /// Their gradients, same length.
    pub grads: &'a mut [T],
}

/// Where one named tensor sits in a network's flat buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorLayout {
    /// PyTorch `state_dict` name, e.g. `fc1.weight`.
    pub name: String,
    /// PyTorch shape (`[out, in]` for a linear weight).
    pub shape: Vec<usize>,
    /// Offset in the flat buffer.
    pub offset: usize,
}

impl TensorLayout {
    /// Number of elements.
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// Up to four groups without a heap allocation (an MLP has one, a [`super::BranchNet`] three).
pub type Groups<'a, T> = smallvec::SmallVec<[ParamGroup<'a, T>; 4]>;
/// Up to four parameter buffers without a heap allocation.
pub type Buffers<'a, T> = smallvec::SmallVec<[&'a [T]; 4]>;

/// A network whose parameters can be optimized, copied and saved.
pub trait Parameters<T: Scalar> {
    /// Parameter buffers with their gradients, one group per flat buffer.
    fn groups_mut(&mut self) -> Groups<'_, T>;
    /// Parameter buffers, in the same order as [`Parameters::groups_mut`].
    fn param_buffers(&self) -> Buffers<'_, T>;
    /// Named tensors per buffer: `layouts()[g]` describes buffer `g`.
    fn layouts(&self) -> Vec<Vec<TensorLayout>>;

    /// Set every gradient to zero.
    fn zero_grad(&mut self) {
        for g in self.groups_mut() {
            g.grads.fill(T::zero());
        }
    }

    /// Total number of parameters.
    fn n_params(&self) -> usize {
        self.param_buffers().iter().map(|b| b.len()).sum()
    }
}
