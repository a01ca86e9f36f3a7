//! `mad bench ...`: benchmarks that print their figures.
//!
//! `mad bench envs` times single-thread env steps for every env; with `--gymnasium` it also
//! runs `bench/gymnasium_envs.py` (needs `pip install gymnasium`) in the same invocation and
//! prints the ratio, so both sides are measured on the same machine minutes apart.
//!
//! `mad bench plan` times one Plan-Dist decision and a goal-reaching evaluation; with
//! `--planner graph --data FILE` it times the graph's build on that dataset and a graph
//! decision beside Algorithm 1's on the same networks.
//!
//! `mad bench nn` times the paper's three network workloads (embedding step, dynamics
//! step, one Plan-Dist decision); with `--pytorch` it runs
//! `../shared/bench/pytorch_reference.py` (needs `pip install torch`) at each thread count
//! in the same invocation and prints the speed-ups.

use anyhow::Context;
use clap::{Args, Subcommand};
use mad::order_stats::median;
use mad::seed::{stream, Stream};
use mad_envs::{Env, EnvId, GoalEnv, SpaceSample};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Env steps per second, single thread, for every env.
    Envs(EnvBenchArgs),
    /// The nn engine on the paper's workloads (ms per step, GFLOP/s), optionally beside PyTorch.
    Nn(crate::bench_nn::NnBenchArgs),
    /// Dataset collection and loading: transitions/s and the loader's peak memory.
    Data(DataBenchArgs),
    /// One Plan-Dist decision, and 100 000 env steps of goal-reaching evaluation.
    Plan(PlanBenchArgs),
    /// Embedding training steps/s with the paper's preset, or other objectives (sampling included).
    Embed(EmbedBenchArgs),
    /// DDQN and DDPG training env steps/s with the paper's settings, optionally beside
    /// Stable-Baselines3 with the same networks and schedule.
    Agents(AgentBenchArgs),
}

#[derive(Debug, Args)]
pub struct AgentBenchArgs {
    /// Env steps to train each agent for (one gradient step per env step from the 100th).
    #[arg(long, default_value_t = 20_000)]
    steps: usize,
    /// DDQN's env.
    #[arg(long, default_value = "CartPole-v1")]
    dqn_env: String,
    /// DDPG's env.
    #[arg(long, default_value = "Pendulum-v1")]
    ddpg_env: String,
    /// Also run Stable-Baselines3's DQN and DDPG (python + stable-baselines3) and print ratios.
    #[arg(long)]
    sb3: bool,
    /// The Python interpreter with stable-baselines3.
    #[arg(long, default_value = "python3")]
    python: PathBuf,
    /// The Python side's script.
    #[arg(long, default_value = "bench/sb3_agents.py")]
    sb3_script: PathBuf,
}

#[derive(Debug, Args)]
pub struct EmbedBenchArgs {
    /// Training steps to time, per objective and round.
    #[arg(long, default_value_t = 1000)]
    steps: usize,
    /// Rounds: every round times each objective once, in turn, so a busy machine slows
    /// all of them alike; the medians and their ratio to the paper's are printed.
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Also time PyTorch's embedding step (network only, no sampling) at the same thread count.
    #[arg(long)]
    pytorch: bool,
    /// The objectives (and heads) to time, each on the same data and network; repeat the
    /// flag for several.
    #[arg(long = "objective", value_enum, default_values_t = [BenchObjective::Paper])]
    objectives: Vec<BenchObjective>,
}

