//! The Cullen & Dehnen (2010, MNRAS 408 669) viscosity switch as Phantom uses it (spec §3):
//!   ξ = max(−∇·v, 0)² / (max(−∇·v, 0)² + |∇×v|²),
//!   α_loc = clamp(10 h² ξ max(−d(∇·v)/dt, 0) / c_s², α_min, α_max),
//!   α ← α_loc if α < α_loc, else relax towards α_loc on τ = h/(0.1 c_s) (implicit in time).
//! The pair term itself, q_a = −½ ρ_a v_sig,a (v_ab·r̂) for approaching pairs, is [`pair_q`].
use crate::state::Particles;
use rayon::prelude::*;

/// Artificial viscosity of one side of an approaching pair (v_ab·r̂ = `projv` < 0; spec §3):
/// q = −½ ρ v_sig (v_ab·r̂) with v_sig = max(α v_w − β v_ab·r̂, 0), v_w = √(c_s² + v_A²).
#[inline(always)]
pub fn pair_q(alpha: f64, vw: f64, beta: f64, projv: f64, rho: f64) -> f64 {
    let vs = (alpha * vw - beta * projv).max(0.0);
    -0.5 * rho * vs * projv
}

/// Target α_loc for one particle.
#[inline]
pub fn alpha_loc(
    h: f64,
    cs: f64,
    divv: f64,
    curlv2: f64,
    ddivvdt: f64,
    amin: f64,
    amax: f64,
) -> f64 {
    let conv = (-divv).max(0.0);
    let denom = conv * conv + curlv2;
    let xi = if denom > 0.0 {
        conv * conv / denom
    } else {
        0.0
    };
    let src = 10.0 * h * h * xi * (-ddivvdt).max(0.0);
    let a = if src <= 0.0 {
        0.0
    } else if cs > 0.0 {
        src / (cs * cs)
    } else {
        f64::INFINITY
    };
    a.clamp(amin, amax)
}

/// Fill `alpha_loc` from the current ∇·v, ∇×v, d(∇·v)/dt and c_s.
pub fn update_alpha_loc(p: &mut Particles, amin: f64, amax: f64) {
    let (h, cs, divv, curlv, dd) = (&p.h, &p.cs, &p.divv, &p.curlv, &p.ddivvdt);
    p.alpha_loc.par_iter_mut().enumerate().for_each(|(i, al)| {
        let c = curlv[i];
        *al = alpha_loc(
            h[i],
            cs[i],
            divv[i],
            c[0] * c[0] + c[1] * c[1] + c[2] * c[2],
            dd[i],
            amin,
            amax,
        );
    });
}

/// Advance α over dt: jump up to α_loc, or decay towards it with
/// α_new = (α + α_loc dt/τ)/(1 + dt/τ), τ = h/(0.1 c_s).
pub fn evolve_alpha(p: &mut Particles, dt: f64) {
    let (h, cs, al) = (&p.h, &p.cs, &p.alpha_loc);
    p.alpha.par_iter_mut().enumerate().for_each(|(i, a)| {
        if *a < al[i] {
            *a = al[i];
        } else if cs[i] > 0.0 {
            let x = dt * 0.1 * cs[i] / h[i];
            *a = (*a + al[i] * x) / (1.0 + x);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn switch_limits() {
        // Pure convergence with a steepening flow: α_loc = 10 h² |d∇·v/dt| / c_s² (ξ = 1).
        let a = alpha_loc(0.1, 1.0, -1.0, 0.0, -5.0, 0.0, 1.0);
        eprintln!("alpha_loc(converging) = {a} (exact 0.5)");
        assert!((a - 0.5).abs() < 1e-15);
        // Shear only: ξ = 0, α_loc = α_min.
        assert_eq!(alpha_loc(0.1, 1.0, 0.0, 4.0, -5.0, 0.02, 1.0), 0.02);
        // Expanding: no source.
        assert_eq!(alpha_loc(0.1, 1.0, 1.0, 0.0, -5.0, 0.0, 1.0), 0.0);
        // Capped at α_max.
        assert_eq!(alpha_loc(1.0, 1.0, -1.0, 0.0, -5.0, 0.0, 1.0), 1.0);
        // Half vortical: ξ = 1/2.
        let a = alpha_loc(0.1, 1.0, -1.0, 1.0, -5.0, 0.0, 1.0);
        assert!((a - 0.25).abs() < 1e-15);
    }
}
