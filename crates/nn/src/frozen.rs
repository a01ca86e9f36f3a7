//! Inference-only copies of trained networks, laid out for small batches.
//!
//! Planning evaluates frozen networks on a few rows at a time (20 action sequences). At
//! that size the GEMM crate spends as long packing a `[out, in]` weight as multiplying
//! with it, so a frozen copy stores each weight transposed, `[in, out]` row-major, which
//! the kernel reads without packing (about 1.8× faster at 20 rows). The training layout
//! stays PyTorch's.
//!
//! [`FrozenBranchNet`] also precomputes the second branch for a fixed set of its inputs:
//! in the latent dynamics model ρ(z, a) the action branch, and its share of the head's
//! first layer, depend on the action alone, so each decision only runs the z-branch and
//! the head.

use super::activation::Activation;
use super::branch::BranchNet;
use super::matrix::{gemm, Matrix, View};
use super::mlp::Mlp;
use super::scalar::Scalar;

#[derive(Debug, Clone)]
struct FrozenLayer<T> {
    fan_in: usize,
    fan_out: usize,
    /// `[fan_in, fan_out]` row-major: the transpose of PyTorch's weight.
    weight_t: Vec<T>,
    bias: Option<Vec<T>>,
}

/// An inference-only MLP (see the module docs).
#[derive(Debug, Clone)]
pub struct FrozenMlp<T> {
    layers: Vec<FrozenLayer<T>>,
    hidden: Activation,
    output: Activation,
    /// `acts[l]`: the output of layer `l`.
    acts: Vec<Matrix<T>>,
}

impl<T: Scalar> FrozenMlp<T> {
    /// A frozen copy of `net`'s current weights.
    pub fn new(net: &Mlp<T>) -> Self {
        let sizes = &net.config().sizes;
        let layers = (0..net.n_layers())
            .map(|l| {
                let (fan_in, fan_out) = (sizes[l], sizes[l + 1]);
                let (w, b) = net.layer_params(l);
                let mut weight_t = vec![T::zero(); fan_in * fan_out];
                for o in 0..fan_out {
                    for i in 0..fan_in {
                        weight_t[i * fan_out + o] = w[o * fan_in + i];
                    }
                }
                FrozenLayer {
                    fan_in,
                    fan_out,
                    weight_t,
                    bias: b.map(<[T]>::to_vec),
                }
            })
            .collect::<Vec<_>>();
        FrozenMlp {
            acts: vec![Matrix::default(); layers.len()],
            layers,
            hidden: net.config().hidden_activation,
            output: net.config().output_activation,
        }
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.layers.last().expect("at least one layer").fan_out
    }

    /// Forward over `x [batch, in]`; returns `[batch, out]`.
    pub fn forward(&mut self, x: &Matrix<T>) -> &Matrix<T> {
        let first = &self.layers[0];
        assert_eq!(x.cols(), first.fan_in, "FrozenMlp::forward: input width");
        let batch = x.rows();
        let y = &mut self.acts[0];
        y.reshape(batch, first.fan_out);
        bias_rows(y, first.bias.as_deref());
        linear_t(
            y,
            first.bias.is_some(),
            x.as_slice(),
            first.fan_in,
            &first.weight_t,
            first.fan_out,
        );
        self.run_from(0)
    }

    /// Apply layer `start`'s activation to `acts[start]` (its pre-activation), then run
    /// the layers above it.
    fn run_from(&mut self, start: usize) -> &Matrix<T> {
        let n = self.layers.len();
        let act = |l: usize| if l + 1 == n { self.output } else { self.hidden };
        T::activate(act(start), self.acts[start].as_mut_slice());
        for l in start + 1..n {
            let layer = &self.layers[l];
            let (lower, upper) = self.acts.split_at_mut(l);
            let (x, y) = (&lower[l - 1], &mut upper[0]);
            y.reshape(x.rows(), layer.fan_out);
            bias_rows(y, layer.bias.as_deref());
            linear_t(
                y,
                layer.bias.is_some(),
                x.as_slice(),
                layer.fan_in,
                &layer.weight_t,
                layer.fan_out,
            );
            T::activate(act(l), y.as_mut_slice());
        }
        &self.acts[n - 1]
    }
}

fn bias_rows<T: Scalar>(y: &mut Matrix<T>, bias: Option<&[T]>) {
    if let Some(b) = bias {
        for r in 0..y.rows() {
            y.row_mut(r).copy_from_slice(b);
        }
    }
}

