//! The ideal-MHD pair terms of the force loop (Price 2012, JCP 231 759, eqs. 123 and 128; Price
//! et al. 2018, PASA 35 e031, eqs. 34 and 37). With F_a = C w'(q_a)/(h_a⁴ Ω_a) (< 0) and
//! r̂ = r_ab/|r_ab|:
//!
//! * **Lorentz force, anisotropic part** (the isotropic ½B² sits in the pressure term):
//!   dv_a/dt ⊃ Σ_b m_b [B_a (B_a·r̂) F_a/ρ_a² + B_b (B_b·r̂) F_b/ρ_b²]  — [`pair_tension`], which
//!   also returns the two projections t_a = (B_a·r̂) F_a/ρ_a², t_b, whose sum Σ_b m_b (t_a + t_b)
//!   is the symmetric ∇·B/ρ that the Børve correction (`borve`) multiplies;
//! * **induction**: d(B/ρ)_a/dt ⊃ −Σ_b m_b v_ab t_a (the a-kernel only, Price 2012 eq. 128), the
//!   SPH form of (B·∇)v/ρ — [`pair_induction`].
use crate::vec3::{axpy, dot, Vec3};

/// Add the anisotropic magnetic force of one pair to `acc`; returns (t_a, t_b) (module docs).
/// `fa_r2` = F_a/ρ_a², `fb_r2` = F_b/ρ_b².
#[inline(always)]
pub fn pair_tension(
    acc: &mut Vec3,
    mb: f64,
    (ba, fa_r2): (Vec3, f64),
    (bb, fb_r2): (Vec3, f64),
    rhat: Vec3,
) -> (f64, f64) {
    let ta = dot(ba, rhat) * fa_r2;
    let tb = dot(bb, rhat) * fb_r2;
    axpy(acc, mb * ta, ba);
    axpy(acc, mb * tb, bb);
    (ta, tb)
}

/// Add the ideal induction term of one pair, −m_b v_ab t_a, to `db` (d(B/ρ)/dt).
#[inline(always)]
pub fn pair_induction(db: &mut Vec3, mb: f64, ta: f64, vab: Vec3) {
    axpy(db, -mb * ta, vab);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::{CubicM4, Kernel};
    use crate::vec3::{norm2, scale, sub};

    /// A cubic lattice (spacing 1, unit masses) with h = 1.2, a linear velocity v = A x and a
    /// uniform B. The induction sum at the central particle is A·M·B with the lattice's
    /// second-moment tensor M_ij = −Σ_b m_b r_ab^i r̂^j F(r), which cubic symmetry makes c δ_ij:
    /// so d(B/ρ)/dt = c (B·∇)v exactly (checked to 1e-12), and c = 1 up to the kernel's
    /// normalisation on this lattice (measured 0.982 for the cubic spline at 1.2 spacings;
    /// tolerance |c − 1| < 3e-2). The tension of a uniform field, Σ_b m_b B (B·r̂)(F_a + F_b)/ρ²,
    /// cancels pairwise (tolerance 1e-12).
    #[test]
    fn lattice_induction_is_b_dot_grad_v() {
        let a = [[0.3, -0.7, 0.2], [0.5, 0.1, -0.4], [-0.2, 0.6, 0.9]];
        let b = [0.4, -1.1, 0.7];
        let v = |x: Vec3| -> Vec3 {
            [
                a[0][0] * x[0] + a[0][1] * x[1] + a[0][2] * x[2],
                a[1][0] * x[0] + a[1][1] * x[1] + a[1][2] * x[2],
                a[2][0] * x[0] + a[2][1] * x[1] + a[2][2] * x[2],
            ]
        };
        let h: f64 = 1.2;
        let hinv = 1.0 / h;
        let norm = CubicM4::grad_norm(hinv, 1.0);
        let (mut db, mut acc) = ([0.0; 3], [0.0; 3]);
        let mut moment = [[0.0; 3]; 3];
        let xa = [0.0; 3];
        for i in -3i32..=3 {
            for j in -3i32..=3 {
                for k in -3i32..=3 {
                    let xb = [i as f64, j as f64, k as f64];
                    let dx = sub(xa, xb);
                    let r2 = norm2(dx);
                    if r2 == 0.0 {
                        continue;
                    }
                    let r = r2.sqrt();
                    let rhat = scale(dx, 1.0 / r);
                    let f = CubicM4::grad(r, hinv, norm);
                    for p in 0..3 {
                        for q in 0..3 {
                            moment[p][q] -= dx[p] * rhat[q] * f;
                        }
                    }
                    let (ta, _) = pair_tension(&mut acc, 1.0, (b, f), (b, f), rhat);
                    pair_induction(&mut db, 1.0, ta, sub(v(xa), v(xb)));
                }
            }
        }
        let c = moment[0][0];
        let off = (0..3)
            .flat_map(|p| (0..3).map(move |q| (p, q)))
            .map(|(p, q)| (moment[p][q] - if p == q { c } else { 0.0 }).abs())
            .fold(0.0, f64::max);
        let want = scale(v(b), c);
        let err = norm2(sub(db, want)).sqrt() / norm2(want).sqrt();
        println!(
            "lattice: M = c I with c = {c:.4} (|c - 1| tol 3e-2, off-diagonal/anisotropic {off:.1e}); \
             d(B/rho)/dt = {db:?} vs c (B.grad)v, rel. {err:.1e} (tol 1e-12); tension of a \
             uniform field {:.1e} (tol 1e-12)",
            norm2(acc).sqrt()
        );
        assert!(off < 1e-12 && err < 1e-12);
        assert!((c - 1.0).abs() < 3e-2);
        assert!(norm2(acc).sqrt() < 1e-12);
    }
}
