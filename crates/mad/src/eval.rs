//! Goal-reaching evaluation, the paper's protocol ("Experiments").
//!
//! * Multi-goal envs (GridWorld and maps: 50-step episodes; KeyDoor: 50; SawyerReachXYZ:
//!   200): each episode resets the env and draws a new goal uniformly; it ends at success
//!   or at the limit. Per episode: the distance from the final state to the goal (the exact
//!   MAD on grids, Euclidean on Sawyer), the length, success, and on grids the optimal
//!   (BFS) length from the start.
//! * Classic-control envs run with the paper's fixed goal and their own termination and
//!   time limit; the figure that matters is the env's total reward per episode.
//!
//! A run spends a budget of episodes or of environment steps (the paper: 100 000 steps).

use crate::embedding::eval::GroundTruth;
use crate::error::Result;
use mad_envs::{Action, EnvId, GoalEnv, Rng};
use serde::Serialize;
use std::collections::HashMap;

/// Chooses discrete actions toward a goal.
pub trait GoalPolicy {
    /// Called at the start of each episode with its goal.
    fn set_goal(&mut self, goal: &[f32]) -> Result<()>;
    /// The action for `obs`.
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Result<usize>;
}

/// Uniformly random actions (the baseline).
#[derive(Debug, Clone)]
pub struct RandomGoalPolicy {
    /// Number of actions.
    pub n_actions: usize,
}

impl GoalPolicy for RandomGoalPolicy {
    fn set_goal(&mut self, _goal: &[f32]) -> Result<()> {
        Ok(())
    }
    fn act(&mut self, _obs: &[f32], rng: &mut Rng) -> Result<usize> {
        use rand::Rng as _;
        Ok(rng.random_range(0..self.n_actions))
    }
}

/// How much to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Budget {
    /// This many episodes.
    Episodes(usize),
    /// Episodes until this many environment steps have been taken (the last one finishes).
    EnvSteps(usize),
}

/// One episode's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeRecord {
    /// Index.
    pub episode: usize,
    /// Steps taken.
    pub length: usize,
    /// Reached the goal (multi-goal envs) or the env's own success test on the fixed goal.
    pub success: bool,
    /// Distance from the final state to the goal (see the module docs).
    pub final_distance: f64,
    /// The env's own total reward.
    pub env_return: f64,
    /// Shortest path from the start to the goal, where it can be computed (grids).
    pub optimal_length: Option<u32>,
    /// Environment steps taken so far in the run, this episode included.
    pub env_steps: usize,
}

/// The exact MAD on grid envs, by search over their states.
struct GridOracle {
    truth: GroundTruth,
    index: HashMap<Vec<u32>, usize>,
}

impl GridOracle {
    fn new(env: &EnvId) -> Option<Self> {
        let truth = GroundTruth::new(env).ok()?;
        let index = truth
            .observations
            .iter()
            .enumerate()
            .map(|(i, o)| (o.iter().map(|v| v.to_bits()).collect(), i))
            .collect();
        Some(GridOracle { truth, index })
    }

    fn id(&self, obs: &[f32]) -> Option<usize> {
        self.index
            .get(&obs.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
            .copied()
    }

    fn distance(&self, from: &[f32], to: &[f32]) -> Option<u32> {
        let (a, b) = (self.id(from)?, self.id(to)?);
        Some(self.truth.distances_from(a)[b]).filter(|&d| d != u32::MAX)
    }
}

/// Run `policy` in `env` (discrete actions; a registered env with its episode limit).
/// Multi-goal envs draw a goal per episode from `rng`; single-goal envs use their fixed goal.
pub fn run_episodes<E: GoalEnv + ?Sized>(
    env: &mut E,
    env_id: &EnvId,
    policy: &mut dyn GoalPolicy,
    budget: Budget,
    rng: &mut Rng,
    mut on_episode: impl FnMut(&EpisodeRecord),
) -> Result<Vec<EpisodeRecord>> {
    let oracle = GridOracle::new(env_id);
    let fixed = env.fixed_goal();
    let mut records = Vec::new();
    let mut env_steps = 0;
    loop {
        let done = match budget {
            Budget::Episodes(n) => records.len() >= n,
            Budget::EnvSteps(t) => env_steps >= t,
        };
        if done {
            break;
        }
        let mut obs = env.reset(rng);
        let goal = fixed.clone().unwrap_or_else(|| env.sample_goal(rng));
        policy.set_goal(&goal)?;
        let start = obs.clone();
        let (mut length, mut env_return) = (0, 0.0);
        // Multi-goal episodes stop at success; fixed-goal tasks run to the env's own end.
        let success = loop {
            let reached = env.is_success(&env.achieved_goal(&obs), &goal);
            if fixed.is_none() && reached {
                break true;
            }
            let a = policy.act(&obs, rng)?;
            let step = env.step(Action::Discrete(a));
            length += 1;
            env_return += step.reward;
            let done = step.done();
            obs = step.obs;
            if done {
                break env.is_success(&env.achieved_goal(&obs), &goal);
            }
        };
        env_steps += length;
        let final_distance = match &oracle {
            Some(o) => o.distance(&obs, &goal).map_or(f64::NAN, f64::from),
            None => mad_envs::env::l2_distance(&env.achieved_goal(&obs), &goal),
        };
        let record = EpisodeRecord {
            episode: records.len(),
            length,
            success,
            final_distance,
            env_return,
            optimal_length: oracle.as_ref().and_then(|o| o.distance(&start, &goal)),
            env_steps,
        };
        on_episode(&record);
        records.push(record);
    }
    Ok(records)
}

/// Mean and standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
}

fn mean_std(v: impl Iterator<Item = f64> + Clone) -> MeanStd {
    let n = v.clone().count().max(1) as f64;
    let mean = v.clone().sum::<f64>() / n;
    let std = (v.map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    MeanStd { mean, std }
}

/// A run's summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoalSummary {
    /// Episodes.
    pub episodes: usize,
    /// Environment steps.
    pub env_steps: usize,
    /// Fraction of successful episodes.
    pub success_rate: f64,
    /// Final distance to the goal.
    pub final_distance: MeanStd,
    /// Episode length.
    pub length: MeanStd,
    /// Length of the successful episodes.
    pub success_length: MeanStd,
    /// Optimal length of the successful episodes' start-goal pairs (grids).
    pub success_optimal_length: Option<MeanStd>,
    /// The env's return.
    pub env_return: MeanStd,
}

/// Summarize episode records.
pub fn summarize(records: &[EpisodeRecord]) -> GoalSummary {
    let ok: Vec<&EpisodeRecord> = records.iter().filter(|r| r.success).collect();
    GoalSummary {
        episodes: records.len(),
        env_steps: records.last().map_or(0, |r| r.env_steps),
        success_rate: ok.len() as f64 / records.len().max(1) as f64,
        final_distance: mean_std(
            records
                .iter()
                .map(|r| r.final_distance)
                .filter(|d| d.is_finite()),
        ),
        length: mean_std(records.iter().map(|r| r.length as f64)),
        success_length: mean_std(ok.iter().map(|r| r.length as f64)),
        success_optimal_length: ok
            .iter()
            .all(|r| r.optimal_length.is_some())
            .then(|| mean_std(ok.iter().filter_map(|r| r.optimal_length.map(f64::from)))),
        env_return: mean_std(records.iter().map(|r| r.env_return)),
    }
}
