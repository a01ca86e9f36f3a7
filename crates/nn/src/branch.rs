//! Two branches whose outputs are concatenated into a head: the shape of the paper's
//! latent dynamics model ρ(z, a) (appendix: a z-branch, an action branch, a joint head)
//! and of a critic Q(s, a).

use super::matrix::Matrix;
use super::mlp::{InputGrad, Mlp, MlpConfig};
use super::param::{Buffers, Groups, Parameters, TensorLayout};
use super::scalar::Scalar;
use crate::Rng;
use serde::{Deserialize, Serialize};

/// The settings of a [`BranchNet`]; `head.sizes[0]` must equal the two branch outputs' sum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BranchNetConfig {
    /// The first branch (its output comes first in the concatenation).
    pub left: MlpConfig,
    /// The second branch.
    pub right: MlpConfig,
    /// The joint head over `[left(x_l), right(x_r)]`.
    pub head: MlpConfig,
}

impl BranchNetConfig {
    /// The named tensors of the network, left, right and head in order, without building
    /// it (see [`MlpConfig::tensor_shapes`]).
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        let mut out = self.left.tensor_shapes();
        out.extend(self.right.tensor_shapes());
        out.extend(self.head.tensor_shapes());
        out
    }

    /// Check the config, naming what is wrong.
    pub fn validate(&self) -> Result<(), crate::NnError> {
        self.left.validate()?;
        self.right.validate()?;
        self.head.validate()?;
        let cat = self.left.sizes.last().unwrap_or(&0) + self.right.sizes.last().unwrap_or(&0);
        if self.head.sizes[0] != cat {
            return Err(crate::NnError::setting(
                format!("{}sizes", self.head.name_prefix),
                format!(
                    "the head's input size {} must equal the branches' output sizes added ({cat})",
                    self.head.sizes[0]
                ),
            ));
        }
        Ok(())
    }
}

/// `head([left(x_l), right(x_r)])`.
#[derive(Debug, Clone)]
pub struct BranchNet<T> {
    /// The first branch.
    pub left: Mlp<T>,
    /// The second branch.
    pub right: Mlp<T>,
    /// The joint head.
    pub head: Mlp<T>,
}

impl<T: Scalar> BranchNet<T> {
    /// Build and initialize (left, right, head in that order from `rng`).
    ///
    /// # Panics
    /// If the config is invalid (validate user configs first).
    pub fn new(config: &BranchNetConfig, rng: &mut Rng) -> Self {
        config.validate().expect("invalid BranchNetConfig");
        BranchNet {
            left: Mlp::new(&config.left, rng),
            right: Mlp::new(&config.right, rng),
            head: Mlp::new(&config.head, rng),
        }
    }

    /// The config.
    pub fn config(&self) -> BranchNetConfig {
        BranchNetConfig {
            left: self.left.config().clone(),
            right: self.right.config().clone(),
            head: self.head.config().clone(),
        }
    }

    /// Forward over a batch: `x_left [batch, left_in]`, `x_right [batch, right_in]`.
    pub fn forward(&mut self, x_left: &Matrix<T>, x_right: &Matrix<T>) -> &Matrix<T> {
        assert_eq!(
            x_left.rows(),
            x_right.rows(),
            "BranchNet::forward: batch sizes differ"
        );
        let hl = self.left.forward(x_left);
        let hr = self.right.forward(x_right);
        let (wl, wr) = (hl.cols(), hr.cols());
        let batch = x_left.rows();
        let (left, right) = (&self.left, &self.right);
        self.head.forward_with(batch, |cat| {
            for r in 0..batch {
                let row = cat.row_mut(r);
                row[..wl].copy_from_slice(left.output().row(r));
                row[wl..wl + wr].copy_from_slice(right.output().row(r));
            }
        })
    }

    /// Backward for the last forward: parameter gradients of all three parts and, with
    /// [`InputGrad::Compute`], the gradients with respect to both inputs.
    pub fn backward(
        &mut self,
        grad_out: &Matrix<T>,
        input_grad: InputGrad,
    ) -> (Option<&Matrix<T>>, Option<&Matrix<T>>) {
        let d_cat = self
            .head
            .backward(grad_out, InputGrad::Compute)
            .expect("input gradient requested");
        let wl = self.left.output_dim();
        let wr = self.right.output_dim();
        let gl = self.left.backward_with(input_grad, |g| {
            for r in 0..d_cat.rows() {
                g.row_mut(r).copy_from_slice(&d_cat.row(r)[..wl]);
            }
        });
        let gr = self.right.backward_with(input_grad, |g| {
            for r in 0..d_cat.rows() {
                g.row_mut(r).copy_from_slice(&d_cat.row(r)[wl..wl + wr]);
            }
        });
        (gl, gr)
    }
}

impl<T: Scalar> Parameters<T> for BranchNet<T> {
    fn groups_mut(&mut self) -> Groups<'_, T> {
        let mut g = self.left.groups_mut();
        g.extend(self.right.groups_mut());
        g.extend(self.head.groups_mut());
        g
    }
    fn param_buffers(&self) -> Buffers<'_, T> {
        smallvec::smallvec![self.left.params(), self.right.params(), self.head.params()]
    }
    fn layouts(&self) -> Vec<Vec<TensorLayout>> {
        vec![self.left.layout(), self.right.layout(), self.head.layout()]
    }
}
