//! The graph planner's speed limit: trust an edge, or the attachment of s or g to a
//! waypoint, only where the data's own per-step motion could cover it in every
//! observation dimension within the steps d̂ puts between them.
//!
//! Under the `nearest` rule every waypoint is joined to the k waypoints d̂ puts nearest,
//! and a shortest path seeks out every pair d̂ puts too near. A learned d̂ has such pairs
//! wherever φ maps two far-apart states close together: on cube-single-play (28-D states,
//! 4096 waypoints, the 8 nearest) the route of test task 1 carries the cube nowhere, its
//! hops moving the cube by up to 33 cm at d̂ 2.8, about 5 steps, where the oracle carries
//! it a few cm a step. SoRB (Eysenbach et al. 2019) trusts its edges up to a fixed
//! distance and has no such check; Sparse Graphical Memory (Emmons et al. 2020) drops
//! edges that fail in execution. This check needs neither the execution nor a model of
//! the env: it reads the data's speeds.
//!
//! **The rule.** Per observation dimension k, v_k is the 99th percentile of |Δx_k| over
//! the sampled transitions that changed dimension k (a cube that sits still for most of
//! the data moves at its carrying speed here; a button that flips in one step flips its
//! whole range). States a and b, d̂ apart, are within the limit when for every k
//! `|a_k − b_k| ≤ slack · max(1, d̂ / step) · v_k`, `step` being the graph's one step in
//! d̂ ([`super::graph`]). `slack` ≥ 1 allows for d̂ measuring fewer steps than were walked
//! (`planner.graph.speed_limit`; 2 is twice the data's pace). Off by default.
//!
//! Not in the paper (which plans locally) nor in SoRB; `docs/deviations.md`.

use crate::data::Dataset;
use crate::error::{MadError, Result};

/// The fraction of each dimension's moving transitions whose change a limit allows.
pub const SPEED_QUANTILE: f64 = 0.99;

/// The data's per-step speed per dimension (the graph holds the waypoints' observations it
/// is checked against).
#[derive(Debug, Clone)]
pub struct SpeedLimit {
    /// v_k: each dimension's per-step change (the module docs).
    per_step: Vec<f32>,
    slack: f32,
}

impl SpeedLimit {
    /// Check the slack: a finite factor ≥ 1.
    pub fn validate(slack: f64) -> Result<()> {
        if !(slack.is_finite() && slack >= 1.0) {
            return Err(MadError::setting(
                "planner.graph.speed_limit",
                format!(
                    "must be a finite slack of at least 1 (the data's per-step speed, times this), got {slack}"
                ),
            ));
        }
        Ok(())
    }

    /// Measure v_k over the transitions from `rows` (each with a successor in its
    /// trajectory) of `dataset`.
    pub fn measure(dataset: &Dataset, rows: &[usize], slack: f64) -> Self {
        let d = dataset.obs_dim();
        let mut per_step = Vec::with_capacity(d);
        let mut changes = Vec::with_capacity(rows.len());
        for k in 0..d {
            changes.clear();
            changes.extend(rows.iter().filter_map(|&r| {
                let c = (dataset.observation(r + 1)[k] - dataset.observation(r)[k]).abs();
                (c > 0.0 && c.is_finite()).then_some(f64::from(c))
            }));
            per_step.push(quantile(&mut changes, SPEED_QUANTILE) as f32);
        }
        SpeedLimit {
            per_step,
            slack: slack as f32,
        }
    }

    /// Each dimension's per-step change v_k.
    pub fn per_step(&self) -> &[f32] {
        &self.per_step
    }

    /// Whether `a` and `b`, `steps` steps apart by d̂, are within the limit.
    pub fn within(&self, a: &[f32], b: &[f32], steps: f32) -> bool {
        let allowed = self.slack * steps.max(1.0);
        a.iter()
            .zip(b)
            .zip(&self.per_step)
            .all(|((x, y), v)| (x - y).abs() <= allowed * v)
    }
}

/// The `q` quantile of `values` (reordered; nearest rank), 0 when empty.
fn quantile(values: &mut [f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let i = ((values.len() - 1) as f64 * q).round() as usize;
    let (_, v, _) = values.select_nth_unstable_by(i, f64::total_cmp);
    *v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::pairs::tests::dataset_of_width;

    /// One trajectory: dimension 0 walks 0.1 a step, dimension 1 sits at 0 and jumps to 1
    /// once (a button), dimension 2 never changes.
    fn walk() -> Dataset {
        let observations: Vec<f32> = (0..101)
            .flat_map(|t| [0.1 * t as f32, if t >= 50 { 1.0 } else { 0.0 }, 3.0])
            .collect();
        dataset_of_width(3, &[observations])
    }

    #[test]
    fn each_dimension_moves_at_the_datas_pace_and_no_faster() {
        let data = walk();
        let rows: Vec<usize> = (0..100).collect();
        let limit = SpeedLimit::measure(&data, &rows, 2.0);
        let v = limit.per_step();
        assert!((v[0] - 0.1).abs() < 1e-5, "{v:?}");
        assert_eq!(v[1], 1.0, "the one flip is the button's pace");
        assert_eq!(v[2], 0.0, "a dimension that never moves allows no change");
        // 2 units of walking in 10 steps at slack 2 (2 allowed); not in 5 (1 allowed).
        let (a, b) = ([0.0, 0.0, 3.0], [2.0, 0.0, 3.0]);
        assert!(limit.within(&a, &b, 10.0));
        assert!(!limit.within(&a, &b, 5.0));
        // The button may flip in a step; the constant dimension may not change at all.
        assert!(limit.within(&a, &[0.0, 1.0, 3.0], 0.5));
        assert!(!limit.within(&a, &[0.0, 0.0, 3.5], 100.0));
    }

    #[test]
    fn a_slack_below_one_or_not_finite_is_refused() {
        for bad in [0.5, f64::NAN, f64::INFINITY] {
            let e = SpeedLimit::validate(bad).unwrap_err().to_string();
            assert!(e.contains("planner.graph.speed_limit"), "{e}");
        }
        SpeedLimit::validate(1.0).unwrap();
    }
}
