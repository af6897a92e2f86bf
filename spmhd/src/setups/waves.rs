//! Magnetic waves in periodic boxes.
//!
//! * `standing_alfven`: the wave-damping box of spec §9.1(a) (and the benchmark problem): close-
//!   packed lattice in [−½,½]×[−√3/4,√3/4]×[−√6/6,√6/6], ρ = 1, B = B_x x̂, v_z = A sin(k(x − x_min)),
//!   k = 2π. Without dissipation the linear solution is the standing wave
//!   v_z = A sin(kξ) cos ωt, B_z = A (B_x/v_A) cos(kξ) sin ωt, ξ = x − x_min, ω = k v_A, v_A = |B_x|,
//!   so B_z,rms(t) = (A/√2) |sin ωt| (Wurster, Price & Ayliffe 2014 eq. 49 with η = 0).
//! * `circular_alfven`: circularly polarised Alfvén wave along x (Tóth 2000 §6.1 in 1D form):
//!   ρ = 1, B = (1, a sin kx, a cos kx), v = (0, a sin kx, a cos kx), an exact non-linear solution
//!   travelling in −x at v_A = 1: B_y(x, t) = a sin(k(x + t)). Cubic lattice, thin periodic y, z.
//! * `sine_decay`: resistive decay of a sine mode at rest, B = (B_x, 0, A sin kξ), v = 0, ρ = 1,
//!   k = 2π, in the close-packed box or (with `slab = n_t`) a close-packed slab n_t rows by n_t
//!   layers thick (n_t a multiple of 6; the cubic lattice, tried first, goes unstable without
//!   viscosity after t ≈ 1: velocities grew to 0.15 c_s at n_x = 64).
//!   With B_x = 0 the current J = (0, −Ak cos kξ, 0) is perpendicular to B, so Ohmic and ambipolar
//!   diffusion both give ∂B_z/∂t = η ∂²B_z/∂x², i.e. A(t) = A e^{−ηk²t} with η = η_O (+ η_A for a
//!   constant η_A). The magnetic pressure A² sin² kξ/2 drives flows of relative size A²/c_s², kept
//!   negligible by a small A.
use crate::config::Physics;
use crate::error::{invalid, Result};
use crate::neighbours::Domain;
use crate::setups::lattice::{lattice, Lattice};
use crate::state::Particles;
use crate::vec3::Vec3;
use std::f64::consts::PI;

fn fill(p: &mut Particles, x: &[Vec3], rho0: f64, volume: f64, hfact: f64) {
    let m = rho0 * volume / x.len() as f64;
    let h = hfact * (m / rho0).powf(1.0 / 3.0);
    for (i, xi) in x.iter().enumerate() {
        p.x[i] = *xi;
        p.m[i] = m;
        p.h[i] = h;
    }
}

/// The standing-wave box; returns particles and domain.
pub fn standing_alfven(
    nx: usize,
    amplitude: f64,
    bx: f64,
    physics: &Physics,
) -> Result<(Particles, Domain)> {
    let dom = Domain::periodic_box(
        [-0.5, -3f64.sqrt() / 4.0, -6f64.sqrt() / 6.0],
        [0.5, 3f64.sqrt() / 4.0, 6f64.sqrt() / 6.0],
    );
    let x = lattice(Lattice::ClosePacked, &dom, nx)?;
    let vol = dom.side(0) * dom.side(1) * dom.side(2);
    let mut p = Particles::new(x.len(), physics);
    fill(&mut p, &x, 1.0, vol, physics.hfact());
    let k = 2.0 * PI;
    for i in 0..x.len() {
        p.v[i] = [0.0, 0.0, amplitude * (k * (x[i][0] - dom.lo[0])).sin()];
    }
    super::require_mhd(physics, "the Alfvén wave needs a magnetic field")?;
    p.set_b(physics.hfact(), |_| [bx, 0.0, 0.0]);
    init_u(&mut p, physics, 0.0);
    Ok((p, dom))
}

/// Exact B_z,rms of the undamped standing wave at time t (ρ = 1, v_A = B_x).
pub fn standing_alfven_bz_rms(amplitude: f64, bx: f64, t: f64) -> f64 {
    amplitude / 2f64.sqrt() * (2.0 * PI * bx.abs() * t).sin().abs()
}

/// Set u for an adiabatic gas from a uniform pressure P (ρ = 1 setups): u = P/((γ − 1) ρ).
fn init_u(p: &mut Particles, physics: &Physics, pressure: f64) {
    if let (Some(t), crate::sph::eos::Eos::Adiabatic { gamma }) = (p.thermal.as_mut(), &physics.eos)
    {
        for (i, u) in t.u.iter_mut().enumerate() {
            let rho = p.m[i] * (physics.hfact() / p.h[i]).powi(3);
            *u = pressure / ((gamma - 1.0) * rho);
        }
    }
}

/// Circularly polarised wave on an n_x × n_t × n_t cubic lattice (n_t = `ny` cells across).
pub fn circular_alfven(
    nx: usize,
    ny: usize,
    amplitude: f64,
    pressure: f64,
    physics: &Physics,
) -> Result<(Particles, Domain)> {
    super::require_mhd(physics, "the Alfvén wave needs a magnetic field")?;
    let dx = 1.0 / nx as f64;
    let side = ny as f64 * dx;
    let dom = Domain::periodic_box([0.0; 3], [1.0, side, side]);
    let x = lattice(Lattice::Cubic, &dom, nx)?;
    let mut p = Particles::new(x.len(), physics);
    fill(&mut p, &x, 1.0, side * side, physics.hfact());
    let k = 2.0 * PI;
    for i in 0..x.len() {
        let (s, c) = (k * x[i][0]).sin_cos();
        p.v[i] = [0.0, amplitude * s, amplitude * c];
    }
    p.set_b(physics.hfact(), |x| {
        let (s, c) = (k * x[0]).sin_cos();
        [1.0, amplitude * s, amplitude * c]
    });
    init_u(&mut p, physics, pressure);
    Ok((p, dom))
}

