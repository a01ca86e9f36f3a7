//! `mad demo`: the whole chain on one env — collect trajectories (a random policy on the
//! grids, Sawyer and KeyDoor; on classic control the paper's learning collector, DDQN or
//! DDPG, because random actions never reach MountainCar's flag), train φ,
//! measure it against the exact MAD, train ρ, evaluate Plan-Dist on random goals beside a
//! random policy and the BFS optimum — with every artifact in one run directory.
//!
//! The chain is the library's ([`mad::chain::run`]); this file picks the demo's settings,
//! and prints, times and draws each stage's output through the chain's hooks.

use crate::plan_cmd::{PlanProgress, TimedPlanReport};
use crate::progress;
use clap::Args;
use mad::chain::{
    self, ChainConfig, CollectionConfig, Collector, HookError, Hooks, PlanEvalConfig, PlanThrough,
    Progress, Stage, StageOutput,
};
use mad::dynamics::{DynamicsConfig, DynamicsPreset};
use mad::embedding::eval::EvalReport;
use mad::embedding::{EmbeddingConfig, Preset};
use mad::eval::Budget;
use mad::planner::PlannerConfig;
use mad_envs::EnvId;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Environment id.
    #[arg(long, default_value = "GridWorld-v0")]
    pub env: String,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run directory (default: runs/demo-<env>-seed<S>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Who collects the data: `paper` is a random policy on grids, KeyDoor and Sawyer and
    /// the paper's learning agent on classic control (DDQN; DDPG on Pendulum).
    #[arg(long, value_enum, default_value_t = DemoCollector::Paper)]
    pub collector: DemoCollector,
    /// Trajectories to collect.
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Their length (grid envs; other envs keep their own limits).
    #[arg(long, default_value_t = 200)]
    pub max_steps: usize,
    /// φ's training steps (the quick preset's recipe otherwise). Default: 3000 on grids,
    /// KeyDoor and Sawyer; 20 000 on classic control, whose long swings (MountainCar's
    /// ~100-step detours) a 3000-step φ does not yet resolve.
    #[arg(long)]
    pub embed_steps: Option<usize>,
    /// ρ's training steps (default: 1000; 3000 on classic control).
    #[arg(long)]
    pub dynamics_steps: Option<usize>,
    /// Goal-reaching episodes to evaluate.
    #[arg(long, default_value_t = 200)]
    pub eval_episodes: usize,
    /// Replace what the run directory holds (once the demo finishes).
    #[arg(long)]
    pub overwrite: bool,
}

/// Who collects the demo's data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DemoCollector {
    /// What the paper used on the env.
    Paper,
    /// Uniform random actions everywhere.
    Random,
}

#[derive(Debug, Serialize)]
struct DemoReport {
    env_id: String,
    seed: u64,
    n_trajectories: usize,
    n_transitions: usize,
    embedding_quality: Option<EvalReport>,
    plan: TimedPlanReport,
    seconds: Vec<(String, f64)>,
}

pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let id: EnvId = args.env.parse()?;
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/demo-{}-seed{}",
            id.name().replace([':', '/'], "_"),
            args.seed
        ))
    });
    anyhow::ensure!(args.max_steps > 0, "--max-steps must be at least 1");
    // Envs with an exact MAD: φ is measured against it, episodes take --max-steps, and
    // the heatmaps of d̂ are drawn.
    let grid = id.true_mad() == mad_envs::TrueMad::Exact;
    // Classic control: where the paper's data came from a learning agent.
    let classic = Collector::paper(&id) != Collector::Random;
    let collector = match args.collector {
        DemoCollector::Paper => Collector::paper(&id),
        DemoCollector::Random => Collector::Random,
    };
    let mut embedding = EmbeddingConfig::preset(Preset::Quick);
    embedding.schedule.steps = args
        .embed_steps
        .unwrap_or(if classic { 20_000 } else { 3000 });
    embedding.schedule.checkpoint_every = None;
    let mut dynamics = DynamicsConfig::preset(DynamicsPreset::Quick);
    dynamics.schedule.steps = args
        .dynamics_steps
        .unwrap_or(if classic { 3000 } else { 1000 });
    dynamics.schedule.checkpoint_every = None;
    let config = ChainConfig {
        collection: CollectionConfig::for_planning(
            &id,
            collector,
            args.episodes,
            grid.then_some(args.max_steps),
        )?,
        env: id,
        embedding,
        // The exact MAD of the grids and KeyDoor.
        measure_embedding: grid,
        dynamics,
        evaluation: PlanEvalConfig {
            planner: PlannerConfig::default(),
            through: PlanThrough::Dynamics,
            budget: Budget::Episodes(args.eval_episodes),
        },
        seed: args.seed,
    };
    // Every stage's settings, checked before anything is written or trained, each named
    // by the flag that set it.
    let flags = crate::run_args::SettingSources {
        flags: [
            Some((
                "collection.n_episodes",
                format!("--episodes {}", args.episodes),
            )),
            Some((
                "collection.max_steps",
                format!("--max-steps {}", args.max_steps),
            )),
            args.embed_steps
                .map(|n| ("embedding.schedule.steps", format!("--embed-steps {n}"))),
            args.dynamics_steps
                .map(|n| ("dynamics.schedule.steps", format!("--dynamics-steps {n}"))),
            Some((
                "evaluation.episodes",
                format!("--eval-episodes {}", args.eval_episodes),
            )),
        ]
        .into_iter()
        .flatten()
        .collect(),
        config: None,
    };
    flags.check(config.validate())?;
    let fresh = !out.exists();
    let run = crate::run_args::output_dir(&out, false, args.overwrite)?;
    let work = run.path().to_path_buf();
    println!(
        "mad demo on {} (seed {}), artifacts in {}",
        config.env,
        args.seed,
        out.display()
    );
    let mut hooks = Printer {
        config: &config,
        work: &work,
        draw_heatmaps: grid,
        bar: None,
        plan: None,
        started: Instant::now(),
        seconds: Vec::new(),
        plan_seconds: 0.0,
        heat_goal: Vec::new(),
    };
    let outputs = match chain::run(&config, &work, &mut hooks) {
        Ok(outputs) => outputs,
        Err(e) => {
            // A demo that made its directory and failed leaves nothing half-filled behind
            // (an overwriting one keeps the old contents: its work is in a staging
            // directory).
            if fresh && !args.overwrite {
                let _ = std::fs::remove_dir_all(&work);
            }
            return Err(flags.name(e));
        }
    };

    // Report.
    println!();
    let quality = outputs.embedded.quality;
    if let Some(q) = &quality {
        println!(
            "embedding vs exact MAD ({} state pairs):",
            q.learned.n_pairs
        );
        println!(
            "  learned    spearman {:.3}  pearson {:.3}  d̂/MAD {:.2} (CV {:.3})",
            q.learned.spearman, q.learned.pearson, q.learned.ratio_mean, q.learned.ratio_cv
        );
        println!(
            "  manhattan  spearman {:.3}  pearson {:.3}  (coordinates alone)",
            q.manhattan.spearman, q.manhattan.pearson
        );
    }
    let plan = TimedPlanReport {
        report: outputs.plan.report,
        plan_seconds: hooks.plan_seconds,
    };
    crate::plan_cmd::print_report(&plan);
    let data = &outputs.collected.dataset;
    let report = DemoReport {
        env_id: config.env.name(),
        seed: args.seed,
        n_trajectories: data.n_trajectories(),
        n_transitions: data.n_transitions(),
        embedding_quality: quality,
        plan,
        seconds: hooks.seconds,
    };
    mad::io::write_json(&work.join("report.json"), &report)?;
    let out = run.finish()?;
    let total: f64 = report.seconds.iter().map(|s| s.1).sum();
    println!(
        "done in {total:.1} s; report, data, models, CSVs and plots in {}",
        out.display()
    );
    Ok(())
}

/// The demo's side of the chain: a progress bar per stage, its `[k/4]` line, its time,
/// and the figures drawn from its output.
struct Printer<'a> {
    config: &'a ChainConfig,
    work: &'a Path,
    /// Draw φ's heatmap toward the first observation (the grids and KeyDoor).
    draw_heatmaps: bool,
    bar: Option<progress::Bar>,
    plan: Option<PlanProgress>,
    started: Instant,
    /// Each stage's seconds, by [`Stage::name`].
    seconds: Vec<(String, f64)>,
    plan_seconds: f64,
    /// The heatmap's goal: the dataset's first observation.
    heat_goal: Vec<f32>,
}

