//! What a run of the paper's chain is: one typed task per step (collect → φ → ρ → GCSL /
//! agents → evaluation), each calling the library directly. Inputs are other runs'
//! outputs, named relative to the sweep directory.
//!
//! The collect, φ and ρ tasks are the chain's stages ([`mad::chain::collect`],
//! [`mad::chain::embed`], [`mad::chain::dynamics`]), run one task at a time so that a
//! sweep can share a dataset or a φ between runs. The eval task is not the chain's
//! evaluation (Plan-Dist beside a random policy, with the models in memory): it evaluates
//! any policies a sweep names ([`PolicySpec`]), from their run directories, on one
//! budget of env steps.

use super::execute::{Execution, Job};
use mad::agents::gcsl::{self, GcslConfig};
use mad::agents::{ddpg, ddqn};
use mad::chain::{self, CollectionConfig};
use mad::data::npz::{read_npz, write_npz};
use mad::dynamics::DynamicsConfig;
use mad::embedding::{Embedding, EmbeddingConfig};
use mad::error::{MadError, Result};
use mad::eval::{evaluate, Budget, NamedPolicy, PolicyResult};
use mad::policy::{Policy, RandomPolicy};
use mad_envs::{Env, EnvId, EnvOptions, GoalEnv};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The dataset file a [`CollectTask`] writes into its output directory.
pub const DATA_FILE: &str = "data.npz";
/// The per-episode log of an [`EvalTask`] (and of a learning agent, `episodes.csv` too).
pub const EPISODES_FILE: &str = "episodes.csv";

/// One run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Task {
    /// Collect a dataset (`data.npz`, `stats.json`).
    Collect(CollectTask),
    /// Write one of the authors' committed datasets (`data.npz`, `stats.json`).
    Import(ImportTask),
    /// Train φ on a collected dataset.
    Embedding(EmbeddingTask),
    /// Train ρ on a dataset with a trained φ.
    Dynamics(DynamicsTask),
    /// Train GCSL or GCSL-TVP on a dataset.
    Gcsl(GcslTask),
    /// Train DDQN or DDPG (with or without MAD shaping) online.
    Agent(AgentTask),
    /// Evaluate trained policies on the same starts and goals.
    Eval(EvalTask),
}

/// The behaviour policy of a collection: the chain's (`random`, `ddqn`, `ddpg`: ours,
/// learning while it records, with the paper's warm-up and MountainCar's energy shaping).
pub use mad::chain::Collector;

/// Collect `episodes` trajectories in `env`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CollectTask {
    /// Env id.
    pub env: String,
    /// Behaviour policy.
    pub collector: Collector,
    /// Trajectories.
    pub episodes: usize,
    /// Episode limit replacing the registered one.
    pub max_steps: Option<usize>,
    /// Discretize a Box action space into this many values per dimension.
    pub discretize: Option<usize>,
    /// Master seed.
    pub seed: u64,
}

/// Write the authors' committed dataset `dataset` (a name in
/// [`mad::data::authors::DATASETS`]), compiled into the binary, as a collect run would.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportTask {
    /// The dataset's name (`CartPole`, `PointMass`, ...).
    pub dataset: String,
}

/// Train φ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbeddingTask {
    /// The collect run's output directory.
    pub data: PathBuf,
    /// Settings.
    pub config: EmbeddingConfig,
    /// Master seed.
    pub seed: u64,
}

/// Train ρ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsTask {
    /// The collect run's output directory.
    pub data: PathBuf,
    /// The embedding run's output directory.
    pub embedding: PathBuf,
    /// Settings.
    pub config: DynamicsConfig,
    /// Master seed.
    pub seed: u64,
}

/// Train GCSL or GCSL-TVP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GcslTask {
    /// The collect run's output directory.
    pub data: PathBuf,
    /// Settings (the variant among them).
    pub config: GcslConfig,
    /// Master seed.
    pub seed: u64,
}

/// A learning agent's algorithm and settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "algo", content = "config", rename_all = "snake_case")]
pub enum AgentAlgo {
    /// Double DQN.
    Ddqn(ddqn::DdqnConfig),
    /// DDPG.
    Ddpg(ddpg::DdpgConfig),
}

