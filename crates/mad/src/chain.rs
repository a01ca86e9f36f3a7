//! The paper's chain, written once (Steccanella & Jonsson 2022): collect reward-free
//! trajectories ("Experiments": a random policy, or on classic control the learning agent
//! that made Table 1's datasets) → train the embedding φ on them (Sec. "Learning a State
//! Embedding", eq. relaxed_pf) → train the latent dynamics ρ with φ frozen (Sec. "Learning
//! Transition Models") → evaluate Plan-Dist (Algorithm 1) on random goals beside a random
//! policy, on the same starts and goals.
//!
//! Each [`Stage`] is one function with a named output: [`collect`] → [`Collected`],
//! [`embed`] → [`Embedded`] (φ and, given a ground truth, its figures against the exact
//! MAD), [`dynamics`] → [`DynamicsSummary`], [`evaluate`] → [`PlanOutcome`]. [`run`]
//! composes the four into one directory:
//!
//! ```text
//! DIR/data.npz      the collected dataset            (DATA_FILE)
//! DIR/embedding/    φ's model directory              (EMBEDDING_DIR)
//! DIR/dynamics/     ρ's model directory              (DYNAMICS_DIR)
//! DIR/plan/         episodes.csv and summary.json    (PLAN_DIR)
//! ```
//!
//! Every front end that runs the chain, or part of it, calls these and nothing else:
//! `mad demo` calls [`run`]; `mad embed ablate` calls [`embed`], [`dynamics`] and
//! [`evaluate`] on a dataset it is given; `mad plan eval` calls [`evaluate`]; the sweep's
//! collect, φ and ρ tasks call [`collect`], [`embed`] and [`dynamics`].
//!
//! The chain has no clock and prints nothing: a caller that times or prints its stages
//! does so through [`Hooks`], which hear each stage start, progress and finish. A stage
//! draws from the master seed's named streams exactly as the library's trainers do
//! ([`crate::seed`]), so a stage run alone gives the numbers it gives inside the chain.

use crate::agents::{ddpg, ddqn, Behaviour, CollectorConfig, CollectorKind};
use crate::data::collect::{collect_after_warmup, CollectConfig};
use crate::data::Dataset;
use crate::dynamics::{DynamicsConfig, DynamicsSummary, LatentDynamics};
use crate::embedding::eval::{evaluate_against, EvalReport, Reference};
use crate::embedding::train::{Progress as EmbeddingProgress, TrainSummary};
use crate::embedding::{Embedding, EmbeddingConfig};
use crate::error::{MadError, Result};
use crate::eval::{Budget, EpisodeRecord, GoalSummary, NamedPolicy};
use crate::planner::graph::GraphStats;
use crate::planner::simulator::SimulatorPlanDist;
use crate::planner::{PlanDistPolicy, PlannerConfig};
use crate::policy::{Policy, RandomPolicy};
use crate::run::RunDir;
use crate::seed::{stream, Stream};
use mad_envs::{Env, EnvId, EnvOptions, GoalEnv, Space};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The dataset [`run`] writes into its directory.
pub const DATA_FILE: &str = "data.npz";
/// φ's model directory inside [`run`]'s directory.
pub const EMBEDDING_DIR: &str = "embedding";
/// ρ's model directory inside [`run`]'s directory.
pub const DYNAMICS_DIR: &str = "dynamics";
/// The evaluation's directory inside [`run`]'s directory.
pub const PLAN_DIR: &str = "plan";
/// The per-episode log [`evaluate`] writes.
pub const EPISODES_FILE: &str = "episodes.csv";
/// The summary [`evaluate`] writes ([`PlanReport`]).
pub const SUMMARY_FILE: &str = "summary.json";

/// A stage of the chain, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Collect trajectories ([`collect`]).
    Collect,
    /// Train φ and measure it ([`embed`]).
    Embed,
    /// Train ρ with φ frozen ([`dynamics`]).
    Dynamics,
    /// Plan-Dist beside a random policy ([`evaluate`]).
    Evaluate,
}

