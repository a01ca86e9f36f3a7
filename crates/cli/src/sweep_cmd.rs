//! `mad sweep ...`: the executors of a manifest (`DIR/manifest.jsonl`).
//!
//! * `run-one MANIFEST --index N`: one run, idempotently (the index may come from
//!   `SLURM_ARRAY_TASK_ID` or `JOB_COMPLETION_INDEX`, so the same command is a SLURM array
//!   task or a Kubernetes Indexed Job);
//! * `local MANIFEST --jobs K`: K child processes of `run-one`, a line per finished run;
//! * `slurm MANIFEST`: sbatch job arrays (one per stage) and an aggregation job;
//! * `status MANIFEST`, `aggregate MANIFEST`.
//!
//! The library does the work (`mad_experiment`); this file parses, spawns and prints.

use crate::run_args::SettingSources;
use anyhow::Context;
use clap::{Args, Subcommand};
use mad_experiment::execute::{self, estimate_wall_secs, Calibration, RunState};
use mad_experiment::slurm::{self, SlurmOptions};
use mad_experiment::{Job, Manifest, Outcome, Task};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug, Subcommand)]
pub enum SweepCommand {
    /// Run one run of a manifest (skipped if it has finished).
    RunOne(RunOneArgs),
    /// Run every run of a manifest on this machine, K at a time (resumable).
    Local(LocalArgs),
    /// Write sbatch job arrays for a manifest and submit them (`sbatch --parsable`).
    Slurm(SlurmArgs),
    /// Where every run of a manifest stands.
    Status(StatusArgs),
    /// Gather every finished run's result into `DIR/aggregate.json` (and the report of a
    /// paper suite).
    Aggregate(StatusArgs),
}

#[derive(Debug, Args)]
pub struct RunOneArgs {
    /// The manifest (`DIR/manifest.jsonl`, or DIR).
    pub manifest: PathBuf,
    /// The run's index; default: `SLURM_ARRAY_TASK_ID`, else `JOB_COMPLETION_INDEX`.
    #[arg(long)]
    pub index: Option<usize>,
}

#[derive(Debug, Args)]
pub struct LocalArgs {
    /// The manifest (`DIR/manifest.jsonl`, or DIR).
    pub manifest: PathBuf,
    /// Runs at once (each a process on one core).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
}

#[derive(Debug, Args)]
pub struct SlurmArgs {
    /// The manifest (`DIR/manifest.jsonl`, or DIR), on a disk every node sees.
    pub manifest: PathBuf,
    /// At most this many tasks of an array at once (`--array=0-(N-1)%K`).
    #[arg(long)]
    pub max_parallel: Option<usize>,
    /// The partition (default: the cluster's).
    #[arg(long)]
    pub partition: Option<String>,
    /// CPUs per task.
    #[arg(long, default_value_t = 1)]
    pub cpus_per_task: usize,
    /// Each task's time limit (SLURM's `--time`: `90`, `1:30:00`, `1-00:00:00`). SLURM
    /// then sends SIGINT two minutes before it, a trainer saves a checkpoint, and
    /// submitting the sweep again continues it.
    #[arg(long)]
    pub time: Option<String>,
    /// Write the scripts (DIR/slurm/) without submitting them.
    #[arg(long)]
    pub dry_run: bool,
}

#[derive(Debug, Args)]
pub struct StatusArgs {
    /// The manifest (`DIR/manifest.jsonl`, or DIR).
    pub manifest: PathBuf,
}

pub fn run(cmd: &SweepCommand) -> anyhow::Result<()> {
    match cmd {
        SweepCommand::RunOne(a) => run_one(a),
        SweepCommand::Local(a) => {
            let m = read(&a.manifest)?;
            local(&m, &a.manifest, a.jobs)
        }
        SweepCommand::Slurm(a) => slurm_cmd(a),
        SweepCommand::Status(a) => status_cmd(a),
        SweepCommand::Aggregate(a) => aggregate_cmd(&read(&a.manifest)?),
    }
}

pub fn read(path: &Path) -> anyhow::Result<Manifest<Task>> {
    Ok(Manifest::read(path)?)
}

/// The run index: the flag, else the array index a launcher put in the environment.
fn index_from(flag: Option<usize>) -> anyhow::Result<usize> {
    if let Some(i) = flag {
        return Ok(i);
    }
    for var in ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"] {
        if let Ok(v) = std::env::var(var) {
            return v
                .trim()
                .parse()
                .with_context(|| format!("{var}={v:?} is not a run index"));
        }
    }
    anyhow::bail!(
        "no run index: pass --index N, or run as a SLURM array task (SLURM_ARRAY_TASK_ID) or a Kubernetes Indexed Job (JOB_COMPLETION_INDEX)"
    )
}

