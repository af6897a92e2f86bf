//! Split Ohmic/ambipolar diffusion (STS, RKL2) inside block timesteps (issue 11;
//! `integrate::block`, "Split diffusion"): the diffusion advances every particle over dt_max at
//! each interval start, the bins come from the other limits.
#![allow(clippy::needless_range_loop)]
mod common;
use common::*;
use spmhd::config::Timestepping;
use spmhd::integrate::BlockIntegrator;
use spmhd::scene::Scene;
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
    // Particle-steps (and the log's `active`) include the evaluation of all that opens each
    // interval after its diffusion.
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

/// `examples/scenes/wavedamp_block.toml` (the wave-damping box at n_x = 16 with C_AD = 0.25:
/// dt_A ≈ 1/5 of the Courant step, to t = 0.3) with `integrator` and `run` lines in place of its
/// RKL2 and block ones.
fn wave_box(integrator: &str, run: &str) -> Scene {
    let text = include_str!("../../examples/scenes/wavedamp_block.toml")
        .patch(
            "integrator = \"rkl2\"",
            &format!("integrator = \"{integrator}\""),
        )
        .patch("dt_max = 0.0375\ntimesteps = \"block\"", run);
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
            "AD wave, {name}: {} substeps, {:.1} evaluations of all, {} diffusion evaluations, \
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

/// The Ohmic sine decay (n_x = 32 slab) with η_O such that dt_C/dt_O = `ratio` (η from a probe's
/// dt_O ∝ 1/η), to η k² t = `efolds`, with `integrator` and the run's time-stepping lines; also
/// returns (η, t_end, dt_C).
fn stiff_decay(ratio: f64, efolds: f64, integrator: &str, run: &str) -> (Scene, f64, f64, f64) {
    let probe_eta = 1e-3;
    let iso = "{ type = \"isothermal\", cs = 1.0 }";
    let probe = Simulation::new(decay_scene(
        32,
        &format!("{{ type = \"semi_constant\", C_OR = {probe_eta:e} }}"),
        "explicit",
        1.0,
        iso,
    ))
    .unwrap();
    let (dtc, dto_probe) = (probe.dt_next.courant, probe.dt_next.ohmic);
    let eta = ratio * dto_probe * probe_eta / dtc;
    let t_end = efolds / (eta * 4.0 * PI * PI);
    let mut scene = decay_scene(
        32,
        &format!("{{ type = \"semi_constant\", C_OR = {eta:e} }}"),
        integrator,
        t_end,
        iso,
    );
    let patched: toml::Table = toml::from_str(run).unwrap();
    scene.run.dt_max = patched.get("dt_max").and_then(|v| v.as_float());
    if patched.get("timesteps").and_then(|v| v.as_str()) == Some("block") {
        scene.run.timesteps = Timestepping::Block;
    }
    scene.validate().unwrap();
    (scene, eta, t_end, dtc)
}

/// Diffusion-dominated decay: dt_C/dt_O = 200, to amplitude e^{−2}, 4 intervals of dt_max = t_end/4
/// (≈ 1 dt_C). Explicit block steps sit in the bin of dt_O; RKL2 block steps in the Courant bin.
/// Amplitude against A e^{−ηk²t}, against the explicit block run and the global RKL2 run.
#[test]
fn diffusion_dominated_decay_needs_far_fewer_substeps() {
    let (ratio, efolds) = (200.0, 2.0);
    let (probe, _, t_end, dtc) = stiff_decay(ratio, efolds, "explicit", "");
    drop(probe);
    let dt_max = t_end / 4.0;
    let block = format!("dt_max = {dt_max:e}\ntimesteps = \"block\"");
    let global = format!("dt_max = {dt_max:e}");
    println!("dt_C {dtc:.3e}, dt_max {dt_max:.3e}, t_end {t_end:.3e}");
    let mut rows = Vec::new();
    for (name, integ, run) in [
        ("explicit block", "explicit", &block),
        ("rkl2 block", "rkl2", &block),
        ("rkl2 global", "rkl2", &global),
    ] {
        let (scene, _, _, _) = stiff_decay(ratio, efolds, integ, run);
        let mut sim = Simulation::new(scene).unwrap();
        let c = run_to_end(&mut sim);
        let a = err(&sim, "bz_amplitude");
        let rel = err(&sim, "bz_amplitude_rel_err");
        println!(
            "{name}: {} substeps, {:.1} evaluations of all, {} diffusion evaluations, bins {}..{}, \
             amplitude {a:.6e}, rel err vs analytic {rel:.3e}",
            c.steps, c.force_evals, c.diffusion_evals, c.bin_min, c.bin_max
        );
        rows.push((c, a, rel));
    }
    let ((ce, ae, re), (cb, ab, rb), (_, ag, rg)) = (rows[0], rows[1], rows[2]);
    println!(
        "explicit/rkl2-block substeps = {:.1} (tolerance ≥ 100)",
        ce.steps as f64 / cb.steps as f64
    );
    assert!(ce.steps >= 100 * cb.steps);
    // The explicit run's error is the SPH second derivative's at n_x = 32 ((kh)², ~1e-2 at
    // e^{-2}); RKL2 (second order, super-steps of ≤ 25 dt_O) adds its own time error: within 2×
    // explicit + 1e-2 of the analytic amplitude, and within 2e-2 of the explicit and global runs.
    let (d_e, d_g) = ((ab / ae - 1.0).abs(), (ab / ag - 1.0).abs());
    println!(
        "rkl2 block rel err {rb:.3e} (tolerance 2 × {re:.3e} + 1e-2); vs explicit block {d_e:.3e}, \
         vs rkl2 global {d_g:.3e} (rel err there {rg:.3e}; tolerance 2e-2 each)"
    );
    assert!(rb <= 2.0 * re + 1e-2 && d_e <= 2e-2 && d_g <= 2e-2);
}

/// Stability at η ≫ h c_s: dt_C/dt_O = 2000 (η_O ≈ 800 h c_s), 1e-6 A of lattice noise in B_z
/// (seeds the shortest modes, the most stiff), 8 intervals of dt_max ≈ dt_C, AAG96 (uncapped:
/// one super-step of 1000 dt_O per half interval) and RKL2 (capped). At every interval end the
/// magnetic energy and max |B_z − ⟨B_z⟩| must not grow beyond rounding.
#[test]
fn large_eta_does_not_grow() {
    for integ in ["sts", "rkl2"] {
        let (_, eta, _, dtc) = stiff_decay(2000.0, 1.0, integ, "");
        let run = format!("dt_max = {dtc:e}\ntimesteps = \"block\"");
        // t_end = 8 dt_C: η k² t_end e-folds.
        let efolds = 8.0 * dtc * eta * 4.0 * PI * PI;
        let (scene, _, _, _) = stiff_decay(2000.0, efolds, integ, &run);
        let mut sim = Simulation::new(scene).unwrap();
        let a0 = 0.001;
        {
            let m = sim.particles.mhd.as_mut().unwrap();
            for (b, x) in m.b_rho.iter_mut().zip(&sim.particles.x) {
                let mut s: u64 = 0x9E3779B97F4A7C15 ^ ((x[0] * 1e6).round() as i64 as u64);
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                b[2] += 1e-6 * a0 * ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
            }
        }
        re_evaluate(&mut sim);
        let h = sim.particles.h[0];
        // max |B_z − ⟨B_z⟩| (the mean of the noise does not decay) and E_mag.
        let bdev = |s: &Simulation| {
            let b = &s.particles.mhd.as_ref().unwrap().b;
            let mean = b.iter().map(|b| b[2]).sum::<f64>() / b.len() as f64;
            b.iter().map(|b| (b[2] - mean).abs()).fold(0.0, f64::max)
        };
        let emag = |s: &Simulation| spmhd::diagnostics::energies(&s.particles).magnetic;
        let (mut b_prev, mut e_prev) = (bdev(&sim), emag(&sim));
        let (b0, e0) = (b_prev, e_prev);
        let mut worst = 0.0f64;
        let mut evals = 0;
        while !sim.finished() {
            evals += sim.advance(None).unwrap().diffusion_evaluations;
            if sim.synchronised() {
                let (b, e) = (bdev(&sim), emag(&sim));
                worst = worst.max(b / b_prev).max(e / e_prev);
                // An instability multiplies the stiff modes by ≫ 1 per interval; the allowance
                // is rounding: 1e-12 relative plus 1e-12 of the initial values.
                assert!(
                    b <= b_prev * (1.0 + 1e-12) + 1e-12 * b0
                        && e <= e_prev * (1.0 + 1e-12) + 1e-12 * e0,
                    "{integ}: grew at t = {}: max|δB_z| {b_prev:e} → {b:e}, E_mag {e_prev:e} → {e:e}",
                    sim.time
                );
                (b_prev, e_prev) = (b, e);
            }
        }
        println!(
            "{integ}: η/(h c_s) = {:.0}, {evals} diffusion evaluations over 8 intervals; largest \
             interval-to-interval ratio {worst:.6} (tolerance 1 + 1e-12, plus 1e-12 of the initial \
             value); E_mag/E_mag0 {:.3e}, max|δB_z|/initial {:.3e}",
            eta / h,
            e_prev / e0,
            b_prev / b0
        );
    }
}

/// A dense clump in small bins: the n_x = 32 sine-decay slab, 12 rows thick (the rarefied
/// x = ±½ needs the width) (B_z = A sin 2π(x + ½), A = 0.05,
/// B_x = 0) compressed towards x_c = 0.2 by x → x − (a/2π) sin 2π(x − x_c) with a = 0.8 (ρ up to 5, h down by
/// 5^{1/3}), B/ρ kept (flux frozen), isothermal c_s = 1, constant α = 1 viscosity, constant
/// η_O = 0.02; optional converging flow v_x = −v0 sin 2π(x − x_c) (compression factor a); dt_max = 0.02 (the clump's Courant
/// bin lies below the rest's), t_end = 0.16.
/// (a = 0.8 above; the restart test uses a = 0.5 with v0 = 6, ρ_max 4 → 48 → 2.)
/// The clump's centre: off the nodes of B_z, so that no mirror symmetry makes ∫B_z dV vanish.
const XC: f64 = 0.2;

fn clump(integrator: &str, a: f64, v0: f64, extra_run: &str) -> Simulation {
    let text = format!(
        r#"
[setup]
type = "sine_decay"
nx = 32
slab = 12
amplitude = 0.05
[physics]
kernel = "cubic"
eos = {{ type = "isothermal", cs = 1.0 }}
viscosity = {{ type = "constant", alpha = 1.0 }}
[physics.mhd]
resistivity = {{ type = "none" }}
[physics.mhd.nonideal]
eta = {{ type = "constant", eta_ohm = 0.02 }}
integrator = "{integrator}"
[run]
t_end = 0.16
dt_max = 0.02
timesteps = "block"
{extra_run}
"#
    );
    let mut sim = Simulation::new(Scene::from_toml(&text).unwrap()).unwrap();
    let k = 2.0 * PI;
    let p = &mut sim.particles;
    for i in 0..p.len() {
        let x = p.x[i][0] - XC;
        p.x[i][0] = sim.domain.wrap([XC + x - a / k * (k * x).sin(), 0.0, 0.0])[0];
        p.h[i] *= (1.0 - a * (k * x).cos()).cbrt();
        p.v[i][0] = -v0 * (k * (p.x[i][0] - XC)).sin();
    }
    re_evaluate(&mut sim);
    sim
}

/// Σ m B/ρ = ∫B dV (z component: the field's; the flow is along x, so the ideal term
/// d(B_z/ρ)/dt ∝ v_z vanishes but for lattice noise) and its scale Σ m |B_z/ρ|.
fn flux_z(sim: &Simulation) -> (f64, f64) {
    let p = &sim.particles;
    let m = p.mhd.as_ref().unwrap();
    (0..p.len()).fold((0.0, 0.0), |(s, a), i| {
        (s + p.m[i] * m.b_rho[i][2], a + p.m[i] * m.b_rho[i][2].abs())
    })
}

/// Mixed bins with the diffusion at interval ends: the Ohmic operator's pair sum is antisymmetric
/// and RKL2 advances all particles together, so ∫B_z dV changes at each interval end only by
/// rounding; explicit block steps kick the two members of a pair over different steps and
/// do not conserve it (measured: RKL2 9e-17, explicit 7.5e-4 of Σ m|B_z/ρ|). Tolerance: worst
/// |Δ∫B_z dV| over the interval ends ≤ 1e-12 Σ m|B_z/ρ| for RKL2 (rounding of 4608 terms).
#[test]
fn mixed_bins_conserve_the_flux() {
    let mut res = Vec::new();
    for integ in ["rkl2", "explicit"] {
        let mut sim = clump(integ, 0.8, 0.0, "");
        let rho_max = sim.particles.rho.iter().copied().fold(0.0, f64::max);
        let (f0, scale) = flux_z(&sim);
        let mut worst = 0.0f64;
        let (mut bmin, mut bmax) = (u8::MAX, 0u8);
        let mut evals = 0;
        while !sim.finished() {
            let r = sim.advance(None).unwrap();
            evals += r.diffusion_evaluations;
            bmin = bmin.min(r.bin_min);
            bmax = bmax.max(r.bin_max);
            if sim.synchronised() {
                worst = worst.max((flux_z(&sim).0 - f0).abs() / scale);
            }
        }
        println!(
            "clump ρ_max {rho_max:.2}, {integ}: {} substeps, bins {bmin}..{bmax}, {evals} diffusion \
             evaluations, worst |Δ∫B_z dV|/Σm|B_z/ρ| = {worst:.3e}",
            sim.step
        );
        assert!(bmax > bmin, "{integ}: bins not mixed");
        res.push(worst);
    }
    println!("tolerance for rkl2: 1e-12");
    assert!(res[0] <= 1e-12, "rkl2 flux change {:.3e}", res[0]);
}

/// Restarts stay exact with the split diffusion in bins, for a converging clump whose dt_max
/// halves (dtmax_dratio = 1.1): a run dumped inside an interval and one dumped at an interval
/// start after dt_max changed end, bit for bit, as the uninterrupted run.
#[test]
fn restarts_are_bitwise() {
    let extra = "dtmax_dratio = 1.1";
    let scene = clump("rkl2", 0.5, 6.0, extra).scene.clone();
    let fresh = || clump("rkl2", 0.5, 6.0, extra);
    let mut a = fresh();
    let dt0 = a.block.as_ref().unwrap().steps.dt_max();
    // Dumped mid-interval (differing bins, counter ≠ 0).
    let mut b = fresh();
    let k = advance_to_mid_interval(&mut b, 3, 500);
    let mut b = restart_via_dump(&b, scene.clone(), "block-sts-mid").unwrap();
    // Dumped at the first interval start after dt_max changed.
    let mut c = fresh();
    let mut kc = 0;
    while !(c.synchronised() && c.block.as_ref().unwrap().steps.dt_max() < dt0) {
        c.advance(None).unwrap();
        kc += 1;
        assert!(kc < 2000 && !c.finished(), "dt_max never changed");
    }
    let dt_c = c.block.as_ref().unwrap().steps.dt_max();
    let mut c = restart_via_dump(&c, scene, "block-sts-sync").unwrap();
    let mut evals = 0;
    while !a.finished() {
        evals += a.advance(None).unwrap().diffusion_evaluations;
    }
    while !b.finished() {
        b.advance(None).unwrap();
    }
    while !c.finished() {
        c.advance(None).unwrap();
    }
    println!(
        "uninterrupted: {} substeps, {evals} diffusion evaluations, dt_max {dt0:e} → {:e}; \
         restarts after {k} substeps (mid-interval) and {kc} (interval start, dt_max {dt_c:e})",
        a.step,
        a.block.as_ref().unwrap().steps.dt_max()
    );
    assert!(evals > 0);
    for (name, r) in [("mid-interval", &b), ("interval start", &c)] {
        assert_eq!((a.time, a.step), (r.time, r.step), "{name}");
        assert!(a.block == r.block, "{name}: scheduler differs");
        assert!(a.particles == r.particles, "{name}: particles differ");
        println!("{name} restart: {} particles identical", r.particles.len());
    }
}

/// With `dtmax_dratio` the run still ends at t_end: the clump's ρ_max first grows (dt_max halves)
/// and then falls by more than dratio² in one interval (p > 1), where Phantom doubles dt_max off
/// the doubled grid; here doubling waits for the grid (`DynamicDtMax`), so every interval end stays
/// on the grid of the starting dt_max and the last one is t_end = 0.16 (it was 0.165 before).
#[test]
fn dynamic_dt_max_ends_at_t_end() {
    let mut sim = clump("rkl2", 0.5, 6.0, "dtmax_dratio = 1.1");
    let dt0 = sim.block.as_ref().unwrap().steps.dt_max();
    let mut history = vec![(sim.time, dt0)];
    while !sim.finished() {
        sim.advance(None).unwrap();
        if sim.synchronised() {
            history.push((sim.time, sim.block.as_ref().unwrap().steps.dt_max()));
        }
    }
    let shrank = history.windows(2).any(|w| w[1].1 < w[0].1);
    let grew = history.windows(2).any(|w| w[1].1 > w[0].1);
    println!("interval ends (t, dt_max): {history:?}");
    assert!(shrank && grew, "dt_max must both shrink and grow back here");
    // Each interval starts on a multiple of its own dt_max (a power-of-two fraction of dt0), so
    // the multiples of dt0 (t_end among them) stay interval ends.
    for &(t, dt) in &history {
        let k = t / dt;
        assert!(
            (k - k.round()).abs() < 1e-9,
            "interval start {t} off its dt_max {dt} grid"
        );
    }
    println!("end time {} (t_end 0.16, tolerance 1e-12)", sim.time);
    assert!((sim.time - 0.16).abs() <= 1e-12, "ended at {}", sim.time);
}

/// The splitting's order in Δ = dt_max: on the wave box the leapfrog substep stays 0.009375 (the
/// Courant bin) for Δ = 0.075, 0.0375, 0.01875, 0.009375 (bins 3, 2, 1, 0), so only the Strang
/// interval changes. Successive differences of the final B_z (RMS over particles) must fall by
/// ≥ 3× per halving (4 for second order, 2 for first). Measured 3.75 and 3.86.
#[test]
fn splitting_is_second_order_in_dt_max() {
    let bz: Vec<Vec<f64>> = [0.075, 0.0375, 0.01875, 0.009375]
        .iter()
        .map(|dt| {
            let mut sim = Simulation::new(wave_box(
                "rkl2",
                &format!("dt_max = {dt}\ntimesteps = \"block\""),
            ))
            .unwrap();
            let c = run_to_end(&mut sim);
            assert_eq!(c.steps, 32, "the substep must stay 0.3/32");
            sim.particles
                .mhd
                .as_ref()
                .unwrap()
                .b
                .iter()
                .map(|b| b[2])
                .collect()
        })
        .collect();
    let rms = |a: &[f64], b: &[f64]| {
        (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
    };
    let d: Vec<f64> = (0..3).map(|k| rms(&bz[k], &bz[k + 1])).collect();
    let (r1, r2) = (d[0] / d[1], d[1] / d[2]);
    println!(
        "|B_z(Δ) − B_z(Δ/2)| RMS: {:.3e}, {:.3e}, {:.3e}; ratios {r1:.2}, {r2:.2} (tolerance ≥ 3)",
        d[0], d[1], d[2]
    );
    assert!(r1 >= 3.0 && r2 >= 3.0);
}

/// The evaluation of all particles that opens a dt_max interval after the split diffusion keeps the
/// stored self-gravity field (`evaluate::derivs_same_positions`): x has not moved since the
/// interval's last substep evaluated every particle, so the walk would return the same field. On a
/// 3 325-particle version of the non-ideal collapse with RKL2 in bins, at the end of an interval
/// of mixed bins and with B changed as the diffusion changes it, the kept-field evaluation must equal a full one bit
/// for bit (field, φ, accelerations, dB/dt, every stored array).
#[test]
fn opening_evaluation_keeps_gravity_bit_for_bit() {
    let text = include_str!("../../examples/scenes/collapse_nimhd_8k.toml")
        .patch("np = 5000", "np = 2000")
        .patch("integrator = \"explicit\"", "integrator = \"rkl2\"");
    let mut sim = Simulation::new(Scene::from_toml(&text).unwrap()).unwrap();
    // To the end of an interval of several substeps (mixed bins), whose last substep evaluated
    // every particle.
    let (mut k, mut since) = (0, 0);
    loop {
        sim.advance(None).unwrap();
        k += 1;
        since += 1;
        if sim.synchronised() {
            if since >= 2 {
                break;
            }
            since = 0;
        }
        assert!(k < 3000, "no interval of several substeps");
    }
    let (ph, ts) = (sim.scene.physics.clone(), sim.scene.run.timestep.clone());
    let mut base = sim.particles.clone();
    let evals = spmhd::integrate::split::diffuse_cached(
        &mut base,
        &sim.domain,
        &ph,
        0.5 * sim.block.as_ref().unwrap().steps.dt_max(),
    )
    .unwrap();
    assert!(evals > 0, "the diffusion must have changed B");
    let (mut full, mut kept) = (base.clone(), base.clone());
    spmhd::evaluate::derivs(&mut full, &sim.domain, &ph, &ts).unwrap();
    spmhd::evaluate::derivs_same_positions(&mut kept, &sim.domain, &ph, &ts).unwrap();
    let g = full.gravity.as_ref().unwrap();
    let gmax = g.accel.iter().map(|a| a[0].abs()).fold(0.0, f64::max);
    println!(
        "after {k} substeps, the last interval {since} of them ({} particles, {evals} diffusion \
         evaluations): max |g_x| {gmax:.3e}",
        full.len()
    );
    assert!(gmax > 0.0);
    let bits = |v: &[[f64; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(
        bits(&g.accel),
        bits(&kept.gravity.as_ref().unwrap().accel),
        "field"
    );
    assert_eq!(bits(&full.a), bits(&kept.a), "accelerations");
    assert!(full == kept, "some stored array differs");
}
