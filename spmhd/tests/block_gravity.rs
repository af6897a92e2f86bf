//! Self-gravity with individual (block) timesteps (`gravity::stage` over an active set,
//! `integrate::block`): the Evrard collapse against the same run with global steps, and exact
//! restarts of gravity runs from mid-interval dumps.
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
    let mut k = 0;
    while k < 12 || a.synchronised() || {
        let bins = a.block.as_ref().unwrap().steps.bins();
        bins.iter().min() == bins.iter().max()
    } {
        a.advance(None).unwrap();
        k += 1;
        assert!(k < 2000, "no mid-interval point with differing bins found");
    }
    let dir = std::env::temp_dir().join(format!("spmhd-gblock-restart-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("d.bin");
    a.write_dump(&path).unwrap();
    let mut b = Simulation::from_dump(scene, &path).unwrap();
    std::fs::remove_dir_all(&dir).ok();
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
    let dir = std::env::temp_dir().join(format!("spmhd-grav-restart-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("d.bin");
    a.write_dump(&path).unwrap();
    let mut b = Simulation::from_dump(scene, &path).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    for _ in 0..10 {
        a.advance(None).unwrap();
        b.advance(None).unwrap();
    }
    assert!(a.particles == b.particles, "restarted gravity run differs");
    println!(
        "global gravity restart: {} particles identical after 10 more steps",
        a.particles.len()
    );
}

/// A dump of a gravity run read into a scene without `[physics.gravity]` is refused by name.
#[test]
fn gravity_dump_into_a_scene_without_gravity_is_refused() {
    let scene = evrard(300, "t_end = 1.0");
    let a = Simulation::new(scene.clone()).unwrap();
    let dir = std::env::temp_dir().join(format!("spmhd-grav-refuse-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("d.bin");
    a.write_dump(&path).unwrap();
    let mut plain = scene;
    plain.physics.gravity = None;
    let e = Simulation::from_dump(plain, &path).err().expect("refused");
    std::fs::remove_dir_all(&dir).ok();
    let e = e.to_string();
    println!("{e}");
    assert!(e.contains("physics.gravity") && e.contains("d.bin"), "{e}");
}
