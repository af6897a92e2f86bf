//! Self-gravity as a stage of one evaluation (`evaluate`), only for a scene with
//! `[physics.gravity]`:
//!
//! 1. right after the h–ρ iteration, [`update_zeta`]: ζ_a = −(h_a/3ρ_a)(1/h_a²) Σ_b m_b ψ(q_ab)
//!    (PM07 eq. 26, [`super::zeta`]) over the density loop's own gather neighbours (r < R h_a at
//!    the converged h) plus a itself — the same neighbours, h and ρ as Ω, so ζ and Ω belong to one
//!    iteration;
//! 2. after the hydrodynamic force loop, [`add_gravity`]: a tree over (x, m, h) is built anew
//!    (positions move every step and h with them; a rebuild costs a small fraction of the walk,
//!    `nimhd bench gravity`), the field of [`super::Gravity::accelerations`] is added to `a`,
//!    E_pot = ½ Σ m φ kept, and dt_f = C_force √(h/|a|) taken again with the total acceleration
//!    (Phantom has no separate gravity limit, collapse.md §3.7).
//!
//! The velocity iteration (`force_again`) redoes only the hydrodynamic force at fixed positions
//! and h: [`readd_gravity`] adds the stored gravitational part back.
use super::{min_force_timestep, GradH, Gravity, GravityParams, Softening};
use crate::error::Result;
use crate::neighbours::{Domain, NeighbourList};
use crate::state::Particles;
use crate::vec3::{add, norm2, sub};
use rayon::prelude::*;

/// ζ of every particle from the density loop's gather list (row a = particle a).
pub fn update_zeta(p: &mut Particles, gather: &NeighbourList, domain: &Domain, soft: &Softening) {
    let (x, m, h, rho) = (&p.x, &p.m, &p.h, &p.rho);
    let Some(g) = p.gravity.as_mut() else {
        return;
    };
    let psi0 = soft.psi(0.0);
    g.zeta.par_iter_mut().enumerate().for_each(|(a, z)| {
        let hi = 1.0 / h[a];
        let mut s = m[a] * psi0;
        for &j in gather.of(a) {
            let j = j as usize;
            let r = norm2(domain.nearest(sub(x[a], x[j]))).sqrt();
            s += m[j] * soft.psi(r * hi);
        }
        *z = super::zeta(h[a], rho[a], s);
    });
}

/// Add the self-gravity of all particles to `a` (module docs); returns dt_f of the total
/// acceleration with coefficient `c_force`.
pub fn add_gravity(
    p: &mut Particles,
    params: GravityParams,
    domain: &Domain,
    c_force: f64,
) -> Result<f64> {
    let grav = Gravity::new(params)?;
    let n = p.len();
    let all: Vec<usize> = (0..n).collect();
    let Some(g) = p.gravity.as_mut() else {
        return Err(crate::error::invalid(
            "particles.gravity",
            "absent",
            "the scene has [physics.gravity] but the particles hold no gravity storage",
        ));
    };
    let field = grav.solve(
        &p.x,
        &p.m,
        &p.h,
        domain,
        Some(GradH {
            zeta: &g.zeta,
            omega: &p.omega,
        }),
        &all,
    )?;
    g.e_pot = field.potential_energy(&p.m);
    g.accel = field.accel;
    g.phi = field.phi;
    readd_gravity(p, c_force)
}

/// a += the stored gravitational acceleration; dt_f of the total. (For a whose hydrodynamic part
/// was just recomputed.)
pub fn readd_gravity(p: &mut Particles, c_force: f64) -> Result<f64> {
    if let Some(g) = p.gravity.as_ref() {
        p.a.par_iter_mut()
            .zip(g.accel.par_iter())
            .for_each(|(a, ga)| *a = add(*a, *ga));
    }
    Ok(min_force_timestep(&p.h, &p.a, c_force))
}
