//! Goal-reaching evaluation, the paper's protocol ("Experiments"), for any number of named
//! policies.
//!
//! * Multi-goal envs (GridWorld and maps: 50-step episodes; KeyDoor: 50; SawyerReachXYZ:
//!   200): each episode resets the env and draws a new goal uniformly; it ends at success
//!   or at the limit. Per episode: the distance from the final state to the goal (the exact
//!   MAD where [`GroundTruth`] knows the env, Euclidean otherwise), the length, success,
//!   the goal-conditioned return `Σ compute_reward(achieved(s′), g)` (so Sawyer's is
//!   measured against the drawn goal, not the env's own), and on grids the optimal (BFS)
//!   length from the start.
//! * Classic-control envs run with the paper's fixed goal and their own termination and
//!   time limit; the figure that matters is the env's total reward per episode.
//!
//! A run spends a budget of episodes or of environment steps (the paper: 100 000 steps).
//! [`evaluate`] gives every policy the same sequence of start states and goals.
//! A summary over no episodes (say, the length of the successful ones when none
//! succeeded) is absent, never 0.

use crate::error::{MadError, Result};
use crate::policy::{play_episode, EpisodeRules, Policy};
use crate::seed::{stream, Stream};
use mad_envs::oracle::GroundTruth;
use mad_envs::{EnvId, GoalEnv, Rng};
use serde::Serialize;

/// Episodes in a row that end at their start before a budget of env steps, which they
/// never spend, is refused.
const MAX_EMPTY_EPISODES: usize = 100;

/// How much to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Budget {
    /// This many episodes.
    Episodes(usize),
    /// Episodes until this many environment steps have been taken (the last one finishes).
    EnvSteps(usize),
}

impl Budget {
    /// Check that the budget runs at least one episode, and at most
    /// [`MAX_EPISODES`](crate::limits::MAX_EPISODES) episodes or
    /// [`MAX_ENV_STEPS`](crate::limits::MAX_ENV_STEPS) steps (an evaluation keeps a record
    /// per episode).
    pub fn validate(self) -> Result<()> {
        use crate::limits::{check_size, MAX_ENV_STEPS, MAX_EPISODES};
        match self {
            Budget::Episodes(n) => check_size("episodes", n, MAX_EPISODES),
            Budget::EnvSteps(t) => check_size("env_steps", t, MAX_ENV_STEPS),
        }
    }

    fn spent(self, episodes: usize, env_steps: usize) -> bool {
        match self {
            Budget::Episodes(n) => episodes >= n,
            Budget::EnvSteps(t) => env_steps >= t,
        }
    }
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
    /// Distance from the final state to the goal (see the module docs), where defined.
    pub final_distance: Option<f64>,
    /// L1 distance from the final achieved goal to the goal in the env's own coordinates
    /// (on GridWorld-v1 half a step per 0.5, the units of the authors' plots).
    pub final_l1: f64,
    /// The env's own total reward (classic control) or the goal-conditioned return
    /// (multi-goal envs; see the module docs).
    pub env_return: f64,
    /// Shortest path from the start to the goal, where it can be computed (grids).
    pub optimal_length: Option<u32>,
    /// Environment steps taken so far in the run, this episode included.
    pub env_steps: usize,
    /// The start observation.
    pub start: Vec<f32>,
    /// The goal.
    pub goal: Vec<f32>,
}

/// Run `policy` in `env` (a registered env with its episode limit) for `budget`.
/// Multi-goal envs draw a goal per episode from `rng`; single-goal envs use their fixed
/// goal. `rng` also draws the starts and the policy's choices.
pub fn run_episodes<E: GoalEnv + ?Sized>(
    env: &mut E,
    env_id: &EnvId,
    policy: &mut dyn Policy,
    budget: Budget,
    rng: &mut Rng,
    on_episode: impl FnMut(&EpisodeRecord),
) -> Result<Vec<EpisodeRecord>> {
    let rngs = Rngs {
        episodes: rng,
        policy: None,
    };
    run(env, env_id, policy, budget, rngs, on_episode)
}

