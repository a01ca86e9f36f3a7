//! The MAD state embedding φ: S → R^d (Steccanella & Jonsson 2022, Secs. "State
//! Representation Learning" and "Learning a State Embedding").
//!
//! The Minimum Action Distance d(s, s′) is the least number of actions from s to s′. In a
//! reward-free trajectory, states `j − i` steps apart bound it from above, so φ is trained
//! so that ‖φ(s_i) − φ(s_j)‖ stays below those bounds and as close to them as it can:
//! eq. (relaxed_pf), `Σ (1/d²)(d̂ − d)² + c Σ (1/d²) max(0, d̂ − d)²` over pairs drawn by
//! prioritized replay ([`crate::data::pair_sampler`]), `d̂ = ‖φ(s) − φ(s′)‖₁`.
//!
//! * [`distance`]: the distance head D(φ(s), φ(g)) (L1, the paper's; L2; p-norms; the
//!   quasimetrics IQE, MRN and the MAD authors' 2025 d_simple);
//! * [`encoding`]: the input layer before φ (raw, or random Fourier features);
//! * [`loss`]: the paper's objective and the violation that prioritizes pairs;
//! * [`objective`]: what φ is trained to minimise, one module each (the paper's, QRL's,
//!   TD, contrastive, and the authors' 2025 MadDist and TDMadDist);
//! * [`train`]: the training loop with checkpoints and exact resume;
//! * [`eval`]: distance-quality figures against the exact MAD of [`mad_envs::oracle`].
//!
//! The pairs themselves ([`crate::data::pairs`]) and their prioritized replay
//! ([`crate::data::pair_sampler`]) are data machinery, shared with GCSL's relabelling.
//!
//! Departures from the paper are listed in `docs/deviations.md` and at each spot.

pub mod distance;
pub mod encoding;
pub mod eval;
pub mod loss;
pub mod objective;
pub mod train;

use crate::data::pair_sampler::SamplerConfig;
use crate::error::{MadError, Result};
use crate::fingerprint::{Fingerprint, Hasher};
use crate::nn::{Activation, AdamConfig, AdamKind, FrozenMlp, Init, Matrix, Mlp, MlpConfig};
use crate::run::Schedule;
pub use distance::Distance;
pub use encoding::{FourierFeatures, InputEncoding};
use loss::Reduction;
use objective::maddist::MadDistConfig;
use objective::td_maddist::TdMadDistConfig;
pub use objective::Objective;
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
    /// The input layer before φ (paper: the raw observation; files without it read as that).
    #[serde(default)]
    pub input_encoding: InputEncoding,
    /// The distance head d̂ (paper: L1).
    pub distance: Distance,
    /// What φ is trained to minimise (paper: eq. relaxed_pf; files without it read as that).
    #[serde(default)]
    pub objective: Objective,
    /// Weight c of the upper-bound penalty (paper: 1).
    pub penalty_weight: f64,
    /// Only pairs with d ≤ window (`None`: all pairs).
    pub window: Option<usize>,
    /// Pair sampling (paper: prioritized, α = 0.6, ε = 0.1).
    pub sampler: SamplerConfig,
    /// Optimizer (paper: AdamW, lr 5e-4).
    pub optimizer: AdamConfig,
    /// Clip the global gradient norm to this before each optimizer step, as PyTorch's
    /// `clip_grad_norm_` (paper: none; the MAD authors' 2025 code: 5). Files without it
    /// read as none, and none is not written, so older runs' files stay as they were.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_grad_norm: Option<f64>,
    /// Multiply φ's output by one learned scalar, from 1, trained with φ and saved with
    /// the model (the MAD authors' 2025 encoder's `out_alpha`; paper: none). Files without
    /// it read as off, and off is not written.
    #[serde(default, skip_serializing_if = "is_false")]
    pub learned_output_scale: bool,
    /// Mean (ours) or sum (the authors' code) over the batch.
    pub reduction: Reduction,
    /// Pairs per step (paper: 512).
    pub batch_size: usize,
    /// Steps (paper: 100 000), logging, checkpoints, threads.
    pub schedule: Schedule,
}

/// `skip_serializing_if` for a setting that is off by default.
fn is_false(b: &bool) -> bool {
    !*b
}