/// L1 error of B_y against the exact travelling wave a sin(k(x + t)).
pub fn circular_alfven_l1(p: &Particles, amplitude: f64, t: f64) -> f64 {
    let m = p.mhd.as_ref().expect("MHD");
    let k = 2.0 * PI;
    let s: f64 = (0..p.len())
        .map(|i| (m.b[i][1] - amplitude * (k * (p.x[i][0] + t)).sin()).abs())
        .sum();
    s / p.len() as f64
}

/// Uniform-pressure initialisation for other setups.
pub(crate) fn set_pressure(p: &mut Particles, physics: &Physics, pressure: impl Fn(Vec3) -> f64) {
    if let (Some(t), crate::sph::eos::Eos::Adiabatic { gamma }) = (p.thermal.as_mut(), &physics.eos)
    {
        for (i, u) in t.u.iter_mut().enumerate() {
            let rho = p.m[i] * (physics.hfact() / p.h[i]).powi(3);
            *u = pressure(p.x[i]) / ((gamma - 1.0) * rho);
        }
    }
}

/// Sine-mode decay (module docs); `slab = Some(n_t)` uses a close-packed slab n_x × n_t × n_t.
pub fn sine_decay(
    nx: usize,
    slab: Option<usize>,
    amplitude: f64,
    bx: f64,
    physics: &Physics,
) -> Result<(Particles, Domain)> {
    super::require_mhd(physics, "the sine decay needs a magnetic field")?;
    let (x, dom, vol) = match slab {
        None => {
            let dom = Domain::periodic_box(
                [-0.5, -3f64.sqrt() / 4.0, -6f64.sqrt() / 6.0],
                [0.5, 3f64.sqrt() / 4.0, 6f64.sqrt() / 6.0],
            );
            let x = lattice(Lattice::ClosePacked, &dom, nx)?;
            let vol = dom.side(0) * dom.side(1) * dom.side(2);
            (x, dom, vol)
        }
        Some(nt) => {
            if nt < 6 || nt % 6 != 0 {
                return Err(invalid(
                    "setup.slab",
                    nt,
                    "must be a multiple of 6 (close-packed rows come in pairs, layers in threes)",
                ));
            }
            let dx = 1.0 / nx as f64;
            let (ly, lz) = (
                nt as f64 * dx * 3f64.sqrt() / 2.0,
                nt as f64 * dx * (2.0f64 / 3.0).sqrt(),
            );
            let dom = Domain::periodic_box([-0.5, 0.0, 0.0], [0.5, ly, lz]);
            let x = lattice(Lattice::ClosePacked, &dom, nx)?;
            (x, dom, ly * lz)
        }
    };
    let mut p = Particles::new(x.len(), physics);
    fill(&mut p, &x, 1.0, vol, physics.hfact());
    let k = 2.0 * PI;
    let x0 = dom.lo[0];
    p.set_b(physics.hfact(), |x| {
        [bx, 0.0, amplitude * (k * (x[0] - x0)).sin()]
    });
    init_u(&mut p, physics, 1.0);
    Ok((p, dom))
}

/// Amplitude of the sin kξ mode of B_z: 2 Σ B_z sin kξ / N (the projection on the lattice).
pub fn sine_amplitude(p: &Particles, x0: f64) -> f64 {
    let m = p.mhd.as_ref().expect("MHD");
    let k = 2.0 * PI;
    2.0 * (0..p.len())
        .map(|i| m.b[i][2] * (k * (p.x[i][0] - x0)).sin())
        .sum::<f64>()
        / p.len() as f64
}

/// B_z,rms of the standing wave damped by a diffusivity η acting on B_z (spec §9.1(a)):
/// `phantom_form` = Phantom's test formula (A/√2)|sin ω_R t| e^{−at}; else the exact linear
/// solution (A/√2)(k v_A/ω_R)|sin ω_R t| e^{−at}, overdamped (A/√2)(k v_A/γ) sinh(γt) e^{−at},
/// with a = k²η/2, ω_R = √(k²v_A² − a²), γ = √(a² − k²v_A²), v_A = |B_x| (ρ = 1).
pub fn damped_bz_rms(amplitude: f64, bx: f64, eta: f64, t: f64, phantom_form: bool) -> f64 {
    let k = 2.0 * PI;
    let a = 0.5 * k * k * eta;
    let kv = k * bx.abs();
    let base = amplitude / 2f64.sqrt() * (-a * t).exp();
    if phantom_form {
        let wr = (kv * kv - a * a).max(0.0).sqrt();
        return base * (wr * t).sin().abs();
    }
    if kv > a {
        let wr = (kv * kv - a * a).sqrt();
        base * kv / wr * (wr * t).sin().abs()
    } else if kv < a {
        let g = (a * a - kv * kv).sqrt();
        base * kv / g * (g * t).sinh()
    } else {
        base * kv * t
    }
}
