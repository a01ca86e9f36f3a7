//! `mad plan eval`: Plan-Dist on the paper's goal-reaching protocol, beside a random policy.
//!
//! The env's actions are those ρ was trained on: discrete, discretized (ρ's `action_bins`),
//! or raw Box actions, planned over ρ's candidates (the authors' 11 torques on Pendulum).
//! `--planner paper` (the default) runs the paper's Algorithm 1; `--planner authors` the
//! planner of the authors' code (softmin over first actions) with their settings for the
//! env (`PlannerConfig::authors`), each sequence scored on its own; `--planner
//! authors-code` that planner as their code computes it (`PlannerConfig::authors_code`);
//! `--planner graph` Algorithm 1 toward subgoals on shortest paths over a graph of the
//! dataset's states (`mad::planner::graph`), which needs `--data`, the dataset φ and ρ
//! were trained on (`--waypoints`, `--candidates`, `--nearest` and `--radius` override
//! its settings).
//!
//! `mad plan expected` is the stochastic check: expected (stochastic-shortest-path)
//! against optimistic (MAD) distances on `mad_envs::StochasticGrid::teleport_example`,
//! from the data's transitions (`mad::planner::ssp`).
//!
//! The evaluation is the chain's ([`mad::chain::evaluate`]); this file parses, keeps the
//! clock, draws the curves and prints.

use crate::figure::{render_figure, Figure};
use crate::named_arg::named;
use crate::progress;
use anyhow::Context as _;
use clap::{Args, Subcommand};
use mad::chain::{self, PlanEvalConfig, PlanOutcome, PlanReport, PlanThrough};
use mad::data::Dataset;
use mad::dynamics::LatentDynamics;
use mad::embedding::Embedding;
use mad::eval::{Budget, EpisodeRecord, GoalSummary};
use mad::planner::{self, PlannerConfig, PlannerPreset, Selection};
use mad::settings::Overrides;
use mad_envs::EnvId;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Subcommand)]
pub enum PlanCommand {
    /// Goal-reaching evaluation of Plan-Dist (and a random policy on the same budget).
    Eval(Box<EvalArgs>),
    /// Expected against optimistic (MAD) distances on a teleporting, slippery grid whose
    /// truth is known: the data's estimates beside exact value iteration, and the steps each
    /// objective's greedy policy takes.
    Expected(ExpectedArgs),
}

#[derive(Debug, Args)]
pub struct ExpectedArgs {
    /// Random-walk episodes of 200 steps in the data.
    #[arg(long, default_value_t = 1000)]
    pub data_episodes: usize,
    /// Episodes each policy is scored on.
    #[arg(long, default_value_t = 2000)]
    pub episodes: usize,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the figures as JSON.
    #[arg(long)]
    pub json: bool,
}

fn expected(args: &ExpectedArgs) -> anyhow::Result<()> {
    use mad::planner::ssp::{teleport_check, TeleportCheckConfig, TELEPORT_GOAL, TELEPORT_START};
    let c = teleport_check(TeleportCheckConfig {
        data_episodes: args.data_episodes,
        episodes: args.episodes,
        seed: args.seed,
    })?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&c)?);
        return Ok(());
    }
    println!(
        "StochasticGrid-teleport (slip 0.1; a teleporter 3 steps from the start, exits: the goal's room, \
         a dead-end corridor, the start's room), {TELEPORT_START:?} to {TELEPORT_GOAL:?}, {} transitions \
         of random-walk data (seed {}):",
        c.transitions, args.seed
    );
    println!("  distance                 true     from the data");
    println!(
        "  expected (SSP)       {:>8.2}  {:>8.2}",
        c.true_expected, c.estimated_expected
    );
    println!(
        "  optimistic (MAD)     {:>8.2}  {:>8.2}",
        c.true_mad, c.estimated_mad
    );
    println!(
        "  worst relative error of the expected estimate over every cell: {:.3}",
        c.worst_relative_error
    );
    println!(
        "  mean steps to the goal over {} episodes: greedy on the expected distance {:.2}, greedy on MAD {:.2}",
        args.episodes, c.expected_policy_steps, c.mad_policy_steps
    );
    Ok(())
}

