//! φ, ρ and Plan-Dist for Python: loading, encoding, distances, planning, training with
//! the CLI's checkpoints, and the paper's goal-reaching evaluation.

use crate::arrays::{finite, matrix, rows, vector};
use crate::data::{build, PyDatasetArrays};
use crate::errors::{guard, value_err, IntoPy};
use crate::interrupt;
use mad::dynamics::{self, DynamicsConfig, LatentDynamics};
use mad::embedding::{train::train, Embedding, EmbeddingConfig};
use mad::envs::{Env, EnvId, Rng, Space, SpaceSample};
use mad::eval::{evaluate, Budget, NamedPolicy};
use mad::limits::MAX_GOALS;
use mad::nn::Matrix;
use mad::planner::{PlanDistPolicy, PlannerConfig, PlannerPreset};
use mad::policy::{EpisodeStart, Policy, TrainedFor};
use mad::policy_spec::PolicySpec;
use mad::run::{Existing, RunDir};
use mad::seed::{stream, Stream};
use mad::settings::Overrides;
use mad::{MadError, Result as MadResult};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArrayDyn};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEmbedding>()?;
    m.add_class::<PyLatentDynamics>()?;
    m.add_class::<PyPlanDist>()?;
    m.add_function(wrap_pyfunction!(train_embedding, m)?)?;
    m.add_function(wrap_pyfunction!(train_dynamics, m)?)?;
    m.add_function(wrap_pyfunction!(teleport_check, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_policies, m)?)?;
    Ok(())
}

fn to_json<T: serde::Serialize>(x: &T) -> PyResult<String> {
    serde_json::to_string(x).map_err(|e| value_err(e.to_string()))
}

pub(crate) fn existing(resume: bool, overwrite: bool) -> PyResult<Existing> {
    match (resume, overwrite) {
        (true, true) => Err(value_err(
            "resume and overwrite exclude each other; choose one",
        )),
        (true, false) => Ok(Existing::Resume),
        (false, true) => Ok(Existing::Overwrite),
        (false, false) => Ok(Existing::Refuse),
    }
}

/// A trained MAD embedding φ: `encode` observations, measure `distance`s.
#[pyclass(name = "RustEmbedding", module = "mad._mad")]
#[derive(Clone)]
pub struct PyEmbedding {
    inner: Embedding,
}

impl PyEmbedding {
    fn encode_rows(
        &mut self,
        obs: &PyReadonlyArrayDyn<'_, f32>,
        what: &str,
    ) -> PyResult<Matrix<f32>> {
        let r = rows(obs, self.inner.spec.obs_dim, what)?;
        self.inner.encode(r.values).py()
    }
}

#[pymethods]
impl PyEmbedding {
    /// Load a model directory written by `mad embed train` or `train_embedding`.
    #[staticmethod]
    fn load(py: Python<'_>, dir: PathBuf) -> PyResult<Self> {
        guard(|| {
            let inner = py.detach(|| Embedding::load(&dir)).py()?;
            Ok(PyEmbedding { inner })
        })
    }

    /// The env id the embedding was trained on.
    #[getter]
    fn env_id(&self) -> String {
        self.inner.spec.env_id.clone()
    }

