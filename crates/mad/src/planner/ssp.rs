//! Expected distances from the data's transitions: a stochastic shortest path over the
//! states a dataset visited.
//!
//! MAD (paper, Sec. 3, eq. 1) counts a transition of any positive probability as one step,
//! so a teleporter is one step from each of its exits, a dead-end pocket among them: the
//! distance is **optimistic**, the fewest steps if every outcome could be chosen. The
//! 2022 paper leaves stochastic transitions to future work (its weighted objective); the
//! long-horizon issue asks for planning on *expected* distances, checked where the truth
//! is known. This is the model-based answer the issue names ("edges whose outcome
//! distribution is estimated from the data's transitions"):
//!
//! 1. **Nodes** are the distinct observations of the dataset (a tabular env: a grid's
//!    cells), at most [`MAX_SSP_NODES`].
//! 2. **Outcomes**: for every node s and action a that the data tried there, the
//!    empirical distribution p̂(s' | s, a) of the next observations it recorded.
//! 3. **Cost-to-go** toward a goal node g, by value iteration with unit step costs,
//!    `V(g) = 0`, and per [`Objective`]:
//!    * `Expected`: `V(s) = 1 + min_a Σ p̂(s' | s, a) V(s')`, the expected steps of the
//!      best policy under the data's outcome frequencies (a stochastic shortest path);
//!    * `Optimistic`: `V(s) = 1 + min_a min_{s' : p̂ > 0} V(s')`, MAD over the data (the
//!      fewest steps through transitions the data witnessed).
//! 4. **Acting**: the action of the minimum at the current node ([`SspPolicy`]).
//!
//! On a tabular env with enough data, `Expected` converges to the true expected distance
//! and `Optimistic` to the true MAD; `tests/stochastic.rs` checks both against the exact
//! value iteration of `mad_envs::StochasticGrid`. Continuous states (OGBench's teleport
//! maze) need nodes that are clusters of states (the graph planner's waypoints); that is
//! not built here (`docs/deviations.md`).

use crate::data::{Actions, Dataset};
use crate::error::{MadError, Result};
use crate::policy::{EpisodeStart, Policy};
use mad_envs::stochastic_grid::{expected_cost_to_go, optimistic_cost_to_go};
use mad_envs::{Rng, SpaceSample};
use rand::Rng as _;
use std::collections::HashMap;

/// The most distinct observations a [`TransitionModel`] holds.
pub const MAX_SSP_NODES: usize = 1 << 16;

/// Which distance the cost-to-go is (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// Expected steps under the data's outcome frequencies.
    Expected,
    /// MAD over the data: the fewest steps through witnessed transitions.
    Optimistic,
}

/// The empirical transition model of a dataset with discrete actions.
#[derive(Debug, Clone)]
pub struct TransitionModel {
    obs_dim: usize,
    n_actions: usize,
    /// The distinct observations, row-major.
    nodes: Vec<f32>,
    index: HashMap<Vec<u32>, usize>,
    /// `outcomes[s][a]`: `(s', p̂)`, empty where the data never tried `a` at `s`.
    outcomes: Vec<Vec<Vec<(usize, f64)>>>,
}

fn key(obs: &[f32]) -> Vec<u32> {
    obs.iter().map(|v| v.to_bits()).collect()
}

