//! The one figure style of mad's plots, as PNG and SVG drawn with `plotters` and a font
//! shipped in `assets/` (DejaVu Sans), so nothing depends on the system's font libraries:
//! the `Figure` trait and `render_figure` (atomic writes), the palette, tick labels and
//! legends, and the figures other commands draw (`BandFigure`: the suite's Fig. 3 bands;
//! `DistanceVsMad`: `mad embed ablate`'s d̂ against the exact MAD). `plot.rs` is the
//! `mad embed plot` command.

use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
/// Register the shipped font once.
fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let font: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        if plotters::style::register_font("sans-serif", FontStyle::Normal, font).is_err() {
            panic!("the shipped font failed to load");
        }
    });
}

/// The figures draw through one generic function per kind, instantiated per backend.
pub trait Figure {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static;
}

/// Render `fig` into a PNG or SVG chosen by the extension of `out`, atomically.
pub fn render_figure(out: &Path, size: (u32, u32), fig: &impl Figure) -> anyhow::Result<()> {
    register_font();
    let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("");
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = out
        .file_name()
        .unwrap_or_default()
        .to_string_lossy()
        .to_string();
    let tmp = dir.join(format!(".{name}.{}.tmp.{ext}", std::process::id()));
    let drawn = (|| -> anyhow::Result<()> {
        match ext {
            "png" => {
                let area = BitMapBackend::new(&tmp, size).into_drawing_area();
                area.fill(&WHITE)?;
                fig.draw(&area)?;
                area.present().context("writing the PNG")?;
            }
            "svg" => {
                let area = SVGBackend::new(&tmp, size).into_drawing_area();
                area.fill(&WHITE)?;
                fig.draw(&area)?;
                area.present().context("writing the SVG")?;
            }
            other => anyhow::bail!("--out must end in .png or .svg, not {other:?}"),
        }
        std::fs::rename(&tmp, out).with_context(|| format!("writing {}", out.display()))
    })();
    if drawn.is_err() {
        // A full disk or a drawing error: leave neither a partial figure nor the
        // temporary file behind (the old `out`, if any, is untouched).
        let _ = std::fs::remove_file(&tmp);
    }
    drawn
}

/// The one style of the suite's figures: the Okabe–Ito colour-blind-safe palette (Okabe &
/// Ito 2008, "Color Universal Design"), black first omitted so every colour reads on
/// white.
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(230, 159, 0),   // orange
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(240, 228, 66),  // yellow
];

/// A tick label without float noise: `200k`, `1.5M`, `-120`, `0.25`.
pub fn tick(v: f64) -> String {
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    let a = v.abs();
    if a >= 1e6 {
        format!("{}M", trim(format!("{:.2}", v / 1e6)))
    } else if a >= 1e3 {
        format!("{}k", trim(format!("{:.1}", v / 1e3)))
    } else if a >= 100.0 || a == 0.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        trim(format!("{v:.2}"))
    } else {
        trim(format!("{v:.3}"))
    }
}

/// Split `area` into the plot and a legend column of `width` pixels on its right.
pub fn with_legend_column<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    width: u32,
) -> (DrawingArea<DB, Shift>, DrawingArea<DB, Shift>) {
    let (w, _) = area.dim_in_pixel();
    area.split_horizontally(w.saturating_sub(width))
}

/// Draw a legend (a coloured line and a label per entry) into its own column, where it
/// cannot cover a curve.
pub fn draw_legend<DB: DrawingBackend>(
    column: &DrawingArea<DB, Shift>,
    entries: &[(String, RGBColor)],
    note: Option<&str>,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let solid: Vec<(String, RGBColor, bool)> = entries
        .iter()
        .map(|(l, c)| (l.clone(), *c, false))
        .collect();
    draw_legend_styled(column, &solid, note)
}

/// [`draw_legend`] with a dashed sample line for the entries marked `true`.
pub fn draw_legend_styled<DB: DrawingBackend>(
    column: &DrawingArea<DB, Shift>,
    entries: &[(String, RGBColor, bool)],
    note: Option<&str>,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    for (i, (label, color, dashed)) in entries.iter().enumerate() {
        let y = 50 + 24 * i as i32;
        if *dashed {
            column.draw(&plotters::element::DashedPathElement::new(
                vec![(4, y), (28, y)],
                5,
                3,
                color.stroke_width(3),
            ))?;
        } else {
            column.draw(&PathElement::new(
                vec![(4, y), (28, y)],
                color.stroke_width(3),
            ))?;
        }
        column.draw(&Text::new(
            label.clone(),
            (34, y - 8),
            ("sans-serif", 14).into_font(),
        ))?;
    }
    if let Some(note) = note {
        column.draw(&Text::new(
            note.to_string(),
            (4, 50 + 24 * entries.len() as i32 + 4),
            ("sans-serif", 12).into_font().color(&RGBColor(90, 90, 90)),
        ))?;
    }
    Ok(())
}

/// Mean ± std bands of several methods against env steps, the legend in its own column
/// to the right of the plot so it never covers a curve.
pub struct BandFigure<'a>(pub &'a mad_experiment::report::FigureData);

