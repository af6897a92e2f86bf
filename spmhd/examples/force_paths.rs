//! CPU time of the force evaluation on each pair-sum path, alternated in one process so that the
//! machine's load falls on all paths alike.
//!
//!     cargo run --release -p spmhd --example force_paths -- SCENE.toml DUMP [rounds] [paths]
//!
//! Restarts `SCENE` from `DUMP`, evaluates all rates once (for the neighbour list), then runs
//! `force` over all particles `rounds` times (default 20) on each path of `paths` (default
//! `avx2,avx512`) in turn, and prints per path the process CPU time per evaluation and
//! per pair, and whether the rates are bitwise those of the first path.
use spmhd::diagnostics::collapse::process_cpu_seconds;
use spmhd::evaluate::derivs;
use spmhd::force::force_on_path;
use spmhd::kernel::CubicM4;
use spmhd::scene::Scene;
use spmhd::simulation::Simulation;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "force_paths SCENE.toml DUMP [rounds] [paths]";
    let text = std::fs::read_to_string(args.get(1).expect(usage)).expect("scene file");
    let scene = Scene::from_toml(&text).expect("scene");
    let dump = std::path::Path::new(args.get(2).expect(usage));
    let rounds: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(20);
    let paths: Vec<String> = args
        .get(4)
        .map(String::as_str)
        .unwrap_or("avx2,avx512")
        .split(',')
        .map(str::to_string)
        .collect();
    let mut sim = Simulation::from_dump(scene, dump).expect("restart");
    let (ph, ts) = (sim.scene.physics.clone(), sim.scene.run.timestep.clone());
    let info = derivs(&mut sim.particles, &sim.domain, &ph, &ts).expect("evaluation");
    let pairs = info.list.j.len();
    let bits = |p: &spmhd::state::Particles| -> Vec<u64> {
        let mut v: Vec<u64> = p.a.iter().flatten().map(|x| x.to_bits()).collect();
        if let Some(m) = p.mhd.as_ref() {
            v.extend(m.db_rho_dt.iter().flatten().map(|x| x.to_bits()));
        }
        v.extend(p.dt_own.iter().map(|x| x.to_bits()));
        v
    };
    let mut cpu = vec![0.0; paths.len()];
    let mut same = vec![true; paths.len()];
    let mut reference = None;
    for _ in 0..rounds {
        for (k, name) in paths.iter().enumerate() {
            let mut p = sim.particles.clone();
            let t0 = process_cpu_seconds().unwrap_or(0.0);
            force_on_path::<CubicM4>(name, &mut p, &info.list, &sim.domain, &ph, &ts)
                .unwrap_or_else(|| panic!("path {name} not available"));
            cpu[k] += process_cpu_seconds().unwrap_or(0.0) - t0;
            let b = bits(&p);
            match &reference {
                None => reference = Some(b),
                Some(r) => same[k] &= *r == b,
            }
        }
    }
    println!(
        "# {} particles, {pairs} pairs, {rounds} rounds, rayon threads {}",
        sim.particles.len(),
        rayon::current_num_threads()
    );
    println!("path,ms_per_evaluation,ns_per_pair,bitwise_same");
    for (k, name) in paths.iter().enumerate() {
        let s = cpu[k] / rounds as f64;
        println!(
            "{name},{:.3},{:.3},{}",
            s * 1e3,
            s * 1e9 / pairs as f64,
            same[k]
        );
    }
}
