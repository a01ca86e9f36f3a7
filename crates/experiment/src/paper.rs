//! The paper's experiments as one manifest, and their report.
//!
//! Per seed and env, the chain the paper ran:
//!
//! * **Table 1 / Fig. 3** (MountainCar-v0, CartPole-v0, Acrobot-v1, Pendulum-v0): collect
//!   the dataset with the learning collector (DDQN; DDPG on Pendulum: 100 trajectories,
//!   CartPole 200) → φ → ρ → Plan-Dist; GCSL and GCSL-TVP on the same dataset; DDQN and
//!   DDQN-PR (DDPG, DDPG-PR on Pendulum) online, the shaped agent with that φ. Curves:
//!   the env's total reward per episode against env steps (for the offline methods, the
//!   steps of their evaluation).
//! * **Fig. 4** (GridWorld-v1 with 50-step episodes, SawyerReachXYZ-v0 with 200-step
//!   episodes over 125 discretized actions, success at the authors' 0.01 m): 100
//!   random-policy trajectories → φ → ρ → Plan-Dist, and GCSL, GCSL-TVP; a new goal each
//!   episode; final distance to the goal and episode length against env steps.
//!
//! Each run's directory is `ENV/sSEED/WHAT`. Every seed's methods meet the same starts
//! and goals (the evaluation stream of the seed), so methods are compared seed by seed.
//!
//! Departures (also in docs/deviations.md): the offline methods' evaluations and the
//! agents run `agent_env_steps` env steps (full suite: 200 000, the paper's text; the
//! authors' scripts ran 100 000); GCSL and GCSL-TVP act by sampling their softmax, as the
//! authors' code; Plan-Dist is Algorithm 1 as written (not the authors' planner).

use super::execute::done_marker;
use super::manifest::{Manifest, ManifestBuilder};
use super::stats::{self, Band, Estimate};
use super::suite::run_schedule;
use super::task::{
    read_eval_episodes, AgentAlgo, AgentTask, CollectTask, Collector, DynamicsTask, EmbeddingTask,
    EvalPolicy, EvalTask, GcslTask, ImportTask, Planner, PolicySpec, Task, EPISODES_FILE,
};
use mad::agents::episodes::EpisodeRow;
use mad::agents::gcsl::{self, Acting, GcslConfig};
use mad::agents::shaping::{ShapingConfig, TerminalPotential};
use mad::agents::{ddpg, ddqn};
use mad::data::authors;
use mad::dynamics::{DynamicsConfig, DynamicsPreset};
use mad::embedding::{EmbeddingConfig, Preset};
use mad::error::{MadError, Result};
use serde::{Deserialize, Serialize};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// The file the suite's settings are kept in, beside the manifest.
pub const SETTINGS_FILE: &str = "paper.json";
/// The report.
pub const REPORT_FILE: &str = "report.md";
/// The per-seed values of the report, beside it (one row per figure, method, env and
/// seed, with the manifest run that produced it).
pub const VALUES_FILE: &str = "report.csv";

/// How big the suite is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperSettings {
    /// Seeds 0..seeds.
    pub seeds: usize,
    /// Whether this is the quick look (fewer seeds and steps).
    pub quick: bool,
    /// φ: the paper preset (quick: the quick preset) with this many steps, on Fig. 4's
    /// tasks.
    pub phi_steps: usize,
    /// ρ steps on Fig. 4's tasks.
    pub rho_steps: usize,
    /// φ steps on classic control, whose long swings (MountainCar's ~100-step detours) a
    /// short φ does not resolve (`mad demo` takes 20 000 there).
    pub phi_steps_classic: usize,
    /// ρ steps on classic control.
    pub rho_steps_classic: usize,
    /// GCSL and GCSL-TVP steps.
    pub gcsl_steps: usize,
    /// Env steps of every agent run and of every classic-control evaluation (Fig. 3).
    pub agent_env_steps: usize,
    /// Env steps of every goal-reaching evaluation (Fig. 4).
    pub goal_env_steps: usize,
    /// Episodes in the curves' moving average (the paper: 100).
    pub smoothing: usize,
    /// Whose data the offline methods and the shaped agents learn from.
    #[serde(default)]
    pub datasets: Datasets,
    /// The envs to run (empty: all six of the paper's).
    #[serde(default)]
    pub envs: Vec<String>,
}

/// Whose data the suite learns from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Datasets {
    /// Every seed collects its own dataset with this project's collectors.
    #[default]
    Collected,
    /// The authors' committed files ([`mad::data::authors`]), one per env for every
    /// seed, as the authors ran it; Sawyer, whose committed data come from MuJoCo's
    /// FetchReach, keeps collected data.
    Authors,
    /// Both protocols in one suite, sharing the runs that do not depend on the data (the
    /// plain agents, Sawyer); each gets its own report.
    Both,
}

impl Datasets {
    /// The protocols this choice runs.
    pub fn protocols(self) -> &'static [Protocol] {
        match self {
            Datasets::Collected => &[Protocol::Collected],
            Datasets::Authors => &[Protocol::Authors],
            Datasets::Both => &[Protocol::Collected, Protocol::Authors],
        }
    }
}

/// One way of running the paper's experiments: where its data come from and where its runs
/// live.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// Our collectors' data, per seed (`ENV/sSEED/collect`).
    Collected,
    /// The authors' committed file (`ENV/authors/data`), the same for every seed; the runs
    /// that learn from it are `ENV/sSEED/authors/WHAT`.
    Authors,
}

impl Protocol {
    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Collected => "collected",
            Protocol::Authors => "authors",
        }
    }

    /// The report's file in the suite directory.
    pub fn report_file(self) -> &'static str {
        match self {
            Protocol::Collected => REPORT_FILE,
            Protocol::Authors => "report-authors.md",
        }
    }

    /// The report's per-seed values in the suite directory, beside [`Self::report_file`].
    pub fn values_file(self) -> &'static str {
        match self {
            Protocol::Collected => VALUES_FILE,
            Protocol::Authors => "report-authors.csv",
        }
    }

    /// The prefix of the report's figure files.
    pub fn figure_prefix(self) -> &'static str {
        match self {
            Protocol::Collected => "",
            Protocol::Authors => "authors-",
        }
    }

    fn title(self) -> &'static str {
        match self {
            Protocol::Collected => {
                "on the datasets our collectors make (each seed collects its own)"
            }
            Protocol::Authors => {
                "on the authors' committed datasets (one file per env, shared by every seed)"
            }
        }
    }

    /// The authors' file for `env`, when this protocol uses one.
    fn authors_data(self, env: &str) -> Option<&'static authors::AuthorsDataset> {
        match self {
            Protocol::Collected => None,
            Protocol::Authors => authors::for_env(env),
        }
    }

    /// The directory of the run `what` that learns from this protocol's data (or, for
    /// `Authors` in an env without a committed file, the collected protocol's run).
    fn dir(self, env: &str, seed: u64, what: &str) -> PathBuf {
        match self.authors_data(env) {
            Some(_) => PathBuf::from(format!("{env}/s{seed}/authors/{what}")),
            None => dir(env, seed, what),
        }
    }

    /// The directory of the data run.
    fn data_dir(self, env: &str, seed: u64) -> PathBuf {
        match self.authors_data(env) {
            Some(_) => PathBuf::from(format!("{env}/authors/data")),
            None => dir(env, seed, "collect"),
        }
    }
}

