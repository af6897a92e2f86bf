//! Non-ideal MHD tests (spec §9.1 and issue 6): Ohmic decay of a sine mode against e^{−ηk²t},
//! Phantom's wave damping by ambipolar diffusion in a CI-sized box, nicil's η through the pipeline,
//! the heating/induction energy balance, and super-timestepping (stability and accuracy).
use crate::scene::Scene;
use crate::simulation::Simulation;
use crate::timestep::Limit;
use std::f64::consts::PI;

/// Sine-decay scene on a cubic slab (n_x × 6 × 6), cubic kernel, isothermal c_s = 1, no artificial
/// dissipation; `eta` is the `[physics.mhd.nonideal]` body.
pub(crate) fn decay_scene(nx: usize, eta: &str, integrator: &str, t_end: f64, eos: &str) -> Scene {
    let text = format!(
        r#"
[setup]
type = "sine_decay"
nx = {nx}
slab = 6
amplitude = 0.001
[physics]
kernel = "cubic"
eos = {eos}
viscosity = {{ type = "none" }}
[physics.mhd]
resistivity = {{ type = "none" }}
[physics.mhd.nonideal]
eta = {eta}
integrator = "{integrator}"
[run]
t_end = {t_end}
"#
    );
    Scene::from_toml(&text).unwrap()
}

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
    // ≥ 3× from n_x = 16 to 32 and be ≤ 1 % at n_x = 32 (measured: see the printout).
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
        .map(|i| p.m[i] * crate::vec3::dot(m.b[i], m.db_rho_dt[i]))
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
        ni.eta = crate::nonideal::EtaSource::SemiConstant {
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
    let e = Scene::from_toml(&text.replace("integrator = \"implicit\"", "c_diff = 0.0"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("c_diff"), "{e}");
    let e = Scene::from_toml(
        &text
            .replace("integrator = \"implicit\"", "")
            .replace("C_OR = 0.1", "C_XX = 1"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("C_XX"), "{e}");
}