/// What `mad bench embed` times.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchObjective {
    /// The paper preset: eq. (relaxed_pf), PER, L1.
    Paper,
    /// QRL's objective with the paper's L1 head.
    Qrl,
    /// QRL's objective with the IQE head (16 × 4 components).
    QrlIqe,
    /// QRL's objective with the MRN head.
    QrlMrn,
    /// QRL with 64 random Fourier features (σ = 0.1) before φ.
    QrlFourier,
    /// The TD objective: Bellman bounds through a target network, fits and a push.
    Td,
    /// The paper's trajectory bounds plus QRL's push (TD without bootstrapping).
    BoundsPush,
    /// The scale-invariant contrastive objective.
    Contrastive,
    /// `--preset best`: QRL on 64 Fourier features, 256 transitions per step.
    Best,
    /// `--preset maddist`: the MAD authors' 2025 MadDist, their 512-wide network.
    Maddist,
    /// `--preset td-maddist`: their TDMadDist, the same network and its target copy.
    TdMaddist,
}

impl BenchObjective {
    fn config(self) -> mad::embedding::EmbeddingConfig {
        use mad::embedding::objective::contrastive::ContrastiveConfig;
        use mad::embedding::objective::qrl::QrlConfig;
        use mad::embedding::objective::td::TdConfig;
        use mad::embedding::{Distance, EmbeddingConfig, InputEncoding, Objective, Preset};
        let paper = EmbeddingConfig::preset(Preset::Paper);
        let qrl = EmbeddingConfig {
            objective: Objective::Qrl(QrlConfig::default()),
            ..paper.clone()
        };
        match self {
            BenchObjective::Paper => paper,
            BenchObjective::Qrl => qrl,
            BenchObjective::QrlIqe => EmbeddingConfig {
                distance: Distance::iqe_default(),
                ..qrl
            },
            BenchObjective::QrlMrn => EmbeddingConfig {
                distance: Distance::mrn_default(),
                ..qrl
            },
            BenchObjective::QrlFourier => EmbeddingConfig {
                input_encoding: InputEncoding::Fourier {
                    features: 64,
                    scale: 0.1,
                },
                ..qrl
            },
            BenchObjective::Td => EmbeddingConfig {
                objective: Objective::Td(TdConfig::default()),
                ..paper
            },
            BenchObjective::BoundsPush => EmbeddingConfig {
                objective: Objective::Td(TdConfig::bounds_push()),
                ..paper
            },
            BenchObjective::Contrastive => EmbeddingConfig {
                objective: Objective::Contrastive(ContrastiveConfig::default()),
                ..paper
            },
            BenchObjective::Best => EmbeddingConfig::preset(Preset::Best),
            BenchObjective::Maddist => EmbeddingConfig::preset(Preset::MadDist),
            BenchObjective::TdMaddist => EmbeddingConfig::preset(Preset::TdMadDist),
        }
    }

    fn describe(self) -> &'static str {
        match self {
            BenchObjective::Paper => {
                "paper preset: 512 pairs, 2 → 128 → 128 → 64, PER over 2.0 M pairs, L1"
            }
            BenchObjective::Qrl => {
                "QRL: 512 transitions + 512 random pairs, 2 → 128 → 128 → 64, L1"
            }
            BenchObjective::QrlIqe => "QRL, IQE head (4 components of 16)",
            BenchObjective::QrlMrn => "QRL, MRN head (48 symmetric + 16 asymmetric)",
            BenchObjective::QrlFourier => "QRL, 64 Fourier features (128 → 128 → 128 → 64), L1",
            BenchObjective::Td => {
                "TD: 256 trajectory + 256 random pairs, 2 → 128 → 128 → 64 and its target copy, L1"
            }
            BenchObjective::BoundsPush => "bounds+push: 256 trajectory + 256 random pairs, L1",
            BenchObjective::Contrastive => {
                "contrastive: 256 trajectory + 256 random pairs, 2 → 128 → 128 → 64, L1"
            }
            BenchObjective::Best => {
                "--preset best: QRL, 256 transitions + 256 random pairs, 64 Fourier features (128 → 128 → 128 → 64), L1"
            }
            BenchObjective::Maddist => {
                "--preset maddist: 256 fit + 256 push + 1024 bound pairs, 2 → 512 → 512 → 256 → 128 → 512, d_simple, clip 5"
            }
            BenchObjective::TdMaddist => {
                "--preset td-maddist: 256 triplets + 256 random goals + 1024 bound pairs, the 512-wide φ and its target copy, d_simple"
            }
        }
    }
}