impl TransitionModel {
    /// The model of `dataset`'s transitions; its actions must be discrete.
    pub fn from_dataset(dataset: &Dataset) -> Result<Self> {
        let Actions::Discrete(actions) = dataset.actions() else {
            return Err(MadError::input(
                "the dataset",
                "has continuous actions; the transition model counts outcomes per discrete action",
            ));
        };
        let n_actions = match dataset.meta.action_space {
            mad_envs::Space::Discrete { n } => n,
            _ => {
                return Err(MadError::input(
                    "the dataset",
                    "has no discrete action space",
                ))
            }
        };
        let obs_dim = dataset.obs_dim();
        let mut model = TransitionModel {
            obs_dim,
            n_actions,
            nodes: Vec::new(),
            index: HashMap::new(),
            outcomes: Vec::new(),
        };
        let mut counts: Vec<Vec<HashMap<usize, u64>>> = Vec::new();
        for k in 0..dataset.n_trajectories() {
            let rows = dataset.rows(k);
            // The last row of a trajectory has no recorded outcome.
            let last = rows.end.saturating_sub(1);
            for (row, &a) in actions.iter().enumerate().take(last).skip(rows.start) {
                let s = model.intern(dataset.observation(row), &mut counts)?;
                let t = model.intern(dataset.observation(row + 1), &mut counts)?;
                if a < 0 || a as usize >= n_actions {
                    return Err(MadError::input(
                        "the dataset",
                        format!("row {row} holds action {a}, outside Discrete({n_actions})"),
                    ));
                }
                *counts[s][a as usize].entry(t).or_insert(0) += 1;
            }
        }
        model.outcomes = counts
            .into_iter()
            .map(|per_action| {
                per_action
                    .into_iter()
                    .map(|c| {
                        let total: u64 = c.values().sum();
                        let mut out: Vec<(usize, f64)> = c
                            .into_iter()
                            .map(|(t, n)| (t, n as f64 / total as f64))
                            .collect();
                        out.sort_by_key(|&(t, _)| t);
                        out
                    })
                    .collect()
            })
            .collect();
        Ok(model)
    }

    fn intern(&mut self, obs: &[f32], counts: &mut Vec<Vec<HashMap<usize, u64>>>) -> Result<usize> {
        if let Some(&i) = self.index.get(&key(obs)) {
            return Ok(i);
        }
        if self.index.len() >= MAX_SSP_NODES {
            return Err(MadError::input(
                "the dataset",
                format!(
                    "has more than {MAX_SSP_NODES} distinct observations; the transition model is \
                     for tabular envs (a grid's cells), not continuous states"
                ),
            ));
        }
        let i = self.index.len();
        self.index.insert(key(obs), i);
        self.nodes.extend_from_slice(obs);
        counts.push(vec![HashMap::new(); self.n_actions]);
        Ok(i)
    }

    /// Number of distinct observations.
    pub fn n_nodes(&self) -> usize {
        self.index.len()
    }

    /// The node of `obs`, if the data visited it.
    pub fn node(&self, obs: &[f32]) -> Option<usize> {
        (obs.len() == self.obs_dim)
            .then(|| self.index.get(&key(obs)).copied())
            .flatten()
    }

