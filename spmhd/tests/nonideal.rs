//! Non-ideal MHD tests (spec §9.1 and issue 6): Ohmic decay of a sine mode against e^{−ηk²t},
//! Phantom's wave damping by ambipolar diffusion in a CI-sized box, nicil's η through the pipeline,
//! the heating/induction energy balance, and super-timestepping (stability and accuracy).
// Component and particle loops read like the equations (as in the crate).
#![allow(clippy::needless_range_loop)]
mod common;
use common::*;
use spmhd::integrate::step;
use spmhd::scene::Scene;
use spmhd::setups::waves::sine_amplitude;
use spmhd::simulation::Simulation;
use spmhd::timestep::Limit;
use std::f64::consts::PI;

fn err(sim: &Simulation, key: &str) -> f64 {
    sim.errors()
        .into_iter()
        .find(|(k, _)| k == key)
        .unwrap_or_else(|| panic!("no error `{key}`"))
        .1
}

#[test]
fn ohmic_decay_of_a_sine_mode() {
    // B_z = A sin kx, k = 2π, η_O = 0.01, to ηk²t = 0.5 (amplitude e^{-1/2}) with explicit steps
    // limited by dt_O or Courant. Error of the projected amplitude against A e^{−ηk²t}, at two
    // resolutions: the SPH second derivative's error falls as (kh)², so the error must fall by
    // ≥ 3× from n_x = 16 to 32 and be ≤ 1 % at n_x = 32 (measured 2.43e-2 and 4.68e-3, 5.2×).
    let eta = 0.01;
    let t_end = 0.5 / (eta * 4.0 * PI * PI);
    let mut errs = Vec::new();
    for nx in [16, 32] {
        let scene = decay_scene(
            nx,
            &format!("{{ type = \"semi_constant\", C_OR = {eta} }}"),
            "explicit",
            t_end,
            "{ type = \"isothermal\", cs = 1.0 }",
        );
        let mut sim = Simulation::new(scene).unwrap();
        let mut limits = std::collections::BTreeSet::new();
        while !sim.finished() {
            let r = sim.advance(None).unwrap();
            limits.insert(r.limit.name());
        }
        let e = err(&sim, "bz_amplitude_rel_err");
        eprintln!(
            "Ohmic decay n_x = {nx}: amplitude {:.6e} vs exact {:.6e}, rel err {e:.3e}, {} steps, limits {limits:?}",
            err(&sim, "bz_amplitude"),
            err(&sim, "bz_amplitude_exact"),
            sim.step
        );
        errs.push(e);
    }
    assert!(errs[1] <= 1e-2, "n_x = 32 error {:.3e} > 1e-2", errs[1]);
    assert!(
        errs[0] / errs[1] >= 3.0,
        "error ratio {:.2} < 3",
        errs[0] / errs[1]
    );
}

#[test]
fn ohmic_timestep_sets_dt_and_is_reported() {
    // η_O = 0.1 on n_x = 32: dt_O = 0.12 h²/η ≈ 2.0e-3 is below Courant 0.3 h/c_s ≈ 1.1e-2, so the
    // step log must name "ohmic" and dt must equal C_diff h_min²/η_O to 1e-12.
    let scene = decay_scene(
        32,
        "{ type = \"semi_constant\", C_OR = 0.1 }",
        "explicit",
        0.01,
        "{ type = \"isothermal\", cs = 1.0 }",
    );
    let mut sim = Simulation::new(scene).unwrap();
    let hmin = sim
        .particles
        .h
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let want = 0.12 * hmin * hmin / 0.1;
    let r = sim.advance(None).unwrap();
    eprintln!(
        "dt = {:.6e} ({}), C_diff h²/η = {want:.6e}, Courant {:.3e}",
        r.dt,
        r.limit.name(),
        sim.dt_next.courant
    );
    assert_eq!(r.limit, Limit::Ohmic);
    assert!((r.dt / want - 1.0).abs() < 1e-12);
}