#[derive(Debug, Args, Clone)]
pub struct PlannerArgs {
    /// The planner; the options below override its settings.
    #[arg(long, value_parser = named::<PlannerPreset>(), default_value = "paper")]
    pub planner: PlannerPreset,
    /// Sampled action sequences per decision (N; with `--planner authors`, continuations
    /// per first action) [default: 20, or the authors' preset].
    #[arg(long)]
    pub n_sequences: Option<usize>,
    /// Planning horizon (H) [default: the paper's 5, longer for data many steps across
    /// (one eighth of the steps between two of ρ's data states: see the README), or the
    /// authors' preset's].
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Softmin temperature: with `paper`, choose a sequence by softmin instead of argmin;
    /// with a planner that draws by softmin, replace its temperature.
    #[arg(long)]
    pub softmin: Option<f64>,
    /// Sample distinct sequences (with `--planner authors`, distinct continuations).
    #[arg(long)]
    pub without_replacement: bool,
    /// The dataset (`.npz`) the graph planner draws its waypoints from: the data φ and ρ
    /// were trained on. Required by `--planner graph`, read by no other.
    #[arg(long, value_name = "FILE")]
    pub data: Option<PathBuf>,
    /// `--planner graph`: the most waypoints [default: 2048].
    #[arg(long, value_name = "N")]
    pub waypoints: Option<usize>,
    /// `--planner graph`: the dataset states the waypoints are chosen among [default: 16384].
    #[arg(long, value_name = "N")]
    pub candidates: Option<usize>,
    /// `--planner graph`: join each waypoint to its K nearest instead.
    #[arg(long, value_name = "K", conflicts_with = "radius")]
    pub nearest: Option<usize>,
    /// `--planner graph`: join waypoints whose d̂ is at most R (in d̂'s units) instead.
    #[arg(long, value_name = "R", conflicts_with = "steps")]
    pub radius: Option<f64>,
    /// `--planner graph`: join waypoints within S steps, a step being the data's median d̂
    /// between consecutive distinct states [default: 1.75].
    #[arg(long, value_name = "S", conflicts_with = "nearest")]
    pub steps: Option<f64>,
    /// `--planner graph`: also join the waypoints that a dataset transition leads between,
    /// whatever their d̂.
    #[arg(long)]
    pub transitions: bool,
    /// `--planner graph`: plan for expected, not optimistic, costs where the data's
    /// transitions jump (a teleporter): outcomes from the data, value iteration.
    #[arg(long)]
    pub jumps: bool,
    /// `--planner graph`: drop a waypoint for the episode after N decisions in a row aim
    /// at it without getting nearer, and route around it.
    #[arg(long, value_name = "N")]
    pub patience: Option<usize>,
    /// `--planner graph`: trust an edge, or s's or g's attachment, only where the data's
    /// per-step change in every observation dimension, times SLACK (≥ 1), covers it in the
    /// steps d̂ puts between them.
    #[arg(long, value_name = "SLACK")]
    pub speed_limit: Option<f64>,
    /// `--planner graph`: head straight for the goal when the graph's route is at most
    /// (1 + X)·d̂(s, g) [default: 0.2].
    #[arg(long, value_name = "X")]
    pub detour: Option<f64>,
    /// `--planner cem`: action sequences drawn per iteration [default: 64].
    #[arg(long)]
    pub population: Option<usize>,
    /// `--planner cem`: the best sequences the Gaussian is refitted to [default: 8].
    #[arg(long)]
    pub elites: Option<usize>,
    /// `--planner cem`: refits per decision [default: 4].
    #[arg(long)]
    pub iterations: Option<usize>,
    /// CEM: replace this many draws of each decision's first iteration by the action
    /// sequences the dataset (--data) recorded after the states nearest the current one
    /// [default: 0, no guidance].
    #[arg(long)]
    pub guide: Option<usize>,
}

