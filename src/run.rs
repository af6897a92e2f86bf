//! `nimhd run` and `nimhd bench`: SPMHD scenes.
use clap::Args;

#[derive(Args)]
pub struct RunArgs {}

#[derive(Args)]
pub struct BenchArgs {}

pub fn run(_args: RunArgs) -> anyhow::Result<()> {
    anyhow::bail!("nimhd run is not built yet")
}

pub fn bench(_args: BenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("nimhd bench is not built yet")
}
