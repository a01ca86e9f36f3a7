//! Two branches whose outputs are concatenated into a head: the shape of the paper's
//! latent dynamics model ρ(z, a) (appendix: a z-branch, an action branch, a joint head)
//! and of a critic Q(s, a).

use super::matrix::{gemm, Matrix, View};
use super::mlp::{InputGrad, Mlp, MlpConfig};
use super::param::{Buffers, Groups, Parameters, TensorLayout};
use super::scalar::Scalar;
use crate::envs::Rng;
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
    /// Check the config, naming what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        self.left.validate()?;
        self.right.validate()?;
        self.head.validate()?;
        let cat = self.left.sizes.last().unwrap_or(&0) + self.right.sizes.last().unwrap_or(&0);
        if self.head.sizes[0] != cat {
            return Err(format!(
                "the head's input size {} must equal the branches' output sizes added ({cat})",
                self.head.sizes[0]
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

/// The right branch's contribution to the head's first layer, precomputed for a fixed set
/// of right inputs (e.g. every one-hot action): `row i = right(x_r[i]) · W_rᵀ + b`.
#[derive(Debug, Clone)]
pub struct RightTable<T> {
    rows: Matrix<T>,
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

    /// Precompute the right branch's term of the head's first layer for `x_right`.
    pub fn right_table(&mut self, x_right: &Matrix<T>) -> RightTable<T> {
        let hr = self.right.forward(x_right);
        let (w, b) = self.head.layer_params(0);
        let (fan_in, fan_out) = (self.head.input_dim(), self.head.config().sizes[1]);
        let wl = self.left.output_dim();
        let mut rows = Matrix::zeros(hr.rows(), fan_out);
        if let Some(b) = b {
            for r in 0..rows.rows() {
                rows.row_mut(r).copy_from_slice(b);
            }
        }
        // rows += hr · W[:, wl..]ᵀ (W is [fan_out, fan_in] row-major).
        gemm(
            hr.rows(),
            fan_out,
            hr.cols(),
            rows.as_mut_slice(),
            fan_out,
            true,
            View::rows(hr.as_slice(), hr.cols()),
            View {
                data: &w[wl..],
                row_stride: 1,
                col_stride: fan_in,
            },
        );
        RightTable { rows }
    }

    /// Inference with the right branch taken from a table: row `r` of the batch uses
    /// `table` row `right_idx[r]`. Equals `forward(x_left, x_right[right_idx])`.
    pub fn forward_with_table(
        &mut self,
        x_left: &Matrix<T>,
        right_idx: &[usize],
        table: &RightTable<T>,
    ) -> &Matrix<T> {
        assert_eq!(x_left.rows(), right_idx.len(), "one table index per row");
        let hl = self.left.forward(x_left);
        let fan_in = self.head.input_dim();
        let fan_out = self.head.config().sizes[1];
        let wl = hl.cols();
        let batch = x_left.rows();
        let left = &self.left;
        self.head.forward_from_first_preactivation(batch, |pre, w| {
            for (r, &i) in right_idx.iter().enumerate() {
                pre.row_mut(r).copy_from_slice(table.rows.row(i));
            }
            // pre += hl · W[:, ..wl]ᵀ
            gemm(
                batch,
                fan_out,
                wl,
                pre.as_mut_slice(),
                fan_out,
                true,
                View::rows(left.output().as_slice(), wl),
                View {
                    data: w,
                    row_stride: 1,
                    col_stride: fan_in,
                },
            );
        })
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