impl PaperSettings {
    /// The paper's sizes: φ 100 000 steps of 512 pairs, ρ 10 000, GCSL 100 000 (Table 2),
    /// 200 000 env steps per agent and classic-control evaluation (the paper's text), 100 000
    /// per goal-reaching evaluation.
    pub fn full(seeds: usize) -> Self {
        PaperSettings {
            seeds,
            quick: false,
            phi_steps: 100_000,
            rho_steps: 10_000,
            phi_steps_classic: 100_000,
            rho_steps_classic: 10_000,
            gcsl_steps: 100_000,
            agent_env_steps: 200_000,
            goal_env_steps: 100_000,
            smoothing: 100,
            datasets: Datasets::Collected,
            envs: Vec::new(),
        }
    }

    /// A first look in minutes: the quick presets (φ 3 000 steps of 256 pairs, ρ 1 000; on
    /// classic control 10 000 and 2 000; GCSL 3 000), 30 000 env steps per agent and classic evaluation, 20 000 per
    /// goal-reaching evaluation.
    pub fn quick(seeds: usize) -> Self {
        PaperSettings {
            seeds,
            quick: true,
            phi_steps: 3_000,
            rho_steps: 1_000,
            phi_steps_classic: 10_000,
            rho_steps_classic: 2_000,
            gcsl_steps: 3_000,
            agent_env_steps: 30_000,
            goal_env_steps: 20_000,
            smoothing: 100,
            datasets: Datasets::Collected,
            envs: Vec::new(),
        }
    }
}

/// A classic-control task of Table 1 and Fig. 3, with the paper's Table 1 figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassicTask {
    /// Env id.
    pub env: &'static str,
    /// The collector (DDQN, DDPG on Pendulum).
    pub collector: Collector,
    /// Trajectories in the dataset.
    pub trajectories: usize,
    /// Table 1: average return of the dataset's trajectories.
    pub paper_average: f64,
    /// Table 1: largest return.
    pub paper_max: f64,
}

/// Table 1 of the paper.
pub const CLASSIC: [ClassicTask; 4] = [
    ClassicTask {
        env: "MountainCar-v0",
        collector: Collector::Ddqn,
        trajectories: 100,
        paper_average: -164.26,
        paper_max: -112.0,
    },
    ClassicTask {
        env: "CartPole-v0",
        collector: Collector::Ddqn,
        trajectories: 200,
        paper_average: 89.42,
        paper_max: 172.0,
    },
    ClassicTask {
        env: "Acrobot-v1",
        collector: Collector::Ddqn,
        trajectories: 100,
        paper_average: -158.28,
        paper_max: -92.0,
    },
    ClassicTask {
        env: "Pendulum-v0",
        collector: Collector::Ddpg,
        trajectories: 100,
        paper_average: -1380.39,
        paper_max: -564.90,
    },
];

/// A goal-reaching task of Fig. 4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalTask {
    /// Env id.
    pub env: &'static str,
    /// Discretization of a Box action space (Sawyer: 5 per axis, 125 actions).
    pub discretize: Option<usize>,
    /// Sawyer's success radius (the authors' 0.01 m).
    pub sawyer_threshold: Option<f64>,
    /// The unit of the final distance.
    pub distance_unit: &'static str,
}

/// Fig. 4's tasks. Trajectory lengths are the registered limits: 50 on GridWorld-v1 (the
/// authors'), 200 on Sawyer.
pub const GOAL: [GoalTask; 2] = [
    GoalTask {
        env: "GridWorld-v1",
        discretize: None,
        sawyer_threshold: None,
        distance_unit: "steps",
    },
    GoalTask {
        env: "SawyerReachXYZ-v0",
        discretize: Some(5),
        sawyer_threshold: Some(mad_envs::sawyer::AUTHORS_SUCCESS_THRESHOLD),
        distance_unit: "m",
    },
];

impl PaperSettings {
    /// The classic-control tasks this suite runs.
    pub fn classic(&self) -> impl Iterator<Item = &'static ClassicTask> + '_ {
        CLASSIC.iter().filter(|t| self.runs_env(t.env))
    }

    /// The goal-reaching tasks this suite runs.
    pub fn goal(&self) -> impl Iterator<Item = &'static GoalTask> + '_ {
        GOAL.iter().filter(|t| self.runs_env(t.env))
    }

    fn runs_env(&self, env: &str) -> bool {
        self.envs.is_empty() || self.envs.iter().any(|e| e == env)
    }

    /// Refuse impossible settings.
    ///
    /// # Errors
    /// No seeds, or an env that is not one of the paper's.
    pub fn validate(&self) -> Result<()> {
        if self.seeds == 0 {
            return Err(MadError::setting("seeds", "must be at least 1"));
        }
        let known: Vec<&str> = CLASSIC
            .iter()
            .map(|t| t.env)
            .chain(GOAL.iter().map(|t| t.env))
            .collect();
        if let Some(e) = self.envs.iter().find(|e| !known.contains(&e.as_str())) {
            return Err(MadError::setting(
                "envs",
                format!(
                    "`{e}` is not one of the paper's envs ({})",
                    known.join(", ")
                ),
            ));
        }
        Ok(())
    }
}

/// The offline methods, as labelled in the figures.
pub const OFFLINE: [&str; 3] = ["Plan-Dist", "GCSL", "GCSL-TVP"];

fn dir(env: &str, seed: u64, what: &str) -> PathBuf {
    PathBuf::from(format!("{env}/s{seed}/{what}"))
}

/// The directory name of an offline method's evaluation.
fn eval_name(method: &str) -> String {
    format!("eval-{}", method.to_lowercase())
}

/// The agent names of a classic task: plain and shaped.
fn agent_names(t: &ClassicTask) -> (&'static str, &'static str) {
    match t.collector {
        Collector::Ddpg => ("DDPG", "DDPG-PR"),
        _ => ("DDQN", "DDQN-PR"),
    }
}