    /// Width of an observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.spec.obs_dim
    }

    /// Width of a code φ(s).
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    /// Whether d̂(s, g) = d̂(g, s) (the L1 and L2 heads).
    #[getter]
    fn symmetric(&self) -> bool {
        self.inner.spec.distance.is_symmetric()
    }

    /// The model's spec (`embedding.json`) as a JSON string.
    fn spec_json(&self) -> PyResult<String> {
        guard(|| to_json(&self.inner.spec))
    }

    /// φ of `obs` (`[n, obs_dim]` or `[obs_dim]` float32) as `[n, dim]` float32.
    fn encode<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArrayDyn<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        guard(|| {
            let z = self.encode_rows(&obs, "obs")?;
            let (n, d) = (z.rows(), z.cols());
            matrix(py, z.as_slice().to_vec(), n, d)
        })
    }

    /// d̂ from each row of `a` to the same row of `b` (observations; a single row of
    /// either side is paired with every row of the other), as `[n]` float32.
    fn distance<'py>(
        &mut self,
        py: Python<'py>,
        a: PyReadonlyArrayDyn<'py, f32>,
        b: PyReadonlyArrayDyn<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        guard(|| {
            let za = self.encode_rows(&a, "a")?;
            let zb = self.encode_rows(&b, "b")?;
            Ok(vector(py, pair_distances(&self.inner, &za, &zb)?))
        })
    }

    /// d̂ between codes (`[n, dim]` each, or one row broadcast), as `[n]` float32.
    fn code_distance<'py>(
        &self,
        py: Python<'py>,
        a: PyReadonlyArrayDyn<'py, f32>,
        b: PyReadonlyArrayDyn<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        guard(|| {
            let d = self.inner.dim();
            let (ra, rb) = (rows(&a, d, "a")?, rows(&b, d, "b")?);
            let za = Matrix::from_vec(ra.n, d, ra.values.to_vec());
            let zb = Matrix::from_vec(rb.n, d, rb.values.to_vec());
            Ok(vector(py, pair_distances(&self.inner, &za, &zb)?))
        })
    }
}

fn pair_distances(e: &Embedding, za: &Matrix<f32>, zb: &Matrix<f32>) -> PyResult<Vec<f32>> {
    let (na, nb) = (za.rows(), zb.rows());
    let n = match (na, nb) {
        (a, b) if a == b => a,
        (1, b) => b,
        (a, 1) => a,
        _ => {
            return Err(value_err(format!(
                "a has {na} rows and b {nb}; give both the same number, or one of them a single row"
            )))
        }
    };
    Ok((0..n)
        .map(|i| {
            e.distance(
                za.row(if na == 1 { 0 } else { i }),
                zb.row(if nb == 1 { 0 } else { i }),
            )
        })
        .collect())
}

/// A trained latent dynamics model ρ(φ(s), a) ≈ φ(s′).
#[pyclass(name = "RustLatentDynamics", module = "mad._mad")]
#[derive(Clone)]
pub struct PyLatentDynamics {
    inner: LatentDynamics,
}

#[pymethods]
impl PyLatentDynamics {
    /// Load a model directory written by `mad dynamics train` or `train_dynamics`.
    #[staticmethod]
    fn load(py: Python<'_>, dir: PathBuf) -> PyResult<Self> {
        guard(|| {
            let inner = py.detach(|| LatentDynamics::load(&dir)).py()?;
            Ok(PyLatentDynamics { inner })
        })
    }

    /// Number of planning actions (discrete actions, or raw candidates).
    #[getter]
    fn n_actions(&self) -> usize {
        self.inner.spec.n_actions
    }

    /// Width of the codes it predicts.
    #[getter]
    fn latent_dim(&self) -> usize {
        self.inner.spec.latent_dim
    }

    /// The env id it was trained on.
    #[getter]
    fn env_id(&self) -> String {
        self.inner.spec.env_id.clone()
    }

    /// The model's spec (`dynamics.json`) as a JSON string.
    fn spec_json(&self) -> PyResult<String> {
        guard(|| to_json(&self.inner.spec))
    }