#[derive(Debug, Args)]
pub struct PlanBenchArgs {
    /// Environment (its observation width and action count shape the networks).
    #[arg(long, default_value = "GridWorld-v0")]
    env: String,
    /// Timed decisions (the median is reported).
    #[arg(long, default_value_t = 5000)]
    decisions: usize,
    /// Environment steps of the evaluation run.
    #[arg(long, default_value_t = 100_000)]
    env_steps: usize,
    /// The planner to time (the paper's by default).
    #[command(flatten)]
    planner: crate::plan_cmd::PlannerArgs,
}

#[derive(Debug, Args)]
pub struct DataBenchArgs {
    /// Environment to collect from.
    #[arg(long, default_value = "MountainCar-v0")]
    env: String,
    /// Transitions to collect (at least; whole episodes).
    #[arg(long, default_value_t = 1_000_000)]
    transitions: usize,
    /// Where to write the dataset (a file that must not exist yet; deleted afterwards).
    #[arg(long, default_value = "target/bench-data.npz")]
    out: PathBuf,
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
        BenchCommand::Data(args) => data(args),
        BenchCommand::Plan(args) => plan(args),
        BenchCommand::Embed(args) => embed(args),
        BenchCommand::Agents(args) => agents(args),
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

/// Collect, write, then load in a fresh `mad data info` process that reports its peak RSS.
fn data(args: &DataBenchArgs) -> anyhow::Result<()> {
    use mad::data::collect::{collect, CollectConfig};
    use mad::policy::RandomPolicy;
    let id: EnvId = args.env.parse()?;
    mad::limits::check_size(
        "transitions",
        args.transitions,
        mad::limits::MAX_DATASET_ROWS,
    )
    .map_err(|e| anyhow::anyhow!("invalid --transitions {}: {e}", args.transitions))?;
    // The file is the benchmark's own and is deleted afterwards: never one that was there.
    crate::run_args::refuse_existing_out(&args.out, false)?;
    let mut env = id.make()?;
    let limit = env.spec().max_episode_steps.unwrap_or(1000);
    let episodes = args.transitions.div_ceil(limit);
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let start = Instant::now();
    let config = CollectConfig {
        n_episodes: episodes,
        max_steps: None,
        seed: 0,
    };
    let dataset = collect(&mut env, &id.name(), &mut policy, config, |_, _| {})?;
    let collect_secs = start.elapsed().as_secs_f64();
    let start = Instant::now();
    mad::data::npz::write_npz(&args.out, &dataset)?;
    let write_secs = start.elapsed().as_secs_f64();
    let n = dataset.n_transitions();
    let raw = dataset.array_bytes();
    drop(dataset);
    let exe = std::env::current_exe().context("locating the mad binary")?;
    let start = Instant::now();
    let out = std::process::Command::new(exe)
        .args(["data", "info", "--json", "--report-peak-memory"])
        .arg(&args.out)
        .output()
        .context("running mad data info")?;
    let wall = start.elapsed().as_secs_f64();
    if !out.status.success() {
        anyhow::bail!(
            "mad data info failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let load_secs = report["load_seconds"].as_f64().unwrap_or(f64::NAN);
    let peak = report["peak_rss_bytes"].as_f64().unwrap_or(f64::NAN);
    let file_bytes = std::fs::metadata(&args.out)?.len();
    std::fs::remove_file(&args.out).ok();
    println!(
        "dataset: {id}, {n} transitions, {episodes} episodes, arrays {:.1} MB, file {:.1} MB",
        raw as f64 / 1e6,
        file_bytes as f64 / 1e6
    );
    println!(
        "collect      {:>12.0} transitions/s  ({collect_secs:.2} s, random policy, one thread)",
        n as f64 / collect_secs
    );
    println!(
        "write npz    {:>12.0} transitions/s  ({write_secs:.2} s)",
        n as f64 / write_secs
    );
    println!("load npz     {:>12.0} transitions/s  ({load_secs:.2} s read + validate; process {wall:.2} s)", n as f64 / load_secs);
    println!(
        "peak RSS of the loading process: {:.1} MB = {:.2}x the arrays as stored in the file, {:.2}x as held in memory (target: <= 2x)",
        peak / 1e6,
        peak / file_bytes as f64,
        peak / raw as f64
    );
    Ok(())
}

/// Plan-Dist with the paper's networks, freshly initialized ([`fresh_paper_models`]): the
/// cost of a decision does not depend on training.
fn plan(args: &PlanBenchArgs) -> anyhow::Result<()> {
    if args.planner.planner.needs_dataset() {
        return plan_graph(args);
    }
    use mad::eval::{run_episodes, Budget};
    use mad::planner::PlanDistPolicy;
    use mad::policy::{EpisodeStart, Policy};
    let id: EnvId = args.env.parse()?;
    mad::limits::check_size("decisions", args.decisions, mad::limits::MAX_EPISODES)
        .map_err(|e| anyhow::anyhow!("invalid --decisions {}: {e}", args.decisions))?;
    Budget::EnvSteps(args.env_steps)
        .validate()
        .map_err(|e| anyhow::anyhow!("invalid --env-steps {}: {e}", args.env_steps))?;
    let mut env = id.make()?;
    let (n_actions, embedding, dynamics) = fresh_paper_models(&id, env.spec())?;
    let config = args.planner.config(&dynamics.spec)?;
    let mut policy = PlanDistPolicy::new(config, embedding, dynamics)?;
    let mut env_rng = stream(0, Stream::Eval);
    let obs = env.reset(&mut env_rng);
    let goal = env.sample_goal(&mut env_rng);
    policy.start_episode(&EpisodeStart {
        goal: Some(&goal),
        max_steps: None,
    })?;
    let mut times = Vec::with_capacity(args.decisions);
    for i in 0..args.decisions + 500 {
        let t = Instant::now();
        std::hint::black_box(policy.act(&obs, &mut env_rng)?);
        if i >= 500 {
            times.push(t.elapsed().as_secs_f64());
        }
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    println!(
        "Plan-Dist decision on {id} ({}, one thread): median {:.1} µs, p90 {:.1} µs over {} decisions{}",
        crate::plan_cmd::describe(&config, n_actions),
        median * 1e6,
        times[times.len() * 9 / 10] * 1e6,
        times.len(),
        if args.planner.planner == mad::planner::PlannerPreset::Paper {
            " (target ≤ 100 µs)"
        } else {
            ""
        }
    );
    let t = Instant::now();
    let records = run_episodes(
        &mut env,
        &id,
        &mut policy,
        Budget::EnvSteps(args.env_steps),
        &mut env_rng,
        |_| {},
    )?;
    let secs = t.elapsed().as_secs_f64();
    let steps = records.last().map_or(0, |r| r.env_steps);
    println!(
        "goal-reaching evaluation: {steps} env steps ({} episodes) in {secs:.2} s ({:.0} steps/s)",
        records.len(),
        steps as f64 / secs
    );
    Ok(())
}

/// The graph planner (`--planner graph --data FILE`) with the paper's networks, freshly
/// initialized as in [`plan`]: the graph's build on the dataset (encoding the candidates,
/// farthest-point sampling, the edges), then the median decision (subgoal and Algorithm 1
/// toward it) beside Algorithm 1's alone on the same networks and states, each decision
/// from the dataset's next state toward one goal per 50 decisions (an episode's worth).
fn plan_graph(args: &PlanBenchArgs) -> anyhow::Result<()> {
    use mad::planner::PlanDistPolicy;
    use mad::policy::{EpisodeStart, Policy};
    let id: EnvId = args.env.parse()?;
    let (n_actions, embedding, dynamics) = fresh_paper_models(&id, id.make()?.spec())?;
    let config = args.planner.config(&dynamics.spec)?;
    let t = Instant::now();
    let data = args
        .planner
        .dataset(&config)?
        .context("the graph planner's dataset")?;
    let read_seconds = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut graph = PlanDistPolicy::with_dataset(
        config,
        embedding.clone(),
        dynamics.clone(),
        &data,
        &mut stream(0, Stream::Graph),
    )?;
    let build_seconds = t.elapsed().as_secs_f64();
    let stats = graph.graph_stats().expect("a graph config");
    println!(
        "graph build on {} ({} rows; read in {read_seconds:.2} s): {build_seconds:.3} s for {} candidates, {} waypoints, {} edges ({})",
        args.planner.data.as_deref().unwrap_or(std::path::Path::new("?")).display(),
        data.n_rows(),
        stats.build.candidates,
        stats.build.waypoints,
        stats.build.edges,
        crate::plan_cmd::describe(&config, n_actions),
    );
    let mut paper = PlanDistPolicy::new(
        mad::planner::PlannerConfig {
            graph: None,
            cem: None,
            ..config
        },
        embedding,
        dynamics,
    )?;
    // The same states and goals for both: dataset rows in a fixed stride.
    let stride = (data.n_rows() / (args.decisions + 500).max(1)).max(1);
    let state = |i: usize| data.observation((i * stride) % data.n_rows());
    let goal = |i: usize| data.observation((i * 7919 + 13) % data.n_rows());
    let time = |policy: &mut PlanDistPolicy| -> anyhow::Result<Vec<f64>> {
        let mut rng = stream(0, Stream::Eval);
        let mut times = Vec::with_capacity(args.decisions);
        for i in 0..args.decisions + 500 {
            if i % 50 == 0 {
                policy.start_episode(&EpisodeStart {
                    goal: Some(goal(i / 50)),
                    max_steps: None,
                })?;
            }
            let t = Instant::now();
            std::hint::black_box(policy.act(state(i), &mut rng)?);
            if i >= 500 {
                times.push(t.elapsed().as_secs_f64());
            }
        }
        times.sort_by(f64::total_cmp);
        Ok(times)
    };
    let with_graph = time(&mut graph)?;
    let alone = time(&mut paper)?;
    let at = |t: &[f64], q: f64| t[((t.len() as f64 * q) as usize).min(t.len() - 1)] * 1e6;
    println!(
        "graph decision on {id} (one thread): median {:.1} µs, p90 {:.1} µs over {} decisions; Algorithm 1 alone on the same states: median {:.1} µs, p90 {:.1} µs",
        at(&with_graph, 0.5),
        at(&with_graph, 0.9),
        with_graph.len(),
        at(&alone, 0.5),
        at(&alone, 0.9),
    );
    Ok(())
}

/// φ and ρ with the paper's networks (φ: obs → 128 → 128 → 64; ρ: 128-128 branches and a
/// 128-128 head) for the discrete actions of `spec`, freshly initialized from seed 0's init
/// stream, φ's weights first: a decision's cost does not depend on training. With the
/// number of actions.
fn fresh_paper_models(
    id: &EnvId,
    spec: &mad_envs::EnvSpec,
) -> anyhow::Result<(
    usize,
    mad::embedding::Embedding,
    mad::dynamics::LatentDynamics,
)> {
    use mad::dynamics::{DynamicsConfig, DynamicsPreset, DynamicsSpec, LatentDynamics};
    use mad::embedding::{Embedding, EmbeddingConfig, EmbeddingSpec, Preset};
    use mad::nn::{BranchNet, Mlp};
    let n_actions = match spec.action_space {
        mad_envs::Space::Discrete { n } => n,
        _ => anyhow::bail!("mad bench plan needs a discrete-action env"),
    };
    let obs_dim = spec.observation_space.flat_dim();
    let mut rng = stream(0, Stream::Init);
    let ecfg = EmbeddingConfig::preset(Preset::Paper);
    let espec = EmbeddingSpec {
        env_id: id.name(),
        obs_dim,
        network: ecfg.network(obs_dim),
        distance: ecfg.distance,
        input_mean: Vec::new(),
        input_std: Vec::new(),
        input_encoding: None,
        output_scale: None,
        steps: 0,
    };
    let phi = Mlp::<f32>::new(&espec.network, &mut rng);
    let dcfg = DynamicsConfig::preset(DynamicsPreset::Paper);
    let dspec = DynamicsSpec {
        env_id: id.name(),
        latent_dim: ecfg.embedding_dim,
        n_actions,
        action_bins: None,
        action_input: mad::dynamics::ActionInput::OneHot,
        network: dcfg.network(ecfg.embedding_dim, n_actions),
        output: dcfg.output,
        // A fresh ρ has no data: the preset's horizon is timed.
        steps_across: None,
        // Untrained networks: nothing recorded to compare.
        embedding: None,
    };
    let rho = BranchNet::<f32>::new(&dspec.network, &mut rng);
    Ok((
        n_actions,
        Embedding::new(espec, &phi),
        LatentDynamics::new(dspec, &rho),
    ))
}

/// Embedding training (the paper preset, and other objectives on request) on 100
/// random-policy GridWorld trajectories of 200 steps.
fn embed(args: &EmbedBenchArgs) -> anyhow::Result<()> {
    use mad::data::collect::{collect, CollectConfig};
    use mad::policy::RandomPolicy;
    let mut env = crate::envs_cmd::make_env("GridWorld-v0", Some(200))?;
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: 100,
        max_steps: None,
        seed: 0,
    };
    let data = collect(&mut env, "GridWorld-v0", &mut policy, config, |_, _| {})?;
    anyhow::ensure!(
        args.steps > 0 && args.rounds > 0,
        "--steps and --rounds must be at least 1"
    );
    // Seconds per step of every objective, round by round, the objectives alternating.
    let mut per_step: Vec<Vec<f64>> = vec![Vec::new(); args.objectives.len()];
    for _ in 0..args.rounds {
        for (k, &objective) in args.objectives.iter().enumerate() {
            let mut cfg = objective.config();
            cfg.schedule.steps = args.steps;
            cfg.schedule.threads = args.threads;
            cfg.schedule.checkpoint_every = None;
            let dir = std::env::temp_dir().join(format!("mad-bench-embed-{}", std::process::id()));
            std::fs::remove_dir_all(&dir).ok();
            let t = Instant::now();
            mad::embedding::train::train(&data, &cfg, 0, mad::run::RunDir::fresh(&dir)?, |_| {})?;
            per_step[k].push(t.elapsed().as_secs_f64() / args.steps as f64);
            std::fs::remove_dir_all(&dir).ok();
        }
    }
    let medians: Vec<f64> = per_step.iter().map(|v| median(v)).collect();
    let paper = args
        .objectives
        .iter()
        .position(|&o| o == BenchObjective::Paper)
        .map(|k| medians[k]);
    let ms = paper.map_or(f64::NAN, |p| p * 1e3);
    for (&objective, &secs) in args.objectives.iter().zip(&medians) {
        let step_ms = secs * 1e3;
        let ratio = match paper {
            Some(p) if objective != BenchObjective::Paper => {
                format!("; {:.2}x the paper preset's time per step", secs / p)
            }
            _ => String::new(),
        };
        println!(
            "embedding training ({}), {} threads: {:.0} steps/s, {step_ms:.3} ms/step with sampling and the objective's updates (median of {} rounds); 100 000 steps ≈ {:.0} s{ratio}",
            objective.describe(),
            args.threads,
            1.0 / secs,
            args.rounds,
            secs * 1e5
        );
    }
    if args.pytorch {
        anyhow::ensure!(
            ms.is_finite(),
            "--pytorch compares with the paper objective: add --objective paper"
        );
        let nn_args = crate::bench_nn::NnBenchArgs::for_reference(args.threads, 2);
        let torch = crate::bench_nn::pytorch(&nn_args, args.threads)?;
        println!(
            "PyTorch embedding step (network only, k = 2, no sampling), {} threads: {:.3} ms/step -> {:.2}x",
            args.threads,
            torch[0] * 1e3,
            torch[0] * 1e3 / ms
        );
    }
    Ok(())
}

fn agents(args: &AgentBenchArgs) -> anyhow::Result<()> {
    use mad::agents::{ddpg, ddqn};
    use mad::run::RunDir;
    anyhow::ensure!(
        args.steps > 100,
        "--steps must exceed the 100 steps before learning starts"
    );
    let tmp = std::env::temp_dir().join(format!("mad-bench-agents-{}", std::process::id()));
    let time = |f: &mut dyn FnMut(RunDir) -> mad::Result<mad::agents::TrainSummary>,
                name: &str|
     -> anyhow::Result<f64> {
        let dir = tmp.join(name);
        let start = Instant::now();
        f(RunDir::open(&dir, mad::run::Existing::Overwrite)?)?;
        let secs = start.elapsed().as_secs_f64();
        std::fs::remove_dir_all(&dir).ok();
        Ok(args.steps as f64 / secs)
    };
    let mut dqn_config = ddqn::DdqnConfig::paper(args.steps);
    dqn_config.schedule.checkpoint_every = None;
    let mut dqn_env = crate::envs_cmd::make_env(&args.dqn_env, None)?;
    let ours_dqn = time(
        &mut |run| ddqn::train(&mut dqn_env, &dqn_config, 0, run, |_| {}),
        "ddqn",
    )?;
    let mut ddpg_config = ddpg::DdpgConfig::paper(args.steps);
    ddpg_config.schedule.checkpoint_every = None;
    let mut ddpg_env = crate::envs_cmd::make_env(&args.ddpg_env, None)?;
    let ours_ddpg = time(
        &mut |run| ddpg::train(&mut ddpg_env, &ddpg_config, 0, run, |_| {}),
        "ddpg",
    )?;
    std::fs::remove_dir_all(&tmp).ok();
    let sb3 = if args.sb3 {
        let out = std::process::Command::new(&args.python)
            .arg(&args.sb3_script)
            .args(["--steps", &args.steps.to_string()])
            .args(["--dqn-env", &args.dqn_env, "--ddpg-env", &args.ddpg_env])
            .output()
            .with_context(|| {
                format!(
                    "running {} {}",
                    args.python.display(),
                    args.sb3_script.display()
                )
            })?;
        if !out.status.success() {
            anyhow::bail!(
                "the Stable-Baselines3 side failed (is it installed? `pip install torch gymnasium stable-baselines3`, or pass --python):\n{}",
                String::from_utf8_lossy(&out.stderr).trim()
            );
        }
        let v: serde_json::Value =
            serde_json::from_slice(&out.stdout).context("parsing the Python side's JSON")?;
        Some(v)
    } else {
        None
    };
    println!(
        "training env steps/s, one thread, {} steps, batch 100, one gradient step per env step",
        args.steps
    );
    print!("{:<24} {:>12}", "agent", "mad");
    if sb3.is_some() {
        print!(" {:>12} {:>8}", "sb3", "ratio");
    }
    println!();
    for (name, env, ours, key) in [
        ("DDQN", &args.dqn_env, ours_dqn, "dqn"),
        ("DDPG", &args.ddpg_env, ours_ddpg, "ddpg"),
    ] {
        print!("{:<24} {ours:>12.0}", format!("{name} {env}"));
        if let Some(v) = &sb3 {
            let theirs = v[key]
                .as_f64()
                .context("the Python side's JSON lacks a rate")?;
            print!(" {theirs:>12.0} {:>7.1}x", ours / theirs);
        }
        println!();
    }
    if let Some(v) = &sb3 {
        println!("reference: {}", v["versions"]);
    }
    Ok(())
}