impl Printer<'_> {
    fn record_time(&mut self, stage: Stage) {
        let seconds = self.started.elapsed().as_secs_f64();
        self.seconds.push((stage.name().to_string(), seconds));
    }
}

impl Hooks for Printer<'_> {
    fn started(&mut self, stage: Stage) {
        self.started = Instant::now();
        let c = self.config;
        self.bar = match stage {
            Stage::Collect => Some(progress::bar(
                c.collection.n_episodes as u64,
                "episodes collected",
            )),
            Stage::Embed => Some(progress::bar(c.embedding.schedule.steps as u64, "φ steps")),
            Stage::Dynamics => Some(progress::bar(c.dynamics.schedule.steps as u64, "ρ steps")),
            Stage::Evaluate => {
                self.plan = Some(PlanProgress::start(c.evaluation.budget));
                None
            }
        };
    }

    fn progress(&mut self, progress: Progress<'_>) {
        match (progress, &self.bar) {
            (Progress::Collect { .. }, Some(bar)) => bar.inc(1),
            (Progress::Embed(p), Some(bar)) => {
                bar.set_message(format!("loss {:.4}", p.loss));
                bar.set_position(p.step as u64);
            }
            (Progress::Dynamics { step, loss }, Some(bar)) => {
                bar.set_message(format!("loss {loss:.5}"));
                bar.set_position(step as u64);
            }
            (Progress::Evaluate { policy, episode }, _) => {
                if let Some(plan) = &mut self.plan {
                    plan.episode(policy, episode);
                }
            }
            _ => {}
        }
    }

    fn finished(&mut self, output: StageOutput<'_>) -> Result<(), HookError> {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
        let c = self.config;
        match output {
            StageOutput::Collect(collected) => {
                let data = &collected.dataset;
                let warmup = collected.warmup_episodes;
                println!(
                    "[1/4] collected {} trajectories, {} transitions ({}{}), mean return {:.2}",
                    data.n_trajectories(),
                    data.n_transitions(),
                    collected.policy,
                    if warmup > 0 {
                        format!(", recorded after {warmup} warm-up episodes while it learned")
                    } else {
                        String::new()
                    },
                    mad::data::stats::stats(data, None).mean_trajectory_reward
                );
                self.heat_goal = data.observation(0).to_vec();
                self.record_time(Stage::Collect);
            }
            StageOutput::Embed(embedded) => {
                println!(
                    "[2/4] trained φ ({} steps, final loss {:.4})",
                    c.embedding.schedule.steps, embedded.summary.final_loss
                );
                self.record_time(Stage::Embed);
                if self.draw_heatmaps {
                    let model = self.work.join(chain::EMBEDDING_DIR);
                    for ext in ["png", "svg"] {
                        crate::plot::run(&crate::plot::PlotArgs {
                            model: model.clone(),
                            kind: crate::plot::PlotKind::Heatmap,
                            goal: self.heat_goal.clone(),
                            out: model.join(format!("heatmap.{ext}")),
                            overwrite: false,
                        })?;
                    }
                }
            }
            StageOutput::Dynamics(summary) => {
                println!(
                    "[3/4] trained ρ ({} steps): {}",
                    c.dynamics.schedule.steps,
                    crate::dynamics_cmd::held_out(summary, &c.dynamics)
                );
                self.record_time(Stage::Dynamics);
            }
            StageOutput::Evaluate(outcome) => {
                crate::plan_cmd::write_curves(&self.work.join(chain::PLAN_DIR), outcome)?;
                if let Some(plan) = self.plan.take() {
                    self.plan_seconds = plan.finish();
                }
                self.record_time(Stage::Evaluate);
                let Budget::Episodes(n) = c.evaluation.budget else {
                    unreachable!("the demo evaluates a number of episodes")
                };
                println!("[4/4] evaluated Plan-Dist on {n} episodes");
            }
        }
        Ok(())
    }
}
