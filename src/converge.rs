//! `nimhd converge`: error against run time of the Ohmic/ambipolar time integrators on a
//! diffusion-dominated decay.
//!
//! Problem: the `sine_decay` setup on a close-packed slab (n_x × 6 × 6, cubic kernel, isothermal
//! c_s = 1, constant α = 1 viscosity, no artificial resistivity), B_z = A sin 2πx, Ohmic η_O chosen per ratio R so that
//! dt_Courant/dt_O = R (dt_O = C_diff h²/η_O), run to ηk²t = `efolds`. For each R:
//! * `explicit`: dt_O limits the step (R times more steps than the super-step);
//! * `sts`: AAG96 Chebyshev sub-cycles of the split Ohmic operator over each Courant step (spec §7);
//! * `rkl2`: RKL2 stages, super-steps of at most 25 dt_O (the default cap);
//! * `name@R`: either with the super-step cap `max_ratio = R` (`rkl2@inf`: one super-step per
//!   Courant step).
//!
//! Errors: the projected amplitude against A e^{−ηk²t} (`err_analytic`: spatial + temporal), and
//! against the explicit run at the same R (`err_vs_explicit`: the integrator's own error, since the
//! explicit run at dt ≤ dt_O has negligible time error). Wall time covers the stepping only.
//!
//! The viscosity and the default 0.5 e-fold keep the runs short of a grid-scale instability of
//! the inviscid lattice at rest (seen with B = 0 too: v_max from 7e-13 at t = 0.5 to 0.1 c_s at
//! t = 1.9, n_x = 64, no viscosity), which otherwise lowers the Courant step of the longest
//! (R = 1) runs.
use crate::figure::{self, Drawing};
use anyhow::{bail, Context};
use clap::Args;
use plotters::coord::Shift;
use plotters::prelude::*;
use spmhd::scene::Scene;
use spmhd::setups::waves::sine_amplitude;
use spmhd::simulation::Simulation;
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args)]
pub struct ConvergeArgs {
    /// Ratios dt_Courant/dt_diff to run (comma separated).
    #[arg(long, value_delimiter = ',', default_value = "1,2,5,10,20,50,100,200")]
    pub ratios: Vec<f64>,
    /// Integrators to run besides `explicit` (always run: it is the reference of err_vs_explicit):
    /// `sts`, `rkl2`, or either with a super-step cap `name@R` (`max_ratio = R`, in dt_diff; `@inf`
    /// lifts rkl2's default cap of 25).
    #[arg(long, value_delimiter = ',', default_value = "sts,rkl2,rkl2@inf")]
    pub integrators: Vec<String>,
    /// Particles along x of the slab (6 × 6 across).
    #[arg(long, default_value_t = 64)]
    pub nx: usize,
    /// e-folds of decay of the mode to run for.
    #[arg(long, default_value_t = 0.5)]
    pub efolds: f64,
    /// CSV output.
    #[arg(long, default_value = "out/converge.csv")]
    pub out: PathBuf,
    /// Figure (.svg or .png): error against wall time, one line per integrator through the ratios.
    #[arg(long, default_value = "out/converge.svg")]
    pub figure: PathBuf,
    /// Worker threads (default: rayon's choice).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Instead: nicil's error against cost (NRtol, polishing, warm/cold, table resolution) to
    /// `data/nicil_error_cost.csv` and `data/figures/nicil_table_error_cost.svg` (and `.png`).
    #[arg(long)]
    pub nicil: bool,
}

/// `name` or `name@R` → (integrator, max_ratio).
fn variant(spec: &str) -> anyhow::Result<(&str, Option<f64>)> {
    let (name, cap) = match spec.split_once('@') {
        Some((n, c)) => {
            let r: f64 = c
                .parse()
                .with_context(|| format!("`{c}` is not a number"))?;
            (n, Some(r))
        }
        None => (spec, None),
    };
    if !matches!(name, "sts" | "rkl2") {
        bail!("`{name}` is not one of sts, rkl2");
    }
    Ok((name, cap))
}

fn scene(nx: usize, eta: f64, spec: &str, t_end: f64) -> anyhow::Result<Scene> {
    let (integrator, cap) = if spec == "explicit" {
        ("explicit", None)
    } else {
        variant(spec)?
    };
    let cap = match cap {
        Some(r) if r.is_infinite() => "max_ratio = inf".to_string(),
        Some(r) => format!("max_ratio = {r:e}"),
        None => String::new(),
    };
    let text = format!(
        r#"
[setup]
type = "sine_decay"
nx = {nx}
slab = 6
amplitude = 0.001
[physics]
kernel = "cubic"
eos = {{ type = "isothermal", cs = 1.0 }}
viscosity = {{ type = "constant", alpha = 1.0 }}
[physics.mhd]
resistivity = {{ type = "none" }}
[physics.mhd.nonideal]
eta = {{ type = "semi_constant", C_OR = {eta:e} }}
integrator = "{integrator}"
{cap}
[run]
t_end = {t_end:e}
"#
    );
    Ok(Scene::from_toml(&text)?)
}

struct Row {
    steps: u64,
    devals: usize,
    wall: f64,
    amp: f64,
    exact: f64,
}