impl Stage {
    /// The four stages in the order they run.
    pub const ALL: [Stage; 4] = [
        Stage::Collect,
        Stage::Embed,
        Stage::Dynamics,
        Stage::Evaluate,
    ];

    /// Its position in the chain, from 1.
    pub fn number(self) -> usize {
        match self {
            Stage::Collect => 1,
            Stage::Embed => 2,
            Stage::Dynamics => 3,
            Stage::Evaluate => 4,
        }
    }

    /// Its name in a record (`collect`, `embedding`, `dynamics`, `plan`: the names of its
    /// output in [`run`]'s directory).
    pub fn name(self) -> &'static str {
        match self {
            Stage::Collect => "collect",
            Stage::Embed => EMBEDDING_DIR,
            Stage::Dynamics => DYNAMICS_DIR,
            Stage::Evaluate => PLAN_DIR,
        }
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Who collects the trajectories.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Collector {
    /// Uniform random actions.
    Random,
    /// A DDQN recorded while it learns (our collector: the paper's Table 2 agent, its
    /// warm-up and, on MountainCar, its energy shaping).
    Ddqn,
    /// A DDPG recorded while it learns (our collector, as [`Collector::Ddqn`]).
    Ddpg,
}

crate::named!(Collector, "collecting policy", {
    Random => "random": "uniform random actions",
    Ddqn => "ddqn": "a DDQN recorded while it learns (Table 1's datasets)",
    Ddpg => "ddpg": "a DDPG recorded while it learns (Table 1's Pendulum dataset)",
});

impl Collector {
    /// What the paper collected `env`'s data with: the learning agent of Table 1 on
    /// classic control (DDQN; DDPG on Pendulum, whose actions are continuous), because
    /// random actions never reach MountainCar's flag; random actions on the grids,
    /// KeyDoor and Sawyer.
    pub fn paper(env: &EnvId) -> Collector {
        match env {
            EnvId::MountainCarV0 | EnvId::CartPoleV0 | EnvId::CartPoleV1 | EnvId::AcrobotV1 => {
                Collector::Ddqn
            }
            EnvId::PendulumV0 | EnvId::PendulumV1 => Collector::Ddpg,
            EnvId::GridWorldV0
            | EnvId::GridWorldV1
            | EnvId::KeyDoorV0
            | EnvId::SawyerReachXyzV0
            | EnvId::GridMap(_) => Collector::Random,
        }
    }

    /// Our collector protocol around this policy ([`CollectorConfig::paper`]); a learning
    /// agent learns for as long as it collects, so its step budget is unbounded.
    pub fn config(self) -> CollectorConfig {
        CollectorConfig::paper(match self {
            Collector::Random => Behaviour::Random,
            Collector::Ddqn => {
                Behaviour::Ddqn(ddqn::DdqnConfig::paper(crate::limits::MAX_ENV_STEPS))
            }
            Collector::Ddpg => {
                Behaviour::Ddpg(ddpg::DdpgConfig::paper(crate::limits::MAX_ENV_STEPS))
            }
        })
    }
}

/// What [`collect`] records.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectionConfig {
    /// The behaviour policy and its protocol (ours for a [`Collector`]:
    /// [`Collector::config`]; the authors' reproduced, or any agent settings).
    pub collector: CollectorConfig,
    /// Trajectories to record.
    pub n_episodes: usize,
    /// An episode limit replacing the env's registered one.
    pub max_steps: Option<usize>,
    /// Discretize a Box action space into this many values per dimension.
    pub discretize: Option<usize>,
}

