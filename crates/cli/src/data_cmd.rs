//! `mad collect`, `mad data info`, `mad data import` and `mad data replay`: making,
//! inspecting, bringing in and checking offline datasets.

use crate::named_arg::named;
use crate::progress;
use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use mad::agents::ddpg::DdpgConfig;
use mad::agents::ddqn::DdqnConfig;
use mad::agents::{Behaviour, CollectorConfig, CollectorKind};
use mad::chain::{self, CollectionConfig, Collector};
use mad::data::consistency::{self, ConsistencyConfig, ConsistencyReport, OutOfBoundsActions};
use mad::data::npz::{import_ogbench, read_npz, write_npz};
use mad::data::stats::{stats, DatasetStats};
use mad::data::Dataset;
use mad::settings::{self, Overrides};
use mad_envs::{Env, EnvId};
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct CollectArgs {
    /// Environment id (see `mad envs`), or `grid:PATH`.
    #[arg(long)]
    pub env: String,
    /// The behaviour policy.
    #[arg(long, value_parser = named::<Collector>(), default_value = "random")]
    pub policy: Collector,
    /// Learning agents: whose collector runs them. `authors` caps episodes at 201 steps
    /// (their loop's) unless --max-steps is given.
    #[arg(long, value_parser = named::<CollectorKind>(), default_value = "paper")]
    pub collector: CollectorKind,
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
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// Print a dataset's statistics (the paper's Table 1 columns).
    Info(InfoArgs),
    /// Convert a public dataset into mad's format.
    Import(ImportArgs),
    /// Replay every transition of a dataset in an env: does the env reproduce the data?
    Replay(ReplayArgs),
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

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The dataset (`.npz`).
    pub file: PathBuf,
    /// The env to replay in (see `mad envs`); default: the env the dataset names.
    #[arg(long)]
    pub env: Option<String>,
    /// A transition matches when every component of the env's next observation is within
    /// this of the recorded one (the default allows float32 rounding of the observations).
    #[arg(long, default_value_t = 1e-5)]
    pub tolerance: f64,
    /// Clip Box actions outside the env's action space before stepping (as Pendulum
    /// clips its torque) instead of refusing the file; the report counts them.
    #[arg(long)]
    pub clip_actions: bool,
    /// The recorded action components the env takes, comma-separated (e.g. `0,1,2` for
    /// the first three of four).
    #[arg(long, value_delimiter = ',', value_name = "I,J,..")]
    pub action_columns: Option<Vec<usize>>,
    /// Added to every recorded observation to move it into the env's frame,
    /// comma-separated, one value per component.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "X,Y,.."
    )]
    pub obs_offset: Option<Vec<f64>>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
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
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
}

impl CollectArgs {
    /// The collector these flags name: the policy under its protocol, `--agent-config`
    /// merged over the agent's preset for that protocol, the warm-up and shaping flags
    /// over the protocol's.
    pub fn collector(&self) -> anyhow::Result<CollectorConfig> {
        anyhow::ensure!(
            self.policy != Collector::Random || self.agent_config.is_none(),
            "--agent-config applies to learning agents (--policy ddqn or ddpg)"
        );
        let overrides = Overrides::none().file(self.agent_config.as_deref())?;
        // A learning agent learns for as long as it collects: its step budget is unbounded.
        let behaviour = match (self.policy, self.collector) {
            (Collector::Random, _) => Behaviour::Random,
            (Collector::Ddqn, CollectorKind::Paper) => Behaviour::Ddqn(settings::resolve(
                &DdqnConfig::paper(mad::limits::MAX_ENV_STEPS),
                &overrides,
                |c| c.validate(),
            )?),
            (Collector::Ddqn, CollectorKind::Authors) => Behaviour::Ddqn(settings::resolve(
                &DdqnConfig::authors_collector(),
                &overrides,
                |c| c.validate(),
            )?),
            (Collector::Ddpg, CollectorKind::Paper) => Behaviour::Ddpg(settings::resolve(
                &DdpgConfig::paper(mad::limits::MAX_ENV_STEPS),
                &overrides,
                |c| c.validate(),
            )?),
            (Collector::Ddpg, CollectorKind::Authors) => Behaviour::Ddpg(settings::resolve(
                &DdpgConfig::authors_collector(),
                &overrides,
                |c| c.validate(),
            )?),
        };
        Ok(CollectorConfig {
            behaviour,
            warmup_episodes: self.warmup_episodes,
            energy_shaping: self.energy_shaping,
            kind: self.collector,
        })
    }
}

