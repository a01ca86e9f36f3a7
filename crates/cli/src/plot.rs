//! `mad embed plot`, drawn in the shared figure style (`figure.rs`):
//!
//! * `mad embed plot --kind key-door2d`: the paper's Fig. 1 — every reachable KeyDoor
//!   state embedded in 2-D (train with `embedding_dim` 2), coloured by has_key;
//! * `mad embed plot --kind heatmap --goal x,y[,has_key]`: d̂(s, goal) over the cells of a
//!   grid env (walls left blank), or over GridWorld-v1's half-step lattice.

use crate::figure::{draw_legend, render_figure, tick, with_legend_column, Figure, PALETTE};
use clap::{Args, ValueEnum};
use mad::embedding::Embedding;
use mad_envs::oracle::GroundTruth;
use mad_envs::EnvId;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::PathBuf;

/// Which figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PlotKind {
    /// KeyDoor states in a 2-D embedding, coloured by has_key (Fig. 1).
    KeyDoor2d,
    /// d̂(s, goal) over a grid's cells.
    Heatmap,
}

#[derive(Debug, Clone, Args)]
pub struct PlotArgs {
    /// A model directory.
    #[arg(long)]
    pub model: PathBuf,
    /// The figure.
    #[arg(long, value_enum)]
    pub kind: PlotKind,
    /// The goal observation for a heatmap, comma separated (e.g. `20,20`, `9,3,1`, or
    /// `-2.5,3` on GridWorld-v1).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub goal: Vec<f32>,
    /// Output file: `.png` or `.svg`.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub overwrite: bool,
}

struct KeyDoorScatter {
    points: Vec<(f32, f32, bool)>,
}

impl Figure for KeyDoorScatter {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
        for &(x, y, _) in &self.points {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let pad = 0.05 * (x1 - x0).max(y1 - y0).max(1e-3);
        let (plot, legend) = with_legend_column(area, 120);
        let mut chart = ChartBuilder::on(&plot)
            .caption("KeyDoor-v0: 2-D MAD embedding", ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d((x0 - pad)..(x1 + pad), (y0 - pad)..(y1 + pad))?;
        chart
            .configure_mesh()
            .x_desc("φ₁")
            .y_desc("φ₂")
            .x_label_formatter(&|x| tick(f64::from(*x)))
            .y_label_formatter(&|y| tick(f64::from(*y)))
            .light_line_style(RGBColor(235, 235, 235))
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .draw()?;
        let groups = [(false, PALETTE[0], "no key"), (true, PALETTE[1], "has key")];
        for (has_key, color, _) in groups {
            chart.draw_series(
                self.points
                    .iter()
                    .filter(|p| p.2 == has_key)
                    .map(|&(x, y, _)| Circle::new((x, y), 4, color.filled())),
            )?;
        }
        let entries: Vec<(String, RGBColor)> = groups
            .iter()
            .map(|&(_, color, label)| (label.to_string(), color))
            .collect();
        draw_legend(&legend, &entries, Some("one dot per state"))?;
        Ok(())
    }
}

struct Heatmap {
    /// (x, y, d̂) per state, at its coordinates.
    cells: Vec<(f32, f32, f32)>,
    /// The side of a cell in coordinate units (1 on the grids, 0.5 on GridWorld-v1).
    unit: f32,
    /// Whether y grows downwards (a map's row index) or upwards (GridWorld-v1).
    y_down: bool,
    /// The axes' unit, for their labels.
    axis_unit: &'static str,
    goal: (f32, f32),
    title: String,
}

/// A perceptual ramp from dark blue (near) to yellow (far).
fn ramp(t: f32) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let stops = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let s = t * (stops.len() - 1) as f32;
    let i = (s.floor() as usize).min(stops.len() - 2);
    let f = s - i as f32;
    let lerp = |a: f32, b: f32| (a + f * (b - a)) as u8;
    RGBColor(
        lerp(stops[i].0, stops[i + 1].0),
        lerp(stops[i].1, stops[i + 1].1),
        lerp(stops[i].2, stops[i + 1].2),
    )
}

