//! GCSL and GCSL-TVP for Python (`mad gcsl train` and a policy that acts toward a goal):
//! the offline baselines, and GCBC (GCSL without a horizon input) for OGBench's protocol.

use crate::arrays::{finite, vector};
use crate::data::{build, PyDatasetArrays};
use crate::errors::{guard, value_err, IntoPy};
use crate::interrupt;
use mad::agents::gcsl::{self, Acting, GcslConfig, GcslPolicy};
use mad::envs::{Rng, SpaceSample};
use mad::policy::{EpisodeStart, Policy};
use mad::run::RunDir;
use mad::seed::{stream, Stream};
use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use std::path::PathBuf;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyGcsl>()?;
    m.add_function(wrap_pyfunction!(train_gcsl, m)?)?;
    Ok(())
}

/// Train GCSL on a dataset into `out` (the CLI's run directory), with the GIL released;
/// Ctrl-C stops it at the next step.
#[pyfunction]
#[pyo3(signature = (dataset, out, config, seed=0, resume=false, overwrite=false, progress=false))]
#[allow(clippy::too_many_arguments)]
fn train_gcsl(
    py: Python<'_>,
    dataset: PyDatasetArrays<'_>,
    out: PathBuf,
    config: &str,
    seed: u64,
    resume: bool,
    overwrite: bool,
    progress: bool,
) -> PyResult<PyGcsl> {
    guard(|| {
        let data = build(&dataset)?;
        let config: GcslConfig = mad::io::settings_from_json(config, "GCSL settings").py()?;
        let existing = crate::models::existing(resume, overwrite)?;
        let dir = out.clone();
        interrupt::run(py, move |stop| {
            let run = RunDir::open(&out, existing).py()?.with_stop(stop);
            let mut lines = crate::progress::Lines::new("train GCSL", progress);
            let total = config.schedule.steps;
            gcsl::train(&data, &config, seed, run, |step, loss| {
                lines.report(step, total, loss)
            })
            .py()
        })?;
        PyGcsl::open(py, dir, None, seed)
    })
}

/// A trained GCSL policy: `start(goal, max_steps)` begins an episode, `act(obs)` chooses.
#[pyclass(name = "RustGcsl", module = "mad._mad")]
pub struct PyGcsl {
    policy: GcslPolicy,
    rng: Rng,
    obs_dim: usize,
}

impl PyGcsl {
    fn open(py: Python<'_>, dir: PathBuf, acting: Option<&str>, seed: u64) -> PyResult<Self> {
        let mut policy = py.detach(|| GcslPolicy::load(&dir)).py()?;
        if let Some(name) = acting {
            policy.set_acting(name.parse::<Acting>().py()?);
        }
        let obs_dim = policy.spec().obs_dim;
        Ok(PyGcsl {
            policy,
            rng: stream(seed, Stream::Policy),
            obs_dim,
        })
    }

    fn checked<'a>(&self, x: &'a PyReadonlyArray1<'_, f32>, what: &str) -> PyResult<&'a [f32]> {
        let v = x
            .as_slice()
            .map_err(|_| value_err(format!("{what} must be contiguous")))?;
        if v.len() != self.obs_dim {
            return Err(value_err(format!(
                "{what} has {} values; the policy takes observations of {}",
                v.len(),
                self.obs_dim
            )));
        }
        finite(v, self.obs_dim, what)?;
        Ok(v)
    }
}

#[pymethods]
impl PyGcsl {
    /// Load `mad gcsl train`'s model directory; `acting` (`"greedy"` or `"sample"`)
    /// overrides how it acts, `seed` seeds its sampling.
    #[staticmethod]
    #[pyo3(signature = (dir, acting=None, seed=0))]
    fn load(py: Python<'_>, dir: PathBuf, acting: Option<&str>, seed: u64) -> PyResult<Self> {
        guard(|| PyGcsl::open(py, dir, acting, seed))
    }

    /// The env the policy was trained in.
    #[getter]
    fn env_id(&self) -> String {
        self.policy.spec().env_id.clone()
    }

    /// Its spec (network, action grid, input scaling) as JSON.
    fn spec_json(&self) -> PyResult<String> {
        guard(|| serde_json::to_string(self.policy.spec()).map_err(|e| value_err(e.to_string())))
    }

    /// Begin an episode toward `goal` with `max_steps` steps (GCSL-TVP counts down).
    #[pyo3(signature = (goal, max_steps=None))]
    fn start(&mut self, goal: PyReadonlyArray1<'_, f32>, max_steps: Option<usize>) -> PyResult<()> {
        guard(|| {
            let g = self.checked(&goal, "goal")?;
            self.policy
                .start_episode(&EpisodeStart {
                    goal: Some(g),
                    max_steps,
                })
                .py()
        })
    }

    /// The action for `obs`: an int (discrete) or a float32 array (a grid point of a Box).
    fn act(&mut self, py: Python<'_>, obs: PyReadonlyArray1<'_, f32>) -> PyResult<Py<PyAny>> {
        guard(|| {
            let o = self.checked(&obs, "obs")?;
            Ok(match self.policy.act(o, &mut self.rng).py()? {
                SpaceSample::Discrete(a) => a.into_pyobject(py)?.into_any().unbind(),
                SpaceSample::Continuous(x) => vector(py, x).into_any().unbind(),
            })
        })
    }
}
