//! `mad agent ...`: train the learning agents (DDQN, DDPG, with or without MAD reward
//! shaping) and plot their return curves.

use crate::figure::{render_figure, Figure};
use crate::named_arg::named;
use crate::progress;
use anyhow::Context;
use clap::{Args, Subcommand};
use mad::agents::episodes::{best_moving_average, recent_return, EpisodeRow};
use mad::agents::shaping::{ShapingConfig, TerminalPotential};
use mad::agents::{ddpg, ddqn, Algo, Bootstrap, Progress, TrainSummary};
use mad::data::replay::PrioritizedReplayConfig;
use mad::settings::Overrides;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

#[derive(Debug, Subcommand)]
pub enum AgentCommand {
    /// Train DDQN or DDPG on an env (optionally with MAD reward shaping).
    Train(TrainArgs),
    /// Plot return curves of finished runs, averaged over seeds (the paper's Fig. 3).
    Plot(PlotArgs),
}

#[derive(Debug, Args)]
pub struct AgentSettings {
    /// Learning algorithm.
    #[arg(long, value_parser = named::<Algo>(), default_value = "ddqn")]
    pub algo: Algo,
    /// A JSON file whose fields override the paper's settings (see `config.json` of any run).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Shape the reward with the MAD embedding in this directory (DDQN-PR / DDPG-PR).
    #[arg(long, value_name = "PHI_DIR")]
    pub shaping: Option<PathBuf>,
    /// Shaping goal as comma-separated observation values (repeat for a goal set; default:
    /// the env's own goal).
    #[arg(long, value_name = "x,y,...", requires = "shaping")]
    pub goal: Vec<String>,
    /// Φ after a termination (default: the config's shaping terminal, else zero).
    #[arg(long, value_parser = named::<TerminalPotential>(), requires = "shaping")]
    pub shaping_terminal: Option<TerminalPotential>,
    /// Which episode ends bootstrap.
    #[arg(long, value_parser = named::<Bootstrap>())]
    pub bootstrap: Option<Bootstrap>,
    /// Use proportional prioritized replay (α 0.6, β 0.4) instead of uniform.
    #[arg(long)]
    pub prioritized: bool,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Environment id (see `mad envs`).
    #[arg(long)]
    pub env: String,
    /// Env steps to train for (default: the config's `schedule.steps`, else 200 000).
    #[arg(long)]
    pub env_steps: Option<usize>,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The run directory to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Checkpoint at the first episode end after every this many env steps (0: never).
    #[arg(long)]
    pub checkpoint_every: Option<usize>,
    #[command(flatten)]
    pub settings: AgentSettings,
    #[command(flatten)]
    pub existing: crate::run_args::ExistingArgs,
}

#[derive(Debug, Args)]
pub struct PlotArgs {
    /// A curve: `LABEL=DIR[,DIR...]`, the runs (seeds) to average; repeat for more curves.
    #[arg(long = "run", required = true, value_name = "LABEL=DIRS")]
    pub runs: Vec<String>,
    /// Episodes in the moving average.
    #[arg(long, default_value_t = 20)]
    pub window: usize,
    /// Output `.png` or `.svg`.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
    /// Title.
    #[arg(long)]
    pub title: Option<String>,
}

pub fn run(cmd: &AgentCommand) -> anyhow::Result<()> {
    match cmd {
        AgentCommand::Train(args) => train_cmd(args),
        AgentCommand::Plot(args) => plot_cmd(args),
    }
}

/// An agent's settings, resolved from the paper's, a config file and flags.
pub enum AgentConfig {
    /// DDQN.
    Ddqn(ddqn::DdqnConfig),
    /// DDPG.
    Ddpg(ddpg::DdpgConfig),
}

fn parse_goal(s: &str) -> anyhow::Result<Vec<f32>> {
    s.split(',')
        .map(|v| {
            let x: f32 = v
                .trim()
                .parse()
                .with_context(|| format!("--goal {s:?}: {v:?} is not a number"))?;
            anyhow::ensure!(x.is_finite(), "--goal {s:?}: {v:?} is not finite");
            Ok(x)
        })
        .collect()
}

/// The paper's env steps when neither a flag nor the config file sets them.
pub const DEFAULT_ENV_STEPS: usize = 200_000;