#[test]
fn nonideal_heating_balances_the_magnetic_energy_loss() {
    // Adiabatic gas at rest, Ohmic + ambipolar (+ Hall, which does no work): with v = 0 the only
    // rates are the non-ideal ones, and Σ_a m_a [du_a/dt + B_a·d(B/ρ)_a/dt] = 0 (the difference
    // curl for J and the symmetric curl of D are conjugate). Tolerance 1e-10 relative to Σ m du/dt.
    let scene = decay_scene(
        16,
        "{ type = \"semi_constant\", C_OR = 0.05, C_HE = -0.3, C_AD = 2.0 }",
        "explicit",
        1.0,
        "{ type = \"adiabatic\", gamma = 1.6666666666666667 }",
    );
    let sim = Simulation::new(scene).unwrap();
    let p = &sim.particles;
    let m = p.mhd.as_ref().unwrap();
    let t = p.thermal.as_ref().unwrap();
    let heat: f64 = (0..p.len()).map(|i| p.m[i] * t.dudt[i]).sum();
    let demag: f64 = (0..p.len())
        .map(|i| p.m[i] * spmhd::vec3::dot(m.b[i], m.db_rho_dt[i]))
        .sum();
    let rel = (heat + demag).abs() / heat;
    eprintln!(
        "Σ m du/dt = {heat:.6e}, Σ m B·d(B/ρ)/dt = {demag:.6e}, relative imbalance {rel:.3e}"
    );
    assert!(heat > 0.0 && rel < 1e-10);
}

#[test]
fn ideal_scene_allocates_and_computes_nothing_nonideal() {
    let text = r#"
[setup]
type = "sine_decay"
nx = 8
slab = 6
[physics]
eos = { type = "isothermal", cs = 1.0 }
[physics.mhd]
[run]
t_end = 1.0
"#;
    let sim = Simulation::new(Scene::from_toml(text).unwrap()).unwrap();
    let m = sim.particles.mhd.as_ref().unwrap();
    assert!(m.eta.is_empty() && m.network.is_none());
    let d = sim.dt_next;
    assert!(d.ohmic.is_infinite() && d.hall.is_infinite() && d.ambipolar.is_infinite());
    // Constant η: no ionisation state either.
    let s = decay_scene(
        8,
        "{ type = \"constant\", eta_ohm = 0.1 }",
        "explicit",
        1.0,
        "{ type = \"isothermal\", cs = 1.0 }",
    );
    let sim = Simulation::new(s).unwrap();
    let m = sim.particles.mhd.as_ref().unwrap();
    assert!(m.network.is_none() && m.eta.iter().all(|e| *e == [0.1, 0.0, 0.0]));
}

