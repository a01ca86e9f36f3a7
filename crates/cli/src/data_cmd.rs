//! `mad collect`, `mad data info` and `mad data import`: making, inspecting and bringing in
//! offline datasets.

use crate::progress;
use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use mad::agents::ddpg::DdpgConfig;
use mad::agents::ddqn::DdqnConfig;
use mad::agents::{Behaviour, CollectorConfig, CollectorKind};
use mad::data::collect::{collect_after_warmup, CollectConfig};
use mad::data::npz::{import_ogbench, read_npz, write_npz};
use mad::data::stats::{stats, DatasetStats};
use mad::data::Dataset;
use mad::policy::Policy;
use mad_envs::{Env, EnvId, GoalEnv};
use std::path::{Path, PathBuf};

/// Policies `mad collect` can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CollectPolicy {
    /// Uniform random actions.
    Random,
    /// A DDQN agent, recorded while it learns (the paper's classic-control datasets).
    Ddqn,
    /// A DDPG agent, recorded while it learns (the paper's Pendulum dataset).
    Ddpg,
}

/// Collector protocols `mad collect` runs a learning agent under.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CollectorChoice {
    /// Ours: the paper's Table 2 agent, one update per step after the authors' warm-up.
    Paper,
    /// The authors' own collectors as they ran them (machin 0.4.2's DQN with prioritized
    /// replay or DDPG, a burst of updates after each episode, 16-16 ReLU networks).
    Authors,
}

impl From<CollectorChoice> for CollectorKind {
    fn from(c: CollectorChoice) -> Self {
        match c {
            CollectorChoice::Paper => CollectorKind::Paper,
            CollectorChoice::Authors => CollectorKind::Authors,
        }
    }
}

#[derive(Debug, Args)]
pub struct CollectArgs {
    /// Environment id (see `mad envs`), or `grid:PATH`.
    #[arg(long)]
    pub env: String,
    /// The behaviour policy.
    #[arg(long, value_enum, default_value_t = CollectPolicy::Random)]
    pub policy: CollectPolicy,
    /// Learning agents: whose collector runs them. `authors` caps episodes at 201 steps
    /// (their loop's) unless --max-steps is given.
    #[arg(long, value_enum, default_value_t = CollectorChoice::Paper)]
    pub collector: CollectorChoice,
    /// Number of episodes (trajectories).
    #[arg(long)]
    pub episodes: usize,
    /// Episode length limit, replacing the env's registered time limit.
    #[arg(long)]
    pub max_steps: Option<usize>,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Discretize a Box action space into this many values per dimension (what planning
    /// on Pendulum or Sawyer needs: 5 per axis for Sawyer, as the authors ran it).
    #[arg(long)]
    pub discretize: Option<usize>,
    /// Learning agents: episodes played (and stored) before recording starts. Default:
    /// 40 (Acrobot-v1: 200); `--collector authors`: DQN 40, DDPG 100 (its agents start
    /// learning after their own 40 or 100 whatever this is).
    #[arg(long)]
    pub warmup_episodes: Option<usize>,
    /// Learning agents on MountainCar-v0: learn from r + SCALE·ΔE, the car's energy
    /// (default 100; 0 turns it off). `--collector authors` learns from SCALE·ΔE alone, as
    /// the authors did, on MountainCar-v0 and on Acrobot-v1 (where they ran the same
    /// collector: the formula on cos θ₁, sin θ₁). The dataset keeps the env's reward.
    #[arg(long, value_name = "SCALE")]
    pub energy_shaping: Option<f64>,
    /// Learning agents: a JSON file overriding the agent's settings (the paper's, or the
    /// authors' collector's with `--collector authors`).
    #[arg(long)]
    pub agent_config: Option<PathBuf>,
    /// Output `.npz` file (written atomically).
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// Print a dataset's statistics (the paper's Table 1 columns).
    Info(InfoArgs),
    /// Convert a public dataset into mad's format.
    Import(ImportArgs),
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The dataset (`.npz` written by `mad collect` or `mad data import`).
    pub file: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also print this process's peak resident memory (for `mad bench data`).
    #[arg(long, hide = true)]
    pub report_peak_memory: bool,
}

/// Public layouts `mad data import` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ImportFormat {
    /// OGBench's `.npz`: observations, actions, terminals (+ rewards, timeouts if present).
    Ogbench,
}

