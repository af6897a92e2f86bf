//! KDK leapfrog with Phantom's optional velocity iteration (spec §8; Price et al. 2018 §2.3.2):
//!   kick   v^{n+½} = v^n + ½dt a^n   (and u, B/ρ, ψ̃ with their rates)
//!   drift  x^{n+1} = x^n + dt v^{n+½};  h predicted as h(1 + dt ∇·v/3) (from dρ/dt = −ρ∇·v)
//!   predict v* = v^{n+½} + ½dt a^n (the rates' arguments), evolve the Cullen–Dehnen α
//!   derivs  a^{n+1} = a(x^{n+1}, v*, …)
//!   kick   v^{n+1} = v^{n+½} + ½dt a^{n+1}
//!   iterate (optional): while max_a |v_a − v*_a| / ⟨v²⟩^{½} ≥ tol_v, set v* = v^{n+1}, redo the
//!   force loop only and kick again (at most 30 times).
//!   diffuse (only with `integrator = "sts"` or `"rkl2"`), between the first kick and the drift:
//!   the Ohmic + ambipolar part, left out of the force loop, advances B/ρ (and u) over dt at x^n
//!   with the last evaluation's neighbour list and dt_diff = min(dt_O, dt_A), by AAG96 Chebyshev
//!   sub-steps or RKL2 stages (spec §7; `integrate::split`). Between the two half kicks the
//!   splitting is symmetric (a Lie split after the step gave 3–5× the explicit error on the
//!   ambipolar wave). Hall is never split. Unlike Phantom's former STS, each sub-step evaluates
//!   only the diffusion operator, not all the physics.
use crate::config::Physics;
use crate::config::TimestepParams;
use crate::error::{Result, SpmhdError};
use crate::evaluate::{derivs, force_again, DerivInfo};
use crate::neighbours::Domain;
use crate::sph::viscosity::evolve_alpha;
use crate::state::Particles;
use crate::timestep::Timesteps;
use crate::vec3::*;
use rayon::prelude::*;

/// Maximum velocity iterations (Phantom, spec §8).
pub const MAX_VITER: usize = 30;

#[derive(Clone, Copy, Debug)]
pub struct StepInfo {
    pub dt: Timesteps,
    pub velocity_iterations: usize,
    /// Final max_a |v_a − v*_a| / ⟨v²⟩^{½} of the velocity iteration (NaN when it is off). If it
    /// is still ≥ tol_v after 30 iterations the step is kept, as Phantom does with a warning;
    /// the caller can see it here.
    pub velocity_error: f64,
    pub density_iterations: usize,
    /// Evaluations of the split diffusion operator in this step (0 unless STS/RKL2).
    pub diffusion_evaluations: usize,
}

/// y += s dy, except for boundary particles (`fixed[i]`; `fixed` empty: none).
fn kick3(y: &mut [Vec3], dy: &[Vec3], s: f64, fixed: &[bool]) {
    y.par_iter_mut()
        .zip(dy.par_iter())
        .enumerate()
        .for_each(|(i, (y, d))| {
            if fixed.is_empty() || !fixed[i] {
                axpy(y, s, *d)
            }
        });
}
fn kick1(y: &mut [f64], dy: &[f64], s: f64, fixed: &[bool]) {
    y.par_iter_mut()
        .zip(dy.par_iter())
        .enumerate()
        .for_each(|(i, (y, d))| {
            if fixed.is_empty() || !fixed[i] {
                *y += s * d
            }
        });
}

/// Half-step state of the evolved variables besides x.
struct Half {
    v: Vec<Vec3>,
    u: Option<Vec<f64>>,
    b: Option<Vec<Vec3>>,
    psi: Option<Vec<f64>>,
}

/// Kick every evolved variable; boundary particles keep v, u, B/ρ and ψ̃ (they only drift).
fn kick_all(p: &mut Particles, s: f64) {
    let fixed = &p.fixed;
    kick3(&mut p.v, &p.a, s, fixed);
    if let Some(t) = p.thermal.as_mut() {
        kick1(&mut t.u, &t.dudt, s, fixed);
    }
    if let Some(m) = p.mhd.as_mut() {
        kick3(&mut m.b_rho, &m.db_rho_dt, s, fixed);
        if let Some(c) = m.cleaning.as_mut() {
            kick1(&mut c.psi, &c.dpsidt, s, fixed);
        }
    }
}

