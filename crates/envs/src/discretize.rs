//! Discretized actions for continuous action spaces.
//!
//! Each action dimension `i` gets `bins` evenly spaced values from `low[i]` to `high[i]`
//! (both ends included, like `numpy.linspace`); a discrete action is the mixed-radix index
//! `a = Σ_i b_i · bins^(D−1−i)`, so the first dimension varies slowest. With 5 bins per
//! axis Sawyer's 3-D action becomes `Discrete(125)`, as the authors ran it; Pendulum's
//! default is [`PENDULUM_DEFAULT_BINS`] torques `{−2, −1, 0, 1, 2}`.

use crate::{Action, Env, EnvError, EnvSpec, GoalEnv, Rng, Space, Step};

/// Default bins per axis for SawyerReachXYZ (the authors' setting).
pub const SAWYER_DEFAULT_BINS: usize = 5;
/// Default bins for Pendulum: an odd count so that zero torque is one of the actions.
pub const PENDULUM_DEFAULT_BINS: usize = 5;

/// Presents a `Box` action space as `Discrete(bins^D)`.
#[derive(Debug, Clone)]
pub struct Discretized<E> {
    env: E,
    spec: EnvSpec,
    /// `table[a]` is the continuous action of discrete action `a` (flattened, D per row).
    table: Vec<f32>,
    dims: usize,
}

impl<E: Env> Discretized<E> {
    /// Wrap `env` with `bins` values per action dimension.
    pub fn new(env: E, bins: usize) -> Result<Self, EnvError> {
        let (low, high) = match &env.spec().action_space {
            Space::Box { low, high, .. } => (low.clone(), high.clone()),
            Space::Discrete { .. } => {
                return Err(EnvError::InvalidSetting(format!(
                    "{} already has a discrete action space; discretization applies to Box actions",
                    env.spec().id
                )))
            }
        };
        if bins < 2 {
            return Err(EnvError::InvalidSetting(format!(
                "action discretization needs at least 2 bins per dimension, got {bins}"
            )));
        }
        if low.iter().chain(&high).any(|v| !v.is_finite()) {
            return Err(EnvError::InvalidSetting(format!(
                "{}: cannot discretize an unbounded action space",
                env.spec().id
            )));
        }
        let dims = low.len();
        let n = bins
            .checked_pow(u32::try_from(dims).unwrap_or(u32::MAX))
            .filter(|&n| n <= 1 << 20)
            .ok_or_else(|| {
                EnvError::InvalidSetting(format!(
                    "{bins} bins over {dims} dimensions is more than 2^20 actions"
                ))
            })?;
        let mut table = Vec::with_capacity(n * dims);
        for a in 0..n {
            let mut rest = a;
            let mut row = vec![0.0f32; dims];
            for i in (0..dims).rev() {
                let b = rest % bins;
                rest /= bins;
                let frac = b as f64 / (bins - 1) as f64;
                row[i] =
                    (f64::from(low[i]) + frac * (f64::from(high[i]) - f64::from(low[i]))) as f32;
            }
            table.extend_from_slice(&row);
        }
        let mut spec = env.spec().clone();
        spec.action_space = Space::Discrete { n };
        spec.action_bins = Some(bins);
        Ok(Discretized {
            env,
            spec,
            table,
            dims,
        })
    }

    /// The continuous action behind discrete action `a`.
    pub fn continuous_action(&self, a: usize) -> &[f32] {
        &self.table[a * self.dims..(a + 1) * self.dims]
    }

    /// The wrapped env.
    pub fn inner(&self) -> &E {
        &self.env
    }

    /// The wrapped env, mutably.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.env
    }
}

impl<E: Env> Env for Discretized<E> {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        self.env.reset(rng)
    }
    fn step(&mut self, action: Action<'_>) -> Step {
        let n = self.table.len() / self.dims;
        let a = crate::env::expect_discrete(&self.spec.id, action, n);
        let (dims, table) = (self.dims, &self.table);
        self.env
            .step(Action::Continuous(&table[a * dims..(a + 1) * dims]))
    }
    fn state(&self) -> Vec<f64> {
        self.env.state()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        self.env.set_state(state)
    }
    fn observe(&self) -> Vec<f32> {
        self.env.observe()
    }
    fn state_from_observation(&self, obs: &[f32]) -> Option<Vec<f64>> {
        self.env.state_from_observation(obs)
    }
}

impl<E: GoalEnv> GoalEnv for Discretized<E> {
    crate::env::forward_goal_env!(env);
}