/// The offline chain of one env, seed and protocol: φ → ρ, GCSL and GCSL-TVP, and their
/// evaluations, on the data of run `data`.
#[allow(clippy::too_many_arguments)]
fn offline_chain(
    b: &mut ManifestBuilder<Task>,
    s: &PaperSettings,
    p: Protocol,
    env: &str,
    seed: u64,
    data: super::manifest::RunId,
    env_steps: usize,
    sawyer_threshold: Option<f64>,
) -> super::manifest::RunId {
    let data_dir = p.data_dir(env, seed);
    let run = |what: &str| p.dir(env, seed, what);
    let mut phi_config = EmbeddingConfig::preset(if s.quick {
        Preset::Quick
    } else {
        Preset::Paper
    });
    let classic = CLASSIC.iter().any(|t| t.env == env);
    let (phi_steps, rho_steps) = if classic {
        (s.phi_steps_classic, s.rho_steps_classic)
    } else {
        (s.phi_steps, s.rho_steps)
    };
    phi_config.schedule = run_schedule(phi_steps, 100);
    let phi = b.add(
        run("phi"),
        &[data],
        Task::Embedding(EmbeddingTask {
            data: data_dir.clone(),
            config: phi_config,
            seed,
        }),
    );
    let mut rho_config = DynamicsConfig::preset(if s.quick {
        DynamicsPreset::Quick
    } else {
        DynamicsPreset::Paper
    });
    rho_config.schedule = run_schedule(rho_steps, 100);
    let rho = b.add(
        run("rho"),
        &[data, phi],
        Task::Dynamics(DynamicsTask {
            data: data_dir.clone(),
            embedding: run("phi"),
            config: rho_config,
            seed,
        }),
    );
    let eval = |policy: PolicySpec, label: &str| {
        Task::Eval(EvalTask {
            env: env.into(),
            policies: vec![EvalPolicy {
                label: label.into(),
                policy,
            }],
            env_steps,
            seed,
            sawyer_threshold,
        })
    };
    b.add(
        run(&eval_name("Plan-Dist")),
        &[phi, rho],
        eval(
            PolicySpec::PlanDist {
                embedding: run("phi"),
                dynamics: run("rho"),
                planner: Planner::Paper,
            },
            "Plan-Dist",
        ),
    );
    for (variant, name) in [
        (gcsl::Variant::Gcsl, "GCSL"),
        (gcsl::Variant::Tvp, "GCSL-TVP"),
    ] {
        let preset = if s.quick {
            gcsl::Preset::Quick
        } else {
            gcsl::Preset::Paper
        };
        let mut config = GcslConfig::preset(preset, variant);
        config.schedule = run_schedule(s.gcsl_steps, 100);
        let model = run(&name.to_lowercase());
        let g = b.add(
            model.clone(),
            &[data],
            Task::Gcsl(GcslTask {
                data: data_dir.clone(),
                config,
                seed,
            }),
        );
        b.add(
            run(&eval_name(name)),
            &[g],
            eval(
                PolicySpec::Gcsl {
                    model,
                    acting: Some(Acting::Sample),
                },
                name,
            ),
        );
    }
    phi
}

/// A learning agent of a classic task, shaped with the φ at `phi` (a run of the suite) or
/// plain.
fn agent_task(s: &PaperSettings, t: &ClassicTask, seed: u64, phi: Option<PathBuf>) -> Task {
    let shaping = phi.map(|phi| ShapingConfig::Mad {
        phi,
        goals: Vec::new(),
        terminal: TerminalPotential::Zero,
    });
    let agent = match t.collector {
        Collector::Ddpg => {
            let mut c = ddpg::DdpgConfig::paper(s.agent_env_steps);
            c.schedule = run_schedule(s.agent_env_steps, 1000);
            c.shaping = shaping;
            AgentAlgo::Ddpg(c)
        }
        _ => {
            let mut c = ddqn::DdqnConfig::paper(s.agent_env_steps);
            c.schedule = run_schedule(s.agent_env_steps, 1000);
            c.shaping = shaping;
            AgentAlgo::Ddqn(c)
        }
    };
    Task::Agent(AgentTask {
        env: t.env.into(),
        agent,
        seed,
    })
}

/// The suite's manifest, rooted at `root`. The runs of the collected protocol alone come in
/// the order (and so with the indices) they always had; the authors' files are imported
/// first, once per env.
pub fn manifest(root: &Path, s: &PaperSettings) -> Result<Manifest<Task>> {
    s.validate()?;
    let protocols = s.datasets.protocols();
    let collects = protocols.contains(&Protocol::Collected);
    let mut b = ManifestBuilder::new();
    let mut imported = std::collections::BTreeMap::new();
    if protocols.contains(&Protocol::Authors) {
        let envs = s.classic().map(|t| t.env).chain(s.goal().map(|t| t.env));
        for env in envs {
            if let Some(d) = authors::for_env(env) {
                let id = b.add(
                    Protocol::Authors.data_dir(env, 0),
                    &[],
                    Task::Import(ImportTask {
                        dataset: d.name.into(),
                    }),
                );
                imported.insert(env, id);
            }
        }
    }
    for seed in 0..s.seeds as u64 {
        for t in s.classic() {
            let collected = collects.then(|| {
                b.add(
                    dir(t.env, seed, "collect"),
                    &[],
                    Task::Collect(CollectTask {
                        env: t.env.into(),
                        collector: t.collector,
                        episodes: t.trajectories,
                        max_steps: None,
                        discretize: None,
                        seed,
                    }),
                )
            });
            let mut phis = Vec::new();
            for &p in protocols {
                let data = match p {
                    Protocol::Collected => collected.expect("the collected protocol collects"),
                    Protocol::Authors => imported[t.env],
                };
                phis.push((
                    p,
                    offline_chain(&mut b, s, p, t.env, seed, data, s.agent_env_steps, None),
                ));
            }
            let (plain, shaped) = agent_names(t);
            b.add(
                dir(t.env, seed, &plain.to_lowercase()),
                &[],
                agent_task(s, t, seed, None),
            );
            for (p, phi) in phis {
                b.add(
                    p.dir(t.env, seed, &shaped.to_lowercase()),
                    &[phi],
                    agent_task(s, t, seed, Some(p.dir(t.env, seed, "phi"))),
                );
            }
        }
        for t in s.goal() {
            // Sawyer has no committed file the surrogate replays: every protocol shares the
            // collected chain, which runs once.
            let mut chains: Vec<(Protocol, super::manifest::RunId)> = Vec::new();
            if collects || authors::for_env(t.env).is_none() {
                let data = b.add(
                    dir(t.env, seed, "collect"),
                    &[],
                    Task::Collect(CollectTask {
                        env: t.env.into(),
                        collector: Collector::Random,
                        episodes: 100,
                        max_steps: None,
                        discretize: t.discretize,
                        seed,
                    }),
                );
                chains.push((Protocol::Collected, data));
            }
            if let Some(&data) = imported.get(t.env) {
                chains.push((Protocol::Authors, data));
            }
            for (p, data) in chains {
                offline_chain(
                    &mut b,
                    s,
                    p,
                    t.env,
                    seed,
                    data,
                    s.goal_env_steps,
                    t.sawyer_threshold,
                );
            }
        }
    }
    b.build(root)
}

// ---------------------------------------------------------------------------------------
// The report
// ---------------------------------------------------------------------------------------

/// A figure for the front end to draw: bands (mean ± std over seeds) per method.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureData {
    /// File stem inside `figures/` (`.png` and `.svg` are drawn).
    pub file: String,
    /// Title.
    pub title: String,
    /// x axis label with unit.
    pub x_label: String,
    /// y axis label with unit.
    pub y_label: String,
    /// One band per method.
    pub series: Vec<(String, Band)>,
}

