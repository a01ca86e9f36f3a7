//! The machinery every trainer shares, so that no trainer copies it:
//!
//! * [`schedule`]: how long a run is, how often it logs and checkpoints, how many threads;
//! * [`output`]: the run directory, which a new run never silently reuses;
//! * [`checkpoint`]: checkpoints over *named* networks, optimizers and buffers, the loop
//!   state with its named RNGs, and the one resume check;
//! * [`metrics`]: typed metrics rows written as CSV, truncated on resume.
//!
//! A trainer's loop stays its own (STYLE.md: an algorithm reads top to bottom); these are
//! the stable pieces it calls.

pub mod checkpoint;
pub mod metrics;
pub mod output;
pub mod schedule;

pub use checkpoint::{Checkpoint, LoopState, SavedCheckpoint};
pub use metrics::{MetricsLog, MetricsRow};
pub use output::{Existing, RunDir};
pub use schedule::Schedule;