impl CollectionConfig {
    /// Check every setting against `env` before anything is collected: at least one
    /// episode, an episode limit of at least 1, the collector's settings, and the rows
    /// the episodes can make ([`CollectConfig::validate`]: episodes × (limit + 1) within
    /// [`crate::limits::MAX_DATASET_ROWS`]), the limit being `max_steps`, else the
    /// collector protocol's, else the env's.
    pub fn validate(&self, env: &EnvId) -> Result<()> {
        if self.n_episodes == 0 {
            return Err(MadError::setting("n_episodes", "must be at least 1"));
        }
        self.collector.validate()?;
        if let Some(m) = self.max_steps {
            crate::limits::check_size("max_steps", m, mad_envs::registry::MAX_EPISODE_STEPS)?;
        }
        let made = env.make_with(&EnvOptions {
            max_steps: self.max_steps,
            ..EnvOptions::default()
        })?;
        CollectConfig {
            n_episodes: self.n_episodes,
            max_steps: None,
            seed: 0,
        }
        .validate(self.episode_limit(made.spec().max_episode_steps))?;
        // The collector must fit the env (an agent's shaping, its action space): build it
        // once here, before anything is collected or written.
        let made: Box<dyn GoalEnv> = match self.discretize {
            Some(bins) => Box::new(mad_envs::Discretized::new(made, bins)?),
            None => Box::new(made),
        };
        self.collector.make(&*made, &env.name(), 0).map(|_| ())
    }

    /// The episode limit episodes are collected under, given the env's registered one:
    /// `max_steps` when set, else the collector protocol's.
    fn episode_limit(&self, registered: Option<usize>) -> Option<usize> {
        self.max_steps
            .or_else(|| self.collector.episode_limit(registered))
    }
}

impl CollectionConfig {
    /// `n_episodes` trajectories by `collector` in `env`, ready to plan over: random
    /// actions on a Box space are discretized into
    /// [`mad_envs::discretize::SAWYER_DEFAULT_BINS`] values per dimension, so that ρ
    /// learns and Plan-Dist chooses among the actions that were taken; a learning DDPG
    /// keeps its continuous actions (ρ then plans over a grid of candidates of them).
    pub fn for_planning(
        env: &EnvId,
        collector: Collector,
        n_episodes: usize,
        max_steps: Option<usize>,
    ) -> Result<CollectionConfig> {
        let boxed = matches!(env.make()?.spec().action_space, Space::Box { .. });
        Ok(CollectionConfig {
            collector: collector.config(),
            n_episodes,
            max_steps,
            discretize: (collector == Collector::Random && boxed)
                .then_some(mad_envs::discretize::SAWYER_DEFAULT_BINS),
        })
    }
}

/// Everything [`run`] needs.
#[derive(Debug, Clone)]
pub struct ChainConfig {
    /// The env.
    pub env: EnvId,
    /// The data.
    pub collection: CollectionConfig,
    /// φ's settings.
    pub embedding: EmbeddingConfig,
    /// Measure φ against the exact MAD after training (envs with a finite state space).
    pub measure_embedding: bool,
    /// ρ's settings.
    pub dynamics: DynamicsConfig,
    /// The evaluation.
    pub evaluation: PlanEvalConfig,
    /// The master seed of every stage.
    pub seed: u64,
}

impl ChainConfig {
    /// Check every stage's settings before anything runs, each error naming its stage's
    /// section (`collection.n_episodes`, `embedding.schedule.steps`,
    /// `dynamics.schedule.steps`, `evaluation.episodes`, `evaluation.planner.horizon`), so a
    /// bad budget is refused before φ and ρ train rather than after.
    pub fn validate(&self) -> Result<()> {
        let within = |section: &'static str| {
            move |e: MadError| match e {
                MadError::InvalidSetting { setting, reason } => {
                    MadError::setting(format!("{section}.{setting}"), reason)
                }
                other => other,
            }
        };
        self.collection
            .validate(&self.env)
            .map_err(within("collection"))?;
        self.embedding.validate().map_err(within("embedding"))?;
        self.dynamics.validate().map_err(within("dynamics"))?;
        self.evaluation
            .budget
            .validate()
            .map_err(within("evaluation"))?;
        // The actions Plan-Dist will choose among: the env's, its discretization's, or ρ's
        // grid of candidates over a Box.
        let space = self.env.make()?.spec().action_space.clone();
        let n_actions = match (&space, self.collection.discretize) {
            (Space::Discrete { n }, _) => *n,
            (Space::Box { .. }, bins) => {
                let bins = bins.unwrap_or(self.dynamics.planning_bins);
                let dim = u32::try_from(space.flat_dim()).unwrap_or(u32::MAX);
                bins.saturating_pow(dim)
            }
        };
        // Algorithm 1's settings are named under `planner` (`planner.horizon`).
        self.evaluation
            .planner
            .validate(n_actions)
            .map_err(within("evaluation"))
    }
}

