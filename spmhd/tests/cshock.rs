//! The ambipolar C-shock (Mac Low et al. 1995; Phantom `nimhdshock` case 7, spec §9.3) at CI size
//! against the steady profile of `setups::cshock_reference` (scene `examples/scenes/cshock.toml`).
// Component and particle loops read like the equations (as in the crate).
#![allow(clippy::needless_range_loop)]
mod common;
use common::*;
use spmhd::scene::Scene;
use spmhd::simulation::Simulation;

/// The scene at another resolution, end time and box half-length.
fn cshock_scene(nx: usize, t_end: f64, x_max: f64) -> Scene {
    let text = include_str!("../../examples/scenes/cshock.toml")
        .patch("nx = 30", &format!("nx = {nx}"))
        .patch("t_end = 1.5e6", &format!("t_end = {t_end:e}"))
        .patch("x_max = 9.3e6", &format!("x_max = {x_max:e}"));
    Scene::from_toml(&text).unwrap()
}

fn get(e: &[(String, f64)], key: &str) -> f64 {
    e.iter()
        .find(|(k, _)| k == key)
        .unwrap_or_else(|| panic!("no error `{key}`"))
        .1
}

/// Run to t_end, printing and returning the errors at each of `checkpoints` (and at t_end).
fn run_cshock(nx: usize, t_end: f64, x_max: f64, checkpoints: &[f64]) -> Vec<Vec<(String, f64)>> {
    let mut sim = Simulation::new(cshock_scene(nx, t_end, x_max)).unwrap();
    let start = std::time::Instant::now();
    let mut next = 0;
    let mut all = Vec::new();
    while !sim.finished() {
        let stop = checkpoints.get(next).copied();
        sim.advance(stop).unwrap();
        if stop.is_some_and(|s| sim.time >= s * (1.0 - 1e-12)) || sim.finished() {
            let e = sim.errors();
            eprintln!(
                "C-shock n_x = {nx}, {} particles, t = {:.3e}, step {}, {:.1} s: L2 ρ {:.4e} v_x {:.4e} \
                 v_y {:.4e} B_y {:.4e} ({} compared); x_mid right {:.4e} left {:.4e}, s_f t = {:.4e}",
                sim.particles.len(),
                sim.time,
                sim.step,
                start.elapsed().as_secs_f64(),
                get(&e, "L2_rho"),
                get(&e, "L2_vx"),
                get(&e, "L2_vy"),
                get(&e, "L2_By"),
                get(&e, "compared_particles"),
                get(&e, "x_mid_right"),
                get(&e, "x_mid_left"),
                get(&e, "x_mid_ref_s_t"),
            );
            all.push(e);
            next += 1;
        }
    }
    all
}

