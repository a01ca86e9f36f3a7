//! Reward shaping for the learning agents.
//!
//! **With the learned MAD** (the paper's "Reward Shaping" section, DDQN-PR and DDPG-PR):
//! the agent learns from `r̄ = r + F(s, γ, s′)` with the potential-based term (Ng et al.
//! 1999)
//!
//! ```text
//! F(s, γ, s′) = γ·Φ(s′) − Φ(s),   Φ(s) = −min_g d̂(φ(s), φ(g))
//!             = −γ·d̂(φ(s′), φ(g)) + d̂(φ(s), φ(g))      (one goal)
//! ```
//!
//! with φ frozen (trained beforehand on the env's dataset) and γ the agent's discount.
//! Ng et al.'s policy invariance holds when an absorbing terminal state has potential 0,
//! so by default Φ(s′) = 0 after a true termination ([`TerminalPotential::Zero`]); a
//! time-limit truncation keeps Φ(s′), because the state still has a future. The authors'
//! code shaped every transition alike ([`TerminalPotential::Keep`]), which on an episodic
//! task adds `γ·Φ(s_T)` at the end and can change the optimal policy (a test below shows
//! one).
//!
//! **MountainCar energy** ([`ShapingConfig::MountainCarEnergy`]): `scale·(E(s′) − E(s))`,
//! `E = 0.0025·sin(3x) + 0.5·v²` (the car's mechanical energy in the env's units,
//! scale 100); without γ, so it is not potential-based in Ng et al.'s sense. Our collector
//! for Table 1's MountainCar dataset adds it to the env's reward; the authors' collector
//! (`dqn_mountain_car_collect_trajectories` in their `Utils.py`) stored it *instead of* the
//! reward (`"reward": fake_reward`; the agent chooses, `ddqn::ShapedReward`). Their
//! Acrobot-v1 script ran that same MountainCar collector, so the same formula on the
//! observation's first two numbers (there cos θ₁ and sin θ₁) is accepted on Acrobot-v1
//! too. The dataset always stores the env's reward.

use crate::embedding::Embedding;
use crate::error::{MadError, Result};
use mad_envs::GoalEnv;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// What Φ of the state after a transition is, when the transition ended the episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerminalPotential {
    /// Φ(s′) = 0 after a true termination (an absorbing state), Φ(s′) kept after a
    /// truncation: Ng et al.'s condition for policy invariance.
    Zero,
    /// Φ(s′) as computed, always: the authors' code.
    Keep,
}

crate::named!(TerminalPotential, "terminal potential", {
    Zero => "zero": "Φ(s′) = 0 after a true termination (Ng et al.'s invariance)",
    Keep => "keep": "Φ(s′) as computed, always (the authors' code)",
});

/// Which shaping an agent learns with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapingConfig {
    /// `F = γΦ(s′) − Φ(s)`, `Φ = −min_g d̂(φ(s), φ(g))` (the paper).
    Mad {
        /// The embedding's model directory (`mad embed train`).
        phi: PathBuf,
        /// Goal observations; empty: the env's own goal (`GoalEnv::fixed_goal`).
        #[serde(default)]
        goals: Vec<Vec<f32>>,
        /// Φ after a termination (default: Φ(s′) = 0, Ng et al.'s invariance).
        #[serde(default = "zero_after_termination")]
        terminal: TerminalPotential,
    },
    /// `F = scale·(E(s′) − E(s))` on MountainCar-v0 (the authors' collector), or the same
    /// formula on Acrobot-v1's first two observation numbers (their Acrobot run of it).
    MountainCarEnergy {
        /// The authors': 100 (the default).
        #[serde(default = "authors_energy_scale")]
        scale: f64,
    },
}

fn zero_after_termination() -> TerminalPotential {
    TerminalPotential::Zero
}

fn authors_energy_scale() -> f64 {
    100.0
}

/// The shaping term `F(s, γ, s′) = γ·Φ(s′) − Φ(s)` with the terminal rule: `Φ(s′)` is
/// replaced by 0 when the transition `terminated` and the rule is [`TerminalPotential::Zero`].
pub fn shaping_term(
    phi_s: f64,
    phi_next: f64,
    terminated: bool,
    gamma: f64,
    terminal: TerminalPotential,
) -> f64 {
    let phi_next = match terminal {
        TerminalPotential::Zero if terminated => 0.0,
        _ => phi_next,
    };
    gamma * phi_next - phi_s
}

