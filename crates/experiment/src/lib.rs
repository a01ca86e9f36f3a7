//! # mad-experiment
//!
//! The experiment layer of the `mad` toolkit, above the library: what needs a clock,
//! process control and locks (staging directories, attempts held by a live process, run
//! times, SLURM job arrays) lives here, so `mad` itself keeps none.
//!
//! Experiments as data: a sweep is a [`manifest::Manifest`] — a deterministic list of
//! runs (index → full typed task and output directory) stored as `DIR/manifest.jsonl` —
//! and executors that run its entries by index, idempotently.
//!
//! * [`manifest`]: the list, its stages (dependencies point to earlier stages), the file.
//! * [`execute`]: [`execute::run_one`] (staging directory, done marker, one rename: a
//!   finished run is never redone, a killed one starts over, a stopped one continues from
//!   its checkpoint), status, aggregation, and
//!   the scheduling rule a local executor follows.
//! * [`slurm`]: the sbatch job arrays (one per stage) and the aggregation job.
//! * [`suite`]: manifests of whole experiments (the smoke chain, the paper).
//! * [`paper`]: the paper's Table 1, Fig. 3 and Fig. 4 as one manifest, and its report.
//! * [`stats`]: moving averages, mean ± std bands, IQM with percentile-bootstrap CIs, the
//!   exact paired sign-flip test.
//! * [`task`]: what a run of the paper's chain is (collect, φ, ρ, GCSL, agents, eval),
//!   each calling the library directly.
//!
//! The executors are generic over the run type ([`execute::Job`]); [`task::Task`] is the
//! one the toolkit's sweeps use.

pub mod execute;
pub mod manifest;
pub mod paper;
pub mod slurm;
pub mod stats;
pub mod suite;
pub mod task;

pub use execute::{run_one, Job, Outcome, RunState};
pub use manifest::{Manifest, ManifestBuilder, RunEntry, RunId};
pub use task::Task;
