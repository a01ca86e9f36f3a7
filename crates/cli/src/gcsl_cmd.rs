//! `mad gcsl train`: the offline baselines GCSL and GCSL-TVP on a dataset.

use crate::named_arg::named;
use crate::progress;
use clap::{Args, Subcommand};
use mad::agents::gcsl::{train, Acting, GcslConfig, Preset, Variant};
use mad::data::npz::read_npz;
use mad::settings::Overrides;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum GcslCommand {
    /// Train GCSL or GCSL-TVP by hindsight relabelling of a dataset.
    Train(TrainArgs),
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The dataset (`mad collect`).
    #[arg(long)]
    pub data: PathBuf,
    /// The model directory to write.
    #[arg(long)]
    pub out: PathBuf,
    /// GCSL or GCSL-TVP [default: gcsl, or the --config file's `variant`].
    #[arg(long, value_parser = named::<Variant>())]
    pub variant: Option<Variant>,
    /// Starting settings.
    #[arg(long, value_parser = named::<Preset>(), default_value = "paper")]
    pub preset: Preset,
    /// A JSON file whose fields override the preset's.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override the training steps.
    #[arg(long)]
    pub steps: Option<usize>,
    /// How the saved policy acts by default.
    #[arg(long, value_parser = named::<Acting>())]
    pub acting: Option<Acting>,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub existing: crate::run_args::ExistingArgs,
}

pub fn run(cmd: &GcslCommand) -> anyhow::Result<()> {
    let GcslCommand::Train(args) = cmd;
    let overrides = Overrides::none()
        .file(args.config.as_deref())?
        .set("schedule.steps", args.steps, |n| format!("--steps {n}"))?
        .set("variant", args.variant, |v| format!("--variant {v}"))?
        .set("acting", args.acting, |a| format!("--acting {a}"))?;
    let config = GcslConfig::resolve(args.preset, &overrides)?;
    let dataset = read_npz(&args.data)?;
    let run = args.existing.open(&args.out)?;
    let pb = progress::bar(config.schedule.steps as u64, "steps");
    let start = std::time::Instant::now();
    let summary = train(&dataset, &config, args.seed, run, |step, loss| {
        pb.set_message(format!("loss {loss:.4}"));
        pb.set_position(step as u64);
    })?;
    pb.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    let done = config.schedule.steps - summary.resumed_from;
    println!(
        "trained {} on {} for {} steps{} in {secs:.1} s ({:.0} steps/s); final loss {:.4} -> {}",
        match config.variant {
            Variant::Gcsl => "GCSL",
            Variant::Tvp => "GCSL-TVP",
        },
        dataset.meta.env_id,
        config.schedule.steps,
        if summary.resumed_from > 0 {
            format!(" (resumed at {})", summary.resumed_from)
        } else {
            String::new()
        },
        done as f64 / secs,
        summary.final_loss,
        args.out.display()
    );
    Ok(())
}