impl AgentSettings {
    /// The paper's settings, overridden by the config file, then by the flags the user
    /// typed (`env_steps`, `checkpoint_every` and the shaping flags: `None` where not
    /// typed). A validation error names the flag that set the setting, or the setting and
    /// the config file.
    pub fn resolve(
        &self,
        env_steps: Option<usize>,
        checkpoint_every: Option<usize>,
    ) -> anyhow::Result<AgentConfig> {
        let goals = self
            .goal
            .iter()
            .map(|g| parse_goal(g))
            .collect::<anyhow::Result<Vec<_>>>()?;
        if let Some(phi) = &self.shaping {
            anyhow::ensure!(
                phi.to_str().is_some(),
                "--shaping {}: the path is not valid UTF-8; a run records it in config.json, so rename the directory",
                phi.display()
            );
        }
        // `--shaping PHI` sets the whole shaping: φ, the goals typed (none: the env's own)
        // and the terminal rule typed; without `--shaping-terminal` a config's rule stays.
        let shaping = self.shaping.as_ref().map(|phi| {
            let mut shaping = serde_json::json!({"kind": "mad", "phi": phi, "goals": goals});
            if let Some(t) = self.shaping_terminal {
                shaping["terminal"] = serde_json::json!(t);
            }
            shaping
        });
        let overrides = Overrides::none()
            .file(self.config.as_deref())?
            .set("schedule.steps", env_steps, |n| format!("--env-steps {n}"))?
            .set(
                "schedule.checkpoint_every",
                checkpoint_every.map(|c| (c > 0).then_some(c)),
                |c| format!("--checkpoint-every {}", c.unwrap_or(0)),
            )?
            .set("shaping", shaping, |_| {
                format!(
                    "--shaping {}",
                    self.shaping.as_deref().unwrap_or(Path::new("")).display()
                )
            })?
            .set("bootstrap", self.bootstrap, |b| format!("--bootstrap {b}"))?
            .set(
                "replay.prioritized",
                self.prioritized.then_some(PrioritizedReplayConfig {
                    alpha: 0.6,
                    beta: 0.4,
                    epsilon: 1e-6,
                }),
                |_| "--prioritized".to_string(),
            )?;
        Ok(match self.algo {
            Algo::Ddqn => {
                AgentConfig::Ddqn(ddqn::DdqnConfig::resolve(DEFAULT_ENV_STEPS, &overrides)?)
            }
            Algo::Ddpg => {
                AgentConfig::Ddpg(ddpg::DdpgConfig::resolve(DEFAULT_ENV_STEPS, &overrides)?)
            }
        })
    }
}

/// The last `n` episodes' mean env return, of a run with at least one episode.
fn mean_of_last(rows: &[EpisodeRow], n: usize) -> f64 {
    recent_return(rows, n).expect("a finished run with episodes")
}

pub fn train_cmd(args: &TrainArgs) -> anyhow::Result<()> {
    let config = args
        .settings
        .resolve(args.env_steps, args.checkpoint_every)?;
    let env_steps = match &config {
        AgentConfig::Ddqn(c) => c.schedule.steps,
        AgentConfig::Ddpg(c) => c.schedule.steps,
    };
    let mut env = crate::envs_cmd::make_env(&args.env, None)?;
    let goals = match &config {
        AgentConfig::Ddqn(c) => c.shaping.as_ref(),
        AgentConfig::Ddpg(c) => c.shaping.as_ref(),
    };
    if let Some(ShapingConfig::Mad { goals, .. }) = goals {
        let what = match &args.settings.config {
            Some(path) if args.settings.goal.is_empty() => {
                format!("shaping.goals (in {})", path.display())
            }
            _ => "--goal".into(),
        };
        for goal in goals {
            crate::envs_cmd::check_observation(
                &mad_envs::Env::spec(&env).observation_space,
                goal,
                &what,
            )?;
        }
    }
    let run = args.existing.open(&args.out)?;
    let pb = progress::bar(env_steps as u64, "env steps");
    let on_progress = |p: Progress| {
        let ret = p.recent_return.map_or("-".into(), |r| format!("{r:.1}"));
        pb.set_message(format!(
            "{} episodes, return(20) {ret}, exploration {:.3}",
            p.episodes, p.exploration
        ));
        pb.set_position(p.step as u64);
    };
    let start = std::time::Instant::now();
    let (name, summary): (&str, TrainSummary) = match &config {
        AgentConfig::Ddqn(c) => (
            if c.shaping.is_some() {
                "DDQN-PR"
            } else {
                "DDQN"
            },
            ddqn::train(&mut env, c, args.seed, run, on_progress)?,
        ),
        AgentConfig::Ddpg(c) => (
            if c.shaping.is_some() {
                "DDPG-PR"
            } else {
                "DDPG"
            },
            ddpg::train(&mut env, c, args.seed, run, on_progress)?,
        ),
    };
    pb.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    let rows = &summary.episodes;
    let curve = Curves {
        title: format!("{name} on {}, seed {}", args.env, args.seed),
        window: 20,
        curves: vec![Curve::of_runs(name, std::slice::from_ref(rows), 20)],
    };
    render_figure(&args.out.join("returns.png"), (900, 520), &curve)?;
    render_figure(&args.out.join("returns.svg"), (900, 520), &curve)?;
    let done = env_steps - summary.resumed_from;
    println!(
        "{name} on {} (seed {}): {} env steps{} in {secs:.1} s ({:.0} env steps/s), {} episodes, {} updates",
        args.env,
        args.seed,
        env_steps,
        if summary.resumed_from > 0 {
            format!(" (resumed at {})", summary.resumed_from)
        } else {
            String::new()
        },
        done as f64 / secs,
        rows.len(),
        summary.updates
    );
    if !rows.is_empty() {
        println!(
            "return: mean over all episodes {:.2}, last 100 {:.2}, best 20-episode moving average {} -> {}",
            mean_of_last(rows, rows.len()),
            mean_of_last(rows, 100),
            best_moving_average(rows, 20).map_or("-".into(), |v| format!("{v:.2}")),
            args.out.display()
        );
    }
    Ok(())
}

