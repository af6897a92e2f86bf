//! Self-gravity with individual (block) timesteps (`gravity::stage` over an active set,
//! `integrate::block`): the Evrard collapse against the same run with global steps, and exact
//! restarts of gravity runs from mid-interval dumps.
// Particle loops index several arrays (as in the crate).
#![allow(clippy::needless_range_loop)]
mod common;
use common::{advance_to_mid_interval, restart_via_dump};
use spmhd::scene::Scene;
use spmhd::simulation::Simulation;

/// The Evrard (1988) sphere of `examples/scenes/evrard.toml` at ~`np` particles.
fn evrard(np: usize, run: &str) -> Scene {
    Scene::from_toml(&format!(
        r#"
name = "evrard-block"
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
{run}
"#
    ))
    .unwrap()
}

/// (E_kin, E_th, E_pot) at each of `times` (reached exactly) and the particle-steps in all.
fn energies_at(scene: Scene, times: &[f64]) -> (Vec<[f64; 3]>, usize, f64) {
    let mut sim = Simulation::new(scene).unwrap();
    let e0 = sim.initial.total;
    let (mut out, mut work, mut worst) = (Vec::new(), 0, 0.0f64);
    for &t in times {
        while sim.time < t * (1.0 - 1e-12) || !sim.synchronised() {
            let r = sim.advance(Some(t)).unwrap();
            work += r.active;
            if sim.synchronised() {
                worst = worst.max((r.energies.total - e0).abs() / e0.abs());
            }
        }
        assert!((sim.time - t).abs() < 1e-12, "t = {} for {t}", sim.time);
        let e = spmhd::diagnostics::energies(&sim.particles);
        out.push([e.kinetic, e.thermal, e.potential]);
    }
    (out, work, worst)
}

/// The Evrard collapse through the bounce (maximum compression near t ≈ 1) with block timesteps
/// follows the global-step run: E_kin, E_th and E_pot agree at t = 0.5, 1.0, 1.5, each difference
/// taken relative to |E_pot(t)|, the energy scale of the problem (E_kin is small at t = 0.5 and
/// 1.5, where a relative difference of E_kin alone would measure nothing physical).
///
/// The two runs integrate the same equations with different steps (block steps up to 2³ times the
/// global one here), so they differ by the integrators' truncation errors. Measured at N = 1002:
/// ≤ 2.3e-3 of |E_pot| (E_th at t = 1.5). Tolerance 5e-3: a regression lock (~2× measured). The
/// physical bound beside it is energy conservation: |ΔE|/|E0| over the interval ends, measured
/// 1.0e-3 (global 5.8e-4), bound 3e-3 (the global run's 2e-3 lock of `gravity_collapse.rs` with
/// the block leapfrog's longer steps). Fewer particle-steps: measured 0.72 of the global run's.
#[test]
fn evrard_with_block_steps_matches_global_with_fewer_particle_steps() {
    let times = [0.5, 1.0, 1.5];
    let (g, work_g, worst_g) = energies_at(evrard(1000, "t_end = 1.5"), &times);
    let (b, work_b, worst_b) = energies_at(
        evrard(1000, "t_end = 1.5\ndt_max = 0.05\ntimesteps = \"block\""),
        &times,
    );
    let names = ["E_kin", "E_th", "E_pot"];
    for (k, t) in times.iter().enumerate() {
        for c in 0..3 {
            let rel = (b[k][c] - g[k][c]).abs() / g[k][2].abs();
            println!(
                "t = {t}: {} block {:.6} global {:.6} difference/|E_pot| {rel:.2e} (tol 5e-3)",
                names[c], b[k][c], g[k][c]
            );
            assert!(rel < 5e-3, "{} at t = {t}: {rel:e}", names[c]);
        }
    }
    println!(
        "worst |ΔE|/|E0| at interval ends: block {worst_b:.2e} (tol 3e-3), global {worst_g:.2e}; \
         particle-steps block {work_b} global {work_g} (ratio {:.2})",
        work_b as f64 / work_g as f64
    );
    assert!(worst_b < 3e-3);
    assert!(work_b < work_g);
}

