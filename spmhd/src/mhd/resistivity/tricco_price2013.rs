//! Tricco & Price (2013, MNRAS 436 2810, as written in Wurster's 2018 talk):
//! c_ab = ½ m_b [α_a v_a F_a/ρ_a² + α_b v_b F_b/ρ_b²], α_a = min(h_a|∇B_a|/|B_a|, α_max),
//! v_a = √(c_s,a² + v_A,a²).
use super::ResSide;

/// Per-particle switch of Tricco & Price (2013): α_a = min(h|∇B|/|B|, α_max); α_max when B = 0 and
/// ∇B ≠ 0, 0 when both vanish.
#[inline]
pub fn tp13_alpha(h: f64, gradb: f64, b2: f64, alpha_max: f64) -> f64 {
    if b2 > 0.0 {
        (h * gradb / b2.sqrt()).min(alpha_max)
    } else if gradb > 0.0 {
        alpha_max
    } else {
        0.0
    }
}

/// c_ab / m_b, each side with its own α v_sig.
#[inline(always)]
pub fn coefficient(a: ResSide, b: ResSide) -> f64 {
    0.5 * (a.alpha * a.vsig * a.f_rho2 + b.alpha * b.vsig * b.f_rho2)
}