/// How a claim is judged from the CI of a paired difference `d` (a − b, oriented so that
/// the claim says `d > 0`), with a margin `m` (5% of |b|'s mean; for `SlightlyBetter`,
/// [`SLIGHT`] of the larger mean's magnitude).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Expect {
    /// `a` is better: reproduced when the CI lies above 0, not reproduced when below.
    Better,
    /// `a` is better by a little: reproduced when the CI lies within (0, m], not
    /// reproduced when it lies below 0 or entirely above m (much better is not "slightly").
    SlightlyBetter,
    /// `a` is not worse: reproduced when the CI lies above −m, not when it lies below −m.
    NotWorse,
    /// `a` and `b` are similar: reproduced when the CI lies within ±m, not when it lies
    /// entirely outside.
    Similar,
}

/// "Slightly better" means by at most this fraction of the larger of the two means.
pub const SLIGHT: f64 = 0.2;

/// Claims measured on fewer paired seeds get no verdict: a percentile bootstrap over three
/// paired values puts its 95% interval at (nearly) their range, so "the interval lies
/// above 0" would mean no more than "the signs agree".
pub const MIN_SEEDS_FOR_VERDICT: usize = 5;

/// Claims over at most this many paired seeds also get the exact sign-flip p-value
/// ([`stats::sign_flip_p`]), where a bootstrap interval alone says little.
pub const MAX_SEEDS_FOR_SIGN_FLIP: usize = 10;

/// A claim's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The CI supports the claim.
    Reproduced,
    /// The CI contradicts it.
    NotReproduced,
    /// The CI does neither.
    Inconclusive,
    /// Fewer than [`MIN_SEEDS_FOR_VERDICT`] paired seeds: no verdict.
    TooFewSeeds,
}

impl Verdict {
    fn of(expect: Expect, d: Estimate, margin: f64) -> Verdict {
        use Verdict::*;
        match expect {
            Expect::Better if d.lo > 0.0 => Reproduced,
            Expect::Better if d.hi < 0.0 => NotReproduced,
            Expect::SlightlyBetter if d.lo > 0.0 && d.hi <= margin => Reproduced,
            Expect::SlightlyBetter if d.hi < 0.0 || d.lo > margin => NotReproduced,
            Expect::NotWorse if d.lo > -margin => Reproduced,
            Expect::NotWorse if d.hi < -margin => NotReproduced,
            Expect::Similar if d.lo > -margin && d.hi < margin => Reproduced,
            Expect::Similar if d.lo > margin || d.hi < -margin => NotReproduced,
            _ => Inconclusive,
        }
    }

    fn text(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::NotReproduced => "**not reproduced**",
            Verdict::Inconclusive => "inconclusive",
            Verdict::TooFewSeeds => "too few seeds",
        }
    }
}

/// One row of the claims table.
#[derive(Debug, Clone, PartialEq)]
pub struct ClaimRow {
    /// What the paper says.
    pub claim: String,
    /// What we measured, with its CI.
    pub measured: String,
    /// The verdict.
    pub verdict: Verdict,
}

/// Everything the report says, and the figures to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperReport {
    /// `report.md`'s text.
    pub markdown: String,
    /// The figures it links to.
    pub figures: Vec<FigureData>,
    /// The claims.
    pub claims: Vec<ClaimRow>,
    /// The per-seed values behind every figure and claim, as CSV ([`ValueRow`]).
    pub values_csv: String,
}

/// One row of the report's per-seed values: what anyone can check a rerun of one run of
/// the manifest (`run_index`) against.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ValueRow {
    /// The table, figure or claim the value belongs to.
    pub figure: String,
    /// The method (for a claim: the paired difference it judges).
    pub method: String,
    /// The env.
    pub env: String,
    /// The seed.
    pub seed: u64,
    /// The value; empty where the run gave none (no episode, or not finite).
    pub value: Option<f64>,
    /// The manifest index of the run whose output gives the value (empty for a claim's
    /// difference: see its two figures' rows).
    pub run_index: Option<usize>,
    /// That run's output directory, relative to the suite's.
    pub run_dir: String,
}

/// Per-seed values of one figure of one method, keyed by seed: every seed of the report
/// has an entry, `NaN` where its run gave no value (an empty episodes file, a distance
/// that is not finite), which the report shows as missing.
#[derive(Debug, Clone, Default)]
struct PerSeed {
    values: std::collections::BTreeMap<u64, f64>,
}

impl PerSeed {
    /// The finite values, by seed order.
    fn present(&self) -> Vec<f64> {
        self.values
            .values()
            .copied()
            .filter(|v| v.is_finite())
            .collect()
    }

    /// The seeds without a value.
    fn missing(&self) -> Vec<u64> {
        self.values
            .iter()
            .filter(|(_, v)| !v.is_finite())
            .map(|(&s, _)| s)
            .collect()
    }

    /// The seeds where both `self` and `other` have a value, with `self − other` there.
    fn paired_differences(&self, other: &PerSeed) -> (Vec<u64>, Vec<f64>, Vec<f64>) {
        let mut seeds = Vec::new();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for (seed, &x) in &self.values {
            if let Some(&y) = other.values.get(seed) {
                if x.is_finite() && y.is_finite() {
                    seeds.push(*seed);
                    a.push(x);
                    b.push(y);
                }
            }
        }
        (seeds, a, b)
    }
}

/// `seeds 3, 7` (or `seed 3`).
fn seed_list(seeds: &[u64]) -> String {
    format!(
        "seed{} {}",
        if seeds.len() == 1 { "" } else { "s" },
        seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    )
}