/// Read a finished run's `episodes.csv`.
pub fn read_episodes(dir: &Path) -> anyhow::Result<Vec<EpisodeRow>> {
    Ok(mad::agents::episodes::read_episodes(
        &dir.join("episodes.csv"),
    )?)
}

fn plot_cmd(args: &PlotArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.window >= 1, "--window must be at least 1");
    crate::run_args::refuse_existing_out(&args.out, args.overwrite)?;
    let mut curves = Vec::new();
    let mut summaries = Vec::new();
    for spec in &args.runs {
        let (label, dirs) = spec
            .split_once('=')
            .with_context(|| format!("--run {spec:?}: expected LABEL=DIR[,DIR...]"))?;
        // A curve averages seeds of one experiment: returns of different envs do not mix.
        let mut envs: Vec<(String, &str)> = Vec::new();
        for d in dirs.split(',') {
            let file = Path::new(d).join(mad::agents::SPEC_FILE);
            if file.exists() {
                let agent: mad::agents::AgentSpec = mad::io::read_json(&file)?;
                envs.push((agent.env_id, d));
            }
        }
        if let Some((first, first_dir)) = envs.first() {
            if let Some((other, other_dir)) = envs.iter().find(|(e, _)| e != first) {
                anyhow::bail!(
                    "--run {label}=...: the runs are of different envs ({first_dir} is {first}, {other_dir} is {other}); a curve averages runs of one env, so give each env its own --run"
                );
            }
        }
        let runs = dirs
            .split(',')
            .map(|d| read_episodes(Path::new(d)))
            .collect::<anyhow::Result<Vec<_>>>()?;
        anyhow::ensure!(
            runs.iter().all(|r| !r.is_empty()),
            "--run {spec:?}: a run has no finished episode"
        );
        summaries.push(summarize(label, &runs));
        curves.push(Curve::of_runs(label, &runs, args.window));
    }
    println!(
        "{:<16} {:>5} {:>26} {:>26}",
        "curve", "runs", "mean return, all episodes", "mean return, last 100"
    );
    for s in &summaries {
        println!("{s}");
    }
    let fig = Curves {
        title: args.title.clone().unwrap_or_else(|| "return".into()),
        window: args.window,
        curves,
    };
    render_figure(&args.out, (900, 520), &fig)?;
    println!("wrote {}", args.out.display());
    Ok(())
}

