//! Whole runs with self-gravity wired in (`[physics.gravity]`, `gravity::stage`): the uniform
//! sphere's potential energy, the pressure-free collapse against the parametric solution, the
//! Evrard collapse's total energy, a rotating collapse's angular momentum, and that a scene
//! without gravity allocates and computes nothing of it. Each prints its figure and tolerance.
use spmhd::scene::Scene;
use spmhd::setups::Setup;
use spmhd::simulation::Simulation;
use spmhd::vec3::cross;

fn freefall_scene(np: usize, omega: f64, theta: f64, t_end: f64) -> Scene {
    Scene::from_toml(&format!(
        r#"
name = "freefall-test"
[setup]
type = "freefall"
np = {np}
omega = {omega}
[physics]
kernel = "cubic"
eos = {{ type = "isothermal", cs = 1e-3 }}
viscosity = {{ type = "none" }}
[physics.gravity]
theta = {theta}
G = 1.0
[run]
t_end = {t_end}
"#
    ))
    .expect("scene")
}

fn run_to_end(sim: &mut Simulation) {
    while !sim.finished() {
        sim.advance(None).expect("step");
    }
}

fn angular_momentum(sim: &Simulation) -> [f64; 3] {
    let p = &sim.particles;
    let mut l = [0.0; 3];
    for i in 0..p.len() {
        let li = cross(p.x[i], p.v[i]);
        for d in 0..3 {
            l[d] += p.m[i] * li[d];
        }
    }
    l
}

#[test]
fn uniform_sphere_potential_energy_is_minus_three_fifths() {
    // E_pot of the first evaluation against −3GM²/5R. Two departures from the continuum, both
    // shrinking with N: kernel softening (a softened pair's potential is shallower than −1/r
    // within 2h) and the lattice sphere's surface (its outermost layer is not the continuum
    // edge). Both are O(h/R) ≈ 0.1 at N = 4000 times the small fraction of pairs involved; the
    // tolerance 1e-2 is the physical bound, the measured figure is printed.
    let sim = Simulation::new(freefall_scene(4000, 0.0, 0.5, 0.1)).expect("sim");
    let e = sim
        .particles
        .gravity
        .as_ref()
        .expect("gravity storage")
        .e_pot;
    let rel = (e / -0.6 - 1.0).abs();
    eprintln!("E_pot = {e:.6} vs −0.6: rel {rel:.3e} (tol 1e-2)");
    assert!(rel < 1e-2);
    assert_eq!(sim.initial.potential, e);
}

#[test]
fn pressure_free_collapse_follows_the_parametric_solution() {
    // N ≈ 4000, θ = 0.5, to t = 1.0 = 0.900 t_ff. Measured on this branch: ρ_c 3.8e-3, interior
    // shells ≤ 1.5 %, the outermost shell 9 % behind (N = 1000: 2.7e-2 and 18 %). The outer
    // shell lags because the surface particles' h is the largest (their SPH density is
    // half-kernel deficient) and their softened gravity is weaker than 1/r² over 2h ≈ 0.2R; the
    // error halves from N = 1000 to 4000 (h ratio 1.6), i.e. resolution-limited. Tolerances:
    // ρ_c 1e-2 (the central average spans 41 particles whose lattice noise is ~1e-3, plus the
    // integrator's O(dt²) with 22 steps); shells 0–8 within 3 % (about h/R · r_shell-step
    // noise); outermost shell 0.15 (softening-dominated, ~1.6× the measured: regression lock).
    let mut sim = Simulation::new(freefall_scene(4000, 0.0, 0.5, 1.0)).expect("sim");
    run_to_end(&mut sim);
    let Setup::Freefall(ff) = &sim.scene.setup else {
        unreachable!()
    };
    let refc = ff.reference(1.0).expect("ref");
    let tau = sim.time / refc.t_ff;
    let rho_c = spmhd::setups::collapse::central_density(&sim.particles);
    let rho_ref = refc.central_density(sim.time).expect("rho");
    let rel = (rho_c / rho_ref - 1.0).abs();
    let shells = ff
        .shell_errors(&sim.particles, sim.time, 1.0)
        .expect("shells");
    eprintln!(
        "t/t_ff = {tau:.4}: rho_c = {rho_c:.5} vs {rho_ref:.5} (rel {rel:.3e}, tol 1e-2); shells {:?} (tol 0.03, outermost 0.15)",
        shells.iter().map(|s| format!("{s:.2e}")).collect::<Vec<_>>()
    );
    assert!(tau >= 0.9);
    assert!(rel < 1e-2);
    for s in &shells[..9] {
        assert!(*s < 0.03);
    }
    assert!(shells[9] < 0.15);
}