/// The variable `sweep local` gives its children: its own pid.
const PARENT_VAR: &str = "MAD_SWEEP_PARENT";

/// A child of `sweep local` stops when its executor is gone (killed), instead of
/// finishing unobserved while a restarted executor runs the same index: a trainer saves a
/// checkpoint at its next step and ends (the next attempt continues from it); a run that
/// cannot stop so (collect, eval) is ended after a grace period, leaving its staging
/// directory to be removed.
fn stop_with_parent(stop: Arc<AtomicBool>) {
    let Some(parent) = std::env::var(PARENT_VAR)
        .ok()
        .and_then(|v| v.parse::<u32>().ok())
    else {
        return;
    };
    std::thread::spawn(move || {
        while std::os::unix::process::parent_id() == parent {
            std::thread::sleep(Duration::from_millis(200));
        }
        eprintln!("the sweep executor (process {parent}) is gone; stopping this run");
        crate::interrupt::request(&stop);
        // Well within `run_one`'s wait for a live holder, so a restarted executor
        // finds the run free.
        std::thread::sleep(Duration::from_secs(10));
        std::process::exit(1);
    });
}

fn run_one(a: &RunOneArgs) -> anyhow::Result<()> {
    let stop = crate::interrupt::flag();
    stop_with_parent(Arc::clone(&stop));
    let m = read(&a.manifest)?;
    let i = index_from(a.index)?;
    let label = m.runs.get(i).map(|r| r.task.label()).unwrap_or_default();
    match execute::run_one_with(&m, i, Some(stop))? {
        Outcome::AlreadyDone(marker) => println!(
            "run {i}/{} {label}: already finished ({:.1} s), nothing to do",
            m.len(),
            marker.seconds
        ),
        Outcome::Ran {
            marker,
            cleaned,
            resumed,
        } => println!(
            "run {i}/{} {label}: finished in {:.1} s{} -> {}",
            m.len(),
            marker.seconds,
            if resumed {
                " (continued from a stopped attempt's checkpoint)"
            } else if cleaned {
                " (after removing a killed attempt)"
            } else {
                ""
            },
            m.out_dir(i).display()
        ),
    }
    Ok(())
}

