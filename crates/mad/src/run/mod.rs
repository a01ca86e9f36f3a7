//! The machinery every trainer shares, so that no trainer copies it:
//!
//! * [`schedule`]: how long a run is, how often it logs and checkpoints, how many threads;
//! * [`output`]: the run directory, which a new run never silently reuses, and which one
//!   run at a time holds ([`lock`]);
//! * [`checkpoint`]: checkpoints over *named* networks, optimizers and buffers, the loop
//!   state with its named RNGs, and the one resume check;
//! * [`metrics`]: typed metrics rows written as CSV, truncated on resume;
//! * [`LossWatch`]: the check that makes a diverged run fail (a loss not finite, or
//!   exploded).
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
use serde::{Deserialize, Serialize};

/// A NaN or infinite `value` stops the run with [`MadError::Diverged`], naming `what`,
/// the step and the setting to change (`hint`): the half of [`LossWatch::check`] that
/// needs no history, for a value that has no first one to compare with.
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
            bound: None,
            hint: hint(),
        })
    }
}

/// How many times its first value (or [`DIVERGENCE_FLOOR`], if larger) a loss may grow to
/// before the run counts as diverged. Measured on short runs of every preset (each step's
/// loss): φ's (paper, quick, best, authors) and ρ's (paper, quick, authors) losses only
/// fall from their first on GridWorld, CartPole and Pendulum data, and GCSL's
/// cross-entropy stays within 1% of its first; TD losses grow with the Q-values: DDQN's
/// by up to 800× its first on CartPole (120× shaped by φ), DDPG's critic 5× on Pendulum,
/// and the mean Q DDPG's actor ascends to 290× the floor. 10⁶ leaves three orders of
/// magnitude above all of them, while a step size far too large (GCSL at lr 10⁸ reached
/// 8.7·10¹⁰ from 1.4) passes it within a few hundred steps.
pub const DIVERGENCE_FACTOR: f64 = 1e6;

/// The smallest first value the bound is taken relative to: a loss that starts near 0
/// (a Q-value objective, ρ's error on small codes) may grow to [`DIVERGENCE_FACTOR`] × 1.
pub const DIVERGENCE_FLOOR: f64 = 1.0;

/// The divergence check every trainer (φ, ρ, GCSL, DDQN, DDPG) makes on each step's loss
/// before it applies the step: the loss must be finite, and its magnitude within
/// [`LossWatch::bound`] of the first loss this run saw. Either failure stops the run with
/// [`MadError::Diverged`] (the step, the learning-rate setting to change), so no NaN or
/// exploded weights are saved and a sweep records the run as failed rather than done.
///
/// The check only reads the loss: a run it passes computes exactly what it did without
/// it. The first loss is part of the run's state (a checkpoint buffer,
/// [`LossWatch::BUFFER`]), so a resumed run is held to the bound of the uninterrupted one.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LossWatch {
    first: Option<f64>,
}

impl LossWatch {
    /// The checkpoint buffer of a trainer's watches' first losses (NaN: none yet).
    pub const BUFFER: &'static str = "loss_watch";

    /// The largest magnitude a loss may reach, now that the first was `first`.
    pub fn bound(first: f64) -> f64 {
        DIVERGENCE_FACTOR * first.abs().max(DIVERGENCE_FLOOR)
    }

    /// Check step `step`'s loss `value` (see the type's docs); `hint` names the setting.
    pub fn check(
        &mut self,
        what: &str,
        step: usize,
        value: f64,
        hint: impl FnOnce() -> String,
    ) -> Result<()> {
        let bound = if value.is_finite() {
            let bound = Self::bound(*self.first.get_or_insert(value));
            if value.abs() <= bound {
                return Ok(());
            }
            Some(bound)
        } else {
            None
        };
        Err(MadError::Diverged {
            what: what.to_string(),
            step,
            value,
            bound,
            hint: hint(),
        })
    }

    /// The watches' first losses, as [`LossWatch::BUFFER`] holds them.
    pub fn to_buffer(watches: &[LossWatch]) -> Vec<f64> {
        watches
            .iter()
            .map(|w| w.first.unwrap_or(f64::NAN))
            .collect()
    }

    /// Restore the watches from a checkpoint's [`LossWatch::BUFFER`]; a checkpoint written
    /// before it existed leaves them unset (each takes the next loss it sees as its first).
    ///
    /// # Errors
    /// If the buffer is there but is not `watches.len()` `f64` values.
    pub fn restore(saved: &mut SavedCheckpoint, watches: &mut [LossWatch]) -> Result<()> {
        if !saved.has_buffer(Self::BUFFER) {
            return Ok(());
        }
        let firsts = saved.take_f64(Self::BUFFER, watches.len())?;
        for (w, f) in watches.iter_mut().zip(firsts) {
            w.first = f.is_finite().then_some(f);
        }
        Ok(())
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

    /// GCSL at lr 1e8 reached a loss of 8.7e10 and exited 0 (issue 30, item 21): a finite
    /// loss past the bound is divergence too.
    #[test]
    fn a_finite_loss_that_explodes_fails_like_a_nan() {
        let hint = || lower_lr_hint("optimizer.lr", 1e8);
        let mut w = LossWatch::default();
        w.check("GCSL's loss", 1, 1.4, hint).unwrap();
        // Anything within 10⁶ × 1.4 passes, in either sign, at any later step.
        for (step, v) in [(2, 1e-3), (3, 1.3e6), (4, -1.3e6), (5, 0.0)] {
            w.check("GCSL's loss", step, v, hint).unwrap();
        }
        let e = w.check("GCSL's loss", 100, 8.7e10, hint).unwrap_err();
        match &e {
            MadError::Diverged {
                step: 100,
                bound: Some(b),
                ..
            } => assert_eq!(*b, 1.4e6),
            other => panic!("expected Diverged, got {other:?}"),
        }
        let text = e.to_string();
        assert!(
            text.contains("8.7e10") && text.contains("step 100"),
            "{text}"
        );
        assert!(text.contains("`optimizer.lr` (now 1e8)"), "{text}");
        // A first loss near 0 is measured against the floor.
        let mut q = LossWatch::default();
        q.check("mean Q", 1, 1e-9, hint).unwrap();
        q.check("mean Q", 2, -9.9e5, hint).unwrap();
        assert!(q.check("mean Q", 3, -1.1e6, hint).is_err());
        // NaN still fails, with no bound.
        assert!(matches!(
            LossWatch::default().check("x", 1, f64::NAN, hint),
            Err(MadError::Diverged { bound: None, .. })
        ));
        // The first loss travels with a checkpoint.
        assert_eq!(LossWatch::to_buffer(&[w, LossWatch::default()])[0], 1.4);
        assert!(LossWatch::to_buffer(&[LossWatch::default()])[0].is_nan());
    }
}
