//! `mad experiment ...`: write an experiment's manifest, print its plan, and run it
//! locally (`mad sweep local`'s executor), or leave it for another executor.

use crate::sweep_cmd;
use clap::{Args, Subcommand};
use mad::experiment::execute::{estimate_wall_secs, status, RunState};
use mad::experiment::{Manifest, Task};
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum ExperimentCommand {
    /// The offline chain on GridWorld-v1 in seconds (collect → φ → ρ, GCSL → eval): a check
    /// of the sweep machinery and of a cluster.
    Smoke(SmokeArgs),
}

#[derive(Debug, Args)]
pub struct SmokeArgs {
    /// The sweep directory (its manifest.jsonl is written there).
    #[arg(long)]
    pub out: PathBuf,
    /// Seeds (one chain each).
    #[arg(long, default_value_t = 2)]
    pub seeds: usize,
    /// Runs at once.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Write the manifest and print the plan, but run nothing (for `mad sweep slurm`).
    #[arg(long)]
    pub no_run: bool,
}

pub fn run(cmd: &ExperimentCommand) -> anyhow::Result<()> {
    match cmd {
        ExperimentCommand::Smoke(a) => {
            anyhow::ensure!(a.seeds >= 1, "--seeds must be at least 1");
            let m = mad::experiment::suite::smoke(&a.out, a.seeds)?;
            start(&m, a.jobs, a.no_run)
        }
    }
}

/// Write the manifest (refusing one that differs from what is there), print the plan, and
/// run it unless `no_run`.
pub fn start(m: &Manifest<Task>, jobs: usize, no_run: bool) -> anyhow::Result<()> {
    let path = m.path();
    if path.exists() {
        let old: Manifest<Task> = Manifest::read(&path)?;
        anyhow::ensure!(
            old.runs == m.runs,
            "{} holds the manifest of another experiment (other settings); use another --out",
            path.display()
        );
    } else {
        m.write()?;
    }
    let states = status(m)?;
    let finished: Vec<bool> = states
        .iter()
        .map(|s| matches!(s, RunState::Done(_)))
        .collect();
    println!("plan: {} ({} runs)", path.display(), m.len());
    for (k, (first, last)) in m.stages().into_iter().enumerate() {
        let runs = &m.runs[first..=last];
        let secs: f64 = runs
            .iter()
            .map(|r| mad::experiment::Job::estimate_secs(&r.task))
            .sum();
        let done = finished[first..=last].iter().filter(|&&f| f).count();
        println!(
            "  stage {k}: runs {first}-{last} ({} runs, {done} finished), about {} of run time, e.g. {}",
            runs.len(),
            sweep_cmd::hms(secs),
            mad::experiment::Job::label(&runs[0].task)
        );
    }
    println!(
        "estimated wall time left on {jobs} jobs: {}",
        sweep_cmd::hms(estimate_wall_secs(m, &finished, jobs))
    );
    if no_run {
        println!(
            "not running; run it with `mad sweep local {} --jobs {jobs}` or `mad sweep slurm {}`",
            path.display(),
            path.display()
        );
        return Ok(());
    }
    sweep_cmd::local(m, &path, jobs)?;
    sweep_cmd::aggregate_cmd(m)
}
