//! Plan-Dist (Steccanella & Jonsson 2022, Algorithm 1): model-predictive control in the
//! latent space toward a goal.
//!
//! At each step: encode the state and the goal(s); sample N action sequences of length H;
//! unroll each through ρ from φ(s); score each by the summed distance to φ(goal) along the
//! rollout, the start included (`Σ_{h=0}^{H} d̂(z_h, φ(g))`, with a goal set the distance to
//! the nearest goal); execute the first action of the best sequence (argmin, the paper) or
//! of a sequence drawn with probability ∝ exp(−score / T) (softmin, the authors' code with
//! T = 0.01); replan.
//!
//! **Actions.** The planner samples indices `0..n_actions` of ρ's planning actions: the
//! discrete actions, or for a Box action space the candidates ρ stores
//! ([`crate::dynamics::ActionInput::Raw`]: by default 11 values per dimension, the authors'
//! 11 torques −2 to 2 by 0.4 on Pendulum). [`PlanDistPolicy`] turns the chosen index into
//! the env's action.
//!
//! The authors' code never reset its running sum between sequences, so only the first
//! sampled sequence's score was right; this is the paper's algorithm (`docs/deviations.md`).
//!
//! **Prefix sharing.** Sequences that begin with the same actions reach the same latent
//! states, so each horizon step runs ρ once per distinct prefix rather than once per
//! sequence (all distinct prefixes of a step in one batch), and the action-independent
//! half of ρ (its z-branch and that branch's share of the head) once per parent state. With
//! 4 actions, N = 20, H = 5 that is at most 4 + 16 + 20 + 20 + 20 head rows and 1 + 4 + 16 +
//! 20 + 20 z-branch rows instead of 100 of each. The scores are the same.

use crate::dynamics::LatentDynamics;
use crate::embedding::Embedding;
use crate::error::{MadError, Result};
use crate::nn::Matrix;
use crate::policy::{EpisodeStart, Policy};
use mad_envs::{Rng, SpaceSample};
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// How the executed sequence is chosen from the scores.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Selection {
    /// The lowest score (the paper).
    Argmin,
    /// Draw with probability ∝ exp(−score / temperature) (the authors' code: 0.01).
    Softmin {
        /// Temperature T > 0.
        temperature: f64,
    },
}

/// Plan-Dist's settings (defaults: the paper's N = 20, H = 5, argmin, with replacement).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    /// Number of sampled sequences N.
    pub n_sequences: usize,
    /// Horizon H.
    pub horizon: usize,
    /// Argmin or softmin.
    pub selection: Selection,
    /// Sample distinct sequences (only when n_actions^H ≥ N).
    pub without_replacement: bool,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            n_sequences: 20,
            horizon: 5,
            selection: Selection::Argmin,
            without_replacement: false,
        }
    }
}

impl PlannerConfig {
    /// Check the settings for `n_actions` actions.
    pub fn validate(&self, n_actions: usize) -> Result<()> {
        if self.n_sequences == 0 {
            return Err(MadError::setting(
                "planner.n_sequences",
                "must be at least 1",
            ));
        }
        if self.horizon == 0 {
            return Err(MadError::setting("planner.horizon", "must be at least 1"));
        }
        if n_actions == 0 {
            return Err(MadError::setting(
                "n_actions",
                "the planner needs at least one action",
            ));
        }
        if let Selection::Softmin { temperature } = self.selection {
            if !(temperature.is_finite() && temperature > 0.0) {
                return Err(MadError::setting(
                    "planner.selection.temperature",
                    format!("must be > 0, got {temperature}"),
                ));
            }
        }
        let distinct = (n_actions as f64).powi(i32::try_from(self.horizon).unwrap_or(i32::MAX));
        if self.without_replacement && distinct < self.n_sequences as f64 {
            return Err(MadError::setting(
                "planner.without_replacement",
                format!(
                    "{} distinct sequences of {} actions over horizon {} do not exist; lower n_sequences or sample with replacement",
                    self.n_sequences, n_actions, self.horizon
                ),
            ));
        }
        Ok(())
    }
}

