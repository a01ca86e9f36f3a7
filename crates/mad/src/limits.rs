//! The largest sizes the library allocates for: every setting or file field that decides
//! an allocation is checked against one of these before anything is allocated, so a
//! mistyped `1000000` is an error naming the setting and its bound rather than an abort
//! for lack of memory.
//!
//! Each bound sits far above anything the paper, the presets or the experiments use
//! (the figures are in each constant's doc), and far enough below what a machine holds
//! that reaching it still fits in memory. Raising one is safe wherever the memory is
//! there; it only moves the point at which a size is refused.
//!
//! The bounds of the env crate (the discretised MAD's cells,
//! `mad_envs::oracle::cells::MAX_CELLS`) stay there; the simulator planner's
//! [`crate::planner::simulator::MAX_ROLLOUT_STATES`] is [`MAX_PLAN_ENTRIES`].

use crate::error::{MadError, Result};

/// The largest planning buffer: the sequences one decision scores times the wider of
/// H + 1 and the action count (`planner.n_sequences`, `planner.horizon`). The paper plans
/// over 20 × 6 entries, the authors' presets over at most 20·3 × 6, `docs/results`'
/// longest runs over 200 × 21: 2²² is 4M entries, each a latent row of ρ's width.
pub const MAX_PLAN_ENTRIES: usize = 1 << 22;

/// The most transitions a replay buffer holds (`replay.capacity` of DDQN and DDPG). The
/// presets hold 500 000; 2²⁴ is 16.8M (about 5 GB of 40-wide observation pairs).
pub const MAX_REPLAY_CAPACITY: usize = 1 << 24;

/// The most rows of one training batch (`batch_size` of φ, ρ, GCSL, DDQN and DDPG). The
/// presets use 100 to 1024; 2²⁰ is 1M rows, each through every layer of the network.
pub const MAX_BATCH_SIZE: usize = 1 << 20;

/// The widest layer of any network (`hidden`, `embedding_dim`, ρ's `*_hidden`,
/// `input_encoding.features` whose features are 2 inputs each). The presets' widest is
/// 512; a 2¹⁴-wide square layer is 268M parameters (1 GiB, twice that with gradients).
pub const MAX_WIDTH: usize = 1 << 14;

/// The most hidden layers of any network (`hidden` and ρ's `*_hidden`). The presets have
/// at most 3.
pub const MAX_HIDDEN_LAYERS: usize = 64;

/// The most rows (the first dimension) of an array read from a `.npy` or `.npz` file, as
/// its header says before anything is read. The largest dataset we collect has 10⁶ rows.
pub const MAX_DATASET_ROWS: usize = 1 << 28;

/// The most bytes of one array read from a `.npy` or `.npz` file, as its header says.
/// 2³³ is 8 GiB: 10⁶ rows of 39-wide float32 observations are 156 MB.
pub const MAX_ARRAY_BYTES: usize = 1 << 33;

/// The most copies of an env stepped together (Python's `make_vec`, `num_envs`). Each copy
/// is small, but its observation rows are allocated per step; the Gymnasium examples use
/// up to 64.
pub const MAX_VEC_ENVS: usize = 1 << 16;

/// The most episodes of one run of episodes: an evaluation (`--episodes`), a rollout, a
/// collector's warm-up. Episodes cost time, not memory, but a mistyped 10¹² would run for
/// ever (and an evaluation keeps one record per episode): the paper evaluates 10⁵ steps,
/// a few thousand episodes; 10⁷ episodes of the shortest env are hours.
pub const MAX_EPISODES: usize = 10_000_000;

/// The most env steps of one budget: a learning agent's `schedule.steps`, an evaluation's
/// `--env-steps`. The paper's longest run is 2·10⁵ steps; 10¹⁰ is days at the fastest env's
/// speed. A collecting agent, which learns for as long as it collects, has this budget.
pub const MAX_ENV_STEPS: usize = 10_000_000_000;

/// The most training steps of φ, ρ and GCSL (`schedule.steps`: gradient steps). The
/// paper's longest is 10⁵, the OGBench runs 3·10⁵; 10⁹ is weeks.
pub const MAX_TRAIN_STEPS: usize = 1_000_000_000;

