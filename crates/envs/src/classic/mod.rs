//! The classic-control tasks of the paper, ported from Gymnasium 1.4 (and gym 0.20 for
//! Pendulum-v0) so that every step matches the reference to float rounding.
//!
//! All internal states are `f64` and observations are computed in `f64` and rounded to
//! `f32` last, as Gymnasium does. The conformance data in `conformance/classic_control`
//! checks each of them step by step (`tests/conformance.rs`).

pub mod acrobot;
pub mod cartpole;
pub mod mountain_car;
pub mod pendulum;

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
pub use mountain_car::MountainCar;
pub use pendulum::{Pendulum, PendulumVersion};