/// `y (+)= x · Wᵀ` with `Wᵀ` stored `[fan_in, fan_out]` row-major.
fn linear_t<T: Scalar>(
    y: &mut Matrix<T>,
    accumulate: bool,
    x: &[T],
    fan_in: usize,
    weight_t: &[T],
    fan_out: usize,
) {
    gemm(
        y.rows(),
        fan_out,
        fan_in,
        y.as_mut_slice(),
        fan_out,
        accumulate,
        View::rows(x, fan_in),
        View::rows(weight_t, fan_out),
    );
}

/// An inference-only [`BranchNet`] whose right branch is evaluated once for a fixed set
/// of inputs (e.g. every one-hot action).
#[derive(Debug, Clone)]
pub struct FrozenBranchNet<T> {
    left: FrozenMlp<T>,
    head: FrozenMlp<T>,
    /// `left(x) · W_lᵀ` of the last [`FrozenBranchNet::forward_tree`] parents.
    parent_pre: Matrix<T>,
    /// `table[i] = right(x_right[i]) · W_rᵀ + b`: the right branch's share of the head's
    /// first pre-activation.
    table: Matrix<T>,
    left_dim: usize,
}

impl<T: Scalar> FrozenBranchNet<T> {
    /// Freeze `net`, evaluating its right branch on the rows of `x_right`.
    pub fn new(net: &BranchNet<T>, x_right: &Matrix<T>) -> Self {
        let mut right = net.right.freeze();
        let hr = right.forward(x_right).clone();
        let head = net.head.freeze();
        let left_dim = net.left.output_dim();
        let first = &head.layers[0];
        let mut table = Matrix::zeros(hr.rows(), first.fan_out);
        bias_rows(&mut table, first.bias.as_deref());
        // table += hr · W_rᵀ, where W_rᵀ is rows left_dim.. of the head's Wᵀ.
        gemm(
            hr.rows(),
            first.fan_out,
            hr.cols(),
            table.as_mut_slice(),
            first.fan_out,
            true,
            View::rows(hr.as_slice(), hr.cols()),
            View::rows(&first.weight_t[left_dim * first.fan_out..], first.fan_out),
        );
        FrozenBranchNet {
            left: net.left.freeze(),
            head,
            parent_pre: Matrix::default(),
            table,
            left_dim,
        }
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.head.output_dim()
    }

    /// Row `r` of the result is `net.forward(parents[parent_idx[r]], x_right[right_idx[r]])`.
    ///
    /// The left branch and its share of the head's first layer depend on the parent only,
    /// so they run once per parent row however many children it has (a planner's search
    /// tree expands each latent state under several actions).
    pub fn forward_tree(
        &mut self,
        parents: &Matrix<T>,
        parent_idx: &[usize],
        right_idx: &[usize],
    ) -> &Matrix<T> {
        assert_eq!(
            parent_idx.len(),
            right_idx.len(),
            "one parent and one table index per row"
        );
        let hl = self.left.forward(parents);
        let first = &self.head.layers[0];
        self.parent_pre.reshape(parents.rows(), first.fan_out);
        linear_t(
            &mut self.parent_pre,
            false,
            hl.as_slice(),
            self.left_dim,
            &first.weight_t[..self.left_dim * first.fan_out],
            first.fan_out,
        );
        let pre = &mut self.head.acts[0];
        pre.reshape(parent_idx.len(), first.fan_out);
        for (r, (&p, &i)) in parent_idx.iter().zip(right_idx).enumerate() {
            let (row, a, b) = (pre.row_mut(r), self.parent_pre.row(p), self.table.row(i));
            for ((o, x), y) in row.iter_mut().zip(a).zip(b) {
                *o = *x + *y;
            }
        }
        self.head.run_from(0)
    }

    /// Row `r` of the result is `net.forward(x_left[r], x_right[right_idx[r]])`.
    pub fn forward(&mut self, x_left: &Matrix<T>, right_idx: &[usize]) -> &Matrix<T> {
        assert_eq!(x_left.rows(), right_idx.len(), "one table index per row");
        let hl = self.left.forward(x_left);
        let batch = x_left.rows();
        let first = &self.head.layers[0];
        let pre = &mut self.head.acts[0];
        pre.reshape(batch, first.fan_out);
        for (r, &i) in right_idx.iter().enumerate() {
            pre.row_mut(r).copy_from_slice(self.table.row(i));
        }
        // pre += hl · W_lᵀ, where W_lᵀ is the first left_dim rows of the head's Wᵀ.
        linear_t(
            pre,
            true,
            hl.as_slice(),
            self.left_dim,
            &first.weight_t[..self.left_dim * first.fan_out],
            first.fan_out,
        );
        self.head.run_from(0)
    }
}
