//! `mad eval`: any set of policies on the same start states and goals (the paper's
//! goal-reaching protocol), with a summary per policy, per-episode CSV and curves.

use crate::figure::Figure;
use crate::progress;
use anyhow::Context;
use clap::Args;
use mad::eval::{evaluate, Budget, GoalSummary, NamedPolicy, PolicyResult};
use mad::policy::RandomPolicy;
use mad::policy_spec::PolicySpec;
use mad_envs::{Env, EnvId, EnvOptions, GoalEnv};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Environment id.
    #[arg(long)]
    pub env: String,
    /// A policy, `[NAME=]KIND[:ARGS]`: `random`, `plan-dist:PHI_DIR,RHO_DIR[,PLANNER[,DATA]]`
    /// (PLANNER: `paper`, Algorithm 1, the default; `authors`, the authors' planner with the
    /// env's preset; `authors-code`, that planner as their code computes it; `graph`, the
    /// graph planner, whose waypoints come from DATA, the dataset φ and ρ were trained on,
    /// `plan-dist:PHI_DIR,RHO_DIR,graph,DATA`; also spelled
    /// `plan-dist-authors:PHI_DIR,RHO_DIR` and `plan-dist-authors-code:PHI_DIR,RHO_DIR`),
    /// `gcsl:DIR` (the variant is read from the model; `gcsl:DIR,greedy` or `,sample`
    /// overrides how it acts), `ddqn:DIR`, `ddpg:DIR`. Repeat for more.
    #[arg(long = "policy", required = true, value_name = "SPEC")]
    pub policies: Vec<String>,
    #[command(flatten)]
    pub budget: crate::run_args::BudgetArgs,
    /// Master seed: starts and goals come from its evaluation stream.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write summary.json, episodes.csv and curves.png/.svg here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace what `--out` holds.
    #[arg(long)]
    pub overwrite: bool,
    /// SawyerReachXYZ-v0's success distance in metres (default multiworld's 0.06; the
    /// authors' scripts: 0.01).
    #[arg(long)]
    pub sawyer_threshold: Option<f64>,
}

/// One policy's figures, as `summary.json` keys them.
#[derive(Debug, Serialize)]
struct Entry<'a> {
    kind: &'a str,
    success: Option<f64>,
    final_distance: Option<mad::eval::MeanStd>,
    final_l1: Option<mad::eval::MeanStd>,
    length: Option<mad::eval::MeanStd>,
    #[serde(rename = "return")]
    env_return: Option<mad::eval::MeanStd>,
    summary: &'a GoalSummary,
}

/// A parsed `--policy`: its label and the library's spec.
struct Spec {
    label: String,
    /// The kind as written (`plan-dist-authors`), which `summary.json` records.
    kind: String,
    policy: PolicySpec,
}

/// `[NAME=]SPEC`, SPEC in the library's one policy grammar ([`PolicySpec`]).
fn parse_spec(s: &str) -> anyhow::Result<Spec> {
    let (label, rest) = match s.split_once('=') {
        Some((l, r)) if !l.is_empty() && !l.contains(':') => (Some(l.to_string()), r),
        _ => (None, s),
    };
    let policy: PolicySpec = rest.parse().with_context(|| format!("--policy {s:?}"))?;
    let kind = rest.split_once(':').map_or(rest, |(k, _)| k);
    Ok(Spec {
        label: label.unwrap_or_else(|| kind.replace('-', "_")),
        kind: kind.to_string(),
        policy,
    })
}

pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let id: EnvId = args.env.parse()?;
    let budget = args.budget.budget()?;
    let out = args
        .out
        .as_deref()
        .map(|dir| crate::run_args::output_dir(dir, false, args.overwrite))
        .transpose()?;
    let base = id
        .make_with(&EnvOptions {
            sawyer_threshold: args.sawyer_threshold,
            ..EnvOptions::default()
        })
        .with_context(|| match args.sawyer_threshold {
            Some(t) => format!("--sawyer-threshold {t}"),
            None => format!("building environment {id}"),
        })?;
    let specs = args
        .policies
        .iter()
        .map(|s| parse_spec(s))
        .collect::<anyhow::Result<Vec<_>>>()?;

    // Every policy must act in the same env: discretized alike, or all raw.
    let mut loaded = Vec::new();
    let mut bins: Option<(usize, String)> = None;
    for spec in &specs {
        let one = spec
            .policy
            .load(&id.name(), &base.spec().action_space)
            .with_context(|| format!("--policy {}={}", spec.label, spec.policy))?;
        if let Some(b) = one.action_bins {
            if let Some((other, who)) = &bins {
                anyhow::ensure!(
                    *other == b,
                    "{who} acts in {id} discretized into {other} values per dimension, {} into {b}: evaluate them separately",
                    spec.label
                );
            }
            bins = Some((b, spec.label.clone()));
        }
        loaded.push((spec, one.policy));
    }
    let raw_space = base.spec().action_space.clone();
    let mut env: Box<dyn GoalEnv> = match &bins {
        Some((b, _)) => Box::new(mad_envs::Discretized::new(base, *b)?),
        None => Box::new(base),
    };
    // Random actions and raw-action policies in a discretized env act on its indices.
    let discretized_space = env.spec().action_space.clone();
    for (spec, policy) in &mut loaded {
        if spec.policy == PolicySpec::Random {
            *policy = Box::new(RandomPolicy::new(discretized_space.clone()));
        }
    }
    if bins.is_some() {
        if let Some((spec, _)) = loaded
            .iter()
            .find(|(s, _)| matches!(s.policy, PolicySpec::Ddpg { .. } | PolicySpec::Agent { .. }))
        {
            anyhow::bail!(
                "{} acts on {raw_space}, but the other policies in a discretized {id}; evaluate them separately",
                spec.label
            );
        }
    }

    let mut named: Vec<NamedPolicy<'_>> = loaded
        .iter_mut()
        .map(|(spec, policy)| NamedPolicy {
            label: spec.label.clone(),
            policy: policy.as_mut(),
        })
        .collect();
    let total = match budget {
        Budget::Episodes(n) => n,
        Budget::EnvSteps(t) => t,
    } as u64;
    let pb = progress::bar(
        total * named.len() as u64,
        "episodes or steps, all policies",
    );
    let results = evaluate(
        &mut env,
        &id,
        &mut named,
        budget,
        args.seed,
        |_, r| match budget {
            Budget::Episodes(_) => pb.inc(1),
            Budget::EnvSteps(_) => pb.inc(r.length as u64),
        },
    )?;
    pb.finish_and_clear();

    let kinds: BTreeMap<&str, &str> = loaded
        .iter()
        .map(|(s, _)| (s.label.as_str(), s.kind.as_str()))
        .collect();
    let summary: BTreeMap<&str, Entry<'_>> = results
        .iter()
        .map(|r| {
            let s = &r.summary;
            (
                r.label.as_str(),
                Entry {
                    kind: kinds[r.label.as_str()],
                    success: s.success_rate,
                    final_distance: s.final_distance,
                    final_l1: s.final_l1,
                    length: s.length,
                    env_return: s.env_return,
                    summary: s,
                },
            )
        })
        .collect();
    if let Some(run) = out {
        let dir = run.path().to_path_buf();
        mad::io::write_json(&dir.join("summary.json"), &summary)?;
        write_csv(&dir.join("episodes.csv"), &results)?;
        let curves = DistanceCurves::of(&id.name(), &results);
        crate::figure::render_figure(&dir.join("curves.png"), (900, 520), &curves)?;
        crate::figure::render_figure(&dir.join("curves.svg"), (900, 520), &curves)?;
        run.finish()?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "{id}: {} policies on the same starts and goals (seed {})",
            results.len(),
            args.seed
        );
        for r in &results {
            print_row(&r.label, &r.summary);
        }
    }
    Ok(())
}

