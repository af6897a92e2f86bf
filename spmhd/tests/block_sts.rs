//! Split Ohmic/ambipolar diffusion (STS, RKL2) inside block timesteps (issue 11;
//! `integrate::block`, "Split diffusion"): the diffusion advances every particle over dt_max at
//! each interval start, the bins come from the other limits.
#![allow(clippy::needless_range_loop)]
mod common;
use common::*;
use spmhd::config::Timestepping;
use spmhd::integrate::BlockIntegrator;
use spmhd::scene::Scene;
use spmhd::setups::waves::sine_amplitude;
use spmhd::simulation::Simulation;
use std::f64::consts::PI;

fn err(sim: &Simulation, key: &str) -> f64 {
    sim.errors()
        .into_iter()
        .find(|(k, _)| k == key)
        .unwrap_or_else(|| panic!("no error `{key}`"))
        .1
}

/// What a run to its end did: substeps, evaluations of all particles (particle-steps / N),
/// split-diffusion evaluations, deepest and shallowest bins seen.
#[derive(Debug, Default, Clone, Copy)]
struct Cost {
    steps: usize,
    force_evals: f64,
    diffusion_evals: usize,
    bin_min: u8,
    bin_max: u8,
}

fn run_to_end(sim: &mut Simulation) -> Cost {
    let mut c = Cost {
        bin_min: u8::MAX,
        ..Cost::default()
    };
    let n = sim.particles.len() as f64;
    let ps0 = sim.particle_steps;
    while !sim.finished() {
        let r = sim.advance(None).unwrap();
        c.steps += 1;
        c.diffusion_evals += r.diffusion_evaluations;
        c.bin_min = c.bin_min.min(r.bin_min);
        c.bin_max = c.bin_max.max(r.bin_max);
    }
    // Particle-steps include the evaluation of all that opens each interval after its diffusion.
    c.force_evals = (sim.particle_steps - ps0) as f64 / n;
    c
}

/// The block integrator rebuilt after the particles were edited and re-evaluated (the bins start
/// from the new own steps).
fn re_evaluate(sim: &mut Simulation) {
    let ph = sim.scene.physics.clone();
    let ts = sim.scene.run.timestep.clone();
    if sim.block.is_some() {
        sim.particles.dt_own = vec![f64::INFINITY; sim.particles.len()];
    }
    sim.dt_next = spmhd::evaluate::derivs(&mut sim.particles, &sim.domain, &ph, &ts)
        .unwrap()
        .dt;
    if sim.block.is_some() {
        sim.block = Some(
            BlockIntegrator::new(
                &sim.particles,
                sim.scene.run.dt_max.unwrap(),
                0.0,
                sim.scene.run.dtmax_dratio,
            )
            .unwrap(),
        );
    }
}

/// The ambipolar wave-damping box of `examples/scenes/wavedamp.toml` at n_x = 16 with C_AD = 0.25
/// (η_A = 0.25: dt_A ≈ 1/5 of the Courant step) to t = 0.3, with `integrator` and `run` lines.
fn wave_box(integrator: &str, run: &str) -> Scene {
    let text = include_str!("../../examples/scenes/wavedamp.toml")
        .patch("nx = 32", "nx = 16")
        .patch("C_AD = 0.01", "C_AD = 0.25")
        .patch(
            "integrator = \"explicit\"",
            &format!("integrator = \"{integrator}\""),
        )
        .patch(
            "t_end = 0.5\ndt_fixed = 4e-3",
            &format!("t_end = 0.3\n{run}"),
        );
    Scene::from_toml(&text).unwrap()
}

/// Ambipolar wave damping, L2 of B_z,rms against the exact linear solution (sampled at interval
/// ends with bins, every step with global steps), for explicit block steps, RKL2 block steps
/// (dt_max = 0.0375, about 8 dt_A: one diffusion sweep per interval) and RKL2 global steps.
#[test]
fn ambipolar_wave_with_block_rkl2() {
    let block = "dt_max = 0.0375\ntimesteps = \"block\"";
    let mut rows = Vec::new();
    for (name, integ, run) in [
        ("explicit block", "explicit", block),
        ("rkl2 block", "rkl2", block),
        ("rkl2 global", "rkl2", "dt_max = 0.0375"),
    ] {
        let mut sim = Simulation::new(wave_box(integ, run)).unwrap();
        let c = run_to_end(&mut sim);
        let l2 = err(&sim, "L2_Bz_rms_exact");
        println!(
            "AD wave, {name}: {} substeps, {:.1} force evaluations of all, {} diffusion evaluations, \
             bins {}..{}, L2_Bz_rms_exact = {l2:.4e}",
            c.steps, c.force_evals, c.diffusion_evals, c.bin_min, c.bin_max
        );
        let m = sim.particles.mhd.as_ref().unwrap();
        let bz_rms = (m.b.iter().map(|b| b[2] * b[2]).sum::<f64>() / m.b.len() as f64).sqrt();
        rows.push((c, l2, bz_rms));
    }
    let ((ce, le, _), (cb, lb, bz), (_, lg, _)) = (rows[0], rows[1], rows[2]);
    // Against the exact linear solution every run must be within 10 % of the final B_z,rms.
    for (c, l) in [le, lb, lg]
        .iter()
        .zip(["explicit block", "rkl2 block", "rkl2 global"])
    {
        println!("{l}: L2 {c:.3e} (tolerance 0.1 × final B_z,rms {bz:.3e})");
        assert!(*c <= 0.1 * bz, "{l}: {c:e}");
    }
    // Same accuracy: RKL2 inside bins within 1.5× global RKL2 and 1.5× explicit block (Strang
    // over dt_max: an O(Δ²) splitting error, of the size of RKL2's own over its super-step).
    println!(
        "rkl2 block / rkl2 global = {:.3}, rkl2 block / explicit block = {:.3} (tolerance 1.5 each)",
        lb / lg,
        lb / le
    );
    assert!(lb <= 1.5 * lg && lb <= 1.5 * le);
    // Fewer diffusion evaluations than explicit block steps, whose every substep evaluates the
    // diffusion with the force of all particles (all in one bin here). Measured 80 against 128
    // (Δ = 8 dt_A; the saving grows as √(Δ/dt_A)); the bins leave dt_A: 32 substeps and 40
    // evaluations of all against 128.
    println!(
        "diffusion evaluations: rkl2 block {} vs explicit block {:.0} (tolerance: ≤ 0.75×); \
         evaluations of all {:.0} vs {:.0} (tolerance ≤ 1/3)",
        cb.diffusion_evals, ce.force_evals, cb.force_evals, ce.force_evals
    );
    assert!((cb.diffusion_evals as f64) <= 0.75 * ce.force_evals);
    assert!(3.0 * cb.force_evals <= ce.force_evals);
}