/// [`run_episodes`] with the starts and goals drawn from `episodes_rng` and the policy's
/// choices from `policy_rng`: policies run from the same `episodes_rng` state meet the
/// same start states and goals, episode by episode, whatever they do.
pub fn run_paired_episodes<E: GoalEnv + ?Sized>(
    env: &mut E,
    env_id: &EnvId,
    policy: &mut dyn Policy,
    budget: Budget,
    episodes_rng: &mut Rng,
    policy_rng: &mut Rng,
    on_episode: impl FnMut(&EpisodeRecord),
) -> Result<Vec<EpisodeRecord>> {
    let rngs = Rngs {
        episodes: episodes_rng,
        policy: Some(policy_rng),
    };
    run(env, env_id, policy, budget, rngs, on_episode)
}

/// Where an evaluation's randomness comes from: starts and goals, and the policy's
/// choices (the same stream when `policy` is `None`).
struct Rngs<'a> {
    episodes: &'a mut Rng,
    policy: Option<&'a mut Rng>,
}

fn run<E: GoalEnv + ?Sized>(
    env: &mut E,
    env_id: &EnvId,
    policy: &mut dyn Policy,
    budget: Budget,
    mut rngs: Rngs<'_>,
    mut on_episode: impl FnMut(&EpisodeRecord),
) -> Result<Vec<EpisodeRecord>> {
    budget.validate()?;
    let oracle = GroundTruth::new(env_id).ok();
    let fixed = env.fixed_goal();
    let mut records = Vec::new();
    let mut env_steps = 0;
    let mut empty_streak = 0;
    while !budget.spent(records.len(), env_steps) {
        let obs = env.reset(rngs.episodes);
        let goal = fixed
            .clone()
            .unwrap_or_else(|| env.sample_goal(rngs.episodes));
        let rng = match rngs.policy.as_deref_mut() {
            Some(r) => r,
            None => &mut *rngs.episodes,
        };
        let start = obs.clone();
        let rules = EpisodeRules {
            goal: Some(&goal),
            // Multi-goal episodes stop at success; fixed-goal tasks run to the env's own end.
            stop_at_goal: fixed.is_none(),
            max_steps: None,
        };
        let end = play_episode(env, obs, policy, rules, rng, |_, _, _| Ok(()))?;
        env_steps += end.length;
        // A budget of steps must run down: episodes that end at their start (every goal
        // reached at reset) would repeat for ever, and each keeps a record.
        empty_streak = if end.length == 0 { empty_streak + 1 } else { 0 };
        if matches!(budget, Budget::EnvSteps(_)) && empty_streak >= MAX_EMPTY_EPISODES {
            return Err(MadError::input(
                format!("the evaluation in {env_id}"),
                format!(
                    "ended {MAX_EMPTY_EPISODES} episodes in a row at their start (the goal reached at reset, so no step is taken and a budget of env steps never runs down); check the env's success test, or give a number of episodes"
                ),
            ));
        }
        if records.len() >= crate::limits::MAX_EPISODES {
            return Err(MadError::input(
                format!("the evaluation in {env_id}"),
                format!(
                    "ran {} episodes without spending its budget of env steps (`mad::limits::MAX_EPISODES`); give a number of episodes instead",
                    records.len()
                ),
            ));
        }
        let achieved = env.achieved_goal(&end.final_obs);
        let final_distance = match &oracle {
            Some(o) => o.distance(&end.final_obs, &goal).map(f64::from),
            None => Some(mad_envs::env::l2_distance(&achieved, &goal)),
        };
        let record = EpisodeRecord {
            episode: records.len(),
            length: end.length,
            success: end.success == Some(true),
            final_distance,
            final_l1: mad_envs::grid::coordinate_l1(&achieved, &goal),
            env_return: match fixed {
                Some(_) => end.env_return,
                None => end.goal_return.expect("the episode has a goal"),
            },
            optimal_length: oracle.as_ref().and_then(|o| o.distance(&start, &goal)),
            env_steps,
            start,
            goal,
        };
        on_episode(&record);
        records.push(record);
    }
    Ok(records)
}

