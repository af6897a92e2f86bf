//! Kernel softening of gravity (Price & Monaghan 2007, MNRAS 374, 1347, hereafter PM07).
//!
//! The softened potential of a particle is the potential of its kernel-smoothed mass, so it follows
//! from the SPH kernel by integrating Poisson's equation (PM07 eqs. 8–10), in units h = 1, G = m = 1:
//!
//! * φ̃″ + (2/q) φ̃′ = 4π C_norm w(q), i.e. φ̃′(q) = m(q)/q² with m(q) = 4π C_norm ∫₀^q w(s) s² ds;
//! * φ̃(q) = −1/q for q ≥ R, continuous at every break of w (so φ̃ and φ̃′ are C¹);
//! * the force of b on a is −m_b φ′(r, h) r̂ with φ′ = φ̃′(q)/h², the potential φ = φ̃(q)/h;
//! * ∂φ/∂h = ψ(q)/h² with ψ = −(φ̃ + q φ̃′) (PM07 eq. 27 ingredient; Phantom's `dphidh`).
//!
//! Because w is a piecewise polynomial, φ̃ and φ̃′ are too (plus one 1/q or 1/q² term per piece):
//! [`Softening::of`] does the integration exactly on the polynomial coefficients of the kernel, so no
//! hand-expanded formula can slip. For the cubic M4 this reproduces PM07's (and Phantom's
//! `kernel_cubic.f90`) φ̃ = q⁵/10 − 3q⁴/10 + 2q²/3 − 7/5 for q < 1, which a test checks.
use crate::kernel::{CubicM4, Kernel, KernelKind, Quintic, WendlandC4};
use std::f64::consts::PI;

/// A kernel whose polynomial pieces are known, so its softening can be integrated exactly.
pub trait SofteningKernel: Kernel {
    /// w(q) as pieces (q_lo, q_hi, coefficients of 1, q, q², … ascending), covering [0, R).
    fn pieces() -> Vec<(f64, f64, Vec<f64>)>;
}

/// Coefficients of (a + b q)^n, ascending powers.
fn binomial_power(a: f64, b: f64, n: usize) -> Vec<f64> {
    let mut p = vec![1.0];
    for _ in 0..n {
        p = mul(&p, &[a, b]);
    }
    p
}

fn mul(p: &[f64], q: &[f64]) -> Vec<f64> {
    let mut r = vec![0.0; p.len() + q.len() - 1];
    for (i, a) in p.iter().enumerate() {
        for (j, b) in q.iter().enumerate() {
            r[i + j] += a * b;
        }
    }
    r
}

fn add_scaled(p: &mut Vec<f64>, q: &[f64], s: f64) {
    if p.len() < q.len() {
        p.resize(q.len(), 0.0);
    }
    for (a, b) in p.iter_mut().zip(q) {
        *a += s * b;
    }
}

impl SofteningKernel for CubicM4 {
    fn pieces() -> Vec<(f64, f64, Vec<f64>)> {
        // 1 − 3/2 q² + 3/4 q³ ; ¼ (2 − q)³
        let inner = vec![1.0, 0.0, -1.5, 0.75];
        let mut outer = Vec::new();
        add_scaled(&mut outer, &binomial_power(2.0, -1.0, 3), 0.25);
        vec![(0.0, 1.0, inner), (1.0, 2.0, outer)]
    }
}

impl SofteningKernel for WendlandC4 {
    fn pieces() -> Vec<(f64, f64, Vec<f64>)> {
        // (1 − q/2)⁶ (35/12 q² + 3q + 1)
        let w = mul(&binomial_power(1.0, -0.5, 6), &[1.0, 3.0, 35.0 / 12.0]);
        vec![(0.0, 2.0, w)]
    }
}