    /// ρ(z, a): the predicted next code of each row of `z` (`[n, latent_dim]`) under the
    /// planning action `actions[i]` (`[n]` int64), as `[n, latent_dim]`.
    fn predict<'py>(
        &mut self,
        py: Python<'py>,
        z: PyReadonlyArrayDyn<'py, f32>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        guard(|| {
            let d = self.inner.spec.latent_dim;
            let r = rows(&z, d, "z")?;
            let a = actions
                .as_slice()
                .map_err(|_| value_err("actions must be contiguous"))?;
            if a.len() != r.n {
                return Err(value_err(format!(
                    "{} actions for {} codes (one per code)",
                    a.len(),
                    r.n
                )));
            }
            let k = self.inner.spec.n_actions;
            let actions = a
                .iter()
                .map(|&x| match usize::try_from(x) {
                    Ok(x) if x < k => Ok(x),
                    _ => Err(value_err(format!(
                        "action {x} is not one of ρ's {k} planning actions: give an index in 0..={} (or, for a Box space, the raw actions as floats [n, dim])",
                        k.saturating_sub(1)
                    ))),
                })
                .collect::<PyResult<Vec<_>>>()?;
            let zm = Matrix::from_vec(r.n, d, r.values.to_vec());
            let next = self.inner.step(&zm, &actions);
            matrix(py, next.as_slice().to_vec(), r.n, d)
        })
    }

    /// ρ(z, a) under raw Box actions `actions` (`[n, dim]` float32), the inputs it was
    /// trained on: any action, not only the planning candidates.
    fn predict_raw<'py>(
        &mut self,
        py: Python<'py>,
        z: PyReadonlyArrayDyn<'py, f32>,
        actions: PyReadonlyArrayDyn<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        guard(|| {
            let d = self.inner.spec.latent_dim;
            let r = rows(&z, d, "z")?;
            let width = self
                .inner
                .spec
                .action_input
                .width(self.inner.spec.n_actions);
            let a = rows(&actions, width, "actions")?;
            let zm = Matrix::from_vec(r.n, d, r.values.to_vec());
            let am = Matrix::from_vec(a.n, width, a.values.to_vec());
            let next = self.inner.step_actions(&zm, &am).py()?;
            matrix(py, next.as_slice().to_vec(), r.n, d)
        })
    }
}

fn planner_config(
    rho: &mad::dynamics::DynamicsSpec,
    planner: &str,
    n_sequences: Option<usize>,
    horizon: Option<usize>,
    temperature: Option<f64>,
    guide: Option<usize>,
    settings: Option<&str>,
) -> PyResult<PlannerConfig> {
    // The CLI's `--planner` names and flags, through the library's one resolve: a
    // temperature turns Algorithm 1's argmin into its softmin, as `--softmin` does.
    // `settings` (a JSON object of the planner's settings, the fields `mad plan eval`'s
    // flags set: {"graph": {"edges": {"kind": "steps", "max": 8}}}) sits under the typed
    // arguments.
    let preset = planner.parse::<PlannerPreset>().py()?;
    let mut overrides = Overrides::none();
    if let Some(json) = settings {
        let value: serde_json::Value = serde_json::from_str(json)
            .map_err(|e| value_err(format!("settings= is not valid JSON: {e}")))?;
        overrides = overrides
            .object(serde_json::json!({ "planner": value }), "settings=")
            .py()?;
    }
    let overrides = overrides
        .set("planner.n_sequences", n_sequences, |n| {
            format!("n_sequences={n}")
        })
        .py()?
        .set("planner.horizon", horizon, |h| format!("horizon={h}"))
        .py()?
        .set(mad::planner::TEMPERATURE, temperature, |t| {
            format!("temperature={t}")
        })
        .py()?
        .set("planner.cem.guide", guide, |g| format!("guide={g}"))
        .py()?;
    PlannerConfig::resolve(preset, rho, &overrides).py()
}

/// Plan-Dist (the paper's Algorithm 1, or the authors' planner): model-predictive control
/// in latent space toward a goal observation.
#[pyclass(name = "RustPlanDist", module = "mad._mad")]
pub struct PyPlanDist {
    policy: PlanDistPolicy,
    rng: Rng,
    goal: Option<Vec<f32>>,
}

