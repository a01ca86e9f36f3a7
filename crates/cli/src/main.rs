//! `mad`: the command-line front end of the toolkit.
//!
//! Every subcommand lives in its own module; this file only parses arguments, dispatches,
//! and turns errors into a message and a non-zero exit code.

mod ablate_cmd;
mod agent_cmd;
mod bench;
mod bench_nn;
mod data_cmd;
mod demo;
mod dynamics_cmd;
mod embed_cmd;
mod envs_cmd;
mod eval_cmd;
mod experiment_cmd;
mod figure;
mod gcsl_cmd;
mod interrupt;
mod named_arg;
mod paper_report;
mod plan_cmd;
mod plot;
mod progress;
mod rollout;
mod run_args;
mod sweep_cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Minimum Action Distance representations for goal-conditioned RL.
#[derive(Debug, Parser)]
#[command(name = "mad", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// List every environment with its spaces and time limit.
    Envs,
    /// Collect trajectories with a policy into a dataset (`.npz`).
    Collect(data_cmd::CollectArgs),
    /// Inspect and import datasets.
    #[command(subcommand)]
    Data(data_cmd::DataCommand),
    /// The MAD embedding: train, encode, distance, eval, plot.
    #[command(subcommand)]
    Embed(embed_cmd::EmbedCommand),
    /// The latent dynamics model ρ.
    #[command(subcommand)]
    Dynamics(dynamics_cmd::DynamicsCommand),
    /// Plan-Dist: goal-reaching evaluation.
    #[command(subcommand)]
    Plan(plan_cmd::PlanCommand),
    /// Learning agents: DDQN and DDPG, with or without MAD reward shaping.
    #[command(subcommand)]
    Agent(agent_cmd::AgentCommand),
    /// The offline baselines GCSL and GCSL-TVP.
    #[command(subcommand)]
    Gcsl(gcsl_cmd::GcslCommand),
    /// Evaluate any set of policies on the same starts and goals (goal reaching).
    Eval(eval_cmd::EvalArgs),
    /// Sweeps: run a manifest of runs by index, locally (K processes) or on SLURM.
    #[command(subcommand)]
    Sweep(sweep_cmd::SweepCommand),
    /// Whole experiments as manifests: the smoke chain, the paper's suite.
    #[command(subcommand)]
    Experiment(experiment_cmd::ExperimentCommand),
    /// Run a policy for some episodes and print each episode's return and length.
    Rollout(rollout::RolloutArgs),
    /// The end-to-end demo: collect, train φ and ρ, evaluate Plan-Dist (default: GridWorld-v0).
    Demo(demo::DemoArgs),
    /// Benchmarks that print their figures.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// `mad ... | head` closes stdout early; like other command-line tools, stop quietly
/// instead of reporting a panic from `println!`.
fn quiet_on_broken_pipe() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let msg = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or("");
        if msg.contains("failed printing to stdout") && msg.contains("Broken pipe") {
            std::process::exit(0);
        }
        default(info);
    }));
}

/// The flags of `command` that a hint may suggest.
fn takes(command: &Command) -> run_args::Takes {
    use run_args::Takes;
    let training = Takes {
        config: true,
        resume: true,
        overwrite: true,
    };
    let overwrite = Takes {
        overwrite: true,
        ..Takes::default()
    };
    match command {
        Command::Embed(embed_cmd::EmbedCommand::Train(_))
        | Command::Dynamics(_)
        | Command::Agent(agent_cmd::AgentCommand::Train(_))
        | Command::Gcsl(_) => training,
        Command::Embed(embed_cmd::EmbedCommand::Ablate(_)) => Takes {
            config: false,
            resume: true,
            overwrite: true,
        },
        Command::Collect(_)
        | Command::Data(data_cmd::DataCommand::Import(_))
        | Command::Embed(
            embed_cmd::EmbedCommand::Encode(_) | embed_cmd::EmbedCommand::Distance(_),
        )
        | Command::Plan(_)
        | Command::Eval(_)
        | Command::Demo(_) => overwrite,
        _ => Takes::default(),
    }
}

fn main() -> ExitCode {
    quiet_on_broken_pipe();
    let cli = Cli::parse();
    let takes = takes(&cli.command);
    let result = match cli.command {
        Command::Envs => envs_cmd::run(),
        Command::Collect(args) => data_cmd::collect_cmd(&args),
        Command::Data(cmd) => data_cmd::run(&cmd),
        Command::Embed(cmd) => embed_cmd::run(&cmd),
        Command::Dynamics(cmd) => dynamics_cmd::run(&cmd),
        Command::Plan(cmd) => plan_cmd::run(&cmd),
        Command::Agent(cmd) => agent_cmd::run(&cmd),
        Command::Gcsl(cmd) => gcsl_cmd::run(&cmd),
        Command::Eval(args) => eval_cmd::run(&args),
        Command::Sweep(cmd) => sweep_cmd::run(&cmd),
        Command::Experiment(cmd) => experiment_cmd::run(&cmd),
        Command::Rollout(args) => rollout::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Bench(cmd) => bench::run(&cmd),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            if let Some(hint) = run_args::hint(&err, takes) {
                eprintln!("hint: {hint}");
            }
            let interrupted = err.chain().any(|e| {
                matches!(
                    e.downcast_ref(),
                    Some(
                        mad::MadError::Interrupted { .. } | mad::MadError::StoppedOverwrite { .. }
                    )
                ) || e.downcast_ref::<interrupt::Stopped>().is_some()
            });
            if interrupted {
                ExitCode::from(interrupt::EXIT_INTERRUPTED)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}