fn save(p: &Particles) -> Half {
    Half {
        v: p.v.clone(),
        u: p.thermal.as_ref().map(|t| t.u.clone()),
        b: p.mhd.as_ref().map(|m| m.b_rho.clone()),
        psi: p
            .mhd
            .as_ref()
            .and_then(|m| m.cleaning.as_ref().map(|c| c.psi.clone())),
    }
}

fn restore(p: &mut Particles, h: &Half) {
    p.v.copy_from_slice(&h.v);
    if let (Some(t), Some(u)) = (p.thermal.as_mut(), h.u.as_ref()) {
        t.u.copy_from_slice(u);
    }
    if let Some(m) = p.mhd.as_mut() {
        if let Some(b) = h.b.as_ref() {
            m.b_rho.copy_from_slice(b);
        }
        if let (Some(c), Some(psi)) = (m.cleaning.as_mut(), h.psi.as_ref()) {
            c.psi.copy_from_slice(psi);
        }
    }
}

/// Advance by dt. The particles must hold the rates of their current state (call
/// [`derivs`] once before the first step).
pub fn step(
    p: &mut Particles,
    domain: &Domain,
    physics: &Physics,
    ts: &TimestepParams,
    dt: f64,
    tol_v: Option<f64>,
) -> Result<StepInfo> {
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(SpmhdError::BadTimestep {
            dt,
            time: f64::NAN,
            limit: "requested",
        });
    }
    kick_all(p, 0.5 * dt);
    // The split Ohmic/ambipolar update between the first kick and the drift (K/2 D K/2 with the
    // drift, a symmetric splitting), at x^n with the last evaluation's list, ρ, h, Ω and dt_diff.
    let devals = super::split::diffuse_cached(p, domain, physics, dt)?;
    let dom = domain.clone();
    p.x.par_iter_mut().zip(p.v.par_iter()).for_each(|(x, v)| {
        axpy(x, dt, *v);
        *x = dom.wrap(*x);
    });
    p.h.par_iter_mut()
        .zip(p.divv.par_iter())
        .for_each(|(h, dv)| *h *= (1.0 + dt * dv / 3.0).clamp(0.8, 1.2));
    let half = save(p);
    kick_all(p, 0.5 * dt); // predicted values v*, u*, (B/ρ)*, ψ̃* for the rates
    if !p.alpha.is_empty() {
        evolve_alpha(p, dt);
    }
    let info: DerivInfo = derivs(p, domain, physics, ts)?;
    let mut dtinfo = info.dt;
    let vstar = p.v.clone();
    restore(p, &half);
    kick_all(p, 0.5 * dt);
    let mut iters = 0;
    let mut verr = f64::NAN;
    if let Some(tol) = tol_v {
        let mut vpred = vstar;
        loop {
            let vmean = (p.v.iter().map(|v| norm2(*v)).sum::<f64>() / p.len().max(1) as f64).sqrt();
            let err =
                p.v.iter()
                    .zip(&vpred)
                    .map(|(a, b)| norm2(sub(*a, *b)))
                    .fold(0.0, f64::max)
                    .sqrt();
            let err = if vmean > 0.0 { err / vmean } else { err };
            verr = err;
            if err < tol || iters >= MAX_VITER {
                break;
            }
            iters += 1;
            vpred = p.v.clone();
            dtinfo = force_again(p, &info.list, domain, physics, ts)?;
            restore(p, &half);
            kick_all(p, 0.5 * dt);
        }
    }
    crate::sph::density::recover_b(p);
    Ok(StepInfo {
        diffusion_evaluations: devals,
        dt: dtinfo,
        velocity_iterations: iters,
        velocity_error: verr,
        density_iterations: info.density.max_iterations,
    })
}