/// Every run of `m`, `jobs` child processes at a time; finished runs are skipped.
pub fn local(m: &Manifest<Task>, manifest_arg: &Path, jobs: usize) -> anyhow::Result<()> {
    anyhow::ensure!(jobs >= 1, "--jobs must be at least 1");
    let n = m.len();
    let states = execute::status(m)?;
    let mut finished: Vec<bool> = states
        .iter()
        .map(|s| matches!(s, RunState::Done(_)))
        .collect();
    let already = finished.iter().filter(|&&f| f).count();
    let deps: Vec<Vec<usize>> = m.runs.iter().map(|r| r.deps.clone()).collect();
    let calibration = Calibration::from_states(m, &states);
    println!(
        "{n} runs in {} stages, {already} finished before; estimated {} on {jobs} jobs",
        m.stages().len(),
        crate::progress::hms(estimate_wall_secs(m, &finished, jobs, &calibration))
    );
    let exe = std::env::current_exe().context("finding the mad binary to run runs with")?;
    let logs = m.root.join("logs");
    mad::io::create_dir(&logs)?;
    let mut started = finished.clone();
    let mut failed = vec![false; n];
    let mut running: Vec<(usize, Child, Instant)> = Vec::new();
    let mut done_count = already;
    let start = Instant::now();
    // Ctrl-C or SIGTERM: start nothing more, ask each running child to stop (its trainer
    // checkpoints), and wait for them. The children run in process groups of their own,
    // so a terminal's Ctrl-C reaches them only through this, once.
    let stop = crate::interrupt::flag();
    let mut stopping = false;
    let mut checkpointed = 0usize;
    loop {
        if !stopping && crate::interrupt::requested(&stop) {
            stopping = true;
            println!(
                "stopping: nothing new starts; of the {} runs in flight, trainers save a checkpoint at their next log step and end, collect and eval runs finish",
                running.len()
            );
            for (_, child, _) in &running {
                crate::interrupt::stop_child(child.id());
            }
        }
        let blocked = execute::blocked(&deps, &failed);
        let ready: Vec<usize> = execute::startable(&deps, &finished, &started, &failed)
            .into_iter()
            .filter(|&i| !blocked[i])
            .collect();
        let ready = execute::by_priority(m, ready);
        let slots = if stopping { 0 } else { jobs - running.len() };
        for i in ready.into_iter().take(slots) {
            let log = logs.join(format!("{i}.log"));
            // Appended to: a run continued after a stop keeps its first attempt's lines.
            let out = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&log)
                .with_context(|| format!("opening {}", log.display()))?;
            let child = Command::new(&exe)
                .args(["sweep", "run-one"])
                .arg(manifest_arg)
                .args(["--index", &i.to_string()])
                .env(PARENT_VAR, std::process::id().to_string())
                .process_group(0)
                .stdin(Stdio::null())
                .stdout(out.try_clone()?)
                .stderr(out)
                .spawn()
                .with_context(|| format!("starting {} for run {i}", exe.display()))?;
            started[i] = true;
            running.push((i, child, Instant::now()));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
        let mut k = 0;
        while k < running.len() {
            let Some(status) = running[k].1.try_wait()? else {
                k += 1;
                continue;
            };
            let (i, _, t0) = running.swap_remove(k);
            let secs = t0.elapsed().as_secs_f64();
            let label = m.runs[i].task.label();
            if status.success() {
                finished[i] = true;
                done_count += 1;
                println!(
                    "[{done_count}/{n}] run {i} {label}: done in {secs:.1} s (estimated {:.0} s), elapsed {}",
                    calibration.secs(&m.runs[i].task),
                    crate::progress::hms(start.elapsed().as_secs_f64())
                );
            } else if status.code() == Some(i32::from(crate::interrupt::EXIT_INTERRUPTED))
                || (stopping && status.signal() == Some(nix::sys::signal::Signal::SIGINT as i32))
            {
                // Stopped (by this executor, or a signal of its own): not failed, and not
                // started again by this invocation. Only a checkpoint its trainer saved is
                // continued; without one (a second signal) the run starts over.
                let kept = execute::stopped_with_checkpoint(m, i);
                checkpointed += usize::from(kept);
                println!(
                    "[{done_count}/{n}] run {i} {label}: stopped after {secs:.1} s; {}",
                    if kept {
                        "it continues from its checkpoint next time"
                    } else {
                        "no checkpoint, it starts over next time"
                    }
                );
            } else {
                failed[i] = true;
                println!(
                    "[{done_count}/{n}] run {i} {label}: FAILED after {secs:.1} s ({status}); log {}",
                    logs.join(format!("{i}.log")).display()
                );
            }
        }
    }
    let n_failed = failed.iter().filter(|&&f| f).count();
    let n_blocked = execute::blocked(&deps, &failed)
        .iter()
        .filter(|&&b| b)
        .count();
    println!(
        "{done_count}/{n} runs finished in {}",
        crate::progress::hms(start.elapsed().as_secs_f64())
    );
    if n_failed == 0 && (stopping || checkpointed > 0) {
        return Err(crate::interrupt::Stopped {
            finished: done_count,
            total: n,
            checkpointed,
        }
        .into());
    }
    anyhow::ensure!(
        n_failed == 0,
        "{n_failed} runs failed and {n_blocked} could not start because they need them; see {} (the finished runs are kept: rerun to continue)",
        logs.display()
    );
    Ok(())
}

fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("resolving {}", p.display()))
}

