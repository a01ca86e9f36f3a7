//! `mad embed plot` (filled in below).

use clap::Args;

#[derive(Debug, Args)]
pub struct PlotArgs {}

pub fn run(_args: &PlotArgs) -> anyhow::Result<()> {
    anyhow::bail!("not yet")
}
