//! Time-integration tests: uniform motion (Phantom `test_step`), the circularly polarised Alfvén
//! wave after one period (error and energy conservation), and exact restart from a dump.
// Component and particle loops read like the equations (as in the crate).
#![allow(clippy::needless_range_loop)]
mod common;
use common::*;
use spmhd::config::TimestepParams;
use spmhd::config::{Cleaning, Mhd, Physics, Resistivity, Viscosity};
use spmhd::config::{Output, RunControl};
use spmhd::evaluate::derivs;
use spmhd::integrate::step;
use spmhd::kernel::KernelKind;
use spmhd::neighbours::Domain;
use spmhd::scene::Scene;
use spmhd::setups::lattice::{lattice, Lattice};
use spmhd::setups::waves::circular_alfven_l1;
use spmhd::setups::Setup;
use spmhd::simulation::Simulation;
use spmhd::sph::eos::Eos;
use spmhd::state::Particles;
use spmhd::vec3::norm2;

#[test]
fn uniformly_moving_lattice_has_exactly_zero_derivatives() {
    // 16³ cubic lattice moving with v = (1,1,1), P = 0 (u = 0), B = 0, ψ = 0, Cullen–Dehnen
    // viscosity, Price resistivity and cleaning on; 10 steps of dt = 0.2 cross the periodic box.
    // h must stay at its lattice value (tol 3e-4, Phantom's) and every rate must be exactly 0.
    let ph = Physics {
        kernel: KernelKind::Cubic,
        hfact: None,
        tol_h: 1e-5,
        eos: Eos::Adiabatic { gamma: 5.0 / 3.0 },
        viscosity: Viscosity::default(),
        conductivity: Some(1.0),
        mhd: Some(Mhd {
            cleaning: Some(Cleaning::default()),
            ..Mhd::default()
        }),
        gravity: None,
        neighbours: Default::default(),
    };
    let dom = Domain::periodic_box([0.0; 3], [1.0; 3]);
    let x = lattice(Lattice::Cubic, &dom, 16).unwrap();
    let mut p = Particles::new(x.len(), &ph);
    let h0 = 1.2 / 16.0;
    for i in 0..x.len() {
        p.x[i] = x[i];
        p.v[i] = [1.0, 1.0, 1.0];
        p.m[i] = 1.0 / x.len() as f64;
        p.h[i] = h0;
    }
    let ts = TimestepParams::default();
    derivs(&mut p, &dom, &ph, &ts).unwrap();
    let mut worst_h: f64 = 0.0;
    for _ in 0..10 {
        step(&mut p, &dom, &ph, &ts, 0.2, None).unwrap();
        worst_h = worst_h.max(p.h.iter().map(|h| (h / h0 - 1.0).abs()).fold(0.0, f64::max));
        let m = p.mhd.as_ref().unwrap();
        let c = m.cleaning.as_ref().unwrap();
        let t = p.thermal.as_ref().unwrap();
        for i in 0..p.len() {
            assert_eq!(norm2(p.a[i]), 0.0, "dv/dt at {i}");
            assert_eq!(t.dudt[i], 0.0, "du/dt at {i}");
            assert_eq!(norm2(m.db_rho_dt[i]), 0.0, "d(B/rho)/dt at {i}");
            assert_eq!(c.dpsidt[i], 0.0, "dpsi/dt at {i}");
        }
    }
    eprintln!("uniform motion: max |h/h0 − 1| over 10 steps = {worst_h:.3e} (tol 3e-4); all rates exactly 0");
    assert!(worst_h < 3e-4);
}

