//! # mad
//!
//! The library of the `mad` toolkit: Minimum Action Distance (MAD) state representations
//! for goal-conditioned RL, after Steccanella & Jonsson, *State Representation Learning for
//! Goal-Conditioned Reinforcement Learning* (ECML-PKDD 2022, arXiv 2205.01965).
//!
//! * [`chain`]: the paper's chain once — collect → φ → ρ → Plan-Dist, its stages and their outputs named.
//! * [`data`]: offline trajectory datasets (collection, the `.npz` format, OGBench import, statistics).
//! * [`embedding`]: the MAD embedding φ — pairs, prioritized replay, training, ground-truth evaluation.
//! * [`dynamics`]: the latent transition model ρ(φ(s), a) ≈ φ(s′).
//! * [`policy`]: the one goal-conditioned policy interface and episode loop.
//! * [`policy_spec`]: the one policy grammar (`random`, `plan-dist:PHI,RHO`, `gcsl:DIR`, ...), naming and loading trained policies.
//! * [`eval`]: the paper's goal-reaching protocol over named policies (success, final distance).
//! * [`nn`]: the dense-network engine, the `mad-nn` crate (MLPs, losses, Adam/AdamW, safetensors).
//! * [`agents`]: learning agents and their TD machinery.
//! * [`planner`]: Plan-Dist, model-predictive control in latent space (Algorithm 1).
//! * [`seed`]: one master seed split into named RNG streams.
//! * [`order_stats`]: the median and quantiles of a sample.
//! * [`run`]: what every trainer shares: schedule, run directory, checkpoints, metrics.
//! * [`settings`]: named settings (presets, planners) and the one precedence of preset, file and flags.
//! * [`io`]: atomic file writes.
//! * [`fingerprint`]: stable content hashes of datasets and models, so that a model is never combined with, or resumed on, the wrong input.
//!
//! Collect reward-free trajectories, train φ on them, and measure a distance:
//!
//! ```
//! use mad::data::collect::{collect, CollectConfig};
//! use mad::embedding::{train::train, EmbeddingConfig, Preset};
//! use mad::envs::{Env, EnvId};
//! use mad::policy::RandomPolicy;
//! use mad::run::RunDir;
//!
//! let mut env = EnvId::KeyDoorV0.make()?;
//! let mut policy = RandomPolicy::new(env.spec().action_space.clone());
//! let config = CollectConfig { n_episodes: 10, max_steps: Some(50), seed: 0 };
//! let data = collect(&mut env, "KeyDoor-v0", &mut policy, config, |_, _| {})?;
//!
//! let mut settings = EmbeddingConfig::preset(Preset::Quick);
//! settings.schedule.steps = 50;
//! let dir = std::env::temp_dir().join(format!("mad-doc-{}", std::process::id()));
//! # let _ = std::fs::remove_dir_all(&dir);
//! let mut phi = train(&data, &settings, 0, RunDir::fresh(&dir)?, |_| {})?.embedding;
//! let z = phi.encode(&[1.0, 1.0, 0.0, 2.0, 1.0, 0.0])?; // two KeyDoor observations
//! let d = phi.distance(z.row(0), z.row(1));
//! assert!(d.is_finite() && d >= 0.0);
//! # std::fs::remove_dir_all(&dir).ok();
//! # Ok::<(), mad::MadError>(())
//! ```

pub mod agents;
pub mod chain;
pub mod data;
pub mod dynamics;
pub mod embedding;
pub mod error;
pub mod eval;
pub mod fingerprint;
pub mod io;
pub mod limits;
pub mod order_stats;
pub mod planner;
pub mod policy;
pub mod policy_spec;
pub mod run;
pub mod seed;
pub mod settings;

pub use error::{MadError, Result};
pub use mad_envs as envs;
pub use mad_nn as nn;
