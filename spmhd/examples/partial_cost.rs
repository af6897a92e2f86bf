//! Cost of one block-timestep evaluation against the fraction of active particles: the part
//! of a substep that does not shrink with the active set (the O(N) floor) sets how deep the bins
//! of a collapse can go before the scheduler stops paying.
//!
//!     cargo run --release -p spmhd --example partial_cost -- [np] [repeats] [scene] [fractions]
//!
//! `scene`: `evrard` (self-gravity, adiabatic; default) or `network` (an isothermal MHD slab with
//! nicil's network η per particle); `fractions` e.g. `1,0.01` (default 1,0.1,0.01,0.001). Prints, per active fraction, the wall time per evaluation
//! and per active particle. Timings on a shared machine are noisy: compare rows of one run.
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

fn main() {
    let args: Vec<String> = std::env::args().collect();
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