#[pymethods]
impl PyPlanDist {
    /// Plan with `embedding` and `dynamics`; `planner` is "paper", "authors",
    /// "authors-code", "softmin", "graph", "cem" or "graph-cem" (`mad plan eval
    /// --planner`'s names); the rest
    /// override its settings. The graph planner draws its waypoints from `data` (the
    /// dataset φ and ρ were trained on) with `seed`'s graph stream; CEM with `guide` > 0
    /// seeds its search with `data`'s action sequences.
    #[new]
    #[pyo3(signature = (embedding, dynamics, planner="paper", n_sequences=None, horizon=None, temperature=None, seed=0, data=None, guide=None, settings=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        embedding: &PyEmbedding,
        dynamics: &PyLatentDynamics,
        planner: &str,
        n_sequences: Option<usize>,
        horizon: Option<usize>,
        temperature: Option<f64>,
        seed: u64,
        data: Option<PyDatasetArrays<'_>>,
        guide: Option<usize>,
        settings: Option<&str>,
    ) -> PyResult<Self> {
        guard(|| {
            let config = planner_config(
                &dynamics.inner.spec,
                planner,
                n_sequences,
                horizon,
                temperature,
                guide,
                settings,
            )?;
            let (phi, rho) = (embedding.inner.clone(), dynamics.inner.clone());
            let policy = match data {
                Some(arrays) if config.reads_dataset() => {
                    let data = build(&arrays)?;
                    py.detach(|| {
                        PlanDistPolicy::with_dataset(
                            config,
                            phi,
                            rho,
                            &data,
                            &mut stream(seed, Stream::Graph),
                        )
                    })
                    .py()?
                }
                Some(_) => {
                    return Err(value_err(format!(
                        "data= is read by the graph planners (planner=\"graph\" or \"graph-cem\") and a guided CEM (guide > 0); planner={planner:?} reads no dataset"
                    )))
                }
                None => PlanDistPolicy::new(config, phi, rho).py()?,
            };
            Ok(PyPlanDist {
                policy,
                rng: stream(seed, Stream::Policy),
                goal: None,
            })
        })
    }

    /// The planner's settings as a JSON string.
    fn config_json(&self) -> PyResult<String> {
        guard(|| to_json(self.policy.planner.config()))
    }

    /// The graph planner's build figures and decision counts so far, as a JSON string
    /// (`null` without a graph).
    fn graph_stats_json(&self) -> PyResult<String> {
        guard(|| to_json(&self.policy.graph_stats()))
    }

    /// The dataset row of the waypoint the graph planner's last decision aimed at; None
    /// when it went straight to the goal, before the first decision, or without a graph.
    fn subgoal(&self) -> Option<usize> {
        self.policy.graph().and_then(|g| g.subgoal())
    }

    /// The graph planner's routes toward the current goal: the waypoints' dataset rows,
    /// their cost-to-go D(w) (∞ without a route), each next hop's dataset row (-1: the
    /// goal; -2: no route) and its d̂, and the jump probabilities with `jumps`. None
    /// without a graph or before the first act.
    #[allow(clippy::type_complexity)]
    fn graph_routes<'py>(
        &self,
        py: Python<'py>,
    ) -> Option<(
        Vec<usize>,
        Bound<'py, PyArray1<f32>>,
        Vec<i64>,
        Bound<'py, PyArray1<f32>>,
        Option<Bound<'py, PyArray1<f32>>>,
    )> {
        use mad::planner::graph::Hop;
        let graph = self.policy.graph()?;
        let routes = graph.routes();
        if routes.cost.is_empty() {
            return None;
        }
        let rows = graph.waypoint_rows();
        let next = routes
            .next
            .iter()
            .map(|h| match *h {
                Hop::Goal => -1,
                Hop::None => -2,
                Hop::Waypoint(w) => rows[w] as i64,
            })
            .collect();
        Some((
            rows.to_vec(),
            PyArray1::from_slice(py, &routes.cost),
            next,
            PyArray1::from_slice(py, &routes.hop),
            graph
                .jump_probabilities()
                .map(|p| PyArray1::from_slice(py, p)),
        ))
    }

    /// Start afresh for a new episode, as a planner built with `seed` would: the policy's
    /// random stream drawn again from `seed`, and the next act starts an episode even
    /// toward the same goal. What was built from the data (the graph's waypoints, edges
    /// and cached routes, CEM's guiding candidates) is kept.
    fn reseed(&mut self, seed: u64) {
        self.rng = stream(seed, Stream::Policy);
        self.goal = None;
    }

    /// The action toward `goal` from `obs`: an int for a discrete model, the chosen
    /// candidate as a float32 array for a raw (Box) one. `hints`, `k × H × dim` values,
    /// are action sequences CEM's first iteration of this decision draws (`Cem::hint`).
    #[pyo3(signature = (obs, goal, hints=None))]
    fn act(
        &mut self,
        py: Python<'_>,
        obs: PyReadonlyArray1<'_, f32>,
        goal: PyReadonlyArray1<'_, f32>,
        hints: Option<PyReadonlyArray1<'_, f32>>,
    ) -> PyResult<Py<PyAny>> {
        guard(|| {
            let d = self.policy.embedding.spec.obs_dim;
            let (o, g) = (
                obs.as_slice()
                    .map_err(|_| value_err("obs must be contiguous"))?,
                goal.as_slice()
                    .map_err(|_| value_err("goal must be contiguous"))?,
            );
            if o.len() != d {
                return Err(value_err(format!(
                    "obs has {} values; the embedding takes observations of {d}",
                    o.len()
                )));
            }
            finite(o, d, "obs")?;
            // One goal, or a goal set of k rows (d̂ to the nearest of them).
            if g.is_empty() || g.len() % d != 0 || g.len() / d > MAX_GOALS {
                return Err(value_err(format!(
                    "goal has {} values; give one observation of {d}, or a set of 1 to {MAX_GOALS} of them (k × {d} values, mad.limits MAX_GOALS)",
                    g.len()
                )));
            }
            finite(g, d, "goal")?;
            if self.goal.as_deref() != Some(g) {
                self.policy
                    .start_episode(&EpisodeStart {
                        goal: Some(g),
                        max_steps: None,
                    })
                    .py()?;
                self.goal = Some(g.to_vec());
            }
            if let Some(hints) = &hints {
                let h = hints
                    .as_slice()
                    .map_err(|_| value_err("hints must be contiguous"))?;
                self.policy.hint(h).py()?;
            }
            let action = self.policy.act(o, &mut self.rng).py()?;
            Ok(match action {
                SpaceSample::Discrete(a) => a.into_pyobject(py)?.into_any().unbind(),
                SpaceSample::Continuous(x) => vector(py, x).into_any().unbind(),
            })
        })
    }
}

