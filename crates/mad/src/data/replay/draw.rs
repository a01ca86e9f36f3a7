//! How batches are drawn: ours, or machin 0.4.2's rules (the authors' collectors).

use crate::error::{MadError, Result};
use serde::{Deserialize, Serialize};

/// How batches are drawn, beyond what [`ReplayConfig`] chooses: ours by default, machin
/// 0.4.2's (the authors' collectors' library) as options. Files written before these
/// rules existed read as the defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrawRules {
    /// Uniform replay: a batch's transitions are distinct (machin 0.4.2's `Buffer` draws
    /// with `random_unique`); false: with replacement (ours).
    pub unique: bool,
    /// Prioritized replay: β grows by this after every batch, up to 1 (machin 0.4.2's
    /// `beta_increment_per_sampling`: 0.001); 0: fixed (ours).
    pub beta_increment: f64,
    /// Prioritized replay: a new transition's priority.
    pub new_priority: NewPriority,
}

impl Default for DrawRules {
    fn default() -> Self {
        DrawRules {
            unique: false,
            beta_increment: 0.0,
            new_priority: NewPriority::Largest,
        }
    }
}

impl DrawRules {
    /// Check the rules against the replay they shape (`prioritized` or uniform), naming
    /// the setting that is wrong.
    pub fn validate(&self, prioritized: bool) -> Result<()> {
        let b = self.beta_increment;
        if !(b.is_finite() && b >= 0.0) {
            return Err(MadError::setting(
                "replay.draw.beta_increment",
                format!("must be ≥ 0, got {b}"),
            ));
        }
        if prioritized && self.unique {
            return Err(MadError::setting(
                "replay.draw.unique",
                "applies to uniform replay; prioritized draws are stratified by priority",
            ));
        }
        if !prioritized && (b != 0.0 || self.new_priority != NewPriority::Largest) {
            return Err(MadError::setting(
                if b != 0.0 {
                    "replay.draw.beta_increment"
                } else {
                    "replay.draw.new_priority"
                },
                "applies to prioritized replay (replay.prioritized is null)",
            ));
        }
        Ok(())
    }
}

/// How a new transition's priority is set under prioritized replay.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NewPriority {
    /// The largest priority `(|δ| + ε)^α` given so far, 1 before any update (Schaul et
    /// al. 2016, Algorithm 1).
    #[default]
    Largest,
    /// `(p_max + ε)^α`, `p_max` the largest leaf set so far (new transitions included), 0
    /// before any: machin 0.4.2's `PrioritizedBuffer.append`, which normalizes the tree's
    /// largest leaf, a priority already normalized, once more. The first transitions get
    /// 0.063, 0.21, 0.40, ... up to the fixed point ≈ 1.02; after updates, a new
    /// transition ranks below the largest priority when that exceeds it.
    Renormalized,
}
