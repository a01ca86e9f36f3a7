//! Environments for Python: one env ([`RustEnv`]) and a vector of copies stepped in one
//! call ([`RustVecEnv`]). The Gymnasium classes in `mad/envs.py` wrap these.
//!
//! Seeding follows Gymnasium: `reset(seed)` restarts the env's RNG from `seed`,
//! `reset(None)` continues it. The env's RNG draws initial states; goals come from a
//! second stream of the same seed, so sampling goals never shifts the starts.

use crate::arrays::{finite, matrix, vector};
use crate::errors::{guard, state_err, value_err, IntoPy};
use mad::envs::{Action, Env, EnvId, GoalEnv, RegisteredEnv, Rng, Space};
use mad::seed::{stream, Stream};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RustEnv>()?;
    m.add_class::<RustVecEnv>()?;
    m.add_function(wrap_pyfunction!(env_ids, m)?)?;
    m.add_function(wrap_pyfunction!(grid_layout, m)?)?;
    Ok(())
}

/// The layout of a grid env, for rendering: `{"free": uint8 [height, width] (1 = free),
/// "markers": {"key": (x, y), "door": (x, y)}}` (markers on KeyDoor only); `None` for envs
/// that are not grids of cells.
#[pyfunction]
fn grid_layout<'py>(py: Python<'py>, id: &str) -> PyResult<Option<Bound<'py, PyDict>>> {
    guard(|| {
        let Some(layout) = id.parse::<EnvId>().py()?.grid_layout().py()? else {
            return Ok(None);
        };
        let (map, markers) = (layout.map, layout.markers);
        let d = PyDict::new(py);
        let free = map.free.iter().map(|&f| u8::from(f)).collect();
        d.set_item("free", matrix(py, free, map.height, map.width)?)?;
        let m = PyDict::new(py);
        for (name, cell) in markers {
            m.set_item(name, cell)?;
        }
        d.set_item("markers", m)?;
        Ok(Some(d))
    })
}

/// Every built-in env id (`grid:PATH` builds a grid world from a map file besides).
#[pyfunction]
fn env_ids() -> Vec<String> {
    EnvId::BUILTIN.iter().map(EnvId::name).collect()
}

fn make(id: &str) -> PyResult<RegisteredEnv> {
    id.parse::<EnvId>().py()?.make().py()
}

/// A space as a dict: `{"kind": "discrete", "n": N}` or
/// `{"kind": "box", "low": array, "high": array, "shape": [..]}`.
fn space_dict<'py>(py: Python<'py>, space: &Space) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match space {
        Space::Discrete { n } => {
            d.set_item("kind", "discrete")?;
            d.set_item("n", *n)?;
        }
        Space::Box { low, high, shape } => {
            d.set_item("kind", "box")?;
            d.set_item("low", vector(py, low.clone()))?;
            d.set_item("high", vector(py, high.clone()))?;
            d.set_item("shape", shape.clone())?;
        }
    }
    Ok(d)
}

fn spec_dict<'py>(py: Python<'py>, env: &RegisteredEnv) -> PyResult<Bound<'py, PyDict>> {
    let spec = env.spec();
    let d = PyDict::new(py);
    d.set_item("id", &spec.id)?;
    d.set_item(
        "observation_space",
        space_dict(py, &spec.observation_space)?,
    )?;
    d.set_item("action_space", space_dict(py, &spec.action_space)?)?;
    d.set_item("max_episode_steps", spec.max_episode_steps)?;
    d.set_item("action_bins", spec.action_bins)?;
    Ok(d)
}

/// A checked action for `space`: a discrete index in range, or a finite vector of the
/// box's width (the env clips it to the bounds, as Gymnasium's envs do).
enum OwnedAction {
    Discrete(usize),
    Continuous(Vec<f32>),
}