/// The graph planner's edge rule as a setting (`planner.graph.edges`).
#[derive(Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum EdgesFlag {
    Nearest { k: usize },
    Radius { max: f64 },
    Steps { max: f64 },
}

impl EdgesFlag {
    /// The flag that gave it.
    fn label(&self) -> String {
        match self {
            EdgesFlag::Nearest { k } => format!("--nearest {k}"),
            EdgesFlag::Radius { max } => format!("--radius {max}"),
            EdgesFlag::Steps { max } => format!("--steps {max}"),
        }
    }
}

impl PlannerArgs {
    /// The typed flags as overrides of the planner's settings.
    pub fn overrides(&self) -> mad::Result<Overrides> {
        Overrides::none()
            .set("planner.n_sequences", self.n_sequences, |n| {
                format!("--n-sequences {n}")
            })?
            .set("planner.horizon", self.horizon, |h| {
                format!("--horizon {h}")
            })?
            .set(planner::TEMPERATURE, self.softmin, |t| {
                format!("--softmin {t}")
            })?
            .set(
                "planner.without_replacement",
                self.without_replacement.then_some(true),
                |_| "--without-replacement".to_string(),
            )?
            .set("planner.graph.n_waypoints", self.waypoints, |n| {
                format!("--waypoints {n}")
            })?
            .set("planner.graph.candidates", self.candidates, |n| {
                format!("--candidates {n}")
            })?
            .set(
                "planner.graph.edges",
                self.nearest.map(|k| EdgesFlag::Nearest { k }),
                EdgesFlag::label,
            )?
            .set(
                "planner.graph.edges",
                self.radius.map(|max| EdgesFlag::Radius { max }),
                EdgesFlag::label,
            )?
            .set(
                "planner.graph.edges",
                self.steps.map(|max| EdgesFlag::Steps { max }),
                EdgesFlag::label,
            )?
            .set("planner.graph.detour", self.detour, |x| {
                format!("--detour {x}")
            })?
            .set(
                "planner.graph.transitions",
                self.transitions.then_some(true),
                |_| "--transitions".to_string(),
            )?
            .set("planner.graph.jumps", self.jumps.then_some(true), |_| {
                "--jumps".to_string()
            })?
            .set("planner.graph.patience", self.patience, |n| {
                format!("--patience {n}")
            })?
            .set("planner.graph.speed_limit", self.speed_limit, |x| {
                format!("--speed-limit {x}")
            })?
            .set("planner.cem.population", self.population, |n| {
                format!("--population {n}")
            })?
            .set("planner.cem.elites", self.elites, |n| {
                format!("--elites {n}")
            })?
            .set("planner.cem.iterations", self.iterations, |n| {
                format!("--iterations {n}")
            })?
            .set("planner.cem.guide", self.guide, |n| format!("--guide {n}"))
    }

    /// The settings for planning with the ρ of `rho` (its env, actions and data scale:
    /// the horizon when none is typed, `PlannerConfig::resolve`).
    pub fn config(&self, rho: &mad::dynamics::DynamicsSpec) -> anyhow::Result<PlannerConfig> {
        // Each planner's own flags need that planner.
        let families = [
            (
                self.planner.uses_graph(),
                PlannerPreset::Graph,
                "the graph planner's",
                vec![
                    self.waypoints.map(|_| "--waypoints"),
                    self.candidates.map(|_| "--candidates"),
                    self.nearest.map(|_| "--nearest"),
                    self.radius.map(|_| "--radius"),
                    self.steps.map(|_| "--steps"),
                    self.detour.map(|_| "--detour"),
                    self.transitions.then_some("--transitions"),
                    self.jumps.then_some("--jumps"),
                    self.patience.map(|_| "--patience"),
                    self.speed_limit.map(|_| "--speed-limit"),
                ],
            ),
            (
                self.planner.uses_cem(),
                PlannerPreset::Cem,
                "the cross-entropy planner's",
                vec![
                    self.population.map(|_| "--population"),
                    self.elites.map(|_| "--elites"),
                    self.iterations.map(|_| "--iterations"),
                    self.guide.map(|_| "--guide"),
                ],
            ),
        ];
        for (uses, needs, whose, flags) in families {
            if let Some(flag) = flags.into_iter().flatten().next() {
                anyhow::ensure!(
                    uses,
                    "{flag} sets {whose} settings: add --planner {needs} or graph-cem (the planner is {})",
                    self.planner
                );
            }
        }
        Ok(PlannerConfig::resolve(
            self.planner,
            rho,
            &self.overrides()?,
        )?)
    }

