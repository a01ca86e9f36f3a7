//! Data collection: run a policy in an environment and record its trajectories, through
//! the shared episode loop ([`crate::policy::play_episode`]). Any [`Policy`] collects: the
//! random one, and learning agents, which see every transition through
//! [`Policy::observe`] and so learn while they collect, as the paper's datasets were made.

use super::{Actions, Dataset, DatasetMeta, Provenance, Trajectory};
use crate::error::{MadError, Result};
use crate::limits::{check_size, MAX_DATASET_ROWS};
use crate::policy::{play_episode, EpisodeRules, Policy};
use crate::seed::{stream, Stream};
use mad_envs::{GoalEnv, SpaceSample};

/// What to collect.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CollectConfig {
    /// Number of episodes (= trajectories).
    pub n_episodes: usize,
    /// Cut episodes after this many steps (on top of the env's own time limit).
    pub max_steps: Option<usize>,
    /// Master seed: resets use its `env` stream, the policy its `policy` stream.
    pub seed: u64,
}

/// The most rows a collection reserves before its first episode; past it the dataset
/// grows as it fills (the bound on the rows themselves is [`MAX_DATASET_ROWS`]).
const RESERVE_ROWS: usize = 1 << 20;

impl CollectConfig {
    /// An error naming `n_episodes` or `max_steps` unless each is at least 1 and the
    /// rows they can make (`n_episodes` × (the episode limit + 1), the limit being
    /// `max_steps` or else the env's `episode_limit`) are at most [`MAX_DATASET_ROWS`].
    pub fn validate(&self, episode_limit: Option<usize>) -> Result<()> {
        check_size("n_episodes", self.n_episodes, MAX_DATASET_ROWS)?;
        if let Some(steps) = self.max_steps {
            check_size("max_steps", steps, MAX_DATASET_ROWS)?;
        }
        let Some(limit) = self.max_steps.or(episode_limit) else {
            return Ok(());
        };
        match self.n_episodes.checked_mul(limit.saturating_add(1)) {
            Some(rows) if rows <= MAX_DATASET_ROWS => Ok(()),
            _ => Err(MadError::setting(
                "n_episodes",
                format!(
                    "{} episodes of up to {limit} steps can make more than the {MAX_DATASET_ROWS} \
                     dataset rows allowed (`mad::limits::MAX_DATASET_ROWS`); collect fewer episodes",
                    self.n_episodes
                ),
            )),
        }
    }
}

/// Run `policy` in `env` for `config.n_episodes` episodes. `env` should carry its time
/// limit (a [`mad_envs::RegisteredEnv`]); its spec's `action_bins` go into the dataset's
/// metadata. `on_episode(k, steps)` is called after each.
pub fn collect<E: GoalEnv + ?Sized>(
    env: &mut E,
    env_id: &str,
    policy: &mut dyn Policy,
    config: CollectConfig,
    on_episode: impl FnMut(usize, usize),
) -> Result<Dataset> {
    collect_after_warmup(env, env_id, policy, config, 0, on_episode)
}

/// [`collect`], after `warmup_episodes` episodes that the policy plays (and, a learning
/// agent, learns from) but that are not recorded: the authors' collector for Table 1
/// recorded a learning agent's episodes from its 41st on. `on_episode` sees recorded
/// episodes only.
pub fn collect_after_warmup<E: GoalEnv + ?Sized>(
    env: &mut E,
    env_id: &str,
    policy: &mut dyn Policy,
    config: CollectConfig,
    warmup_episodes: usize,
    mut on_episode: impl FnMut(usize, usize),
) -> Result<Dataset> {
    let spec = env.spec().clone();
    config.validate(spec.max_episode_steps)?;
    let mut env_rng = stream(config.seed, Stream::Env);
    let mut policy_rng = stream(config.seed, Stream::Policy);
    let mut meta = DatasetMeta::new(
        env_id,
        spec.observation_space.clone(),
        spec.action_space.clone(),
        Provenance {
            collector: policy.name(),
            seed: Some(config.seed),
            mad_version: env!("CARGO_PKG_VERSION").into(),
            notes: if warmup_episodes > 0 {
                format!("recorded after {warmup_episodes} warm-up episodes")
            } else {
                String::new()
            },
        },
    );
    meta.action_bins = spec.action_bins;
    let mut dataset = Dataset::new(meta);
    let limit = config.max_steps.or(spec.max_episode_steps);
    if let Some(limit) = limit {
        // `validate` bounded the product.
        dataset.reserve((config.n_episodes * (limit + 1)).min(RESERVE_ROWS));
    }
    let obs_dim = spec.observation_space.flat_dim();
    let rules = EpisodeRules {
        goal: None,
        stop_at_goal: false,
        max_steps: config.max_steps,
    };
    for k in 0..warmup_episodes + config.n_episodes {
        let obs = env.reset(&mut env_rng);
        if k < warmup_episodes {
            play_episode(env, obs, policy, rules, &mut policy_rng, |_, _, _| Ok(()))?;
            continue;
        }
        let mut t = Trajectory {
            obs_dim,
            observations: obs.clone(),
            actions: Actions::for_space(&spec.action_space),
            rewards: Vec::new(),
            terminated: false,
            truncated: false,
        };
        let end = play_episode(
            env,
            obs,
            policy,
            rules,
            &mut policy_rng,
            |_, action, step| {
                t.observations.extend_from_slice(&step.obs);
                match (&mut t.actions, action) {
                    (Actions::Discrete(v), SpaceSample::Discrete(a)) => v.push(*a as i64),
                    (Actions::Continuous { values, .. }, SpaceSample::Continuous(x)) => {
                        values.extend_from_slice(x)
                    }
                    _ => panic!("{}: policy returned an action of the wrong kind", spec.id),
                }
                t.rewards.push(step.reward as f32);
                Ok(())
            },
        )?;
        (t.terminated, t.truncated) = (end.terminated, end.truncated);
        on_episode(k - warmup_episodes, t.len());
        dataset.push(&t)?;
    }
    Ok(dataset)
}
