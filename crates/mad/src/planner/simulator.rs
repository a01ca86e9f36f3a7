//! Plan-Dist through the true simulator: Algorithm 1 with a copy of the env in place of ρ.
//!
//! The probe that tests φ alone. Each decision sets the copy to the state the current
//! observation determines ([`mad_envs::Env::state_from_observation`]), rolls out N uniform
//! sequences of H of ρ's candidate actions in it, and scores a sequence as Algorithm 1
//! does, Σ_{k=0..H} d̂(s_k, g) with the start state counted, but over the *visited states*
//! φ(s_k) instead of ρ's predicted latents; the first action of the lowest sum is taken.
//! So a planner that fails with ρ and succeeds here fails through ρ, and one that fails
//! here fails through φ (or the horizon).
//!
//! Not the paper's (the paper plans with ρ); the 2025 MAD paper plans so. A sequence whose
//! rollout ends inside the MDP (CartPole's pole falls) stays in its last state: the rest of
//! its steps count that state's distance again.

use super::PlannerConfig;
use crate::dynamics::LatentDynamics;
use crate::embedding::Embedding;
use crate::error::{MadError, Result};
use crate::nn::Matrix;
use crate::policy::{EpisodeStart, Policy, TrainedActions, TrainedFor};
use mad_envs::{GoalEnv, Rng, SpaceSample};
use rand::Rng as _;

/// The largest N·(H + 1) states one decision may visit (and encode in one batch): the
/// planner's bound, [`crate::limits::MAX_PLAN_ENTRIES`].
pub const MAX_ROLLOUT_STATES: usize = crate::limits::MAX_PLAN_ENTRIES;

/// Algorithm 1 planned through a copy of the env (see the module docs).
pub struct SimulatorPlanDist {
    n_sequences: usize,
    horizon: usize,
    embedding: Embedding,
    actions: Vec<SpaceSample>,
    model: Box<dyn GoalEnv + Send>,
    goal_codes: Option<Matrix<f32>>,
}

impl SimulatorPlanDist {
    /// Plan with `config`'s N and H (Algorithm 1's argmin; other selections are refused)
    /// over `dynamics`' candidate actions, in `model`, a copy of the env the policy acts in
    /// (the same wrappers, no time limit).
    ///
    /// # Errors
    /// A selection other than Algorithm 1's, invalid N or H, an env whose observation does
    /// not determine its state, or φ and ρ of another env.
    pub fn new(
        config: &PlannerConfig,
        embedding: Embedding,
        dynamics: &LatentDynamics,
        model: Box<dyn GoalEnv + Send>,
    ) -> Result<Self> {
        if config.selection != super::Selection::Argmin {
            return Err(MadError::setting(
                "planner.selection",
                format!(
                    "planning through the simulator is Algorithm 1's argmin over sampled sequences, not {}; plan with the paper planner and no temperature",
                    match config.selection {
                        super::Selection::Softmin { .. } => "a softmin over them",
                        _ => "the authors' softmin over first actions",
                    }
                ),
            ));
        }
        if config.graph.is_some() {
            return Err(MadError::setting(
                "planner.graph",
                "planning through the simulator is Algorithm 1 straight to the goal; plan with the paper planner, without a graph",
            ));
        }
        if config.without_replacement {
            return Err(MadError::setting(
                "planner.without_replacement",
                "planning through the simulator samples sequences with replacement, as Algorithm 1 does; leave it false",
            ));
        }
        config.validate(dynamics.spec.n_actions)?;
        config
            .n_sequences
            .checked_mul(config.horizon + 1)
            .filter(|&s| s <= MAX_ROLLOUT_STATES)
            .ok_or_else(|| {
                MadError::setting(
                    "planner",
                    format!(
                        "N·(H + 1) = {}·{} is more than the {MAX_ROLLOUT_STATES} states a decision may visit",
                        config.n_sequences,
                        config.horizon + 1
                    ),
                )
            })?;
        let env = &model.spec().id;
        if embedding.spec.env_id != *env || dynamics.spec.env_id != *env {
            return Err(MadError::mismatch(
                "the embedding, the dynamics model and the env",
                format!(
                    "φ is for {}, ρ for {}, the env is {env}",
                    embedding.spec.env_id, dynamics.spec.env_id
                ),
            ));
        }
        dynamics.check_embedding(&embedding)?;
        dynamics.check_action_space(&model.spec().action_space)?;
        let probe = vec![0.0f32; model.spec().observation_space.flat_dim()];
        if model.state_from_observation(&probe).is_none() {
            return Err(MadError::input(
                format!("the env {env}"),
                "has observations that do not determine its state, so it cannot be planned through",
            ));
        }
        let actions = (0..dynamics.spec.n_actions)
            .map(|k| dynamics.action(k))
            .collect();
        Ok(SimulatorPlanDist {
            n_sequences: config.n_sequences,
            horizon: config.horizon,
            embedding,
            actions,
            model,
            goal_codes: None,
        })
    }

