//! The paper suite's report, its per-seed values and figures, written from a sweep's
//! finished runs: what `mad experiment paper` and `mad sweep aggregate` both write.

use mad_experiment::paper::{PaperSettings, SETTINGS_FILE};
use mad_experiment::report::{Coverage, Verdict};
use mad_experiment::{Manifest, Task};

/// The paper suite's report and figures, if `m` is one (its settings file is there).
pub fn report_if_paper(m: &Manifest<Task>) -> anyhow::Result<()> {
    let file = m.root.join(SETTINGS_FILE);
    if file.exists() {
        let settings: PaperSettings = mad::io::read_json(&file)?;
        write_report(m, &settings, Coverage::Full)?;
    }
    Ok(())
}

pub fn write_report(
    m: &Manifest<Task>,
    settings: &PaperSettings,
    coverage: Coverage,
) -> anyhow::Result<()> {
    for &p in settings.datasets.protocols() {
        let report = mad_experiment::report::report(m, settings, p, coverage)?;
        let figures = m.root.join("figures");
        mad::io::create_dir(&figures)?;
        for f in &report.figures {
            for ext in ["png", "svg"] {
                crate::figure::render_figure(
                    &figures.join(format!("{}.{ext}", f.file)),
                    (960, 540),
                    &crate::figure::BandFigure(f),
                )?;
            }
        }
        let path = m.root.join(p.report_file());
        let values = m.root.join(p.values_file());
        mad::io::write_atomic(&values, report.values_csv.as_bytes())?;
        mad::io::write_atomic(&path, report.markdown.as_bytes())?;
        let count = |v: Verdict| report.claims.iter().filter(|c| c.verdict == v).count();
        println!(
            "wrote {} and its per-seed values {} ({} data; {} figures as PNG and SVG in {}): {} claims, {} reproduced, {} not reproduced, {} inconclusive, {} on too few seeds",
            path.display(),
            values.display(),
            p.name(),
            report.figures.len(),
            figures.display(),
            report.claims.len(),
            count(Verdict::Reproduced),
            count(Verdict::NotReproduced),
            count(Verdict::Inconclusive),
            count(Verdict::TooFewSeeds)
        );
    }
    Ok(())
}
