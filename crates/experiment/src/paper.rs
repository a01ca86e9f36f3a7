//! The paper's experiments as one manifest, and the claims the paper makes about them
//! (the report that reads the runs and judges the claims: [`crate::report`]).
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

use super::manifest::{check_seeds, Manifest, ManifestBuilder};
use super::suite::run_schedule;
use super::task::{
    AgentAlgo, AgentTask, CollectTask, Collector, DynamicsTask, EmbeddingTask, EvalPolicy,
    EvalTask, GcslTask, ImportTask, Planner, PolicySpec, Task,
};
use mad::agents::gcsl::{self, Acting, GcslConfig};
use mad::agents::shaping::{ShapingConfig, TerminalPotential};
use mad::agents::{ddpg, ddqn};
use mad::data::authors;
use mad::dynamics::{DynamicsConfig, DynamicsPreset};
use mad::embedding::{EmbeddingConfig, Preset};
use mad::error::{MadError, Result};
use serde::{Deserialize, Serialize};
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

    /// The report's title: whose data.
    pub(crate) fn title(self) -> &'static str {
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
    pub(crate) fn authors_data(self, env: &str) -> Option<&'static authors::AuthorsDataset> {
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

    /// The directory of the evaluation of offline `method` (one of [`OFFLINE`]).
    pub(crate) fn eval_dir(self, env: &str, seed: u64, method: &str) -> PathBuf {
        self.dir(env, seed, &eval_name(method))
    }

    /// The directory of the run whose episodes give `method`'s Fig. 3 curve on `t`: an
    /// offline method's evaluation, the shaped agent (which learns from this protocol's
    /// φ), or the plain agent (the same run under every protocol).
    pub(crate) fn classic_dir(self, t: &ClassicTask, seed: u64, method: &str) -> PathBuf {
        if OFFLINE.contains(&method) {
            self.eval_dir(t.env, seed, method)
        } else if method == agent_names(t).1 {
            self.dir(t.env, seed, &method.to_lowercase())
        } else {
            dir(t.env, seed, &method.to_lowercase())
        }
    }

    /// The directory of the data run.
    pub(crate) fn data_dir(self, env: &str, seed: u64) -> PathBuf {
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
pub(crate) fn agent_names(t: &ClassicTask) -> (&'static str, &'static str) {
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
                data: None,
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
    check_seeds(s.seeds, |seeds| {
        let few = PaperSettings { seeds, ..s.clone() };
        Ok(build(root, &few)?.len())
    })?;
    build(root, s)
}

/// The suite's manifest for settings that were checked.
fn build(root: &Path, s: &PaperSettings) -> Result<Manifest<Task>> {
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
// The paper's claims
// ---------------------------------------------------------------------------------------

/// What kind of comparison a claim makes, judged from the CI of the paired difference `d`
/// (a − b, oriented so that the claim says `d > 0`) with a margin `m` ([`MARGIN`] of |b|'s
/// mean; for `SlightlyBetter`, [`SLIGHT`] of the larger mean's magnitude).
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

/// "Not worse" and "similar" allow this fraction of the reference's mean (the paper
/// states no test; 5% is ours).
pub const MARGIN: f64 = 0.05;

/// What one side of a claim measures, seed by seed: one of the report's figures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    /// Fig. 3: an offline method's mean return over its evaluation, an agent's over its
    /// last 100 episodes.
    FinalReturn,
    /// Fig. 3: an agent's mean return over all its episodes (how fast it learns).
    AllEpisodesReturn,
    /// Fig. 4: the mean final distance to the goal.
    FinalDistance,
    /// Fig. 4: the mean episode length.
    EpisodeLength,
    /// Table 1: the dataset's average return per trajectory (the side's method is
    /// `dataset`).
    DatasetReturn,
}

/// One side of a claim: a method and what of it is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Side {
    /// The method as the figures label it (`dataset` for Table 1's data).
    pub method: &'static str,
    /// What is measured.
    pub measure: Measure,
}

/// Which way a measure improves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Better {
    /// Returns.
    Higher,
    /// Distances to the goal and path lengths.
    Lower,
}

/// A claim of the paper about one env: `a` against `b`, paired by seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Claim {
    /// What the paper says.
    pub text: String,
    /// The env.
    pub env: &'static str,
    /// The side the claim is about.
    pub a: Side,
    /// The side it is compared with.
    pub b: Side,
    /// Which way both sides' measure improves.
    pub better: Better,
    /// The kind of comparison.
    pub expect: Expect,
    /// The unit written after the two means (` m`, ` steps`; none for returns).
    pub unit: String,
}