impl Figure for BandFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let f = self.0;
        let (plot, legend) = with_legend_column(area, 170);
        let bands = || f.series.iter().map(|(_, b)| b);
        let x1 = bands()
            .flat_map(|b| b.x.iter().copied())
            .fold(1.0f64, f64::max);
        let (mut y0, mut y1) = (f64::MAX, f64::MIN);
        for b in bands() {
            for i in 0..b.x.len() {
                if b.mean[i].is_finite() {
                    y0 = y0.min(b.mean[i] - b.std[i]);
                    y1 = y1.max(b.mean[i] + b.std[i]);
                }
            }
        }
        if y0 > y1 {
            (y0, y1) = (0.0, 1.0);
        }
        let pad = 0.05 * (y1 - y0).max(1e-6);
        let mut chart = ChartBuilder::on(&plot)
            .caption(&f.title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..x1, (y0 - pad)..(y1 + pad))?;
        chart
            .configure_mesh()
            .x_desc(f.x_label.as_str())
            .y_desc(f.y_label.as_str())
            .x_labels(6)
            .y_labels(6)
            .x_label_formatter(&|x| tick(*x))
            .y_label_formatter(&|y| tick(*y))
            .light_line_style(RGBColor(235, 235, 235))
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .draw()?;
        for (i, (_, b)) in f.series.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let upper = (0..b.x.len()).map(|k| (b.x[k], b.mean[k] + b.std[k]));
            let lower = (0..b.x.len()).rev().map(|k| (b.x[k], b.mean[k] - b.std[k]));
            chart.draw_series(std::iter::once(Polygon::new(
                upper.chain(lower).collect::<Vec<_>>(),
                color.mix(0.18).filled(),
            )))?;
        }
        for (i, (_, b)) in f.series.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            chart.draw_series(LineSeries::new(
                b.x.iter().copied().zip(b.mean.iter().copied()),
                color.stroke_width(2),
            ))?;
        }
        let entries: Vec<(String, RGBColor)> = f
            .series
            .iter()
            .enumerate()
            .map(|(i, (label, b))| {
                (
                    format!("{label} (n={})", b.runs),
                    PALETTE[i % PALETTE.len()],
                )
            })
            .collect();
        draw_legend(&legend, &entries, Some("mean ± std over seeds"))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::tick;

    #[test]
    fn tick_labels_carry_no_float_noise() {
        let cases = [
            (200_000.0, "200k"),
            (1500.0, "1.5k"),
            (-1200.0, "-1.2k"),
            (1_500_000.0, "1.5M"),
            (-120.0, "-120"),
            (12.5, "12.5"),
            (0.25, "0.25"),
            (0.0, "0"),
            (1000.0, "1k"),
        ];
        for (v, want) in cases {
            assert_eq!(tick(v), want, "{v}");
        }
    }
}

/// `mad embed ablate`'s figure: mean d̂ per bin of the true MAD, one line per variant
/// (± one standard deviation as bars), and the line d̂ = d.
pub struct DistanceVsMad {
    /// The caption.
    pub title: String,
    /// One line per variant.
    pub lines: Vec<VariantLine>,
}

/// One variant's points in [`DistanceVsMad`].
pub struct VariantLine {
    /// The variant.
    pub name: String,
    /// (mean true d, mean d̂, std d̂) per bin of the true d.
    pub points: Vec<BinPoint>,
}

/// One bin of true distances.
#[derive(Clone, Copy)]
pub struct BinPoint {
    /// Mean true distance.
    pub mean_true: f64,
    /// Mean learned distance.
    pub mean_pred: f64,
    /// Its standard deviation.
    pub std_pred: f64,
}

impl Figure for DistanceVsMad {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let pts = self.lines.iter().flat_map(|l| l.points.iter());
        let x1 = pts.clone().map(|p| p.mean_true).fold(1.0, f64::max);
        let y1 = pts.map(|p| p.mean_pred + p.std_pred).fold(x1, f64::max);
        let (plot, legend) = with_legend_column(area, 230);
        let mut chart = ChartBuilder::on(&plot)
            .caption(&self.title, ("sans-serif", 18))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x1 * 1.05, 0.0..y1 * 1.05)?;
        chart
            .configure_mesh()
            .x_desc("true MAD d (steps; bin mean)")
            .y_desc("learned distance (bin mean ± std)")
            .x_label_formatter(&|x| tick(*x))
            .y_label_formatter(&|y| tick(*y))
            .light_line_style(RGBColor(235, 235, 235))
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .draw()?;
        let identity = RGBColor(120, 120, 120);
        chart.draw_series(LineSeries::new(
            [(0.0, 0.0), (x1 * 1.05, x1 * 1.05)],
            identity.stroke_width(1),
        ))?;
        let mut entries = vec![("learned = true".to_string(), identity, false)];
        for (i, line) in self.lines.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            // Past the palette's seven colours, dashed lines and triangles tell the
            // variants apart.
            let second = i >= PALETTE.len();
            let points: Vec<(f64, f64, f64)> = line
                .points
                .iter()
                .map(|p| (p.mean_true, p.mean_pred, p.std_pred))
                .collect();
            if second {
                chart.draw_series(DashedLineSeries::new(
                    points.iter().map(|p| (p.0, p.1)),
                    8,
                    4,
                    color.stroke_width(2),
                ))?;
            } else {
                chart.draw_series(LineSeries::new(
                    points.iter().map(|p| (p.0, p.1)),
                    color.stroke_width(2),
                ))?;
            }
            chart.draw_series(
                points
                    .iter()
                    .map(|&(x, m, s)| PathElement::new([(x, m - s), (x, m + s)], color)),
            )?;
            if second {
                chart.draw_series(
                    points
                        .iter()
                        .map(|&(x, m, _)| TriangleMarker::new((x, m), 5, color.filled())),
                )?;
            } else {
                chart.draw_series(
                    points
                        .iter()
                        .map(|&(x, m, _)| Circle::new((x, m), 3, color.filled())),
                )?;
            }
            entries.push((line.name.clone(), color, second));
        }
        draw_legend_styled(&legend, &entries, None)?;
        Ok(())
    }
}