/// Named settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The paper's recipe: 128-128 SELU → 64, L1, c = 1, PER, AdamW 5e-4, batch 512, 100 000 steps.
    Paper,
    /// The same recipe, 3 000 steps of 256 pairs: for the demo and tests.
    Quick,
    /// The best combination measured on identical data (issue 13; the table in the
    /// README): the paper's φ, optimizer and steps, trained by QRL's objective (ε = 0.05)
    /// on 64 random Fourier features of the raw observation (σ = 0.1 cycles per unit,
    /// tuned on grid cells), L1 head, with 256 transitions per step (half the paper's 512
    /// pairs: the same figures on the grid maps, and 100 000 steps in less time than the
    /// paper preset, whose first layer reads 2 inputs where this one reads 128).
    Best,
    /// The authors' code (`Problem_formulation/Models.py`, `train_repr.py`): the paper's
    /// sizes, pairs, sampler and steps, with no bias in any layer (so φ(0) = 0),
    /// Kaiming-normal SELU weights and a linear gain on the output layer, raw input,
    /// AdamW without weight decay and with amsgrad, and the loss summed over the batch.
    Authors,
    /// The MAD authors' 2025 MadDist (Steccanella et al., arXiv 2506.09276;
    /// `Runs/configs/dist_mad.py`, `Models/DistModels.py`): 512-512-256-128 SELU → 512 with
    /// LeCun-normal weights, zero biases and a learned output scale, standardised inputs,
    /// their d_simple head, the MadDist objective (256 fit + 256 push + 1024 bound pairs
    /// a step, summed), AdamW lr 1e-4, ε 1e-10, no weight decay, gradients clipped to norm
    /// 5, 200 000 steps.
    #[serde(rename = "maddist")]
    MadDist,
    /// The same network, head and optimizer trained by their TDMadDist
    /// (`Runs/configs/dist_tdmad.py`): target network τ 0.05, 256 triplets + 256 random
    /// goals + 1024 bound pairs a step, 20 000 steps.
    #[serde(rename = "td_maddist")]
    TdMadDist,
}