fn read_agent_episodes(path: &Path) -> Result<Vec<EpisodeRow>> {
    let bytes = mad::io::read(path)?;
    let mut r = csv::Reader::from_reader(bytes.as_slice());
    r.deserialize()
        .map(|row| row.map_err(|e| MadError::bad_file(path, e.to_string())))
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn std(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

/// `mean ± std`, IQM [lo, hi] over the seeds with a value, naming the seeds without one.
fn cell(per: &PerSeed, digits: usize, seed: u64) -> String {
    let v = per.present();
    let missing = per.missing();
    if v.is_empty() {
        return format!("missing ({})", seed_list(&missing));
    }
    let e = stats::iqm_ci(&v, seed);
    format!(
        "{:.d$} ± {:.d$}; IQM {:.d$} [{:.d$}, {:.d$}]{}",
        mean(&v),
        std(&v),
        e.value,
        e.lo,
        e.hi,
        if missing.is_empty() {
            String::new()
        } else {
            format!("; missing: {}", seed_list(&missing))
        },
        d = digits
    )
}

/// Which seeds a report covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coverage {
    /// Every seed: every run must have finished.
    Full,
    /// The seeds whose every run has finished (a suite still running, or stopped): the
    /// report says it is partial and which seeds it covers.
    FinishedSeeds,
}

/// Read what the suite's runs wrote and write the report's text (the caller draws the
/// figures into `root/figures/`), over every seed or only the finished ones.
#[allow(clippy::too_many_lines)]
pub fn report(
    m: &Manifest<Task>,
    s: &PaperSettings,
    p: Protocol,
    coverage: Coverage,
) -> Result<PaperReport> {
    let root = &m.root;
    // A seed is finished when every one of its runs is (its marker matches this manifest).
    let mut unfinished: std::collections::BTreeMap<u64, usize> = Default::default();
    let mut secs_by_seed: std::collections::BTreeMap<u64, f64> = Default::default();
    for i in 0..m.len() {
        let seed = m.runs[i].task.seed();
        match done_marker(m, i)? {
            Some(marker) => *secs_by_seed.entry(seed).or_default() += marker.seconds,
            None if coverage == Coverage::Full => {
                return Err(MadError::input(
                    format!("run {i} (`{}`)", m.runs[i].out.display()),
                    "has not finished, so the report cannot be written yet (a report over the seeds that have finished: --report-partial)",
                ))
            }
            None => *unfinished.entry(seed).or_default() += 1,
        }
    }
    let seeds: Vec<u64> = (0..s.seeds as u64)
        .filter(|seed| !unfinished.contains_key(seed))
        .collect();
    if seeds.is_empty() {
        return Err(MadError::input(
            "the suite",
            "has no seed whose runs have all finished yet, so no report can be written",
        ));
    }
    let total_secs: f64 = seeds.iter().map(|seed| secs_by_seed[seed]).sum();
    let n_runs = m
        .runs
        .iter()
        .filter(|r| seeds.contains(&r.task.seed()))
        .count();
    let w = s.smoothing;
    let mut md = String::new();
    let mut figures = Vec::new();
    let mut claims = Vec::new();
    let run_index: std::collections::HashMap<&Path, usize> =
        m.runs.iter().map(|r| (r.out.as_path(), r.index)).collect();
    let mut values: Vec<ValueRow> = Vec::new();
    let mut value_row = |figure: &str, method: &str, env: &str, seed: u64, v: f64, dir: &Path| {
        values.push(ValueRow {
            figure: figure.into(),
            method: method.into(),
            env: env.into(),
            seed,
            value: v.is_finite().then_some(v),
            run_index: run_index.get(dir).copied(),
            run_dir: dir.display().to_string(),
        });
    };
    let _ = writeln!(
        md,
        "# The paper's experiments, reproduced {}{}\n",
        p.title(),
        if s.quick { " (quick look)" } else { "" }
    );
    if !s.envs.is_empty() {
        let _ = writeln!(
            md,
            "**A subset of the paper's envs: {}.** Claims about the other envs are not judged here.\n",
            s.envs.join(", ")
        );
    }
    if p == Protocol::Authors {
        let files: Vec<String> = s
            .classic()
            .map(|t| t.env)
            .chain(s.goal().map(|t| t.env))
            .map(|env| match authors::for_env(env) {
                Some(d) => format!("{env}: `{}`", d.name),
                None => format!("{env}: collected per seed (no committed file it can replay)"),
            })
            .collect();
        let _ = writeln!(
            md,
            "The offline methods and the shaped agents learn from the authors' committed datasets \
             (`data/authors/`, provenance in its README), the same file for every seed as the authors ran CartPole \
             (their Pendulum seeds each collected their own; the committed one serves every seed here): {}. \
             The plain agents are the same runs as under the collected protocol.\n",
            files.join("; ")
        );
    }
    if seeds.len() < s.seeds {
        let _ = writeln!(
            md,
            "**Partial report: {} of the suite's {} seeds.** The runs of the other seeds had not all finished \
             ({} runs left); every figure below is over the seeds named in the next line only.\n",
            seeds.len(),
            s.seeds,
            unfinished.values().sum::<usize>()
        );
    }
    let _ = writeln!(
        md,
        "Steccanella & Jonsson, *State Representation Learning for Goal-Conditioned RL* (ECML-PKDD 2022). {} seed{} ({}); \
         φ {} steps and ρ {} (classic control: {} and {}), GCSL/GCSL-TVP {} steps; agents and classic-control evaluations {} env steps \
         (the paper's text says 200 000, the authors' scripts ran 100 000); goal-reaching evaluations {} env steps. \
         {} runs, {:.0} s of run time in total (one core each). Curves: mean ± std over seeds after a moving average \
         of {w} episodes; tables: mean ± std; IQM [95% CI] over seeds: the percentile bootstrap over seeds, {resamples} resamples \
         (Agarwal et al. 2021; one env at a time, so one stratum). A seed whose run gave no value is named as missing. \
         Every per-seed value, with the manifest run it comes from (`mad sweep run-one --index I` reruns it), is in `{values_file}`.\n",
        seeds.len(),
        if seeds.len() == 1 { "" } else { "s" },
        seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
        s.phi_steps,
        s.rho_steps,
        s.phi_steps_classic,
        s.rho_steps_classic,
        s.gcsl_steps,
        s.agent_env_steps,
        s.goal_env_steps,
        n_runs,
        total_secs,
        resamples = stats::BOOTSTRAP_RESAMPLES,
        values_file = p.values_file()
    );

    // ---- Table 1
    let _ = writeln!(md, "## Table 1: the classic-control datasets\n");
    let _ = writeln!(
        md,
        "The paper's Table 1 counts states per trajectory where the reward is ±1 per step (its CartPole +89.42 / +172 is the mean and \
         longest number of states; MountainCar's and Acrobot's −164.26 / −112 and −158.28 / −92 minus the mean and the fewest); its Pendulum \
         figures are returns. Both readings are here.\n"
    );
    let _ = writeln!(
        md,
        "| env | trajectories | data | paper: average / max | ours: average return (mean ± std over seeds) | ours: max return (over seeds) | ours: states per trajectory, mean / fewest / most | transitions (mean) |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    let mut dataset_mean = std::collections::BTreeMap::new();
    for t in s.classic() {
        let mut avg = PerSeed::default();
        let mut max = f64::NEG_INFINITY;
        let mut transitions = Vec::new();
        let (mut states, mut fewest, mut most) = (Vec::new(), f64::INFINITY, 0.0f64);
        for &seed in &seeds {
            let data_dir = p.data_dir(t.env, seed);
            let v: serde_json::Value =
                mad::io::read_json(&root.join(&data_dir).join("stats.json"))?;
            let field = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
            let average = field("mean_trajectory_reward");
            avg.values.insert(seed, average);
            value_row(
                "Table 1: average return per trajectory",
                "data",
                t.env,
                seed,
                average,
                &data_dir,
            );
            max = max.max(field("max_trajectory_reward"));
            transitions.push(field("n_transitions"));
            // A trajectory of n transitions visits n + 1 states.
            states.push(field("mean_length") + 1.0);
            fewest = fewest.min(field("min_states"));
            most = most.max(field("max_length") + 1.0);
        }
        let data = match p.authors_data(t.env) {
            Some(d) => format!("the authors' `{}`", d.name),
            None => format!("{} per seed", agent_names(t).0),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {data} | {:.2} / {:.2} | {:.2} ± {:.2} | {:.2} | {:.2} / {} / {} | {:.0} |",
            t.env,
            t.trajectories,
            t.paper_average,
            t.paper_max,
            mean(&avg.present()),
            std(&avg.present()),
            max,
            mean(&states),
            if fewest.is_finite() { format!("{fewest:.0}") } else { "–".into() },
            most,
            mean(&transitions)
        );
        dataset_mean.insert(t.env, avg);
    }

    // ---- Fig. 3
    let _ = writeln!(md, "\n## Fig. 3: classic control\n");
    let _ = writeln!(
        md,
        "Total environment reward per episode against environment steps (the offline methods: steps of their evaluation with the env's fixed goal). \
         Final figures per seed: the agents' mean return over their last 100 episodes, and over all episodes (learning speed); \
         the offline methods' mean return over their evaluation.\n"
    );
    let _ = writeln!(
        md,
        "| env | method | final return: mean ± std; IQM [95% CI] | mean return over all episodes |\n| --- | --- | --- | --- |"
    );
    // per env: method -> per-seed final values; agents also all-episode means.
    let mut finals: std::collections::BTreeMap<(String, String), PerSeed> = Default::default();
    let mut speed: std::collections::BTreeMap<(String, String), PerSeed> = Default::default();
    for t in s.classic() {
        let (plain, shaped) = agent_names(t);
        let mut series = Vec::new();
        let methods: Vec<&str> = OFFLINE.iter().copied().chain([plain, shaped]).collect();
        for &method in &methods {
            let mut runs = Vec::new();
            let mut fin = PerSeed::default();
            let mut all = PerSeed::default();
            for &seed in &seeds {
                let run_dir = if OFFLINE.contains(&method) {
                    p.dir(t.env, seed, &eval_name(method))
                } else if method == shaped {
                    p.dir(t.env, seed, &method.to_lowercase())
                } else {
                    dir(t.env, seed, &method.to_lowercase())
                };
                let (steps, returns): (Vec<f64>, Vec<f64>) = if OFFLINE.contains(&method) {
                    let rows = read_eval_episodes(&root.join(&run_dir).join(EPISODES_FILE))?;
                    rows.iter()
                        .map(|r| (r.env_steps as f64, r.env_return))
                        .unzip()
                } else {
                    let rows = read_agent_episodes(&root.join(&run_dir).join("episodes.csv"))?;
                    rows.iter()
                        .map(|r| (r.env_steps as f64, r.env_return))
                        .unzip()
                };
                // A run without an episode has no value: the seed is missing, not dropped
                // (dropping it would pair the next seed's value with this one's partner).
                let (final_return, all_return) = if returns.is_empty() {
                    (f64::NAN, f64::NAN)
                } else {
                    let smooth = stats::moving_average(&returns, w);
                    runs.push(steps.into_iter().zip(smooth).collect::<Vec<_>>());
                    let last = &returns[returns.len().saturating_sub(100)..];
                    let final_return = if OFFLINE.contains(&method) {
                        mean(&returns)
                    } else {
                        mean(last)
                    };
                    (final_return, mean(&returns))
                };
                fin.values.insert(seed, final_return);
                value_row(
                    if OFFLINE.contains(&method) {
                        "Fig. 3: mean return over the evaluation"
                    } else {
                        "Fig. 3: mean return over the last 100 episodes"
                    },
                    method,
                    t.env,
                    seed,
                    final_return,
                    &run_dir,
                );
                if !OFFLINE.contains(&method) {
                    all.values.insert(seed, all_return);
                    value_row(
                        "Fig. 3: mean return over all episodes",
                        method,
                        t.env,
                        seed,
                        all_return,
                        &run_dir,
                    );
                }
            }
            if let Some(b) = stats::band(&runs, 200) {
                series.push((method.to_string(), b));
            }
            let _ = writeln!(
                md,
                "| {} | {method} | {} | {} |",
                t.env,
                cell(&fin, 2, 0),
                if OFFLINE.contains(&method) {
                    "".into()
                } else {
                    let v = all.present();
                    let missing = all.missing();
                    format!(
                        "{:.2} ± {:.2}{}",
                        mean(&v),
                        std(&v),
                        if missing.is_empty() {
                            String::new()
                        } else {
                            format!("; missing: {}", seed_list(&missing))
                        }
                    )
                }
            );
            finals.insert((t.env.into(), method.into()), fin);
            speed.insert((t.env.into(), method.into()), all);
        }
        figures.push(FigureData {
            file: format!("{}fig3-{}", p.figure_prefix(), t.env),
            title: format!("{}: return per episode", t.env),
            x_label: "environment steps".into(),
            y_label: format!("return per episode ({w}-episode moving average)"),
            series,
        });
    }
    for t in s.classic() {
        let _ = writeln!(
            md,
            "\n![{}](figures/{}fig3-{}.png)",
            t.env,
            p.figure_prefix(),
            t.env
        );
    }

    // ---- Fig. 4
    let _ = writeln!(md, "\n## Fig. 4: goal reaching\n");
    if s.goal().next().is_none() {
        let _ = writeln!(
            md,
            "Not in this subset of envs: Fig. 4's are GridWorld-v1 and SawyerReachXYZ-v0."
        );
    } else {
        let _ = writeln!(
            md,
            "A new goal each episode; final distance to the goal (GridWorld-v1: the exact MAD in steps, half a coordinate unit each; Sawyer: metres) and episode length. \
             Per seed: the mean over the evaluation's episodes.\n"
        );
        let _ = writeln!(
            md,
            "| env | method | final distance: mean ± std; IQM [95% CI] | episode length: mean ± std; IQM [95% CI] | success |\n| --- | --- | --- | --- | --- |"
        );
    }
    let mut dist: std::collections::BTreeMap<(String, String), PerSeed> = Default::default();
    let mut len: std::collections::BTreeMap<(String, String), PerSeed> = Default::default();
    for t in s.goal() {
        let mut dist_series = Vec::new();
        let mut len_series = Vec::new();
        for method in OFFLINE {
            let (mut druns, mut lruns) = (Vec::new(), Vec::new());
            let (mut dv, mut lv, mut sv) =
                (PerSeed::default(), PerSeed::default(), PerSeed::default());
            for &seed in &seeds {
                let run_dir = p.dir(t.env, seed, &eval_name(method));
                let rows = read_eval_episodes(&root.join(&run_dir).join(EPISODES_FILE))?;
                let (distance, length, success) = if rows.is_empty() {
                    (f64::NAN, f64::NAN, f64::NAN)
                } else {
                    let steps: Vec<f64> = rows.iter().map(|r| r.env_steps as f64).collect();
                    let d: Vec<f64> = rows
                        .iter()
                        .map(|r| r.final_distance.unwrap_or(f64::NAN))
                        .collect();
                    let l: Vec<f64> = rows.iter().map(|r| r.length as f64).collect();
                    druns.push(
                        steps
                            .iter()
                            .copied()
                            .zip(stats::moving_average(&d, w))
                            .collect::<Vec<_>>(),
                    );
                    lruns.push(
                        steps
                            .iter()
                            .copied()
                            .zip(stats::moving_average(&l, w))
                            .collect::<Vec<_>>(),
                    );
                    (
                        mean(&d),
                        mean(&l),
                        rows.iter().filter(|r| r.success).count() as f64 / rows.len() as f64,
                    )
                };
                for (figure, per, v) in [
                    ("Fig. 4: final distance to the goal", &mut dv, distance),
                    ("Fig. 4: episode length", &mut lv, length),
                    ("Fig. 4: success rate", &mut sv, success),
                ] {
                    per.values.insert(seed, v);
                    value_row(figure, method, t.env, seed, v, &run_dir);
                }
            }
            if let Some(b) = stats::band(&druns, 200) {
                dist_series.push((method.to_string(), b));
            }
            if let Some(b) = stats::band(&lruns, 200) {
                len_series.push((method.to_string(), b));
            }
            let _ = writeln!(
                md,
                "| {} | {method} | {} | {} | {:.1}% ± {:.1} |",
                t.env,
                cell(&dv, if t.distance_unit == "m" { 4 } else { 2 }, 0),
                cell(&lv, 2, 0),
                100.0 * mean(&sv.present()),
                100.0 * std(&sv.present())
            );
            dist.insert((t.env.into(), method.into()), dv);
            len.insert((t.env.into(), method.into()), lv);
        }
        figures.push(FigureData {
            file: format!("{}fig4-{}-distance", p.figure_prefix(), t.env),
            title: format!("{}: final distance to the goal", t.env),
            x_label: "environment steps".into(),
            y_label: format!(
                "final distance ({}; {w}-episode moving average)",
                t.distance_unit
            ),
            series: dist_series,
        });
        figures.push(FigureData {
            file: format!("{}fig4-{}-length", p.figure_prefix(), t.env),
            title: format!("{}: episode length", t.env),
            x_label: "environment steps".into(),
            y_label: format!("episode length (steps; {w}-episode moving average)"),
            series: len_series,
        });
    }
    for t in s.goal() {
        let _ = writeln!(
            md,
            "\n![{e} distance](figures/{f}fig4-{e}-distance.png) ![{e} length](figures/{f}fig4-{e}-length.png)",
            e = t.env,
            f = p.figure_prefix()
        );
    }

    // ---- Claims
    let get = |map: &std::collections::BTreeMap<(String, String), PerSeed>, env: &str, m: &str| {
        map.get(&(env.to_string(), m.to_string()))
            .cloned()
            .unwrap_or_default()
    };
    // `a` against `b`, paired by seed (only seeds where both have a value); `sign` −1
    // turns "lower is better" into d > 0.
    let mut claim = |text: String,
                     (env, a_name, b_name): (&str, &str, &str),
                     a: &PerSeed,
                     b: &PerSeed,
                     sign: f64,
                     expect: Expect,
                     unit: &str| {
        let (paired, a, b) = a.paired_differences(b);
        let unpaired: Vec<u64> = seeds
            .iter()
            .copied()
            .filter(|s| !paired.contains(s))
            .collect();
        let unpaired_note = if unpaired.is_empty() {
            String::new()
        } else {
            format!("; missing: {}", seed_list(&unpaired))
        };
        if paired.is_empty() {
            claims.push(ClaimRow {
                claim: text,
                measured: format!("no paired seeds{unpaired_note}"),
                verdict: Verdict::TooFewSeeds,
            });
            return;
        }
        let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| sign * (x - y)).collect();
        // The difference as the values read: higher is better after `sign`.
        let method = if sign < 0.0 {
            format!("{b_name} − {a_name}")
        } else {
            format!("{a_name} − {b_name}")
        };
        for (&seed, &v) in paired.iter().zip(&d) {
            values.push(ValueRow {
                figure: format!("claim: {text}"),
                method: method.clone(),
                env: env.into(),
                seed,
                value: Some(v),
                run_index: None,
                run_dir: String::new(),
            });
        }
        let ci = stats::paired_difference_ci(&d, 0);
        let margin = match expect {
            Expect::SlightlyBetter => SLIGHT * mean(&a).abs().max(mean(&b).abs()),
            _ => 0.05 * mean(&b).abs(),
        };
        let n = paired.len();
        let too_few = n < MIN_SEEDS_FOR_VERDICT;
        let verdict = if too_few {
            Verdict::TooFewSeeds
        } else {
            Verdict::of(expect, ci, margin)
        };
        let better = if sign < 0.0 { "lower" } else { "higher" };
        claims.push(ClaimRow {
            claim: text,
            measured: format!(
                "{:.3} vs {:.3}{unit}; paired difference ({better} is better) {:+.3} [{:+.3}, {:+.3}]{}; {n} paired seed{}{}{}{}",
                mean(&a),
                mean(&b),
                ci.value,
                ci.lo,
                ci.hi,
                match expect {
                    Expect::Better => String::new(),
                    Expect::SlightlyBetter => format!(", slightly: by at most {margin:.3}"),
                    _ => format!(", margin ±{margin:.3}"),
                },
                if n == 1 { "" } else { "s" },
                if n <= MAX_SEEDS_FOR_SIGN_FLIP {
                    format!(", sign-flip p = {:.3}", stats::sign_flip_p(&d))
                } else {
                    String::new()
                },
                unpaired_note,
                if too_few {
                    format!(" (a verdict needs {MIN_SEEDS_FOR_VERDICT})")
                } else {
                    String::new()
                }
            ),
            verdict,
        });
    };
    for t in s.goal() {
        for base in ["GCSL", "GCSL-TVP"] {
            claim(
                format!("{}: Plan-Dist ends closer to the goal than {base}", t.env),
                (t.env, "Plan-Dist", base),
                &get(&dist, t.env, "Plan-Dist"),
                &get(&dist, t.env, base),
                -1.0,
                Expect::Better,
                &format!(" {}", t.distance_unit),
            );
            claim(
                format!("{}: Plan-Dist takes shorter paths than {base}", t.env),
                (t.env, "Plan-Dist", base),
                &get(&len, t.env, "Plan-Dist"),
                &get(&len, t.env, base),
                -1.0,
                Expect::Better,
                " steps",
            );
        }
    }
    for t in s.classic().filter(|t| t.env != "CartPole-v0") {
        for base in ["GCSL", "GCSL-TVP"] {
            claim(
                format!("{}: Plan-Dist ≥ {base} (return)", t.env),
                (t.env, "Plan-Dist", base),
                &get(&finals, t.env, "Plan-Dist"),
                &get(&finals, t.env, base),
                1.0,
                Expect::NotWorse,
                "",
            );
        }
    }
    claim(
        "CartPole-v0: GCSL-TVP slightly better than Plan-Dist (return)".into(),
        ("CartPole-v0", "GCSL-TVP", "Plan-Dist"),
        &get(&finals, "CartPole-v0", "GCSL-TVP"),
        &get(&finals, "CartPole-v0", "Plan-Dist"),
        1.0,
        Expect::SlightlyBetter,
        "",
    );
    for t in s.classic() {
        let (plain, shaped) = agent_names(t);
        claim(
            format!("{}: Plan-Dist similar to {shaped} (final return)", t.env),
            (t.env, "Plan-Dist", shaped),
            &get(&finals, t.env, "Plan-Dist"),
            &get(&finals, t.env, shaped),
            1.0,
            Expect::Similar,
            "",
        );
        if t.env == "MountainCar-v0" {
            claim(
                format!("{}: {shaped} eventually higher than Plan-Dist", t.env),
                (t.env, shaped, "Plan-Dist"),
                &get(&finals, t.env, shaped),
                &get(&finals, t.env, "Plan-Dist"),
                1.0,
                Expect::Better,
                "",
            );
            claim(
                format!(
                    "{}: {shaped} learns faster than {plain} (mean return over all episodes)",
                    t.env
                ),
                (t.env, shaped, plain),
                &get(&speed, t.env, shaped),
                &get(&speed, t.env, plain),
                1.0,
                Expect::Better,
                "",
            );
            claim(
                format!(
                    "{}: {shaped} reaches a higher return than {plain} (last 100 episodes)",
                    t.env
                ),
                (t.env, shaped, plain),
                &get(&finals, t.env, shaped),
                &get(&finals, t.env, plain),
                1.0,
                Expect::Better,
                "",
            );
        } else {
            claim(
                format!(
                    "{}: shaping does not hurt ({shaped} ≥ {plain}, last 100 episodes)",
                    t.env
                ),
                (t.env, shaped, plain),
                &get(&finals, t.env, shaped),
                &get(&finals, t.env, plain),
                1.0,
                Expect::NotWorse,
                "",
            );
        }
    }
    for t in s.classic() {
        let data = dataset_mean.get(t.env).cloned().unwrap_or_default();
        for method in ["Plan-Dist", "GCSL"] {
            claim(
                format!(
                    "{}: {method} improves over the dataset's average return",
                    t.env
                ),
                (t.env, method, "dataset"),
                &get(&finals, t.env, method),
                &data,
                1.0,
                Expect::Better,
                "",
            );
        }
    }
    let _ = writeln!(md, "\n## The paper's claims\n");
    let _ = writeln!(
        md,
        "Each claim is judged from the 95% bootstrap CI of the seed-by-seed difference, over the seeds where both sides have a value (the same seed gives both sides the same data, starts and goals): \
         *better* — reproduced when the CI lies above 0, not reproduced when it lies below; *not worse* (≥, does not hurt) — reproduced when the CI lies \
         above −m, not when below −m; *similar* — reproduced when the CI lies within ±m, not when entirely outside; m is 5% of the reference's mean; \
         *slightly better* — reproduced when the CI lies within (0, s], not when below 0 or entirely above s, with s {slight:.0}% of the larger mean. \
         Anything else is inconclusive. A claim measured on fewer than {MIN_SEEDS_FOR_VERDICT} paired seeds gets no verdict (*too few seeds*): \
         with 3 seeds the percentile bootstrap's 95% interval is the values' range, so \"reproduced\" would only mean that the signs agree. \
         At up to {MAX_SEEDS_FOR_SIGN_FLIP} paired seeds each claim also gives the two-sided p-value of the paired sign-flip permutation test of \
         \"no difference\", enumerated exactly over the 2^n sign patterns (its smallest possible value is 2/2^n: 0.063 at 5 seeds, 0.002 at 10). \
         The per-seed differences are rows of `{values_file}`.\n",
        slight = 100.0 * SLIGHT,
        values_file = p.values_file()
    );
    let _ = writeln!(
        md,
        "| claim | measured (ours; 95% CI) | verdict |\n| --- | --- | --- |"
    );
    for c in &claims {
        let _ = writeln!(
            md,
            "| {} | {} | {} |",
            c.claim,
            c.measured,
            c.verdict.text()
        );
    }
    let count = |v: Verdict| claims.iter().filter(|c| c.verdict == v).count();
    let _ = writeln!(
        md,
        "\n{} claims: {} reproduced, {} not reproduced, {} inconclusive{}.",
        claims.len(),
        count(Verdict::Reproduced),
        count(Verdict::NotReproduced),
        count(Verdict::Inconclusive),
        match count(Verdict::TooFewSeeds) {
            0 => String::new(),
            n => format!(", {n} on too few seeds"),
        }
    );
    let mut csv = csv::Writer::from_writer(Vec::new());
    for row in &values {
        csv.serialize(row)
            .map_err(|e| MadError::input("the report's values", e.to_string()))?;
    }
    let values_csv = String::from_utf8(
        csv.into_inner()
            .map_err(|e| MadError::input("the report's values", e.to_string()))?,
    )
    .expect("CSV of UTF-8 fields is UTF-8");
    Ok(PaperReport {
        markdown: md,
        figures,
        claims,
        values_csv,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ci(lo: f64, hi: f64) -> Estimate {
        Estimate {
            value: (lo + hi) / 2.0,
            lo,
            hi,
        }
    }

    #[test]
    fn verdicts_follow_the_confidence_interval_and_the_margin() {
        use Verdict::*;
        assert_eq!(Verdict::of(Expect::Better, ci(0.1, 2.0), 1.0), Reproduced);
        assert_eq!(
            Verdict::of(Expect::Better, ci(-0.1, 2.0), 1.0),
            Inconclusive
        );
        assert_eq!(
            Verdict::of(Expect::Better, ci(-2.0, -0.1), 1.0),
            NotReproduced
        );
        assert_eq!(
            Verdict::of(Expect::NotWorse, ci(-0.5, 3.0), 1.0),
            Reproduced
        );
        assert_eq!(
            Verdict::of(Expect::NotWorse, ci(-1.5, 3.0), 1.0),
            Inconclusive
        );
        assert_eq!(
            Verdict::of(Expect::NotWorse, ci(-3.0, -1.5), 1.0),
            NotReproduced
        );
        assert_eq!(Verdict::of(Expect::Similar, ci(-0.5, 0.5), 1.0), Reproduced);
        assert_eq!(
            Verdict::of(Expect::Similar, ci(-0.5, 1.5), 1.0),
            Inconclusive
        );
        assert_eq!(
            Verdict::of(Expect::Similar, ci(1.5, 3.0), 1.0),
            NotReproduced
        );
        let slightly = |lo, hi| Verdict::of(Expect::SlightlyBetter, ci(lo, hi), 1.0);
        assert_eq!(slightly(0.2, 0.9), Reproduced);
        assert_eq!(slightly(0.2, 1.5), Inconclusive);
        assert_eq!(slightly(-0.2, 0.5), Inconclusive);
        assert_eq!(
            slightly(1.5, 3.0),
            NotReproduced,
            "much better is not slightly"
        );
        assert_eq!(slightly(-2.0, -0.1), NotReproduced);
    }
}