    /// The dataset `--data` names when `config` has a graph (required then); refused when
    /// it has none.
    pub fn dataset(&self, config: &PlannerConfig) -> anyhow::Result<Option<Dataset>> {
        match (config.reads_dataset(), &self.data) {
            (true, Some(path)) => Ok(Some(mad::data::npz::read_npz(path).with_context(
                || format!("reading the planner's dataset (--data {})", path.display()),
            )?)),
            (true, None) => anyhow::bail!(
                "--planner {} reads the dataset (the graph's waypoints, or --guide's action sequences): give --data FILE, the data φ and ρ were trained on",
                self.planner
            ),
            (false, Some(path)) => anyhow::bail!(
                "--data {} is read only by the graph planner or a guided CEM: add --planner graph (or --guide N), or leave --data out",
                path.display()
            ),
            (false, None) => Ok(None),
        }
    }
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Environment id.
    #[arg(long)]
    pub env: String,
    /// φ's model directory.
    #[arg(long)]
    pub embedding: PathBuf,
    /// ρ's directory.
    #[arg(long)]
    pub dynamics: PathBuf,
    #[command(flatten)]
    pub budget: crate::run_args::BudgetArgs,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Write episodes.csv, summary.json and curves.png/.svg here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace what --out already holds (once this evaluation finishes).
    #[arg(long, requires = "out")]
    pub overwrite: bool,
    #[command(flatten)]
    pub planner: PlannerArgs,
    /// Plan through a copy of the true simulator in place of ρ (Algorithm 1 over ρ's
    /// candidate actions, scoring the states the env visits): the probe that tests φ
    /// alone. Only with `--planner paper`.
    #[arg(long)]
    pub simulator: bool,
}

/// The library's report and the wall-clock seconds of Plan-Dist's episodes (the CLI's
/// clock: the library has none), as `--json` and `mad demo`'s report.json print them.
#[derive(Debug, Clone, Serialize)]
pub struct TimedPlanReport {
    /// The figures.
    #[serde(flatten)]
    pub report: PlanReport,
    /// Wall-clock seconds of Plan-Dist's episodes.
    pub plan_seconds: f64,
}

/// A progress bar over Plan-Dist's episodes of an evaluation (the random policy runs
/// after them, without one) and their wall-clock time.
pub struct PlanProgress {
    bar: progress::Bar,
    budget: Budget,
    start: std::time::Instant,
    plan_seconds: f64,
}

impl PlanProgress {
    /// Start the bar and the clock for an evaluation of `budget`.
    pub fn start(budget: Budget) -> PlanProgress {
        let (total, unit) = match budget {
            Budget::Episodes(n) => (n as u64, "episodes"),
            Budget::EnvSteps(t) => (t as u64, "env steps"),
        };
        PlanProgress {
            bar: progress::bar(total, &format!("{unit} ({})", chain::PLAN_DIST)),
            budget,
            start: std::time::Instant::now(),
            plan_seconds: 0.0,
        }
    }

    /// One finished episode of `label`: Plan-Dist's time runs to the end of its last one.
    pub fn episode(&mut self, label: &str, record: &EpisodeRecord) {
        if label != chain::PLAN_DIST {
            self.bar.finish_and_clear();
            return;
        }
        self.plan_seconds = self.start.elapsed().as_secs_f64();
        match self.budget {
            Budget::Episodes(_) => self.bar.inc(1),
            Budget::EnvSteps(_) => self.bar.set_position(record.env_steps as u64),
        }
    }