crate::named!(Preset, "embedding preset", {
    Paper => "paper": "the paper's recipe: 100 000 steps of 512 pairs",
    Quick => "quick": "3 000 steps of 256 pairs, for the demo and tests",
    Best => "best": "QRL's objective on Fourier features, the paper's φ, 100 000 steps (the README's ablation)",
    Authors => "authors": "the authors' code: no biases, their init, AdamW with amsgrad, the loss summed",
    MadDist => "maddist": "the MAD authors' 2025 MadDist: their 512-wide φ, d_simple head and loss, 200 000 steps",
    TdMadDist => "td-maddist": "the MAD authors' 2025 TDMadDist: their 512-wide φ, d_simple head and TD loss, 20 000 steps",
});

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
            input_encoding: InputEncoding::Raw,
            distance: Distance::L1,
            objective: Objective::Paper,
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
            max_grad_norm: None,
            learned_output_scale: false,
            reduction: Reduction::Mean,
            batch_size: 512,
            schedule: Schedule {
                steps: 100_000,
                log_every: 100,
                checkpoint_every: Some(10_000),
                threads: 2,
            },
        };
        // The MAD authors' 2025 encoder and optimizer (`Models/DistModels.py` `Encoder`,
        // `Runs/configs/dist_mad.py`): their running input statistics become the
        // dataset's (`standardize`), their uniform output-layer init of variance 1/fan_in
        // LeCun's normal one of the same variance.
        let maddist = MadDistConfig::default();
        let authors_2025 = EmbeddingConfig {
            hidden: vec![512, 512, 256, 128],
            embedding_dim: 512,
            activation: Activation::Selu,
            bias: true,
            init: Init::LecunNormal,
            input_normalization: InputNormalization::Standardize,
            input_encoding: InputEncoding::Raw,
            distance: Distance::simple_default(),
            objective: Objective::MadDist(maddist),
            optimizer: AdamConfig {
                kind: AdamKind::AdamW,
                lr: 1e-4,
                betas: (0.9, 0.999),
                eps: 1e-10,
                weight_decay: 0.0,
                amsgrad: false,
            },
            max_grad_norm: Some(5.0),
            learned_output_scale: true,
            reduction: Reduction::Sum,
            batch_size: maddist.pairs_per_step(),
            schedule: Schedule {
                steps: 200_000,
                log_every: 100,
                checkpoint_every: Some(10_000),
                threads: 2,
            },
            ..paper.clone()
        };
        match preset {
            Preset::Paper => paper,
            Preset::Authors => EmbeddingConfig {
                bias: false,
                init: Init::KaimingSeluLinearOutput,
                input_normalization: InputNormalization::None,
                optimizer: AdamConfig {
                    weight_decay: 0.0,
                    amsgrad: true,
                    ..paper.optimizer
                },
                reduction: Reduction::Sum,
                ..paper
            },
            Preset::Best => EmbeddingConfig {
                objective: Objective::Qrl(objective::qrl::QrlConfig::default()),
                batch_size: 256,
                input_encoding: InputEncoding::Fourier {
                    features: encoding::best_features(),
                    scale: encoding::best_scale(),
                },
                ..paper
            },
            Preset::MadDist => authors_2025,
            Preset::TdMadDist => {
                let td = TdMadDistConfig::default();
                EmbeddingConfig {
                    objective: Objective::TdMadDist(td),
                    batch_size: td.pairs_per_step(),
                    schedule: Schedule {
                        steps: 20_000,
                        ..authors_2025.schedule
                    },
                    ..authors_2025
                }
            }
            Preset::Quick => EmbeddingConfig {
                batch_size: 256,
                schedule: Schedule {
                    steps: 3_000,
                    log_every: 50,
                    checkpoint_every: Some(1_000),
                    threads: 2,
                },
                ..paper
            },
        }
    }

    /// The settings of `preset` with `overrides` over them, checked; an invalid setting is
    /// named by the override that gave it ([`crate::settings::resolve`]).
    pub fn resolve(preset: Preset, overrides: &crate::settings::Overrides) -> Result<Self> {
        crate::settings::resolve(&Self::preset(preset), overrides, Self::validate)
    }

    /// Check every setting, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        crate::limits::check_widths("hidden", &self.hidden, true)?;
        crate::limits::check_size(
            "embedding_dim",
            self.embedding_dim,
            crate::limits::MAX_WIDTH,
        )?;
        self.distance.validate(self.embedding_dim)?;
        self.objective.validate()?;
        self.input_encoding.validate()?;
        if !(self.penalty_weight.is_finite() && self.penalty_weight >= 0.0) {
            return Err(MadError::setting(
                "penalty_weight",
                format!("must be ≥ 0, got {}", self.penalty_weight),
            ));
        }
        if self.window.is_some() && !matches!(self.objective, Objective::Paper) {
            return Err(MadError::setting(
                "window",
                format!(
                    "limits the paper objective's trajectory pairs; the {} objective does not use it (leave window out)",
                    self.objective.name()
                ),
            ));
        }
        if self.window == Some(0) {
            return Err(MadError::setting(
                "window",
                "must be at least 1 (pairs with d = 0 carry no signal)",
            ));
        }
        if let Some(pairs) = self.objective.pairs_per_step() {
            let name = self.objective.name();
            if self.reduction != Reduction::Sum {
                return Err(MadError::setting(
                    "reduction",
                    format!(
                        "the {name} objective weights and averages its terms itself; it runs under `sum`"
                    ),
                ));
            }
            if self.batch_size != pairs {
                return Err(MadError::setting(
                    "batch_size",
                    format!(
                        "the {name} objective draws {pairs} pairs a step (the sum of its sub-batches); set batch_size to {pairs}, got {}",
                        self.batch_size
                    ),
                ));
            }
        }
        if let Some(v) = self.max_grad_norm {
            if !(v.is_finite() && v > 0.0) {
                return Err(MadError::setting(
                    "max_grad_norm",
                    format!("must be > 0 (or left out: no clipping), got {v}"),
                ));
            }
        }
        self.schedule.validate_training()?;
        self.schedule
            .validate_batch("batch_size", self.batch_size)?;
        self.sampler.validate()?;
        self.optimizer
            .validate()
            .map_err(|e| MadError::from_nn("optimizer", e))
    }

    /// The network φ for observations of width `obs_dim` (its input is the encoding's width).
    pub fn network(&self, obs_dim: usize) -> MlpConfig {
        let input = match self.input_encoding {
            InputEncoding::Raw => obs_dim,
            InputEncoding::Fourier { features, .. } => 2 * features,
        };
        let mut sizes = vec![input];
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
    /// The distance head of d̂.
    pub distance: Distance,
    /// Per-dimension input offset (subtracted), or empty.
    pub input_mean: Vec<f32>,
    /// Per-dimension input scale (divided by), or empty.
    pub input_std: Vec<f32>,
    /// The drawn Fourier features applied after normalization, if any (absent: raw inputs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_encoding: Option<FourierFeatures>,
    /// The learned scalar multiplying the network's output (`learned_output_scale`);
    /// absent: none (model directories from before it existed read as that).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_scale: Option<f32>,
    /// Steps trained.
    pub steps: usize,
}

