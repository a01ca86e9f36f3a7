//! Discretized actions for continuous action spaces.
//!
//! Each action dimension `i` gets `bins` evenly spaced values from `low[i]` to `high[i]`
//! (both ends included, like `numpy.linspace`); a discrete action is the mixed-radix index
//! `a = Σ_i b_i · bins^(D−1−i)`, so the first dimension varies slowest: the actions of
//! the one [`ActionGrid`].
//! With 5 bins per axis Sawyer's 3-D action becomes `Discrete(125)`, as the authors ran
//! it; Pendulum's default is [`PENDULUM_DEFAULT_BINS`] torques `{−2, −1, 0, 1, 2}`.

use crate::{Action, ActionGrid, Env, EnvError, EnvSpec, GoalEnv, Rng, Space, Step};

/// Default bins per axis for SawyerReachXYZ (the authors' setting).
pub const SAWYER_DEFAULT_BINS: usize = 5;
/// Default bins for Pendulum: an odd count so that zero torque is one of the actions.
pub const PENDULUM_DEFAULT_BINS: usize = 5;

/// The most actions a discretized env has.
pub const MAX_ACTIONS: usize = 1 << 20;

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
        if let Space::Discrete { .. } = env.spec().action_space {
            return Err(EnvError::InvalidSetting(format!(
                "{} already has a discrete action space; discretization applies to Box actions",
                env.spec().id
            )));
        }
        let grid = ActionGrid::new(&env.spec().action_space, bins, MAX_ACTIONS, "action_bins")?;
        let dims = grid.dims();
        let n = grid.len();
        let table = grid.table();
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