/// The planner with its buffers. A decision reuses them; what still allocates per decision
/// is encoding the state (a small matrix), softmin's weights, and the set of drawn codes
/// when sampling without replacement.
#[derive(Debug)]
pub struct PlanDist {
    config: PlannerConfig,
    n_actions: usize,
    /// `sequences[n * H + h]`.
    sequences: Vec<usize>,
    /// Distinct prefixes of the current depth: `prefix_rows[parent * n_actions + action]`
    /// is the new row of that prefix (or `usize::MAX`); parents are rows of the previous
    /// depth, so fewer than `n_sequences`.
    prefix_rows: Vec<usize>,
    parents: Vec<usize>,
    parent_actions: Vec<usize>,
    /// Row of each sequence at the current depth.
    seq_row: Vec<usize>,
    z: Matrix<f32>,
    z_next: Matrix<f32>,
    row_cost: Vec<f32>,
    cost: Vec<f32>,
    goal_codes: Matrix<f32>,
}

impl PlanDist {
    /// A planner over `n_actions` actions (ρ's planning actions, by index).
    pub fn new(config: PlannerConfig, n_actions: usize) -> Result<Self> {
        config.validate(n_actions)?;
        Ok(PlanDist {
            config,
            n_actions,
            sequences: vec![0; config.n_sequences * config.horizon],
            prefix_rows: vec![usize::MAX; config.n_sequences * n_actions],
            parents: Vec::new(),
            parent_actions: Vec::new(),
            seq_row: vec![0; config.n_sequences],
            z: Matrix::default(),
            z_next: Matrix::default(),
            row_cost: Vec::new(),
            cost: vec![0.0; config.n_sequences],
            goal_codes: Matrix::default(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Set the goal set (observations, row-major; at least one) for the next decisions.
    pub fn set_goals(&mut self, embedding: &mut Embedding, goals: &[f32]) -> Result<()> {
        if goals.is_empty() {
            return Err(MadError::input("the goal set", "is empty"));
        }
        self.goal_codes = embedding.encode(goals)?;
        Ok(())
    }

    fn sample_sequences(&mut self, rng: &mut Rng) {
        let (n, h, a) = (self.config.n_sequences, self.config.horizon, self.n_actions);
        if !self.config.without_replacement {
            for x in self.sequences.iter_mut() {
                *x = rng.random_range(0..a);
            }
            return;
        }
        match u32::try_from(h)
            .ok()
            .and_then(|h| (a as u64).checked_pow(h))
        {
            Some(total) => {
                // Distinct sequences: draw indices in [0, a^h) without replacement
                // (rejection is cheap since validation guarantees a^h ≥ n), decode base a.
                let mut seen = std::collections::HashSet::with_capacity(n);
                let mut k = 0;
                while k < n {
                    let code = rng.random_range(0..total);
                    if seen.insert(code) {
                        let mut c = code;
                        for s in (0..h).rev() {
                            self.sequences[k * h + s] = (c % a as u64) as usize;
                            c /= a as u64;
                        }
                        k += 1;
                    }
                }
            }
            None => {
                // More sequences than a u64 can number: draw each uniformly and redraw
                // the (astronomically rare) repeats.
                let mut k = 0;
                while k < n {
                    for s in 0..h {
                        self.sequences[k * h + s] = rng.random_range(0..a);
                    }
                    let new = &self.sequences[k * h..(k + 1) * h];
                    if (0..k).all(|j| &self.sequences[j * h..(j + 1) * h] != new) {
                        k += 1;
                    }
                }
            }
        }
    }

    /// Distance from latent `z` to the nearest goal.
    fn goal_distance(&self, embedding: &Embedding, z: &[f32]) -> f32 {
        (0..self.goal_codes.rows())
            .map(|g| embedding.distance(z, self.goal_codes.row(g)))
            .fold(f32::INFINITY, f32::min)
    }

    /// One decision: the action to take in state `obs` (the goals set by
    /// [`PlanDist::set_goals`]). Returns the chosen action's index and its sequence's score.
    pub fn decide(
        &mut self,
        embedding: &mut Embedding,
        dynamics: &mut LatentDynamics,
        obs: &[f32],
        rng: &mut Rng,
    ) -> Result<(usize, f32)> {
        let (n, h) = (self.config.n_sequences, self.config.horizon);
        self.sample_sequences(rng);
        let z0 = embedding.encode(obs)?;
        let start_cost = self.goal_distance(embedding, z0.row(0));
        self.cost.fill(start_cost);
        self.z.copy_from(&z0);
        self.seq_row.fill(0);
        for depth in 0..h {
            // Distinct (parent row, action) pairs at this depth, in first-seen order.
            self.prefix_rows.fill(usize::MAX);
            self.parents.clear();
            self.parent_actions.clear();
            for s in 0..n {
                let (parent, action) = (self.seq_row[s], self.sequences[s * h + depth]);
                let slot = &mut self.prefix_rows[parent * self.n_actions + action];
                if *slot == usize::MAX {
                    *slot = self.parents.len();
                    self.parents.push(parent);
                    self.parent_actions.push(action);
                }
                self.seq_row[s] = *slot;
            }
            // One batched step of ρ over the distinct prefixes; the z-branch runs once per
            // parent (a row of the previous depth), the head once per child.
            let stepped = dynamics.step_tree(&self.z, &self.parents, &self.parent_actions);
            self.z_next.copy_from(stepped);
            std::mem::swap(&mut self.z, &mut self.z_next);
            self.row_cost.clear();
            for r in 0..self.z.rows() {
                let c = self.goal_distance(embedding, self.z.row(r));
                self.row_cost.push(c);
            }
            for s in 0..n {
                self.cost[s] += self.row_cost[self.seq_row[s]];
            }
        }
        let chosen = match self.config.selection {
            Selection::Argmin => (1..n).fold(0, |best, i| {
                if self.cost[i] < self.cost[best] {
                    i
                } else {
                    best
                }
            }),
            Selection::Softmin { temperature } => {
                let min = self.cost.iter().copied().fold(f32::INFINITY, f32::min);
                let w: Vec<f64> = self
                    .cost
                    .iter()
                    .map(|&c| (-(f64::from(c - min)) / temperature).exp())
                    .collect();
                let total: f64 = w.iter().sum();
                let mut u = rng.random::<f64>() * total;
                let mut pick = n - 1;
                for (i, wi) in w.iter().enumerate() {
                    if u < *wi {
                        pick = i;
                        break;
                    }
                    u -= wi;
                }
                pick
            }
        };
        Ok((self.sequences[chosen * h], self.cost[chosen]))
    }

    /// The scores of the last decision's sequences.
    pub fn scores(&self) -> &[f32] {
        &self.cost
    }

    /// The last decision's sequences, `n_sequences × horizon`.
    pub fn sequences(&self) -> &[usize] {
        &self.sequences
    }
}

/// Plan-Dist as a goal-reaching policy: the planner with its frozen φ and ρ.
#[derive(Debug)]
pub struct PlanDistPolicy {
    /// The planner.
    pub planner: PlanDist,
    /// φ.
    pub embedding: Embedding,
    /// ρ.
    pub dynamics: LatentDynamics,
}

impl PlanDistPolicy {
    /// Check that φ and ρ belong together and build the planner.
    pub fn new(
        config: PlannerConfig,
        embedding: Embedding,
        dynamics: LatentDynamics,
    ) -> Result<Self> {
        if embedding.spec.env_id != dynamics.spec.env_id {
            return Err(MadError::mismatch(
                "the embedding and the dynamics model",
                format!(
                    "the embedding is for {} but the dynamics model for {}",
                    embedding.spec.env_id, dynamics.spec.env_id
                ),
            ));
        }
        if embedding.dim() != dynamics.spec.latent_dim {
            return Err(MadError::mismatch(
                "the embedding and the dynamics model",
                format!(
                    "the embedding has {} dimensions but the dynamics model was trained on {}; train ρ on this φ",
                    embedding.dim(),
                    dynamics.spec.latent_dim
                ),
            ));
        }
        let planner = PlanDist::new(config, dynamics.spec.n_actions)?;
        Ok(PlanDistPolicy {
            planner,
            embedding,
            dynamics,
        })
    }
}

impl Policy for PlanDistPolicy {
    fn name(&self) -> String {
        "plan-dist".into()
    }
    fn start_episode(&mut self, start: &EpisodeStart<'_>) -> Result<()> {
        let goal = start
            .goal
            .ok_or_else(|| MadError::input("Plan-Dist", "needs a goal for every episode"))?;
        self.planner.set_goals(&mut self.embedding, goal)
    }
    /// The first action of the chosen sequence: `SpaceSample::Discrete` for a one-hot
    /// model, the candidate vector (`SpaceSample::Continuous`) for a raw one.
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Result<SpaceSample> {
        let (action, _) = self
            .planner
            .decide(&mut self.embedding, &mut self.dynamics, obs, rng)?;
        Ok(self.dynamics.action(action))
    }
}