    /// The N sequences' first actions and their scores, for one observation.
    fn scores(&mut self, obs: &[f32], rng: &mut Rng) -> Result<Vec<(usize, f32)>> {
        let goals = self
            .goal_codes
            .as_ref()
            .ok_or_else(|| MadError::input("Plan-Dist", "needs a goal for every episode"))?;
        let state = self.model.state_from_observation(obs).ok_or_else(|| {
            MadError::input("the observation", "does not determine the env's state")
        })?;
        let (n, h) = (self.n_sequences, self.horizon);
        let mut visited: Vec<f32> = Vec::with_capacity(n * (h + 1) * obs.len());
        let mut first = Vec::with_capacity(n);
        for _ in 0..n {
            self.model
                .set_state(&state)
                .map_err(|e| MadError::input("the observation's state", e.to_string()))?;
            visited.extend_from_slice(obs);
            let mut last = obs.to_vec();
            let mut ended = false;
            for k in 0..h {
                let a = rng.random_range(0..self.actions.len());
                if k == 0 {
                    first.push(a);
                }
                if !ended {
                    let step = self.model.step(self.actions[a].as_action());
                    ended = step.terminated;
                    last = step.obs;
                }
                visited.extend_from_slice(&last);
            }
        }
        let z = self.embedding.encode(&visited)?;
        let distance = |r: usize| {
            (0..goals.rows())
                .map(|g| self.embedding.distance(z.row(r), goals.row(g)))
                .fold(f32::INFINITY, f32::min)
        };
        Ok((0..n)
            .map(|s| {
                let score = (0..=h).map(|k| distance(s * (h + 1) + k)).sum();
                (first.get(s).copied().unwrap_or(0), score)
            })
            .collect())
    }
}

impl Policy for SimulatorPlanDist {
    fn name(&self) -> String {
        "plan-dist-simulator".into()
    }
    /// φ's env, whose copy it plans in, and that copy's actions.
    fn trained_for(&self) -> Option<TrainedFor> {
        Some(TrainedFor {
            env_id: self.embedding.spec.env_id.clone(),
            obs_dim: self.embedding.spec.obs_dim,
            actions: TrainedActions::Space(self.model.spec().action_space.clone()),
        })
    }
    fn start_episode(&mut self, start: &EpisodeStart<'_>) -> Result<()> {
        let goal = start
            .goal
            .ok_or_else(|| MadError::input("Plan-Dist", "needs a goal for every episode"))?;
        self.goal_codes = Some(self.embedding.encode(goal)?);
        Ok(())
    }
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Result<SpaceSample> {
        let scores = self.scores(obs, rng)?;
        // The first lowest sum, as Algorithm 1's argmin.
        let (best, _) =
            scores
                .iter()
                .copied()
                .fold((0, f32::INFINITY), |b, s| if s.1 < b.1 { s } else { b });
        Ok(self.actions[best].clone())
    }
}