/// Train a learning agent. A MAD shaping potential's `phi` names an embedding run's
/// output directory, relative to the sweep directory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentTask {
    /// Env id.
    pub env: String,
    /// Algorithm and settings.
    pub agent: AgentAlgo,
    /// Master seed.
    pub seed: u64,
}

/// The planner of a Plan-Dist policy (the library's presets, under the name the sweep's
/// tasks have always used).
pub use mad::planner::PlannerPreset as Planner;
/// A policy to evaluate; directories are runs' outputs, relative to the sweep's directory.
/// The one policy grammar of [`mad::policy_spec::PolicySpec`], so a task names a policy as
/// `mad eval` does.
pub use mad::policy_spec::PolicySpec;

/// One labelled policy of an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalPolicy {
    /// Label (its key in `summary.json`).
    pub label: String,
    /// The policy.
    pub policy: PolicySpec,
}

/// Evaluate policies on the same starts and goals for a budget of env steps each.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalTask {
    /// Env id.
    pub env: String,
    /// The policies.
    pub policies: Vec<EvalPolicy>,
    /// Env steps per policy (the last episode finishes).
    pub env_steps: usize,
    /// Master seed (starts and goals).
    pub seed: u64,
    /// SawyerReachXYZ-v0's success radius (the authors: 0.01 m).
    pub sawyer_threshold: Option<f64>,
}

fn summary_json<T: Serialize>(value: &T) -> serde_json::Value {
    serde_json::to_value(value).expect("serializing a summary")
}

impl Task {
    /// The run's master seed.
    pub fn seed(&self) -> u64 {
        match self {
            Task::Collect(t) => t.seed,
            // One file serves every seed; it runs first.
            Task::Import(_) => 0,
            Task::Embedding(t) => t.seed,
            Task::Dynamics(t) => t.seed,
            Task::Gcsl(t) => t.seed,
            Task::Agent(t) => t.seed,
            Task::Eval(t) => t.seed,
        }
    }
}

/// Throughputs of one run on one core, what a plan estimates a fresh sweep's run time
/// from before any of its runs has finished.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Throughputs {
    /// φ: pairs per second (steps × batch size).
    pub phi_pairs: f64,
    /// ρ: pairs per second (steps × batch size).
    pub rho_pairs: f64,
    /// GCSL and GCSL-TVP: steps per second.
    pub gcsl_steps: f64,
    /// DDQN, plain or shaped, and the DDQN collector: env steps per second.
    pub ddqn_env_steps: f64,
    /// DDPG, plain or shaped, and the DDPG collector: env steps per second.
    pub ddpg_env_steps: f64,
    /// Evaluating Plan-Dist: env steps per second.
    pub plan_dist_env_steps: f64,
    /// Evaluating any other policy (GCSL, an agent): env steps per second.
    pub policy_env_steps: f64,
}

/// The built-in throughputs, measured from done markers ([`THROUGHPUT_SOURCE`]).
pub const BUILT_IN_THROUGHPUTS: Throughputs = Throughputs {
    // docs/results/paper-full: seed 8, on an otherwise quiet machine: φ 100 000 steps of
    // 512 pairs in 247 s (median of 6), ρ 10 000 of 512 in 42 s, GCSL 100 000 in 47 s.
    phi_pairs: 205_000.0,
    rho_pairs: 120_000.0,
    gcsl_steps: 2_100.0,
    // /work/runs/paper-authors (docs/results/paper-authors): medians of the 10-seed suite's
    // done markers (`bench/suite_times.py`), 2 jobs beside other work: DDQN(-PR) 6 900 to
    // 8 700, DDPG(-PR) 3 400 to 4 200, Plan-Dist evaluation 5 000, GCSL evaluation 280 000
    // env steps/s. No timed run of a learning collector exists; it is taken to cost what
    // its agent does.
    ddqn_env_steps: 7_000.0,
    ddpg_env_steps: 3_400.0,
    plan_dist_env_steps: 5_000.0,
    policy_env_steps: 280_000.0,
};

