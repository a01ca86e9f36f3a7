//! `mad embed ablate`: train several embedding recipes (objective × head × input encoding)
//! on the *same* data with the same seed, measure each against the exact MAD, and write one
//! table and one figure of d̂ against the true d.
//!
//! The recipes come from `--config FILE`, `{"variants": [{"name": "...", "config": {...}}]}`,
//! each `config` merged over the paper preset like `mad embed train --config` (so `{}` is
//! the paper); without a file, [`default_variants`] compares the paper with QRL, the
//! quasimetric heads, Fourier features, and the TD, bounds+push and contrastive
//! objectives. With `--plan-episodes N`, each recipe also gets
//! a ρ (the quick preset) and a Plan-Dist evaluation of N goal-reaching episodes.
//!
//! `--resume` keeps every variant (and ρ) already finished in `--out` with the same settings
//! and seed, and continues one left unfinished (killed, or stopped by Ctrl-C) from its
//! latest checkpoint, as `mad embed train --resume` does, to the weights an uninterrupted
//! run ends with; so a stopped ablation, or one given new variants, trains only what is
//! missing. φ saves a checkpoint every `schedule.checkpoint_every` steps (the paper
//! preset's 10 000, or `--checkpoint-every`), ρ every 500 (the quick preset's).
//!
//! Each variant runs the chain's stages on the given data ([`mad::chain::embed`],
//! [`mad::chain::dynamics`], [`mad::chain::evaluate`]).
//!
//! Writes into `--out`: one model directory per variant, `ablation.md` (the table),
//! `ablation.json` (every figure, with the resolved configs) and `distance_vs_mad.png` /
//! `.svg` (mean d̂ per bin of the true MAD, one line per variant, and d̂ = d).

use crate::figure::{render_figure, BinPoint, DistanceVsMad, VariantLine};
use anyhow::Context;
use clap::Args;
use mad::chain::{self, PlanEvalConfig, PlanThrough};
use mad::data::npz::read_npz;
use mad::dynamics::{DynamicsConfig, DynamicsPreset, LatentDynamics};
use mad::embedding::eval::DistanceQuality;
use mad::embedding::{Embedding, EmbeddingConfig, Preset};
use mad::eval::Budget;
use mad::planner::PlannerConfig;
use mad::run::checkpoint::{resumable, ResolvedConfig};
use mad::run::{Existing, Inputs, ResumeAs, RunDir};
use mad::settings::{self, Overrides};
use mad_envs::EnvId;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Training steps of a variant whose config does not set them, without `--steps`.
const DEFAULT_STEPS: usize = 20_000;

#[derive(Debug, Args)]
pub struct AblateArgs {
    /// The dataset every variant trains on.
    #[arg(long)]
    pub data: PathBuf,
    /// The env the data came from (its exact MAD is the ground truth; on MountainCar-v0 a
    /// discretised one between the dataset's states).
    #[arg(long)]
    pub env: String,
    #[command(flatten)]
    pub truth: crate::run_args::TruthArgs,
    /// Directory for the models, the table and the figure.
    #[arg(long)]
    pub out: PathBuf,
    /// The variants: `{"variants": [{"name": ..., "config": {...}}, ...]}`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Training steps of every variant (default: a variant's own `schedule.steps`, else
    /// 20 000).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Worker threads of every variant.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Save a checkpoint of every variant's φ every this many steps (a multiple of its
    /// `schedule.log_every`), for `--resume` (default: a variant's own
    /// `schedule.checkpoint_every`, the paper preset's 10 000).
    #[arg(long)]
    pub checkpoint_every: Option<usize>,
    /// Master seed (the same for every variant).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also train ρ and evaluate Plan-Dist on this many episodes per variant (0: no).
    #[arg(long, default_value_t = 0)]
    pub plan_episodes: usize,
    /// ρ's training steps when planning.
    #[arg(long, default_value_t = 20_000)]
    pub dynamics_steps: usize,
    /// Replace variant directories that already exist.
    #[arg(long)]
    pub overwrite: bool,
    /// Keep every variant (and its ρ) that already finished in `--out` with the same
    /// settings and seed, continue one left unfinished from its latest checkpoint, and
    /// train only the others: a killed or stopped ablation, or one with new variants added
    /// to its config, continues where it stopped.
    #[arg(long, conflicts_with = "overwrite")]
    pub resume: bool,
}

/// One recipe of the ablation.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// Its name (a directory name: letters, digits, `-`, `_`, `+`, `.`).
    pub name: String,
    /// Settings merged over the paper preset.
    #[serde(default = "empty_object")]
    pub config: serde_json::Value,
}

