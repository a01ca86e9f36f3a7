//! `mad bench ...`: benchmarks that print their figures.
//!
//! `mad bench envs` times single-thread env steps for every env; with `--gymnasium` it also
//! runs `bench/gymnasium_envs.py` (needs `pip install gymnasium`) in the same invocation and
//! prints the ratio, so both sides are measured on the same machine minutes apart.
//!
//! `mad bench nn` times the paper's three network workloads (embedding step, dynamics
//! step, one Plan-Dist decision); with `--pytorch` it runs
//! `../shared/bench/pytorch_reference.py` (needs `pip install torch`) at each thread count
//! in the same invocation and prints the speed-ups.

use anyhow::Context;
use clap::{Args, Subcommand};
use mad::seed::{stream, Stream};
use mad_envs::{Env, EnvId, SpaceSample};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Env steps per second, single thread, for every env.
    Envs(EnvBenchArgs),
    /// The nn engine on the paper's workloads (ms per step, GFLOP/s), optionally beside PyTorch.
    Nn(crate::bench_nn::NnBenchArgs),
}

#[derive(Debug, Args)]
pub struct EnvBenchArgs {
    /// Steps per env per repetition.
    #[arg(long, default_value_t = 1_000_000)]
    steps: usize,
    /// Repetitions (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Also run Gymnasium's side (python3 + gymnasium) and print ratios.
    #[arg(long)]
    gymnasium: bool,
    /// The Python side's script.
    #[arg(long, default_value = "bench/gymnasium_envs.py")]
    gymnasium_script: PathBuf,
    /// Steps per env for the Python side.
    #[arg(long, default_value_t = 50_000)]
    gymnasium_steps: usize,
}

pub fn run(cmd: &BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Envs(args) => envs(args),
        BenchCommand::Nn(args) => crate::bench_nn::run(args),
    }
}

/// Median seconds per step of the registered env (with its time limit and resets),
/// actions drawn in advance so the policy's RNG is not timed.
fn time_env(id: &EnvId, steps: usize, repeats: usize) -> anyhow::Result<f64> {
    let mut env = id.make()?;
    let mut rng = stream(0, Stream::Policy);
    let space = env.spec().action_space.clone();
    let actions: Vec<SpaceSample> = (0..4096).map(|_| space.sample(&mut rng)).collect();
    let mut env_rng = stream(0, Stream::Env);
    let mut times = Vec::with_capacity(repeats);
    let mut checksum = 0.0f64;
    for _ in 0..repeats {
        env.reset(&mut env_rng);
        let start = Instant::now();
        for t in 0..steps {
            let step = env.step(actions[t & 4095].as_action());
            checksum += f64::from(step.obs[0]);
            if step.done() {
                env.reset(&mut env_rng);
            }
        }
        times.push(start.elapsed().as_secs_f64() / steps as f64);
    }
    std::hint::black_box(checksum);
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}

fn gymnasium_side(args: &EnvBenchArgs) -> anyhow::Result<BTreeMap<String, f64>> {
    let out = std::process::Command::new("python3")
        .arg(&args.gymnasium_script)
        .args(["--steps", &args.gymnasium_steps.to_string(), "--json"])
        .output()
        .with_context(|| format!("running python3 {}", args.gymnasium_script.display()))?;
    if !out.status.success() {
        anyhow::bail!(
            "{} failed (is gymnasium installed? `pip install gymnasium`):\n{}",
            args.gymnasium_script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    serde_json::from_slice(&out.stdout).context("parsing the Python side's JSON")
}

fn envs(args: &EnvBenchArgs) -> anyhow::Result<()> {
    if args.steps == 0 || args.repeats == 0 {
        anyhow::bail!("--steps and --repeats must be at least 1");
    }
    let python = if args.gymnasium {
        Some(gymnasium_side(args)?)
    } else {
        None
    };
    println!(
        "single-thread env steps (registered env with its time limit; median of {} x {} steps)",
        args.repeats, args.steps
    );
    print!("{:<20} {:>14} {:>10}", "env", "steps/s", "ns/step");
    if python.is_some() {
        print!(" {:>16} {:>10}", "gymnasium st/s", "ratio");
    }
    println!();
    for id in EnvId::BUILTIN {
        let secs = time_env(&id, args.steps, args.repeats)?;
        print!(
            "{:<20} {:>14.0} {:>10.1}",
            id.name(),
            1.0 / secs,
            secs * 1e9
        );
        if let Some(py) = &python {
            match py.get(&id.name()) {
                Some(py_secs) => print!(" {:>16.0} {:>9.0}x", 1.0 / py_secs, py_secs / secs),
                None => print!(" {:>16} {:>10}", "-", "-"),
            }
        }
        println!();
    }
    Ok(())
}
