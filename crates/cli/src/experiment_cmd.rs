//! `mad experiment ...`: write an experiment's manifest, print its plan, and run it
//! locally (`mad sweep local`'s executor), or leave it for another executor.

use crate::run_args::SettingSources;
use crate::sweep_cmd;
use clap::{Args, Subcommand};
use mad_experiment::execute::{estimate_wall_secs, status, Calibration, RunState};
use mad_experiment::paper::{Datasets, PaperSettings, SETTINGS_FILE};
use mad_experiment::report::Coverage;
use mad_experiment::{Manifest, Task};
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum ExperimentCommand {
    /// The offline chain on GridWorld-v1 in seconds (collect → φ → ρ, GCSL → eval): a check
    /// of the sweep machinery and of a cluster.
    Smoke(SmokeArgs),
    /// The paper's Table 1, Fig. 3 and Fig. 4 over seeds, with one report (report.md).
    Paper(PaperArgs),
}

#[derive(Debug, Args)]
pub struct PaperArgs {
    /// The suite directory (manifest.jsonl, every run, figures/, report.md).
    #[arg(long)]
    pub out: PathBuf,
    /// Seeds (default: 10, the paper's; 2 with --quick).
    #[arg(long)]
    pub seeds: Option<usize>,
    /// Runs at once (each a process on one core).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// The same report with fewer seeds and steps, for a first look in minutes.
    #[arg(long)]
    pub quick: bool,
    /// Write the manifest and print the plan, but run nothing (for `mad sweep slurm`,
    /// whose aggregation job writes the report).
    #[arg(long)]
    pub no_run: bool,
    /// Run nothing: write report.md and figures/ over the seeds whose runs have all
    /// finished so far (the report says it is partial), for a suite still running or
    /// stopped midway.
    #[arg(long, conflicts_with = "no_run")]
    pub report_partial: bool,
    /// Whose data the offline methods and the shaped agents learn from: `collected` (each
    /// seed collects its own with our collectors), `authors` (the paper authors'
    /// committed files, one per env for every seed; Sawyer stays collected), or `both` in
    /// one suite (shared runs run once; report.md and report-authors.md).
    #[arg(long, value_enum, default_value_t = DatasetsArg::Collected)]
    pub datasets: DatasetsArg,
    /// Only these envs (comma-separated; default: all six of the paper's).
    #[arg(long, value_delimiter = ',')]
    pub envs: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DatasetsArg {
    Collected,
    Authors,
    Both,
}

impl From<DatasetsArg> for Datasets {
    fn from(d: DatasetsArg) -> Self {
        match d {
            DatasetsArg::Collected => Datasets::Collected,
            DatasetsArg::Authors => Datasets::Authors,
            DatasetsArg::Both => Datasets::Both,
        }
    }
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
            let m = mad_experiment::suite::smoke(&a.out, a.seeds)
                .map_err(|e| seeds_flag(a.seeds).name(e))?;
            start(&m, a.jobs, a.no_run)
        }
        ExperimentCommand::Paper(a) => paper(a),
    }
}

/// The experiment layer names the seed count `seeds`; the user typed `--seeds N`.
fn seeds_flag(seeds: usize) -> SettingSources<'static> {
    SettingSources {
        flags: vec![("seeds", format!("--seeds {seeds}"))],
        config: None,
    }
}

fn paper(a: &PaperArgs) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    let mut settings = match (a.quick, a.seeds) {
        (true, s) => PaperSettings::quick(s.unwrap_or(2)),
        (false, s) => PaperSettings::full(s.unwrap_or(10)),
    };
    settings.datasets = a.datasets.into();
    settings.envs = a.envs.clone();
    anyhow::ensure!(settings.seeds >= 1, "--seeds must be at least 1");
    let m = mad_experiment::paper::manifest(&a.out, &settings)
        .map_err(|e| seeds_flag(settings.seeds).name(e))?;
    let file = a.out.join(SETTINGS_FILE);
    // A suite continues in its own directory; anything else there is someone's work.
    anyhow::ensure!(
        file.exists() || !mad::run::output::holds_something(&a.out)?,
        "{} holds files but no paper suite (no {SETTINGS_FILE}); give an --out that is new or empty, or the directory of a suite to continue",
        a.out.display()
    );
    if file.exists() {
        let old: PaperSettings = mad::io::read_json(&file)?;
        anyhow::ensure!(
            old == settings,
            "{} holds a suite with other settings ({} seeds{}, --datasets {:?}{}); use another --out",
            a.out.display(),
            old.seeds,
            if old.quick { ", --quick" } else { "" },
            old.datasets,
            if old.envs.is_empty() {
                String::new()
            } else {
                format!(", --envs {}", old.envs.join(","))
            }
        );
    }
    if a.report_partial {
        anyhow::ensure!(
            file.exists() && m.path().exists(),
            "{} holds no paper suite yet (no {SETTINGS_FILE} and manifest.jsonl); start one with `mad experiment paper --out {}`",
            a.out.display(),
            a.out.display()
        );
        let old: Manifest<Task> = Manifest::read(&m.path())?;
        anyhow::ensure!(
            old.runs == m.runs,
            "{} holds the manifest of another experiment",
            m.path().display()
        );
        return crate::paper_report::write_report(&m, &settings, Coverage::FinishedSeeds);
    }
    mad::io::create_dir(&a.out)?;
    mad::io::write_json(&file, &settings)?;
    if let Err(e) = start(&m, a.jobs, a.no_run) {
        if e.downcast_ref::<crate::interrupt::Stopped>().is_some() {
            eprintln!(
                "a report on the seeds finished so far: `mad experiment paper --out {}{}{} --report-partial`",
                a.out.display(),
                a.seeds.map(|n| format!(" --seeds {n}")).unwrap_or_default(),
                if a.quick { " --quick" } else { "" }
            );
        }
        return Err(e);
    }
    if !a.no_run {
        crate::paper_report::write_report(&m, &settings, Coverage::Full)?;
        println!(
            "the suite took {} on this machine (this invocation)",
            crate::progress::hms(t0.elapsed().as_secs_f64())
        );
    }
    Ok(())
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
    let calibration = Calibration::from_states(m, &states);
    println!("plan: {} ({} runs)", path.display(), m.len());
    for (k, (first, last)) in m.stages().into_iter().enumerate() {
        let runs = &m.runs[first..=last];
        let secs: f64 = runs.iter().map(|r| calibration.secs(&r.task)).sum();
        let done = finished[first..=last].iter().filter(|&&f| f).count();
        println!(
            "  stage {k}: runs {first}-{last} ({} runs, {done} finished), about {} of run time, e.g. {}",
            runs.len(),
            crate::progress::hms(secs),
            mad_experiment::Job::label(&runs[0].task)
        );
    }
    if calibration.is_measured() {
        println!(
            "estimates scaled by the finished runs' measured times: {}",
            calibration.summary()
        );
    } else {
        println!("estimates from {}", mad_experiment::task::THROUGHPUT_SOURCE);
    }
    println!(
        "estimated wall time left on {jobs} jobs: {}",
        crate::progress::hms(estimate_wall_secs(m, &finished, jobs, &calibration))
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
    let rows = mad_experiment::execute::aggregate(m)?;
    println!("aggregated {} finished runs", rows.len());
    Ok(())
}