/// Run n_x to t = 1.5e6 with a checkpoint at 1e6 and check the physics (shock speed, mirror
/// symmetry, C-shock resolved well below a jump's error, the formation transient leaving) and the
/// L2 errors at 1.5e6 against `bound` (regression locks, see the call sites).
fn check_cshock(nx: usize, x_max: f64, bound: [f64; 4]) {
    let e = run_cshock(nx, 1.5e6, x_max, &[1e6]);
    let (e1, e2) = (&e[0], &e[1]);
    let l2 = |e: &[(String, f64)]| ["L2_rho", "L2_vx", "L2_vy", "L2_By"].map(|k| get(e, k));
    let (a, b) = (l2(e1), l2(e2));
    // The shock speed measured between t = 1e6 and 1.5e6 against s_f = 0.5324 from the jump
    // conditions with the central slow shock; a reflecting-wall speed (0.620) would be 16 % off.
    let speed = (get(e2, "x_mid_right") - get(e1, "x_mid_right")) / 5e5;
    let sf = get(e2, "shock_speed_ref");
    eprintln!(
        "measured shock speed {speed:.4} (reference {sf:.4}); L2 at 1e6 {a:.4?}, 1.5e6 {b:.4?}"
    );
    assert!((speed / sf - 1.0).abs() < 0.05, "speed {speed} vs {sf}");
    // The two shocks are mirror images (the lattice is not exactly, so 1e-3 of the position).
    let (xr, xl) = (get(e2, "x_mid_right"), get(e2, "x_mid_left"));
    assert!((xr - xl).abs() < 1e-3 * xr, "{xr} {xl}");
    // What an ideal-MHD jump (no ambipolar structure: a step at the midpoint) would score against
    // the profile over the same window, weighted by ρ like the particles: the run must resolve
    // the C-shock well below that.
    let prof = spmhd::setups::cshock::reference(&cshock_scene(nx, 1.5e6, x_max).physics).unwrap();
    let lo = spmhd::setups::cshock::WINDOW
        .0
        .max(spmhd::setups::cshock::CENTRE_EXCLUDED - xr);
    let (mut step, mut w) = ([0.0; 4], 0.0);
    for k in 0..=2000 {
        let xi = lo + (spmhd::setups::cshock::WINDOW.1 - lo) * k as f64 / 2000.0;
        let r = prof.at(xi);
        let d = if xi < 0.0 { prof.down } else { prof.up };
        let jump = [d.rho, d.vx, d.vy, d.by];
        for q in 0..4 {
            step[q] += r[0] * (r[q] - jump[q]).powi(2);
        }
        w += r[0];
    }
    let step = step.map(|x| (x / w).sqrt());
    eprintln!("a step at the midpoint would score {step:.4?}");
    // Measured (n_x = 20, 2 threads, 385 s on the loaded 2-core machine): t = 1e6: 8.798e-1,
    // 4.822e-1, 2.132e-1, 3.544e-1; t = 1.5e6: 4.498e-1, 3.637e-1, 2.140e-1, 3.866e-1 (ρ, v_x,
    // v_y, B_y; the jumps are 7.0, 4.36, 0.84, 5.9); shock speed 0.5335. At n_x = 30
    // (`cshock_scene_size`): t = 1e6: 4.720e-1, 3.079e-1, 1.289e-1, 2.156e-1; t = 1.5e6:
    // 4.610e-1, 2.465e-1, 1.533e-1, 2.523e-1, speed 0.5324. So v_x, v_y, B_y fall by 0.65–0.72
    // for 1.5× the resolution (all four by 0.54–0.64 at t = 1e6), while ρ at t = 1.5e6 does not
    // (4.50e-1 → 4.61e-1): these are resolution-limited figures. The bounds are the n_x = 20 ones
    // + 25 %: the step sequence alone moves them by up to 10 % (the n_x = 30 scene without the
    // t = 1e6 checkpoint: 4.936e-1, 2.229e-1, 1.538e-1, 2.655e-1), and so may the thread count. A step at the midpoint
    // scores 3.342, 0.963, 0.141, 0.996: ρ, v_x and B_y must be below half of that (the run
    // resolves the C-shock, measured ratios 0.13, 0.38, 0.39); v_y is no discriminator (the
    // downstream v_y still carries the collision's transient, and a step scores only 0.141), so
    // it is only bounded. ρ and v_x must also fall from t = 1e6 to 1.5e6 as the formation
    // transient leaves the window.
    for q in 0..4 {
        assert!(b[q] <= bound[q], "L2 {q}: {:.4e} > {:.2e}", b[q], bound[q]);
    }
    for q in [0, 1, 3] {
        assert!(
            b[q] < 0.5 * step[q],
            "L2 {q} {:.4e} not below half a step's {:.4e}",
            b[q],
            step[q]
        );
    }
    assert!(b[0] < a[0] && b[1] < a[1], "{a:?} {b:?}");
}

#[test]
#[ignore = "slow physics: .ci/run runs these with --ignored"]
fn cshock_ci_size() {
    // n_x = 20 (dx = 2e5, 1/10 of Phantom's resolution) to t = 1.5e6 with x_max = 9.6e6 (the
    // inflowing boundary zone is then still 3.4e5 beyond the compared window): 13 824 particles,
    // 321 steps. Not the ~20 s of a CI test: 385 s on this shared 2-core machine at load ~7 (the
    // box must hold the gas that flows in at 4.45 while the shock moves out at 0.53).
    // Regression lock: the n_x = 20 figures + 25 % (`check_cshock`'s comment); the physical
    // bounds are the speed, symmetry and half-a-step checks inside.
    check_cshock(20, 9.6e6, [0.56, 0.45, 0.27, 0.48]);
}

#[test]
#[ignore = "the scene's size (n_x = 30, t = 1.5e6): many minutes; run with --ignored to re-measure"]
fn cshock_scene_size() {
    // The scene's resolution; the same physical checks. Regression lock: the n_x = 30 figures
    // measured with this checkpoint sequence (4.610e-1, 2.465e-1, 1.533e-1, 2.523e-1) + 25 %.
    check_cshock(30, 9.3e6, [0.58, 0.31, 0.19, 0.32]);
}