#[test]
fn evrard_conserves_total_energy_through_the_bounce() {
    // N ≈ 1000, to t = 3 (the bounce is at t ≈ 1.1). Energy is not exactly conserved: the tree's
    // node forces are not pairwise antisymmetric (RMS force error ~1e-3 at θ = 0.5, gravity
    // tests), and the global-step leapfrog conserves only a nearby (shadow) energy.
    // Measured 5.8e-4 worst over the run (5.8e-4 also from `nimhd run` at N = 1000); tolerance
    // 2e-3 ≈ 3.5× measured, a regression lock; the physical expectation is an error of the
    // order of the tree's RMS force error (≤ 1e-3 at θ = 0.5) times the fraction of E_pot
    // converted, which 2e-3 also covers.
    let scene = Scene::from_toml(
        r#"
name = "evrard-test"
[setup]
type = "evrard"
np = 1000
[physics]
kernel = "cubic"
eos = { type = "adiabatic", gamma = 1.6666666666666667 }
viscosity = { type = "cullen_dehnen" }
[physics.gravity]
theta = 0.5
[run]
t_end = 3.0
"#,
    )
    .expect("scene");
    let mut sim = Simulation::new(scene).expect("sim");
    let e0 = sim.initial.total;
    let mut worst: f64 = 0.0;
    let mut ekin_max: f64 = 0.0;
    while !sim.finished() {
        let r = sim.advance(None).expect("step");
        worst = worst.max((r.energies.total - e0).abs() / e0.abs());
        ekin_max = ekin_max.max(r.energies.kinetic);
    }
    eprintln!(
        "Evrard N = {}: E0 = {e0:.5}, worst |ΔE|/|E0| = {worst:.3e} (tol 2e-3), max E_kin = {ekin_max:.4}",
        sim.particles.len()
    );
    assert!(worst < 2e-3);
    // Through the bounce: the collapse converted a good part of E_pot into motion.
    assert!(ekin_max > 0.1);
}

#[test]
fn rotating_collapse_keeps_its_angular_momentum() {
    // Rotating uniform sphere (Ω = 0.5, E_rot/|E_pot| ≈ 0.04), pressure-free, no viscosity, to
    // 0.9 t_ff. Pressure forces are pairwise central and the leapfrog conserves L for central
    // forces, so only the tree's far field (node forces not pairwise antisymmetric) changes L_z;
    // its size scales with the force error, so θ = 0.3 must do better than θ = 0.5. Measured
    // (N ≈ 1000, 20 steps): 1.0e-5 at θ = 0.5, 4.1e-9 at θ = 0.3. Tolerance 1e-4 at θ = 0.5
    // (10× measured: a regression lock; the far-field torque is a small fraction of the RMS
    // force error ~1e-3 because errors of random sign cancel in Σ r × m a), and θ = 0.3 must
    // drift less than θ = 0.5.
    let mut drift = Vec::new();
    for theta in [0.5, 0.3] {
        let mut sim = Simulation::new(freefall_scene(1000, 0.5, theta, 1.0)).expect("sim");
        let l0 = angular_momentum(&sim)[2];
        run_to_end(&mut sim);
        let l = angular_momentum(&sim);
        let rel = ((l[2] - l0) / l0).abs();
        eprintln!(
            "theta = {theta}: L_z {l0:.6e} -> {:.6e}, rel change {rel:.3e}; |L_x|,|L_y| = {:.2e},{:.2e}",
            l[2],
            l[0].abs(),
            l[1].abs()
        );
        drift.push(rel);
    }
    eprintln!("tol: θ = 0.5 drift < 1e-4, θ = 0.3 drift < θ = 0.5 drift");
    assert!(drift[0] < 1e-4, "θ = 0.5 drift {}", drift[0]);
    assert!(drift[1] < drift[0], "θ = 0.3 drift {}", drift[1]);
}

#[test]
fn a_scene_without_gravity_holds_and_computes_none() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/scenes/sod.toml"
    ))
    .expect("sod scene");
    check_no_gravity(Scene::from_toml(&text).expect("sod"));
}

fn check_no_gravity(scene: Scene) {
    assert!(scene.physics.gravity.is_none());
    let mut sim = Simulation::new(scene).expect("sim");
    assert!(sim.particles.gravity.is_none());
    let r = sim.advance(None).expect("step");
    assert!(sim.particles.gravity.is_none());
    assert_eq!(r.energies.potential, 0.0);
    eprintln!("no [physics.gravity]: particles.gravity = None, E_pot = 0 after a step");
}

#[test]
fn gravity_settings_are_validated_with_their_key() {
    let bad = |theta: &str, g: &str, want: &str| {
        let text = freefall_toml_with(theta, g);
        let e = Scene::from_toml(&text).expect_err("must fail").to_string();
        eprintln!("{e}");
        assert!(e.contains(want), "{e}");
    };
    bad("1.5", "1.0", "physics.gravity.theta");
    bad("0.5", "-1.0", "physics.gravity.G");
    // No gravity table: the freefall setup refuses to build.
    let text =
        freefall_toml_with("0.5", "1.0").replace("[physics.gravity]\ntheta = 0.5\nG = 1.0\n", "");
    let s = Scene::from_toml(&text).expect("parses");
    let e = Simulation::new(s).err().expect("no gravity").to_string();
    assert!(e.contains("physics.gravity"), "{e}");
}

fn freefall_toml_with(theta: &str, g: &str) -> String {
    format!(
        "name = \"x\"\n[setup]\ntype = \"freefall\"\nnp = 100\n[physics]\neos = {{ type = \"isothermal\", cs = 1e-3 }}\n[physics.gravity]\ntheta = {theta}\nG = {g}\n[run]\nt_end = 0.1\n"
    )
}
