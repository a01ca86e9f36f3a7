//! Data collection: run a policy in an environment and record its trajectories.
//!
//! A [`Policy`] is the pluggable piece: the random policy lives here, and learning agents
//! (DDQN, DDPG) implement the same trait, seeing every transition through
//! [`Policy::observe`] so they can learn while they collect, as the paper's datasets were made.

use super::{Actions, Dataset, DatasetMeta, Provenance, Trajectory};
use crate::error::Result;
use crate::seed::{stream, Stream};
use mad_envs::{Env, Rng, Space, SpaceSample, Step};

/// Chooses actions from observations.
pub trait Policy {
    /// A short name recorded as the dataset's collector.
    fn name(&self) -> String;

    /// The action for `obs`.
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> SpaceSample;

    /// Called after every step with the transition it made. Learning agents train here;
    /// fixed policies ignore it.
    fn observe(&mut self, _obs: &[f32], _action: &SpaceSample, _step: &Step) {}
}

/// Uniform random actions from the action space.
#[derive(Debug, Clone)]
pub struct RandomPolicy {
    space: Space,
}

impl RandomPolicy {
    /// A random policy over `space`.
    pub fn new(space: Space) -> Self {
        RandomPolicy { space }
    }
}

impl Policy for RandomPolicy {
    fn name(&self) -> String {
        "random".into()
    }
    fn act(&mut self, _obs: &[f32], rng: &mut Rng) -> SpaceSample {
        self.space.sample(rng)
    }
}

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

/// Run `policy` in `env` for `config.n_episodes` episodes. `env` should carry its time
/// limit (a [`mad_envs::RegisteredEnv`]); `on_episode(k, steps)` is called after each.
pub fn collect<E: Env + ?Sized>(
    env: &mut E,
    env_id: &str,
    policy: &mut dyn Policy,
    config: CollectConfig,
    mut on_episode: impl FnMut(usize, usize),
) -> Result<Dataset> {
    let spec = env.spec().clone();
    let mut env_rng = stream(config.seed, Stream::Env);
    let mut policy_rng = stream(config.seed, Stream::Policy);
    let meta = DatasetMeta::new(
        env_id,
        spec.observation_space.clone(),
        spec.action_space.clone(),
        Provenance {
            collector: policy.name(),
            seed: Some(config.seed),
            mad_version: env!("CARGO_PKG_VERSION").into(),
            notes: String::new(),
        },
    );
    let mut dataset = Dataset::new(meta);
    let limit = config.max_steps.or(spec.max_episode_steps);
    if let Some(limit) = limit {
        dataset.reserve(config.n_episodes * (limit + 1));
    }
    let obs_dim = spec.observation_space.flat_dim();
    for k in 0..config.n_episodes {
        let mut obs = env.reset(&mut env_rng);
        let mut t = Trajectory {
            obs_dim,
            observations: obs.clone(),
            actions: Actions::for_space(&spec.action_space),
            rewards: Vec::new(),
            terminated: false,
            truncated: false,
        };
        loop {
            let action = policy.act(&obs, &mut policy_rng);
            let step = env.step(action.as_action());
            policy.observe(&obs, &action, &step);
            t.observations.extend_from_slice(&step.obs);
            match (&mut t.actions, &action) {
                (Actions::Discrete(v), SpaceSample::Discrete(a)) => v.push(*a as i64),
                (Actions::Continuous { values, .. }, SpaceSample::Continuous(x)) => {
                    values.extend_from_slice(x)
                }
                _ => panic!("{}: policy returned an action of the wrong kind", spec.id),
            }
            t.rewards.push(step.reward as f32);
            let cut = config.max_steps.is_some_and(|m| t.rewards.len() >= m);
            if step.done() || cut {
                t.terminated = step.terminated;
                t.truncated = step.truncated || (cut && !step.terminated);
                break;
            }
            obs = step.obs;
        }
        on_episode(k, t.len());
        dataset.push(&t)?;
    }
    Ok(dataset)
}
