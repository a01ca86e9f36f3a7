//! Input encodings of the observation before φ's first layer.
//!
//! An MLP on raw cell coordinates learns smooth functions first (spectral bias), so
//! folding space around a maze's walls is slow for it. Random Fourier features (Tancik et
//! al., NeurIPS 2020, "Fourier Features Let Networks Learn High Frequency Functions in Low
//! Dimensional Domains", Sec. 4 and eq. 5, Gaussian mapping) give the first layer
//! `γ(x) = [cos(2π B x), sin(2π B x)]`, `B ∈ R^{m×n}` with entries drawn from N(0, σ²),
//! σ the `scale` setting (larger σ: higher frequencies). The drawn `B` is saved in the
//! embedding's spec, so a loaded model encodes exactly as the trained one did.
//!
//! The features apply after the spec's input normalization.

use crate::error::{MadError, Result};
use mad_envs::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// How observations enter φ.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum InputEncoding {
    /// The (normalized) observation itself (the paper).
    #[default]
    Raw,
    /// Gaussian random Fourier features (Tancik et al. 2020).
    /// A field left out takes the `best` preset's value (64 frequencies, σ = 0.1).
    Fourier {
        /// Number m of frequencies; φ's input is 2m wide.
        #[serde(default = "best_features")]
        features: usize,
        /// Standard deviation σ of the frequencies, in cycles per unit of (normalized)
        /// input.
        #[serde(default = "best_scale")]
        scale: f64,
    },
}

/// The `best` preset's frequencies (`embedding::Preset::Best`, the README's ablation).
pub(crate) fn best_features() -> usize {
    64
}
/// The `best` preset's σ.
pub(crate) fn best_scale() -> f64 {
    0.1
}

impl InputEncoding {
    /// Check the settings, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        if let InputEncoding::Fourier { features, scale } = *self {
            // Each feature is two of the network's inputs (its cosine and sine).
            crate::limits::check_size(
                "input_encoding.features",
                features,
                crate::limits::MAX_WIDTH / 2,
            )?;
            if !(scale.is_finite() && scale > 0.0) {
                return Err(MadError::setting(
                    "input_encoding.scale",
                    format!("must be > 0, got {scale}"),
                ));
            }
        }
        Ok(())
    }

    /// The frozen features for observations of width `obs_dim` (`None` for raw inputs),
    /// frequencies drawn from `rng`.
    pub fn draw(&self, obs_dim: usize, rng: &mut Rng) -> Option<FourierFeatures> {
        match *self {
            InputEncoding::Raw => None,
            InputEncoding::Fourier { features, scale } => {
                let normal = Normal::new(0.0, scale).expect("validated: scale > 0");
                let frequencies = (0..features * obs_dim)
                    .map(|_| normal.sample(rng) as f32)
                    .collect();
                Some(FourierFeatures {
                    features,
                    scale,
                    frequencies,
                })
            }
        }
    }
}

/// Drawn Fourier features, saved in the embedding's spec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FourierFeatures {
    /// Number m of frequencies.
    pub features: usize,
    /// σ they were drawn with (for the record).
    pub scale: f64,
    /// `B`, row-major `m × obs_dim`.
    pub frequencies: Vec<f32>,
}

impl FourierFeatures {
    /// Width of the encoded input, 2m.
    pub fn width(&self) -> usize {
        2 * self.features
    }

    /// Check that `B` fits observations of width `obs_dim`.
    pub fn validate(&self, obs_dim: usize) -> std::result::Result<(), String> {
        if self.features == 0 || self.frequencies.len() != self.features * obs_dim {
            return Err(format!(
                "input_encoding.frequencies has {} values; {} features of obs_dim {obs_dim} need {}",
                self.frequencies.len(),
                self.features,
                self.features * obs_dim
            ));
        }
        if let Some(i) = self.frequencies.iter().position(|v| !v.is_finite()) {
            return Err(format!("input_encoding.frequencies[{i}] is not finite"));
        }
        Ok(())
    }

    /// Encode row-major observations of width `obs_dim` into `out` (rows of 2m:
    /// cosines, then sines).
    pub fn encode(&self, x: &[f32], obs_dim: usize, out: &mut Vec<f32>) {
        let m = self.features;
        out.clear();
        out.reserve(x.len() / obs_dim * 2 * m);
        let tau = std::f32::consts::TAU;
        for row in x.chunks(obs_dim) {
            let start = out.len();
            out.resize(start + 2 * m, 0.0);
            let (cos, sin) = out[start..].split_at_mut(m);
            for (k, b) in self.frequencies.chunks(obs_dim).enumerate() {
                let phase = tau * b.iter().zip(row).map(|(w, v)| w * v).sum::<f32>();
                cos[k] = phase.cos();
                sin[k] = phase.sin();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn features_are_unit_circle_points_of_the_drawn_phases() {
        let enc = InputEncoding::Fourier {
            features: 4,
            scale: 0.5,
        };
        let ff = enc.draw(2, &mut Rng::seed_from_u64(0)).unwrap();
        assert_eq!(ff.width(), 8);
        assert!(ff.validate(2).is_ok() && ff.validate(3).is_err());
        let mut out = Vec::new();
        ff.encode(&[0.0, 0.0, 1.0, -2.0], 2, &mut out);
        assert_eq!(out.len(), 16);
        // The origin has phase 0 everywhere.
        assert_eq!(&out[..8], &[1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        for k in 0..4 {
            let (c, s) = (out[8 + k], out[12 + k]);
            assert!((c * c + s * s - 1.0).abs() < 1e-5);
            let b = &ff.frequencies[2 * k..2 * k + 2];
            let phase = std::f32::consts::TAU * (b[0] - 2.0 * b[1]);
            assert!((c - phase.cos()).abs() < 1e-5);
        }
        assert!(InputEncoding::Raw
            .draw(2, &mut Rng::seed_from_u64(0))
            .is_none());
    }
}
