//! `mad rollout`: run a policy and report per-episode figures.

use clap::{Args, ValueEnum};
use mad::policy::{play_episode, EpisodeRules, Policy, RandomPolicy};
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
    /// Run the greedy policy of a trained agent (`mad agent train`) instead of `--policy`.
    #[arg(long, value_name = "DIR")]
    agent: Option<std::path::PathBuf>,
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

/// Running sums of the episodes' figures: what the summary line needs, without keeping
/// one record per episode.
#[derive(Debug, Default)]
struct Totals {
    n: usize,
    returns: f64,
    squared_returns: f64,
    lengths: f64,
}

/// Run `n_episodes` episodes of `policy` (resets from the seed's env stream, actions
/// from its policy stream) through the library's episode loop, handing each to
/// `on_episode` as it ends (nothing is kept per episode).
pub fn rollouts(
    env: &mut RegisteredEnv,
    policy: &mut dyn Policy,
    n_episodes: usize,
    seed: u64,
    mut on_episode: impl FnMut(usize, &EpisodeResult),
) -> anyhow::Result<()> {
    let mut env_rng = stream(seed, Stream::Env);
    let mut policy_rng = stream(seed, Stream::Policy);
    let rules = EpisodeRules {
        goal: None,
        stop_at_goal: false,
        max_steps: None,
    };
    for i in 0..n_episodes {
        let obs = env.reset(&mut env_rng);
        let end = play_episode(env, obs, policy, rules, &mut policy_rng, |_, _, _| Ok(()))?;
        on_episode(
            i,
            &EpisodeResult {
                episode_return: end.env_return,
                length: end.length,
                terminated: end.terminated,
            },
        );
    }
    Ok(())
}

pub fn run(args: &RolloutArgs) -> anyhow::Result<()> {
    mad::limits::check_size("episodes", args.episodes, mad::limits::MAX_EPISODES)
        .map_err(|e| anyhow::anyhow!("invalid --episodes {}: {e}", args.episodes))?;
    let mut env = crate::envs_cmd::make_env(&args.env, args.max_steps)?;
    let mut policy: Box<dyn Policy> = match (&args.agent, args.policy) {
        (Some(dir), _) => {
            let spec = mad::agents::load_spec(dir)?;
            anyhow::ensure!(
                spec.env_id == env.spec().id,
                "the agent in {} was trained on {}, not {}",
                dir.display(),
                spec.env_id,
                env.spec().id
            );
            mad::agents::load_policy(dir)?
        }
        (None, PolicyKind::Random) => Box::new(RandomPolicy::new(env.spec().action_space.clone())),
    };
    println!(
        "{:>8} {:>12} {:>8} {:>10}",
        "episode", "return", "length", "end"
    );
    let mut t = Totals::default();
    rollouts(
        &mut env,
        policy.as_mut(),
        args.episodes,
        args.seed,
        |i, r| {
            let end = if r.terminated {
                "terminated"
            } else {
                "truncated"
            };
            println!(
                "{i:>8} {:>12.3} {:>8} {end:>10}",
                r.episode_return, r.length
            );
            t.n += 1;
            t.returns += r.episode_return;
            t.squared_returns += r.episode_return * r.episode_return;
            t.lengths += r.length as f64;
        },
    )?;
    let n = t.n as f64;
    let mean = t.returns / n;
    let var = (t.squared_returns / n - mean * mean).max(0.0);
    println!(
        "{}: {} episodes, return {mean:.3} ± {:.3} (mean ± std), length {:.1}",
        env.spec().id,
        t.n,
        var.sqrt(),
        t.lengths / n
    );
    Ok(())
}
