//! Constrained hyperbolic/parabolic divergence cleaning (Tricco & Price 2012, JCP 231 7214;
//! evolving ψ̃ = ψ/c_h as in Tricco, Price & Bate 2016, JCP 322 326, eq. 24; spec §4):
//!   dψ̃_a/dt = −c_h,a (∇·B)_a − ψ̃_a/τ_a − ½ ψ̃_a (∇·v)_a,  1/τ_a = σ c_h,a/h_a,
//!   c_h,a = f_over √(c_s,a² + v_A,a²).
//! (∇·B)_a is the difference operator of the density loop; the induction equation takes the
//! symmetric gradient of ψ = c_h ψ̃ (in `force.rs`): −Σ_b m_b [ψ_a F_a/ρ_a² + ψ_b F_b/ρ_b²] r̂_ab,
//! the energy-conserving conjugate pair of TP12.

/// The cleaning speed c_h = f_over √(c_s² + B²/ρ).
#[inline]
pub fn cleaning_speed(overcleanfac: f64, cs: f64, b2: f64, rho: f64) -> f64 {
    overcleanfac * (cs * cs + b2 / rho).sqrt()
}

/// dψ̃/dt for one particle (TPB16 eq. 24).
#[inline]
pub fn dpsi_dt(ch: f64, divb: f64, psi: f64, h: f64, sigma: f64, divv: f64) -> f64 {
    -ch * divb - psi * sigma * ch / h - 0.5 * psi * divv
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn terms() {
        assert_eq!(cleaning_speed(2.0, 0.6, 0.64, 1.0), 2.0);
        assert_eq!(dpsi_dt(2.0, 0.5, 0.0, 0.1, 1.0, 0.0), -1.0);
        assert_eq!(dpsi_dt(2.0, 0.0, 1.0, 0.1, 1.0, 0.0), -20.0);
        assert_eq!(dpsi_dt(2.0, 0.0, 1.0, 0.1, 0.0, 4.0), -2.0);
    }
}
