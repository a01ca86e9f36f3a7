//! `mad envs`: every registered environment with its spaces and time limit.

use anyhow::Context;
use mad_envs::{Env, EnvId, EnvOptions, RegisteredEnv, Space};

/// Build `id`, with `max_steps` (if given) replacing its registered time limit.
pub fn make_env(id: &str, max_steps: Option<usize>) -> anyhow::Result<RegisteredEnv> {
    let id: EnvId = id.parse()?;
    anyhow::ensure!(max_steps != Some(0), "--max-steps must be at least 1");
    id.make_with(&EnvOptions {
        max_steps,
        ..EnvOptions::default()
    })
    .with_context(|| format!("building environment {id} (--max-steps)"))
}

/// Refuse `values` as an observation of `space` unless it has the space's size and lies
/// within its bounds, naming `what` (the flag or file it came from) and the bounds.
pub fn check_observation(space: &Space, values: &[f32], what: &str) -> anyhow::Result<()> {
    let fmt = |v: &[f32]| {
        v.iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    match space {
        Space::Box { low, high, .. } => {
            anyhow::ensure!(
                values.len() == low.len(),
                "{what}: {} values, but the env's observations have {}",
                values.len(),
                low.len()
            );
            for (i, ((&x, &lo), &hi)) in values.iter().zip(low).zip(high).enumerate() {
                anyhow::ensure!(
                    (lo..=hi).contains(&x),
                    "{what}: component {i} is {x}, outside the env's observation bounds [{lo}, {hi}] \
                     (low [{}], high [{}])",
                    fmt(low),
                    fmt(high)
                );
            }
        }
        Space::Discrete { n } => {
            anyhow::ensure!(
                values.len() == 1 && values[0].fract() == 0.0 && (0.0..*n as f32).contains(&values[0]),
                "{what}: [{}] is not an observation of the env's space Discrete({n}) (one integer in 0..{n})",
                fmt(values)
            );
        }
    }
    Ok(())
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
