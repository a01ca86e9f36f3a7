//! `mad demo`: the whole chain on one env — collect trajectories (a random policy on the
//! grids, Sawyer and KeyDoor; on classic control the paper's learning collector, DDQN or
//! DDPG, because random actions never reach MountainCar's flag), train φ,
//! measure it against the exact MAD, train ρ, evaluate Plan-Dist on random goals beside a
//! random policy and the BFS optimum — with every artifact in one run directory.

use crate::data_cmd::{CollectPolicy, Collector};
use crate::progress;
use clap::Args;
use mad::data::collect::{collect_after_warmup, CollectConfig};
use mad::data::npz::write_npz;
use mad::dynamics::{DynamicsConfig, DynamicsPreset};
use mad::embedding::eval::{evaluate as eval_embedding, EvalReport};
use mad::embedding::{EmbeddingConfig, Preset};
use mad::eval::Budget;
use mad::planner::PlannerConfig;
use mad::run::RunDir;
use mad::seed::{stream, Stream};
use mad_envs::{Env, EnvId, GoalEnv, Space};
use serde::Serialize;
use std::path::PathBuf;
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
    plan: crate::plan_cmd::PlanReport,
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
    let run = crate::run_args::output_dir(&out, false, args.overwrite)?;
    let work = run.path().to_path_buf();
    println!(
        "mad demo on {id} (seed {}), artifacts in {}",
        args.seed,
        out.display()
    );
    let mut seconds = Vec::new();
    let grid = matches!(
        id,
        EnvId::GridWorldV0 | EnvId::KeyDoorV0 | EnvId::GridMap(_)
    );

    // 1. Collect reward-free trajectories with a random policy.
    let t = Instant::now();
    let base = crate::envs_cmd::make_env(&args.env, grid.then_some(args.max_steps))?;
    let classic = matches!(
        id,
        EnvId::MountainCarV0
            | EnvId::CartPoleV0
            | EnvId::CartPoleV1
            | EnvId::AcrobotV1
            | EnvId::PendulumV0
            | EnvId::PendulumV1
    );
    let learner = (args.collector == DemoCollector::Paper && classic).then(|| {
        match base.spec().action_space {
            Space::Box { .. } => CollectPolicy::Ddpg,
            Space::Discrete { .. } => CollectPolicy::Ddqn,
        }
    });
    // Random actions on a Box space are discretized for planning; a learning DDPG keeps
    // its continuous actions (ρ then plans over a discretized set of them).
    let bins = (learner.is_none() && matches!(base.spec().action_space, Space::Box { .. }))
        .then_some(mad_envs::discretize::SAWYER_DEFAULT_BINS);
    let mut env: Box<dyn GoalEnv> = match bins {
        Some(b) => Box::new(mad_envs::Discretized::new(base, b)?),
        None => Box::new(base),
    };
    let collector = Collector {
        policy: learner.unwrap_or(CollectPolicy::Random),
        warmup_episodes: None,
        energy_shaping: None,
        agent_config: None,
    };
    let (mut policy, warmup) = collector.make(&*env, &id.name(), args.seed)?;
    let pb = progress::bar(args.episodes as u64, "episodes collected");
    let config = CollectConfig {
        n_episodes: args.episodes,
        max_steps: None,
        seed: args.seed,
    };
    let data = collect_after_warmup(
        &mut env,
        &id.name(),
        policy.as_mut(),
        config,
        warmup,
        |_, _| pb.inc(1),
    )?;
    pb.finish_and_clear();
    write_npz(&work.join("data.npz"), &data)?;
    println!(
        "[1/4] collected {} trajectories, {} transitions ({}{}), mean return {:.2}",
        data.n_trajectories(),
        data.n_transitions(),
        policy.name(),
        if warmup > 0 {
            format!(", recorded after {warmup} warm-up episodes while it learned")
        } else {
            String::new()
        },
        mad::data::stats::stats(&data, None).mean_trajectory_reward
    );
    seconds.push(("collect".to_string(), t.elapsed().as_secs_f64()));

    // 2. Train φ and measure it against the exact MAD where that exists.
    let t = Instant::now();
    let mut config = EmbeddingConfig::preset(Preset::Quick);
    config.schedule.steps = args
        .embed_steps
        .unwrap_or(if classic { 20_000 } else { 3000 });
    config.schedule.checkpoint_every = None;
    let pb = progress::bar(config.schedule.steps as u64, "φ steps");
    let summary = mad::embedding::train::train(
        &data,
        &config,
        args.seed,
        RunDir::fresh(&work.join("embedding"))?,
        |p| {
            pb.set_message(format!("loss {:.4}", p.loss));
            pb.set_position(p.step as u64);
        },
    )?;
    pb.finish_and_clear();
    let mut embedding = summary.embedding;
    let quality = if grid {
        Some(eval_embedding(
            &mut embedding,
            &id,
            &mut stream(args.seed, Stream::Eval),
        )?)
    } else {
        None
    };
    println!(
        "[2/4] trained φ ({} steps, final loss {:.4})",
        config.schedule.steps, summary.final_loss
    );
    seconds.push(("embedding".to_string(), t.elapsed().as_secs_f64()));
    if grid {
        let heat_goal: Vec<f32> = data.observation(0).to_vec();
        let args_plot = crate::plot::PlotArgs {
            model: work.join("embedding"),
            kind: crate::plot::PlotKind::Heatmap,
            goal: heat_goal,
            out: work.join("embedding/heatmap.png"),
        };
        crate::plot::run(&args_plot)?;
        crate::plot::run(&crate::plot::PlotArgs {
            out: work.join("embedding/heatmap.svg"),
            ..args_plot
        })?;
    }

    // 3. Train ρ with φ frozen.
    let t = Instant::now();
    let mut dconfig = DynamicsConfig::preset(DynamicsPreset::Quick);
    dconfig.schedule.steps = args
        .dynamics_steps
        .unwrap_or(if classic { 3000 } else { 1000 });
    dconfig.schedule.checkpoint_every = None;
    let pb = progress::bar(dconfig.schedule.steps as u64, "ρ steps");
    let dynamics = mad::dynamics::train(
        &data,
        &mut embedding,
        &dconfig,
        args.seed,
        RunDir::fresh(&work.join("dynamics"))?,
        |s, l| {
            pb.set_message(format!("loss {l:.5}"));
            pb.set_position(s as u64);
        },
    )?;
    pb.finish_and_clear();
    println!(
        "[3/4] trained ρ ({} steps): {}",
        dconfig.schedule.steps,
        crate::dynamics_cmd::held_out(&dynamics, dconfig.eval_horizon)
    );
    seconds.push(("dynamics".to_string(), t.elapsed().as_secs_f64()));

    // 4. Plan-Dist on random goals, beside a random policy.
    let t = Instant::now();
    let plan = crate::plan_cmd::evaluate(
        &args.env,
        embedding,
        dynamics.model,
        PlannerConfig::default(),
        Budget::Episodes(args.eval_episodes),
        args.seed,
        Some(RunDir::fresh(&work.join("plan"))?),
    )?;
    seconds.push(("plan".to_string(), t.elapsed().as_secs_f64()));
    println!(
        "[4/4] evaluated Plan-Dist on {} episodes",
        args.eval_episodes
    );

    // Report.
    println!();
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
    crate::plan_cmd::print_report(&plan);
    let report = DemoReport {
        env_id: id.name(),
        seed: args.seed,
        n_trajectories: data.n_trajectories(),
        n_transitions: data.n_transitions(),
        embedding_quality: quality,
        plan,
        seconds,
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