/// The most worker threads of a training step or a benchmark (`schedule.threads`,
/// `--threads`): each is a replica of the network and its buffers.
pub const MAX_THREADS: usize = 1024;

/// The most waypoints of the graph planner (`planner.graph.n_waypoints`). Its edges are
/// at most n² (the `radius` rule at a radius wider than the data), 8 bytes each: 4096
/// waypoints are at most 134 MB of edges, and building them 2n² = 34M evaluations of d̂.
/// The measured default is 2048 (every state of the 40 × 40 grid).
pub const MAX_WAYPOINTS: usize = 1 << 12;

/// The most goal observations of one goal set handed to Plan-Dist from Python
/// (`PlanDist.act(obs, goals)`, d̂ to the nearest): every scored state of every sampled
/// sequence is compared with each of them, so a decision costs this many times a single
/// goal's distances.
pub const MAX_GOALS: usize = 1 << 12;

/// The most dataset states the graph planner's waypoints are chosen among
/// (`planner.graph.candidates`): each is encoded by φ and kept until the waypoints are
/// chosen (2¹⁸ 64-wide codes are 64 MiB), and farthest-point sampling evaluates d̂
/// waypoints × candidates times (at the bounds 2³⁰, about a minute). The default is
/// 16 384.
pub const MAX_GRAPH_CANDIDATES: usize = 1 << 18;

/// The rows φ encodes at once when the graph planner encodes its candidates: the
/// observations of one batch and their codes are the only copies made of them besides
/// the candidates' codes.
pub const GRAPH_ENCODE_BATCH: usize = 4096;

/// The largest memory budget of φ's prioritized pair sampler (`sampler.memory_budget_mib`):
/// the sum tree it may build over every pair before it falls back to anchor priorities.
/// The paper's budget is 1 GiB; 2¹⁴ MiB is 16 GiB, twice [`MAX_ARRAY_BYTES`].
pub const MAX_SAMPLER_MEMORY_MIB: usize = 1 << 14;

/// An error naming `setting` unless `1 ≤ value ≤ max`.
pub fn check_size(setting: &str, value: usize, max: usize) -> Result<()> {
    if value == 0 {
        return Err(MadError::setting(setting, "must be at least 1"));
    }
    if value > max {
        return Err(MadError::setting(
            setting,
            format!("{value} is more than the {max} allowed (`mad::limits`)"),
        ));
    }
    Ok(())
}

/// An error naming `setting` unless `widths` are 1 to [`MAX_HIDDEN_LAYERS`] (0 too where
/// `may_be_empty`) layers, each 1 to [`MAX_WIDTH`] wide.
pub fn check_widths(setting: &str, widths: &[usize], may_be_empty: bool) -> Result<()> {
    if widths.is_empty() && !may_be_empty {
        return Err(MadError::setting(
            setting,
            "needs at least one hidden layer",
        ));
    }
    if widths.len() > MAX_HIDDEN_LAYERS {
        return Err(MadError::setting(
            setting,
            format!(
                "{} layers are more than the {MAX_HIDDEN_LAYERS} allowed (`mad::limits`)",
                widths.len()
            ),
        ));
    }
    if let Some(i) = widths.iter().position(|&w| w == 0 || w > MAX_WIDTH) {
        return Err(MadError::setting(
            setting,
            format!(
                "layer {i} has width {} in {widths:?}; widths are 1 to {MAX_WIDTH} (`mad::limits`)",
                widths[i]
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_outside_the_bounds_name_the_setting() {
        assert!(check_size("batch_size", 100, MAX_BATCH_SIZE).is_ok());
        for bad in [0, MAX_BATCH_SIZE + 1, usize::MAX] {
            let e = check_size("batch_size", bad, MAX_BATCH_SIZE).unwrap_err();
            assert!(e.to_string().contains("`batch_size`"), "{e}");
        }
        assert!(check_widths("hidden", &[256, 256], false).is_ok());
        assert!(check_widths("hidden", &[], true).is_ok());
        for bad in [
            vec![],
            vec![0],
            vec![100_000_000_000],
            vec![8; MAX_HIDDEN_LAYERS + 1],
        ] {
            let e = check_widths("hidden", &bad, false).unwrap_err();
            assert!(e.to_string().contains("`hidden`"), "{e}");
        }
    }
}
