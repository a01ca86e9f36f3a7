//! One schedule for every trainer.

use crate::error::{MadError, Result};
use serde::{Deserialize, Serialize};

/// How long a run is, how often it reports, and how many threads it uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// Training steps.
    pub steps: usize,
    /// Write a metrics row every this many steps (and after the last).
    pub log_every: usize,
    /// Save a checkpoint every this many steps (a multiple of `log_every`, so that a
    /// resumed run logs the same rows), or never.
    pub checkpoint_every: Option<usize>,
    /// Worker threads of the data-parallel training step. The same seed and thread count
    /// give the same numbers; another count changes the last bits of the batch sums.
    pub threads: usize,
}

impl Schedule {
    /// Check the schedule, naming the setting that is wrong (`schedule.steps`, ...).
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("steps", self.steps),
            ("log_every", self.log_every),
            ("threads", self.threads),
        ];
        for (name, v) in positive {
            if v == 0 {
                return Err(MadError::setting(
                    format!("schedule.{name}"),
                    "must be at least 1",
                ));
            }
        }
        // Steps cost time, threads a replica of the network each: a mistyped 10¹² is
        // refused rather than run for ever.
        crate::limits::check_size("schedule.steps", self.steps, crate::limits::MAX_ENV_STEPS)?;
        crate::limits::check_size("schedule.threads", self.threads, crate::limits::MAX_THREADS)?;
        if let Some(c) = self.checkpoint_every {
            if c == 0 || c % self.log_every != 0 {
                return Err(MadError::setting(
                    "schedule.checkpoint_every",
                    format!(
                        "must be a positive multiple of log_every ({}), or null for no checkpoints; got {c}",
                        self.log_every
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Whether a metrics row is due after `done` steps.
    pub fn log_due(&self, done: usize) -> bool {
        done % self.log_every == 0 || done == self.steps
    }

    /// Whether a checkpoint is due after `done` steps (never after the last: the finished
    /// model is saved instead).
    pub fn checkpoint_due(&self, done: usize) -> bool {
        self.checkpoint_every.is_some_and(|c| done % c == 0) && done < self.steps
    }

    /// [`Schedule::validate`], with `steps` bounded as gradient steps
    /// ([`crate::limits::MAX_TRAIN_STEPS`]: φ, ρ and GCSL count updates, not env steps).
    pub fn validate_training(&self) -> Result<()> {
        self.validate()?;
        crate::limits::check_size("schedule.steps", self.steps, crate::limits::MAX_TRAIN_STEPS)
    }

    /// Check that a batch of `batch_size` can be split over the threads.
    pub fn validate_batch(&self, setting: &str, batch_size: usize) -> Result<()> {
        crate::limits::check_size(setting, batch_size, crate::limits::MAX_BATCH_SIZE)?;
        if batch_size < self.threads {
            return Err(MadError::setting(
                setting,
                format!(
                    "{batch_size} is smaller than schedule.threads ({}): every thread needs a share of the batch",
                    self.threads
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schedule() -> Schedule {
        Schedule {
            steps: 100,
            log_every: 10,
            checkpoint_every: Some(50),
            threads: 2,
        }
    }

    #[test]
    fn due_steps() {
        let s = schedule();
        assert!(s.log_due(10) && !s.log_due(11) && s.log_due(100));
        assert!(s.checkpoint_due(50) && !s.checkpoint_due(100) && !s.checkpoint_due(60));
        let never = Schedule {
            checkpoint_every: None,
            ..s
        };
        assert!(!never.checkpoint_due(50));
    }

    #[test]
    fn bad_schedules_name_their_setting() {
        let bad = Schedule {
            checkpoint_every: Some(15),
            ..schedule()
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("schedule.checkpoint_every"), "{e}");
        let zero = Schedule {
            threads: 0,
            ..schedule()
        };
        assert!(zero
            .validate()
            .unwrap_err()
            .to_string()
            .contains("schedule.threads"));
        assert!(schedule().validate_batch("batch_size", 1).is_err());
    }
}
