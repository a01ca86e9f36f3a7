//! `mad dynamics train`: the latent transition model ρ on a dataset with a frozen φ.
//!
//! Discrete (and discretized) actions enter ρ one-hot; Box actions enter raw, as the
//! authors fed Pendulum's torque, and ρ keeps a grid of candidate actions for planning
//! (`planning_bins` per dimension; 11 torques on Pendulum, the authors' set).

use crate::named_arg::named;
use crate::progress;
use clap::{Args, Subcommand};
use mad::data::npz::read_npz;
use mad::dynamics::{train, ActionInput, DynamicsConfig, DynamicsPreset, DynamicsSpec};
use mad::embedding::Embedding;
use mad::settings::Overrides;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum DynamicsCommand {
    /// Train ρ(φ(s), a) ≈ φ(s′).
    Train(TrainArgs),
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The dataset φ was trained on (or another of the same env).
    #[arg(long)]
    pub data: PathBuf,
    /// The embedding's model directory.
    #[arg(long)]
    pub embedding: PathBuf,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Starting settings.
    #[arg(long, value_parser = named::<DynamicsPreset>(), default_value = "paper")]
    pub preset: DynamicsPreset,
    /// A JSON file whose fields override the preset's.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub existing: crate::run_args::ExistingArgs,
    /// Override the number of steps (with `--preset authors`, the least number: training
    /// finishes the epoch of pairs in which it is passed).
    #[arg(long)]
    pub steps: Option<usize>,
}

/// The preset, overridden by the config file's fields, then by flags.
pub fn resolve(args: &TrainArgs) -> anyhow::Result<DynamicsConfig> {
    let overrides =
        Overrides::none()
            .file(args.config.as_deref())?
            .set("schedule.steps", args.steps, |n| format!("--steps {n}"))?;
    Ok(DynamicsConfig::resolve(args.preset, &overrides)?)
}

pub fn run(cmd: &DynamicsCommand) -> anyhow::Result<()> {
    let DynamicsCommand::Train(args) = cmd;
    let config = resolve(args)?;
    let dataset = read_npz(&args.data)?;
    let mut embedding = Embedding::load(&args.embedding)?;
    let run = args.existing.open(&args.out)?;
    let pb = progress::bar(
        mad::dynamics::planned_steps(&dataset, &config, args.seed) as u64,
        "steps",
    );
    let start = std::time::Instant::now();
    let s = train(
        &dataset,
        &mut embedding,
        &config,
        args.seed,
        run,
        |step, loss| {
            pb.set_message(format!("loss {loss:.5}"));
            pb.set_position(step as u64);
        },
    )?;
    pb.finish_and_clear();
    println!(
        "trained ρ on {} for {} steps in {:.1} s: train MSE {:.5}, {} -> {}",
        dataset.meta.env_id,
        s.steps,
        start.elapsed().as_secs_f64(),
        s.final_loss,
        held_out(&s, &config),
        args.out.display()
    );
    println!("{}", planning_actions(&s.model.spec));
    Ok(())
}

/// What the planner will choose among, as a phrase: "planning over 4 discrete actions",
/// or for raw Box actions the number of candidates (and, in one dimension, their range).
pub fn planning_actions(spec: &DynamicsSpec) -> String {
    match &spec.action_input {
        ActionInput::OneHot => format!("planning over {} discrete actions", spec.n_actions),
        ActionInput::Raw { dim: 1, candidates } => format!(
            "planning over {} candidate actions (raw 1-D actions from {} to {})",
            spec.n_actions,
            candidates[0][0],
            candidates[candidates.len() - 1][0]
        ),
        ActionInput::Raw { dim, .. } => format!(
            "planning over {} candidate actions (raw {dim}-D actions on a grid)",
            spec.n_actions
        ),
    }
}

/// The held-out errors as a phrase ("no held-out trajectories" without a holdout, saying
/// why: a holdout fraction of 0, or one that holds out none of so few trajectories).
pub fn held_out(s: &mad::dynamics::DynamicsSummary, config: &DynamicsConfig) -> String {
    let horizon = config.eval_horizon;
    let fmt = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.5}"));
    match s.one_step_mse {
        None if config.holdout_fraction == 0.0 => {
            "no held-out trajectories (holdout_fraction 0, as the paper)".into()
        }
        None => format!(
            "no held-out trajectories (holdout_fraction {} of the dataset's trajectories rounds to none: collect more, or hold out none with holdout_fraction 0)",
            config.holdout_fraction
        ),
        Some(_) => format!(
            "held-out one-step MSE {}, {horizon}-step MSE {}",
            fmt(s.one_step_mse),
            fmt(s.h_step_mse)
        ),
    }
}
