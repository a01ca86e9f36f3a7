//! `mad embed ...`: train the MAD embedding, use it, and measure it against the true MAD.

use crate::named_arg::named;
use crate::progress;
use anyhow::Context;
use clap::{Args, Subcommand};
use mad::data::npy::{write_f32s, write_header, Dtype, NpyRows};
use mad::data::npz::read_npz;
use mad::embedding::eval::{evaluate_against, DistanceQuality, EvalReport};
use mad::embedding::train::train;
use mad::embedding::{Embedding, EmbeddingConfig, Preset};
use mad::seed::{stream, Stream};
use mad::settings::Overrides;
use mad_envs::EnvId;
use std::path::{Path, PathBuf};

#[derive(Debug, Subcommand)]
pub enum EmbedCommand {
    /// Train φ on a dataset (reward-free trajectories).
    Train(TrainArgs),
    /// Embed observations: float32 [n, obs_dim] → [n, d].
    Encode(EncodeArgs),
    /// The model's distance for pairs of states: float32 [n, 2, obs_dim] → [n].
    Distance(DistanceArgs),
    /// Compare the learned distance with the true MAD (exact on grid envs and KeyDoor,
    /// discretised on MountainCar-v0 over a dataset's states).
    Eval(EvalArgs),
    /// Plots: KeyDoor's 2-D embedding (Fig. 1) and a heatmap of d̂ to a goal.
    Plot(crate::plot::PlotArgs),
    /// Train several recipes (objective × head × encoding) on the same data and seed;
    /// one table and one figure of d̂ against the exact MAD.
    Ablate(crate::ablate_cmd::AblateArgs),
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The dataset (`mad collect` or `mad data import`).
    #[arg(long)]
    pub data: PathBuf,
    /// The model directory to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Starting settings.
    #[arg(long, value_parser = named::<Preset>(), default_value = "paper")]
    pub preset: Preset,
    /// A JSON file whose fields override the preset's (see `config.json` of any run).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub existing: crate::run_args::ExistingArgs,
    /// Override the number of training steps.
    #[arg(long)]
    pub steps: Option<usize>,
    /// Override the worker threads.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Only pairs with trajectory distance ≤ this.
    #[arg(long)]
    pub window: Option<usize>,
}

