//! Artificial conductivity (Price 2008, JCP 227 10040; Phantom `force.F90`, spec §3): the pair
//! term of du_a/dt, ½ α_u v_sig,u (u_a − u_b) m_b [F_a/ρ_a + F_b/ρ_b] with the pressure-difference
//! signal speed v_sig,u = √(|P_a − P_b|/ρ̄), ρ̄ = (ρ_a + ρ_b)/2 (so it vanishes in pressure
//! equilibrium, e.g. across a contact discontinuity, and diffuses u only where P jumps).

/// One side's inputs: P, ρ, u.
#[derive(Clone, Copy, Debug)]
pub struct Side {
    pub p: f64,
    pub rho: f64,
    pub u: f64,
}

/// The pair's contribution to du_a/dt (F = the kernel gradients of `force.rs`, < 0).
#[inline(always)]
pub fn pair_du(alpha_u: f64, a: Side, b: Side, mb: f64, fa: f64, fb: f64) -> f64 {
    let vsu = ((a.p - b.p).abs() * 2.0 / (a.rho + b.rho)).sqrt();
    0.5 * alpha_u * vsu * (a.u - b.u) * mb * (fa / a.rho + fb / b.rho)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conducts_downhill_and_only_across_a_pressure_jump() {
        let a = Side {
            p: 2.0,
            rho: 1.0,
            u: 3.0,
        };
        let b = Side {
            p: 1.0,
            rho: 1.0,
            u: 1.0,
        };
        // F < 0: the hotter particle a loses energy, at exactly the formula's rate.
        let d = pair_du(1.0, a, b, 0.5, -2.0, -2.0);
        assert_eq!(d, 0.5 * 1.0 * (1.0f64).sqrt() * 2.0 * 0.5 * (-4.0));
        assert!(d < 0.0);
        // Equal pressures: no signal speed, no conduction whatever the u jump.
        assert_eq!(pair_du(1.0, Side { p: 1.0, ..a }, b, 0.5, -2.0, -2.0), 0.0);
    }
}
