//! The Tricco & Price (2013) switch with the talk's "alternate averaging", read as averaging the
//! switch and the signal speed over the pair before the kernel average:
//! c_ab = ½ m_b ᾱ_ab v̄_ab [F_a/ρ_a² + F_b/ρ_b²], ᾱ = (α_a + α_b)/2, v̄ = (v_a + v_b)/2.
use super::ResSide;

/// c_ab / m_b.
#[inline(always)]
pub fn coefficient(a: ResSide, b: ResSide) -> f64 {
    0.5 * (0.5 * (a.alpha + b.alpha)) * (0.5 * (a.vsig + b.vsig)) * (a.f_rho2 + b.f_rho2)
}
