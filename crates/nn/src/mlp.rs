//! Multi-layer perceptrons with explicit batched forward and backward passes.
//!
//! Parameters live in one flat buffer per network (weights `[out, in]` row-major as
//! PyTorch's `nn.Linear`, then the bias), so optimizers, clipping, Polyak updates and
//! safetensors IO see plain slices. Activations of the last forward pass are kept in
//! workspaces that are reused (allocation happens only when the batch grows).

use super::activation::Activation;
use super::matrix::{gemm, Matrix, View};
use super::param::{Buffers, Groups, Init, LinearPart, ParamGroup, Parameters, TensorLayout};
use super::scalar::Scalar;
use crate::error::NnError;
use crate::Rng;
use serde::{Deserialize, Serialize};

/// The settings that build an [`Mlp`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpConfig {
    /// Layer widths from input to output, e.g. `[4, 128, 128, 64]` (at least two).
    pub sizes: Vec<usize>,
    /// Activation after every hidden layer.
    pub hidden_activation: Activation,
    /// Activation after the output layer.
    pub output_activation: Activation,
    /// Whether the linear layers have biases.
    pub bias: bool,
    /// Weight initialization.
    pub init: Init,
    /// Prefix of the parameter names: layer `i` (from 1) is `{prefix}fc{i}`.
    #[serde(default)]
    pub name_prefix: String,
}

/// Whether a backward pass also computes the gradient with respect to the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputGrad {
    /// Parameter gradients only.
    Skip,
    /// Also ∂loss/∂input (DDPG's actor learns through the critic's action input).
    Compute,
}

#[derive(Debug, Clone)]
struct Layer {
    fan_in: usize,
    fan_out: usize,
    weight: usize,
    bias: Option<usize>,
}

/// A multi-layer perceptron `Linear → act → … → Linear → output act`.
#[derive(Debug, Clone)]
pub struct Mlp<T> {
    config: MlpConfig,
    layers: Vec<Layer>,
    params: Vec<T>,
    grads: Vec<T>,
    /// `acts[0]` is the last input, `acts[l + 1]` the output of layer `l` (after activation).
    acts: Vec<Matrix<T>>,
    /// `deltas[l]`: ∂loss/∂(input of layer l), and the top one ∂loss/∂output.
    deltas: Vec<Matrix<T>>,
}

impl<T: Scalar> Mlp<T> {
    /// Build the network and initialize its weights from `rng`.
    ///
    /// # Panics
    /// If `config.sizes` has fewer than two entries or a zero width (validate configs
    /// from users with [`MlpConfig::validate`] first).
    pub fn new(config: &MlpConfig, rng: &mut Rng) -> Self {
        config.validate().expect("invalid MlpConfig");
        let mut layers = Vec::new();
        let mut offset = 0;
        for w in config.sizes.windows(2) {
            let (fan_in, fan_out) = (w[0], w[1]);
            let weight = offset;
            offset += fan_in * fan_out;
            let bias = config.bias.then(|| {
                let b = offset;
                offset += fan_out;
                b
            });
            layers.push(Layer {
                fan_in,
                fan_out,
                weight,
                bias,
            });
        }
        let mut params = vec![T::zero(); offset];
        for (i, l) in layers.iter().enumerate() {
            let part = if i + 1 == layers.len() {
                LinearPart::OutputWeight
            } else {
                LinearPart::HiddenWeight
            };
            config.init.fill_linear(
                &mut params[l.weight..l.weight + l.fan_in * l.fan_out],
                l.fan_in,
                part,
                rng,
            );
            if let Some(b) = l.bias {
                config.init.fill_linear(
                    &mut params[b..b + l.fan_out],
                    l.fan_in,
                    LinearPart::Bias,
                    rng,
                );
            }
        }
        let n_layers = layers.len();
        Mlp {
            config: config.clone(),
            layers,
            grads: vec![T::zero(); offset],
            params,
            acts: vec![Matrix::default(); n_layers + 1],
            deltas: vec![Matrix::default(); n_layers + 1],
        }
    }

    /// The config that built this network.
    pub fn config(&self) -> &MlpConfig {
        &self.config
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.config.sizes[0]
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        *self.config.sizes.last().expect("validated sizes")
    }

    /// Forward pass over a batch `x` of shape `[batch, input_dim]`; returns `[batch, output_dim]`.
    /// Keeps what the backward pass needs.
    ///
    /// # Panics
    /// If `x` has the wrong width (a bug: validate user data at the edges).
    pub fn forward(&mut self, x: &Matrix<T>) -> &Matrix<T> {
        assert_eq!(x.cols(), self.input_dim(), "Mlp::forward: input width");
        self.acts[0].copy_from(x);
        self.forward_from_acts0()
    }