/// Run to a mid-interval point with differing bins, dump, continue both the run and the restart:
/// identical particles (gravity's stored field, φ and ζ included), scheduler and time.
#[test]
fn gravity_block_restart_inside_an_interval_is_bitwise() {
    let scene = evrard(300, "t_end = 1.0\ndt_max = 0.1\ntimesteps = \"block\"");
    let mut a = Simulation::new(scene.clone()).unwrap();
    let k = advance_to_mid_interval(&mut a, 12, 2000);
    let mut b = restart_via_dump(&a, scene, "gblock-restart").unwrap();
    assert!(
        a.particles == b.particles,
        "the dump does not restore the particles"
    );
    for _ in 0..20 {
        a.advance(None).unwrap();
        b.advance(None).unwrap();
    }
    assert_eq!((a.time, a.step), (b.time, b.step));
    assert!(
        a.particles == b.particles,
        "restarted gravity block run differs"
    );
    let ga = a.particles.gravity.as_ref().unwrap();
    assert!(ga.e_pot < 0.0 && ga.phi.iter().all(|&p| p < 0.0));
    println!(
        "dumped after {k} substeps, 20 more: {} particles identical (E_pot {:.6})",
        a.particles.len(),
        ga.e_pot
    );
}

/// A global-step gravity run (velocity iteration on: Cullen–Dehnen viscosity) restarts bitwise.
#[test]
fn gravity_global_restart_is_bitwise() {
    let scene = evrard(300, "t_end = 1.0");
    let mut a = Simulation::new(scene.clone()).unwrap();
    for _ in 0..10 {
        a.advance(None).unwrap();
    }
    let mut b = restart_via_dump(&a, scene, "grav-restart").unwrap();
    for _ in 0..10 {
        a.advance(None).unwrap();
        b.advance(None).unwrap();
    }
    assert!(a.particles == b.particles, "restarted gravity run differs");
    // The run record travels with the dump: the restarted run's worst energy error and
    // particle-steps cover the steps before the dump too.
    let (ea, eb) = (a.errors(), b.errors());
    assert!(ea.iter().any(|(q, _)| q == "E_tot_rel"), "{ea:?}");
    assert_eq!(
        ea, eb,
        "error lines of the uninterrupted and restarted runs"
    );
    assert_eq!(a.particle_steps, b.particle_steps);
    println!(
        "global gravity restart: {} particles identical after 10 more steps; errors {eb:?}, {} particle-steps in both",
        a.particles.len(),
        b.particle_steps
    );
}

/// A dump of a gravity run read into a scene without `[physics.gravity]` is refused by name.
#[test]
fn gravity_dump_into_a_scene_without_gravity_is_refused() {
    let scene = evrard(300, "t_end = 1.0");
    let a = Simulation::new(scene.clone()).unwrap();
    let mut plain = scene;
    plain.physics.gravity = None;
    let e = restart_via_dump(&a, plain, "grav-refuse")
        .err()
        .expect("refused");
    let e = e.to_string();
    println!("{e}");
    assert!(e.contains("physics.gravity") && e.contains("d.bin"), "{e}");
}