    /// Clear the bar; Plan-Dist's seconds.
    pub fn finish(self) -> f64 {
        self.bar.finish_and_clear();
        self.plan_seconds
    }
}

/// The library's evaluation ([`chain::evaluate`]) with a progress bar and Plan-Dist's
/// wall-clock time (a graph planner's build included); with `out`, its files and the
/// curves are written there. `data`: the graph planner's dataset.
pub fn evaluate(
    env: &EnvId,
    embedding: Embedding,
    dynamics: LatentDynamics,
    config: &PlanEvalConfig,
    data: Option<&Dataset>,
    seed: u64,
    out: Option<&Path>,
) -> anyhow::Result<(PlanOutcome, TimedPlanReport)> {
    let mut progress = PlanProgress::start(config.budget);
    let outcome = chain::evaluate(
        env,
        embedding,
        dynamics,
        config,
        data,
        seed,
        out,
        |label, r| progress.episode(label, r),
    )?;
    let timed = TimedPlanReport {
        report: outcome.report.clone(),
        plan_seconds: progress.finish(),
    };
    if let Some(dir) = out {
        write_curves(dir, &outcome)?;
    }
    Ok((outcome, timed))
}

/// `curves.png` and `curves.svg` of an evaluation in `dir`.
pub fn write_curves(dir: &Path, outcome: &PlanOutcome) -> anyhow::Result<()> {
    let curves = Curves::new(
        &outcome.plan_dist,
        &outcome.random,
        outcome.report.env_id.clone(),
    );
    render_figure(&dir.join("curves.png"), (900, 520), &curves)?;
    render_figure(&dir.join("curves.svg"), (900, 520), &curves)?;
    Ok(())
}

/// One policy's curves: (env steps, rolling value) points.
struct Series {
    name: &'static str,
    color: RGBColor,
    success: Vec<(f64, f64)>,
    distance: Vec<(f64, f64)>,
}

/// Rolling success rate and final distance against environment steps.
struct Curves {
    series: Vec<Series>,
    title: String,
}

impl Curves {
    fn new(plan: &[EpisodeRecord], random: &[EpisodeRecord], env: String) -> Self {
        let roll = |rs: &[EpisodeRecord], f: &dyn Fn(&EpisodeRecord) -> f64| -> Vec<(f64, f64)> {
            let w = (rs.len() / 20).clamp(1, 100);
            (0..rs.len())
                .map(|i| {
                    let lo = i.saturating_sub(w - 1);
                    let vals: Vec<f64> =
                        rs[lo..=i].iter().map(f).filter(|v| v.is_finite()).collect();
                    (
                        rs[i].env_steps as f64,
                        vals.iter().sum::<f64>() / vals.len().max(1) as f64,
                    )
                })
                .collect()
        };
        let success = |r: &EpisodeRecord| f64::from(u8::from(r.success));
        let dist = |r: &EpisodeRecord| r.final_distance.unwrap_or(f64::NAN);
        Curves {
            series: vec![
                Series {
                    name: "Plan-Dist",
                    color: crate::figure::PALETTE[0],
                    success: roll(plan, &success),
                    distance: roll(plan, &dist),
                },
                Series {
                    name: "random",
                    color: crate::figure::PALETTE[1],
                    success: roll(random, &success),
                    distance: roll(random, &dist),
                },
            ],
            title: env,
        }
    }
}