fn empty_object() -> serde_json::Value {
    serde_json::json!({})
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VariantsFile {
    variants: Vec<Variant>,
}

/// The comparison run without `--config`.
pub fn default_variants() -> Vec<Variant> {
    use serde_json::json;
    let qrl = serde_json::to_value(mad::embedding::Objective::Qrl(Default::default()))
        .expect("a config serializes to JSON");
    use mad::embedding::objective::{contrastive::ContrastiveConfig, td::TdConfig};
    use mad::embedding::Objective;
    let td = serde_json::to_value(Objective::Td(TdConfig::default()))
        .expect("a config serializes to JSON");
    let bounds_push = serde_json::to_value(Objective::Td(TdConfig::bounds_push()))
        .expect("a config serializes to JSON");
    let contrastive = serde_json::to_value(Objective::Contrastive(ContrastiveConfig::default()))
        .expect("a config serializes to JSON");
    let fourier = json!({"kind": "fourier", "features": 64, "scale": 0.1});
    let iqe = json!({"kind": "iqe", "component": 16, "alpha": 0.5});
    let mrn = json!({"kind": "mrn", "asymmetric_dim": 16});
    [
        ("paper", json!({})),
        ("paper+fourier", json!({"input_encoding": fourier})),
        ("qrl", json!({"objective": qrl})),
        ("qrl+iqe", json!({"objective": qrl, "distance": iqe})),
        ("qrl+mrn", json!({"objective": qrl, "distance": mrn})),
        (
            "qrl+fourier",
            json!({"objective": qrl, "input_encoding": fourier}),
        ),
        (
            "qrl+iqe+fourier",
            json!({"objective": qrl, "distance": iqe, "input_encoding": fourier}),
        ),
        ("td", json!({"objective": td})),
        (
            "td+fourier",
            json!({"objective": td, "input_encoding": fourier}),
        ),
        ("bounds+push", json!({"objective": bounds_push})),
        ("contrastive", json!({"objective": contrastive})),
    ]
    .into_iter()
    .map(|(name, config)| Variant {
        name: name.into(),
        config,
    })
    .collect()
}

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct AblationRow {
    /// The variant.
    pub name: String,
    /// Its resolved settings.
    pub config: EmbeddingConfig,
    /// Against the exact MAD.
    pub quality: DistanceQuality,
    /// Whether ordered pairs were compared with the directed MAD.
    pub directed: bool,
    /// Plan-Dist's success rate, when planned.
    pub plan_success: Option<f64>,
    /// Training seconds (of the attempt that finished it, for a resumed variant).
    pub train_seconds: f64,
}

pub fn run(args: &AblateArgs) -> anyhow::Result<()> {
    let variants = match &args.config {
        None => default_variants(),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let file: VariantsFile = serde_json::from_str(&text).with_context(|| {
                format!(
                    "{} must be {{\"variants\": [{{\"name\": ..., \"config\": {{...}}}}]}}",
                    path.display()
                )
            })?;
            file.variants
        }
    };
    anyhow::ensure!(!variants.is_empty(), "no variants to train");
    if args.plan_episodes > 0 {
        Budget::Episodes(args.plan_episodes)
            .validate()
            .with_context(|| format!("--plan-episodes {}", args.plan_episodes))?;
    }
    for v in &variants {
        let ok = !v.name.is_empty()
            && v.name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_+.".contains(c))
            && v.name != "."
            && v.name != "..";
        anyhow::ensure!(
            ok,
            "variant name {:?}: use letters, digits, '-', '_', '+', '.' (it names a directory)",
            v.name
        );
    }
    // Resolve every config before training anything, so a bad one fails fast.
    let mut paper = EmbeddingConfig::preset(Preset::Paper);
    paper.schedule.steps = DEFAULT_STEPS;
    let mut configs = Vec::new();
    for v in &variants {
        let origin = match &args.config {
            Some(path) => format!("variant {:?} of {}", v.name, path.display()),
            None => format!("variant {:?}", v.name),
        };
        let overrides = Overrides::none()
            .object(v.config.clone(), origin)?
            .set("schedule.steps", args.steps, |n| format!("--steps {n}"))?
            .set("schedule.threads", args.threads, |n| {
                format!("--threads {n}")
            })?
            .set("schedule.checkpoint_every", args.checkpoint_every, |n| {
                format!("--checkpoint-every {n}")
            })?;
        let c = settings::resolve(&paper, &overrides, EmbeddingConfig::validate)
            .with_context(|| format!("variant {:?}", v.name))?;
        configs.push(c);
    }
    let env: EnvId = args.env.parse()?;
    let data = read_npz(&args.data)?;
    let reference = args.truth.reference(&env, Some(&data), args.seed)?;
    // An ablation's directory is a run's: one that holds anything is continued or replaced
    // only when told.
    anyhow::ensure!(
        !mad::run::output::holds_something(&args.out)? || args.resume || args.overwrite,
        "--out {} already holds something; pass --resume to continue an ablation there or --overwrite to replace its variants, or choose another --out",
        args.out.display()
    );
    mad::io::create_dir(&args.out)?;
    // Training times of the variants a resumed ablation keeps, from its last table.
    let previous_seconds = if args.resume {
        previous_train_seconds(&args.out.join("ablation.json"))
    } else {
        Default::default()
    };

    let mut rows = Vec::new();
    let phi_inputs = Inputs {
        data: Some(data.fingerprint()),
        embedding: None,
    };
    for (v, config) in variants.iter().zip(configs) {
        let dir = args.out.join(&v.name);
        let phi_run = ResumeAs {
            seed: args.seed,
            config: &config,
            inputs: &phi_inputs,
            model_file: mad::embedding::SPEC_FILE,
        };
        let keep = args.resume && finished(&dir, phi_run);
        let (mut embedding, train_seconds) = if keep {
            let seconds = previous_seconds.get(&v.name).copied().unwrap_or(f64::NAN);
            (Embedding::load(&dir)?, seconds)
        } else {
            let t = std::time::Instant::now();
            let run = open_model_dir(&dir, args, true, phi_run)?;
            let embedded = chain::embed(&data, &config, args.seed, run, None, |_| {})
                .with_context(|| format!("training variant {:?}", v.name))?;
            let resumed = embedded.summary.resumed_from;
            if resumed > 0 {
                println!(
                    "{}: φ resumed from its checkpoint at step {resumed}",
                    v.name
                );
            }
            (embedded.summary.embedding, t.elapsed().as_secs_f64())
        };
        let report = chain::measure(&mut embedding, &reference, args.seed)
            .with_context(|| format!("evaluating variant {:?} against the true MAD", v.name))?;
        let plan_success = if args.plan_episodes > 0 {
            let mut dconfig = DynamicsConfig::preset(DynamicsPreset::Quick);
            dconfig.schedule.steps = args.dynamics_steps;
            let rho_dir = dir.join(chain::DYNAMICS_DIR);
            let rho_inputs = Inputs {
                embedding: Some(embedding.fingerprint()),
                ..phi_inputs.clone()
            };
            let rho_run = ResumeAs {
                seed: args.seed,
                config: &dconfig,
                inputs: &rho_inputs,
                model_file: mad::dynamics::SPEC_FILE,
            };
            let model = if keep && finished(&rho_dir, rho_run) {
                LatentDynamics::load(&rho_dir)?
            } else {
                // Only a ρ of a φ kept from before continues: a φ trained now makes an
                // earlier ρ stale.
                let run = open_model_dir(&rho_dir, args, keep, rho_run)?;
                let summary =
                    chain::dynamics(&data, &mut embedding, &dconfig, args.seed, run, |_, _| {})
                        .with_context(|| format!("training ρ of variant {:?}", v.name))?;
                if summary.resumed_from > 0 {
                    println!(
                        "{}: ρ resumed from its checkpoint at step {}",
                        v.name, summary.resumed_from
                    );
                }
                summary.model
            };
            let evaluation = PlanEvalConfig {
                planner: PlannerConfig::default(),
                through: PlanThrough::Dynamics,
                budget: Budget::Episodes(args.plan_episodes),
            };
            let (plan, _) = crate::plan_cmd::evaluate(
                &env,
                embedding,
                model,
                &evaluation,
                None,
                args.seed,
                None,
            )?;
            plan.report.plan_dist.success_rate
        } else {
            None
        };
        let row = AblationRow {
            name: v.name.clone(),
            config,
            quality: report.learned,
            directed: report.directed,
            plan_success,
            train_seconds,
        };
        println!("{}", table_line(&row));
        rows.push(row);
        // Written after every variant, so a long ablation cut short keeps its rows.
        write_outputs(args, &env, &data, &reference, &rows)?;
    }
    println!(
        "wrote {} (table), ablation.json, distance_vs_mad.png/.svg",
        args.out.join("ablation.md").display()
    );
    Ok(())
}