fn run_one(nx: usize, eta: f64, integrator: &str, t_end: f64) -> anyhow::Result<Row> {
    let mut sim = Simulation::new(scene(nx, eta, integrator, t_end)?)?;
    let t0 = Instant::now();
    let mut devals = 0;
    while !sim.finished() {
        devals += sim
            .advance(None)
            .with_context(|| format!("{integrator} at t = {}", sim.time))?
            .diffusion_evaluations;
    }
    let wall = t0.elapsed().as_secs_f64();
    let k = 2.0 * std::f64::consts::PI;
    Ok(Row {
        steps: sim.step,
        devals,
        wall,
        amp: sine_amplitude(&sim.particles, -0.5),
        exact: 0.001 * (-eta * k * k * sim.time).exp(),
    })
}

pub fn run(args: ConvergeArgs) -> anyhow::Result<()> {
    if args.nicil {
        return crate::nicil_converge::run(
            std::path::Path::new("data/nicil_error_cost.csv"),
            std::path::Path::new("data/figures/nicil_table_error_cost.svg"),
        );
    }
    figure::is_svg(&args.figure)?;
    if args.ratios.iter().any(|r| !(*r >= 1.0 && r.is_finite())) {
        bail!("--ratios {:?}: every ratio must be ≥ 1", args.ratios);
    }
    if !(args.efolds > 0.0 && args.efolds.is_finite()) {
        bail!("--efolds {}: must be > 0", args.efolds);
    }
    // The scene's own validation checks each cap (max_ratio ≥ 1) before any run starts.
    for v in &args.integrators {
        scene(args.nx, 1.0, v, 1.0).with_context(|| format!("--integrators {v}"))?;
    }
    if args.nx < 8 {
        bail!("--nx {}: must be ≥ 8", args.nx);
    }
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        if n == 0 {
            bail!("--threads 0: need at least one thread");
        }
        b = b.num_threads(n);
    }
    let pool = b.build()?;
    for f in [&args.out, &args.figure] {
        if let Some(d) = f.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
    }
    let mut csv = std::fs::File::create(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    writeln!(
        csv,
        "ratio,integrator,eta,steps,full_evaluations,diffusion_evaluations,wall_s,amplitude,amplitude_exact,err_analytic,err_vs_explicit"
    )?;
    let mut points: Vec<(String, f64, f64, f64)> = Vec::new();
    pool.install(|| -> anyhow::Result<()> {
        // Probe dt_C and dt_O at η = 1 (dt_O ∝ 1/η, dt_C independent of η).
        let probe = Simulation::new(scene(args.nx, 1.0, "explicit", 1.0)?)?;
        let (dtc, dto1) = (probe.dt_next.courant, probe.dt_next.ohmic);
        let k2 = 4.0 * std::f64::consts::PI.powi(2);
        println!(
            "sine decay, {} particles, dt_Courant = {dtc:.4e}; {} e-fold(s)",
            probe.particles.len(),
            args.efolds
        );
        println!("ratio integrator    steps  diff.evals  wall[s]   err_analytic  err_vs_explicit");
        for &r in &args.ratios {
            let eta = r * dto1 / dtc;
            let t_end = args.efolds / (eta * k2);
            let ex = run_one(args.nx, eta, "explicit", t_end)?;
            let names =
                std::iter::once("explicit").chain(args.integrators.iter().map(|s| s.as_str()));
            for name in names {
                let row = if name == "explicit" {
                    Row { ..ex }
                } else {
                    run_one(args.nx, eta, name, t_end)?
                };
                let ea = (row.amp / row.exact - 1.0).abs();
                let ee = (row.amp / ex.amp - 1.0).abs();
                writeln!(
                    csv,
                    "{r},{name},{eta:e},{},{},{},{:.6},{:.9e},{:.9e},{ea:.6e},{ee:.6e}",
                    row.steps,
                    row.steps + 1,
                    row.devals,
                    row.wall,
                    row.amp,
                    row.exact
                )?;
                points.push((name.to_string(), r, row.wall, ea));
                println!(
                    "{r:>5} {name:<10} {:>7} {:>11} {:>8.3} {ea:>14.4e} {ee:>16.4e}",
                    row.steps, row.devals, row.wall
                );
            }
        }
        Ok(())
    })?;
    println!("csv {}", args.out.display());
    figure::save(&args.figure, (900, 600), &Figure { points: &points })
        .with_context(|| format!("writing {}", args.figure.display()))?;
    println!("figure {}", args.figure.display());
    Ok(())
}

/// Error against wall time, log–log: one line per integrator through its ratios, each point labelled
/// with its dt_Courant/dt_diff.
struct Figure<'a> {
    /// (integrator, ratio, wall [s], err_analytic)
    points: &'a [(String, f64, f64, f64)],
}

impl Drawing for Figure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()> {
        let points: Vec<figure::CostPoint> = self
            .points
            .iter()
            .map(|p| figure::CostPoint {
                series: &p.0,
                cost: p.2,
                error: p.3,
                label: format!("{}", p.1),
            })
            .collect();
        let axes = figure::CostAxes {
            caption: "Sine decay: error against wall time (labels: dt_Courant/dt_diff)",
            x_desc: "wall time [s]",
            y_desc: "relative amplitude error vs exp(-η k² t)",
            x_decades: 12.0,
            y_decades: 12.0,
            empty: "nothing to plot: no run has a positive wall time and error",
        };
        figure::error_cost_chart(root, &axes, &points)
    }
}
