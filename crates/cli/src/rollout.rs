//! `mad rollout`: run a policy and report per-episode figures.

use crate::progress;
use clap::{Args, ValueEnum};
use mad::seed::{stream, Stream};
use mad_envs::{Env, RegisteredEnv};

/// Which policy drives the rollout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PolicyKind {
    /// Uniform random actions from the action space.
    Random,
}

#[derive(Debug, Args)]
pub struct RolloutArgs {
    /// Environment id (see `mad envs`), or `grid:PATH` for a map file.
    #[arg(long)]
    env: String,
    /// The policy.
    #[arg(long, value_enum, default_value_t = PolicyKind::Random)]
    policy: PolicyKind,
    /// Number of episodes.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Master seed (split into the env and policy streams).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Override the registered time limit.
    #[arg(long)]
    max_steps: Option<usize>,
}

/// What one episode produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeResult {
    /// Sum of rewards.
    pub episode_return: f64,
    /// Number of steps.
    pub length: usize,
    /// Whether it ended by termination (rather than truncation).
    pub terminated: bool,
}

/// Run `n_episodes` episodes of the random policy.
pub fn random_rollouts(
    env: &mut RegisteredEnv,
    n_episodes: usize,
    seed: u64,
) -> Vec<EpisodeResult> {
    let mut env_rng = stream(seed, Stream::Env);
    let mut policy_rng = stream(seed, Stream::Policy);
    let action_space = env.spec().action_space.clone();
    let pb = progress::bar(n_episodes as u64, "episodes");
    let mut results = Vec::with_capacity(n_episodes);
    for _ in 0..n_episodes {
        env.reset(&mut env_rng);
        let mut result = EpisodeResult {
            episode_return: 0.0,
            length: 0,
            terminated: false,
        };
        loop {
            let action = action_space.sample(&mut policy_rng);
            let step = env.step(action.as_action());
            result.episode_return += step.reward;
            result.length += 1;
            if step.done() {
                result.terminated = step.terminated;
                break;
            }
        }
        results.push(result);
        pb.inc(1);
    }
    pb.finish_and_clear();
    results
}

fn report(id: &str, results: &[EpisodeResult]) {
    println!(
        "{:>8} {:>12} {:>8} {:>10}",
        "episode", "return", "length", "end"
    );
    for (i, r) in results.iter().enumerate() {
        let end = if r.terminated {
            "terminated"
        } else {
            "truncated"
        };
        println!(
            "{i:>8} {:>12.3} {:>8} {end:>10}",
            r.episode_return, r.length
        );
    }
    let n = results.len() as f64;
    let mean = results.iter().map(|r| r.episode_return).sum::<f64>() / n;
    let var = results
        .iter()
        .map(|r| (r.episode_return - mean).powi(2))
        .sum::<f64>()
        / n;
    let mean_len = results.iter().map(|r| r.length as f64).sum::<f64>() / n;
    println!(
        "{id}: {} episodes, return {mean:.3} ± {:.3} (mean ± std), length {mean_len:.1}",
        results.len(),
        var.sqrt()
    );
}

pub fn run(args: &RolloutArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        anyhow::bail!("--episodes must be at least 1");
    }
    let mut env = crate::envs_cmd::make_env(&args.env, args.max_steps)?;
    let results = match args.policy {
        PolicyKind::Random => random_rollouts(&mut env, args.episodes, args.seed),
    };
    report(&env.spec().id, &results);
    Ok(())
}