impl OwnedAction {
    fn as_action(&self) -> Action<'_> {
        match self {
            OwnedAction::Discrete(a) => Action::Discrete(*a),
            OwnedAction::Continuous(x) => Action::Continuous(x),
        }
    }
}

fn discrete_action(space: &Space, a: i64) -> PyResult<OwnedAction> {
    match space {
        Space::Discrete { n } => match usize::try_from(a) {
            Ok(a) if a < *n => Ok(OwnedAction::Discrete(a)),
            _ => Err(value_err(format!(
                "action {a} is outside the action space Discrete({n}) (valid: 0..{})",
                n - 1
            ))),
        },
        Space::Box { .. } => Err(value_err(format!(
            "this env's action space is {space}: pass an array of floats, not the integer {a}"
        ))),
    }
}

fn continuous_action(space: &Space, x: &[f32]) -> PyResult<OwnedAction> {
    match space {
        Space::Box { .. } if x.len() == space.flat_dim() => {
            finite(x, x.len(), "action")?;
            Ok(OwnedAction::Continuous(x.to_vec()))
        }
        Space::Box { .. } => Err(value_err(format!(
            "action has {} values; the action space {space} takes {}",
            x.len(),
            space.flat_dim()
        ))),
        Space::Discrete { n } => Err(value_err(format!(
            "this env's action space is Discrete({n}): pass an integer action, not an array"
        ))),
    }
}

fn goal_vector(env: &RegisteredEnv, x: &[f32], what: &str) -> PyResult<()> {
    let width = env.spec().observation_space.flat_dim();
    if x.len() != width {
        return Err(value_err(format!(
            "{what} has {} values; goals of {} are observations of {width}",
            x.len(),
            env.spec().id
        )));
    }
    finite(x, width, what)
}

/// One environment of the registry, with its time limit. Use `mad.make(id)` for the
/// Gymnasium class around it.
#[pyclass(module = "mad._mad", unsendable)]
pub struct RustEnv {
    env: RegisteredEnv,
    rng: Option<Rng>,
    goal_rng: Option<Rng>,
    episode_open: bool,
}

#[pymethods]
impl RustEnv {
    /// Build the env registered as `id` (`mad.env_ids()`, or `grid:PATH`).
    #[new]
    fn new(id: &str) -> PyResult<Self> {
        guard(|| {
            Ok(RustEnv {
                env: make(id)?,
                rng: None,
                goal_rng: None,
                episode_open: false,
            })
        })
    }

