//! `nimhd run` and `nimhd bench`: SPMHD scenes.
use anyhow::{bail, Context};
use clap::Args;
use spmhd::scene::Scene;
use spmhd::simulation::Simulation;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args)]
pub struct RunArgs {
    /// Scene file (TOML): setup, physics, run control, output.
    pub scene: PathBuf,
    /// Continue from a dump written by an earlier run of the same scene.
    #[arg(long)]
    pub restart: Option<PathBuf>,
    /// Worker threads (default: rayon's choice, all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Args)]
pub struct BenchArgs {
    /// Benchmark problem: `spmhd-wave` (30 720-particle close-packed Alfvén wave, Wendland C4),
    /// `gravity` (tree gravity on a uniform sphere) or `tree-neighbours` (tree vs cell list).
    pub problem: String,
    /// Threads to time (default: 1 and 2).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Timed steps per measurement.
    #[arg(long, default_value_t = 10)]
    pub steps: u64,
    /// Particles along x (32 gives 30 720).
    #[arg(long, default_value_t = 32)]
    pub nx: usize,
    /// Particles for `gravity` and `tree-neighbours` (default 100 000).
    #[arg(long)]
    pub n: Option<usize>,
    /// Opening angle for `gravity` (default 0.5, Phantom's tree_accuracy).
    #[arg(long)]
    pub theta: Option<f64>,
    /// `gravity`: also time N = 1e4 … 1e6 and print the cost exponent.
    #[arg(long)]
    pub scaling: bool,
    /// `gravity`: the density profile, `uniform` (default) or `r2` (ρ ∝ r⁻², 10⁶ central
    /// contrast), the latter with the refit-versus-rebuild comparison after a drift.
    #[arg(long)]
    pub profile: Option<String>,
    /// `gravity`: time and measure the error of the walk's group sizes and expansion ratios.
    #[arg(long)]
    pub tune: bool,
}

pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.scene)
        .with_context(|| format!("reading {}", args.scene.display()))?;
    let scene =
        Scene::from_toml(&text).with_context(|| format!("scene {}", args.scene.display()))?;
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(n) = args.threads {
            if n == 0 {
                bail!("--threads 0: need at least one thread");
            }
            b = b.num_threads(n);
        }
        b.build()?
    };
    pool.install(|| run_scene(scene, &args))
}

fn run_scene(scene: Scene, args: &RunArgs) -> anyhow::Result<()> {
    let mut sim = match &args.restart {
        Some(d) => Simulation::from_dump(scene.clone(), d)
            .with_context(|| format!("restarting from {}", d.display()))?,
        None => Simulation::new(scene.clone())?,
    };
    let t_end = scene.run.t_end;
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:40}] t = {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    };
    let summary = sim.run(|sim, rec| {
        bar.set_position((1000.0 * sim.time / t_end) as u64);
        bar.set_message(format!(
            "{:.4} dt = {:.3e} ({})",
            sim.time,
            rec.dt,
            rec.limit.name()
        ));
    })?;
    bar.finish_and_clear();
    for l in &summary.lines {
        println!("{l}");
    }
    println!(
        "log {} ; final dump {}",
        summary.log.display(),
        summary.final_dump.display()
    );
    Ok(())
}

/// The benchmark scene of issue 5: 30 720-particle close-packed wave, Wendland C4, ρ = 1, B = x̂,
/// c_s = 1, v_z = 0.01 sin 2πx, Cullen–Dehnen α, α_B = 1 (Price 2018), cleaning on.
fn wave_scene(nx: usize) -> anyhow::Result<Scene> {
    let text = format!(
        r#"
[setup]
type = "standing_alfven"
nx = {nx}
amplitude = 0.01
[physics]
kernel = "wendland_c4"
eos = {{ type = "isothermal", cs = 1.0 }}
viscosity = {{ type = "cullen_dehnen" }}
[physics.mhd]
resistivity = {{ type = "price2018", alpha_b = 1.0 }}
cleaning = {{}}
[run]
t_end = 1e30
"#
    );
    Ok(Scene::from_toml(&text)?)
}

pub fn bench(args: BenchArgs) -> anyhow::Result<()> {
    if let Some(r) = crate::bench_gravity::dispatch(&args) {
        return r;
    }
    if args.problem != "spmhd-wave" {
        bail!(
            "unknown benchmark problem `{}` (known: spmhd-wave, gravity, tree-neighbours)",
            args.problem
        );
    }
    if args.steps == 0 {
        bail!("--steps 0: need at least one step");
    }
    let threads: Vec<usize> = match args.threads {
        Some(0) => bail!("--threads 0: need at least one thread"),
        Some(n) => vec![n],
        None => vec![1, 2],
    };
    let mut base = None;
    for &n in &threads {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build()?;
        let (us, np, setup_s, dens_it) =
            pool.install(|| -> anyhow::Result<(f64, usize, f64, usize)> {
                let t0 = Instant::now();
                let mut sim = Simulation::new(wave_scene(args.nx)?)?;
                let setup_s = t0.elapsed().as_secs_f64();
                // One untimed step to warm caches and settle h.
                sim.advance(None)?;
                let t1 = Instant::now();
                let mut dens_it = 0;
                for _ in 0..args.steps {
                    dens_it = dens_it.max(sim.advance(None)?.density_iterations);
                }
                let secs = t1.elapsed().as_secs_f64();

                let np = sim.particles.len();
                Ok((
                    secs * 1e6 / (np as f64 * args.steps as f64),
                    np,
                    setup_s,
                    dens_it,
                ))
            })?;
        let speedup = base.map(|b: f64| b / us);
        if base.is_none() {
            base = Some(us);
        }
        println!(
            "spmhd-wave: {np} particles, {n} thread(s), {} steps: {us:.2} µs per particle per step{} (setup + first derivs {setup_s:.2} s, h-rho iterations per step ≤ {dens_it})",
            args.steps,
            speedup.map(|s| format!(", speed-up {s:.2}x")).unwrap_or_default()
        );
    }
    Ok(())
}
