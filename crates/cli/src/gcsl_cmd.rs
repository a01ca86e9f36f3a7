//! `mad gcsl train`: the offline baselines GCSL and GCSL-TVP on a dataset.

use crate::progress;
use clap::{Args, Subcommand, ValueEnum};
use mad::agents::gcsl::{train, Acting, GcslConfig, Preset, Variant};
use mad::data::npz::read_npz;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum GcslCommand {
    /// Train GCSL or GCSL-TVP by hindsight relabelling of a dataset.
    Train(TrainArgs),
}

/// Which baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum VariantArg {
    /// π(a | s, g).
    Gcsl,
    /// π(a | s, g, h), the time-varying policy.
    Tvp,
}

/// Named settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PresetArg {
    /// Table 2: 100 000 steps of 256.
    Paper,
    /// 3 000 steps.
    Quick,
}

/// How the trained policy acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ActingArg {
    /// Sample the softmax (the authors).
    Sample,
    /// The most likely action.
    Greedy,
}

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The dataset (`mad collect`).
    #[arg(long)]
    pub data: PathBuf,
    /// The model directory to write.
    #[arg(long)]
    pub out: PathBuf,
    /// GCSL or GCSL-TVP.
    #[arg(long, value_enum, default_value_t = VariantArg::Gcsl)]
    pub variant: VariantArg,
    /// Starting settings.
    #[arg(long, value_enum, default_value_t = PresetArg::Paper)]
    pub preset: PresetArg,
    /// A JSON file whose fields override the preset's.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override the training steps.
    #[arg(long)]
    pub steps: Option<usize>,
    /// How the saved policy acts by default.
    #[arg(long, value_enum)]
    pub acting: Option<ActingArg>,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[command(flatten)]
    pub existing: crate::run_args::ExistingArgs,
}

pub fn run(cmd: &GcslCommand) -> anyhow::Result<()> {
    let GcslCommand::Train(args) = cmd;
    let variant = match args.variant {
        VariantArg::Gcsl => Variant::Gcsl,
        VariantArg::Tvp => Variant::Tvp,
    };
    let preset = match args.preset {
        PresetArg::Paper => Preset::Paper,
        PresetArg::Quick => Preset::Quick,
    };
    let mut config = crate::config_file::with_overrides(
        &GcslConfig::preset(preset, variant),
        args.config.as_deref(),
    )?;
    if let Some(s) = args.steps {
        config.schedule.steps = s;
    }
    if let Some(a) = args.acting {
        config.acting = match a {
            ActingArg::Sample => Acting::Sample,
            ActingArg::Greedy => Acting::Greedy,
        };
    }
    let sources = crate::run_args::SettingSources {
        flags: args
            .steps
            .map(|n| ("schedule.steps", format!("--steps {n}")))
            .into_iter()
            .collect(),
        config: args.config.as_deref(),
    };
    sources.check(config.validate())?;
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
        match variant {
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