/// What the collect stage produced.
#[derive(Debug, Clone)]
pub struct Collected {
    /// The recorded trajectories.
    pub dataset: Dataset,
    /// The behaviour policy's name (`random`, `ddqn`, ...).
    pub policy: String,
    /// Episodes a learning collector played (and learned from) before recording.
    pub warmup_episodes: usize,
}

/// What the embedding stage produced.
#[derive(Debug, Clone)]
pub struct Embedded {
    /// The trained φ and its training figures.
    pub summary: TrainSummary,
    /// φ against the ground truth it was given.
    pub quality: Option<EvalReport>,
}

/// How [`evaluate`] plans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlanThrough {
    /// Through ρ, the paper's Plan-Dist.
    #[default]
    Dynamics,
    /// Through a copy of the true env in place of ρ (Algorithm 1 over ρ's candidate
    /// actions, scoring the states the env visits): the probe that tests φ alone.
    Simulator,
}

/// What [`evaluate`] runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanEvalConfig {
    /// Plan-Dist's settings. A graph planner (`planner.graph`) needs [`evaluate`]'s
    /// dataset, the data φ and ρ were trained on, to draw its waypoints from.
    pub planner: PlannerConfig,
    /// Through ρ or the true env.
    pub through: PlanThrough,
    /// Episodes or env steps, for each of the two policies.
    pub budget: Budget,
}

/// Both policies' results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanReport {
    /// The env.
    pub env_id: String,
    /// Planner settings.
    pub planner: PlannerConfig,
    /// Actions the planner chooses among (discrete actions, or ρ's raw candidates).
    pub n_actions: usize,
    /// Plan-Dist.
    pub plan_dist: GoalSummary,
    /// Uniform random actions.
    pub random: GoalSummary,
    /// Whether Plan-Dist planned through the true simulator instead of ρ.
    pub simulator: bool,
    /// The graph planner's figures: its build, and its decisions over the evaluation
    /// (absent without a graph).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub graph: Option<GraphStats>,
}

/// What the evaluation stage produced: the report and every episode.
#[derive(Debug, Clone)]
pub struct PlanOutcome {
    /// The summaries.
    pub report: PlanReport,
    /// Plan-Dist's episodes.
    pub plan_dist: Vec<EpisodeRecord>,
    /// The random policy's episodes, on the same starts and goals.
    pub random: Vec<EpisodeRecord>,
}

/// The label of Plan-Dist's episodes in [`Progress::Evaluate`] and `episodes.csv`.
pub const PLAN_DIST: &str = "plan_dist";
/// The label of the random policy's episodes.
pub const RANDOM: &str = "random";

/// What [`run`] produced, stage by stage.
#[derive(Debug, Clone)]
pub struct ChainOutputs {
    /// The data.
    pub collected: Collected,
    /// φ.
    pub embedded: Embedded,
    /// ρ.
    pub dynamics: DynamicsSummary,
    /// The evaluation.
    pub plan: PlanOutcome,
}

/// Where a stage is.
#[derive(Debug, Clone, Copy)]
pub enum Progress<'a> {
    /// Recorded episode `episode` (from 0) of `steps` steps.
    Collect {
        /// Its index.
        episode: usize,
        /// Its length.
        steps: usize,
    },
    /// φ's training.
    Embed(EmbeddingProgress),
    /// ρ's training.
    Dynamics {
        /// Steps done.
        step: usize,
        /// The mean loss of the last logging interval.
        loss: f64,
    },
    /// One finished evaluation episode of `policy` ([`PLAN_DIST`] runs first, then
    /// [`RANDOM`]).
    Evaluate {
        /// The policy's label.
        policy: &'a str,
        /// The episode.
        episode: &'a EpisodeRecord,
    },
}

