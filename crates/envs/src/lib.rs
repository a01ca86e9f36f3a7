//! # mad-envs
//!
//! Pure-Rust environments for goal-conditioned reinforcement learning, with Gymnasium's
//! semantics and no tensor code: the classic-control tasks of Steccanella & Jonsson (2022)
//! bit-faithful to Gymnasium/gym, the paper's 40×40 GridWorld and text-file grid maps, the
//! authors' 41×41 lattice GridWorld (`GridWorld-v1`), the KeyDoor domain of its Fig. 1, and
//! a kinematic Sawyer reach task.
//!
//! ```
//! use mad_envs::{make, Action, Env, Rng};
//! use rand::SeedableRng;
//!
//! let mut env = make("MountainCar-v0").unwrap();
//! let mut rng = Rng::seed_from_u64(0);
//! let obs = env.reset(&mut rng);
//! assert_eq!(obs.len(), 2);
//! let step = env.step(Action::Discrete(2));
//! assert_eq!(step.reward, -1.0);
//! assert!(!step.truncated);
//! ```
//!
//! * [`Env`]: `reset` from a caller's RNG, `step` → [`Step`], full state get/set.
//! * [`GoalEnv`]: goals, success tests and goal-conditioned rewards.
//! * [`TimeLimit`]: truncation as a wrapper; [`Discretized`]: discrete actions for boxes.
//! * [`EnvId`] / [`make`]: the registry; [`check_env`]: the env checker.

pub mod action_grid;
pub mod checker;
pub mod classic;
pub mod discretize;
pub mod env;
mod error;
pub mod grid;
pub mod grid_v1;
pub mod key_door;
pub mod oracle;
pub mod registry;
pub mod sawyer;
mod space;
pub mod stochastic_grid;
pub mod time_limit;

pub use action_grid::ActionGrid;
pub use checker::{check_env, CheckFailure};
pub use discretize::Discretized;
pub use env::{Env, EnvSpec, GoalEnv, Step};
pub use error::EnvError;
pub use grid::{GridMap, GridWorld};
pub use grid_v1::GridWorldV1;
pub use key_door::KeyDoor;
pub use registry::{make, EnvId, EnvOptions, GridLayout, RegisteredEnv, TrueMad};
pub use sawyer::SawyerReachXyz;
pub use space::{Action, Space, SpaceSample};
pub use stochastic_grid::{StochasticGrid, Teleporter};
pub use time_limit::TimeLimit;

/// The one RNG type of the project: ChaCha8, portable across versions and platforms.
pub type Rng = rand_chacha::ChaCha8Rng;