/// Where [`BUILT_IN_THROUGHPUTS`] come from, for the plan's output.
pub const THROUGHPUT_SOURCE: &str = "built-in throughputs from done markers on the 2-core development machine, one core per run: \
     φ, ρ and GCSL from the 10-seed paper suite's quiet seeds (docs/results/paper-full), agents and evaluations from the medians \
     of the 182-run paper-authors suite on 2 jobs beside other work (docs/results/paper-authors); a loaded machine takes up to twice as long";

impl Job for Task {
    fn label(&self) -> String {
        match self {
            Task::Collect(t) => format!("collect {} ({:?}) seed {}", t.env, t.collector, t.seed),
            Task::Import(t) => format!("import the authors' {} dataset", t.dataset),
            Task::Embedding(t) => format!("φ on {} seed {}", t.data.display(), t.seed),
            Task::Dynamics(t) => format!("ρ on {} seed {}", t.data.display(), t.seed),
            Task::Gcsl(t) => format!(
                "{} on {} seed {}",
                match t.config.variant {
                    gcsl::Variant::Gcsl => "GCSL",
                    gcsl::Variant::Tvp => "GCSL-TVP",
                },
                t.data.display(),
                t.seed
            ),
            Task::Agent(t) => {
                let (name, shaped) = match &t.agent {
                    AgentAlgo::Ddqn(c) => ("DDQN", c.shaping.is_some()),
                    AgentAlgo::Ddpg(c) => ("DDPG", c.shaping.is_some()),
                };
                format!(
                    "{name}{} on {} seed {}",
                    if shaped { "-PR" } else { "" },
                    t.env,
                    t.seed
                )
            }
            Task::Eval(t) => format!(
                "eval {} ({} policies) seed {}",
                t.env,
                t.policies.len(),
                t.seed
            ),
        }
    }

    /// From the built-in throughputs ([`BUILT_IN_THROUGHPUTS`], where they were measured:
    /// [`THROUGHPUT_SOURCE`]); a sweep that has finished runs scales these by what they
    /// measured ([`super::execute::Calibration`]).
    fn estimate_secs(&self) -> f64 {
        let tp = &BUILT_IN_THROUGHPUTS;
        match self {
            Task::Collect(t) => {
                let steps = t.episodes as f64 * t.max_steps.unwrap_or(200) as f64;
                match t.collector {
                    Collector::Random => 0.1 + steps / 1e6,
                    Collector::Ddqn => steps / tp.ddqn_env_steps,
                    Collector::Ddpg => steps / tp.ddpg_env_steps,
                }
            }
            Task::Import(_) => 0.1,
            Task::Embedding(t) => {
                t.config.schedule.steps as f64 * t.config.batch_size as f64 / tp.phi_pairs
            }
            Task::Dynamics(t) => {
                t.config.schedule.steps as f64 * t.config.batch_size as f64 / tp.rho_pairs
            }
            Task::Gcsl(t) => t.config.schedule.steps as f64 / tp.gcsl_steps,
            Task::Agent(t) => match &t.agent {
                AgentAlgo::Ddqn(c) => c.schedule.steps as f64 / tp.ddqn_env_steps,
                AgentAlgo::Ddpg(c) => c.schedule.steps as f64 / tp.ddpg_env_steps,
            },
            Task::Eval(t) => t
                .policies
                .iter()
                .map(|p| match p.policy {
                    PolicySpec::PlanDist { .. } => t.env_steps as f64 / tp.plan_dist_env_steps,
                    _ => t.env_steps as f64 / tp.policy_env_steps,
                })
                .sum(),
        }
    }

