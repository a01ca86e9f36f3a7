//! Dataset statistics: the columns of the paper's Table 1, and grid coverage.

use super::Dataset;
use crate::error::Result;
use mad_envs::EnvId;
use serde::Serialize;
use std::collections::HashSet;

/// The free cells of a grid env, for [`stats`]' coverage figure; `None` for other envs.
pub fn grid_free_cells(id: &EnvId) -> Result<Option<Vec<(usize, usize)>>> {
    Ok(id.grid_layout()?.map(|grid| grid.map.free_cells()))
}

/// The paper's Table 1 columns, plus lengths.
///
/// Table 1 can be read two ways, and both are here: as the env's return (the sum of the
/// rewards, [`DatasetStats::mean_trajectory_reward`]) or, as the authors computed it, as
/// a count of *states* per trajectory (transitions + 1, [`DatasetStats::mean_states`]):
/// their CartPole "+89.42 / +172" is the mean and longest number of states (returns
/// 88.42 / 171), their MountainCar "−164.26 / −112" minus the mean and the shortest.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DatasetStats {
    /// Environment id.
    pub env_id: String,
    /// Number of trajectories.
    pub n_trajectories: usize,
    /// Number of transitions.
    pub n_transitions: usize,
    /// Mean of the trajectories' total rewards.
    pub mean_trajectory_reward: f64,
    /// Largest total reward of a trajectory.
    pub max_trajectory_reward: f64,
    /// Mean trajectory length (transitions).
    pub mean_length: f64,
    /// Longest trajectory.
    pub max_length: usize,
    /// Mean number of states (observations) per trajectory: the mean length + 1, what
    /// the authors' Table 1 reports.
    pub mean_states: f64,
    /// Fewest states in a trajectory.
    pub min_states: usize,
    /// Most states in a trajectory.
    pub max_states: usize,
    /// Shortest trajectory (Table 1's MountainCar "max reward" is minus its state count).
    pub min_length: usize,
    /// Trajectories that ended inside the MDP.
    pub n_terminated: usize,
    /// Trajectories cut by a time limit (or the collector).
    pub n_truncated: usize,
    /// For grid envs: the fraction of free cells that some observation visits.
    pub free_cells_visited: Option<f64>,
}

/// Compute the statistics; `free_cells` (the env's free cells, for grid envs) enables the
/// coverage figure, counting the cell `(x, y)` of each observation's first two values.
pub fn stats(dataset: &Dataset, free_cells: Option<&[(usize, usize)]>) -> DatasetStats {
    let returns: Vec<f64> = dataset.trajectories().map(|t| t.episode_return()).collect();
    let lengths: Vec<usize> = dataset.trajectories().map(|t| t.len()).collect();
    let n = returns.len().max(1) as f64;
    let coverage = free_cells.map(|cells| {
        let free: HashSet<(usize, usize)> = cells.iter().copied().collect();
        let visited: HashSet<(usize, usize)> = (0..dataset.n_rows())
            .map(|r| {
                let o = dataset.observation(r);
                (o[0] as usize, o[1] as usize)
            })
            .filter(|c| free.contains(c))
            .collect();
        visited.len() as f64 / free.len().max(1) as f64
    });
    DatasetStats {
        env_id: dataset.meta.env_id.clone(),
        n_trajectories: dataset.n_trajectories(),
        n_transitions: dataset.n_transitions(),
        mean_trajectory_reward: returns.iter().sum::<f64>() / n,
        max_trajectory_reward: returns.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        mean_length: lengths.iter().sum::<usize>() as f64 / n,
        max_length: lengths.iter().copied().max().unwrap_or(0),
        mean_states: lengths.iter().map(|&l| l + 1).sum::<usize>() as f64 / n,
        min_states: lengths.iter().map(|&l| l + 1).min().unwrap_or(0),
        max_states: lengths.iter().map(|&l| l + 1).max().unwrap_or(0),
        min_length: lengths.iter().copied().min().unwrap_or(0),
        n_terminated: dataset.terminated().iter().filter(|&&t| t).count(),
        n_truncated: dataset.truncated().iter().filter(|&&t| t).count(),
        free_cells_visited: coverage,
    }
}
