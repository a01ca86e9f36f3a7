//! # mad-testkit
//!
//! Test support shared by the engine's tests (`crates/nn/tests`) and the library's
//! (`crates/mad/tests`), so that neither copies the other's: readers of the PyTorch
//! reference set ([`reference`]), finite-difference checks ([`gradcheck`]), and an
//! allocation-counting allocator ([`alloc`]). It depends on `mad-nn` only, is a
//! dev-dependency only, and is never published.

pub mod alloc;
pub mod gradcheck;
pub mod reference;
