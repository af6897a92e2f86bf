//! `nimhd`: command-line front end for the `nicil` coefficient library and the `spmhd` harness.
//!
//! One subcommand per job; each lives in its own module so that it can grow on its own.
use clap::{Parser, Subcommand};

mod bench_gravity;
mod collapse_plot;
mod common;
mod config_cmd;
mod converge;
mod figure;
mod laws;
mod nicil_converge;
mod plot;
mod point;
mod render;
mod run;
mod table;

#[derive(Parser)]
#[command(
    name = "nimhd",
    version,
    about = "Non-ideal MHD coefficients (NICIL port) and SPMHD runs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Parsed once per process: the size of the largest variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Tabulate η_OR, η_HE, η_AD, conductivities and the ionisation over a list or grid of (ρ, T, B).
    Table(table::TableArgs),
    /// Report one (ρ, T, B) state: composition, densities, grain charges, σ's and their carriers, η, timesteps.
    Point(point::PointArgs),
    /// Draw η, number densities (along one axis) or η maps (over two axes) to PNG or SVG.
    Plot(plot::PlotArgs),
    /// Print the default NICIL configuration as commented TOML (--defaults), or check a file (--check).
    Config(config_cmd::ConfigArgs),
    /// Run an SPMHD scene (TOML) with progress, a per-step log, dumps and an error report.
    Run(run::RunArgs),
    /// Time a built-in SPMHD benchmark problem.
    Bench(run::BenchArgs),
    /// Error against run time of the explicit, STS and RKL2 Ohmic integrators (CSV).
    Converge(converge::ConvergeArgs),
    /// Column density or a slice of a Phantom-format dump, with the field direction, to PNG or SVG.
    Render(render::RenderArgs),
    /// ρ_max(t), |B|(ρ_max) and CPU time(t) of finished collapse runs, from their logs, to PNG or SVG.
    CollapsePlot(collapse_plot::CollapsePlotArgs),
}

fn main() -> std::process::ExitCode {
    // Substeps free and reallocate O(N) buffers: keep the memory rather than fault it back in.
    spmhd::memory::keep_freed_memory();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Table(args) => table::run(args),
        Command::Point(args) => point::run(args),
        Command::Plot(args) => plot::run(args),
        Command::Config(args) => config_cmd::run(args),
        Command::Run(args) => run::run(args),
        Command::Bench(args) => run::bench(args),
        Command::Converge(args) => converge::run(args),
        Command::Render(args) => render::run(args),
        Command::CollapsePlot(args) => collapse_plot::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("nimhd: error: {e:#}");
            // Unusable arguments or input files exit with 2, like clap's own usage errors.
            if e.downcast_ref::<common::InputError>().is_some() {
                std::process::ExitCode::from(2)
            } else {
                std::process::ExitCode::FAILURE
            }
        }
    }
}