/// Settings from JSON, an error naming the setting's path (`schedule.steps`).
fn parse_config<T: serde::Serialize + serde::de::DeserializeOwned>(
    json: &str,
    what: &str,
) -> PyResult<T> {
    mad::io::settings_from_json(json, &format!("{what} settings")).py()
}

/// Train φ on a dataset into `out` (the CLI's run directory: config, checkpoints,
/// metrics, model), with the GIL released; Ctrl-C stops it at the next step.
#[pyfunction]
#[pyo3(signature = (dataset, out, config, seed=0, resume=false, overwrite=false, progress=false))]
#[allow(clippy::too_many_arguments)]
fn train_embedding(
    py: Python<'_>,
    dataset: PyDatasetArrays<'_>,
    out: PathBuf,
    config: &str,
    seed: u64,
    resume: bool,
    overwrite: bool,
    progress: bool,
) -> PyResult<PyEmbedding> {
    guard(|| {
        let data = build(&dataset)?;
        let config: EmbeddingConfig = parse_config(config, "embedding")?;
        let existing = existing(resume, overwrite)?;
        let summary = interrupt::run(py, move |stop| {
            let run = RunDir::open(&out, existing).py()?.with_stop(stop);
            let mut lines = crate::progress::Lines::new("train φ", progress);
            train(&data, &config, seed, run, |p| {
                lines.report(p.step, p.total, p.loss)
            })
            .py()
        })?;
        Ok(PyEmbedding {
            inner: summary.embedding,
        })
    })
}