/// The energy of a MountainCar observation `[x, v]` as the authors' collector defined it:
/// `0.0025·sin(3x) + 0.5·v²` (0.0025 is the env's gravity constant), from the first two
/// numbers of `obs` (on Acrobot-v1, where their collector also ran, cos θ₁ and sin θ₁).
pub fn mountain_car_energy(obs: &[f32]) -> f64 {
    let (x, v) = (f64::from(obs[0]), f64::from(obs[1]));
    0.0025 * (3.0 * x).sin() + 0.5 * v * v
}

/// The envs energy shaping accepts: MountainCar-v0, and Acrobot-v1, where the authors ran
/// their MountainCar collector (`Repr_learning/Acrobot_PER.py`).
const ENERGY_ENVS: [&str; 2] = ["MountainCar-v0", "Acrobot-v1"];

enum Kind {
    Mad {
        phi: Box<Embedding>,
        goal_codes: Vec<Vec<f32>>,
        terminal: TerminalPotential,
    },
    Energy {
        scale: f64,
    },
}

/// A shaping ready to use: φ loaded and the goals embedded.
pub struct Shaping {
    kind: Kind,
    /// The last state whose potential was computed, and its potential: the next
    /// transition starts where the last one ended.
    last: Option<(Vec<f32>, f64)>,
}

impl std::fmt::Debug for Shaping {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.kind {
            Kind::Mad { goal_codes, .. } => write!(f, "Shaping::Mad({} goals)", goal_codes.len()),
            Kind::Energy { scale } => write!(f, "Shaping::MountainCarEnergy({scale})"),
        }
    }
}

impl Shaping {
    /// Load φ and embed the goals (the env's own goal when none are given), checking them
    /// against `env`.
    ///
    /// # Errors
    /// If φ cannot be loaded, was trained on another env or observation width, a goal has
    /// the wrong width or is not finite, the env has no goal of its own and none is given,
    /// or energy shaping is asked for on an env other than MountainCar-v0 or Acrobot-v1.
    pub fn new(config: &ShapingConfig, env: &dyn GoalEnv) -> Result<Self> {
        let spec = env.spec();
        let kind = match config {
            ShapingConfig::Mad {
                phi,
                goals,
                terminal,
            } => {
                let mut embedding = Embedding::load(phi)?;
                let obs_dim = spec.observation_space.flat_dim();
                if embedding.spec.env_id != spec.id || embedding.spec.obs_dim != obs_dim {
                    return Err(MadError::mismatch(
                        format!("the embedding in {}", phi.display()),
                        format!(
                            "was trained on {} ({} observations), but the agent runs on {} ({obs_dim})",
                            embedding.spec.env_id, embedding.spec.obs_dim, spec.id
                        ),
                    ));
                }
                let goals = if goals.is_empty() {
                    vec![env.fixed_goal().ok_or_else(|| {
                        MadError::setting(
                            "shaping.goals",
                            format!("{} has no goal of its own: give the goal state", spec.id),
                        )
                    })?]
                } else {
                    goals.clone()
                };
                let mut goal_codes = Vec::with_capacity(goals.len());
                for (i, g) in goals.iter().enumerate() {
                    if g.len() != obs_dim {
                        return Err(MadError::setting(
                            "shaping.goals",
                            format!(
                                "goal {i} has {} values, but {} observations have {obs_dim}",
                                g.len(),
                                spec.id
                            ),
                        ));
                    }
                    goal_codes.push(embedding.encode(g)?.row(0).to_vec());
                }
                Kind::Mad {
                    phi: Box::new(embedding),
                    goal_codes,
                    terminal: *terminal,
                }
            }
            ShapingConfig::MountainCarEnergy { scale } => {
                // Acrobot-v1: the authors' MountainCar collector ran there unchanged.
                if !ENERGY_ENVS.contains(&spec.id.as_str()) {
                    return Err(MadError::setting(
                        "shaping.kind",
                        format!(
                            "mountain_car_energy shapes {} only, not {}",
                            ENERGY_ENVS.join(" and "),
                            spec.id
                        ),
                    ));
                }
                if !scale.is_finite() {
                    return Err(MadError::setting(
                        "shaping.scale",
                        format!("must be finite, got {scale}"),
                    ));
                }
                Kind::Energy { scale: *scale }
            }
        };
        Ok(Shaping { kind, last: None })
    }

    /// The fingerprint of the φ this shaping uses (none for energy shaping): what a
    /// shaped agent records it was trained with.
    pub fn embedding_fingerprint(&self) -> Option<crate::fingerprint::Fingerprint> {
        match &self.kind {
            Kind::Mad { phi, .. } => Some(phi.fingerprint()),
            Kind::Energy { .. } => None,
        }
    }