/// Open a variant's φ or ρ directory. With `--resume`, a run left unfinished there
/// continues from its latest checkpoint when it may (`continuable`) and the checkpoint is
/// of the same settings and seed; whatever else the directory holds is replaced once the
/// new run finishes. A run that writes in place stops at Ctrl-C with a checkpoint where
/// `--resume` finds it; one that replaces a directory writes into a staging directory
/// that `--resume` never reads, so Ctrl-C stops it and removes that staging directory,
/// the old contents whole (as `mad embed train --overwrite`).
fn open_model_dir<C: PartialEq + serde::de::DeserializeOwned>(
    dir: &Path,
    args: &AblateArgs,
    continuable: bool,
    run: ResumeAs<'_, C>,
) -> anyhow::Result<RunDir> {
    let existing = if args.resume && continuable && resumable(dir, run) {
        Existing::Resume
    } else if args.resume || args.overwrite {
        Existing::Overwrite
    } else {
        Existing::Refuse
    };
    Ok(RunDir::open(dir, existing)?.with_stop(crate::interrupt::flag()))
}

/// Whether `dir` holds a finished model (its model file, written last) trained with the
/// run's seed, exactly its settings, and on its inputs.
fn finished<C: Serialize>(dir: &Path, run: ResumeAs<'_, C>) -> bool {
    let saved = std::fs::read_to_string(dir.join(mad::run::checkpoint::CONFIG_FILE))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    // Both sides go through the same text parser, so floats compare exactly.
    let wanted = ResolvedConfig {
        seed: run.seed,
        config: run.config,
        inputs: run.inputs.clone(),
    };
    let wanted = serde_json::to_string(&wanted)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    dir.join(run.model_file).is_file() && saved.is_some() && saved == wanted
}

