//! The sphere-in-box collapse (`type = "sphere_in_box"`, issue 13; spec `collapse.md`): mass
//! conservation, the early growth of the central density against the pressure-free time scale,
//! the `result` lines of a run to a density threshold, and an exact dump/restart round trip.
//! Each prints its measured figure beside its bound.
mod common;
use spmhd::diagnostics::collapse::monitors_of;
use spmhd::reference::freefall::UniformCollapse;
use spmhd::scene::Scene;
use spmhd::setups::collapse::central_density;
use spmhd::simulation::Simulation;

/// The cloud with `np` requested sphere particles, ideal MHD as `examples/scenes/collapse_ideal.toml`
/// (global steps), with `run` appended to `[run]`.
fn cloud(np: usize, t_end: f64, run: &str, out: &str) -> Scene {
    Scene::from_toml(&format!(
        r#"
name = "collapse-test"
[setup]
type = "sphere_in_box"
np = {np}
[physics]
kernel = "cubic"
eos = {{ type = "phantom_barotropic" }}
viscosity = {{ type = "cullen_dehnen", alpha_min = 0.0, alpha_max = 1.0 }}
[physics.mhd]
resistivity = {{ type = "price2018", alpha_b = 1.0 }}
cleaning = {{}}
[physics.gravity]
theta = 0.5
G = 1.0
[run]
t_end = {t_end}
dt_max = 0.0888576587635
{run}
[output]
dir = "{out}"
"#
    ))
    .expect("scene")
}

fn out_dir(name: &str) -> String {
    let d = std::env::temp_dir().join(format!("spmhd-collapse-{name}-{}", std::process::id()));
    d.display().to_string()
}

/// t_ff = √(3π/(32 ρ0)) with Phantom's π at ρ0 = 1/((4/3)π 4³) (spec §1.2: 8.88576588).
#[test]
fn free_fall_time_and_phantom_header_units() {
    let s = cloud(1000, 1.0, "", &out_dir("tff"));
    let t_ff = s.setup.t_ff().unwrap();
    eprintln!("t_ff = {t_ff:.9} (spec 8.88576588, tol 1e-8 relative)");
    assert!((t_ff / 8.88576588 - 1.0).abs() < 1e-8);
    let u = s.setup.units().unwrap();
    eprintln!("umagfd = {:.8e} G (spec 1.82133948e-2, tol 1e-8)", u.umagfd);
    assert!((u.umagfd / 1.82133948e-2 - 1.0).abs() < 1e-8);
}