impl Figure for Curves {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (panels, legend) = crate::figure::with_legend_column(area, 130);
        let (w, _) = panels.dim_in_pixel();
        let (left, right) = panels.split_horizontally(w / 2);
        let x_max = self
            .series
            .iter()
            .flat_map(|s| s.success.last().map(|p| p.0))
            .fold(1.0, f64::max);
        for (panel, is_success) in [(&left, true), (&right, false)] {
            let y_max = if is_success {
                1.0
            } else {
                self.series
                    .iter()
                    .flat_map(|s| s.distance.iter().map(|p| p.1))
                    .filter(|v| v.is_finite())
                    .fold(1.0, f64::max)
                    * 1.05
            };
            let mut chart = ChartBuilder::on(panel)
                .caption(
                    format!(
                        "{}: {}",
                        self.title,
                        if is_success {
                            "success rate"
                        } else {
                            "final distance"
                        }
                    ),
                    ("sans-serif", 16),
                )
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0..x_max, 0.0..y_max)?;
            chart
                .configure_mesh()
                .x_desc("environment steps")
                .y_desc(if is_success {
                    "success rate (moving average)"
                } else {
                    "final distance to the goal (moving average)"
                })
                .x_labels(5)
                .x_label_formatter(&|x| crate::figure::tick(*x))
                .y_label_formatter(&|y| crate::figure::tick(*y))
                .light_line_style(RGBColor(235, 235, 235))
                .label_style(("sans-serif", 12))
                .axis_desc_style(("sans-serif", 13))
                .draw()?;
            for s in &self.series {
                let pts = if is_success { &s.success } else { &s.distance };
                chart.draw_series(LineSeries::new(
                    pts.iter().copied().filter(|p| p.1.is_finite()),
                    s.color.stroke_width(2),
                ))?;
            }
        }
        let entries: Vec<(String, RGBColor)> = self
            .series
            .iter()
            .map(|s| (s.name.to_string(), s.color))
            .collect();
        crate::figure::draw_legend(&legend, &entries, None)?;
        Ok(())
    }
}

/// `mean ± std` of a figure in columns of `mean_width` and `std_width`, or `n/a` where
/// it is absent (no episode to average).
fn figure(m: Option<mad::eval::MeanStd>, mean_width: usize, std_width: usize) -> String {
    match m {
        Some(m) => format!("{:>mean_width$.2} ± {:<std_width$.2}", m.mean, m.std),
        None => format!("{:>mean_width$}   {:<std_width$}", "n/a", ""),
    }
}

/// The planner in words, for the report's header.
pub fn describe(p: &PlannerConfig, n_actions: usize) -> String {
    let local = describe_local(p, n_actions);
    match &p.graph {
        None => local,
        Some(g) => {
            let edges = match g.edges {
                mad::planner::graph::EdgeRule::Nearest { k } => format!("its {k} nearest"),
                mad::planner::graph::EdgeRule::Radius { max } => format!("those within d̂ {max}"),
                mad::planner::graph::EdgeRule::Steps { max } => {
                    format!("those within {max} steps of d̂")
                }
            };
            format!(
                "the graph planner: up to {} waypoints of {} dataset states, each joined to {edges}, straight to the goal within a detour of {}; local moves by {local}",
                g.n_waypoints, g.candidates, g.detour
            )
        }
    }
}

/// The planner that makes the moves, in words.
fn describe_local(p: &PlannerConfig, n_actions: usize) -> String {
    if let Some(c) = &p.cem {
        return format!(
            "the cross-entropy method: {} sequences of H = {} raw actions, refitted {} times to the best {} (σ from {} to {} of the half range){}",
            c.population,
            p.horizon,
            c.iterations,
            c.elites,
            c.init_std,
            c.min_std,
            if c.warm_start { ", warm-started" } else { "" }
        );
    }
    let distinct = if p.without_replacement {
        ", distinct"
    } else {
        ""
    };
    let paper = |choice: String| {
        format!(
            "the paper's planner (Algorithm 1): N = {} sequences{distinct}, H = {}, {choice}, over {n_actions} candidate actions",
            p.n_sequences, p.horizon
        )
    };
    match p.selection {
        Selection::Argmin => paper("argmin".into()),
        Selection::Softmin { temperature } => paper(format!("softmin T = {temperature}")),
        Selection::FirstActionSoftmin { temperature } => {
            let continuations = if p.horizon == 1 {
                "no continuations".to_string()
            } else {
                format!(
                    "each scored by the best of N = {} continuations{distinct}",
                    p.n_sequences
                )
            };
            format!(
                "the authors' planner: softmin T = {temperature} over {n_actions} first actions, {continuations}, H = {}",
                p.horizon
            )
        }
        Selection::AuthorsCode { temperature } => format!(
            "the authors' planner as their code computes it: softmin T = {temperature} over {n_actions} first actions, each followed by one continuation of H = {} actions through ρ's raw output",
            p.horizon
        ),
    }
}