    /// Forward pass whose input is written by `fill` into a `[batch, input_dim]` buffer,
    /// which avoids a copy when the caller assembles the batch anyway.
    pub fn forward_with(&mut self, batch: usize, fill: impl FnOnce(&mut Matrix<T>)) -> &Matrix<T> {
        let dim = self.input_dim();
        self.acts[0].reshape(batch, dim);
        fill(&mut self.acts[0]);
        self.forward_from_acts0()
    }

    fn forward_from_acts0(&mut self) -> &Matrix<T> {
        let batch = self.acts[0].rows();
        let n = self.layers.len();
        for (l, layer) in self.layers.iter().enumerate() {
            let (inputs, outputs) = self.acts.split_at_mut(l + 1);
            let (x, y) = (&inputs[l], &mut outputs[0]);
            y.reshape(batch, layer.fan_out);
            let w = &self.params[layer.weight..layer.weight + layer.fan_in * layer.fan_out];
            // Bias first, then the product accumulates onto it: one pass over y.
            if let Some(b) = layer.bias {
                let bias = &self.params[b..b + layer.fan_out];
                for r in 0..batch {
                    y.row_mut(r).copy_from_slice(bias);
                }
            }
            gemm(
                batch,
                layer.fan_out,
                layer.fan_in,
                y.as_mut_slice(),
                layer.fan_out,
                layer.bias.is_some(),
                View::rows(x.as_slice(), layer.fan_in),
                View::transposed(w, layer.fan_in),
            );
            let act = if l + 1 == n {
                self.config.output_activation
            } else {
                self.config.hidden_activation
            };
            T::activate(act, y.as_mut_slice());
        }
        &self.acts[n]
    }

    /// The output of the last forward pass.
    pub fn output(&self) -> &Matrix<T> {
        &self.acts[self.layers.len()]
    }

    /// Backward pass for the last forward pass: adds ∂loss/∂θ to the gradient buffer
    /// (call [`Mlp::zero_grad`] between steps, as in PyTorch) and, with
    /// [`InputGrad::Compute`], returns ∂loss/∂input `[batch, input_dim]`.
    ///
    /// # Panics
    /// If `grad_out`'s shape differs from the last output's.
    pub fn backward(&mut self, grad_out: &Matrix<T>, input_grad: InputGrad) -> Option<&Matrix<T>> {
        let n = self.layers.len();
        self.deltas[n].copy_from(grad_out);
        self.backward_from_top(input_grad)
    }

    /// Like [`Mlp::backward`], with ∂loss/∂output written by `fill` into the delta buffer.
    pub fn backward_with(
        &mut self,
        input_grad: InputGrad,
        fill: impl FnOnce(&mut Matrix<T>),
    ) -> Option<&Matrix<T>> {
        let n = self.layers.len();
        let (rows, cols) = (self.acts[n].rows(), self.acts[n].cols());
        self.deltas[n].reshape(rows, cols);
        fill(&mut self.deltas[n]);
        self.backward_from_top(input_grad)
    }

    fn backward_from_top(&mut self, input_grad: InputGrad) -> Option<&Matrix<T>> {
        let n = self.layers.len();
        let batch = self.acts[0].rows();
        assert_eq!(
            (self.deltas[n].rows(), self.deltas[n].cols()),
            (batch, self.output_dim()),
            "Mlp::backward: gradient shape differs from the output's"
        );
        for l in (0..n).rev() {
            let layer = &self.layers[l];
            let act = if l + 1 == n {
                self.config.output_activation
            } else {
                self.config.hidden_activation
            };
            let (lower, upper) = self.deltas.split_at_mut(l + 1);
            let delta = &mut upper[0];
            T::activation_backward(act, self.acts[l + 1].as_slice(), delta.as_mut_slice());
            // dW += deltaᵀ · x
            gemm(
                layer.fan_out,
                layer.fan_in,
                batch,
                &mut self.grads[layer.weight..layer.weight + layer.fan_in * layer.fan_out],
                layer.fan_in,
                true,
                View::transposed(delta.as_slice(), layer.fan_out),
                View::rows(self.acts[l].as_slice(), layer.fan_in),
            );
            if l > 0 || input_grad == InputGrad::Compute {
                // dx = delta · W
                let dx = &mut lower[l];
                dx.reshape(batch, layer.fan_in);
                let w = &self.params[layer.weight..layer.weight + layer.fan_in * layer.fan_out];
                gemm(
                    batch,
                    layer.fan_in,
                    layer.fan_out,
                    dx.as_mut_slice(),
                    layer.fan_in,
                    false,
                    View::rows(delta.as_slice(), layer.fan_out),
                    View::rows(w, layer.fan_in),
                );
            }
            if let Some(b) = layer.bias {
                // db = Σ_rows delta, summed pairwise in place (delta is not needed after
                // this). Splitting at n/2 makes the two halves of a pair batch [s; s′]
                // sum in identical order, so antisymmetric halves cancel exactly: the
                // last bias of the MAD embedding gets the exact zero gradient it has in
                // exact arithmetic (a rounding residue would let Adam move it by ~lr).
                let delta = &mut self.deltas[l + 1];
                pairwise_row_sum(delta.as_mut_slice(), layer.fan_out, 0, batch);
                if batch > 0 {
                    let db = &mut self.grads[b..b + layer.fan_out];
                    for (g, d) in db.iter_mut().zip(delta.row(0)) {
                        *g = *g + *d;
                    }
                }
            }
        }
        (input_grad == InputGrad::Compute).then(|| &self.deltas[0])
    }

