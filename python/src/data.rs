//! Datasets as numpy arrays: load, save, statistics, collection with the random policy.
//!
//! A dataset crosses the boundary as a dict of arrays in the library's row layout
//! (`mad::data`): `observations [rows, d] float32`, `actions [rows] int64` or
//! `[rows, k] float32`, `rewards [rows] float32`, `ends [n] int64` (end row, exclusive, of
//! each trajectory), `terminated`/`truncated [n] bool`, and `meta` (the JSON metadata).
//! Loading moves the decoded arrays into numpy without a copy; anything that comes back
//! from Python is checked as a file would be ([`build`]).

use crate::arrays::{finite, matrix, vector};
use crate::errors::{guard, value_err, IntoPy};
use mad::data::collect::{collect, CollectConfig};
use mad::data::npz::{read_npz, write_npz};
use mad::data::stats::{grid_free_cells, stats};
use mad::data::{Actions, Dataset, DatasetArrays, DatasetMeta, Provenance, Trajectory};
use mad::envs::{Env, EnvId, Space};
use mad::policy::RandomPolicy;
use numpy::{PyReadonlyArray1, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(load_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(save_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(dataset_info, m)?)?;
    m.add_function(wrap_pyfunction!(dataset_meta, m)?)?;
    m.add_function(wrap_pyfunction!(collect_random, m)?)?;
    Ok(())
}

/// The arrays of a dataset as Python sends them back.
#[derive(FromPyObject)]
pub struct PyDatasetArrays<'py> {
    #[pyo3(item)]
    meta: String,
    #[pyo3(item)]
    observations: PyReadonlyArrayDyn<'py, f32>,
    #[pyo3(item)]
    actions: Bound<'py, PyAny>,
    #[pyo3(item)]
    rewards: PyReadonlyArray1<'py, f32>,
    #[pyo3(item)]
    ends: PyReadonlyArray1<'py, i64>,
    #[pyo3(item)]
    terminated: PyReadonlyArray1<'py, bool>,
    #[pyo3(item)]
    truncated: PyReadonlyArray1<'py, bool>,
}

fn contiguous<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &'a numpy::PyReadonlyArray<'_, T, D>,
    what: &str,
) -> PyResult<&'a [T]> {
    a.as_slice()
        .map_err(|_| value_err(format!("dataset array `{what}` must be C-contiguous")))
}

/// Check arrays from Python as strictly as a file and build the dataset, trajectory by
/// trajectory.
pub fn build(arrays: &PyDatasetArrays<'_>) -> PyResult<Dataset> {
    let meta: DatasetMeta = serde_json::from_str(&arrays.meta)
        .map_err(|e| value_err(format!("dataset `meta` is not mad dataset metadata: {e}")))?;
    let d = meta.observation_space.flat_dim();
    let shape = arrays.observations.shape();
    let rows = match shape {
        [r, w] if *w == d => *r,
        [r] if d == 1 => *r,
        _ => {
            return Err(value_err(format!(
                "dataset array `observations` has shape {shape:?}; the observation space {} needs [rows, {d}]",
                meta.observation_space
            )))
        }
    };
    let observations = contiguous(&arrays.observations, "observations")?;
    finite(observations, d, "dataset array `observations`")?;
    let rewards = contiguous(&arrays.rewards, "rewards")?;
    if rewards.len() != rows {
        return Err(value_err(format!(
            "dataset array `rewards` has {} rows, `observations` {rows}",
            rewards.len()
        )));
    }
    finite(rewards, 1, "dataset array `rewards`")?;
    let ends = contiguous(&arrays.ends, "ends")?;
    let terminated = contiguous(&arrays.terminated, "terminated")?;
    let truncated = contiguous(&arrays.truncated, "truncated")?;
    if terminated.len() != ends.len() || truncated.len() != ends.len() {
        return Err(value_err(format!(
            "dataset arrays `terminated` ({}) and `truncated` ({}) need one flag per trajectory ({} in `ends`)",
            terminated.len(),
            truncated.len(),
            ends.len()
        )));
    }
    let actions = read_actions(&arrays.actions, &meta.action_space, rows)?;
    let mut data = Dataset::new(meta);
    data.reserve(rows);
    let mut start = 0usize;
    for (k, &end) in ends.iter().enumerate() {
        let end = usize::try_from(end).unwrap_or(0);
        if end < start + 2 || end > rows {
            return Err(value_err(format!(
                "dataset array `ends`: trajectory {k} ends at row {} after starting at row {start}; ends must increase by at least 2 (a trajectory holds T + 1 ≥ 2 observations) up to {rows}",
                ends[k]
            )));
        }
        let t = end - start - 1;
        data.push(&Trajectory {
            obs_dim: d,
            observations: observations[start * d..end * d].to_vec(),
            actions: actions.slice(start, t),
            rewards: rewards[start..end - 1].to_vec(),
            terminated: terminated[k],
            truncated: truncated[k],
        })
        .py()?;
        start = end;
    }
    if start != rows {
        return Err(value_err(format!(
            "dataset array `ends` ends at row {start}, but there are {rows} rows"
        )));
    }
    Ok(data)
}