impl SofteningKernel for Quintic {
    fn pieces() -> Vec<(f64, f64, Vec<f64>)> {
        // (3−q)⁵ − 6(2−q)⁵ + 15(1−q)⁵ ; (3−q)⁵ − 6(2−q)⁵ ; (3−q)⁵
        let t3 = binomial_power(3.0, -1.0, 5);
        let t2 = binomial_power(2.0, -1.0, 5);
        let t1 = binomial_power(1.0, -1.0, 5);
        let outer = t3.clone();
        let mut mid = t3.clone();
        add_scaled(&mut mid, &t2, -6.0);
        let mut inner = mid.clone();
        add_scaled(&mut inner, &t1, 15.0);
        vec![(0.0, 1.0, inner), (1.0, 2.0, mid), (2.0, 3.0, outer)]
    }
}

/// Most coefficients of a piece of φ̃ (the Wendland C4's degree-8 w gives degree 10, 11 terms).
const MAX_COEF: usize = 12;

/// One polynomial piece of the softened potential on [lo, hi):
/// φ̃ = −c/q + Σ a_n qⁿ, φ̃′ = c/q² + Σ b_n qⁿ. Coefficients in fixed arrays (no indirection in the
/// pair loop), `np`/`nd` of them used.
#[derive(Clone, Debug)]
struct Piece {
    hi: f64,
    c: f64,
    np: usize,
    nd: usize,
    phi: [f64; MAX_COEF],
    dphi: [f64; MAX_COEF],
}

impl Piece {
    #[inline(always)]
    fn phi(&self) -> &[f64] {
        &self.phi[..self.np]
    }
    #[inline(always)]
    fn dphi(&self) -> &[f64] {
        &self.dphi[..self.nd]
    }
}

/// The softened potential φ̃(q) and its derivatives for one kernel (PM07 §2), h = 1 units.
#[derive(Clone, Debug)]
pub struct Softening {
    radius: f64,
    pieces: Vec<Piece>,
    phi0: f64,
}

#[inline(always)]
fn horner(p: &[f64], q: f64) -> f64 {
    p.iter().rev().fold(0.0, |acc, &a| acc * q + a)
}

impl Softening {
    /// Integrate Poisson's equation for the kernel K (see the module docs).
    pub fn of<K: SofteningKernel>() -> Self {
        let pieces = K::pieces();
        let four_pi_c = 4.0 * PI * K::CNORM;
        // Enclosed mass m(q) = 4π C A_k(q) + c_k on piece k, A_k = ∫ s² w_k ds (no constant term).
        let mut out: Vec<(f64, f64, Vec<f64>, Vec<f64>)> = Vec::with_capacity(pieces.len());
        let mut m_lo = 0.0;
        for (lo, hi, w) in &pieces {
            // A_k coefficients: power n+3 gets a_n/(n+3).
            let mut a = vec![0.0; w.len() + 3];
            for (n, &an) in w.iter().enumerate() {
                a[n + 3] = an / (n as f64 + 3.0);
            }
            let c = m_lo - four_pi_c * horner(&a, *lo);
            // φ̃′ = c/q² + 4πC Σ a_n q^{n+1}/(n+3)
            let mut dphi = vec![0.0; w.len() + 2];
            // φ̃ = −c/q + 4πC Σ a_n q^{n+2}/((n+3)(n+2)) + d_k (d_k fixed below)
            let mut phi = vec![0.0; w.len() + 3];
            for (n, &an) in w.iter().enumerate() {
                let nf = n as f64;
                dphi[n + 1] = four_pi_c * an / (nf + 3.0);
                phi[n + 2] = four_pi_c * an / ((nf + 3.0) * (nf + 2.0));
            }
            m_lo = four_pi_c * horner(&a, *hi) + c;
            out.push((*hi, c, phi, dphi));
        }
        // Potential constants from the outside in: φ̃(R) = −1/R, then continuity at each break.
        let mut target = -1.0 / K::RADIUS;
        for (hi, c, phi, _) in out.iter_mut().rev() {
            let at = horner(phi, *hi) - *c / *hi;
            phi[0] += target - at;
            let lo_of_piece = pieces
                .iter()
                .find(|(_, h, _)| h == hi)
                .map(|(lo, _, _)| *lo)
                .unwrap_or(0.0);
            if lo_of_piece > 0.0 {
                target = horner(phi, lo_of_piece) - *c / lo_of_piece;
            }
        }
        let out: Vec<Piece> = out
            .into_iter()
            .map(|(hi, c, phi, dphi)| {
                // Invariant of the three kernels (each is integrated by the Poisson tests).
                assert!(phi.len() <= MAX_COEF && dphi.len() <= MAX_COEF);
                let mut p = [0.0; MAX_COEF];
                let mut d = [0.0; MAX_COEF];
                p[..phi.len()].copy_from_slice(&phi);
                d[..dphi.len()].copy_from_slice(&dphi);
                Piece {
                    hi,
                    c,
                    np: phi.len(),
                    nd: dphi.len(),
                    phi: p,
                    dphi: d,
                }
            })
            .collect();
        let phi0 = out[0].phi[0];
        Softening {
            radius: K::RADIUS,
            pieces: out,
            phi0,
        }
    }

