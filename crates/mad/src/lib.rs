//! # mad
//!
//! The library of the `mad` toolkit: Minimum Action Distance (MAD) state representations
//! for goal-conditioned RL, after Steccanella & Jonsson, *State Representation Learning for
//! Goal-Conditioned Reinforcement Learning* (ECML-PKDD 2022, arXiv 2205.01965).
//!
//! * [`data`]: offline trajectory datasets (collection, the `.npz` format, OGBench import, statistics).
//! * [`embedding`]: the MAD embedding φ — pairs, prioritized replay, training, ground-truth evaluation.
//! * [`dynamics`]: the latent transition model ρ(φ(s), a) ≈ φ(s′).
//! * [`goal_eval`]: the paper's goal-reaching protocol (episodes, success, final distance).
//! * [`nn`]: the dense-network engine (MLPs, losses, Adam/AdamW, safetensors).
//! * [`planner`]: Plan-Dist, model-predictive control in latent space (Algorithm 1).
//! * [`seed`]: one master seed split into named RNG streams.
//! * [`checkpoint`]: trainer checkpoints and exact resume.
//! * [`io`]: atomic file writes.

pub mod checkpoint;
pub mod data;
pub mod dynamics;
pub mod embedding;
pub mod error;
pub mod goal_eval;
pub mod io;
pub mod nn;
pub mod planner;
pub mod seed;

pub use error::{MadError, Result};
pub use mad_envs as envs;