/// Actions read from Python: checked against the space on every row that carries one.
enum RowActions {
    Discrete(Vec<i64>),
    Continuous { dim: usize, values: Vec<f32> },
}

impl RowActions {
    fn slice(&self, start: usize, t: usize) -> Actions {
        match self {
            RowActions::Discrete(v) => Actions::Discrete(v[start..start + t].to_vec()),
            RowActions::Continuous { dim, values } => Actions::Continuous {
                dim: *dim,
                values: values[start * dim..(start + t) * dim].to_vec(),
            },
        }
    }
}

fn read_actions(actions: &Bound<'_, PyAny>, space: &Space, rows: usize) -> PyResult<RowActions> {
    match space {
        Space::Discrete { n } => {
            let a: PyReadonlyArray1<'_, i64> = actions.extract().map_err(|_| {
                value_err(format!(
                    "dataset array `actions` must be int64 of shape [{rows}] for the action space {space}"
                ))
            })?;
            let v = contiguous(&a, "actions")?.to_vec();
            if v.len() != rows {
                return Err(value_err(format!(
                    "dataset array `actions` has {} rows, `observations` {rows}",
                    v.len()
                )));
            }
            // Padding rows (each trajectory's last) must hold a valid index too: the
            // library writes 0 there.
            if let Some(r) = v.iter().position(|&x| x < 0 || x as u64 >= *n as u64) {
                return Err(value_err(format!(
                    "dataset array `actions` row {r} is {}, outside {space}",
                    v[r]
                )));
            }
            Ok(RowActions::Discrete(v))
        }
        Space::Box { .. } => {
            let dim = space.flat_dim();
            let a: PyReadonlyArrayDyn<'_, f32> = actions.extract().map_err(|_| {
                value_err(format!(
                    "dataset array `actions` must be float32 of shape [{rows}, {dim}] for the action space {space}"
                ))
            })?;
            let ok = match a.shape() {
                [r, w] => *r == rows && *w == dim,
                [r] => *r == rows && dim == 1,
                _ => false,
            };
            if !ok {
                return Err(value_err(format!(
                    "dataset array `actions` has shape {:?}, expected [{rows}, {dim}]",
                    a.shape()
                )));
            }
            let values = contiguous(&a, "actions")?.to_vec();
            finite(&values, dim, "dataset array `actions`")?;
            Ok(RowActions::Continuous { dim, values })
        }
    }
}