/// Σm and N stay exactly those of the set-up (m = M_s/N_s for all, Σm = N/N_s) over steps, and the
/// Phantom dump's massoftype × npartoftype carries the same total.
#[test]
fn mass_is_conserved_exactly() {
    let dir = out_dir("mass");
    let s = cloud(1000, 1.0, "max_steps = 3", &dir);
    let mut sim = Simulation::new(s).unwrap();
    let n = sim.particles.len();
    let m0: f64 = sim.particles.m.iter().sum();
    while !sim.finished() {
        sim.advance(None).unwrap();
    }
    let m1: f64 = sim.particles.m.iter().sum();
    eprintln!(
        "N = {n}, Σm = {m0:.17} before, {m1:.17} after {} steps (exact)",
        sim.step
    );
    assert_eq!(sim.particles.len(), n);
    assert_eq!(m0.to_bits(), m1.to_bits());
    std::fs::create_dir_all(&dir).unwrap();
    let path = std::path::Path::new(&dir).join("phantom_mass");
    sim.write_phantom_dump(&path).unwrap();
    let d = spmhd::io::phantom::PhantomDump::read(&path).unwrap();
    let mt = d.header.first("massoftype").unwrap();
    let nt = d.header.first("npartoftype").unwrap();
    eprintln!(
        "dump: massoftype {mt:e} × npartoftype {nt} = {:.17}",
        mt * nt
    );
    assert_eq!(nt as usize, n);
    assert_eq!(mt, sim.particles.m[0]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A dump written mid-run and continued gives bitwise the state of the uninterrupted run
/// (gravity, Cullen–Dehnen, cleaning, the barotropic EOS and, with block steps, the scheduler all
/// carried by the dump). `mid_interval`: with block steps, the dump is taken inside a dt_max
/// interval with differing bins (after at least `steps_before` substeps).
fn round_trip(name: &str, run: &str, steps_before: usize, mid_interval: bool) {
    let dir = out_dir(name);
    std::fs::create_dir_all(&dir).unwrap();
    let s = cloud(1000, 10.7517767103835, run, &dir);
    let mut a = Simulation::new(s.clone()).unwrap();
    if mid_interval {
        let k = common::advance_to_mid_interval(&mut a, steps_before, 400);
        eprintln!("{name}: dumped inside an interval after {k} substeps");
        assert!(!a.synchronised());
    } else {
        for _ in 0..steps_before {
            a.advance(None).unwrap();
        }
    }
    let path = std::path::Path::new(&dir).join("mid.bin");
    a.write_dump(&path).unwrap();
    if mid_interval {
        // E_cons and L_z are those of the last interval end, also for the restarted run (dump
        // version 7); before, it took them from its own, partly predicted, restart state.
        let b = Simulation::from_dump(s.clone(), &path).unwrap();
        let (ra, rb) = (
            a.collapse.as_ref().unwrap().result_lines(None),
            b.collapse.as_ref().unwrap().result_lines(None),
        );
        assert_eq!(ra, rb, "result lines right after a mid-interval restart");
    }
    while !a.finished() {
        a.advance(None).unwrap();
    }
    let mut b = Simulation::from_dump(s, &path).unwrap();
    while !b.finished() {
        b.advance(None).unwrap();
    }
    eprintln!(
        "{name}: uninterrupted and restarted runs at step {} / {}, t = {} / {}",
        a.step, b.step, a.time, b.time
    );
    assert_eq!(a.step, b.step);
    assert_eq!(a.time.to_bits(), b.time.to_bits());
    let bits = |v: &[[f64; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.particles.x), bits(&b.particles.x), "positions");
    assert_eq!(bits(&a.particles.v), bits(&b.particles.v), "velocities");
    let (ma, mb) = (
        a.particles.mhd.as_ref().unwrap(),
        b.particles.mhd.as_ref().unwrap(),
    );
    assert_eq!(bits(&ma.b_rho), bits(&mb.b_rho), "B/rho");
    assert_eq!(
        a.particles
            .h
            .iter()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>(),
        b.particles
            .h
            .iter()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>(),
        "h"
    );
    // The result lines (threshold crossings, E_cons and L_z against the run's start,
    // particle-steps) of the restarted run cover the whole run, as the uninterrupted one's.
    let (ra, rb) = (
        a.collapse.as_ref().unwrap().result_lines(None),
        b.collapse.as_ref().unwrap().result_lines(None),
    );
    eprintln!("{name}: restarted run's result lines {rb:?}");
    assert_eq!(ra, rb);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn dump_restart_round_trip_is_exact() {
    round_trip("restart-global", "max_steps = 6", 3, false);
}

/// The same with block steps and dynamic dt_max, the dump written inside a dt_max interval.
#[test]
fn dump_restart_round_trip_is_exact_with_block_steps() {
    round_trip(
        "restart-block",
        "max_steps = 78\ntimesteps = \"block\"\ndtmax_dratio = 1.258",
        5,
        true,
    );
}

/// Before pressure matters the cloud falls in on the free-fall time scale: the mean density of
/// the innermost max(32, N/100) particles about the centre of mass, ρ_c, against the
/// pressure-free ρ_ff(t) = ρ0 cos⁻⁶ξ (spec §8). Thermal (α = 5c_s²R/2GM = 0.36), magnetic
/// (μ = 5) and rotational support only slow the collapse, so ρ_c/ρ_ff ≤ 1 up to the SPH lattice
/// density noise at t = 0 (measured below, the bound adds 2 %); and the support is partial, so the
/// density still grows: ρ_c(t)/ρ_c(0) must exceed the pressure-free growth of a cloud whose
/// gravity is reduced by (1 − α), i.e. ρ_ff at t √(1 − α).
#[test]
#[ignore = "slow physics: 8 387 particles to 0.6 t_ff (~1 min on 2 threads)"]
fn early_central_density_follows_free_fall_time_scale() {
    let s = cloud(5000, 0.6 * 8.88576588, "", &out_dir("early"));
    let t_ff = s.setup.t_ff().unwrap();
    let rho0 = 3.0 * std::f64::consts::PI / (32.0 * t_ff * t_ff);
    let ff = UniformCollapse::new(rho0, 1.0).unwrap();
    let cs2 = 0.189997733f64.powi(2);
    let alpha = 5.0 * cs2 * 4.0 / 2.0;
    let mut sim = Simulation::new(s).unwrap();
    let rc0 = central_density(&sim.particles);
    eprintln!(
        "rho_c(0)/rho0 = {:.4} (lattice noise), alpha_th = {alpha:.3}",
        rc0 / rho0
    );
    let mut checked = 0;
    for target in [0.3, 0.45, 0.6] {
        while sim.time < target * t_ff * (1.0 - 1e-9) {
            sim.advance(Some(target * t_ff)).unwrap();
        }
        let rc = central_density(&sim.particles) / rc0;
        let upper = ff.central_density(sim.time).unwrap() / rho0;
        let lower = ff.central_density(sim.time * (1.0 - alpha).sqrt()).unwrap() / rho0;
        eprintln!(
            "t/t_ff = {:.3}: rho_c/rho_c(0) = {rc:.4}, pressure-free {upper:.4} (upper bound ×1.02), reduced-gravity {lower:.4} (lower bound)",
            sim.time / t_ff
        );
        assert!(rc <= 1.02 * upper, "denser than free fall");
        assert!(rc >= lower, "slower than the reduced-gravity free fall");
        checked += 1;
    }
    assert_eq!(checked, 3);
}

/// The run to a density threshold prints every `result` line, the reached ones finite, and stops
/// at the first step with ρ_max ≥ `rho_max`: `collapse_ideal_8k.toml` to 1e-11 g cm⁻³ with block
/// steps (133 s wall, 72 s CPU on two shared threads, spmhd/BENCHMARKS.md).
#[test]
#[ignore = "slow physics: 8 387 particles to rho_max = 1e-11 g/cm^3 with block steps (~2-3 min on 2 threads)"]
fn result_lines_of_a_run_to_a_density_threshold() {
    let dir = out_dir("results");
    let s = cloud(
        5000,
        10.7517767103835,
        "rho_max = 1e-11\ntimesteps = \"block\"\ndtmax_dratio = 1.258",
        &dir,
    );
    let mut sim = Simulation::new(s).unwrap();
    let summary = sim.run(|_, _| {}).unwrap();
    for l in &summary.lines {
        eprintln!("{l}");
    }
    let get = |k: &str| {
        summary
            .lines
            .iter()
            .find_map(|l| l.strip_prefix(&format!("result {k} = ")))
            .unwrap_or_else(|| panic!("no result line {k}"))
            .to_string()
    };
    let mut last = 0.0;
    for n in (11..=17).rev() {
        let t: f64 = get(&format!("t_rho_max_1e-{n}")).parse().unwrap();
        // Each threshold after the one below it, all near the free-fall time.
        assert!(
            t.is_finite() && t > last && t < 1.21,
            "t_rho_max_1e-{n} = {t}"
        );
        last = t;
    }
    let mut b_last = 1.626e-4;
    for n in (11..=14).rev() {
        let b: f64 = get(&format!("B_at_rho_max_1e-{n}")).parse().unwrap();
        // |B| grows from the set-up's 162.6 μG as the field is compressed (ideal MHD).
        assert!(b.is_finite() && b > b_last, "B_at_rho_max_1e-{n} = {b}");
        b_last = b;
    }
    for k in ["E_cons_change", "Lz_change_rel", "particle_steps", "cpu_s"] {
        let v: f64 = get(k).parse().unwrap();
        assert!(v.is_finite(), "{k} = {v}");
    }
    // E_cons and L_z come from the last dt_max interval end (synchronised), which with Phantom's
    // dynamic dt_max (halving as ρ_max grows) lies just before the stop.
    let t_sync: f64 = get("E_cons_Lz_at_t_over_tff").parse().unwrap();
    assert!(
        t_sync > 0.9 && t_sync <= 1.01 * last,
        "E_cons at t/t_ff = {t_sync}, 1e-11 reached at {last}"
    );
    let m = monitors_of(&sim.particles, &sim.scene.physics.eos).unwrap();
    let rho_cgs = m.rho_max * sim.scene.setup.units().unwrap().density();
    eprintln!("stopped at rho_max = {rho_cgs:e} g/cm^3 (≥ 1e-11)");
    assert!(rho_cgs >= 1e-11);
    let _ = std::fs::remove_dir_all(&dir);
}