#[derive(Debug, Args)]
pub struct EncodeArgs {
    /// A model directory.
    #[arg(long)]
    pub model: PathBuf,
    /// float32 [n, obs_dim] observations (.npy).
    #[arg(long)]
    pub obs: PathBuf,
    /// Where to write float32 [n, d] embeddings (.npy).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, Args)]
pub struct DistanceArgs {
    /// A model directory.
    #[arg(long)]
    pub model: PathBuf,
    /// float32 [n, 2, obs_dim]: the two states of each pair (.npy).
    #[arg(long)]
    pub pairs: PathBuf,
    /// Where to write float32 [n] distances (.npy).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A model directory.
    #[arg(long)]
    pub model: PathBuf,
    /// The env to evaluate on (GridWorld-v0, GridWorld-v1, KeyDoor-v0, grid:PATH, or
    /// MountainCar-v0 with --data).
    #[arg(long)]
    pub env: String,
    /// The dataset whose states are compared (MountainCar-v0; finite envs compare all
    /// their states and ignore it).
    #[arg(long)]
    pub data: Option<PathBuf>,
    #[command(flatten)]
    pub truth: crate::run_args::TruthArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Seed for sampling source states on large maps.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// The preset, overridden by the config file's fields, then by flags.
pub fn resolve_config(args: &TrainArgs) -> anyhow::Result<EmbeddingConfig> {
    let overrides = Overrides::none()
        .file(args.config.as_deref())?
        .set("schedule.steps", args.steps, |n| format!("--steps {n}"))?
        .set("schedule.threads", args.threads, |n| {
            format!("--threads {n}")
        })?
        .set("window", args.window, |n| format!("--window {n}"))?;
    Ok(EmbeddingConfig::resolve(args.preset, &overrides)?)
}

pub fn train_cmd(args: &TrainArgs) -> anyhow::Result<()> {
    let config = resolve_config(args)?;
    let dataset = read_npz(&args.data)?;
    let run = args.existing.open(&args.out)?;
    let steps = config.schedule.steps;
    let pb = progress::bar(steps as u64, "steps");
    let start = std::time::Instant::now();
    let summary = train(&dataset, &config, args.seed, run, |p| {
        pb.set_message(format!("loss {:.4}", p.loss));
        pb.set_position(p.step as u64);
    })?;
    pb.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    let done = steps - summary.resumed_from;
    println!(
        "trained φ on {} ({} pairs{}) for {} steps{} in {secs:.1} s ({:.0} steps/s); final loss {:.4} -> {}",
        dataset.meta.env_id,
        summary.n_pairs,
        if summary.anchor_priorities { ", anchor priorities" } else { "" },
        steps,
        if summary.resumed_from > 0 { format!(" (resumed at {})", summary.resumed_from) } else { String::new() },
        done as f64 / secs,
        summary.final_loss,
        args.out.display()
    );
    Ok(())
}

/// The float array at `path`, read a block of rows at a time.
fn open_rows(path: &Path) -> anyhow::Result<NpyRows<std::io::BufReader<std::fs::File>>> {
    let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let len = f.metadata()?.len();
    NpyRows::open(std::io::BufReader::new(f), len)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// Rows of an input handled at once by `encode` and `distance`: memory stays a block's
/// size (input, φ's activations, output) however large the file.
const BLOCK_ROWS: usize = 1 << 16;

/// Write the float32 `.npy` array of `shape` at `path` atomically, its values produced a
/// block at a time by `fill` (called until it returns false).
fn write_npy_blocks(
    path: &Path,
    shape: &[usize],
    mut fill: impl FnMut(&mut Vec<f32>) -> anyhow::Result<bool>,
) -> anyhow::Result<()> {
    crate::run_args::out_file_parent(path)?;
    let mut out = mad::io::AtomicFile::create(path)?;
    write_header(out.writer(), shape, Dtype::F32).map_err(|e| out.io_error(e))?;
    let mut block = Vec::new();
    while fill(&mut block)? {
        write_f32s(out.writer(), &block).map_err(|e| out.io_error(e))?;
    }
    out.commit()?;
    Ok(())
}

pub fn encode_cmd(args: &EncodeArgs) -> anyhow::Result<()> {
    let mut emb = Embedding::load(&args.model)?;
    let mut rows = open_rows(&args.obs)?;
    let shape = rows.shape().to_vec();
    let w = emb.spec.obs_dim;
    if shape.len() != 2 || shape[1] != w {
        anyhow::bail!(
            "{}: shape {shape:?}, but the model ({} observations) needs [n, {w}]",
            args.obs.display(),
            emb.spec.env_id
        );
    }
    crate::run_args::refuse_existing_out(&args.out, args.overwrite)?;
    let dim = emb.spec.network.sizes.last().copied().unwrap_or(0);
    let (n, mut done) = (shape[0], 0);
    let mut obs = Vec::new();
    write_npy_blocks(&args.out, &[n, dim], |block| {
        let read = rows
            .next_block(BLOCK_ROWS, &mut obs)
            .map_err(|e| anyhow::anyhow!("{}: {e}", args.obs.display()))?;
        if read == 0 {
            return Ok(false);
        }
        let z = emb
            .encode(&obs)
            .with_context(|| format!("{} (rows from {done})", args.obs.display()))?;
        done += read;
        block.clear();
        block.extend_from_slice(z.as_slice());
        Ok(true)
    })?;
    println!(
        "encoded {n} observations -> {} ({n} x {dim})",
        args.out.display()
    );
    Ok(())
}

pub fn distance_cmd(args: &DistanceArgs) -> anyhow::Result<()> {
    let mut emb = Embedding::load(&args.model)?;
    let mut rows = open_rows(&args.pairs)?;
    let shape = rows.shape().to_vec();
    let w = emb.spec.obs_dim;
    if shape.len() != 3 || shape[1] != 2 || shape[2] != w {
        anyhow::bail!(
            "{}: shape {shape:?}, but pairs for this model ({} observations) need [n, 2, {w}]",
            args.pairs.display(),
            emb.spec.env_id
        );
    }
    crate::run_args::refuse_existing_out(&args.out, args.overwrite)?;
    let (n, mut done) = (shape[0], 0);
    let mut pairs = Vec::new();
    write_npy_blocks(&args.out, &[n], |block| {
        let read = rows
            .next_block(BLOCK_ROWS, &mut pairs)
            .map_err(|e| anyhow::anyhow!("{}: {e}", args.pairs.display()))?;
        if read == 0 {
            return Ok(false);
        }
        let z = emb.encode(&pairs).with_context(|| {
            format!(
                "{} (pairs from {done}; rows count both states)",
                args.pairs.display()
            )
        })?;
        block.clear();
        for i in 0..read {
            let d = emb.distance(z.row(2 * i), z.row(2 * i + 1));
            anyhow::ensure!(
                d.is_finite(),
                "{}: pair {} has a non-finite distance ({d})",
                args.pairs.display(),
                done + i
            );
            block.push(d);
        }
        done += read;
        Ok(true)
    })?;
    println!("{n} distances -> {}", args.out.display());
    Ok(())
}

fn print_quality(name: &str, q: &DistanceQuality) {
    println!(
        "{name:<10} spearman {:.3}  pearson {:.3}  ratio mean {:.3}  ratio CV {:.3}  MAE {:.2}",
        q.spearman, q.pearson, q.ratio_mean, q.ratio_cv, q.mean_abs_error
    );
}

pub fn print_report(r: &EvalReport) {
    if let Some(d) = &r.discretization {
        println!(
            "{}: discretised MAD over {}x{} cells, goal tolerance {} cells; {} of the dataset's {} cells compared",
            r.env_id,
            d.cells[0],
            d.cells[1],
            d.tolerance,
            r.n_states,
            r.data_cells.unwrap_or(r.n_states)
        );
    }
    println!(
        "{}: {} states, {} pairs{}{}",
        r.env_id,
        r.n_states,
        r.learned.n_pairs,
        if r.sampled_sources {
            " (sampled sources)"
        } else {
            ""
        },
        if r.directed {
            " (ordered, against the directed MAD)"
        } else {
            ""
        }
    );
    print_quality("learned", &r.learned);
    print_quality("manhattan", &r.manhattan);
    println!(
        "{:>12} {:>9} {:>10} {:>10} {:>9}",
        "true MAD", "pairs", "mean MAD", "mean d̂", "std d̂"
    );
    for b in &r.learned.bins {
        println!(
            "{:>5}..{:<5} {:>9} {:>10.2} {:>10.2} {:>9.2}",
            b.min_true, b.max_true, b.n_pairs, b.mean_true, b.mean_pred, b.std_pred
        );
    }
}

pub fn eval_cmd(args: &EvalArgs) -> anyhow::Result<()> {
    let mut emb = Embedding::load(&args.model)?;
    let env: EnvId = args.env.parse()?;
    let data = args.data.as_deref().map(read_npz).transpose()?;
    let reference = args.truth.reference(&env, data.as_ref(), args.seed)?;
    let report = evaluate_against(&mut emb, &reference, &mut stream(args.seed, Stream::Eval))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

pub fn run(cmd: &EmbedCommand) -> anyhow::Result<()> {
    match cmd {
        EmbedCommand::Train(a) => train_cmd(a),
        EmbedCommand::Encode(a) => encode_cmd(a),
        EmbedCommand::Distance(a) => distance_cmd(a),
        EmbedCommand::Eval(a) => eval_cmd(a),
        EmbedCommand::Plot(a) => crate::plot::run(a),
        EmbedCommand::Ablate(a) => crate::ablate_cmd::run(a),
    }
}