/// Each variant's training seconds in an earlier `ablation.json` (none if it is absent).
fn previous_train_seconds(path: &Path) -> HashMap<String, f64> {
    let rows = std::fs::read_to_string(path)
        .ok()
        .and_then(|t| serde_json::from_str::<Vec<serde_json::Value>>(&t).ok())
        .unwrap_or_default();
    rows.iter()
        .filter_map(|r| {
            Some((
                r["name"].as_str()?.to_string(),
                r["train_seconds"].as_f64()?,
            ))
        })
        .collect()
}

/// `ablation.md`, `ablation.json` and the figure for the rows so far.
fn write_outputs(
    args: &AblateArgs,
    env: &EnvId,
    data: &mad::data::Dataset,
    reference: &mad::embedding::eval::Reference,
    rows: &[AblationRow],
) -> anyhow::Result<()> {
    let truth = match reference.truth().discretization() {
        None => format!("the exact MAD over all {} states", reference.len()),
        Some(d) => format!(
            "a discretised MAD ({}x{} cells, goal tolerance {}) over {} of the dataset's cells",
            d.cells[0],
            d.cells[1],
            d.tolerance,
            reference.len()
        ),
    };
    let mut md = format!(
        "Ablation on `{}` ({} trajectories, {} transitions), env {}, {} steps, seed {}; against {truth}:\n\n",
        args.data.display(),
        data.n_trajectories(),
        data.n_transitions(),
        env.name(),
        match args.steps {
            Some(n) => n.to_string(),
            None => {
                let mut steps: Vec<usize> = rows.iter().map(|r| r.config.schedule.steps).collect();
                steps.dedup();
                steps.iter().map(usize::to_string).collect::<Vec<_>>().join("/")
            }
        },
        args.seed
    );
    md.push_str(TABLE_HEADER);
    for r in rows {
        md.push_str(&table_line(r));
        md.push('\n');
    }
    mad::io::write_atomic(&args.out.join("ablation.md"), md.as_bytes())?;
    mad::io::write_json(&args.out.join("ablation.json"), &rows)?;
    let fig = DistanceVsMad {
        title: format!("{}: learned distance against the true MAD", env.name()),
        lines: rows
            .iter()
            .map(|r| VariantLine {
                name: r.name.clone(),
                points: r
                    .quality
                    .bins
                    .iter()
                    .map(|b| BinPoint {
                        mean_true: b.mean_true,
                        mean_pred: b.mean_pred,
                        std_pred: b.std_pred,
                    })
                    .collect(),
            })
            .collect(),
    };
    for ext in ["png", "svg"] {
        render_figure(
            &args.out.join(format!("distance_vs_mad.{ext}")),
            (900, 650),
            &fig,
        )?;
    }
    Ok(())
}

const TABLE_HEADER: &str = "| variant | spearman | pearson | ratio CV | mean d̂/d | mean abs error | Plan-Dist success | train s |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n";

fn table_line(r: &AblationRow) -> String {
    let q = &r.quality;
    format!(
        "| {}{} | {:.3} | {:.3} | {:.3} | {:.3} | {:.2} | {} | {:.0} |",
        r.name,
        if r.directed { " (directed)" } else { "" },
        q.spearman,
        q.pearson,
        q.ratio_cv,
        q.ratio_mean,
        q.mean_abs_error,
        r.plan_success
            .map_or_else(|| "–".to_string(), |s| format!("{:.1}%", 100.0 * s)),
        r.train_seconds
    )
}