#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The source file.
    pub input: PathBuf,
    /// Its layout.
    #[arg(long, value_enum, default_value_t = ImportFormat::Ogbench)]
    pub format: ImportFormat,
    /// The environment the data was recorded in (its spaces validate the arrays).
    #[arg(long)]
    pub env: String,
    /// Output `.npz` in mad's format.
    #[arg(long)]
    pub out: PathBuf,
}

/// The behaviour policy of a collection, with the learning agents' settings.
#[derive(Debug, Clone)]
pub struct Collector {
    /// Which policy.
    pub policy: CollectPolicy,
    /// Warm-up episodes (default: the authors' collector's).
    pub warmup_episodes: Option<usize>,
    /// MountainCar energy-shaping scale (default: the authors' 100 there; 0 is off).
    pub energy_shaping: Option<f64>,
    /// Overrides of the agent's paper settings.
    pub agent_config: Option<PathBuf>,
}

impl Collector {
    /// The library's [`CollectorConfig`] of protocol `kind`, with `--agent-config` read
    /// here over the agent's preset for that protocol.
    pub fn config(&self, kind: CollectorKind) -> anyhow::Result<CollectorConfig> {
        let agent_config = self.agent_config.as_deref();
        // A learning agent learns for as long as it collects: its step budget is unbounded.
        let (ddqn, ddpg) = match kind {
            CollectorKind::Paper => (DdqnConfig::paper(usize::MAX), DdpgConfig::paper(usize::MAX)),
            CollectorKind::Authors => (
                DdqnConfig::authors_collector(),
                DdpgConfig::authors_collector(),
            ),
        };
        let behaviour = match self.policy {
            CollectPolicy::Random => Behaviour::Random,
            CollectPolicy::Ddqn => {
                Behaviour::Ddqn(crate::config_file::with_overrides(&ddqn, agent_config)?)
            }
            CollectPolicy::Ddpg => {
                Behaviour::Ddpg(crate::config_file::with_overrides(&ddpg, agent_config)?)
            }
        };
        let config = match kind {
            CollectorKind::Paper => CollectorConfig::paper(behaviour),
            CollectorKind::Authors => CollectorConfig::authors(behaviour),
        };
        Ok(CollectorConfig {
            warmup_episodes: self.warmup_episodes,
            energy_shaping: self.energy_shaping,
            ..config
        })
    }

    /// The policy for `env` and the number of warm-up episodes to play before recording,
    /// under our collector ([`CollectorKind::Paper`]).
    pub fn make(
        &self,
        env: &dyn GoalEnv,
        env_id: &str,
        seed: u64,
    ) -> anyhow::Result<(Box<dyn Policy>, usize)> {
        Ok(self.config(CollectorKind::Paper)?.make(env, env_id, seed)?)
    }
}

pub fn collect_cmd(args: &CollectArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        anyhow::bail!("--episodes must be at least 1");
    }
    let id: EnvId = args.env.parse()?;
    if args.policy == CollectPolicy::Random && args.collector == CollectorChoice::Authors {
        anyhow::bail!(
            "--collector authors reproduces the authors' learning collectors; use it with \
             --policy ddqn or --policy ddpg (a random policy has no collector settings)"
        );
    }
    let kind = CollectorKind::from(args.collector);
    let collector = Collector {
        policy: args.policy,
        warmup_episodes: args.warmup_episodes,
        energy_shaping: args.energy_shaping,
        agent_config: args.agent_config.clone(),
    };
    let collector_config = collector.config(kind)?;
    let env = crate::envs_cmd::make_env(&args.env, args.max_steps)?;
    // The protocol's episode limit (the authors': at most 201 steps), unless --max-steps.
    let registered = env.spec().max_episode_steps;
    let env = match collector_config.episode_limit(registered) {
        Some(limit) if args.max_steps.is_none() && Some(limit) != registered => {
            mad_envs::TimeLimit::with_limit(env.into_inner(), limit)
        }
        _ => env,
    };
    let mut env: Box<dyn GoalEnv> = match args.discretize {
        Some(bins) => Box::new(mad_envs::Discretized::new(env, bins)?),
        None => Box::new(env),
    };
    if args.policy == CollectPolicy::Random {
        anyhow::ensure!(
            args.warmup_episodes.is_none()
                && args.energy_shaping.is_none()
                && args.agent_config.is_none(),
            "--warmup-episodes, --energy-shaping and --agent-config apply to learning agents (--policy ddqn or ddpg)"
        );
    }
    let (mut policy, warmup) = collector_config.make(&*env, &id.name(), args.seed)?;
    let pb = progress::bar(args.episodes as u64, "episodes");
    let start = std::time::Instant::now();
    let config = CollectConfig {
        n_episodes: args.episodes,
        max_steps: None,
        seed: args.seed,
    };
    let mut dataset = collect_after_warmup(
        &mut env,
        &id.name(),
        policy.as_mut(),
        config,
        warmup,
        |_, _| pb.inc(1),
    )?;
    if kind == CollectorKind::Authors {
        let provenance = &mut dataset.meta.provenance;
        provenance.collector = kind.dataset_collector(&provenance.collector);
        provenance.notes = format!(
            "{}; the authors' collector (their Utils.py on machin 0.4.2's defaults)",
            provenance.notes
        );
    }
    pb.finish_and_clear();
    let collect_secs = start.elapsed().as_secs_f64();
    write_npz(&args.out, &dataset)?;
    println!(
        "collected {} trajectories{}, {} transitions from {} in {collect_secs:.2} s ({:.0} transitions/s) -> {}",
        dataset.n_trajectories(),
        if warmup > 0 { format!(" (after {warmup} warm-up episodes)") } else { String::new() },
        dataset.n_transitions(),
        id,
        dataset.n_transitions() as f64 / collect_secs.max(1e-9),
        args.out.display()
    );
    Ok(())
}

