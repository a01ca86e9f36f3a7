//! `mad envs`: every registered environment with its spaces and time limit.

use anyhow::Context;
use mad_envs::{Env, EnvId, RegisteredEnv, TimeLimit};

/// Build `id`, with `max_steps` (if given) replacing its registered time limit.
pub fn make_env(id: &str, max_steps: Option<usize>) -> anyhow::Result<RegisteredEnv> {
    let id: EnvId = id.parse()?;
    let env = id
        .make()
        .with_context(|| format!("building environment {id}"))?;
    Ok(match max_steps {
        Some(0) => anyhow::bail!("--max-steps must be at least 1"),
        Some(m) => TimeLimit::with_limit(env.into_inner(), m),
        None => env,
    })
}

pub fn run() -> anyhow::Result<()> {
    println!(
        "{:<20} {:<10} {:<8} {:<22} observation space",
        "id", "limit", "obs dim", "action space"
    );
    for id in EnvId::BUILTIN {
        let env = id.make()?;
        let spec = env.spec();
        let limit = spec
            .max_episode_steps
            .map_or_else(|| "none".to_string(), |m| m.to_string());
        println!(
            "{:<20} {:<10} {:<8} {:<22} {}",
            spec.id,
            limit,
            spec.observation_space.flat_dim(),
            spec.action_space.to_string(),
            spec.observation_space
        );
    }
    println!(
        "{:<20} {:<10} {:<8} {:<22} Box(cell coordinates of the map)",
        "grid:PATH", "50", "2", "Discrete(4)"
    );
    Ok(())
}