fn alfven_scene(nx: usize, dissipative: bool) -> Scene {
    Scene {
        name: Some("alfven-test".into()),
        setup: Setup::CircularAlfven(spmhd::setups::circular_alfven::CircularAlfven {
            nx,
            ny: 8,
            amplitude: 0.1,
            pressure: 0.1,
        }),
        physics: Physics {
            kernel: KernelKind::Cubic,
            hfact: None,
            tol_h: 1e-4,
            eos: Eos::Adiabatic { gamma: 5.0 / 3.0 },
            viscosity: if dissipative {
                Viscosity::default()
            } else {
                Viscosity::None
            },
            conductivity: None,
            mhd: Some(Mhd {
                resistivity: if dissipative {
                    Resistivity::Price2018 { alpha_b: 1.0 }
                } else {
                    Resistivity::None
                },
                cleaning: dissipative.then(Cleaning::default),
                ..Mhd::default()
            }),
            gravity: None,
            neighbours: Default::default(),
        },
        run: RunControl {
            t_end: 1.0,
            dt_max: None,
            dt_fixed: None,
            tol_v: None,
            max_steps: None,
            timestep: TimestepParams::default(),
            timesteps: Default::default(),
            dtmax_dratio: None,
            rho_max: None,
        },
        output: Output::default(),
    }
}

#[test]
fn circular_alfven_wave_after_one_period() {
    // Exact solution: B_y = 0.1 sin(2π(x + t)); after one period the wave is back where it
    // started. Non-dissipative (α = 0, β = 0, α_B = 0, no cleaning): L1(B_y) and total energy
    // conservation |ΔE/E|; dissipative (Cullen–Dehnen, Price 2018 resistivity, cleaning): L1 only.
    // Tolerances (regression locks, beside the physical check that the error falls with resolution): ~1.3× the figures measured when the test was written (1.47e-2, 6.87e-3,
    // 7.06e-3 dissipative); the error must also fall with resolution.
    let mut l1s = Vec::new();
    for (nx, dissipative, tol_l1) in [(16, false, 1.9e-2), (32, false, 9e-3), (32, true, 9.5e-3)] {
        let mut sim = Simulation::new(alfven_scene(nx, dissipative)).unwrap();
        let e0 = sim.initial.total;
        let mut de: f64 = 0.0;
        while !sim.finished() {
            let r = sim.advance(None).unwrap();
            de = de.max((r.energies.total - e0).abs() / e0);
        }
        let l1 = circular_alfven_l1(&sim.particles, 0.1, sim.time);
        eprintln!(
            "circular Alfvén nx = {nx} ({} particles, {} steps, dissipative {dissipative}): L1(B_y) = {l1:.3e} (tol {tol_l1:.1e}), max |ΔE/E| = {de:.2e}",
            sim.particles.len(),
            sim.step
        );
        assert!(l1 < tol_l1, "L1 {l1}");
        if !dissipative {
            // Leapfrog energy error, O(dt²): measured 7.1e-5 (16) and 1.3e-5 (32).
            assert!(de < 1e-4, "energy error {de}");
        }
        l1s.push(l1);
    }
    let order = (l1s[0] / l1s[1]).log2();
    eprintln!("circular Alfvén L1 order between nx = 16 and 32: {order:.2} (min 0.8)");
    assert!(order > 0.8);
}

#[test]
fn restart_from_dump_reproduces_the_run_bitwise() {
    let mut scene = alfven_scene(16, true);
    scene.run.tol_v = Some(1e-2);
    let mut a = Simulation::new(scene.clone()).unwrap();
    for _ in 0..10 {
        a.advance(None).unwrap();
    }
    let mut b = Simulation::new(scene.clone()).unwrap();
    for _ in 0..5 {
        b.advance(None).unwrap();
    }
    let mut c = restart_via_dump(&b, scene, "restart").unwrap();
    drop(b);
    assert_eq!(c.step, 5);
    for _ in 0..5 {
        c.advance(None).unwrap();
    }
    assert_eq!(a.time, c.time);
    assert_eq!(a.particles, c.particles, "restarted run differs");
    eprintln!(
        "restart: 10 steps straight = 5 + dump + 5, bitwise (t = {})",
        c.time
    );
}

