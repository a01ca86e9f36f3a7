//! The report of the paper's suite: what its finished runs say about Table 1, Fig. 3,
//! Fig. 4 and the paper's claims, in four steps, each its own unit:
//!
//! * `read` (in `report/`): the runs' files, per seed and keyed by seed (a run that
//!   gave no value leaves its seed missing, never dropped);
//! * the statistics: [`crate::stats`] (IQM with percentile-bootstrap CIs, the exact
//!   paired sign-flip test, the mean ± std bands of the figures);
//! * `verdict`: each of the paper's claims ([`crate::paper::claims`]) judged from the
//!   seed-by-seed difference, from [`MIN_SEEDS_FOR_VERDICT`] paired seeds up;
//! * `markdown` and `values`: `report.md`'s text, and the per-seed values behind it as
//!   CSV.
//!
//! The caller draws the [`FigureData`] into the suite's `figures/`.

mod markdown;
mod read;
mod values;
mod verdict;

pub use read::{Coverage, PerSeed};
pub use values::ValueRow;
pub use verdict::{ClaimRow, Verdict, MAX_SEEDS_FOR_SIGN_FLIP, MIN_SEEDS_FOR_VERDICT};

use crate::manifest::Manifest;
use crate::paper::{self, PaperSettings, Protocol};
use crate::stats::{self, Band};
use crate::task::Task;
use mad::error::Result;
use read::{Curve, Runs};

/// A figure for the front end to draw: bands (mean ± std over seeds) per method.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureData {
    /// File stem inside `figures/` (`.png` and `.svg` are drawn).
    pub file: String,
    /// Title.
    pub title: String,
    /// x axis label with unit.
    pub x_label: String,
    /// y axis label with unit.
    pub y_label: String,
    /// One band per method.
    pub series: Vec<(String, Band)>,
}

/// Everything the report says, and the figures to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperReport {
    /// `report.md`'s text.
    pub markdown: String,
    /// The figures it links to.
    pub figures: Vec<FigureData>,
    /// The claims.
    pub claims: Vec<ClaimRow>,
    /// The per-seed values behind every figure and claim, as CSV ([`ValueRow`]).
    pub values_csv: String,
}

/// Read what the suite's runs wrote and write the report's text (the caller draws the
/// figures into `root/figures/`), over every seed or only the finished ones.
///
/// # Errors
///
/// A run of a covered seed has not finished (`Coverage::Full`), no seed has finished, or
/// a run's file cannot be read.
pub fn report(
    m: &Manifest<Task>,
    s: &PaperSettings,
    p: Protocol,
    coverage: Coverage,
) -> Result<PaperReport> {
    let finished = read::finished(m, s, coverage)?;
    let runs = read::read(&m.root, s, p, &finished.seeds)?;
    let none = PerSeed::default();
    let claims: Vec<ClaimRow> = paper::claims(s)
        .iter()
        .map(|c| {
            let side = |side| runs.per_seed(c.env, side).unwrap_or(&none);
            verdict::judge(c, side(c.a), side(c.b), &finished.seeds)
        })
        .collect();
    Ok(PaperReport {
        markdown: markdown::markdown(s, p, &finished, &runs, &claims),
        figures: figures(s, p, &runs),
        values_csv: values::values_csv(m, &runs, &claims)?,
        claims,
    })
}

/// Fig. 3 per classic env (return per episode), then Fig. 4 per goal env (final distance,
/// episode length): each method's band over its seeds' curves, after a moving average of
/// `s.smoothing` episodes on 201 common env steps.
fn figures(s: &PaperSettings, p: Protocol, runs: &Runs) -> Vec<FigureData> {
    let w = s.smoothing;
    let band = |curves: &[Curve]| {
        let smoothed: Vec<Vec<(f64, f64)>> = curves
            .iter()
            .map(|c| {
                c.steps
                    .iter()
                    .copied()
                    .zip(stats::moving_average(&c.values, w))
                    .collect()
            })
            .collect();
        stats::band(&smoothed, 200)
    };
    let mut figures = Vec::new();
    for t in s.classic() {
        let series = runs
            .classic
            .iter()
            .filter(|r| r.task.env == t.env)
            .filter_map(|r| Some((r.method.to_string(), band(&r.curves)?)))
            .collect();
        figures.push(FigureData {
            file: format!("{}fig3-{}", p.figure_prefix(), t.env),
            title: format!("{}: return per episode", t.env),
            x_label: "environment steps".into(),
            y_label: format!("return per episode ({w}-episode moving average)"),
            series,
        });
    }
    for t in s.goal() {
        let of_env = || runs.goal.iter().filter(|r| r.task.env == t.env);
        figures.push(FigureData {
            file: format!("{}fig4-{}-distance", p.figure_prefix(), t.env),
            title: format!("{}: final distance to the goal", t.env),
            x_label: "environment steps".into(),
            y_label: format!(
                "final distance ({}; {w}-episode moving average)",
                t.distance_unit
            ),
            series: of_env()
                .filter_map(|r| Some((r.method.to_string(), band(&r.distance_curves)?)))
                .collect(),
        });
        figures.push(FigureData {
            file: format!("{}fig4-{}-length", p.figure_prefix(), t.env),
            title: format!("{}: episode length", t.env),
            x_label: "environment steps".into(),
            y_label: format!("episode length (steps; {w}-episode moving average)"),
            series: of_env()
                .filter_map(|r| Some((r.method.to_string(), band(&r.length_curves)?)))
                .collect(),
        });
    }
    figures
}