/// The paper's claims about the envs `s` runs, in the report's order: Fig. 4's
/// (Plan-Dist against GCSL and GCSL-TVP), Fig. 3's (Plan-Dist against the offline
/// baselines, CartPole's GCSL-TVP, the shaped agents), and every classic method against
/// its dataset.
pub fn claims(s: &PaperSettings) -> Vec<Claim> {
    let side = |method, measure| Side { method, measure };
    let claim = |text: String, env, a: Side, b: Side, better, expect, unit: &str| Claim {
        text,
        env,
        a,
        b,
        better,
        expect,
        unit: unit.into(),
    };
    let returns = |text: String, env, a, b, expect| {
        claim(
            text,
            env,
            side(a, Measure::FinalReturn),
            side(b, Measure::FinalReturn),
            Better::Higher,
            expect,
            "",
        )
    };
    let mut claims = Vec::new();
    for t in s.goal() {
        for base in ["GCSL", "GCSL-TVP"] {
            claims.push(claim(
                format!("{}: Plan-Dist ends closer to the goal than {base}", t.env),
                t.env,
                side("Plan-Dist", Measure::FinalDistance),
                side(base, Measure::FinalDistance),
                Better::Lower,
                Expect::Better,
                &format!(" {}", t.distance_unit),
            ));
            claims.push(claim(
                format!("{}: Plan-Dist takes shorter paths than {base}", t.env),
                t.env,
                side("Plan-Dist", Measure::EpisodeLength),
                side(base, Measure::EpisodeLength),
                Better::Lower,
                Expect::Better,
                " steps",
            ));
        }
    }
    for t in s.classic().filter(|t| t.env != "CartPole-v0") {
        for base in ["GCSL", "GCSL-TVP"] {
            claims.push(returns(
                format!("{}: Plan-Dist ≥ {base} (return)", t.env),
                t.env,
                "Plan-Dist",
                base,
                Expect::NotWorse,
            ));
        }
    }
    if s.classic().any(|t| t.env == "CartPole-v0") {
        claims.push(returns(
            "CartPole-v0: GCSL-TVP slightly better than Plan-Dist (return)".into(),
            "CartPole-v0",
            "GCSL-TVP",
            "Plan-Dist",
            Expect::SlightlyBetter,
        ));
    }
    for t in s.classic() {
        let (plain, shaped) = agent_names(t);
        claims.push(returns(
            format!("{}: Plan-Dist similar to {shaped} (final return)", t.env),
            t.env,
            "Plan-Dist",
            shaped,
            Expect::Similar,
        ));
        if t.env == "MountainCar-v0" {
            claims.push(returns(
                format!("{}: {shaped} eventually higher than Plan-Dist", t.env),
                t.env,
                shaped,
                "Plan-Dist",
                Expect::Better,
            ));
            claims.push(claim(
                format!(
                    "{}: {shaped} learns faster than {plain} (mean return over all episodes)",
                    t.env
                ),
                t.env,
                side(shaped, Measure::AllEpisodesReturn),
                side(plain, Measure::AllEpisodesReturn),
                Better::Higher,
                Expect::Better,
                "",
            ));
            claims.push(returns(
                format!(
                    "{}: {shaped} reaches a higher return than {plain} (last 100 episodes)",
                    t.env
                ),
                t.env,
                shaped,
                plain,
                Expect::Better,
            ));
        } else {
            claims.push(returns(
                format!(
                    "{}: shaping does not hurt ({shaped} ≥ {plain}, last 100 episodes)",
                    t.env
                ),
                t.env,
                shaped,
                plain,
                Expect::NotWorse,
            ));
        }
    }
    for t in s.classic() {
        for method in ["Plan-Dist", "GCSL"] {
            claims.push(claim(
                format!(
                    "{}: {method} improves over the dataset's average return",
                    t.env
                ),
                t.env,
                side(method, Measure::FinalReturn),
                side("dataset", Measure::DatasetReturn),
                Better::Higher,
                Expect::Better,
                "",
            ));
        }
    }
    claims
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_makes_33_claims_and_a_subset_only_those_about_its_envs() {
        let all = claims(&PaperSettings::quick(2));
        assert_eq!(all.len(), 33);
        assert!(all.iter().all(|c| c.text.starts_with(c.env)));
        let distance = all
            .iter()
            .find(|c| c.text == "SawyerReachXYZ-v0: Plan-Dist ends closer to the goal than GCSL")
            .unwrap();
        assert_eq!(distance.better, Better::Lower);
        assert_eq!(distance.unit, " m");
        let subset = PaperSettings {
            envs: vec!["CartPole-v0".into(), "Pendulum-v0".into()],
            ..PaperSettings::quick(2)
        };
        let some = claims(&subset);
        // Per env: similar to the shaped agent, shaping does not hurt, two against the
        // dataset; Pendulum ≥ GCSL and GCSL-TVP; CartPole's GCSL-TVP slightly better.
        assert_eq!(some.len(), 2 * 4 + 2 + 1);
        assert!(some
            .iter()
            .all(|c| c.env == "CartPole-v0" || c.env == "Pendulum-v0"));
        // Without CartPole, no claim about it (its GCSL-TVP claim was made regardless).
        let pendulum = PaperSettings {
            envs: vec!["Pendulum-v0".into()],
            ..PaperSettings::quick(2)
        };
        let only = claims(&pendulum);
        assert_eq!(only.len(), 4 + 2);
        assert!(only.iter().all(|c| c.env == "Pendulum-v0"));
    }
}