/// Train ρ on a dataset with the frozen `embedding` into `out`, as `train_embedding`.
#[pyfunction]
#[pyo3(signature = (dataset, embedding, out, config, seed=0, resume=false, overwrite=false, progress=false))]
#[allow(clippy::too_many_arguments)]
fn train_dynamics(
    py: Python<'_>,
    dataset: PyDatasetArrays<'_>,
    embedding: &PyEmbedding,
    out: PathBuf,
    config: &str,
    seed: u64,
    resume: bool,
    overwrite: bool,
    progress: bool,
) -> PyResult<PyLatentDynamics> {
    guard(|| {
        let data = build(&dataset)?;
        let config: DynamicsConfig = parse_config(config, "dynamics")?;
        let existing = existing(resume, overwrite)?;
        let mut phi = embedding.inner.clone();
        let summary = interrupt::run(py, move |stop| {
            let run = RunDir::open(&out, existing).py()?.with_stop(stop);
            let mut lines = crate::progress::Lines::new("train ρ", progress);
            let total = config.schedule.steps;
            dynamics::train(&data, &mut phi, &config, seed, run, |step, loss| {
                lines.report(step, total, loss)
            })
            .py()
        })?;
        Ok(PyLatentDynamics {
            inner: summary.model,
        })
    })
}

/// A Python callable `policy(obs, goal) -> action` as a library policy. It runs on the
/// evaluation's worker thread and takes the GIL for each call.
struct CallablePolicy {
    label: String,
    callable: Py<PyAny>,
    action_space: Space,
    goal: Option<Vec<f32>>,
}

impl Policy for CallablePolicy {
    fn name(&self) -> String {
        self.label.clone()
    }

    fn start_episode(&mut self, start: &EpisodeStart<'_>) -> MadResult<()> {
        self.goal = start.goal.map(<[f32]>::to_vec);
        Ok(())
    }

    fn act(&mut self, obs: &[f32], _rng: &mut Rng) -> MadResult<SpaceSample> {
        let fail = |reason: String| MadError::input(format!("policy `{}`", self.label), reason);
        Python::attach(|py| {
            let goal = self.goal.clone().map(|g| vector(py, g));
            let out = self
                .callable
                .call1(py, (vector(py, obs.to_vec()), goal))
                .map_err(|e| fail(format!("raised {e}")))?;
            let out = out.bind(py);
            match &self.action_space {
                Space::Discrete { n } => {
                    let a: i64 = out
                        .extract()
                        .map_err(|_| fail(format!("must return an int action, got {out}")))?;
                    match usize::try_from(a) {
                        Ok(a) if a < *n => Ok(SpaceSample::Discrete(a)),
                        _ => Err(fail(format!("returned {a}, outside Discrete({n})"))),
                    }
                }
                Space::Box { .. } => {
                    let x: Vec<f32> = out
                        .extract()
                        .map_err(|_| fail(format!("must return a float sequence, got {out}")))?;
                    if x.len() != self.action_space.flat_dim() || x.iter().any(|v| !v.is_finite()) {
                        return Err(fail(format!(
                            "returned {x:?}; actions of {} need {} finite values",
                            self.action_space,
                            self.action_space.flat_dim()
                        )));
                    }
                    Ok(SpaceSample::Continuous(x))
                }
            }
        })
    }
}

/// A policy that fails its next action once Ctrl-C has set `stop`, so an evaluation ends
/// promptly (the error becomes `KeyboardInterrupt`).
struct Stoppable {
    inner: Box<dyn Policy + Send>,
    stop: Arc<AtomicBool>,
}

impl Policy for Stoppable {
    fn name(&self) -> String {
        self.inner.name()
    }

    fn start_episode(&mut self, start: &EpisodeStart<'_>) -> MadResult<()> {
        self.inner.start_episode(start)
    }

    fn trained_for(&self) -> Option<TrainedFor> {
        self.inner.trained_for()
    }

    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> MadResult<SpaceSample> {
        if self.stop.load(Ordering::Relaxed) {
            return Err(MadError::input("the evaluation", "was interrupted"));
        }
        self.inner.act(obs, rng)
    }
}

