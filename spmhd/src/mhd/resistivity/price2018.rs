//! Price et al. (2018, PASA 35 e031, eq. 40; Phantom's only form, spec §4):
//! c_ab = ½ m_b α_B v_sig,ab [F_a/ρ_a² + F_b/ρ_b²], v_sig,ab = |v_ab × r̂_ab|, α_B constant.
use super::ResSide;
use crate::vec3::{cross, norm2, Vec3};

/// c_ab / m_b.
#[inline(always)]
pub fn coefficient(alpha_b: f64, vab: Vec3, rhat: Vec3, a: ResSide, b: ResSide) -> f64 {
    let vsig = norm2(cross(vab, rhat)).sqrt();
    0.5 * alpha_b * vsig * (a.f_rho2 + b.f_rho2)
}
