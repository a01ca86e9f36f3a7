//! The MAD state embedding φ: S → R^d (Steccanella & Jonsson 2022, Secs. "State
//! Representation Learning" and "Learning a State Embedding").
//!
//! The Minimum Action Distance d(s, s′) is the least number of actions from s to s′. In a
//! reward-free trajectory, states `j − i` steps apart bound it from above, so φ is trained
//! so that ‖φ(s_i) − φ(s_j)‖ stays below those bounds and as close to them as it can:
//! eq. (relaxed_pf), `Σ (1/d²)(d̂ − d)² + c Σ (1/d²) max(0, d̂ − d)²` over pairs drawn by
//! prioritized replay ([`sampler`]), `d̂ = ‖φ(s) − φ(s′)‖₁`.
//!
//! * [`pairs`]: every pair of every trajectory, indexed arithmetically;
//! * [`sampler`]: prioritized replay over pairs (and its O(transitions) fallback);
//! * [`train`]: the training loop with checkpoints and exact resume;
//! * [`eval`]: ground-truth MAD by breadth-first search, and distance-quality figures.
//!
//! Departures from the paper are listed in `docs/deviations.md` and at each spot.

pub mod eval;
pub mod pairs;
pub mod sampler;
pub mod train;

use crate::error::{MadError, Result};
use crate::nn::checkpoint::{load_weights, save_weights};
use crate::nn::loss::{PairDistance, Reduction};
use crate::nn::{Activation, AdamConfig, AdamKind, FrozenMlp, Init, Matrix, Mlp, MlpConfig};
use sampler::SamplerConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How observations are scaled before φ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputNormalization {
    /// Raw observations (the paper says nothing of scaling).
    None,
    /// Subtract the dataset's mean and divide by its standard deviation, per dimension.
    Standardize,
}

/// Everything that defines an embedding run (the resolved config is saved beside it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbeddingConfig {
    /// Hidden widths (paper: 128, 128).
    pub hidden: Vec<usize>,
    /// Embedding dimension d (paper: 64).
    pub embedding_dim: usize,
    /// Hidden activation (paper: SELU).
    pub activation: Activation,
    /// Linear layers with biases (PyTorch's default; the authors' encoder has none).
    pub bias: bool,
    /// Weight initialization.
    pub init: Init,
    /// Input scaling.
    pub input_normalization: InputNormalization,
    /// The norm d̂ is measured in (paper: L1).
    pub distance: PairDistance,
    /// Weight c of the upper-bound penalty (paper: 1).
    pub penalty_weight: f64,
    /// Only pairs with d ≤ window (`None`: all pairs).
    pub window: Option<usize>,
    /// Pair sampling (paper: prioritized, α = 0.6, ε = 0.1).
    pub sampler: SamplerConfig,
    /// Optimizer (paper: AdamW, lr 5e-4).
    pub optimizer: AdamConfig,
    /// Mean (ours) or sum (the authors' code) over the batch.
    pub reduction: Reduction,
    /// Pairs per step (paper: 512).
    pub batch_size: usize,
    /// Training steps (paper: 100 000).
    pub steps: usize,
    /// Save a checkpoint every this many steps.
    pub checkpoint_every: usize,
    /// Write a metrics row every this many steps (must divide `checkpoint_every`).
    pub log_every: usize,
    /// Worker threads. Results are identical for the same thread count.
    pub threads: usize,
}

/// Named settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The paper's recipe: 128-128 SELU → 64, L1, c = 1, PER, AdamW 5e-4, batch 512, 100 000 steps.
    Paper,
    /// The same recipe, 3 000 steps of 256 pairs: for the demo and tests.
    Quick,
}

impl EmbeddingConfig {
    /// The settings of `preset`.
    pub fn preset(preset: Preset) -> Self {
        let paper = EmbeddingConfig {
            hidden: vec![128, 128],
            embedding_dim: 64,
            activation: Activation::Selu,
            bias: true,
            init: Init::PytorchDefault,
            input_normalization: InputNormalization::None,
            distance: PairDistance::L1,
            penalty_weight: 1.0,
            window: None,
            sampler: SamplerConfig::paper(),
            // AdamW with lr 5e-4 (the paper) and PyTorch's other defaults.
            optimizer: AdamConfig {
                kind: AdamKind::AdamW,
                lr: 5e-4,
                betas: (0.9, 0.999),
                eps: 1e-8,
                weight_decay: 0.01,
                amsgrad: false,
            },
            reduction: Reduction::Mean,
            batch_size: 512,
            steps: 100_000,
            checkpoint_every: 10_000,
            log_every: 100,
            threads: 2,
        };
        match preset {
            Preset::Paper => paper,
            Preset::Quick => EmbeddingConfig {
                batch_size: 256,
                steps: 3_000,
                checkpoint_every: 1_000,
                log_every: 50,
                ..paper
            },
        }
    }

