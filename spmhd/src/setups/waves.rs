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
use crate::error::{invalid, Result};
use crate::neighbours::Domain;
use crate::particles::Particles;
use crate::physics::Physics;
use crate::setups::lattice::{lattice, Lattice};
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
    if physics.mhd.is_none() {
        return Err(invalid(
            "physics.mhd",
            "absent",
            "the Alfvén wave needs a magnetic field",
        ));
    }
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
    if let (Some(t), crate::eos::Eos::Adiabatic { gamma }) = (p.thermal.as_mut(), &physics.eos) {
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
    if physics.mhd.is_none() {
        return Err(invalid(
            "physics.mhd",
            "absent",
            "the Alfvén wave needs a magnetic field",
        ));
    }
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
    if let (Some(t), crate::eos::Eos::Adiabatic { gamma }) = (p.thermal.as_mut(), &physics.eos) {
        for (i, u) in t.u.iter_mut().enumerate() {
            let rho = p.m[i] * (physics.hfact() / p.h[i]).powi(3);
            *u = pressure(p.x[i]) / ((gamma - 1.0) * rho);
        }
    }
}