impl EmbeddingSpec {
    /// Check that the spec describes one usable network, naming the field that does not.
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.network
            .validate()
            .map_err(|e| format!("network: {e}"))?;
        let sizes = &self.network.sizes;
        if let Some(ff) = &self.input_encoding {
            ff.validate(self.obs_dim)?;
            if sizes[0] != ff.width() {
                return Err(format!(
                    "input_encoding has {} features (an input of {}) but the network's input width (network.sizes[0]) is {}",
                    ff.features,
                    ff.width(),
                    sizes[0]
                ));
            }
        } else if sizes[0] != self.obs_dim {
            return Err(format!(
                "obs_dim is {} but the network's input width (network.sizes[0]) is {}",
                self.obs_dim, sizes[0]
            ));
        }
        let dim = *sizes.last().expect("validated: at least two sizes");
        self.distance
            .validate(dim)
            .map_err(|e| format!("distance: {e}"))?;
        for (name, v) in [
            ("input_mean", &self.input_mean),
            ("input_std", &self.input_std),
        ] {
            if !(v.is_empty() || v.len() == self.obs_dim) {
                return Err(format!(
                    "{name} has {} values; it must be empty or have obs_dim = {}",
                    v.len(),
                    self.obs_dim
                ));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(format!("{name}[{i}] is not finite"));
            }
        }
        if self.input_mean.len() != self.input_std.len() {
            return Err("input_mean and input_std must both be empty or both be given".into());
        }
        if let Some(i) = self.input_std.iter().position(|&x| x <= 0.0) {
            return Err(format!("input_std[{i}] must be positive"));
        }
        if let Some(s) = self.output_scale {
            if !s.is_finite() {
                return Err(format!("output_scale is {s} (must be finite)"));
            }
        }
        Ok(())
    }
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
    fingerprint: Fingerprint,
    net: FrozenMlp<f32>,
    scratch: Matrix<f32>,
    features: Vec<f32>,
}

impl Embedding {
    /// Wrap a trained network.
    pub fn new(spec: EmbeddingSpec, net: &Mlp<f32>) -> Self {
        Embedding {
            fingerprint: fingerprint(&spec, net),
            spec,
            net: net.freeze(),
            scratch: Matrix::default(),
            features: Vec::new(),
        }
    }

    /// Load a model directory written by training, checking that its spec and weights
    /// describe one network (an edited or truncated file is an error, never a panic).
    pub fn load(dir: &Path) -> Result<Self> {
        let path = dir.join(SPEC_FILE);
        let spec: EmbeddingSpec = crate::io::read_model_spec(dir, SPEC_FILE, "embedding")?;
        spec.validate()
            .map_err(|reason| MadError::bad_file(&path, reason))?;
        let net = crate::io::load_network(
            &dir.join(WEIGHTS_FILE),
            &spec.network.tensor_shapes(),
            || {
                Mlp::<f32>::new(
                    &spec.network,
                    &mut <mad_envs::Rng as rand::SeedableRng>::seed_from_u64(0),
                )
            },
        )?;
        Ok(Embedding::new(spec, &net))
    }

    /// Save `spec` and the network's weights into `dir` (created if needed); the spec is
    /// written last, so a directory with a spec has its weights.
    pub fn save(dir: &Path, spec: &EmbeddingSpec, net: &Mlp<f32>) -> Result<()> {
        crate::io::create_dir(dir)?;
        crate::io::save_weights(&dir.join(WEIGHTS_FILE), net)?;
        crate::io::write_json(&dir.join(SPEC_FILE), spec)
    }