    /// Check every setting, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(MadError::InvalidConfig(m));
        if self.hidden.contains(&0) || self.embedding_dim == 0 {
            return bad(format!(
                "layer widths must be positive: hidden {:?}, embedding_dim {}",
                self.hidden, self.embedding_dim
            ));
        }
        if let PairDistance::Lp { p } = self.distance {
            if !(p.is_finite() && p >= 1.0) {
                return bad(format!("distance.p must be ≥ 1 (a norm), got {p}"));
            }
        }
        if !(self.penalty_weight.is_finite() && self.penalty_weight >= 0.0) {
            return bad(format!(
                "penalty_weight must be ≥ 0, got {}",
                self.penalty_weight
            ));
        }
        if self.window == Some(0) {
            return bad("window must be at least 1 (pairs with d = 0 carry no signal)".into());
        }
        if self.batch_size == 0 || self.steps == 0 || self.threads == 0 {
            return bad("batch_size, steps and threads must be at least 1".into());
        }
        if self.log_every == 0
            || self.checkpoint_every == 0
            || self.checkpoint_every % self.log_every != 0
        {
            return bad(format!(
                "checkpoint_every ({}) must be a positive multiple of log_every ({})",
                self.checkpoint_every, self.log_every
            ));
        }
        if self.batch_size < self.threads {
            return bad(format!(
                "batch_size {} is smaller than threads {}",
                self.batch_size, self.threads
            ));
        }
        self.sampler.validate().map_err(MadError::InvalidConfig)?;
        self.optimizer.validate().map_err(MadError::InvalidConfig)?;
        Ok(())
    }

    /// The network φ for observations of width `obs_dim`.
    pub fn network(&self, obs_dim: usize) -> MlpConfig {
        let mut sizes = vec![obs_dim];
        sizes.extend(&self.hidden);
        sizes.push(self.embedding_dim);
        MlpConfig {
            sizes,
            hidden_activation: self.activation,
            output_activation: Activation::Identity,
            bias: self.bias,
            init: self.init,
            name_prefix: String::new(),
        }
    }
}

/// What a trained embedding needs to be used: saved as `embedding.json` beside its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbeddingSpec {
    /// The env the data came from.
    pub env_id: String,
    /// Observation width.
    pub obs_dim: usize,
    /// The network.
    pub network: MlpConfig,
    /// The norm of d̂.
    pub distance: PairDistance,
    /// Per-dimension input offset (subtracted), or empty.
    pub input_mean: Vec<f32>,
    /// Per-dimension input scale (divided by), or empty.
    pub input_std: Vec<f32>,
    /// Steps trained.
    pub steps: usize,
}

/// File names inside a model directory.
pub const SPEC_FILE: &str = "embedding.json";
/// The weights.
pub const WEIGHTS_FILE: &str = "weights.safetensors";

/// A trained embedding, ready to encode observations.
#[derive(Debug, Clone)]
pub struct Embedding {
    /// How it was built.
    pub spec: EmbeddingSpec,
    net: FrozenMlp<f32>,
    scratch: Matrix<f32>,
}

impl Embedding {
    /// Wrap a trained network.
    pub fn new(spec: EmbeddingSpec, net: &Mlp<f32>) -> Self {
        Embedding {
            spec,
            net: net.freeze(),
            scratch: Matrix::default(),
        }
    }

    /// Load a model directory written by training.
    pub fn load(dir: &Path) -> Result<Self> {
        let spec: EmbeddingSpec = crate::io::read_model_spec(dir, SPEC_FILE, "mad embed train")?;
        spec.network.validate().map_err(|e| MadError::BadFile {
            path: dir.join(SPEC_FILE),
            reason: e,
        })?;
        let mut net = Mlp::<f32>::new(
            &spec.network,
            &mut <mad_envs::Rng as rand::SeedableRng>::seed_from_u64(0),
        );
        load_weights(&dir.join(WEIGHTS_FILE), &mut net)?;
        Ok(Embedding::new(spec, &net))
    }

    /// Save `spec` and the network's weights into `dir` (created if needed).
    pub fn save(dir: &Path, spec: &EmbeddingSpec, net: &Mlp<f32>) -> Result<()> {
        crate::io::create_dir(dir)?;
        save_weights(&dir.join(WEIGHTS_FILE), net, None)?;
        crate::io::write_json(&dir.join(SPEC_FILE), spec)
    }

    /// Embedding dimension.
    pub fn dim(&self) -> usize {
        self.net.output_dim()
    }

    /// Encode `n` observations (row-major, `n × obs_dim`) into `n × dim` values.
    ///
    /// # Errors
    /// If the data is not a whole number of rows of `obs_dim`, or holds a non-finite value.
    pub fn encode(&mut self, observations: &[f32]) -> Result<Matrix<f32>> {
        let w = self.spec.obs_dim;
        if observations.len() % w != 0 {
            return Err(MadError::InvalidConfig(format!(
                "{} values are not whole observations of width {w}",
                observations.len()
            )));
        }
        if let Some(i) = observations.iter().position(|v| !v.is_finite()) {
            return Err(MadError::InvalidConfig(format!(
                "observation {} component {} is {} (must be finite)",
                i / w,
                i % w,
                observations[i]
            )));
        }
        let n = observations.len() / w;
        self.scratch.reshape(n, w);
        self.scratch.as_mut_slice().copy_from_slice(observations);
        normalize(&self.spec, self.scratch.as_mut_slice());
        Ok(self.net.forward(&self.scratch).clone())
    }

    /// d̂ between two embeddings.
    pub fn distance(&self, a: &[f32], b: &[f32]) -> f32 {
        self.spec.distance.distance(a, b)
    }
}

/// Apply the spec's input normalization in place to row-major observations.
pub fn normalize(spec: &EmbeddingSpec, x: &mut [f32]) {
    if spec.input_mean.is_empty() {
        return;
    }
    for row in x.chunks_mut(spec.obs_dim) {
        for ((v, m), s) in row.iter_mut().zip(&spec.input_mean).zip(&spec.input_std) {
            *v = (*v - m) / s;
        }
    }
}