/// A policy with the label its results go under.
pub struct NamedPolicy<'a> {
    /// The label (unique within one evaluation).
    pub label: String,
    /// The policy.
    pub policy: &'a mut dyn Policy,
}

/// One policy's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyResult {
    /// Its label.
    pub label: String,
    /// Every episode.
    pub episodes: Vec<EpisodeRecord>,
    /// Their summary.
    pub summary: GoalSummary,
}

/// Evaluate every policy in `policies` on `env` for `budget`. Every policy meets the same
/// start states and goals (drawn from `seed`'s evaluation stream, episode by episode) and
/// makes its choices from its own copy of `seed`'s policy stream.
/// `on_episode(label, record)` sees every episode.
pub fn evaluate<E: GoalEnv + ?Sized>(
    env: &mut E,
    env_id: &EnvId,
    policies: &mut [NamedPolicy<'_>],
    budget: Budget,
    seed: u64,
    mut on_episode: impl FnMut(&str, &EpisodeRecord),
) -> Result<Vec<PolicyResult>> {
    budget.validate()?;
    for (i, p) in policies.iter().enumerate() {
        if policies[..i].iter().any(|q| q.label == p.label) {
            return Err(MadError::setting(
                "policies",
                format!(
                    "the label `{}` is used twice; give each policy its own",
                    p.label
                ),
            ));
        }
    }
    let spec = env.spec().clone();
    for p in policies.iter() {
        if let Some(trained) = p.policy.trained_for() {
            trained.check(&spec, &p.label)?;
        }
    }
    let mut results = Vec::with_capacity(policies.len());
    for p in policies.iter_mut() {
        let label = p.label.clone();
        let episodes = run_paired_episodes(
            env,
            env_id,
            &mut *p.policy,
            budget,
            &mut stream(seed, Stream::Eval),
            &mut stream(seed, Stream::Policy),
            |r| on_episode(&label, r),
        )?;
        results.push(PolicyResult {
            summary: summarize(&episodes),
            label,
            episodes,
        });
    }
    Ok(results)
}

/// Mean and standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (population).
    pub std: f64,
}

/// Mean and standard deviation of `v`; `None` when it is empty.
pub fn mean_std(v: impl Iterator<Item = f64> + Clone) -> Option<MeanStd> {
    let n = v.clone().count();
    if n == 0 {
        return None;
    }
    let n = n as f64;
    let mean = v.clone().sum::<f64>() / n;
    let std = (v.map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    Some(MeanStd { mean, std })
}

/// A run's summary; a figure over no episodes is absent.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoalSummary {
    /// Episodes.
    pub episodes: usize,
    /// Environment steps.
    pub env_steps: usize,
    /// Fraction of successful episodes.
    pub success_rate: Option<f64>,
    /// Final distance to the goal, over the episodes where it is defined.
    pub final_distance: Option<MeanStd>,
    /// Final L1 distance to the goal in the env's own coordinates.
    pub final_l1: Option<MeanStd>,
    /// Episode length.
    pub length: Option<MeanStd>,
    /// Length of the successful episodes.
    pub success_length: Option<MeanStd>,
    /// Optimal length of the successful episodes' start-goal pairs (grids).
    pub success_optimal_length: Option<MeanStd>,
    /// The return (see [`EpisodeRecord::env_return`]).
    pub env_return: Option<MeanStd>,
}