/// A curve's figures over its runs: mean ± std over seeds of each run's mean return over
/// all episodes (the paper's claim is learning speed) and over its last 100.
struct Summary {
    label: String,
    runs: usize,
    all: (f64, f64),
    last_100: (f64, f64),
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    (
        mean,
        (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt(),
    )
}

fn summarize(label: &str, runs: &[Vec<EpisodeRow>]) -> Summary {
    let all: Vec<f64> = runs.iter().map(|r| mean_of_last(r, r.len())).collect();
    let last: Vec<f64> = runs.iter().map(|r| mean_of_last(r, 100)).collect();
    Summary {
        label: label.into(),
        runs: runs.len(),
        all: mean_std(&all),
        last_100: mean_std(&last),
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let cell = |(m, s): (f64, f64)| format!("{m:.2} ± {s:.2}");
        write!(
            f,
            "{:<16} {:>5} {:>26} {:>26}",
            self.label,
            self.runs,
            cell(self.all),
            cell(self.last_100)
        )
    }
}

/// One labelled curve: the `window`-episode moving average of the env return against env
/// steps, averaged over runs on a common grid of steps (each run's value at a step is
/// that of its last finished episode).
pub struct Curve {
    label: String,
    points: Vec<(f64, f64)>,
    runs: usize,
}

impl Curve {
    pub fn of_runs(label: &str, runs: &[Vec<EpisodeRow>], window: usize) -> Curve {
        let smoothed: Vec<Vec<(usize, f64)>> = runs
            .iter()
            .map(|rows| {
                (0..rows.len())
                    .map(|i| {
                        let lo = (i + 1).saturating_sub(window);
                        let w = &rows[lo..=i];
                        (
                            rows[i].env_steps,
                            w.iter().map(|r| r.env_return).sum::<f64>() / w.len() as f64,
                        )
                    })
                    .collect()
            })
            .collect();
        // A run that finished no episode (a budget shorter than one) has no curve.
        let smoothed: Vec<Vec<(usize, f64)>> =
            smoothed.into_iter().filter(|s| !s.is_empty()).collect();
        if smoothed.is_empty() {
            return Curve {
                label: label.into(),
                points: Vec::new(),
                runs: runs.len(),
            };
        }
        let end = smoothed
            .iter()
            .filter_map(|s| s.last().map(|p| p.0))
            .min()
            .unwrap_or(0);
        let start = smoothed
            .iter()
            .filter_map(|s| s.first().map(|p| p.0))
            .max()
            .unwrap_or(0);
        let n = 200usize;
        let points = (0..=n)
            .map(|k| start + (end.saturating_sub(start)) * k / n)
            .map(|step| {
                let mean = smoothed
                    .iter()
                    .map(|s| {
                        let i = s.partition_point(|p| p.0 <= step).max(1) - 1;
                        s[i].1
                    })
                    .sum::<f64>()
                    / smoothed.len() as f64;
                (step as f64, mean)
            })
            .collect();
        Curve {
            label: label.into(),
            points,
            runs: runs.len(),
        }
    }
}

/// Return curves (Fig. 3's layout: env steps on x, moving-average return on y).
pub struct Curves {
    title: String,
    window: usize,
    curves: Vec<Curve>,
}

impl Figure for Curves {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let pts = || self.curves.iter().flat_map(|c| c.points.iter());
        let x1 = pts().map(|p| p.0).fold(1.0f64, f64::max);
        let (mut y0, mut y1) = (f64::MAX, f64::MIN);
        for p in pts() {
            y0 = y0.min(p.1);
            y1 = y1.max(p.1);
        }
        if y0 > y1 {
            (y0, y1) = (0.0, 1.0);
        }
        let pad = 0.05 * (y1 - y0).max(1e-3);
        let (plot, legend) = crate::figure::with_legend_column(area, 230);
        let mut chart = ChartBuilder::on(&plot)
            .caption(&self.title, ("sans-serif", 18))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..x1, (y0 - pad)..(y1 + pad))?;
        chart
            .configure_mesh()
            .x_desc("environment steps")
            .y_desc(format!(
                "return per episode ({}-episode moving average)",
                self.window
            ))
            .x_label_formatter(&|x| crate::figure::tick(*x))
            .y_label_formatter(&|y| crate::figure::tick(*y))
            .light_line_style(RGBColor(235, 235, 235))
            .label_style(("sans-serif", 13))
            .draw()?;
        let colors = crate::figure::PALETTE;
        let mut entries = Vec::new();
        for (i, c) in self.curves.iter().enumerate() {
            let color = colors[i % colors.len()];
            let label = if c.runs > 1 {
                format!("{} (mean of {} runs)", c.label, c.runs)
            } else {
                c.label.clone()
            };
            chart.draw_series(LineSeries::new(
                c.points.iter().copied(),
                color.stroke_width(2),
            ))?;
            entries.push((label, color));
        }
        crate::figure::draw_legend(&legend, &entries, None)?;
        Ok(())
    }
}