    fn cost_class(&self) -> &'static str {
        match self {
            Task::Collect(t) => match t.collector {
                Collector::Random => "collect (random)",
                Collector::Ddqn => "collect (DDQN)",
                Collector::Ddpg => "collect (DDPG)",
            },
            Task::Import(_) => "import",
            Task::Embedding(_) => "φ",
            Task::Dynamics(_) => "ρ",
            Task::Gcsl(_) => "GCSL",
            Task::Agent(t) => match &t.agent {
                AgentAlgo::Ddqn(_) => "DDQN",
                AgentAlgo::Ddpg(_) => "DDPG",
            },
            Task::Eval(_) => "eval",
        }
    }

    /// The seed: a local sweep finishes the seeds one after the other.
    fn priority(&self) -> u64 {
        self.seed()
    }

    fn resumable(&self) -> bool {
        !matches!(self, Task::Collect(_) | Task::Import(_) | Task::Eval(_))
    }

    fn execute(&self, root: &Path, work: &Path, how: &Execution) -> Result<serde_json::Value> {
        match self {
            Task::Collect(t) => collect(t, work),
            Task::Import(t) => {
                let data = mad::data::authors::by_name(&t.dataset)?.write(&work.join(DATA_FILE))?;
                let stats = mad::data::stats::stats(&data, None);
                mad::io::write_json(&work.join("stats.json"), &stats)?;
                Ok(summary_json(&stats))
            }
            Task::Embedding(t) => {
                let data = read_npz(&root.join(&t.data).join(DATA_FILE))?;
                let s = chain::embed(&data, &t.config, t.seed, how.run_dir(work)?, None, |_| {})?
                    .summary;
                Ok(serde_json::json!({
                    "final_loss": s.final_loss,
                    "n_pairs": s.n_pairs,
                }))
            }
            Task::Dynamics(t) => {
                let data = read_npz(&root.join(&t.data).join(DATA_FILE))?;
                let mut phi = Embedding::load(&root.join(&t.embedding))?;
                let s = chain::dynamics(
                    &data,
                    &mut phi,
                    &t.config,
                    t.seed,
                    how.run_dir(work)?,
                    |_, _| {},
                )?;
                Ok(serde_json::json!({
                    "final_loss": s.final_loss,
                    "one_step_mse": s.one_step_mse,
                    "h_step_mse": s.h_step_mse,
                }))
            }
            Task::Gcsl(t) => {
                let data = read_npz(&root.join(&t.data).join(DATA_FILE))?;
                let s = gcsl::train(&data, &t.config, t.seed, how.run_dir(work)?, |_, _| {})?;
                Ok(serde_json::json!({ "final_loss": s.final_loss }))
            }
            Task::Agent(t) => agent(t, root, work, how),
            Task::Eval(t) => eval(t, root, work),
        }
    }
}

fn collect(t: &CollectTask, work: &Path) -> Result<serde_json::Value> {
    let config = CollectionConfig {
        collector: t.collector.config(),
        n_episodes: t.episodes,
        max_steps: t.max_steps,
        discretize: t.discretize,
    };
    let data = chain::collect(&t.env.parse()?, &config, t.seed, |_, _| {})?.dataset;
    write_npz(&work.join(DATA_FILE), &data)?;
    let stats = mad::data::stats::stats(&data, None);
    mad::io::write_json(&work.join("stats.json"), &stats)?;
    Ok(summary_json(&stats))
}

fn agent(t: &AgentTask, root: &Path, work: &Path, how: &Execution) -> Result<serde_json::Value> {
    let mut env = t.env.parse::<EnvId>()?.make()?;
    // The shaping potential's φ is a run of this sweep.
    let resolve = |s: &mut Option<mad::agents::shaping::ShapingConfig>| {
        if let Some(mad::agents::shaping::ShapingConfig::Mad { phi, .. }) = s {
            *phi = root.join(&*phi);
        }
    };
    let run = how.run_dir(work)?;
    let summary = match &t.agent {
        AgentAlgo::Ddqn(c) => {
            let mut c = c.clone();
            resolve(&mut c.shaping);
            ddqn::train(&mut env, &c, t.seed, run, |_| {})?
        }
        AgentAlgo::Ddpg(c) => {
            let mut c = c.clone();
            resolve(&mut c.shaping);
            ddpg::train(&mut env, &c, t.seed, run, |_| {})?
        }
    };
    let rows = &summary.episodes;
    Ok(serde_json::json!({
        "episodes": rows.len(),
        "updates": summary.updates,
        "mean_return": mad::agents::episodes::recent_return(rows, rows.len()),
        "last100_return": mad::agents::episodes::recent_return(rows, 100),
    }))
}