pub fn print_report(timed: &TimedPlanReport) {
    let r = &timed.report;
    let row = |name: &str, s: &GoalSummary| {
        println!(
            "{name:<10} success {:>7}  final distance {} length {} return {}  ({} episodes, {} steps)",
            s.success_rate
                .map_or("n/a".to_string(), |v| format!("{:.1}%", 100.0 * v)),
            figure(s.final_distance, 6, 6),
            figure(s.length, 6, 6),
            figure(s.env_return, 8, 0),
            s.episodes,
            s.env_steps
        );
    };
    println!(
        "{}: Plan-Dist{}, {}",
        r.env_id,
        if r.simulator {
            " through the true simulator (in place of ρ)"
        } else {
            ""
        },
        describe(&r.planner, r.n_actions)
    );
    row("plan-dist", &r.plan_dist);
    row("random", &r.random);
    if let (Some(len), Some(opt)) = (
        r.plan_dist.success_length,
        r.plan_dist.success_optimal_length,
    ) {
        println!(
            "successful Plan-Dist episodes: {:.2} steps on average, the BFS optimum for the same start-goal pairs {:.2}",
            len.mean, opt.mean
        );
    }
    if let Some(g) = &r.graph {
        let (b, d) = (&g.build, &g.decisions);
        let share = |n: usize| 100.0 * n as f64 / d.decisions.max(1) as f64;
        println!(
            "graph: {} waypoints of {} candidates, {} edges (mean d̂ {:.2}), coverage d̂ {:.2}, a step d̂ {}; {} goals; {} decisions: {:.1}% toward a waypoint, {:.1}% to the goal within trust, {:.1}% to it without a detour, {:.1}% from the last waypoint, {:.1}% without a path (Algorithm 1 alone)",
            b.waypoints,
            b.candidates,
            b.edges,
            b.mean_edge,
            b.coverage,
            b.step.map_or("n/a".to_string(), |s| format!("{s:.3}")),
            d.goals,
            d.decisions,
            share(d.to_waypoint),
            share(d.near_goal),
            share(d.no_detour),
            share(d.last_waypoint),
            share(d.no_path)
        );
    }
    println!("Plan-Dist evaluation took {:.1} s", timed.plan_seconds);
}

pub fn run(cmd: &PlanCommand) -> anyhow::Result<()> {
    let args = match cmd {
        PlanCommand::Eval(args) => args,
        PlanCommand::Expected(args) => return expected(args),
    };
    let budget = args.budget.budget()?;
    let env: EnvId = args.env.parse()?;
    let out = args
        .out
        .as_deref()
        .map(|dir| crate::run_args::output_dir(dir, false, args.overwrite))
        .transpose()?;
    let embedding = Embedding::load(&args.embedding)?;
    let dynamics = LatentDynamics::load(&args.dynamics)?;
    let planner = args.planner.config(&dynamics.spec)?;
    let data = args.planner.dataset(&planner)?;
    let config = PlanEvalConfig {
        planner,
        through: if args.simulator {
            PlanThrough::Simulator
        } else {
            PlanThrough::Dynamics
        },
        budget,
    };
    let (_, report) = evaluate(
        &env,
        embedding,
        dynamics,
        &config,
        data.as_ref(),
        args.seed,
        out.as_ref().map(|run| run.path()),
    )?;
    if let Some(run) = out {
        run.finish()?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}