    /// Id, spaces, time limit and discretization, as a dict.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        guard(|| spec_dict(py, &self.env))
    }

    /// Start an episode; `seed` restarts the env's RNG, `None` continues it.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        guard(|| {
            if let Some(seed) = seed {
                self.rng = Some(stream(seed, Stream::Env));
                self.goal_rng = Some(stream(seed, Stream::Eval));
            }
            let rng = self
                .rng
                .as_mut()
                .ok_or_else(|| state_err("the first reset() needs a seed"))?;
            let obs = self.env.reset(rng);
            self.episode_open = true;
            Ok(vector(py, obs))
        })
    }

    /// Step with a discrete action.
    fn step_discrete<'py>(&mut self, py: Python<'py>, action: i64) -> PyResult<StepOut<'py>> {
        guard(|| {
            let action = discrete_action(&self.env.spec().action_space, action)?;
            self.step(py, action)
        })
    }

    /// Step with a continuous action.
    fn step_continuous<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<StepOut<'py>> {
        guard(|| {
            let x = action
                .as_slice()
                .map_err(|_| value_err("action must be contiguous"))?;
            let action = continuous_action(&self.env.spec().action_space, x)?;
            self.step(py, action)
        })
    }

    /// The full internal state (`env.unwrapped.state` in Gymnasium).
    fn get_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vector(py, self.env.state())
    }

    /// Restore a state (as `get_state` returns it) and open an episode from it.
    fn set_state(&mut self, state: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        guard(|| {
            let s = state
                .as_slice()
                .map_err(|_| value_err("state must be contiguous"))?;
            if let Some(i) = s.iter().position(|v| !v.is_finite()) {
                return Err(value_err(format!(
                    "state[{i}] is {} (values must be finite)",
                    s[i]
                )));
            }
            self.env.set_state(s).py()?;
            self.episode_open = true;
            Ok(())
        })
    }

    /// The observation of the current state.
    fn observe<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        vector(py, self.env.observe())
    }

    /// A goal for a new episode (uniform over the goal set; the paper's fixed goal for
    /// classic control), from the goal stream of the last reset's seed.
    fn sample_goal<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        guard(|| {
            let rng = self
                .goal_rng
                .as_mut()
                .ok_or_else(|| state_err("sample_goal() needs a seeded reset() first"))?;
            Ok(vector(py, self.env.sample_goal(rng)))
        })
    }

    /// The paper's fixed goal of a single-goal task, or `None`.
    fn fixed_goal<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f32>>> {
        self.env.fixed_goal().map(|g| vector(py, g))
    }

    /// Whether the observation `achieved` reaches the goal `desired`.
    fn is_success(
        &self,
        achieved: PyReadonlyArray1<'_, f32>,
        desired: PyReadonlyArray1<'_, f32>,
    ) -> PyResult<bool> {
        guard(|| {
            let (a, d) = self.goal_pair(&achieved, &desired)?;
            Ok(self.env.is_success(a, d))
        })
    }

    /// The goal-conditioned reward of reaching `achieved` when `desired` is the goal.
    fn compute_reward(
        &self,
        achieved: PyReadonlyArray1<'_, f32>,
        desired: PyReadonlyArray1<'_, f32>,
    ) -> PyResult<f64> {
        guard(|| {
            let (a, d) = self.goal_pair(&achieved, &desired)?;
            Ok(self.env.compute_reward(a, d))
        })
    }
}

/// What a step returns: observation, reward, terminated, truncated.
type StepOut<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, bool);

impl RustEnv {
    fn step<'py>(&mut self, py: Python<'py>, action: OwnedAction) -> PyResult<StepOut<'py>> {
        if !self.episode_open {
            return Err(state_err(
                "step() called before reset() or after the episode ended; call reset()",
            ));
        }
        let step = self.env.step(action.as_action());
        self.episode_open = !step.done();
        Ok((
            vector(py, step.obs),
            step.reward,
            step.terminated,
            step.truncated,
        ))
    }

    fn goal_pair<'a>(
        &self,
        achieved: &'a PyReadonlyArray1<'_, f32>,
        desired: &'a PyReadonlyArray1<'_, f32>,
    ) -> PyResult<(&'a [f32], &'a [f32])> {
        let a = achieved
            .as_slice()
            .map_err(|_| value_err("achieved must be contiguous"))?;
        let d = desired
            .as_slice()
            .map_err(|_| value_err("desired must be contiguous"))?;
        goal_vector(&self.env, a, "achieved")?;
        goal_vector(&self.env, d, "desired")?;
        Ok((a, d))
    }
}

/// `num_envs` copies of one env stepped in one call, with Gymnasium's next-step
/// autoreset: the step after an episode ends resets that copy (reward 0, not done) and
/// ignores its action.
#[pyclass(module = "mad._mad", unsendable)]
pub struct RustVecEnv {
    envs: Vec<RegisteredEnv>,
    rngs: Vec<Option<Rng>>,
    needs_reset: Vec<bool>,
    started: bool,
    obs_dim: usize,
}

/// What a vector step returns: observations `[n, d]`, rewards, terminated, truncated.
type VecStepOut<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
);