fn eval(t: &EvalTask, root: &Path, work: &Path) -> Result<serde_json::Value> {
    let id: EnvId = t.env.parse()?;
    let base = id
        .make_with(&EnvOptions {
            sawyer_threshold: t.sawyer_threshold,
            ..EnvOptions::default()
        })
        .map_err(|e| match t.sawyer_threshold {
            Some(_) => MadError::setting("sawyer_threshold", e.to_string()),
            None => e.into(),
        })?;
    let mut loaded = Vec::new();
    let mut bins: Option<usize> = None;
    for p in &t.policies {
        let one = p
            .policy
            .under(root)
            .load(&id.name(), &base.spec().action_space)?;
        if let Some(b) = one.action_bins {
            if bins.is_some_and(|o| o != b) {
                return Err(MadError::mismatch(
                    format!("policy `{}`", p.label),
                    "acts in another discretization than the others; evaluate them separately",
                ));
            }
            bins = Some(b);
        }
        loaded.push((p.label.clone(), one.policy as Box<dyn Policy>));
    }
    let mut env: Box<dyn GoalEnv> = match bins {
        Some(b) => Box::new(mad_envs::Discretized::new(base, b)?),
        None => Box::new(base),
    };
    // Random actions act on the (discretized) env's own actions.
    let space = env.spec().action_space.clone();
    for (p, (_, policy)) in t.policies.iter().zip(loaded.iter_mut()) {
        if matches!(p.policy, PolicySpec::Random) {
            *policy = Box::new(RandomPolicy::new(space.clone()));
        }
    }
    let mut named: Vec<NamedPolicy<'_>> = loaded
        .iter_mut()
        .map(|(label, policy)| NamedPolicy {
            label: label.clone(),
            policy: policy.as_mut(),
        })
        .collect();
    let results = evaluate(
        &mut env,
        &id,
        &mut named,
        Budget::EnvSteps(t.env_steps),
        t.seed,
        |_, _| {},
    )?;
    let summary: std::collections::BTreeMap<&str, &mad::eval::GoalSummary> = results
        .iter()
        .map(|r| (r.label.as_str(), &r.summary))
        .collect();
    mad::io::write_json(&work.join("summary.json"), &summary)?;
    write_episodes(&work.join(EPISODES_FILE), &results)?;
    Ok(summary_json(&summary))
}

/// One evaluation episode, as `episodes.csv` stores it (what the figures read).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalEpisodeRow {
    /// The policy's label.
    pub policy: String,
    /// Episode index.
    pub episode: usize,
    /// Env steps so far, this episode included.
    pub env_steps: usize,
    /// Steps.
    pub length: usize,
    /// Whether it reached the goal.
    pub success: bool,
    /// Final distance to the goal, where defined.
    pub final_distance: Option<f64>,
    /// The return.
    #[serde(rename = "return")]
    pub env_return: f64,
}

fn write_episodes(path: &Path, results: &[PolicyResult]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in results {
        for e in &r.episodes {
            w.serialize(EvalEpisodeRow {
                policy: r.label.clone(),
                episode: e.episode,
                env_steps: e.env_steps,
                length: e.length,
                success: e.success,
                final_distance: e.final_distance,
                env_return: e.env_return,
            })
            .map_err(|e| MadError::bad_file(path, e.to_string()))?;
        }
    }
    let bytes = w
        .into_inner()
        .map_err(|e| MadError::bad_file(path, e.to_string()))?;
    mad::io::write_atomic(path, &bytes)
}

/// Read an evaluation's `episodes.csv`.
pub fn read_eval_episodes(path: &Path) -> Result<Vec<EvalEpisodeRow>> {
    let bytes = mad::io::read(path)?;
    let mut r = csv::Reader::from_reader(bytes.as_slice());
    r.deserialize()
        .map(|row| row.map_err(|e| MadError::bad_file(path, e.to_string())))
        .collect()
}