/// Summarize episode records.
pub fn summarize(records: &[EpisodeRecord]) -> GoalSummary {
    let ok: Vec<&EpisodeRecord> = records.iter().filter(|r| r.success).collect();
    let optimal: Option<Vec<f64>> = ok.iter().map(|r| r.optimal_length.map(f64::from)).collect();
    GoalSummary {
        episodes: records.len(),
        env_steps: records.last().map_or(0, |r| r.env_steps),
        success_rate: (!records.is_empty()).then(|| ok.len() as f64 / records.len() as f64),
        final_distance: mean_std(records.iter().filter_map(|r| r.final_distance)),
        final_l1: mean_std(records.iter().map(|r| r.final_l1)),
        length: mean_std(records.iter().map(|r| r.length as f64)),
        success_length: mean_std(ok.iter().map(|r| r.length as f64)),
        success_optimal_length: optimal.and_then(|v| mean_std(v.into_iter())),
        env_return: mean_std(records.iter().map(|r| r.env_return)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mad_envs::Env;

    fn record(success: bool, optimal: Option<u32>) -> EpisodeRecord {
        EpisodeRecord {
            episode: 0,
            length: 10,
            success,
            final_distance: None,
            final_l1: 2.0,
            env_return: -10.0,
            optimal_length: optimal,
            env_steps: 10,
            start: vec![0.0, 0.0],
            goal: vec![1.0, 1.0],
        }
    }

    /// Always the same action.
    struct Constant;

    impl Policy for Constant {
        fn name(&self) -> String {
            "constant".into()
        }
        fn act(&mut self, _obs: &[f32], _rng: &mut Rng) -> Result<mad_envs::SpaceSample> {
            Ok(mad_envs::SpaceSample::Discrete(1))
        }
    }

    #[test]
    fn distances_come_in_steps_and_in_the_envs_own_units() {
        let id = EnvId::GridWorldV1;
        let mut env = id.make().unwrap();
        let mut random = crate::policy::RandomPolicy::new(env.spec().action_space.clone());
        let mut rng = stream(0, Stream::Eval);
        let records = run_episodes(
            &mut env,
            &id,
            &mut random,
            Budget::Episodes(30),
            &mut rng,
            |_| {},
        )
        .unwrap();
        for r in &records {
            let steps = r.final_distance.expect("the lattice has ground truth");
            assert_eq!(r.final_l1, 0.5 * steps, "episode {}", r.episode);
            assert_eq!(
                r.start,
                vec![0.0, 0.0],
                "every episode starts at the origin"
            );
        }
        assert!(records.iter().any(|r| r.final_l1 > 0.0));
    }

    #[test]
    fn every_policy_meets_the_same_starts_and_goals() {
        let id = EnvId::GridWorldV0;
        let mut env = id.make().unwrap();
        let mut random = crate::policy::RandomPolicy::new(env.spec().action_space.clone());
        let mut constant = Constant;
        let mut policies = [
            NamedPolicy {
                label: "random".into(),
                policy: &mut random,
            },
            NamedPolicy {
                label: "constant".into(),
                policy: &mut constant,
            },
        ];
        let results = evaluate(
            &mut env,
            &id,
            &mut policies,
            Budget::EnvSteps(400),
            3,
            |_, _| {},
        )
        .unwrap();
        let (a, b) = (&results[0].episodes, &results[1].episodes);
        let n = a.len().min(b.len());
        assert!(n >= 8, "{n} episodes");
        for k in 0..n {
            assert_eq!(
                (&a[k].start, &a[k].goal),
                (&b[k].start, &b[k].goal),
                "episode {k}"
            );
        }
        assert!(a[1..n].iter().any(|r| r.goal != a[0].goal), "goals vary");
        // The policies did act differently.
        assert_ne!(
            a.iter().map(|r| r.final_distance).collect::<Vec<_>>(),
            b.iter().map(|r| r.final_distance).collect::<Vec<_>>()
        );
    }

    #[test]
    fn figures_over_no_episodes_are_absent() {
        let s = summarize(&[record(false, Some(3)), record(false, Some(4))]);
        assert_eq!(s.success_rate, Some(0.0));
        assert_eq!(s.success_length, None);
        assert_eq!(s.success_optimal_length, None);
        assert_eq!(s.final_distance, None);
        assert_eq!(s.length.map(|m| m.mean), Some(10.0));
        let empty = summarize(&[]);
        assert_eq!((empty.success_rate, empty.length), (None, None));
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("\"success_length\":null"), "{json}");
    }

    #[test]
    fn optimal_length_needs_every_successful_episode() {
        let s = summarize(&[record(true, Some(3)), record(true, None)]);
        assert_eq!(s.success_optimal_length, None);
        let s = summarize(&[record(true, Some(3)), record(true, Some(5))]);
        assert_eq!(s.success_optimal_length.map(|m| m.mean), Some(4.0));
    }
}