#[pymethods]
impl RustVecEnv {
    /// `num_envs` copies of the env registered as `id`.
    #[new]
    fn new(id: &str, num_envs: usize) -> PyResult<Self> {
        guard(|| {
            mad::limits::check_size("num_envs", num_envs, mad::limits::MAX_VEC_ENVS).py()?;
            let envs = (0..num_envs)
                .map(|_| make(id))
                .collect::<PyResult<Vec<_>>>()?;
            let obs_dim = envs[0].spec().observation_space.flat_dim();
            Ok(RustVecEnv {
                rngs: vec![None; num_envs],
                needs_reset: vec![false; num_envs],
                started: false,
                obs_dim,
                envs,
            })
        })
    }

    /// The spec of one copy.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        guard(|| spec_dict(py, &self.envs[0]))
    }

    /// Reset every copy; `seed` seeds copy `i` with `seed + i` (as Gymnasium's vector
    /// envs do), `None` continues each copy's RNG.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        guard(|| {
            let n = self.envs.len();
            let mut obs = Vec::with_capacity(n * self.obs_dim);
            for i in 0..n {
                if let Some(seed) = seed {
                    self.rngs[i] = Some(stream(seed.wrapping_add(i as u64), Stream::Env));
                }
                let rng = self.rngs[i]
                    .as_mut()
                    .ok_or_else(|| state_err("the first reset() needs a seed"))?;
                obs.extend(self.envs[i].reset(rng));
                self.needs_reset[i] = false;
            }
            self.started = true;
            matrix(py, obs, n, self.obs_dim)
        })
    }

    /// Step every copy with its discrete action (`actions[i]` for copy `i`).
    fn step_discrete<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<VecStepOut<'py>> {
        guard(|| {
            let a = actions
                .as_slice()
                .map_err(|_| value_err("actions must be contiguous"))?;
            self.check_count(a.len())?;
            let space = self.envs[0].spec().action_space.clone();
            let actions = a
                .iter()
                .map(|&a| discrete_action(&space, a))
                .collect::<PyResult<Vec<_>>>()?;
            self.step(py, &actions)
        })
    }

    /// Step every copy with its continuous action (row `i` for copy `i`).
    fn step_continuous<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<VecStepOut<'py>> {
        guard(|| {
            let shape = actions.shape().to_vec();
            self.check_count(shape[0])?;
            let x = actions
                .as_slice()
                .map_err(|_| value_err("actions must be contiguous"))?;
            let space = self.envs[0].spec().action_space.clone();
            let actions = x
                .chunks(shape[1].max(1))
                .take(shape[0])
                .map(|row| continuous_action(&space, row))
                .collect::<PyResult<Vec<_>>>()?;
            self.step(py, &actions)
        })
    }
}

impl RustVecEnv {
    fn check_count(&self, n: usize) -> PyResult<()> {
        if !self.started {
            return Err(state_err(
                "step() called before reset(); call reset() first",
            ));
        }
        if n != self.envs.len() {
            return Err(value_err(format!(
                "got {n} actions for {} envs (one per env)",
                self.envs.len()
            )));
        }
        Ok(())
    }

    fn step<'py>(&mut self, py: Python<'py>, actions: &[OwnedAction]) -> PyResult<VecStepOut<'py>> {
        let n = self.envs.len();
        let mut obs = Vec::with_capacity(n * self.obs_dim);
        let (mut rewards, mut terminated, mut truncated) =
            (vec![0.0; n], vec![false; n], vec![false; n]);
        for (i, action) in actions.iter().enumerate() {
            if self.needs_reset[i] {
                let rng = self.rngs[i].as_mut().expect("reset() seeded every copy");
                obs.extend(self.envs[i].reset(rng));
                self.needs_reset[i] = false;
                continue;
            }
            let step = self.envs[i].step(action.as_action());
            obs.extend_from_slice(&step.obs);
            rewards[i] = step.reward;
            terminated[i] = step.terminated;
            truncated[i] = step.truncated;
            self.needs_reset[i] = step.done();
        }
        Ok((
            matrix(py, obs, n, self.obs_dim)?,
            vector(py, rewards),
            vector(py, terminated),
            vector(py, truncated),
        ))
    }
}
