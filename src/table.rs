//! `nimhd table`: coefficients over a list of points.
use clap::Args;

#[derive(Args)]
pub struct TableArgs {}

pub fn run(_args: TableArgs) -> anyhow::Result<()> {
    anyhow::bail!("nimhd table is not built yet")
}
