//! The one policy interface, and the one episode loop every caller shares: data
//! collection, rollouts and goal-reaching evaluation.
//!
//! A [`Policy`] is goal-conditioned: it is told the goal at the start of each episode
//! (the env's fixed goal on single-goal tasks, none when collecting reward-free data),
//! returns actions as [`SpaceSample`]s (discrete or continuous), and sees every transition
//! its actions made, so a learning agent can train while it acts.
//!
//! [`PolicySpec`] (`spec`) is the one way to name a trained policy: `random`,
//! `plan-dist:PHI,RHO[,PLANNER[,DATA]]`, `gcsl:DIR[,greedy|sample]`, `ddqn:DIR`, `ddpg:DIR`.

mod spec;

pub use spec::{LoadedPolicy, PolicySpec};

use crate::error::{MadError, Result};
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

    /// The env a trained policy was trained for, which [`crate::eval::evaluate`] compares
    /// with the env it runs in; `None` for a policy that fits any env (random, a caller's
    /// own).
    fn trained_for(&self) -> Option<TrainedFor> {
        None
    }
}

/// What a trained policy knows of the env it was trained for (see [`Policy::trained_for`]).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainedFor {
    /// The env id of its data or training run (`CartPole-v1`).
    pub env_id: String,
    /// The observation width it takes.
    pub obs_dim: usize,
    /// The actions it takes.
    pub actions: TrainedActions,
}

/// The actions a trained policy takes.
#[derive(Debug, Clone, PartialEq)]
pub enum TrainedActions {
    /// Actions of exactly this space (the env's, or its discretisation's).
    Space(Space),
    /// Continuous actions from this list (ρ's planning candidates, GCSL's action grid):
    /// each must lie in the env's Box action space.
    Candidates(Vec<Vec<f32>>),
}

impl TrainedFor {
    /// An error unless `env` is the env the policy was trained for: the same id, the
    /// observation width and actions that belong to its action space. `policy` names the
    /// policy in the error.
    pub fn check(&self, env: &mad_envs::EnvSpec, policy: &str) -> Result<()> {
        let mismatch = |reason: String| {
            MadError::mismatch(format!("policy `{policy}` and the env {}", env.id), reason)
        };
        if self.env_id != env.id {
            return Err(mismatch(format!(
                "the policy was trained on {}, not {}; evaluate it on its own env",
                self.env_id, env.id
            )));
        }
        let obs_dim = env.observation_space.flat_dim();
        if self.obs_dim != obs_dim {
            return Err(mismatch(format!(
                "the policy takes observations of {} values, the env's have {obs_dim}",
                self.obs_dim
            )));
        }
        match &self.actions {
            TrainedActions::Space(space) if *space != env.action_space => Err(mismatch(format!(
                "the policy acts in {space}, the env in {}",
                env.action_space
            ))),
            TrainedActions::Space(_) => Ok(()),
            TrainedActions::Candidates(candidates) => {
                if !matches!(env.action_space, Space::Box { .. }) {
                    return Err(mismatch(format!(
                        "the policy takes continuous actions, the env's are {}",
                        env.action_space
                    )));
                }
                match candidates
                    .iter()
                    .position(|c| !env.action_space.contains(c))
                {
                    None => Ok(()),
                    Some(k) => Err(mismatch(format!(
                        "its action {k} ({:?}) lies outside the env's action space {}",
                        candidates[k], env.action_space
                    ))),
                }
            }
        }
    }
}

/// An error unless `action`, from `policy`, can be stepped in an env of `space`: a
/// discrete index below its size, or a continuous action of its width. Envs panic on
/// anything else, which would be the caller's bug; a policy's action is input.
fn check_action(space: &Space, action: &SpaceSample, policy: &dyn Policy) -> Result<()> {
    let fits = match (space, action) {
        (Space::Discrete { n }, SpaceSample::Discrete(a)) => a < n,
        // Outside the box is allowed: the envs clip it, as Gymnasium's do (DDPG's
        // exploration noise relies on that). NaN or ±∞ would silently poison the episode.
        (Space::Box { .. }, SpaceSample::Continuous(x)) => {
            x.len() == space.flat_dim() && x.iter().all(|v| v.is_finite())
        }
        _ => false,
    };
    if fits {
        return Ok(());
    }
    Err(MadError::input(
        format!("policy `{}`'s action {action:?}", policy.name()),
        format!("is not in the env's action space {space}"),
    ))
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
        check_action(&env.spec().action_space, &action, policy)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seed::{stream, Stream};
    use mad_envs::{Env, EnvId};

    /// Always the same action.
    struct Fixed(SpaceSample);

    impl Policy for Fixed {
        fn name(&self) -> String {
            "fixed".into()
        }
        fn act(&mut self, _obs: &[f32], _rng: &mut Rng) -> Result<SpaceSample> {
            Ok(self.0.clone())
        }
    }

    fn play(id: EnvId, action: SpaceSample) -> Result<EpisodeEnd> {
        let mut env = id.make()?;
        let mut rng = stream(0, Stream::Eval);
        let obs = env.reset(&mut rng);
        let rules = EpisodeRules {
            goal: None,
            stop_at_goal: false,
            max_steps: Some(3),
        };
        play_episode(
            &mut env,
            obs,
            &mut Fixed(action),
            rules,
            &mut rng,
            |_, _, _| Ok(()),
        )
    }

    #[test]
    fn actions_outside_the_action_space_are_refused_and_out_of_the_box_clipped() {
        for (id, action) in [
            (EnvId::CartPoleV1, SpaceSample::Discrete(2)),
            (EnvId::PendulumV1, SpaceSample::Continuous(vec![f32::NAN])),
            (
                EnvId::PendulumV1,
                SpaceSample::Continuous(vec![f32::INFINITY]),
            ),
            (EnvId::PendulumV1, SpaceSample::Continuous(vec![0.0, 0.0])),
            (EnvId::PendulumV1, SpaceSample::Discrete(0)),
        ] {
            let err = play(id, action.clone()).unwrap_err().to_string();
            assert!(
                err.contains("is not in the env's action space"),
                "{action:?}: {err}"
            );
        }
        // A torque past the box is the box's edge, as in Gymnasium's Pendulum.
        let past = play(EnvId::PendulumV1, SpaceSample::Continuous(vec![100.0])).unwrap();
        let edge = play(EnvId::PendulumV1, SpaceSample::Continuous(vec![2.0])).unwrap();
        assert_eq!(past.final_obs, edge.final_obs);
        assert_eq!(past.length, 3);
    }
}