/// The dict of arrays for `data`, its arrays moved into numpy.
fn to_dict(py: Python<'_>, data: Dataset) -> PyResult<Bound<'_, PyDict>> {
    let d = data.obs_dim();
    let rows = data.n_rows();
    let (meta, arrays) = data.into_arrays();
    let DatasetArrays {
        observations,
        actions,
        rewards,
        ends,
        terminated,
        truncated,
    } = arrays;
    let out = PyDict::new(py);
    out.set_item(
        "meta",
        serde_json::to_string(&meta).map_err(|e| value_err(e.to_string()))?,
    )?;
    out.set_item("observations", matrix(py, observations, rows, d)?)?;
    match actions {
        Actions::Discrete(v) => out.set_item("actions", vector(py, v))?,
        Actions::Continuous { dim, values } => {
            out.set_item("actions", matrix(py, values, rows, dim)?)?
        }
    }
    out.set_item("rewards", vector(py, rewards))?;
    out.set_item(
        "ends",
        vector(py, ends.into_iter().map(|e| e as i64).collect()),
    )?;
    out.set_item("terminated", vector(py, terminated))?;
    out.set_item("truncated", vector(py, truncated))?;
    Ok(out)
}

/// Read a dataset file (`mad collect`'s `.npz`) into a dict of numpy arrays.
#[pyfunction]
fn load_dataset(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyDict>> {
    guard(|| {
        let data = py.detach(|| read_npz(&path)).py()?;
        to_dict(py, data)
    })
}

/// Check the arrays and write them to `path` (atomically: a temp file, then a rename).
#[pyfunction]
fn save_dataset(py: Python<'_>, path: PathBuf, arrays: PyDatasetArrays<'_>) -> PyResult<()> {
    guard(|| {
        let data = build(&arrays)?;
        py.detach(|| write_npz(&path, &data)).py()
    })
}

/// The paper's Table 1 statistics of a dataset, as a JSON string.
#[pyfunction]
fn dataset_info(arrays: PyDatasetArrays<'_>) -> PyResult<String> {
    guard(|| {
        let data = build(&arrays)?;
        let cells = match data.meta.env_id.parse::<EnvId>() {
            Ok(id) => grid_free_cells(&id).py()?,
            Err(_) => None,
        };
        serde_json::to_string(&stats(&data, cells.as_deref())).map_err(|e| value_err(e.to_string()))
    })
}

/// Metadata (JSON) for data of `env_id`. Registered ids take their spaces from the
/// registry; any other id needs both spaces, as the JSON of `mad` spaces.
#[pyfunction]
#[pyo3(signature = (env_id, collector, seed=None, notes=String::new(), observation_space=None, action_space=None))]
fn dataset_meta(
    env_id: &str,
    collector: String,
    seed: Option<u64>,
    notes: String,
    observation_space: Option<String>,
    action_space: Option<String>,
) -> PyResult<String> {
    guard(|| {
        let parse = |json: &str, what: &str| -> PyResult<Space> {
            serde_json::from_str(json).map_err(|e| value_err(format!("{what}: {e}")))
        };
        let (obs_space, action_space, bins) = match (observation_space, action_space) {
            (Some(o), Some(a)) => (
                parse(&o, "observation_space")?,
                parse(&a, "action_space")?,
                None,
            ),
            (None, None) => {
                let id = env_id.parse::<EnvId>().map_err(|_| {
                    value_err(format!(
                        "{env_id:?} is not an env mad knows, so its spaces cannot be looked up: pass observation_space and action_space (gymnasium spaces, e.g. env.observation_space and env.action_space) for your own env"
                    ))
                })?;
                let env = id.make().py()?;
                let spec = env.spec();
                (
                    spec.observation_space.clone(),
                    spec.action_space.clone(),
                    spec.action_bins,
                )
            }
            _ => {
                return Err(value_err(
                    "give both observation_space and action_space, or neither",
                ))
            }
        };
        let mut meta = DatasetMeta::new(
            env_id,
            obs_space,
            action_space,
            Provenance {
                collector,
                seed,
                mad_version: env!("CARGO_PKG_VERSION").into(),
                notes,
            },
        );
        meta.action_bins = bins;
        serde_json::to_string(&meta).map_err(|e| value_err(e.to_string()))
    })
}

/// Collect `n_episodes` random-policy trajectories of `env_id` in Rust.
#[pyfunction]
#[pyo3(signature = (env_id, n_episodes, max_steps=None, seed=0))]
fn collect_random<'py>(
    py: Python<'py>,
    env_id: &str,
    n_episodes: usize,
    max_steps: Option<usize>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    guard(|| {
        if n_episodes == 0 {
            return Err(value_err("n_episodes must be at least 1"));
        }
        if max_steps == Some(0) {
            return Err(value_err(
                "max_steps must be at least 1 (or None for the env's limit)",
            ));
        }
        let id = env_id.parse::<EnvId>().py()?;
        let mut env = id.make().py()?;
        let name = id.name();
        let data = py
            .detach(|| {
                let mut policy = RandomPolicy::new(env.spec().action_space.clone());
                let config = CollectConfig {
                    n_episodes,
                    max_steps,
                    seed,
                };
                collect(&mut env, &name, &mut policy, config, |_, _| {})
            })
            .py()?;
        to_dict(py, data)
    })
}
