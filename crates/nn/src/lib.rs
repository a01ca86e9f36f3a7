//! # mad-nn
//!
//! The neural-network engine of `mad`: dense MLPs with explicit batched forward and
//! backward passes, generic losses, Adam/AdamW, gradient clipping, Polyak updates, data
//! parallelism, and safetensors serialization — the only crate that knows how tensors are
//! stored. It knows nothing of MAD, pairs or reinforcement learning: those losses live with
//! the code that defines them (`mad::embedding`, `mad::agents`).
//!
//! Small dense networks (the paper's are 128 units wide, batches up to ~1024) spend most
//! of a framework's time in per-operation overhead; here a training step is a handful of
//! GEMM calls (the `gemm` crate, with AVX-512/AVX2 kernels chosen at run time) and fused
//! elementwise passes over preallocated workspaces.
//!
//! Everything is generic over [`Scalar`] (`f32` for training, `f64` for reference checks
//! against PyTorch at 1e-10).
//!
//! ```
//! use mad_nn::{Activation, Init, Matrix, Mlp, MlpConfig};
//! use rand::SeedableRng;
//!
//! let config = MlpConfig {
//!     sizes: vec![4, 128, 128, 64],
//!     hidden_activation: Activation::Selu,
//!     output_activation: Activation::Identity,
//!     bias: true,
//!     init: Init::LecunNormal,
//!     name_prefix: String::new(),
//! };
//! let mut rng = mad_nn::Rng::seed_from_u64(0);
//! let mut phi = Mlp::<f32>::new(&config, &mut rng);
//! let z = phi.forward(&Matrix::zeros(8, 4));
//! assert_eq!((z.rows(), z.cols()), (8, 64));
//! ```

pub mod activation;
pub mod branch;
pub mod error;
pub mod frozen;
pub mod loss;
pub mod matrix;
pub mod mlp;
pub mod optim;
pub mod parallel;
pub mod param;
pub mod scalar;
pub mod tensor_file;

pub use activation::Activation;
pub use branch::{BranchNet, BranchNetConfig};
pub use error::NnError;
pub use frozen::{FrozenBranchNet, FrozenMlp};
pub use matrix::Matrix;
pub use mlp::{InputGrad, Mlp, MlpConfig};
pub use optim::{clip_grad_norm, polyak_update, soft_update, Adam, AdamConfig, AdamKind};
pub use parallel::{split_even, DataParallel};
pub use param::{Init, LinearPart, ParamGroup, Parameters, TensorLayout};
pub use scalar::Scalar;

/// The RNG every initializer takes: ChaCha8, portable across platforms and versions.
pub type Rng = rand_chacha::ChaCha8Rng;