    /// Φ(obs): `−min_g d̂(φ(obs), φ(g))`, or `scale·E(obs)` for energy shaping.
    ///
    /// # Errors
    /// If `obs` is not finite.
    pub fn potential(&mut self, obs: &[f32]) -> Result<f64> {
        if let Some((s, p)) = &self.last {
            if s.as_slice() == obs {
                return Ok(*p);
            }
        }
        let p = match &mut self.kind {
            Kind::Mad {
                phi, goal_codes, ..
            } => {
                let z = phi.encode(obs)?;
                let code = z.row(0);
                let d = goal_codes
                    .iter()
                    .map(|g| phi.distance(code, g))
                    .fold(f32::INFINITY, f32::min);
                -f64::from(d)
            }
            Kind::Energy { scale } => *scale * mountain_car_energy(obs),
        };
        match &mut self.last {
            Some((s, q)) if s.len() == obs.len() => {
                s.copy_from_slice(obs);
                *q = p;
            }
            last => *last = Some((obs.to_vec(), p)),
        }
        Ok(p)
    }

    /// The term added to the reward of the transition `obs → next_obs` (see the module
    /// docs: `γΦ(s′) − Φ(s)` with the terminal rule, or `scale·ΔE` for energy).
    ///
    /// # Errors
    /// If an observation is not finite.
    pub fn term(
        &mut self,
        obs: &[f32],
        next_obs: &[f32],
        terminated: bool,
        gamma: f64,
    ) -> Result<f64> {
        let phi_s = self.potential(obs)?;
        let phi_next = self.potential(next_obs)?;
        Ok(match &self.kind {
            Kind::Mad { terminal, .. } => {
                shaping_term(phi_s, phi_next, terminated, gamma, *terminal)
            }
            Kind::Energy { .. } => phi_next - phi_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact value iteration on a corridor of `n` cells with the goal (absorbing, episode
    /// terminates on entry) at cell `n − 1`, actions left/stay/right, reward −1 per step;
    /// returns the greedy policy of the optimal Q under shaping with potential `phi`.
    fn optimal_policy(n: usize, phi: &[f64], shaped: Option<TerminalPotential>) -> Vec<usize> {
        let gamma = 0.9;
        let next = |s: usize, a: usize| (s + a).saturating_sub(1).min(n - 1);
        let mut v = vec![0.0f64; n];
        let q = |v: &[f64], s: usize, a: usize| {
            let s2 = next(s, a);
            let terminated = s2 == n - 1;
            let f = shaped.map_or(0.0, |rule| {
                shaping_term(phi[s], phi[s2], terminated, gamma, rule)
            });
            let cont = if terminated { 0.0 } else { gamma * v[s2] };
            -1.0 + f + cont
        };
        for _ in 0..2000 {
            let nv: Vec<f64> = (0..n)
                .map(|s| {
                    if s == n - 1 {
                        0.0
                    } else {
                        (0..3).map(|a| q(&v, s, a)).fold(f64::MIN, f64::max)
                    }
                })
                .collect();
            v = nv;
        }
        (0..n - 1)
            .map(|s| {
                (0..3).fold(0, |b, a| {
                    if q(&v, s, a) > q(&v, s, b) + 1e-12 {
                        a
                    } else {
                        b
                    }
                })
            })
            .collect()
    }

    #[test]
    fn the_terminal_rule_keeps_the_optimal_policy_and_keeping_phi_can_change_it() {
        let n = 6;
        let plain = optimal_policy(n, &[0.0; 6], None);
        assert_eq!(plain, vec![2; n - 1], "the unshaped optimum walks right");
        // Potentials of all kinds, including one that rewards staying away from the goal.
        let potentials: [[f64; 6]; 3] = [
            [-5.0, -4.0, -3.0, -2.0, -1.0, 0.0],
            [3.0, -7.0, 2.0, 9.0, -4.0, 1.0],
            [0.0, 0.0, 0.0, 0.0, 0.0, 50.0],
        ];
        for phi in &potentials {
            assert_eq!(
                optimal_policy(n, phi, Some(TerminalPotential::Zero)),
                plain,
                "Φ = {phi:?}"
            );
        }
        // Keeping Φ(s′) at the terminal state pays γΦ(goal) on arrival: a negative Φ(goal)
        // makes the agent avoid the goal.
        let repelling = [0.0, 0.0, 0.0, 0.0, 0.0, -50.0];
        assert_ne!(
            optimal_policy(n, &repelling, Some(TerminalPotential::Keep)),
            plain
        );
    }

    #[test]
    fn energy_is_the_cars_mechanical_energy() {
        let e = mountain_car_energy(&[-0.5, 0.07]);
        let expected = 0.0025 * (-1.5f64).sin() + 0.5 * f64::from(0.07f32).powi(2);
        assert!((e - expected).abs() < 1e-15);
    }
}