    /// Node `i`'s observation.
    pub fn observation(&self, i: usize) -> &[f32] {
        &self.nodes[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// The estimated outcomes of action `a` at node `s` (empty: never tried).
    pub fn outcomes(&self, s: usize, a: usize) -> &[(usize, f64)] {
        &self.outcomes[s][a]
    }

    /// The cost-to-go to the goal observation `goal` from every node, by `objective`;
    /// `f64::INFINITY` where the data holds no way there. An error if the data never
    /// visited the goal.
    pub fn cost_to_go(&self, goal: &[f32], objective: Objective) -> Result<Vec<f64>> {
        let g = self.node(goal).ok_or_else(|| {
            MadError::input("the goal", "is not an observation the dataset visited")
        })?;
        Ok(match objective {
            Objective::Optimistic => optimistic_cost_to_go(&self.outcomes, g),
            Objective::Expected => expected_cost_to_go(&self.outcomes, g),
        })
    }

    /// The action of the minimum at node `s` under `values` and `objective`; `None` where
    /// the data tried no action at `s`. `Expected` scores an action by Σ p̂ V(s');
    /// `Optimistic` by its best outcome min V(s'), as MAD reads a move, and among equal
    /// scores prefers the action most likely to reach that outcome (else a move into a
    /// wall, which slips toward the goal now and then, would tie with the move itself).
    /// Remaining ties: the lowest index.
    pub fn greedy(&self, s: usize, values: &[f64], objective: Objective) -> Option<usize> {
        let score = |outs: &[(usize, f64)]| match objective {
            Objective::Expected => (outs.iter().map(|&(t, p)| p * values[t]).sum::<f64>(), 0.0),
            Objective::Optimistic => {
                let best = outs
                    .iter()
                    .map(|&(t, _)| values[t])
                    .fold(f64::INFINITY, f64::min);
                let p: f64 = outs
                    .iter()
                    .filter(|&&(t, _)| values[t] == best)
                    .map(|&(_, p)| p)
                    .sum();
                (best, -p)
            }
        };
        (0..self.n_actions)
            .filter(|&a| !self.outcomes[s][a].is_empty())
            .map(|a| (a, score(&self.outcomes[s][a])))
            .min_by(|x, y| {
                x.1 .0
                    .total_cmp(&y.1 .0)
                    .then(x.1 .1.total_cmp(&y.1 .1))
                    .then(x.0.cmp(&y.0))
            })
            .map(|(a, _)| a)
    }
}

/// Acting greedily on a [`TransitionModel`]'s cost-to-go toward each episode's goal; a
/// node the data never visited (or tried nothing at) gets a uniformly random action,
/// counted in [`SspPolicy::unknown`].
pub struct SspPolicy {
    model: TransitionModel,
    objective: Objective,
    values: Option<Vec<f64>>,
    cache: HashMap<Vec<u32>, Vec<f64>>,
    /// Decisions made at nodes the data gives no action for.
    pub unknown: usize,
}

impl SspPolicy {
    /// Act on `model` by `objective`.
    pub fn new(model: TransitionModel, objective: Objective) -> Self {
        SspPolicy {
            model,
            objective,
            values: None,
            cache: HashMap::new(),
            unknown: 0,
        }
    }
}

impl Policy for SspPolicy {
    fn name(&self) -> String {
        match self.objective {
            Objective::Expected => "ssp-expected".into(),
            Objective::Optimistic => "ssp-optimistic".into(),
        }
    }

    fn start_episode(&mut self, start: &EpisodeStart<'_>) -> Result<()> {
        let goal = start
            .goal
            .ok_or_else(|| MadError::input("the episode", "has no goal to plan toward"))?;
        let values = match self.cache.get(&key(goal)) {
            Some(v) => v.clone(),
            None => {
                let v = self.model.cost_to_go(goal, self.objective)?;
                self.cache.insert(key(goal), v.clone());
                v
            }
        };
        self.values = Some(values);
        Ok(())
    }

    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Result<SpaceSample> {
        let values = self
            .values
            .as_ref()
            .ok_or_else(|| MadError::input("the policy", "acted before an episode started"))?;
        let action = self
            .model
            .node(obs)
            .and_then(|s| self.model.greedy(s, values, self.objective));
        Ok(SpaceSample::Discrete(match action {
            Some(a) => a,
            None => {
                self.unknown += 1;
                rng.random_range(0..self.model.n_actions)
            }
        }))
    }
}

/// [`teleport_check`]'s settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TeleportCheckConfig {
    /// Random-walk episodes of the data (200 steps each).
    pub data_episodes: usize,
    /// Episodes each policy is scored on, from [`TELEPORT_START`].
    pub episodes: usize,
    /// Master seed (the data's `env` and `policy` streams, the scoring's `eval` stream).
    pub seed: u64,
}

impl Default for TeleportCheckConfig {
    fn default() -> Self {
        TeleportCheckConfig {
            data_episodes: 1000,
            episodes: 2000,
            seed: 0,
        }
    }
}

/// The start and goal cells of [`teleport_check`]: the left room's door side and the
/// right room; the teleporter is three steps from the start.
pub const TELEPORT_START: (usize, usize) = (3, 3);
/// See [`TELEPORT_START`].
pub const TELEPORT_GOAL: (usize, usize) = (10, 1);
/// The most episodes of data, or of scoring, one check runs (20 M transitions of data).
pub const TELEPORT_MAX_EPISODES: usize = 100_000;
/// A scored episode that has not reached the goal after this many steps counts this many.
pub const TELEPORT_MAX_STEPS: usize = 500;

/// What [`teleport_check`] measured, from [`TELEPORT_START`] to [`TELEPORT_GOAL`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TeleportCheck {
    /// Transitions in the data.
    pub transitions: usize,
    /// The true expected steps of the best policy (value iteration on the exact model).
    pub true_expected: f64,
    /// The true MAD (the fewest steps over outcomes of positive probability).
    pub true_mad: f64,
    /// The data's estimates of both.
    pub estimated_expected: f64,
    /// See [`TeleportCheck::estimated_expected`].
    pub estimated_mad: f64,
    /// The largest |estimated − true| / max(true, 1) of the expected distance over every cell.
    pub worst_relative_error: f64,
    /// Mean steps to the goal of the greedy policy on the estimated expected distance.
    pub expected_policy_steps: f64,
    /// Mean steps to the goal of the greedy policy on the estimated MAD.
    pub mad_policy_steps: f64,
}