pub fn collect_cmd(args: &CollectArgs) -> anyhow::Result<()> {
    let id: EnvId = args.env.parse()?;
    let config = CollectionConfig {
        collector: args.collector()?,
        n_episodes: args.episodes,
        max_steps: args.max_steps,
        discretize: args.discretize,
    };
    let sources = crate::run_args::SettingSources {
        flags: [
            Some(("n_episodes", format!("--episodes {}", args.episodes))),
            args.max_steps
                .map(|m| ("max_steps", format!("--max-steps {m}"))),
            args.warmup_episodes
                .map(|w| ("warmup_episodes", format!("--warmup-episodes {w}"))),
            args.energy_shaping
                .map(|e| ("energy_shaping", format!("--energy-shaping {e}"))),
            Some(("collector", format!("--collector {}", args.collector))),
        ]
        .into_iter()
        .flatten()
        .collect(),
        config: None,
    };
    sources.check(config.validate(&id))?;
    // After the arguments are checked, before anything is collected.
    crate::run_args::refuse_existing_out(&args.out, args.overwrite)?;
    let pb = progress::bar(args.episodes as u64, "episodes");
    let start = std::time::Instant::now();
    let collected = chain::collect(&id, &config, args.seed, |_, _| pb.inc(1))?;
    let (dataset, warmup) = (collected.dataset, collected.warmup_episodes);
    pb.finish_and_clear();
    let collect_secs = start.elapsed().as_secs_f64();
    crate::run_args::out_file_parent(&args.out)?;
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

/// Read a dataset; when its env is one mad registers, its observation width must still
/// match that env's space. Data of other envs (the authors' Reach and KeyDoorPos) carry
/// their spaces in their metadata, which the reader checks the arrays against.
fn load(path: &Path) -> anyhow::Result<Dataset> {
    let dataset = read_npz(path)?;
    if let Ok(id) = dataset.meta.env_id.parse::<EnvId>() {
        let env = id.make()?;
        let want = env.spec().observation_space.flat_dim();
        if dataset.obs_dim() != want {
            anyhow::bail!(
                "{}: observations have width {} but {} observations have width {want}",
                path.display(),
                dataset.obs_dim(),
                id
            );
        }
    }
    Ok(dataset)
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
    // A dataset of an env mad does not register (the authors' Reach and KeyDoorPos) has
    // every figure but coverage: those come from the file alone.
    let id = dataset.meta.env_id.parse::<EnvId>().ok();
    let cells = match &id {
        Some(id) => mad::data::stats::grid_free_cells(id)?,
        None => None,
    };
    let s = stats(&dataset, cells.as_deref());
    if args.json {
        let mut v = serde_json::to_value(&s)?;
        v["env_registered"] = id.is_some().into();
        if args.report_peak_memory {
            v["load_seconds"] = load_secs.into();
            v["array_bytes"] = dataset.array_bytes().into();
            v["peak_rss_bytes"] = peak_rss_bytes().into();
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_stats(&s, &dataset, id.is_some());
    }
    Ok(())
}

fn print_stats(s: &DatasetStats, d: &Dataset, env_registered: bool) {
    if env_registered {
        println!("env                      {}", s.env_id);
    } else {
        println!(
            "env                      {} (unknown: not an env of mad's; figures from the file alone)",
            s.env_id
        );
    }
    println!("collector                {}", d.meta.provenance.collector);
    println!("trajectories             {}", s.n_trajectories);
    println!("transitions              {}", s.n_transitions);
    println!("avg trajectory reward    {:.3}", s.mean_trajectory_reward);
    println!("max trajectory reward    {:.3}", s.max_trajectory_reward);
    println!(
        "avg / max / min length   {:.1} / {} / {}",
        s.mean_length, s.max_length, s.min_length
    );
    // The paper's Table 1 counts states (transitions + 1), not rewards.
    println!(
        "states avg / min / max   {:.2} / {} / {}   (Table 1's \"reward\" columns count these)",
        s.mean_states, s.min_states, s.max_states
    );
    println!("terminated trajectories  {}", s.n_terminated);
    println!("truncated trajectories   {}", s.n_truncated);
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
    // The env's spaces are what the rest of mad assumes of the data: an observation
    // outside the bounds (another version of the env, other units) would be planned and
    // evaluated as if it were one of the env's states.
    for row in 0..dataset.n_rows() {
        crate::envs_cmd::check_observation(
            &spec.observation_space,
            dataset.observation(row),
            &format!(
                "{}: observation row {row} (for --env {})",
                args.input.display(),
                id.name()
            ),
        )?;
    }
    crate::run_args::refuse_existing_out(&args.out, args.overwrite)?;
    crate::run_args::out_file_parent(&args.out)?;
    write_npz(&args.out, &dataset)?;
    println!(
        "imported {} trajectories, {} transitions -> {}",
        dataset.n_trajectories(),
        dataset.n_transitions(),
        args.out.display()
    );
    Ok(())
}

pub fn replay(args: &ReplayArgs) -> anyhow::Result<()> {
    let dataset = load(&args.file)?;
    let env_name = args.env.as_deref().unwrap_or(&dataset.meta.env_id);
    let id: EnvId = env_name.parse().with_context(|| match &args.env {
        Some(_) => "--env names no env of mad's".to_string(),
        None => format!(
            "{}: its env `{env_name}` is not one mad registers; name one to replay it in with --env",
            args.file.display()
        ),
    })?;
    let mut env = consistency::replay_env(&id, dataset.meta.action_bins)?;
    let action_space_is_box = matches!(env.spec().action_space, mad_envs::Space::Box { .. });
    let config = ConsistencyConfig {
        tolerance: args.tolerance,
        out_of_bounds: if args.clip_actions {
            OutOfBoundsActions::Clip
        } else {
            OutOfBoundsActions::Refuse
        },
        action_columns: args.action_columns.clone(),
        obs_offset: args.obs_offset.clone(),
    };
    let report = consistency::check(&dataset, &mut env, &config).map_err(|e| match e {
        // The library names its settings; the flags are this command's.
        mad::MadError::InvalidSetting { setting, reason } => {
            anyhow::anyhow!("--{}: {reason}", setting.replace('_', "-"))
        }
        // With a Box action space, refused input is an action outside it.
        e @ mad::MadError::InvalidInput { .. } if action_space_is_box && !args.clip_actions => {
            anyhow::Error::new(e).context(format!(
                "{}: pass --clip-actions to step actions clipped to the action space, as an env \
                 that clips its actions (Pendulum) does",
                args.file.display()
            ))
        }
        e => anyhow::Error::new(e).context(format!("replaying {}", args.file.display())),
    })?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

fn print_report(r: &ConsistencyReport) {
    println!(
        "env                      {} (dataset: {})",
        r.env_id, r.dataset_env_id
    );
    println!("transitions              {}", r.n_transitions);
    println!("replayed                 {}", r.n_replayed);
    if let Some(why) = &r.first_not_state {
        println!("not states of the env    {} (first: {why})", r.n_not_states);
    }
    let fraction = r.n_within_tolerance as f64 / r.n_replayed.max(1) as f64;
    println!(
        "within tolerance {:<8.1e}{} of {} ({:.2}%)",
        r.tolerance,
        r.n_within_tolerance,
        r.n_replayed,
        100.0 * fraction
    );
    if r.n_actions_clipped > 0 {
        println!("actions clipped          {}", r.n_actions_clipped);
    }
    if !r.dims.is_empty() {
        println!("one-step error per observation dimension, |env - data| (the data's mean |step| beside):");
        println!("  dim         max        mean         p99   mean step");
        for (d, e) in r.dims.iter().enumerate() {
            println!(
                "  {d:>3} {:>11.3e} {:>11.3e} {:>11.3e} {:>11.3e}",
                e.error.max, e.error.mean, e.error.p99, e.mean_step
            );
        }
    }
    if let Some(e) = r.reward_error {
        println!(
            "reward error             max {:.3e}, mean {:.3e}, p99 {:.3e}",
            e.max, e.mean, e.p99
        );
    }
    println!(
        "terminated in the data   {}; the env terminates {} of them, and {} other steps",
        r.ends.n_terminated, r.ends.n_env_terminated_there, r.ends.n_env_terminated_elsewhere
    );
}

pub fn run(cmd: &DataCommand) -> anyhow::Result<()> {
    match cmd {
        DataCommand::Info(a) => info(a),
        DataCommand::Import(a) => import(a),
        DataCommand::Replay(a) => replay(a),
    }
}
