//! Hall dynamics against the linear dispersion relation of circularly polarised waves along B.
//!
//! With ρ = 1, B = B_0 x̂ + δB_⊥, the complex field b = δB_y + i δB_z and velocity u = v_y + i v_z,
//! the momentum and induction equations with D = −η_H J×B̂ (spec §4) give for b, u ∝ e^{i(kx − ωt)}:
//!   u = −(k B_0/ω) b,   ω² + η_H k² ω − k² v_A² = 0,   ω_± = −η_H k²/2 ± √(η_H²k⁴/4 + k²v_A²)
//! (v_A = B_0): the whistler and ion-cyclotron branches, which split the Alfvén frequencies ±k v_A
//! as k η_H/v_A grows. A circularly polarised wave keeps |B| and the magnetic pressure uniform, so
//! the transverse Fourier mode k evolves on its own: b_k(t) = A_+ e^{−iω_+ t} + A_− e^{−iω_− t}.
//! The test starts from b = ε e^{ikξ}, u = 0 (both branches excited), samples b_k at a fixed step
//! Δt and recovers both frequencies by Prony's method: b_{n+2} = c_1 b_{n+1} + c_0 b_n (least
//! squares over the run), whose characteristic roots are z_± = e^{−iω_± Δt}.
// Component and particle loops read like the equations (as in the crate).
#![allow(clippy::needless_range_loop)]
use spmhd::scene::Scene;
use spmhd::simulation::Simulation;
use std::f64::consts::PI;