fn slurm_cmd(a: &SlurmArgs) -> anyhow::Result<()> {
    let mut m = read(&a.manifest)?;
    // The job logs' `#SBATCH --output` is read from the slurm/ folder sbatch runs in: it
    // must not be relative to the directory this command ran in.
    m.root = absolute(&m.root)?;
    anyhow::ensure!(!m.is_empty(), "the manifest has no runs");
    if let Some(k) = a.max_parallel {
        anyhow::ensure!(k >= 1, "--max-parallel must be at least 1");
    }
    anyhow::ensure!(a.cpus_per_task >= 1, "--cpus-per-task must be at least 1");
    let options = SlurmOptions {
        mad: absolute(&std::env::current_exe()?)?,
        manifest: absolute(&m.path())?,
        max_parallel: a.max_parallel,
        partition: a.partition.clone(),
        cpus_per_task: a.cpus_per_task,
        job_name: "mad".into(),
        time: a.time.clone(),
    };
    // Each value of an `#SBATCH` line is named by the flag that gave it.
    let mut flags = Vec::new();
    if let Some(t) = &a.time {
        flags.push(("time", format!("--time {t:?}")));
    }
    if let Some(p) = &a.partition {
        flags.push(("partition", format!("--partition {p:?}")));
    }
    let sources = SettingSources {
        flags,
        config: None,
    };
    let plan = slurm::plan(&m, &options).map_err(|e| sources.name(e))?;
    let dir = slurm::slurm_dir(&absolute(&m.root)?);
    mad::io::create_dir(&dir)?;
    for s in &plan.scripts {
        mad::io::write_atomic(&dir.join(&s.file), s.text.as_bytes())?;
    }
    mad::io::write_atomic(&dir.join("submit.sh"), plan.submit_sh.as_bytes())?;
    println!(
        "{} runs in {} stages: wrote {} sbatch scripts and submit.sh to {}",
        m.len(),
        m.stages().len(),
        plan.scripts.len(),
        dir.display()
    );
    if a.dry_run {
        for s in &plan.scripts {
            println!("--- {}\n{}", s.file, s.text);
        }
        return Ok(());
    }
    let mut ids: Vec<String> = Vec::new();
    for s in &plan.scripts {
        let mut cmd = Command::new("sbatch");
        cmd.arg("--parsable");
        if s.after_previous {
            let prev = ids.last().expect("a previous job");
            cmd.arg(format!("--dependency=afterok:{prev}"));
        }
        cmd.arg(dir.join(&s.file)).current_dir(&dir);
        let out = cmd
            .output()
            .context("running sbatch (is SLURM installed and on PATH?)")?;
        anyhow::ensure!(
            out.status.success(),
            "sbatch {} failed ({}): {}",
            s.file,
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
        // `--parsable` prints `ID` or `ID;CLUSTER`.
        let text = String::from_utf8_lossy(&out.stdout);
        let id = text.trim().split(';').next().unwrap_or("").to_string();
        anyhow::ensure!(
            !id.is_empty() && id.chars().all(|c| c.is_ascii_digit()),
            "sbatch {} printed {text:?}, not a job id",
            s.file
        );
        println!("submitted {} as job {id}", s.file);
        ids.push(id);
    }
    let jobs: Vec<serde_json::Value> = plan
        .scripts
        .iter()
        .zip(&ids)
        .map(|(s, id)| serde_json::json!({ "script": s.file, "job_id": id }))
        .collect();
    mad::io::write_json(&dir.join("jobs.json"), &jobs)?;
    println!(
        "aggregation job {} runs after the last stage; watch with `squeue`, or `mad sweep status {}`",
        ids.last().expect("the aggregation job"),
        a.manifest.display()
    );
    Ok(())
}

fn status_cmd(a: &StatusArgs) -> anyhow::Result<()> {
    let m = read(&a.manifest)?;
    let states = execute::status(&m)?;
    let count = |f: fn(&RunState) -> bool| states.iter().filter(|s| f(s)).count();
    println!(
        "{}: {} runs — {} finished, {} failed, {} partial (running or killed), {} stopped with a checkpoint, {} ready, {} waiting",
        m.path().display(),
        m.len(),
        count(|s| matches!(s, RunState::Done(_))),
        count(|s| matches!(s, RunState::Failed(_))),
        count(|s| matches!(s, RunState::Partial)),
        count(|s| matches!(s, RunState::Stopped)),
        count(|s| matches!(s, RunState::Ready)),
        count(|s| matches!(s, RunState::Waiting)),
    );
    for (r, s) in m.runs.iter().zip(&states) {
        let state = match s {
            RunState::Done(marker) => format!("done {:.1} s", marker.seconds),
            RunState::Failed(f) => format!("failed after {:.1} s: {}", f.seconds, f.error),
            RunState::Partial => "partial".into(),
            RunState::Stopped => "stopped".into(),
            RunState::Ready => "ready".into(),
            RunState::Waiting => "waiting".into(),
        };
        println!(
            "{:>5} {:<14} {:<48} {}",
            r.index,
            state,
            r.task.label(),
            r.out.display()
        );
    }
    let finished: Vec<bool> = states
        .iter()
        .map(|s| matches!(s, RunState::Done(_)))
        .collect();
    let calibration = Calibration::from_states(&m, &states);
    println!(
        "left: estimated {} on 2 jobs",
        crate::progress::hms(estimate_wall_secs(&m, &finished, 2, &calibration))
    );
    Ok(())
}

pub fn aggregate_cmd(m: &Manifest<Task>) -> anyhow::Result<()> {
    let rows = execute::aggregate(m)?;
    let secs: f64 = rows.iter().map(|r| r.seconds).sum();
    println!(
        "aggregated {} finished runs ({} of run time) -> {}",
        rows.len(),
        crate::progress::hms(secs),
        m.root.join(execute::AGGREGATE_FILE).display()
    );
    crate::paper_report::report_if_paper(m)
}