impl Figure for Heatmap {
    fn draw<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        let max = self
            .cells
            .iter()
            .map(|c| c.2)
            .fold(0.0f32, f32::max)
            .max(1e-6);
        let (w, _) = area.dim_in_pixel();
        let (plot, bar) = area.split_horizontally(w.saturating_sub(110));
        // Each state is a square of side `unit` centred on its coordinates.
        let half = 0.5 * self.unit;
        let span = |pick: fn(&(f32, f32, f32)) -> f32| {
            let lo = self.cells.iter().map(pick).fold(f32::INFINITY, f32::min);
            let hi = self
                .cells
                .iter()
                .map(pick)
                .fold(f32::NEG_INFINITY, f32::max);
            (lo - half, hi + half)
        };
        let (x0, x1) = span(|c| c.0);
        let (y0, y1) = span(|c| c.1);
        let y_range = if self.y_down { y1..y0 } else { y0..y1 };
        let mut chart = ChartBuilder::on(&plot)
            .caption(&self.title, ("sans-serif", 18))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(45)
            .build_cartesian_2d(x0..x1, y_range)?;
        let (x_desc, y_desc) = (
            format!("x ({})", self.axis_unit),
            format!("y ({})", self.axis_unit),
        );
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .x_label_formatter(&|x| tick(f64::from(*x)))
            .y_label_formatter(&|y| tick(f64::from(*y)))
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .draw()?;
        chart.draw_series(self.cells.iter().map(|&(x, y, d)| {
            Rectangle::new(
                [(x - half, y - half), (x + half, y + half)],
                ramp(d / max).filled(),
            )
        }))?;
        // The colour bar: the ramp from 0 (bottom) to the largest distance (top).
        let mut cbar = ChartBuilder::on(&bar)
            .margin_top(60)
            .margin_bottom(55)
            .margin_right(10)
            .y_label_area_size(45)
            .build_cartesian_2d(0f32..1f32, 0f32..max)?;
        cbar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc("learned distance")
            .y_labels(6)
            .y_label_formatter(&|v| tick(f64::from(*v)))
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 13))
            .draw()?;
        let n = 100;
        cbar.draw_series((0..n).map(|k| {
            let (a, b) = (k as f32 / n as f32, (k + 1) as f32 / n as f32);
            Rectangle::new([(0.0, a * max), (1.0, b * max)], ramp(a).filled())
        }))?;
        let (gx, gy) = self.goal;
        chart.draw_series(std::iter::once(Cross::new(
            (gx, gy),
            6,
            RED.stroke_width(2),
        )))?;
        Ok(())
    }
}

pub fn run(args: &PlotArgs) -> anyhow::Result<()> {
    crate::run_args::refuse_existing_out(&args.out, args.overwrite)?;
    let mut emb = Embedding::load(&args.model)?;
    let env: EnvId = emb.spec.env_id.parse()?;
    let truth = GroundTruth::new(&env)?;
    match args.kind {
        PlotKind::KeyDoor2d => {
            if env != EnvId::KeyDoorV0 {
                anyhow::bail!("key-door2d needs a KeyDoor-v0 model, this one is for {env}");
            }
            if emb.dim() != 2 {
                anyhow::bail!(
                    "the model embeds into {} dimensions; train one with \"embedding_dim\": 2 in --config for this figure",
                    emb.dim()
                );
            }
            let flat: Vec<f32> = truth.observations.iter().flatten().copied().collect();
            let z = emb.encode(&flat)?;
            let points = (0..truth.len())
                .map(|i| (z.row(i)[0], z.row(i)[1], truth.observations[i][2] == 1.0))
                .collect();
            render_figure(&args.out, (720, 640), &KeyDoorScatter { points })?;
        }
        PlotKind::Heatmap => {
            let w = emb.spec.obs_dim;
            if args.goal.len() != w {
                anyhow::bail!(
                    "--goal needs {w} comma-separated values for {env} (e.g. {})",
                    if w == 3 { "9,3,1" } else { "20,20" }
                );
            }
            let space = mad_envs::Env::spec(&env.make()?).observation_space.clone();
            crate::envs_cmd::check_observation(&space, &args.goal, "--goal")?;
            // Cells with the goal's extra components (KeyDoor: its has_key).
            let states: Vec<&Vec<f32>> = truth
                .observations
                .iter()
                .filter(|o| o[2..] == args.goal[2..])
                .collect();
            let mut flat: Vec<f32> = states.iter().flat_map(|o| o.iter().copied()).collect();
            flat.extend_from_slice(&args.goal);
            let z = emb.encode(&flat)?;
            let g = z.row(states.len());
            let cells: Vec<(f32, f32, f32)> = states
                .iter()
                .enumerate()
                .map(|(i, o)| (o[0], o[1], emb.distance(z.row(i), g)))
                .collect();
            let lattice = env == EnvId::GridWorldV1;
            let goal: Vec<String> = args.goal.iter().map(|v| format!("{v}")).collect();
            let title = format!("{env}: learned distance to the goal ({})", goal.join(", "));
            render_figure(
                &args.out,
                (720, 680),
                &Heatmap {
                    cells,
                    unit: truth.step_unit().unwrap_or(1.0) as f32,
                    y_down: !lattice,
                    axis_unit: if lattice { "coordinate" } else { "cell" },
                    goal: (args.goal[0], args.goal[1]),
                    title,
                },
            )?;
        }
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
