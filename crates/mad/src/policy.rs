//! The one policy interface, and the one episode loop every caller shares: data
//! collection, rollouts and goal-reaching evaluation.
//!
//! A [`Policy`] is goal-conditioned: it is told the goal at the start of each episode
//! (the env's fixed goal on single-goal tasks, none when collecting reward-free data),
//! returns actions as [`SpaceSample`]s (discrete or continuous), and sees every transition
//! its actions made, so a learning agent can train while it acts.

use crate::error::Result;
use mad_envs::{GoalEnv, Rng, Space, SpaceSample, Step};

/// What a policy is told when an episode starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeStart<'a> {
    /// The goal (in the env's goal coordinates), if the episode has one.
    pub goal: Option<&'a [f32]>,
    /// The episode's step limit, if any (a horizon-conditioned policy counts down from it).
    pub max_steps: Option<usize>,
}

/// Chooses actions toward a goal.
pub trait Policy {
    /// A short name: a dataset's collector, an evaluation's default label.
    fn name(&self) -> String;

    /// Called at the start of every episode.
    fn start_episode(&mut self, _start: &EpisodeStart<'_>) -> Result<()> {
        Ok(())
    }

    /// The action for `obs`.
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Result<SpaceSample>;

    /// Called after every step with the transition it made. Learning agents train here;
    /// fixed policies ignore it.
    fn observe(&mut self, _obs: &[f32], _action: &SpaceSample, _step: &Step) -> Result<()> {
        Ok(())
    }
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
    fn act(&mut self, _obs: &[f32], rng: &mut Rng) -> Result<SpaceSample> {
        Ok(self.space.sample(rng))
    }
}

/// How [`play_episode`] runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeRules<'a> {
    /// The episode's goal, passed to the policy.
    pub goal: Option<&'a [f32]>,
    /// End the episode (before acting) once the goal is reached: multi-goal tasks.
    pub stop_at_goal: bool,
    /// Cut the episode after this many steps (on top of the env's own time limit); a cut
    /// counts as a truncation.
    pub max_steps: Option<usize>,
}

/// How an episode ended.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeEnd {
    /// The last observation.
    pub final_obs: Vec<f32>,
    /// Steps taken.
    pub length: usize,
    /// The env's rewards summed (classic control's figure of merit).
    pub env_return: f64,
    /// The goal-conditioned rewards `compute_reward(achieved(s′), goal)` summed, with a goal.
    pub goal_return: Option<f64>,
    /// Ended inside the MDP.
    pub terminated: bool,
    /// Cut by a time limit.
    pub truncated: bool,
    /// Whether the last observation reaches the goal, with a goal.
    pub success: Option<bool>,
}

/// Play one episode of `policy` from `obs` (the observation `env.reset` returned), with
/// `rng` for the policy's choices. `on_step(obs, action, step)` sees every transition.
pub fn play_episode<E: GoalEnv + ?Sized>(
    env: &mut E,
    obs: Vec<f32>,
    policy: &mut dyn Policy,
    rules: EpisodeRules<'_>,
    rng: &mut Rng,
    mut on_step: impl FnMut(&[f32], &SpaceSample, &Step) -> Result<()>,
) -> Result<EpisodeEnd> {
    policy.start_episode(&EpisodeStart {
        goal: rules.goal,
        max_steps: rules.max_steps.or(env.spec().max_episode_steps),
    })?;
    let reached = |env: &E, obs: &[f32]| {
        rules
            .goal
            .map(|g| env.is_success(&env.achieved_goal(obs), g))
    };
    let mut obs = obs;
    let (mut length, mut env_return) = (0, 0.0);
    let mut goal_return = rules.goal.map(|_| 0.0);
    let (mut terminated, mut truncated) = (false, false);
    loop {
        if rules.stop_at_goal && reached(env, &obs) == Some(true) {
            break;
        }
        if rules.max_steps.is_some_and(|m| length >= m) {
            truncated = true;
            break;
        }
        let action = policy.act(&obs, rng)?;
        let step = env.step(action.as_action());
        policy.observe(&obs, &action, &step)?;
        on_step(&obs, &action, &step)?;
        length += 1;
        env_return += step.reward;
        if let (Some(r), Some(g)) = (goal_return.as_mut(), rules.goal) {
            *r += env.compute_reward(&env.achieved_goal(&step.obs), g);
        }
        let done = step.done();
        (terminated, truncated) = (step.terminated, step.truncated);
        obs = step.obs;
        if done {
            break;
        }
    }
    Ok(EpisodeEnd {
        success: reached(env, &obs),
        final_obs: obs,
        length,
        env_return,
        goal_return,
        terminated,
        truncated,
    })
}