/// A finished stage's output, as [`Hooks::finished`] sees it.
#[derive(Debug, Clone, Copy)]
pub enum StageOutput<'a> {
    /// The data.
    Collect(&'a Collected),
    /// φ.
    Embed(&'a Embedded),
    /// ρ.
    Dynamics(&'a DynamicsSummary),
    /// The evaluation.
    Evaluate(&'a PlanOutcome),
}

impl StageOutput<'_> {
    /// The stage that produced it.
    pub fn stage(&self) -> Stage {
        match self {
            StageOutput::Collect(_) => Stage::Collect,
            StageOutput::Embed(_) => Stage::Embed,
            StageOutput::Dynamics(_) => Stage::Dynamics,
            StageOutput::Evaluate(_) => Stage::Evaluate,
        }
    }
}

/// An error of the caller's, raised from [`Hooks::finished`].
pub type HookError = Box<dyn std::error::Error + Send + Sync>;

/// What a caller of [`run`] hears: each stage's start, its progress and its output (where
/// a front end times, prints, or draws a figure of the output before the next stage).
/// Every method does nothing unless implemented; `()` hears nothing.
pub trait Hooks {
    /// `stage` begins.
    fn started(&mut self, _stage: Stage) {}
    /// A stage moved on.
    fn progress(&mut self, _progress: Progress<'_>) {}
    /// A stage finished with `output`, written into its place in [`run`]'s directory. An
    /// error stops the chain ([`MadError::Hook`]).
    fn finished(&mut self, _output: StageOutput<'_>) -> std::result::Result<(), HookError> {
        Ok(())
    }
}

impl Hooks for () {}

fn finished(hooks: &mut impl Hooks, output: StageOutput<'_>) -> Result<()> {
    hooks.finished(output).map_err(|source| MadError::Hook {
        stage: output.stage().name(),
        source,
    })
}

/// The chain into `dir` (which must exist): collect → φ → ρ → Plan-Dist, each stage's
/// output written to its place ([`DATA_FILE`], [`EMBEDDING_DIR`], [`DYNAMICS_DIR`],
/// [`PLAN_DIR`]), `hooks` told of each.
pub fn run(config: &ChainConfig, dir: &Path, hooks: &mut impl Hooks) -> Result<ChainOutputs> {
    config.validate()?;
    let seed = config.seed;

    // Collect reward-free trajectories.
    hooks.started(Stage::Collect);
    let collected = collect(&config.env, &config.collection, seed, |episode, steps| {
        hooks.progress(Progress::Collect { episode, steps })
    })?;
    crate::data::npz::write_npz(&dir.join(DATA_FILE), &collected.dataset)?;
    finished(hooks, StageOutput::Collect(&collected))?;

    // Train φ and measure it against the exact MAD where that exists.
    hooks.started(Stage::Embed);
    let reference = if config.measure_embedding {
        Some(Reference::exact(&config.env)?)
    } else {
        None
    };
    let mut embedded = embed(
        &collected.dataset,
        &config.embedding,
        seed,
        RunDir::fresh(&dir.join(EMBEDDING_DIR))?,
        reference.as_ref(),
        |p| hooks.progress(Progress::Embed(p)),
    )?;
    finished(hooks, StageOutput::Embed(&embedded))?;

    // Train ρ with φ frozen.
    hooks.started(Stage::Dynamics);
    let rho = dynamics(
        &collected.dataset,
        &mut embedded.summary.embedding,
        &config.dynamics,
        seed,
        RunDir::fresh(&dir.join(DYNAMICS_DIR))?,
        |step, loss| hooks.progress(Progress::Dynamics { step, loss }),
    )?;
    finished(hooks, StageOutput::Dynamics(&rho))?;

    // Plan-Dist on random goals, beside a random policy.
    hooks.started(Stage::Evaluate);
    let plan_dir = RunDir::fresh(&dir.join(PLAN_DIR))?;
    let plan = evaluate(
        &config.env,
        embedded.summary.embedding.clone(),
        rho.model.clone(),
        &config.evaluation,
        Some(&collected.dataset),
        seed,
        Some(plan_dir.path()),
        |policy, episode| hooks.progress(Progress::Evaluate { policy, episode }),
    )?;
    plan_dir.finish()?;
    finished(hooks, StageOutput::Evaluate(&plan))?;

    Ok(ChainOutputs {
        collected,
        embedded,
        dynamics: rho,
        plan,
    })
}

/// The collect stage: `config.n_episodes` trajectories of `config.collector` in `env` (a
/// learning collector after its warm-up episodes), seeded by `seed`'s env and policy
/// streams; `on_episode(k, steps)` after each recorded one.
pub fn collect(
    env: &EnvId,
    config: &CollectionConfig,
    seed: u64,
    on_episode: impl FnMut(usize, usize),
) -> Result<Collected> {
    config.validate(env)?;
    let registered = env.make()?.spec().max_episode_steps;
    // The protocol's episode limit (the authors': at most 201 steps), unless `max_steps`.
    let base = env.make_with(&EnvOptions {
        max_steps: config.episode_limit(registered),
        ..EnvOptions::default()
    })?;
    let mut env_box: Box<dyn GoalEnv> = match config.discretize {
        Some(bins) => Box::new(mad_envs::Discretized::new(base, bins)?),
        None => Box::new(base),
    };
    let name = env.name();
    let (mut policy, warmup_episodes) = config.collector.make(&*env_box, &name, seed)?;
    let mut dataset = collect_after_warmup(
        &mut env_box,
        &name,
        policy.as_mut(),
        CollectConfig {
            n_episodes: config.n_episodes,
            max_steps: None,
            seed,
        },
        warmup_episodes,
        on_episode,
    )?;
    let kind = config.collector.kind;
    if kind == CollectorKind::Authors {
        let provenance = &mut dataset.meta.provenance;
        provenance.collector = kind.dataset_collector(&provenance.collector);
        provenance.notes = format!(
            "{}; the authors' collector (their Utils.py on machin 0.4.2's defaults)",
            provenance.notes
        );
    }
    Ok(Collected {
        dataset,
        policy: policy.name(),
        warmup_episodes,
    })
}

/// The embedding stage: φ trained on `dataset` into `run` (continuing its checkpoint
/// when `run` resumes), then measured against `reference` if one is given.
pub fn embed(
    dataset: &Dataset,
    config: &EmbeddingConfig,
    seed: u64,
    run: RunDir,
    reference: Option<&Reference>,
    on_progress: impl FnMut(EmbeddingProgress),
) -> Result<Embedded> {
    let mut summary = crate::embedding::train::train(dataset, config, seed, run, on_progress)?;
    let quality = match reference {
        Some(r) => Some(measure(&mut summary.embedding, r, seed)?),
        None => None,
    };
    Ok(Embedded { summary, quality })
}

/// φ against `reference`, its sampled sources (if any) drawn from `seed`'s eval stream.
pub fn measure(embedding: &mut Embedding, reference: &Reference, seed: u64) -> Result<EvalReport> {
    evaluate_against(embedding, reference, &mut stream(seed, Stream::Eval))
}

/// The dynamics stage: ρ trained on `dataset` with φ (`embedding`) frozen, into `run`
/// (continuing its checkpoint when `run` resumes); `on_progress(step, loss)` at each log
/// step.
pub fn dynamics(
    dataset: &Dataset,
    embedding: &mut Embedding,
    config: &DynamicsConfig,
    seed: u64,
    run: RunDir,
    on_progress: impl FnMut(usize, f64),
) -> Result<DynamicsSummary> {
    crate::dynamics::train(dataset, embedding, config, seed, run, on_progress)
}

/// The evaluation stage: Plan-Dist with `embedding` and `dynamics` and a random policy on
/// the same starts and goals of `env` ([`crate::eval::evaluate`], seeded by `seed`), in
/// the actions ρ was trained on (discrete, discretized by ρ's `action_bins`, or raw Box
/// actions planned over ρ's candidates). A graph planner draws its waypoints from `data`
/// (required then; unread otherwise) with `seed`'s graph stream. With `out`, writes
/// [`EPISODES_FILE`] and [`SUMMARY_FILE`] there. `on_episode(label, record)` after each
/// episode.
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    env: &EnvId,
    embedding: Embedding,
    dynamics: LatentDynamics,
    config: &PlanEvalConfig,
    data: Option<&Dataset>,
    seed: u64,
    out: Option<&Path>,
    on_episode: impl FnMut(&str, &EpisodeRecord),
) -> Result<PlanOutcome> {
    if embedding.spec.env_id != env.name() {
        return Err(MadError::mismatch(
            "the embedding and the env",
            format!(
                "the embedding was trained on {} data, not {env}",
                embedding.spec.env_id
            ),
        ));
    }
    let discretized = |made: Box<dyn GoalEnv + Send>| -> Result<Box<dyn GoalEnv + Send>> {
        Ok(match dynamics.spec.action_bins {
            Some(bins) => Box::new(mad_envs::Discretized::new(made, bins)?),
            None => made,
        })
    };
    let mut world = discretized(Box::new(env.make()?))?;
    // ρ must be φ's, and its actions the env's.
    dynamics.check_embedding(&embedding)?;
    dynamics.check_action_space(&world.spec().action_space)?;
    let n_actions = dynamics.spec.n_actions;
    // Plan-Dist through ρ is kept as itself, so that its graph's figures can be read after
    // the episodes.
    let (mut through_rho, mut through_env) = (None, None);
    let plan_dist: &mut dyn Policy = match config.through {
        PlanThrough::Dynamics => {
            let policy = match data {
                Some(data) => PlanDistPolicy::with_dataset(
                    config.planner,
                    embedding,
                    dynamics,
                    data,
                    &mut stream(seed, Stream::Graph),
                )?,
                None => PlanDistPolicy::new(config.planner, embedding, dynamics)?,
            };
            through_rho.insert(policy)
        }
        PlanThrough::Simulator => {
            let model = discretized(env.make()?.into_inner())?;
            through_env.insert(SimulatorPlanDist::new(
                &config.planner,
                embedding,
                &dynamics,
                model,
            )?)
        }
    };
    let mut random = RandomPolicy::new(world.spec().action_space.clone());
    let mut policies = [
        NamedPolicy {
            label: PLAN_DIST.into(),
            policy: plan_dist,
        },
        NamedPolicy {
            label: RANDOM.into(),
            policy: &mut random,
        },
    ];
    let results = crate::eval::evaluate(
        &mut world,
        env,
        &mut policies,
        config.budget,
        seed,
        on_episode,
    )?;
    let [plan, random] = <[_; 2]>::try_from(results).expect("two policies were evaluated");
    let outcome = PlanOutcome {
        report: PlanReport {
            env_id: env.name(),
            planner: config.planner,
            n_actions,
            plan_dist: plan.summary,
            random: random.summary,
            simulator: config.through == PlanThrough::Simulator,
            graph: through_rho.as_ref().and_then(PlanDistPolicy::graph_stats),
        },
        plan_dist: plan.episodes,
        random: random.episodes,
    };
    if let Some(dir) = out {
        write_episodes(&dir.join(EPISODES_FILE), &outcome)?;
        crate::io::write_json(&dir.join(SUMMARY_FILE), &outcome.report)?;
    }
    Ok(outcome)
}

/// Both policies' episodes, one CSV row each.
fn write_episodes(path: &Path, outcome: &PlanOutcome) -> Result<()> {
    let mut text = String::from(
        "policy,episode,env_steps,length,success,final_distance,env_return,optimal_length\n",
    );
    for (name, records) in [(PLAN_DIST, &outcome.plan_dist), (RANDOM, &outcome.random)] {
        for r in records {
            text.push_str(&format!(
                "{name},{},{},{},{},{},{},{}\n",
                r.episode,
                r.env_steps,
                r.length,
                u8::from(r.success),
                r.final_distance.map_or(String::new(), |v| v.to_string()),
                r.env_return,
                r.optimal_length.map_or(String::new(), |v| v.to_string())
            ));
        }
    }
    crate::io::write_atomic(path, text.as_bytes())
}