    /// The softening that belongs to a scene's kernel.
    pub fn for_kind(kind: KernelKind) -> Self {
        match kind {
            KernelKind::Cubic => Self::of::<CubicM4>(),
            KernelKind::WendlandC4 => Self::of::<WendlandC4>(),
            KernelKind::Quintic => Self::of::<Quintic>(),
        }
    }

    /// Support radius R in units of h: beyond it the softened force is exactly Newtonian.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// φ̃(0), the self-potential coefficient (−7/5 for the cubic M4; PM07, Phantom `kernel_cubic`).
    pub fn phi0(&self) -> f64 {
        self.phi0
    }

    #[inline(always)]
    fn piece(&self, q: f64) -> &Piece {
        for p in &self.pieces {
            if q < p.hi {
                return p;
            }
        }
        &self.pieces[self.pieces.len() - 1]
    }

    /// (φ̃(q), φ̃′(q)) for q ≥ 0; (−1/q, 1/q²) for q ≥ R.
    #[inline]
    pub fn phi_dphi(&self, q: f64) -> (f64, f64) {
        self.phi_dphi_qi(q, 1.0 / q)
    }

    /// [`Self::phi_dphi`] with 1/q given (the tree walk has it without a division).
    #[inline(always)]
    pub fn phi_dphi_qi(&self, q: f64, qi: f64) -> (f64, f64) {
        if q >= self.radius {
            return (-qi, qi * qi);
        }
        let p = self.piece(q);
        if p.c == 0.0 {
            (horner(p.phi(), q), horner(p.dphi(), q))
        } else {
            (
                horner(p.phi(), q) - p.c * qi,
                horner(p.dphi(), q) + p.c * qi * qi,
            )
        }
    }

    /// φ̃′(q) alone (the far side of a pair needs no potential); 1/q² for q ≥ R.
    #[inline]
    pub fn dphi(&self, q: f64) -> f64 {
        self.dphi_qi(q, 1.0 / q)
    }

    /// [`Self::dphi`] with 1/q given.
    #[inline(always)]
    pub fn dphi_qi(&self, q: f64, qi: f64) -> f64 {
        if q >= self.radius {
            return qi * qi;
        }
        let p = self.piece(q);
        if p.c == 0.0 {
            horner(p.dphi(), q)
        } else {
            horner(p.dphi(), q) + p.c * qi * qi
        }
    }

    /// ψ(q) = −(φ̃ + q φ̃′), so that ∂φ(r, h)/∂h = ψ(q)/h² (zero for q ≥ R).
    #[inline]
    pub fn psi(&self, q: f64) -> f64 {
        if q >= self.radius {
            return 0.0;
        }
        let (p, dp) = self.phi_dphi(q);
        -(p + q * dp)
    }