    /// φ's content fingerprint: its spec and its weights, the same for the φ a training
    /// run returns and for that φ loaded from its directory. ρ records the φ it was
    /// trained on by it ([`crate::dynamics::DynamicsSpec::embedding`]).
    pub fn fingerprint(&self) -> Fingerprint {
        self.fingerprint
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
            return Err(MadError::Shape {
                what: "observations".into(),
                expected: format!("whole rows of width {w} (the embedding's obs_dim)"),
                found: format!("{} values", observations.len()),
            });
        }
        if let Some(i) = observations.iter().position(|v| !v.is_finite()) {
            return Err(MadError::input(
                format!("observation {} component {}", i / w, i % w),
                format!("is {} (must be finite)", observations[i]),
            ));
        }
        let n = observations.len() / w;
        let dim = self.spec.network.sizes.last().copied().unwrap_or(0);
        let mut out = Matrix::zeros(n, dim);
        // A block of rows at a time, so the network's activations stay one block's size
        // however many observations there are.
        for (k, block) in observations.chunks(ENCODE_BLOCK * w).enumerate() {
            let rows = block.len() / w;
            self.scratch.reshape(rows, w);
            self.scratch.as_mut_slice().copy_from_slice(block);
            normalize(&self.spec, self.scratch.as_mut_slice());
            if let Some(ff) = &self.spec.input_encoding {
                ff.encode(self.scratch.as_slice(), w, &mut self.features);
                self.scratch.reshape(rows, ff.width());
                self.scratch.as_mut_slice().copy_from_slice(&self.features);
            }
            let z = self.net.forward(&self.scratch);
            let start = k * ENCODE_BLOCK * dim;
            let codes = &mut out.as_mut_slice()[start..start + z.as_slice().len()];
            codes.copy_from_slice(z.as_slice());
            if let Some(s) = self.spec.output_scale {
                codes.iter_mut().for_each(|v| *v *= s);
            }
            if let Some(i) = codes.iter().position(|v| !v.is_finite()) {
                let row = k * ENCODE_BLOCK + i / dim.max(1);
                return Err(MadError::input(
                    format!("observation {row}"),
                    format!(
                        "makes φ's output non-finite ({}): its values lie far outside the data φ was trained on ({:?}…)",
                        codes[i],
                        &observations[row * w..(row * w + w).min(row * w + 4)]
                    ),
                ));
            }
        }
        Ok(out)
    }

    /// d̂ from the code `from` to the code `to` (the head's order of travel).
    pub fn distance(&self, from: &[f32], to: &[f32]) -> f32 {
        self.spec.distance.forward(from, to)
    }
}

/// The rows [`Embedding::encode`] runs through φ at once: its activations (a few hundred
/// floats a row) stay this size whatever the input's.
pub const ENCODE_BLOCK: usize = 1 << 14;

/// The fingerprint of φ: its spec as JSON, then each weight buffer's `f32`s in the
/// network's order (PyTorch's names and layout, as saved).
fn fingerprint(spec: &EmbeddingSpec, net: &Mlp<f32>) -> Fingerprint {
    use mad_nn::Parameters as _;
    // A spec of numbers, strings and tagged choices always serializes.
    let text = serde_json::to_vec(spec).expect("an embedding spec serializes");
    let mut h = Hasher::new();
    h.part("embedding.json", &text);
    for buffer in net.param_buffers() {
        h.f32s("weights", buffer);
    }
    h.finish()
}

/// φ's inputs for row-major observations: normalized, then encoded as the spec says.
pub fn network_inputs(spec: &EmbeddingSpec, observations: &[f32]) -> Vec<f32> {
    let mut x = observations.to_vec();
    normalize(spec, &mut x);
    match &spec.input_encoding {
        None => x,
        Some(ff) => {
            let mut out = Vec::new();
            ff.encode(&x, spec.obs_dim, &mut out);
            out
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_config_from_before_objectives_reads_as_the_paper() {
        let mut value = serde_json::to_value(EmbeddingConfig::preset(Preset::Paper)).unwrap();
        value.as_object_mut().unwrap().remove("objective");
        let old: EmbeddingConfig = serde_json::from_value(value).unwrap();
        assert_eq!(old, EmbeddingConfig::preset(Preset::Paper));
        assert_eq!(old.objective, Objective::Paper);
    }

    #[test]
    fn the_best_preset_is_the_paper_network_trained_by_qrl_on_fourier_features() {
        let best = EmbeddingConfig::preset(Preset::Best);
        let paper = EmbeddingConfig::preset(Preset::Paper);
        best.validate().unwrap();
        assert!(matches!(best.objective, Objective::Qrl(q) if q.tolerance == 0.05));
        assert_eq!(best.network(2).sizes, vec![128, 128, 128, 64]);
        assert_eq!(
            (best.schedule, best.optimizer, best.distance),
            (paper.schedule, paper.optimizer, paper.distance)
        );
        assert_eq!(best.batch_size, 256);
    }
}
