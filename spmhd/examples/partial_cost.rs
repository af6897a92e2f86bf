//! Cost of one block-timestep evaluation against the fraction of active particles: the part
//! of a substep that does not shrink with the active set (the O(N) floor) sets how deep the bins
//! of a collapse can go before the scheduler stops paying.
//!
//!     cargo run --release -p spmhd --example partial_cost -- [np] [repeats] [scene] [fractions]
//!
//! `scene`: `evrard` (self-gravity, adiabatic; default) or `network` (an isothermal MHD slab with
//! nicil's network η per particle); `fractions` e.g. `1,0.01` (default 1,0.1,0.01,0.001). Prints, per active fraction, the wall time per evaluation
//! and per active particle. Timings on a shared machine are noisy: compare rows of one run.
//!
//!     cargo run --release -p spmhd --example partial_cost -- scene FILE.toml [DUMP]
//!
//! runs a scene file to its end (the threads from `RAYON_NUM_THREADS`) and prints the wall time of
//! each evaluation stage and of the block integrator's own work (`evaluate::stage_times`), in
//! seconds and µs per particle-step; "rest" is the run's CPU time not in a stage (logging,
//! diagnostics, dumps, and any second thread's time).
use spmhd::evaluate::evaluate;
use spmhd::scene::Scene;
use spmhd::simulation::Simulation;
use spmhd::state::ActiveSet;
use std::time::Instant;

fn scene(kind: &str, np: usize) -> Scene {
    let text = match kind {
        "network" => format!(
            r#"
[setup]
type = "sine_decay"
nx = {}
slab = 6
amplitude = 0.001
[physics]
kernel = "cubic"
eos = {{ type = "isothermal", cs = 1.0 }}
viscosity = {{ type = "none" }}
[physics.mhd]
resistivity = {{ type = "none" }}
[physics.mhd.nonideal]
eta = {{ type = "network" }}
units = {{ udist = 1e14, umass = 1e30, utime = 5e9 }}
[run]
t_end = 1.0
dt_max = 0.1
timesteps = "block"
"#,
            (np / 36).max(8)
        ),
        _ => format!(
            r#"
[setup]
type = "evrard"
np = {np}
u = 0.05
[physics]
kernel = "cubic"
eos = {{ type = "adiabatic", gamma = 1.6666666666666667 }}
viscosity = {{ type = "cullen_dehnen" }}
[physics.gravity]
theta = 0.5
[run]
t_end = 1.0
dt_max = 0.1
timesteps = "block"
"#
        ),
    };
    Scene::from_toml(&text).expect("scene")
}

/// Run a scene file to its end (from a dump if given) and print the per-stage split.
fn run_scene(path: &str, dump: Option<&String>) {
    let text = std::fs::read_to_string(path).expect("scene file");
    let scene = Scene::from_toml(&text).expect("scene");
    let mut sim = match dump {
        Some(d) => Simulation::from_dump(scene, std::path::Path::new(d)).expect("restart"),
        None => Simulation::new(scene).expect("simulation"),
    };
    let cpu0 = spmhd::diagnostics::collapse::process_cpu_seconds().unwrap_or(0.0);
    let t0 = Instant::now();
    let summary = sim.run(|_, _| {}).expect("run");
    let wall = t0.elapsed().as_secs_f64();
    let cpu = spmhd::diagnostics::collapse::process_cpu_seconds().unwrap_or(0.0) - cpu0;
    for l in summary.lines.iter().filter(|l| l.starts_with("result")) {
        println!("{l}");
    }
    let ps = sim.particle_steps.max(1) as f64;
    println!(
        "# {} particles, {} particle-steps, rayon threads {}, wall {wall:.2} s, cpu {cpu:.2} s",
        sim.particles.len(),
        sim.particle_steps,
        rayon::current_num_threads()
    );
    println!("stage,wall_s,us_per_particle_step");
    let mut sum = 0.0;
    for (name, s) in spmhd::evaluate::stage_times::seconds() {
        if name != "gravity_tree" {
            sum += s; // gravity_tree is a part of gravity
        }
        println!("{name},{s:.3},{:.3}", s * 1e6 / ps);
    }
    println!(
        "rest_of_wall,{:.3},{:.3}",
        wall - sum,
        (wall - sum) * 1e6 / ps
    );
    println!("cpu_total,{cpu:.3},{:.3}", cpu * 1e6 / ps);
    println!(
        "substep_active_from,substeps,particle_steps,wall_s,ms_per_substep,us_per_particle_step"
    );
    for (lo, k, a, s) in spmhd::evaluate::stage_times::substeps() {
        println!(
            "{lo},{k},{a},{s:.3},{:.3},{:.3}",
            s * 1e3 / k as f64,
            s * 1e6 / a.max(1) as f64
        );
    }
    println!(
        "substep_active_from,{}",
        spmhd::evaluate::stage_times::NAMES.join(",")
    );
    for (lo, s) in spmhd::evaluate::stage_times::substep_stages() {
        let row: Vec<String> = s.iter().map(|t| format!("{t:.3}")).collect();
        println!("{lo},{}", row.join(","));
    }
    let (it, np) = spmhd::evaluate::stage_times::iterations();
    println!(
        "# h-rho Newton iterations: {it} over {np} particle iterations, {:.3} per particle",
        it as f64 / np.max(1) as f64
    );
}

fn main() {
    spmhd::memory::keep_freed_memory();
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("scene") {
        run_scene(args.get(2).expect("scene FILE.toml"), args.get(3));
        return;
    }
    let np: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20_000);
    let repeats: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
    let kind = args.get(3).map(String::as_str).unwrap_or("evrard");
    let sim = Simulation::new(scene(kind, np)).expect("simulation");
    let n = sim.particles.len();
    let (ph, ts) = (&sim.scene.physics, &sim.scene.run.timestep);
    println!(
        "# {kind}: {n} particles, {repeats} evaluations per row, rayon threads {}",
        rayon::current_num_threads()
    );
    println!("active_fraction,active,ms_per_evaluation,us_per_active_particle");
    let fracs: Vec<f64> = match args.get(4) {
        Some(list) => list
            .split(',')
            .map(|f| f.parse().expect("fraction"))
            .collect(),
        None => vec![1.0, 0.1, 0.01, 0.001],
    };
    for frac in fracs {
        let k = ((n as f64 * frac).round() as usize).max(1);
        // Every (n/k)-th particle: scattered through the volume, as the densest (deepest-bin)
        // particles of a collapse are not, which makes this the costlier case for the gathers.
        let step = n / k;
        let active: Vec<u32> = (0..k).map(|i| (i * step) as u32).collect();
        let set = if k == n {
            ActiveSet::all(n)
        } else {
            ActiveSet::some(n, active).expect("active set")
        };
        let mut p = sim.particles.clone();
        let t0 = Instant::now();
        for _ in 0..repeats {
            evaluate(&mut p, &set, &sim.domain, ph, ts).expect("evaluation");
        }
        let ms = t0.elapsed().as_secs_f64() * 1e3 / repeats as f64;
        println!("{frac},{k},{ms:.3},{:.3}", ms * 1e3 / k as f64);
    }
}
