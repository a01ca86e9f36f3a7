//! The machinery every trainer shares, so that no trainer copies it:
//!
//! * [`schedule`]: how long a run is, how often it logs and checkpoints, how many threads;
//! * [`output`]: the run directory, which a new run never silently reuses, and which one
//!   run at a time holds ([`lock`]);
//! * [`checkpoint`]: checkpoints over *named* networks, optimizers and buffers, the loop
//!   state with its named RNGs, and the one resume check;
//! * [`metrics`]: typed metrics rows written as CSV, truncated on resume;
//! * [`ensure_finite`]: the check that makes a diverged run fail.
//!
//! A trainer's loop stays its own (STYLE.md: an algorithm reads top to bottom); these are
//! the stable pieces it calls.

pub mod checkpoint;
pub mod lock;
pub mod metrics;
pub mod output;
pub mod schedule;

pub use checkpoint::{Checkpoint, Inputs, LoopState, ResumeAs, SavedCheckpoint};
pub use metrics::{MetricsLog, MetricsRow};
pub use output::{Existing, RunDir};
pub use schedule::Schedule;

use crate::error::{MadError, Result};

/// The check every trainer makes on each step's loss before it applies the step: a
/// non-finite loss stops the run with [`MadError::Diverged`], naming `what`, the step and
/// the setting to change (`hint`), so no NaN weights are saved and a sweep records the run
/// as failed rather than done.
pub fn ensure_finite(
    what: &str,
    step: usize,
    value: f64,
    hint: impl FnOnce() -> String,
) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(MadError::Diverged {
            what: what.to_string(),
            step,
            value,
            hint: hint(),
        })
    }
}

/// The usual hint: lower the learning rate `setting` (now `lr`).
pub fn lower_lr_hint(setting: &str, lr: f64) -> String {
    format!(
        "Lower the learning rate `{setting}` (now {lr:e}) or the scale of the data and rewards."
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_non_finite_value_fails_with_the_step_and_the_setting() {
        assert!(ensure_finite("loss", 3, 1.5, || unreachable!()).is_ok());
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let e = ensure_finite("φ's loss", 7, v, || lower_lr_hint("optimizer.lr", 1e8))
                .unwrap_err()
                .to_string();
            assert!(e.contains("φ's loss") && e.contains("step 7"), "{e}");
            assert!(e.contains("`optimizer.lr` (now 1e8)"), "{e}");
        }
    }
}