/// Expected against optimistic distances where the truth is known: random-walk data on
/// `mad_envs::StochasticGrid::teleport_example`, the [`TransitionModel`] of it, each
/// objective's estimate beside the exact value iteration, and each objective's greedy
/// policy scored in the env (`mad plan expected`).
pub fn teleport_check(config: TeleportCheckConfig) -> Result<TeleportCheck> {
    use crate::data::collect::{collect, CollectConfig};
    use crate::policy::RandomPolicy;
    use crate::seed::{stream, Stream};
    use mad_envs::{Action, Env, GoalEnv, StochasticGrid, TimeLimit};

    if config.data_episodes == 0 || config.episodes == 0 {
        return Err(MadError::setting(
            "episodes",
            "the data and the scoring need at least one episode each",
        ));
    }
    crate::limits::check_size("data_episodes", config.data_episodes, TELEPORT_MAX_EPISODES)?;
    crate::limits::check_size("episodes", config.episodes, TELEPORT_MAX_EPISODES)?;
    let env = StochasticGrid::teleport_example();
    let id = env.spec().id.clone();
    let mut random = RandomPolicy::new(env.spec().action_space.clone());
    let collect_config = CollectConfig {
        n_episodes: config.data_episodes,
        max_steps: None,
        seed: config.seed,
    };
    let data = collect(
        &mut TimeLimit::new(env.clone()),
        &id,
        &mut random,
        collect_config,
        |_, _| (),
    )?;
    let model = TransitionModel::from_dataset(&data)?;
    let goal = [TELEPORT_GOAL.0 as f32, TELEPORT_GOAL.1 as f32];
    let expected = model.cost_to_go(&goal, Objective::Expected)?;
    let optimistic = model.cost_to_go(&goal, Objective::Optimistic)?;
    let (truth, mad) = (
        env.expected_steps(TELEPORT_GOAL),
        env.optimistic_steps(TELEPORT_GOAL),
    );
    let cell = |c: (usize, usize)| env.cells().iter().position(|&d| d == c).expect("a cell");
    let node = |c: (usize, usize)| {
        model.node(&[c.0 as f32, c.1 as f32]).ok_or_else(|| {
            MadError::setting(
                "data_episodes",
                format!("the data never visited cell {c:?}; collect more"),
            )
        })
    };
    let mut worst = 0.0f64;
    for (i, &c) in env.cells().iter().enumerate() {
        worst = worst.max((expected[node(c)?] - truth[i]).abs() / truth[i].max(1.0));
    }
    let score = |objective: Objective| -> Result<f64> {
        let mut policy = SspPolicy::new(model.clone(), objective);
        policy.start_episode(&EpisodeStart {
            goal: Some(&goal),
            max_steps: None,
        })?;
        let mut rng = stream(config.seed, Stream::Eval);
        let mut sim = env.clone();
        let mut total = 0usize;
        for _ in 0..config.episodes {
            sim.reset(&mut rng);
            let mut state = sim.state();
            (state[0], state[1]) = (TELEPORT_START.0 as f64, TELEPORT_START.1 as f64);
            sim.set_state(&state).map_err(MadError::from)?;
            let mut steps = TELEPORT_MAX_STEPS;
            for step in 1..=TELEPORT_MAX_STEPS {
                let SpaceSample::Discrete(a) = policy.act(&sim.observe(), &mut rng)? else {
                    unreachable!("the grid's actions are discrete")
                };
                let next = sim.step(Action::Discrete(a)).obs;
                if sim.is_success(&next, &goal) {
                    steps = step;
                    break;
                }
            }
            total += steps;
        }
        Ok(total as f64 / config.episodes as f64)
    };
    let (expected_policy_steps, mad_policy_steps) =
        (score(Objective::Expected)?, score(Objective::Optimistic)?);
    Ok(TeleportCheck {
        transitions: data.n_transitions(),
        true_expected: truth[cell(TELEPORT_START)],
        true_mad: mad[cell(TELEPORT_START)],
        estimated_expected: expected[node(TELEPORT_START)?],
        estimated_mad: optimistic[node(TELEPORT_START)?],
        worst_relative_error: worst,
        expected_policy_steps,
        mad_policy_steps,
    })
}