#[derive(Clone, Copy, Debug)]
struct C(f64, f64);
impl C {
    fn add(self, o: C) -> C {
        C(self.0 + o.0, self.1 + o.1)
    }
    fn sub(self, o: C) -> C {
        C(self.0 - o.0, self.1 - o.1)
    }
    fn mul(self, o: C) -> C {
        C(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn conj(self) -> C {
        C(self.0, -self.1)
    }
    fn div(self, o: C) -> C {
        let d = o.0 * o.0 + o.1 * o.1;
        self.mul(o.conj()).mul(C(1.0 / d, 0.0))
    }
    fn sqrt(self) -> C {
        let r = self.0.hypot(self.1).sqrt();
        let a = 0.5 * self.1.atan2(self.0);
        C(r * a.cos(), r * a.sin())
    }
}

/// Analytic ω_± and the two measured frequencies (sorted like the analytic ones: larger first)
/// for k η_H/v_A = `q` with n_x particles per wavelength, sampled over `periods` of the faster
/// branch (Prony's fit resolves the slower one from a fraction of its period).
fn hall_wave_frequencies(nx: usize, q: f64, periods: f64) -> ([f64; 2], [f64; 2]) {
    let k = 2.0 * PI;
    let eta_h = q / k; // v_A = 1
    let root = (0.25 * eta_h * eta_h * k.powi(4) + k * k).sqrt();
    let analytic = [-0.5 * eta_h * k * k + root, -0.5 * eta_h * k * k - root];
    let fast = analytic[0].abs().max(analytic[1].abs());
    let eta = if q != 0.0 {
        format!("{{ type = \"constant\", eta_hall = {eta_h:e} }}")
    } else {
        "{ type = \"constant\", eta_ohm = 0.0 }".to_string()
    };
    let text = format!(
        r#"
[setup]
type = "sine_decay"
nx = {nx}
slab = 12
amplitude = 0.0
bx = 1.0
[physics]
kernel = "wendland_c4"
hfact = 1.5
eos = {{ type = "isothermal", cs = 1.0 }}
viscosity = {{ type = "none" }}
[physics.mhd]
resistivity = {{ type = "none" }}
[physics.mhd.nonideal]
eta = {eta}
[run]
t_end = {:e}
"#,
        periods * 2.0 * PI / fast
    );
    let scene = Scene::from_toml(&text).unwrap();
    let mut sim = Simulation::new(scene.clone()).unwrap();
    let eps = 1e-3;
    let x0 = sim.domain.lo[0];
    sim.particles.set_b(scene.physics.hfact(), |x| {
        let xi = k * (x[0] - x0);
        [1.0, eps * xi.cos(), eps * xi.sin()]
    });
    let info = spmhd::evaluate::derivs(
        &mut sim.particles,
        &sim.domain,
        &scene.physics,
        &scene.run.timestep,
    )
    .unwrap();
    sim.dt_next = info.dt;
    // A fixed step (Prony needs equal spacing), 0.9 of the initial limit; the run stops with an
    // error if the computed step ever falls below it.
    let dt = 0.9 * info.dt.choose(f64::INFINITY).0;
    sim.scene.run.dt_fixed = Some(dt);
    let mode = |sim: &Simulation| {
        let p = &sim.particles;
        let b = &p.mhd.as_ref().unwrap().b;
        (0..p.len()).fold(C(0.0, 0.0), |acc, i| {
            let xi = k * (p.x[i][0] - x0);
            acc.add(C(b[i][1], b[i][2]).mul(C(xi.cos(), -xi.sin())))
        })
    };
    let mut b = vec![mode(&sim)];
    while !sim.finished() {
        sim.advance(None).unwrap();
        b.push(mode(&sim));
    }
    // Lag L steps so that the faster branch turns by ~0.5 rad per lag: with L = 1 both roots sit
    // near 1 and the fit is ill-conditioned. Normal equations of
    // min Σ_n |b_{n+2L} − c_1 b_{n+L} − c_0 b_n|², solved by Cramer's rule.
    let lag = ((0.5 / (fast * dt)).round() as usize).max(1);
    let (mut m11, mut m10, mut m00, mut r1, mut r0) = (
        C(0.0, 0.0),
        C(0.0, 0.0),
        C(0.0, 0.0),
        C(0.0, 0.0),
        C(0.0, 0.0),
    );
    for n in 0..b.len().saturating_sub(2 * lag) {
        let (b0, b1, b2) = (b[n], b[n + lag], b[n + 2 * lag]);
        m11 = m11.add(b1.conj().mul(b1));
        m10 = m10.add(b1.conj().mul(b0));
        m00 = m00.add(b0.conj().mul(b0));
        r1 = r1.add(b1.conj().mul(b2));
        r0 = r0.add(b0.conj().mul(b2));
    }
    let m01 = m10.conj();
    let det = m11.mul(m00).sub(m10.mul(m01));
    let c1 = r1.mul(m00).sub(m10.mul(r0)).div(det);
    let c0 = m11.mul(r0).sub(m01.mul(r1)).div(det);
    // z² − c_1 z − c_0 = 0.
    let disc = c1.mul(c1).add(C(4.0 * c0.0, 4.0 * c0.1)).sqrt();
    let z = [
        C(0.5 * (c1.0 + disc.0), 0.5 * (c1.1 + disc.1)),
        C(0.5 * (c1.0 - disc.0), 0.5 * (c1.1 - disc.1)),
    ];
    let mut measured = z.map(|z| -z.1.atan2(z.0) / (lag as f64 * dt));
    measured.sort_by(|a, b| b.partial_cmp(a).unwrap());
    let moduli = z.map(|z| z.0.hypot(z.1).powf(1.0 / lag as f64));
    eprintln!(
        "n_x {nx}, k η_H/v_A = {q}: ω = {:.6}, {:.6} (analytic {:.6}, {:.6}; rel. err {:.2e}, {:.2e}), |z| − 1 = {:.1e}, {:.1e}, {} steps of {dt:.3e}",
        measured[0],
        measured[1],
        analytic[0],
        analytic[1],
        (measured[0] / analytic[0] - 1.0).abs(),
        (measured[1] / analytic[1] - 1.0).abs(),
        moduli[0] - 1.0,
        moduli[1] - 1.0,
        sim.step
    );
    (measured, analytic)
}

fn rel_err(m: [f64; 2], a: [f64; 2]) -> f64 {
    (m[0] / a[0] - 1.0).abs().max((m[1] / a[1] - 1.0).abs())
}

#[test]
fn hall_waves_follow_the_whistler_and_ion_cyclotron_branches() {
    // k η_H/v_A = 1 splits the Alfvén frequencies ±2π into ω_+ = π(√5 − 1) ≈ 3.88 and
    // ω_− = −π(√5 + 1) ≈ −10.17, so a missing, doubled or sign-flipped Hall term is off by tens of
    // per cent. The SPH error in ω is spatial, O((k h)²). Measured (this test's windows):
    // ω_− 3.8e-2 at n_x = 16 → 9.4e-3 at 32 (4.0×); ω_+ 6e-3–8e-3 → 1.7e-3–6.9e-3, depending on the
    // fit window by a few 1e-3 (the slower branch turns by only ~1 rad in it). Bounds: ω_− must
    // fall by ≥ 2.5× (second order: 4×), both branches ≤ 1.5 % at n_x = 32.
    let (m16, a16) = hall_wave_frequencies(16, 1.0, 1.0);
    let (m32, a32) = hall_wave_frequencies(32, 1.0, 0.5);
    let fast = |m: [f64; 2], a: [f64; 2]| (m[1] / a[1] - 1.0).abs();
    let (e16, e32) = (fast(m16, a16), fast(m32, a32));
    assert!(
        e16 / e32 >= 2.5,
        "ω_− error {e16:.3e} → {e32:.3e} does not converge"
    );
    assert!(rel_err(m32, a32) <= 1.5e-2, "n_x 32: {m32:?} vs {a32:?}");
    // Without the Hall term both branches are the Alfvén waves ±k v_A (the measurement's control;
    // measured 1.0e-3).
    let (m0, a0) = hall_wave_frequencies(32, 0.0, 0.5);
    assert!(rel_err(m0, a0) <= 5e-3, "Alfvén: {m0:?} vs {a0:?}");
}

#[test]
fn hall_dominated_waves_and_the_sign_of_eta_hall() {
    // k η_H/v_A = 4 (Hall-dominated: ω_− ≈ −26.6, the whistler-like branch ≈ −η_H k², and the step
    // set by the Hall limit) at n_x = 16: ω_− within 8 % (measured 5.2 %; at this resolution the
    // error is 1.4× that of k η_H/v_A = 1, as expected for a Hall-dominated, second-derivative
    // dispersion). The slow branch (ω_+ ≈ 1.48) turns by 0.17 rad in this window and is not
    // asserted. Flipping the sign of η_H mirrors the branches, ω_±(−η_H) = −ω_∓(η_H), to 1e-3.
    let (m, a) = hall_wave_frequencies(16, 4.0, 0.5);
    assert!((m[1] / a[1] - 1.0).abs() <= 8e-2, "{m:?} vs {a:?}");
    let (mn, _) = hall_wave_frequencies(16, -4.0, 0.5);
    assert!(
        (mn[0] + m[1]).abs() <= 1e-3 * m[1].abs() && (mn[1] + m[0]).abs() <= 1e-3 * m[0].abs(),
        "mirror: {m:?} vs {mn:?}"
    );
}