#[test]
#[ignore = "slow physics: .ci/run runs these with --ignored"]
fn brio_wu_l1_errors_at_two_resolutions() {
    // Brio & Wu shock tube at t = 0.1 against the 1D reference (`setups/mhd1d.rs`), cubic kernel
    // with h_fact 1.5 (≈113 neighbours, as Phantom's shock builds; see shock_tube.rs for why),
    // Cullen–Dehnen viscosity, conductivity α_u = 1, Price 2018 resistivity, cleaning. L1 over
    // |x| < ½. Tolerances (regression locks; the physical bound is the order below) ~1.3× the figures measured when written (nx 32: ρ 3.55e-2, v_x 5.92e-2,
    // B_y 8.63e-2; nx 64: ρ 2.25e-2, v_x 3.15e-2, B_y 5.03e-2); ρ must converge with order ≥ 0.5.
    let text = r#"
[setup]
type = "shock_tube"
problem = "brio_wu"
nx = NX
[physics]
kernel = "cubic"
hfact = 1.5
eos = { type = "adiabatic", gamma = 2.0 }
viscosity = { type = "cullen_dehnen" }
conductivity = 1.0
[physics.mhd]
resistivity = { type = "price2018" }
cleaning = {}
[run]
t_end = 0.1
"#;
    let mut rho = Vec::new();
    for (nx, tol) in [
        (32, [4.6e-2, 7.7e-2, 1.12e-1]),
        (64, [2.9e-2, 4.1e-2, 6.5e-2]),
    ] {
        let scene = Scene::from_toml(&text.patch("NX", &nx.to_string())).unwrap();
        let mut sim = Simulation::new(scene).unwrap();
        while !sim.finished() {
            sim.advance(None).unwrap();
        }
        let e = sim.errors();
        let get = |k: &str| e.iter().find(|(q, _)| q == k).unwrap().1;
        let (r, v, b) = (get("rho_l1"), get("vx_l1"), get("by_l1"));
        eprintln!(
            "Brio–Wu nx = {nx} ({} particles, {} steps): L1 rho {r:.3e} (tol {:.1e}), vx {v:.3e} (tol {:.1e}), By {b:.3e} (tol {:.1e}), P {:.3e}",
            sim.particles.len(),
            sim.step,
            tol[0],
            tol[1],
            tol[2],
            get("p_l1")
        );
        assert!(r < tol[0] && v < tol[1] && b < tol[2]);
        rho.push(r);
    }
    let order = (rho[0] / rho[1]).log2();
    eprintln!("Brio–Wu L1(rho) order between nx = 32 and 64: {order:.2} (min 0.5)");
    assert!(order > 0.5);
}

#[test]
#[ignore = "slow physics: .ci/run runs these with --ignored"]
fn sod_hydro_scene_allocates_no_mhd_and_matches_the_reference() {
    // Hydrodynamic scene: no [physics.mhd] → no MHD arrays. L1(ρ) against the reference at
    // t = 0.2 at nx = 32 and 64 with h_fact 1.5; tolerances (regression locks) 1.3× the figures measured when
    // written (1.58e-2, 1.03e-2), order ≥ 0.4 (measured 0.62). With h_fact 1.2 the plateau is
    // biased and L1 stalls at ~2.4e-2 (see shock_tube.rs).
    let text = r#"
[setup]
type = "shock_tube"
problem = "sod"
nx = NX
[physics]
hfact = 1.5
eos = { type = "adiabatic", gamma = 1.4 }
viscosity = { type = "cullen_dehnen" }
conductivity = 1.0
[run]
t_end = 0.2
"#;
    let mut l1 = Vec::new();
    for (nx, tol) in [(32, 2.1e-2), (64, 1.35e-2)] {
        let mut sim =
            Simulation::new(Scene::from_toml(&text.patch("NX", &nx.to_string())).unwrap()).unwrap();
        assert!(sim.particles.mhd.is_none());
        while !sim.finished() {
            sim.advance(None).unwrap();
        }
        assert!(sim.particles.mhd.is_none());
        let e = sim.errors();
        eprintln!(
            "Sod nx = {nx} ({} particles, {} steps): {e:?} (tol rho_l1 < {tol:.2e})",
            sim.particles.len(),
            sim.step
        );
        assert!(e.iter().all(|(q, _)| q != "by_l1"));
        assert!(e[0].1 < tol);
        l1.push(e[0].1);
    }
    let order = (l1[0] / l1[1]).log2();
    eprintln!("Sod L1(rho) order between nx = 32 and 64: {order:.2} (min 0.4)");
    assert!(order > 0.4);
}