fn load(path: &Path) -> anyhow::Result<Dataset> {
    let dataset = read_npz(path)?;
    let id: EnvId = dataset
        .meta
        .env_id
        .parse()
        .with_context(|| format!("{}: metadata names an unknown env", path.display()))?;
    Ok(dataset).and_then(|d| {
        // The observation width must still match the env's current space.
        let env = id.make()?;
        let want = env.spec().observation_space.flat_dim();
        if d.obs_dim() != want {
            anyhow::bail!(
                "{}: observations have width {} but {} observations have width {want}",
                path.display(),
                d.obs_dim(),
                id
            );
        }
        Ok(d)
    })
}

fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

pub fn info(args: &InfoArgs) -> anyhow::Result<()> {
    let start = std::time::Instant::now();
    let dataset = load(&args.file)?;
    let load_secs = start.elapsed().as_secs_f64();
    let id: EnvId = dataset.meta.env_id.parse()?;
    let cells = mad::data::stats::grid_free_cells(&id)?;
    let s = stats(&dataset, cells.as_deref());
    if args.json {
        let mut v = serde_json::to_value(&s)?;
        if args.report_peak_memory {
            v["load_seconds"] = load_secs.into();
            v["array_bytes"] = dataset.array_bytes().into();
            v["peak_rss_bytes"] = peak_rss_bytes().into();
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_stats(&s, &dataset);
    }
    Ok(())
}

fn print_stats(s: &DatasetStats, d: &Dataset) {
    println!("env                      {}", s.env_id);
    println!("collector                {}", d.meta.provenance.collector);
    println!("trajectories             {}", s.n_trajectories);
    println!("transitions              {}", s.n_transitions);
    println!("avg trajectory reward    {:.3}", s.mean_trajectory_reward);
    println!("max trajectory reward    {:.3}", s.max_trajectory_reward);
    println!(
        "avg / max / min length   {:.1} / {} / {}",
        s.mean_length, s.max_length, s.min_length
    );
    println!("terminated trajectories  {}", s.n_terminated);
    if let Some(c) = s.free_cells_visited {
        println!("free cells visited       {:.1}%", 100.0 * c);
    }
}

pub fn import(args: &ImportArgs) -> anyhow::Result<()> {
    let id: EnvId = args.env.parse()?;
    let env = id.make()?;
    let spec = env.spec();
    let dataset = match args.format {
        ImportFormat::Ogbench => import_ogbench(
            &args.input,
            &id.name(),
            spec.observation_space.clone(),
            spec.action_space.clone(),
        )?,
    };
    write_npz(&args.out, &dataset)?;
    println!(
        "imported {} trajectories, {} transitions -> {}",
        dataset.n_trajectories(),
        dataset.n_transitions(),
        args.out.display()
    );
    Ok(())
}

pub fn run(cmd: &DataCommand) -> anyhow::Result<()> {
    match cmd {
        DataCommand::Info(a) => info(a),
        DataCommand::Import(a) => import(a),
    }
}
