//! # mad
//!
//! The library of the `mad` toolkit: Minimum Action Distance (MAD) state representations
//! for goal-conditioned RL, after Steccanella & Jonsson, *State Representation Learning for
//! Goal-Conditioned Reinforcement Learning* (ECML-PKDD 2022, arXiv 2205.01965).
//!
//! This crate grows module by module (datasets, the nn engine, the embedding, latent
//! dynamics and the planner); today it holds the seeding helpers every later module uses.

pub mod seed;

pub use mad_envs as envs;