#[test]
fn velocity_iteration_converges() {
    // Dissipative circular Alfvén wave, 16 × 8 × 8, one step after the start: the fixed-point
    // iteration v* ← v must contract; with tol_v = 1e-9 it reaches the tolerance within the 30
    // allowed iterations, and each further pass must reduce the error (measured figures printed).
    let mut errs = Vec::new();
    for tol in [1e30, 1e-3, 1e-6, 1e-9] {
        let mut scene = alfven_scene(16, true);
        scene.run.tol_v = Some(tol);
        let mut sim = Simulation::new(scene.clone()).unwrap();
        sim.advance(None).unwrap();
        let dom = sim.domain.clone();
        let dt = sim.dt_next.choose(f64::INFINITY).0;
        let info = step(
            &mut sim.particles,
            &dom,
            &scene.physics,
            &scene.run.timestep,
            dt,
            Some(tol),
        )
        .unwrap();
        eprintln!(
            "tol_v {tol:e}: {} iterations, final error {:.3e}",
            info.velocity_iterations, info.velocity_error
        );
        if tol < 1.0 {
            assert!(info.velocity_error < tol);
        }
        errs.push((info.velocity_iterations, info.velocity_error));
    }
    assert_eq!(errs[0].0, 0);
    assert!(
        errs[3].0 > errs[1].0,
        "a tighter tolerance needs more passes"
    );
}

#[test]
#[ignore = "slow physics: .ci/run runs these with --ignored"]
fn ryu_jones_2a_l1_errors_at_two_resolutions() {
    // Ryu & Jones 2a (seven waves) at t = 0.2 against the 1D reference, same physics as Brio–Wu.
    // h_fact 1.5. Tolerances (regression locks; the physical bound is the order below) ~1.3× the figures measured when written (nx 32: ρ 4.59e-2,
    // v_x 4.30e-2, B_y 4.29e-2; nx 64: ρ 3.10e-2, v_x 2.65e-2, B_y 2.81e-2); ρ order ≥ 0.4
    // (measured 0.57).
    let text = r#"
[setup]
type = "shock_tube"
problem = "ryu_jones2a"
nx = NX
[physics]
hfact = 1.5
eos = { type = "adiabatic", gamma = 1.6666666666666667 }
viscosity = { type = "cullen_dehnen" }
conductivity = 1.0
[physics.mhd]
resistivity = { type = "price2018" }
cleaning = {}
[run]
t_end = 0.2
"#;
    let mut rho = Vec::new();
    for (nx, tol) in [
        (32, [6.0e-2, 5.6e-2, 5.6e-2]),
        (64, [4.0e-2, 3.4e-2, 3.7e-2]),
    ] {
        let mut sim =
            Simulation::new(Scene::from_toml(&text.patch("NX", &nx.to_string())).unwrap()).unwrap();
        while !sim.finished() {
            sim.advance(None).unwrap();
        }
        let e = sim.errors();
        let get = |k: &str| e.iter().find(|(q, _)| q == k).unwrap().1;
        let (r, v, b) = (get("rho_l1"), get("vx_l1"), get("by_l1"));
        eprintln!(
            "Ryu–Jones 2a nx = {nx} ({} particles, {} steps): L1 rho {r:.3e} (tol {:.1e}), vx {v:.3e} (tol {:.1e}), By {b:.3e} (tol {:.1e})",
            sim.particles.len(),
            sim.step,
            tol[0],
            tol[1],
            tol[2]
        );
        assert!(r < tol[0] && v < tol[1] && b < tol[2]);
        rho.push(r);
    }
    let order = (rho[0] / rho[1]).log2();
    eprintln!("Ryu–Jones 2a L1(rho) order between nx = 32 and 64: {order:.2} (min 0.4)");
    assert!(order > 0.4);
}

