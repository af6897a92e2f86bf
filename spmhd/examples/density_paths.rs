//! CPU time of the density loop (h–ρ with ζ) and of the gradients on each vector path,
//! alternated in one process so that the machine's load falls on all paths alike.
//!
//!     cargo run --release -p spmhd --example density_paths -- SCENE.toml DUMP [rounds] [paths]
//!
//! Restarts `SCENE` (cubic kernel, cell list) from `DUMP`, evaluates all rates once (converged h),
//! then per round and per path of `paths` (default `avx2,avx512`) runs `density_h_zeta` and
//! `gradients` over all particles on a copy, and prints per path the process CPU time of each
//! stage per particle and whether h, ρ, Ω, ζ, the lists and the gradients are bitwise those of
//! the first path.
use spmhd::diagnostics::collapse::process_cpu_seconds;
use spmhd::evaluate::derivs;
use spmhd::gravity::Softening;
use spmhd::kernel::{CubicM4, KernelKind};
use spmhd::neighbours::CellList;
use spmhd::scene::Scene;
use spmhd::simd::SimdPath;
use spmhd::simulation::Simulation;
use spmhd::sph::density::{density_h_zeta_with, gradients_with, recover_b};
use spmhd::state::Particles;

fn bits(p: &Particles, lists: &[&spmhd::neighbours::NeighbourList]) -> Vec<u64> {
    let mut v: Vec<u64> =
        p.h.iter()
            .chain(&p.rho)
            .chain(&p.omega)
            .chain(&p.divv)
            .chain(&p.ddivvdt)
            .chain(p.curlv.iter().flatten())
            .map(|x| x.to_bits())
            .collect();
    if let Some(g) = p.gravity.as_ref() {
        v.extend(g.zeta.iter().map(|x| x.to_bits()));
    }
    if let Some(m) = p.mhd.as_ref() {
        let it = m
            .divb
            .iter()
            .chain(m.curlb.iter().flatten())
            .chain(&m.gradb);
        v.extend(it.map(|x| x.to_bits()));
    }
    for l in lists {
        v.extend(l.start.iter().map(|&s| s as u64));
        v.extend(l.j.iter().map(|&j| j as u64));
    }
    v
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "density_paths SCENE.toml DUMP [rounds] [paths]";
    let text = std::fs::read_to_string(args.get(1).expect(usage)).expect("scene file");
    let scene = Scene::from_toml(&text).expect("scene");
    let dump = std::path::Path::new(args.get(2).expect(usage));
    let rounds: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(10);
    let paths: Vec<SimdPath> = args
        .get(4)
        .map(String::as_str)
        .unwrap_or("avx2,avx512")
        .split(',')
        .map(|s| SimdPath::named(s).expect("path: scalar, avx2 or avx512"))
        .collect();
    let mut sim = Simulation::from_dump(scene, dump).expect("restart");
    let (ph, ts) = (sim.scene.physics.clone(), sim.scene.run.timestep.clone());
    assert!(ph.kernel == KernelKind::Cubic, "cubic kernel only");
    derivs(&mut sim.particles, &sim.domain, &ph, &ts).expect("evaluation");
    let soft = ph.gravity.is_some().then(|| Softening::for_kind(ph.kernel));
    let need_ddivv = !sim.particles.ddivvdt.is_empty();
    let n = sim.particles.len();
    let mut cpu = vec![[0.0f64; 2]; paths.len()];
    let mut same = vec![true; paths.len()];
    let mut reference = None;
    let mut pairs = 0;
    for _ in 0..rounds {
        for (k, &path) in paths.iter().enumerate() {
            let mut p = sim.particles.clone();
            let t0 = process_cpu_seconds().unwrap_or(0.0);
            let (gather, _) = density_h_zeta_with::<CubicM4, CellList>(
                path,
                &mut p,
                &sim.domain,
                ph.hfact(),
                ph.tol_h,
                soft.as_ref(),
            )
            .expect("density");
            let t1 = process_cpu_seconds().unwrap_or(0.0);
            recover_b(&mut p);
            let list = gradients_with::<CubicM4>(path, &mut p, &gather, &sim.domain, need_ddivv);
            let t2 = process_cpu_seconds().unwrap_or(0.0);
            cpu[k][0] += t1 - t0;
            cpu[k][1] += t2 - t1;
            pairs = gather.j.len();
            let b = bits(&p, &[&gather, &list]);
            match &reference {
                None => reference = Some(b),
                Some(r) => same[k] &= *r == b,
            }
        }
    }
    println!(
        "# {n} particles, {pairs} gather pairs, {rounds} rounds, rayon threads {}",
        rayon::current_num_threads()
    );
    println!("path,density_h_us_per_particle,gradients_us_per_particle,bitwise_same");
    for (k, path) in paths.iter().enumerate() {
        let s = |i: usize| cpu[k][i] / rounds as f64 * 1e6 / n as f64;
        println!("{path:?},{:.4},{:.4},{}", s(0), s(1), same[k]);
    }
}