fn write_csv(path: &Path, results: &[PolicyResult]) -> anyhow::Result<()> {
    let mut s = String::from(
        "policy,episode,length,success,final_distance,final_l1,return,optimal_length,env_steps,start,goal\n",
    );
    let join = |v: &[f32]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(" ")
    };
    for r in results {
        for e in &r.episodes {
            s.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{}\n",
                r.label,
                e.episode,
                e.length,
                u8::from(e.success),
                e.final_distance.map_or(String::new(), |d| d.to_string()),
                e.final_l1,
                e.env_return,
                e.optimal_length.map_or(String::new(), |d| d.to_string()),
                e.env_steps,
                join(&e.start),
                join(&e.goal)
            ));
        }
    }
    mad::io::write_atomic(path, s.as_bytes())?;
    Ok(())
}

/// `mean ± std`, or `n/a` where there is no episode to average.
fn figure(m: Option<mad::eval::MeanStd>) -> String {
    m.map_or("n/a".into(), |m| format!("{:.2} ± {:.2}", m.mean, m.std))
}

/// One line of the printed table.
pub fn print_row(label: &str, s: &GoalSummary) {
    println!(
        "{label:<18} success {:>6}  final distance {:<16} (L1 {:<14}) length {:<16} return {:<18} ({} episodes, {} steps)",
        s.success_rate.map_or("n/a".into(), |v| format!("{:.1}%", 100.0 * v)),
        figure(s.final_distance),
        figure(s.final_l1),
        figure(s.length),
        figure(s.env_return),
        s.episodes,
        s.env_steps
    );
}

/// The final distance to the goal, a moving average over 50 episodes, against env steps.
struct DistanceCurves {
    title: String,
    y_label: String,
    series: Vec<(String, Vec<(f64, f64)>)>,
}

impl DistanceCurves {
    fn of(env: &str, results: &[PolicyResult]) -> Self {
        let series = results
            .iter()
            .map(|r| {
                let d: Vec<f64> = r
                    .episodes
                    .iter()
                    .map(|e| e.final_distance.unwrap_or(f64::NAN))
                    .collect();
                let pts = (0..d.len())
                    .map(|i| {
                        let w = &d[(i + 1).saturating_sub(50)..=i];
                        (
                            r.episodes[i].env_steps as f64,
                            w.iter().sum::<f64>() / w.len() as f64,
                        )
                    })
                    .filter(|p| p.1.is_finite())
                    .collect();
                (r.label.clone(), pts)
            })
            .collect();
        let unit = match env.parse::<EnvId>() {
            Ok(EnvId::SawyerReachXyzV0) => "m",
            Ok(id) if id.true_mad() == mad_envs::TrueMad::Exact => "steps",
            _ => "observation units",
        };
        DistanceCurves {
            title: format!("{env}: final distance to the goal"),
            y_label: format!("final distance ({unit}; 50-episode moving average)"),
            series,
        }
    }
}

impl Figure for DistanceCurves {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let pts = || self.series.iter().flat_map(|s| s.1.iter());
        let x1 = pts().map(|p| p.0).fold(1.0f64, f64::max);
        let y1 = pts().map(|p| p.1).fold(1e-3f64, f64::max) * 1.05;
        let (plot, legend) = crate::figure::with_legend_column(area, 190);
        let mut chart = ChartBuilder::on(&plot)
            .caption(&self.title, ("sans-serif", 18))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..x1, 0f64..y1)?;
        chart
            .configure_mesh()
            .x_desc("environment steps")
            .y_desc(self.y_label.as_str())
            .x_label_formatter(&|x| crate::figure::tick(*x))
            .y_label_formatter(&|y| crate::figure::tick(*y))
            .light_line_style(RGBColor(235, 235, 235))
            .label_style(("sans-serif", 13))
            .draw()?;
        let colors = crate::figure::PALETTE;
        let mut entries = Vec::new();
        for (i, (label, points)) in self.series.iter().enumerate() {
            let color = colors[i % colors.len()];
            chart.draw_series(LineSeries::new(
                points.iter().copied(),
                color.stroke_width(2),
            ))?;
            entries.push((label.clone(), color));
        }
        crate::figure::draw_legend(&legend, &entries, None)?;
        Ok(())
    }
}