/// A partial evaluation (the particles of the lowest sixth in x active) gives each active particle
/// the rates of a full evaluation of the same state, with self-gravity (ζ, the tree field at the
/// active set) and with nicil's network η (renewed only where the force loop reads it); an
/// inactive particle that no active one reads keeps its η (a sentinel survives), and an inactive
/// one keeps its stored field.
#[test]
fn partial_evaluation_with_gravity_and_network_eta_matches_full() {
    use spmhd::evaluate::evaluate;
    use spmhd::state::ActiveSet;
    let network = Scene::from_toml(
        r#"
[setup]
type = "sine_decay"
nx = 32
slab = 6
amplitude = 0.001
[physics]
kernel = "cubic"
eos = { type = "isothermal", cs = 1.0 }
viscosity = { type = "none" }
[physics.mhd]
resistivity = { type = "none" }
[physics.mhd.nonideal]
eta = { type = "network" }
units = { udist = 1e14, umass = 1e30, utime = 5e9 }
[run]
t_end = 1.0
dt_max = 0.1
timesteps = "block"
"#,
    )
    .unwrap();
    let gravity = evrard(600, "t_end = 1.0\ndt_max = 0.1\ntimesteps = \"block\"");
    for (tag, scene) in [("network eta", network), ("gravity", gravity)] {
        let sim = Simulation::new(scene).unwrap();
        let (ph, ts) = (&sim.scene.physics, &sim.scene.run.timestep);
        let n = sim.particles.len();
        let mut full = sim.particles.clone();
        evaluate(&mut full, &ActiveSet::all(n), &sim.domain, ph, ts).unwrap();
        let mut part = sim.particles.clone();
        // The particles in the lowest sixth of the x range, so that most inactive particles are
        // far from every active one.
        let (lo, hi) = part
            .x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
                (l.min(x[0]), h.max(x[0]))
            });
        let is_active: Vec<bool> = part.x.iter().map(|x| x[0] < lo + (hi - lo) / 6.0).collect();
        let active: Vec<u32> = (0..n as u32).filter(|&i| is_active[i as usize]).collect();
        let n_active = active.len();
        const SENTINEL: f64 = 12345.0;
        if let Some(m) = part.mhd.as_mut() {
            for i in (0..n).filter(|&i| !is_active[i]) {
                m.eta[i] = [SENTINEL; 3];
            }
        }
        if let Some(g) = part.gravity.as_mut() {
            for i in (0..n).filter(|&i| !is_active[i]) {
                g.accel[i] = [SENTINEL; 3];
            }
        }
        evaluate(
            &mut part,
            &ActiveSet::some(n, active).unwrap(),
            &sim.domain,
            ph,
            ts,
        )
        .unwrap();
        let (mut kept, mut renewed, mut worst_a) = (0, 0, 0.0f64);
        let (mut g2, mut ng) = (0.0f64, 0usize);
        for i in 0..n {
            if is_active[i] {
                // The gravity field of a partial evaluation comes from groups of active particles
                // (gravity::groups::PARTIAL_RULE): another walk approximation than the full
                // evaluation's, each within rms 1e-3 of direct summation, so their difference is
                // checked to 2e-3 rms (gravity_rms below); the rest of a to 1e-13.
                let (mut ga, mut gf_a) = ([0.0; 3], [0.0; 3]);
                if let (Some(gp), Some(gf)) = (&part.gravity, &full.gravity) {
                    assert_eq!(gp.zeta[i], gf.zeta[i], "{tag}: active {i}: zeta");
                    let dg = spmhd::vec3::norm2(spmhd::vec3::sub(gp.accel[i], gf.accel[i]));
                    g2 += dg / spmhd::vec3::norm2(gf.accel[i]);
                    ng += 1;
                    (ga, gf_a) = (gp.accel[i], gf.accel[i]);
                }
                // The full evaluation re-sums the inactive neighbours' Ω over a candidate buffer
                // gathered at another radius than their stored Ω was (another order): ~1 ulp in Ω,
                // which enters the pair forces (hydro and the softened gravity's ζ/Ω term).
                let da = (0..3)
                    .map(|c| ((part.a[i][c] - ga[c]) - (full.a[i][c] - gf_a[c])).abs())
                    .fold(0.0, f64::max);
                worst_a = worst_a.max(da / spmhd::vec3::norm2(full.a[i]).sqrt());
                if let (Some(mp), Some(mf)) = (&part.mhd, &full.mhd) {
                    assert_eq!(mp.db_rho_dt[i], mf.db_rho_dt[i], "{tag}: active {i}: dB/dt");
                    assert_eq!(mp.eta[i], mf.eta[i], "{tag}: active {i}: eta");
                }
            } else {
                if let Some(m) = &part.mhd {
                    if m.eta[i] == [SENTINEL; 3] {
                        kept += 1;
                    } else {
                        renewed += 1;
                        assert_eq!(
                            m.eta[i],
                            full.mhd.as_ref().unwrap().eta[i],
                            "{tag}: read {i}"
                        );
                    }
                }
                if let Some(g) = &part.gravity {
                    assert_eq!(
                        g.accel[i], [SENTINEL; 3],
                        "{tag}: inactive {i}: field renewed"
                    );
                }
            }
        }
        let gravity_rms = if ng > 0 { (g2 / ng as f64).sqrt() } else { 0.0 };
        println!(
            "{tag}: {n_active} active particles: ζ, η, dB/dt bitwise equal to the full \
             evaluation, a without gravity to {worst_a:.1e} relative (tol 1e-13), the gravity \
             field to rms {gravity_rms:.1e} (tol 2e-3); inactive: η renewed for {renewed} \
             read by the force loop, kept for {kept}"
        );
        assert!(worst_a < 1e-13, "{tag}: a differs by {worst_a:e}");
        assert!(
            gravity_rms <= 2e-3,
            "{tag}: gravity differs by rms {gravity_rms:e}"
        );
        if part.mhd.is_some() {
            assert!(
                kept > 0 && renewed > 0,
                "{tag}: kept {kept}, renewed {renewed}"
            );
        }
    }
}