    /// The flat parameter buffer.
    pub fn params(&self) -> &[T] {
        &self.params
    }

    /// The flat parameter buffer, mutably.
    pub fn params_mut(&mut self) -> &mut [T] {
        &mut self.params
    }

    /// The flat gradient buffer.
    pub fn grads(&self) -> &[T] {
        &self.grads
    }

    /// The flat gradient buffer, mutably.
    pub fn grads_mut(&mut self) -> &mut [T] {
        &mut self.grads
    }

    /// Name, shape and offset of every tensor, in PyTorch's `named_parameters()` order.
    pub fn layout(&self) -> Vec<TensorLayout> {
        let p = &self.config.name_prefix;
        let mut out = Vec::new();
        for (i, l) in self.layers.iter().enumerate() {
            out.push(TensorLayout {
                name: format!("{p}fc{}.weight", i + 1),
                shape: vec![l.fan_out, l.fan_in],
                offset: l.weight,
            });
            if let Some(b) = l.bias {
                out.push(TensorLayout {
                    name: format!("{p}fc{}.bias", i + 1),
                    shape: vec![l.fan_out],
                    offset: b,
                });
            }
        }
        out
    }

    /// An inference-only copy with the weights transposed for small batches.
    pub fn freeze(&self) -> super::frozen::FrozenMlp<T> {
        super::frozen::FrozenMlp::new(self)
    }

    /// Weight `[out, in]` of layer `l` (0-based) and its bias.
    pub(crate) fn layer_params(&self, l: usize) -> (&[T], Option<&[T]>) {
        let layer = &self.layers[l];
        (
            &self.params[layer.weight..layer.weight + layer.fan_in * layer.fan_out],
            layer.bias.map(|b| &self.params[b..b + layer.fan_out]),
        )
    }

    /// Number of linear layers.
    pub fn n_layers(&self) -> usize {
        self.layers.len()
    }

    /// Multiply-adds of one forward pass per row.
    pub fn macs_per_row(&self) -> usize {
        self.layers.iter().map(|l| l.fan_in * l.fan_out).sum()
    }
}

/// Sum rows `lo..lo + n` of a row-major buffer with `cols` columns into row `lo`, by
/// recursive halving at `n / 2`.
fn pairwise_row_sum<T: Scalar>(data: &mut [T], cols: usize, lo: usize, n: usize) {
    if n <= 1 {
        return;
    }
    let h = n / 2;
    pairwise_row_sum(data, cols, lo, h);
    pairwise_row_sum(data, cols, lo + h, n - h);
    let (head, tail) = data.split_at_mut((lo + h) * cols);
    for (a, b) in head[lo * cols..(lo + 1) * cols]
        .iter_mut()
        .zip(&tail[..cols])
    {
        *a = *a + *b;
    }
}

impl<T: Scalar> Parameters<T> for Mlp<T> {
    fn groups_mut(&mut self) -> Groups<'_, T> {
        smallvec::smallvec![ParamGroup {
            params: &mut self.params,
            grads: &mut self.grads,
        }]
    }
    fn param_buffers(&self) -> Buffers<'_, T> {
        smallvec::smallvec![&self.params[..]]
    }
    fn layouts(&self) -> Vec<Vec<TensorLayout>> {
        vec![self.layout()]
    }
}

impl MlpConfig {
    /// The named tensors (PyTorch names and shapes, in [`Mlp::layout`]'s order) a network
    /// of this config has, computed without building it: a loader compares them with a
    /// weights file's header before it allocates anything.
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        let p = &self.name_prefix;
        let mut out = Vec::new();
        for (i, w) in self.sizes.windows(2).enumerate() {
            out.push((format!("{p}fc{}.weight", i + 1), vec![w[1], w[0]]));
            if self.bias {
                out.push((format!("{p}fc{}.bias", i + 1), vec![w[1]]));
            }
        }
        out
    }

    /// Check the config, naming what is wrong.
    pub fn validate(&self) -> Result<(), NnError> {
        if self.sizes.len() < 2 {
            return Err(NnError::setting(
                format!("{}sizes", self.name_prefix),
                format!(
                    "an MLP needs at least an input and an output size, got {:?}",
                    self.sizes
                ),
            ));
        }
        if let Some(i) = self.sizes.iter().position(|&s| s == 0) {
            return Err(NnError::setting(
                format!("{}sizes", self.name_prefix),
                format!("layer size {i} is 0 in {:?}", self.sizes),
            ));
        }
        Ok(())
    }
}