    /// Polynomial coefficients of φ̃ on the piece containing q (with the 1/q coefficient −c first),
    /// for tests and documentation.
    pub fn phi_coefficients(&self, q: f64) -> (f64, Vec<f64>) {
        let p = self.piece(q);
        (-p.c, p.phi().to_vec())
    }
}

/// ζ_a of PM07 (their eq. 26 with Phantom's normalisation, `dens.F90`): ζ_a = (∂h_a/∂ρ_a)(1/h_a²)
/// Σ_b m_b ψ(q_ab), the sum over the neighbours within R h_a *including a itself* (ψ(0) = −φ̃(0)).
/// With ρ_a = m_a (h_fact/h_a)³, ∂h/∂ρ = −h/(3ρ). The density loop accumulates `psi_sum` =
/// Σ_b m_b ψ(q_ab) beside ρ and ∂ρ/∂h; the force loop reads ζ_a together with Ω_a.
#[inline]
pub fn zeta(h: f64, rho: f64, psi_sum: f64) -> f64 {
    let dhdrho = -h / (3.0 * rho);
    dhdrho * psi_sum / (h * h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_poisson<K: SofteningKernel>() {
        let s = Softening::of::<K>();
        // The pieces are the kernel of kernel.rs: tolerance 1e-13 (rounding of expanded binomials).
        let mut worst_w: f64 = 0.0;
        for i in 0..3000 {
            let q = i as f64 * K::RADIUS / 3000.0;
            let (lo_hi_w, _) = (K::pieces(), 0);
            let w_poly = lo_hi_w
                .iter()
                .find(|(lo, hi, _)| q >= *lo && q < *hi)
                .map(|(_, _, c)| horner(c, q))
                .unwrap();
            worst_w = worst_w.max((w_poly - K::w(q)).abs() / K::w(0.0));
        }
        // Relative to w(0) (66 for the quintic): rounding of the monomial expansion, which sums
        // terms up to Σ|a_n| qⁿ ≈ 1.2e3 w(0) for the Wendland C4 at q = 2: tol 1.2e3 · 1.1e-16 ≈ 2e-13.
        eprintln!(
            "{}: max |w_pieces − w_kernel.rs|/w(0) = {worst_w:.2e} (tol 2e-13)",
            K::NAME
        );
        assert!(worst_w < 2e-13);
        // Poisson: φ̃″ + 2φ̃′/q = 4πC w, with φ̃″ from a centred difference of the analytic φ̃′
        // (step 1e-5: truncation ~ 1e-10 φ̃‴, rounding ~ 1e-16/1e-5); tol 1e-7 absolute against
        // 4πC w(0) of order 1. Points straddling a break of w″ are skipped (there φ̃‴ jumps).
        let mut worst: f64 = 0.0;
        let e = 1e-5;
        for i in 1..600 {
            let q = i as f64 * (K::RADIUS + 0.5) / 600.0;
            if K::pieces()
                .iter()
                .any(|(_, hi, _)| (q - hi).abs() < 2.0 * e)
            {
                continue;
            }
            let d2 = (s.phi_dphi(q + e).1 - s.phi_dphi(q - e).1) / (2.0 * e);
            let lhs = d2 + 2.0 * s.phi_dphi(q).1 / q;
            let rhs = 4.0 * PI * K::CNORM * K::w(q);
            worst = worst.max((lhs - rhs).abs());
        }
        eprintln!(
            "{}: max |φ̃″ + 2φ̃′/q − 4πC w| = {worst:.2e} (tol 1e-7)",
            K::NAME
        );
        assert!(worst < 1e-7);
        // φ̃′ is the derivative of φ̃ (centred difference, same step and tolerance).
        let mut worst_d: f64 = 0.0;
        for i in 1..600 {
            let q = i as f64 * (K::RADIUS + 0.5) / 600.0;
            let fd = (s.phi_dphi(q + e).0 - s.phi_dphi(q - e).0) / (2.0 * e);
            worst_d = worst_d.max((fd - s.phi_dphi(q).1).abs());
        }
        eprintln!("{}: max |dφ̃/dq − φ̃′| = {worst_d:.2e} (tol 1e-7)", K::NAME);
        assert!(worst_d < 1e-7);
        // Continuity of φ̃ and φ̃′ at every break and at R (tol 1e-13: exact integration).
        let mut jump: f64 = 0.0;
        for (_, hi, _) in K::pieces() {
            let a = s.phi_dphi(hi * (1.0 - 1e-15));
            let b = s.phi_dphi(hi);
            jump = jump.max((a.0 - b.0).abs()).max((a.1 - b.1).abs());
        }
        eprintln!(
            "{}: max jump of φ̃, φ̃′ at the breaks and at R = {jump:.2e} (tol 1e-13)",
            K::NAME
        );
        assert!(jump < 1e-13);
        // Far field: −1/q and 1/q² at and beyond R (to the last bit or two: 1/q squared).
        for q in [K::RADIUS, K::RADIUS * 1.0001, 3.7, 50.0] {
            let (p, dp) = s.phi_dphi(q);
            assert_eq!(p, -1.0 / q);
            assert!((dp * q * q - 1.0).abs() < 4.0 * f64::EPSILON);
            assert_eq!(s.psi(q), 0.0);
        }
        // ∂φ/∂h = ψ/h²: centred difference in h at fixed r = 0.7 (tol 1e-7).
        let r = 0.7;
        let mut worst_h: f64 = 0.0;
        for i in 1..100 {
            let h = 0.2 + i as f64 * 0.01;
            let phi = |h: f64| s.phi_dphi(r / h).0 / h;
            let fd = (phi(h + e) - phi(h - e)) / (2.0 * e);
            worst_h = worst_h.max((fd - s.psi(r / h) / (h * h)).abs());
        }
        eprintln!("{}: max |∂φ/∂h − ψ/h²| = {worst_h:.2e} (tol 1e-6)", K::NAME);
        assert!(worst_h < 1e-6);
        eprintln!("{}: φ̃(0) = {:.15}", K::NAME, s.phi0());
    }

    #[test]
    fn cubic_softening_solves_poisson() {
        check_poisson::<CubicM4>();
    }
    #[test]
    fn wendland_c4_softening_solves_poisson() {
        check_poisson::<WendlandC4>();
    }
    #[test]
    fn quintic_softening_solves_poisson() {
        check_poisson::<Quintic>();
    }

    /// The integration reproduces PM07's published cubic softening (Phantom `kernel_cubic.f90`,
    /// spec collapse.md §3.4) coefficient by coefficient, tol 1e-14.
    #[test]
    fn cubic_matches_pm07_formulae() {
        let s = Softening::of::<CubicM4>();
        let (c_in, inner) = s.phi_coefficients(0.5);
        let want_in = [-7.0 / 5.0, 0.0, 2.0 / 3.0, 0.0, -3.0 / 10.0, 1.0 / 10.0];
        assert!(c_in.abs() < 1e-14);
        let (c_out, outer) = s.phi_coefficients(1.5);
        let want_out = [-8.0 / 5.0, 0.0, 4.0 / 3.0, -1.0, 3.0 / 10.0, -1.0 / 30.0];
        let mut worst = (c_out - 1.0 / 15.0).abs();
        for (g, w) in inner
            .iter()
            .zip(&want_in)
            .chain(outer.iter().zip(&want_out))
        {
            worst = worst.max((g - w).abs());
        }
        for g in inner.iter().skip(6).chain(outer.iter().skip(6)) {
            worst = worst.max(g.abs());
        }
        eprintln!("cubic φ̃ coefficients vs PM07: max difference {worst:.2e} (tol 1e-14)");
        assert!(worst < 1e-14);
        eprintln!("cubic ψ(0) = {} (PM07/Phantom 1.4)", s.psi(0.0));
        assert!((s.psi(0.0) - 1.4).abs() < 1e-14);
    }
}