/// Phantom's dynamic dt_max (`dtmax_dratio`, collapse.md §4.3) in a whole run: the pressure-free
/// collapse of a uniform sphere with block steps. While ρ_max grows slowly, dt_max stays at (or
/// returns to) the scene's value; as the collapse accelerates it halves, so that ρ_max grows by
/// about one factor dratio per dt_max interval. The run still follows the parametric solution
/// (`rho_c_rel` as with global steps).
#[test]
fn dynamic_dt_max_follows_the_density_growth() {
    let scene = |run: &str| {
        Scene::from_toml(&format!(
            r#"
name = "freefall-dynamic"
[setup]
type = "freefall"
np = 1000
[physics]
kernel = "cubic"
eos = {{ type = "isothermal", cs = 1e-3 }}
viscosity = {{ type = "none" }}
[physics.gravity]
theta = 0.5
[run]
t_end = 1.0
{run}
"#
        ))
        .unwrap()
    };
    let err = |sim: &Simulation| {
        sim.errors()
            .into_iter()
            .find(|(n, _)| n == "rho_c_rel")
            .expect("rho_c_rel")
            .1
    };
    let mut g = Simulation::new(scene("")).unwrap();
    while !g.finished() {
        g.advance(None).unwrap();
    }
    let dratio = 1.258f64;
    let mut b = Simulation::new(scene(&format!(
        "dt_max = 0.125\ntimesteps = \"block\"\ndtmax_dratio = {dratio}"
    )))
    .unwrap();
    let rho_max = |s: &Simulation| s.particles.rho.iter().copied().fold(0.0, f64::max);
    // (t, dt_max, ρ_max) at every interval end
    let mut ends = vec![(0.0, 0.125, rho_max(&b))];
    while !b.finished() {
        b.advance(None).unwrap();
        if b.synchronised() {
            ends.push((
                b.time,
                b.block.as_ref().unwrap().steps.dt_max(),
                rho_max(&b),
            ));
        }
    }
    let mut worst_growth: f64 = 0.0;
    for w in ends.windows(2) {
        let growth = (w[1].2 / w[0].2).log10() / dratio.log10();
        println!(
            "t = {:.4}: dt_max {:.5}, rho_max {:.4}, growth over the interval {growth:.2} dratio",
            w[1].0, w[1].1, w[1].2
        );
        if w[0].1 < 0.125 {
            worst_growth = worst_growth.max(growth);
        }
    }
    let smallest = ends.iter().map(|e| e.1).fold(f64::INFINITY, f64::min);
    let (eg, eb) = (err(&g), err(&b));
    println!(
        "dt_max from 0.125 down to {smallest}; worst growth per interval once shrunk {worst_growth:.2} \
         dratio (bound 2: a growth ≥ 1 dratio halves dt_max, so the next interval, half as long, \
         grows by ≲ 2 in a smooth collapse; measured 1.12); rho_c_rel block {eb:.3e}, \
         global {eg:.3e} (bound 2 × global + 1e-3)"
    );
    assert!(
        ends.iter().all(|e| e.1 <= 0.125),
        "dt_max above the scene's value"
    );
    assert!(
        smallest < 0.125 / 2.0,
        "dt_max never shrank during the collapse"
    );
    assert!(worst_growth < 2.0);
    assert!(eb < 2.0 * eg + 1e-3, "block {eb:e} vs global {eg:e}");
}