/// Evaluate policies on the paper's goal-reaching protocol: every policy meets the same
/// starts and goals. `policies` maps labels to a `RustPlanDist`, a policy spec in the
/// library's one grammar (`mad::policy_spec::PolicySpec`: `"random"`,
/// `"plan-dist:PHI,RHO[,PLANNER]"`, `"gcsl:DIR[,greedy|sample]"`, `"ddqn:DIR"`,
/// `"ddpg:DIR"`, and `"agent:DIR"` for either agent) or a callable
/// `policy(obs, goal) -> action`. Returns
/// the results as JSON (`mad eval`'s `summary.json` and every episode).
#[pyfunction]
#[pyo3(signature = (env_id, policies, episodes=None, env_steps=None, seed=0))]
fn evaluate_policies(
    py: Python<'_>,
    env_id: &str,
    policies: Vec<(String, Bound<'_, PyAny>)>,
    episodes: Option<usize>,
    env_steps: Option<usize>,
    seed: u64,
) -> PyResult<String> {
    guard(|| {
        let budget = match (episodes, env_steps) {
            (Some(n), None) => Budget::Episodes(n),
            (None, Some(t)) => Budget::EnvSteps(t),
            _ => return Err(value_err("give exactly one of episodes and env_steps")),
        };
        let id = env_id.parse::<EnvId>().py()?;
        let mut env = id.make().py()?;
        let action_space = env.spec().action_space.clone();
        let mut owned: Vec<(String, Box<dyn Policy + Send>)> = Vec::new();
        for (label, p) in policies {
            let policy: Box<dyn Policy + Send> = if let Ok(plan) = p.cast::<PyPlanDist>() {
                let plan = plan.borrow();
                let inner = &plan.policy;
                inner.dynamics.check_action_space(&action_space).py()?;
                Box::new(
                    PlanDistPolicy::new(
                        *inner.planner.config(),
                        inner.embedding.clone(),
                        inner.dynamics.clone(),
                    )
                    .py()?,
                )
            } else if let Ok(s) = p.extract::<String>() {
                // The library's one policy grammar, as `mad eval` reads it.
                let spec: PolicySpec = s
                    .parse()
                    .map_err(|e| value_err(format!("policy `{label}`: {e}")))?;
                let loaded = py.detach(|| spec.load(&id.name(), &action_space)).py()?;
                if let Some(bins) = loaded.action_bins {
                    return Err(value_err(format!(
                        "policy `{label}` acts in {id} discretized into {bins} values per dimension, which evaluate does not build; evaluate it with the mad command line"
                    )));
                }
                loaded.policy
            } else if p.is_callable() {
                Box::new(CallablePolicy {
                    label: label.clone(),
                    callable: p.unbind(),
                    action_space: action_space.clone(),
                    goal: None,
                })
            } else {
                return Err(value_err(format!(
                    "policy `{label}` is a {}; use a PlanDist, a policy spec (\"random\", \"gcsl:DIR\", \"ddqn:DIR\", ...) or a callable",
                    p.get_type()
                )));
            };
            owned.push((label, policy));
        }
        if owned.is_empty() {
            return Err(value_err("no policies to evaluate"));
        }
        let results = interrupt::run(py, move |stop| {
            let mut stoppable: Vec<(String, Stoppable)> = owned
                .into_iter()
                .map(|(label, inner)| {
                    let stop = Arc::clone(&stop);
                    (label, Stoppable { inner, stop })
                })
                .collect();
            let mut named: Vec<NamedPolicy<'_>> = stoppable
                .iter_mut()
                .map(|(label, p)| NamedPolicy {
                    label: label.clone(),
                    policy: p,
                })
                .collect();
            evaluate(&mut env, &id, &mut named, budget, seed, |_, _| {}).py()
        })?;
        to_json(&results)
    })
}

/// Expected against optimistic (MAD) distances on the teleporting, slippery grid whose
/// truth is known (`mad plan expected`): the figures as a JSON string.
#[pyfunction]
#[pyo3(signature = (data_episodes=1000, episodes=2000, seed=0))]
fn teleport_check(
    py: Python<'_>,
    data_episodes: usize,
    episodes: usize,
    seed: u64,
) -> PyResult<String> {
    guard(|| {
        let config = mad::planner::ssp::TeleportCheckConfig {
            data_episodes,
            episodes,
            seed,
        };
        let check = py
            .detach(|| mad::planner::ssp::teleport_check(config))
            .py()?;
        to_json(&check)
    })
}