#[test]
fn bad_nonideal_keys_are_named() {
    let base = decay_scene(
        8,
        "{ type = \"semi_constant\", C_OR = 0.1 }",
        "explicit",
        1.0,
        "{ type = \"isothermal\", cs = 1.0 }",
    );
    let mut s = base.clone();
    if let Some(ni) = s.physics.mhd.as_mut().unwrap().nonideal.as_mut() {
        ni.eta = spmhd::config::nonideal::EtaSource::SemiConstant {
            c_or: Some(-1.0),
            c_he: None,
            c_ad: None,
        };
    }
    let e = s.validate().unwrap_err().to_string();
    assert!(e.contains("C_OR") && e.contains("-1"), "{e}");
    let text = r#"
[setup]
type = "sine_decay"
nx = 8
slab = 6
[physics]
eos = { type = "isothermal", cs = 1.0 }
[physics.mhd.nonideal]
eta = { type = "semi_constant", C_OR = 0.1 }
integrator = "implicit"
[run]
t_end = 1.0
"#;
    let e = Scene::from_toml(text).unwrap_err().to_string();
    eprintln!("{e}");
    assert!(e.contains("implicit"), "{e}");
    let e = Scene::from_toml(&text.patch("integrator = \"implicit\"", "c_diff = 0.0"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("c_diff"), "{e}");
    let e = Scene::from_toml(
        &text
            .patch("integrator = \"implicit\"", "")
            .patch("C_OR = 0.1", "C_XX = 1"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("C_XX"), "{e}");
}

/// The wave-damping scene of `examples/scenes/wavedamp.toml` at another resolution.
fn wavedamp_scene(nx: usize) -> Scene {
    let text =
        include_str!("../../examples/scenes/wavedamp.toml").patch("nx = 32", &format!("nx = {nx}"));
    Scene::from_toml(&text).unwrap()
}

#[test]
fn wave_damping_by_ambipolar_diffusion_ci_size() {
    // Phantom's test (spec §9.1(a)) at n_x = 16 (3 840 particles) instead of 32: fixed dt 4e-3,
    // 125 steps; the run fails if the computed dt ever drops below 4e-3 (Simulation::advance).
    // Phantom's tolerance at n_x = 32 is L2 ≤ 7.15e-5 (the full size is the scene
    // `examples/scenes/wavedamp.toml`: measured 5.36e-5, Phantom 5.41e-5). The error is second
    // order in h, so at half the resolution the tolerance is 4 × 7.15e-5 = 2.86e-4.
    let mut sim = Simulation::new(wavedamp_scene(16)).unwrap();
    let mut dt_min = f64::INFINITY;
    while !sim.finished() {
        sim.advance(None).unwrap();
        dt_min = dt_min.min(sim.dt_next.choose(f64::INFINITY).0);
    }
    let l2 = err(&sim, "L2_Bz_rms");
    let l2x = err(&sim, "L2_Bz_rms_exact");
    eprintln!(
        "wave damping n_x = 16, {} particles, {} steps: L2_Bz_rms = {l2:.4e} (exact form {l2x:.4e}), smallest computed dt {dt_min:.4e}",
        sim.particles.len(),
        sim.step
    );
    assert_eq!(sim.step, 125);
    assert!(dt_min >= 4e-3);
    assert!(l2 <= 2.86e-4, "L2 {l2:.4e} > 2.86e-4");
}

#[test]
fn nicil_eta_through_the_pipeline() {
    // Spec §9.1(c): the two states of Phantom's test (ρ = 7.42e-18 g cm⁻³, B = 8.13e-5 G,
    // T ≈ 13.72 K; ρ = 4.6e-3, B = 192 G, T ≈ 7638.88 K), nicil's full network (defaults), all three
    // terms. Code units: udist = 1e16 cm, umass such that code ρ = 1 is the state's density,
    // G = 1 for utime; c_s set so that T = μ m_p c_s²/k_B is the state's temperature. A uniform box
    // (n_x = 8 close-packed, B = B_x x̂); two evaluations, so the second starts from the first's
    // per-particle warm state. Every particle's η·unit_eta must match nicil called directly (cold
    // start) at that particle's ρ, T, |B| to 1e-10 relative (Ohm, AD) and 2e-7 (Hall), Phantom's
    // tolerances.
    for (rho_cgs, b_g, t_k) in [(7.42e-18, 8.13e-5, 13.7198), (4.6e-3, 192.0, 7638.88)] {
        let (scene, units) = network_box(rho_cgs, b_g, t_k, "");
        let mu = nicil::constants::mu_cold();
        let mut sim = Simulation::new(scene.clone()).unwrap();
        spmhd::evaluate::derivs(
            &mut sim.particles,
            &sim.domain,
            &scene.physics,
            &scene.run.timestep,
        )
        .unwrap();
        let direct = nicil::Nicil::new(nicil::Config::default()).unwrap();
        let p = &sim.particles;
        let m = p.mhd.as_ref().unwrap();
        assert_eq!(m.network.as_ref().unwrap().states.len(), p.len());
        let ue = units.eta();
        let mut worst = [0.0f64; 3];
        for i in 0..p.len() {
            let rc = p.rho[i] * units.density();
            let t = spmhd::nonideal::temperature(p.pressure[i] / p.rho[i], &units, mu);
            let bg = spmhd::vec3::norm2(m.b[i]).sqrt() * units.b();
            let o = direct.update(rc, t, bg, &mut direct.new_state()).unwrap();
            let want = [o.eta.ohm, o.eta.hall, o.eta.ambi];
            for k in 0..3 {
                worst[k] = worst[k].max((m.eta[i][k] * ue / want[k] - 1.0).abs());
            }
        }
        let e0 = m.eta[0];
        eprintln!(
            "state rho = {:.4e} g/cm3, T = {:.4} K, B = {:.4e} G: eta = ({:.10e}, {:.10e}, {:.10e}) cm2/s; worst rel. diff vs nicil direct (Ohm, Hall, AD) = {:.2e} {:.2e} {:.2e}",
            p.rho[0] * units.density(),
            spmhd::nonideal::temperature(p.pressure[0] / p.rho[0], &units, mu),
            spmhd::vec3::norm2(m.b[0]).sqrt() * units.b(),
            e0[0] * ue,
            e0[1] * ue,
            e0[2] * ue,
            worst[0],
            worst[1],
            worst[2],
        );
        assert!(
            worst[0] <= 1e-10 && worst[2] <= 1e-10 && worst[1] <= 2e-7,
            "{worst:?}"
        );
        assert!(e0[0] > 0.0 && e0[2] > 0.0 && e0[1] != 0.0);
    }
}

/// Sine-decay scene on the n_x = 32 slab with η_O chosen so that dt_Courant/dt_O = `ratio`
/// (dt_C = 0.3 h/c_s, dt_O = 0.12 h²/η ⇒ η = ratio · 0.12 h²/dt_C), run to `courant_steps` × dt_C.
fn stiff_decay(ratio: f64, integrator: &str, courant_steps: f64) -> (Scene, f64) {
    let probe = decay_scene(
        32,
        "{ type = \"semi_constant\", C_OR = 1.0 }",
        "explicit",
        1.0,
        "{ type = \"isothermal\", cs = 1.0 }",
    );
    let sim = Simulation::new(probe).unwrap();
    let (dtc, dto1) = (sim.dt_next.courant, sim.dt_next.ohmic);
    let eta = ratio * dto1 / dtc;
    let scene = decay_scene(
        32,
        &format!("{{ type = \"semi_constant\", C_OR = {eta:e} }}"),
        integrator,
        courant_steps * dtc,
        "{ type = \"isothermal\", cs = 1.0 }",
    );
    (scene, dtc)
}

/// Simulation with 1e-6 A of deterministic pseudo-random noise added to B_z as a function of x only
/// (∇·B stays 0; seeds the short lattice modes that a perfect sine on a perfect lattice lacks),
/// derivatives recomputed.
fn seeded(scene: Scene) -> Simulation {
    let mut sim = Simulation::new(scene).unwrap();
    let m = sim.particles.mhd.as_mut().unwrap();
    for (b, x) in m.b_rho.iter_mut().zip(&sim.particles.x) {
        let mut s: u64 = 0x9E3779B97F4A7C15 ^ ((x[0] * 1e6).round() as i64 as u64);
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        b[2] += 1e-9 * ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
    }
    let ph = sim.scene.physics.clone();
    let ts = sim.scene.run.timestep.clone();
    sim.dt_next = spmhd::evaluate::derivs(&mut sim.particles, &sim.domain, &ph, &ts)
        .unwrap()
        .dt;
    sim
}

fn run_to_end(scene: Scene) -> (Simulation, usize, usize, Vec<Limit>) {
    let mut sim = seeded(scene);
    let (mut evals, mut steps, mut limits) = (0, 0, Vec::new());
    while !sim.finished() {
        let r = sim.advance(None).unwrap();
        evals += r.diffusion_evaluations;
        steps += 1;
        limits.push(r.limit);
    }
    (sim, steps, evals, limits)
}

#[test]
fn super_timestepping_is_stable_where_explicit_steps_blow_up() {
    // dt_Courant/dt_O = 30. Explicit steps at the Courant step (the super-step): the shortest
    // lattice modes grow each step and B_z must exceed 10 × its initial amplitude within 20 steps
    // (or the run must fail). STS and RKL2 at the same Courant steps (the step log must say
    // "courant") must stay bounded (max|B_z| ≤ A) and follow the explicit run at dt = dt_O (the
    // reference) in the amplitude after 20 steps of λ dt_C ≈ 0.22 each (decay e^{−4.4}): RKL2
    // (second order, two super-steps of 15 dt_O under its default 25 dt_O cap) to 2 % (measured
    // 0.12 %; 0.49 % with one super-step); AAG96 (first order in the super-step, unequal
    // sub-steps) to 25 % (measured 11.5 %, i.e. 2.8 % in the decay rate). This is the accuracy
    // cost of a super-step that decays the mode by 20 % per step; `nimhd converge` maps it.
    let a0 = 0.001;
    let (scene, dtc) = stiff_decay(30.0, "explicit", 20.0);
    let mut sim = seeded(scene.clone());
    let mut grew = f64::NAN;
    for _ in 0..20 {
        match step(
            &mut sim.particles,
            &sim.domain,
            &scene.physics,
            &scene.run.timestep,
            dtc,
            None,
        ) {
            Ok(_) => {
                let m = sim.particles.mhd.as_ref().unwrap();
                grew = m.b.iter().map(|b| b[2].abs()).fold(0.0, f64::max) / a0;
                if !grew.is_finite() || grew > 1e3 {
                    break;
                }
            }
            Err(e) => {
                eprintln!("explicit at the super-step failed: {e}");
                grew = f64::INFINITY;
                break;
            }
        }
    }
    eprintln!("explicit at dt_C = 30 dt_O: max|B_z|/A = {grew:.3e}");
    assert!(
        grew.is_nan() || grew > 10.0,
        "explicit stepping at the super-step did not blow up: {grew}"
    );
    let (reference, ref_steps, _, ref_limits) = run_to_end(stiff_decay(30.0, "explicit", 20.0).0);
    assert!(ref_limits.iter().all(|l| *l == Limit::Ohmic));
    let a_ref = sine_amplitude(&reference.particles, -0.5);
    for (name, tol) in [("rkl2", 2e-2), ("sts", 0.25)] {
        let (sim, steps, evals, limits) = run_to_end(stiff_decay(30.0, name, 20.0).0);
        assert!(
            limits.iter().all(|l| *l == Limit::Courant),
            "{name}: {limits:?}"
        );
        let a = sine_amplitude(&sim.particles, -0.5);
        let bmax = sim
            .particles
            .mhd
            .as_ref()
            .unwrap()
            .b
            .iter()
            .map(|b| b[2].abs())
            .fold(0.0, f64::max);
        let rel = (a / a_ref - 1.0).abs();
        eprintln!(
            "{name}: {steps} steps, {evals} diffusion evaluations (explicit reference: {ref_steps} full steps); amplitude {a:.6e} vs reference {a_ref:.6e}, rel diff {rel:.3e}; max|B_z|/A {:.3e}",
            bmax / a0
        );
        assert!(bmax <= a0 && rel <= tol, "{name}: rel {rel:.3e} > {tol}");
    }
}

#[test]
fn ambipolar_super_timestepping_in_the_wave_box() {
    // The wave-damping box at n_x = 16 with C_AD = 0.25 (η_A = 0.25, strongly damped,
    // k²η_A/2 = 4.9 against k v_A = 6.3) and computed steps to t = 0.3: explicit steps are set by
    // dt_A (the log must say "ambipolar"), STS and RKL2 take the Courant step (about 5 dt_A).
    // L2 of B_z,rms against the exact linear solution over the steps: STS and RKL2 must stay within
    // 1.5× the explicit run's L2 and use ≤ 1/3 of its full derivative evaluations. Measured: explicit
    // 87 steps, L2 6.25e-5; STS 17 steps + 50 diffusion evaluations, 3.98e-5; RKL2 17 + 84,
    // 6.67e-5 (with a Lie split after the step STS and RKL2 had 3.07e-4 and 2.11e-4).
    let text = include_str!("../../examples/scenes/wavedamp.toml")
        .patch("nx = 32", "nx = 16")
        .patch("C_AD = 0.01", "C_AD = 0.25")
        .patch("t_end = 0.5", "t_end = 0.3")
        .patch("dt_fixed = 4e-3", "");
    let mut res = Vec::new();
    for name in ["explicit", "sts", "rkl2"] {
        let scene = Scene::from_toml(&text.patch(
            "integrator = \"explicit\"",
            &format!("integrator = \"{name}\""),
        ))
        .unwrap();
        let (sim, steps, evals, limits) = {
            let mut sim = Simulation::new(scene).unwrap();
            let (mut evals, mut steps, mut limits) = (0, 0, std::collections::BTreeSet::new());
            while !sim.finished() {
                let r = sim.advance(None).unwrap();
                evals += r.diffusion_evaluations;
                steps += 1;
                limits.insert(r.limit.name());
            }
            (sim, steps, evals, limits)
        };
        let l2 = err(&sim, "L2_Bz_rms_exact");
        eprintln!("AD wave, {name}: {steps} steps, {evals} diffusion evaluations, limits {limits:?}, L2_Bz_rms_exact = {l2:.4e}");
        res.push((steps, l2, limits));
    }
    assert!(res[0].2.contains("ambipolar"));
    assert!(!res[1].2.contains("ambipolar") && !res[2].2.contains("ambipolar"));
    for r in &res[1..] {
        assert!(
            r.1 <= 1.5 * res[0].1,
            "L2 {:.4e} vs explicit {:.4e}",
            r.1,
            res[0].1
        );
        assert!(
            3 * r.0 <= res[0].0,
            "{} steps vs explicit {}",
            r.0,
            res[0].0
        );
    }
}

#[test]
fn sts_run_restarts_from_a_dump() {
    // A split-diffusion run continued from a dump must step and end within 1e-6 relative of the
    // uninterrupted run's amplitude (version-3 dumps hold the neighbour list, and
    // `test_restart` checks that such restarts are bitwise).
    let (scene, _) = stiff_decay(10.0, "sts", 6.0);
    let mut a = Simulation::new(scene.clone()).unwrap();
    for _ in 0..3 {
        a.advance(None).unwrap();
    }
    let mut b = restart_via_dump(&a, scene, "sts-restart").unwrap();
    while !a.finished() {
        a.advance(None).unwrap();
    }
    while !b.finished() {
        b.advance(None).unwrap();
    }
    let (x, y) = (
        sine_amplitude(&a.particles, -0.5),
        sine_amplitude(&b.particles, -0.5),
    );
    let rel = (x / y - 1.0).abs();
    eprintln!(
        "STS restart: amplitude {x:.9e} uninterrupted, {y:.9e} restarted, rel diff {rel:.2e}"
    );
    assert!(rel <= 1e-6);
}

#[test]
fn hall_limits_the_step_and_is_never_super_stepped() {
    // Constant η_H = 0.05 with η_O = 0.5 and integrator "sts": dt_O (≈ 2.7e-4) leaves the step
    // (only feeds dt_diff) while dt_H = C_Hall h²/|η_H| (C_Hall = 1/4π) is below Courant and must set
    // the step, named "hall", equal to C_Hall h_min²/η_H to 1e-12.
    let scene = decay_scene(
        32,
        "{ type = \"constant\", eta_ohm = 0.5, eta_hall = 0.05 }",
        "sts",
        0.01,
        "{ type = \"isothermal\", cs = 1.0 }",
    );
    let mut sim = Simulation::new(scene).unwrap();
    let hmin = sim
        .particles
        .h
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let want = 0.25 / PI * hmin * hmin / 0.05;
    let d = sim.dt_next;
    let r = sim.advance(None).unwrap();
    eprintln!(
        "dt = {:.6e} ({}), C_Hall h²/η_H = {want:.6e}, Courant {:.3e}, dt_diff {:.3e}, {} diffusion evaluations",
        r.dt,
        r.limit.name(),
        d.courant,
        d.diffusion,
        r.diffusion_evaluations
    );
    assert_eq!(r.limit, Limit::Hall);
    assert!((r.dt / want - 1.0).abs() < 1e-12);
    assert!(d.ohmic.is_infinite() && d.diffusion < r.dt && r.diffusion_evaluations > 1);
}

/// The Hall-shock scene of `examples/scenes/hall_shock.toml` at another resolution and end time
/// (x_right = 0.75 + 1.751 t_end, as the full size).
#[test]
fn hall_shock_lattice_is_phantoms() {
    // Spec §9.1(b): Phantom's setup prints 32 × 14 × 15 = 6 720 (left) and 87 × 12 × 12 = 12 528
    // (right) particles for n_x = 32, x_right = 2.501, R = 2, h_fact 1.5. Equal masses; with them
    // each lattice holds its state's density exactly, and the boundary zones are 6 dx deep.
    use spmhd::reference::hall_shock::{HALL_LEFT, HALL_RIGHT};
    use spmhd::setups::hall_shock::hall_geometry;
    let g = hall_geometry(32, 2.501, 2.0, 1.5);
    assert_eq!(g.n_left, [32, 14, 15]);
    assert_eq!(g.n_right, [87, 12, 12]);
    let rho = |dx: f64, n: [usize; 3]| g.mass * (n[1] * n[2]) as f64 / (dx * g.ly * g.lz);
    assert!((rho(g.dx_left, g.n_left) / HALL_LEFT.rho - 1.0).abs() < 1e-12);
    assert!((rho(g.dx_right, g.n_right) / HALL_RIGHT.rho - 1.0).abs() < 1e-12);
    assert!((g.bound_left - (-0.75 + 6.0 * 0.75 / 32.0)).abs() < 1e-12);
    assert!((g.bound_right - (2.501 - 6.0 * g.dx_right)).abs() < 1e-12);
    // The cross-section is 12 dx_R⁰ √¾ × 12 dx_R⁰ √6/3, dx_R⁰ = dx_L ρ_L^{1/3}: 12 right rows fit.
    let dxr0 = 0.75 / 32.0 * HALL_LEFT.rho.cbrt();
    assert!((g.ly - 12.0 * dxr0 * 0.75f64.sqrt()).abs() < 1e-12);
}

fn hall_shock_scene(nx: usize, t_end: f64) -> Scene {
    let text = include_str!("../../examples/scenes/hall_shock.toml")
        .patch("nx = 32", &format!("nx = {nx}"))
        .patch("t_end = 1.0", &format!("t_end = {t_end}"))
        .patch(
            "x_right = 2.501",
            &format!("x_right = {}", 0.75 + 1.751 * t_end),
        );
    Scene::from_toml(&text).unwrap()
}

#[test]
#[ignore = "slow physics: .ci/run runs these with --ignored"]
fn hall_shock_ci_size() {
    // Spec §9.1(b) with Phantom's setup at n_x = 16 (half Phantom's 32) and t = 0.5 (250 fixed
    // steps of 2e-3 instead of 500): the run fails if the computed dt ever drops below 2e-3
    // (Simulation::advance). Phantom's full-size tolerances are L2(ρ, v_x, B_y) ≤ 2.1e-2, 3.1e-2,
    // 1.1e-1 (the full size is the scene `examples/scenes/hall_shock.toml`, spmhd/BENCHMARKS.md).
    // At this size the errors were measured at 4.61e-2, 6.12e-2, 1.78e-1 against the initial
    // step's 4.59e-2, 1.44e-1, 2.23e-1; the bounds (regression locks) are those + 10 % (5.1e-2, 6.8e-2, 1.95e-1).
    // v_x and B_y must also beat the initial step; ρ does not here (at half the time and half the
    // resolution the run's ρ error equals the unevolved step's), so it is only bounded.
    // Run-anchored (reference moved to the run's ρ midpoint): measured shock_shift = −6.22e-3,
    // L2 = 5.01e-2, 6.56e-2, 1.76e-1; checked below against the shift and a Minkowski bound.
    let mut sim = Simulation::new(hall_shock_scene(16, 0.5)).unwrap();
    // Phantom's geometry at n_x = 16, x_r = 1.6255: 16 × 14 × 15 left, 29 × 12 × 12 right.
    let g = spmhd::setups::hall_shock::hall_geometry(16, 0.75 + 1.751 * 0.5, 2.0, 1.5);
    assert_eq!((g.n_left, g.n_right), ([16, 14, 15], [29, 12, 12]));
    assert_eq!(sim.particles.len(), 3360 + 4176);
    let h0: Vec<f64> = sim.particles.h.clone();
    let e0 = [err(&sim, "L2_rho"), err(&sim, "L2_vx"), err(&sim, "L2_By")];
    while !sim.finished() {
        sim.advance(None).unwrap();
    }
    let e = [err(&sim, "L2_rho"), err(&sim, "L2_vx"), err(&sim, "L2_By")];
    let ed = [
        err(&sim, "L2_rho_direct"),
        err(&sim, "L2_vx_direct"),
        err(&sim, "L2_By_direct"),
    ];
    eprintln!(
        "against the fine profile directly (textbook interpolation): {:.4e}, {:.4e}, {:.4e}",
        ed[0], ed[1], ed[2]
    );
    let er = [
        err(&sim, "L2_rho_run_anchored"),
        err(&sim, "L2_vx_run_anchored"),
        err(&sim, "L2_By_run_anchored"),
    ];
    let (shift, x_run, x_ref) = (
        err(&sim, "shock_shift"),
        err(&sim, "x_mid_run"),
        err(&sim, "x_mid_ref"),
    );
    eprintln!(
        "run-anchored (reference moved by shock_shift = {shift:.4e}: run's ρ midpoint {x_run:.5}, \
         mass-anchored reference's {x_ref:.5}): L2 = {:.4e}, {:.4e}, {:.4e}",
        er[0], er[1], er[2]
    );
    let drho = err(&sim, "boundary_rho_excess_max");
    let (drho_l, drho_r) = (
        err(&sim, "boundary_rho_excess_left"),
        err(&sim, "boundary_rho_excess_right"),
    );
    let dv = err(&sim, "boundary_dv_max");
    eprintln!(
        "boundary ρ/ρ_state − 1: left {drho_l:.4e}, right {drho_r:.4e}; active gas at x < −0.5: \
         ρ/ρ_L − 1 ≤ {:.4e}",
        err(&sim, "downstream_rho_excess_max")
    );
    eprintln!(
        "Hall shock n_x = 16, {} particles, {} steps, {} compared: L2_rho = {:.4e}, L2_vx = {:.4e}, \
         L2_By = {:.4e} (initial step: {:.3e}, {:.3e}, {:.3e}); boundary ρ/ρ_state − 1 ≤ {drho:.3e}, \
         |v − v_state| ≤ {dv:e}",
        sim.particles.len(),
        sim.step,
        err(&sim, "compared_particles"),
        e[0],
        e[1],
        e[2],
        e0[0],
        e0[1],
        e0[2]
    );
    assert_eq!(sim.step, 250);
    // Boundary particles were active in the first density call only: h is that call's.
    for i in 0..sim.particles.len() {
        if sim.particles.fixed[i] {
            assert_eq!(
                sim.particles.h[i], h0[i],
                "boundary particle {i}: h changed"
            );
        }
    }
    assert!(e[0] <= 5.1e-2, "L2_rho {:.4e} > 5.1e-2", e[0]);
    assert!(e[1] <= 6.8e-2, "L2_vx {:.4e} > 6.8e-2", e[1]);
    assert!(e[2] <= 1.95e-1, "L2_By {:.4e} > 1.95e-1", e[2]);
    for k in 1..3 {
        assert!(e[k] < e0[k], "error {k} not below the initial step's");
    }
    // Boundary particles are never kicked: v stays the state's exactly. Phantom's check is
    // ρ ≤ 1.002 ρ_state on each side; their ρ is the first density call's (then frozen), the
    // lattice's summation density, so Phantom's bound applies unchanged.
    assert_eq!(dv, 0.0);
    assert!(drho <= 2e-3, "boundary ρ excess {drho:.3e} > 2e-3");
    // Run-anchored comparison. (1) The shift is the anchoring's ambiguity, not a displaced shock:
    // measured −6.2e-3 here (0.13 dx_L), and Phantom's own table sits +3.7e-3 from our
    // mass-anchored one at full size; half a left spacing (0.023) would mean the run's shock, or
    // the crossing measurement, is off by more than the resolution. (2) The run-anchored L2 is
    // the particles scored against the profile moved by the reported `shock_shift`: the test scores
    // them itself (its own loop over the compared particles) and must find the reported figures to
    // rounding. (A triangle inequality between the two anchorings, checked before, holds for any
    // table near the mass-anchored one and could not catch a wrong shift.)
    use spmhd::reference::hall_shock::{spec_profile, HallTable};
    let dx_l = 0.75 / 16.0;
    assert!(
        shift.is_finite() && shift.abs() < 0.5 * dx_l,
        "shock_shift {shift:.4e} not within half a left spacing {:.4e}",
        0.5 * dx_l
    );
    assert_eq!(shift, x_run - x_ref);
    let tr = HallTable::from_profile(&spec_profile(1e-4).shifted(shift));
    let p = &sim.particles;
    let m = p.mhd.as_ref().unwrap();
    let (mut s2, mut n) = ([0.0; 3], 0usize);
    for i in 0..p.len() {
        let x = p.x[i][0];
        if !p.fixed[i] && x > 0.0 && x < 0.49 {
            let (r, v, b) = tr.phantom_interp(x);
            s2[0] += (r - p.rho[i]).powi(2);
            s2[1] += (v - p.v[i][0]).powi(2);
            s2[2] += (b - m.b[i][1]).powi(2);
            n += 1;
        }
    }
    assert_eq!(n as f64, err(&sim, "compared_particles"));
    let mine = s2.map(|d| (d / n as f64).sqrt());
    eprintln!(
        "run-anchored L2 scored by the test: {:.4e}, {:.4e}, {:.4e}",
        mine[0], mine[1], mine[2]
    );
    for k in 0..3 {
        assert!(
            (er[k] - mine[k]).abs() <= 1e-12 * mine[k],
            "quantity {k}: reported {:.6e}, scored against the shifted profile {:.6e}",
            er[k],
            mine[k]
        );
    }
    assert!(
        drho_l > 0.0 && drho_r > 0.0,
        "a boundary zone is empty or below ρ_state (the lattice sum is above it)"
    );
}