/// The tree kept between the substeps of a dt_max interval and refitted is as accurate as a tree
/// built anew from the same particles: both against direct summation with the same pair rule,
/// after the particles have drifted through most of an interval of the Evrard collapse.
/// Measured (N ≈ 2 000, θ = 0.5, t = 0.63, 5 substeps into an interval, particles moved up to
/// 0.22 h since the build): RMS relative error 1.13e-4 refit, 9.9e-5 rebuilt (ratio 1.15), with
/// the same number of interactions to 1.3 %. Bounds: refit ≤ 1.25 × rebuild
/// (a looser node structure costs interactions, not accuracy: the opening criterion uses the
/// refitted sizes) and ≤ 2e-3 (the θ = 0.5 error of `nimhd bench gravity`, 8.5e-4, with margin
/// for the condensed sphere).
#[test]
fn refitted_tree_is_as_accurate_as_a_rebuilt_one() {
    use spmhd::gravity::{GradH, Gravity};
    use spmhd::neighbours::tree::Tree;
    let mut sim = Simulation::new(evrard(
        2000,
        "t_end = 1.0\ndt_max = 0.2\ntimesteps = \"block\"",
    ))
    .unwrap();
    // Into the collapse (bins spread), then to a substep well inside an interval.
    while sim.time < 0.6 {
        sim.advance(None).unwrap();
    }
    let mut k = 0;
    while k < 5 || sim.synchronised() {
        sim.advance(None).unwrap();
        k += 1;
    }
    let p = &sim.particles;
    let g = p.gravity.as_ref().unwrap();
    let built = g.built_at.clone();
    let moved = built
        .iter()
        .zip(&p.x)
        .zip(&p.h)
        .map(|((a, b), h)| spmhd::vec3::norm2(spmhd::vec3::sub(*a, *b)).sqrt() / h)
        .fold(0.0, f64::max);
    let params = sim
        .scene
        .physics
        .gravity
        .as_ref()
        .unwrap()
        .params(sim.scene.physics.kernel);
    let grav = Gravity::new(params).unwrap();
    let gradh = Some(GradH {
        zeta: &g.zeta,
        omega: &p.omega,
    });
    let all: Vec<usize> = (0..p.len()).collect();
    let mut refit = Tree::build(&built, &p.m, &p.h, &sim.domain).unwrap();
    refit.refit(&p.x, &p.m, &p.h).unwrap();
    let f_refit = grav.accelerations(&refit, gradh, &all).unwrap();
    let f_new = grav
        .solve(&p.x, &p.m, &p.h, &sim.domain, gradh, &all)
        .unwrap();
    let f_direct = grav
        .direct(&p.x, &p.m, &p.h, &sim.domain, gradh, &all)
        .unwrap();
    let rms = |f: &spmhd::gravity::GravityField| {
        let s: f64 = (0..p.len())
            .map(|i| {
                let d = spmhd::vec3::sub(f.accel[i], f_direct.accel[i]);
                spmhd::vec3::norm2(d) / spmhd::vec3::norm2(f_direct.accel[i])
            })
            .sum();
        (s / p.len() as f64).sqrt()
    };
    let (e_refit, e_new) = (rms(&f_refit), rms(&f_new));
    println!(
        "t = {:.3}, {k} substeps into the interval, particles moved up to {moved:.2} h since the \
         build: RMS rel. error refit {e_refit:.3e} ({} node, {} pair interactions), rebuild \
         {e_new:.3e} ({} node, {} pair)",
        sim.time,
        f_refit.node_interactions,
        f_refit.pair_interactions,
        f_new.node_interactions,
        f_new.pair_interactions
    );
    assert!(moved > 0.0, "the particles did not move since the build");
    assert!(e_refit <= 1.25 * e_new && e_refit < 2e-3);
}