#[test]
fn standing_alfven_wave_in_the_close_packed_box() {
    // The wave-damping box of spec §9.1(a) without any dissipation (Wendland C4, isothermal
    // c_s = 1, B = x̂, v_z = 0.01 sin 2πx, α = 0, α_B = 0, no cleaning), n_x = 16 (3 840
    // particles): B_z,rms(t) against the exact (0.01/√2)|sin 2πt| over a quarter period, as
    // Phantom's L2 over steps. Tolerance (a regression lock) 1.3× the value measured when written (6.03e-5; Phantom's
    // damped-wave test at n_x 32 allows 7.15e-5).
    let text = r#"
[setup]
type = "standing_alfven"
nx = 16
[physics]
kernel = "wendland_c4"
eos = { type = "isothermal", cs = 1.0 }
viscosity = { type = "none" }
[physics.mhd]
resistivity = { type = "none" }
[run]
t_end = 0.25
"#;
    let mut sim = Simulation::new(Scene::from_toml(text).unwrap()).unwrap();
    let mut sq = 0.0;
    let mut n = 0;
    while !sim.finished() {
        sim.advance(None).unwrap();
        let e = sim.errors();
        let (num, exact) = (e[0].1, e[1].1);
        sq += (num - exact).powi(2);
        n += 1;
    }
    let l2 = (sq / n as f64).sqrt();
    let last = sim.errors();
    eprintln!(
        "standing Alfvén (n_x 16, {} particles, {n} steps): L2(B_z,rms) = {l2:.3e} (tol 7.8e-5); at t = {}: {:.5e} vs exact {:.5e}",
        sim.particles.len(),
        sim.time,
        last[0].1,
        last[1].1
    );
    assert!(l2 < 7.8e-5);
}

#[test]
fn ryu_jones_1a_with_boundary_particles() {
    // Colliding flows (v = ±10) in an open tube with boundary particles at |x| > 1.5, t = 0.08,
    // nx = 32 (8 192 particles), h_fact 1.5. Boundary particles must keep their velocity exactly;
    // L1 errors against the reference, tolerances (regression locks) 1.3× the figures measured when written
    // (ρ 1.62e-1, v_x 4.67e-1, B_y 2.68e-1; with h_fact 1.2 they were 3.31e-1, 1.03, 5.08e-1).
    let text = r#"
[setup]
type = "shock_tube"
problem = "ryu_jones1a"
nx = 32
[physics]
hfact = 1.5
eos = { type = "adiabatic", gamma = 1.6666666666666667 }
viscosity = { type = "cullen_dehnen" }
conductivity = 1.0
[physics.mhd]
resistivity = { type = "price2018" }
cleaning = {}
[run]
t_end = 0.08
"#;
    let mut sim = Simulation::new(Scene::from_toml(text).unwrap()).unwrap();
    let v0: Vec<_> = sim.particles.v.clone();
    let nfixed = sim.particles.fixed.iter().filter(|&&f| f).count();
    assert!(nfixed > 0);
    while !sim.finished() {
        sim.advance(None).unwrap();
    }
    let p = &sim.particles;
    for i in 0..p.len() {
        if p.fixed[i] {
            assert_eq!(p.v[i], v0[i], "boundary particle {i} was kicked");
        }
    }
    let e = sim.errors();
    let get = |k: &str| e.iter().find(|(q, _)| q == k).unwrap().1;
    let (r, v, b) = (get("rho_l1"), get("vx_l1"), get("by_l1"));
    eprintln!(
        "Ryu–Jones 1a nx = 32 ({} particles, {nfixed} boundary, {} steps): L1 rho {r:.3e} (tol 2.1e-1), vx {v:.3e} (tol 6.1e-1), By {b:.3e} (tol 3.5e-1)",
        p.len(),
        sim.step
    );
    assert!(r < 2.1e-1 && v < 6.1e-1 && b < 3.5e-1);
}
