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
    /// The same pieces in powers of t = q − q_hi (each piece's upper end), built from their
    /// factors so that no expansion cancels where w is small (the ζ term of the vector pairs).
    fn pieces_at_hi() -> Vec<Vec<f64>>;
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
    fn pieces_at_hi() -> Vec<Vec<f64>> {
        // q = 1 + t: 1 − 3/2 (1 + t)² + 3/4 (1 + t)³ ; q = 2 + t: ¼ (−t)³
        let mut inner = vec![1.0];
        add_scaled(&mut inner, &binomial_power(1.0, 1.0, 2), -1.5);
        add_scaled(&mut inner, &binomial_power(1.0, 1.0, 3), 0.75);
        let mut outer = Vec::new();
        add_scaled(&mut outer, &binomial_power(0.0, -1.0, 3), 0.25);
        vec![inner, outer]
    }
}

impl SofteningKernel for WendlandC4 {
    fn pieces() -> Vec<(f64, f64, Vec<f64>)> {
        // (1 − q/2)⁶ (35/12 q² + 3q + 1)
        let w = mul(&binomial_power(1.0, -0.5, 6), &[1.0, 3.0, 35.0 / 12.0]);
        vec![(0.0, 2.0, w)]
    }
    fn pieces_at_hi() -> Vec<Vec<f64>> {
        // q = 2 + t: (−t/2)⁶ (35/12 (2 + t)² + 3 (2 + t) + 1)
        let mut p = vec![1.0];
        add_scaled(&mut p, &binomial_power(2.0, 1.0, 1), 3.0);
        add_scaled(&mut p, &binomial_power(2.0, 1.0, 2), 35.0 / 12.0);
        vec![mul(&binomial_power(0.0, -0.5, 6), &p)]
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
    fn pieces_at_hi() -> Vec<Vec<f64>> {
        // (c − q)⁵ at q = hi + t is (c − hi − t)⁵.
        let t = |c: f64, hi: f64| binomial_power(c - hi, -1.0, 5);
        let mut inner = t(3.0, 1.0);
        add_scaled(&mut inner, &t(2.0, 1.0), -6.0);
        add_scaled(&mut inner, &t(1.0, 1.0), 15.0);
        let mut mid = t(3.0, 2.0);
        add_scaled(&mut mid, &t(2.0, 2.0), -6.0);
        vec![inner, mid, t(3.0, 3.0)]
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
    /// w′ on the piece in ascending powers of q − hi (`nw` of them): the ζ term of the vector
    /// pairs.
    nw: usize,
    dw: [f64; MAX_COEF],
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
    /// C_norm and name of the kernel integrated.
    cnorm: f64,
    name: &'static str,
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
        let at_hi = K::pieces_at_hi();
        assert_eq!(at_hi.len(), pieces.len());
        let out: Vec<Piece> = out
            .into_iter()
            .zip(&at_hi)
            .map(|((hi, c, phi, dphi), w)| {
                // Invariant of the three kernels (each is integrated by the Poisson tests).
                assert!(phi.len() <= MAX_COEF && dphi.len() <= MAX_COEF && w.len() <= MAX_COEF);
                let mut p = [0.0; MAX_COEF];
                let mut d = [0.0; MAX_COEF];
                let mut dw = [0.0; MAX_COEF];
                p[..phi.len()].copy_from_slice(&phi);
                d[..dphi.len()].copy_from_slice(&dphi);
                for n in 1..w.len() {
                    dw[n - 1] = n as f64 * w[n];
                }
                Piece {
                    hi,
                    c,
                    np: phi.len(),
                    nd: dphi.len(),
                    phi: p,
                    dphi: d,
                    nw: w.len().saturating_sub(1).max(1),
                    dw,
                }
            })
            .collect();
        let phi0 = out[0].phi[0];
        Softening {
            radius: K::RADIUS,
            pieces: out,
            phi0,
            cnorm: K::CNORM,
            name: K::NAME,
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

    /// (pieces, most φ̃, φ̃′ and w′ coefficients of a piece): the vector pairs' unrolling.
    /// The vector pairs take at most 3 pieces.
    pub(crate) fn shape(&self) -> (usize, usize, usize, usize) {
        let most = |f: fn(&Piece) -> usize| self.pieces.iter().map(f).max().unwrap_or(0);
        (
            self.pieces.len(),
            most(|p| p.np),
            most(|p| p.nd),
            most(|p| p.nw),
        )
    }

    /// Name of the kernel this softening was integrated for ([`Kernel::NAME`]).
    pub fn kernel_name(&self) -> &'static str {
        self.name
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

    /// The pieces as (hi, c, φ̃ coefficients, φ̃′ coefficients), lowest power first, in order:
    /// what [`Self::psi`] evaluates, for a vector ψ elsewhere (the density loop's ζ sum).
    pub(crate) fn psi_pieces(&self) -> Vec<(f64, f64, Vec<f64>, Vec<f64>)> {
        let each = |p: &Piece| (p.hi, p.c, p.phi().to_vec(), p.dphi().to_vec());
        self.pieces.iter().map(each).collect()
    }

    /// Polynomial coefficients of φ̃ on the piece containing q (with the 1/q coefficient −c first),
    /// for tests and documentation.
    pub fn phi_coefficients(&self, q: f64) -> (f64, Vec<f64>) {
        let p = self.piece(q);
        (-p.c, p.phi().to_vec())
    }
}

/// The softened pairs of one target a, structure of arrays padded to a multiple of 4 with
/// massless entries (r² = 1, h = 1): the separation x_a − x_b, r², m_b, h_b, 1/h_b and, with the
/// gradient-of-h terms, ζ_b and Ω_b. A pair with r² = 0 is a's own (PM07's self term).
#[derive(Default)]
#[cfg_attr(not(test), allow(dead_code))]
pub(crate) struct SoftPairs {
    pub dx: Vec<f64>,
    pub dy: Vec<f64>,
    pub dz: Vec<f64>,
    pub r2: Vec<f64>,
    pub m: Vec<f64>,
    pub h: Vec<f64>,
    pub hi: Vec<f64>,
    pub z: Vec<f64>,
    pub o: Vec<f64>,
    /// Entries every field has room for: one capacity check per push (the per-field checks
    /// of `Vec::push` were most of the staging's instructions).
    cap: usize,
}

#[cfg_attr(not(test), allow(dead_code))]
impl SoftPairs {
    fn fields(&mut self) -> [&mut Vec<f64>; 9] {
        [
            &mut self.dx,
            &mut self.dy,
            &mut self.dz,
            &mut self.r2,
            &mut self.m,
            &mut self.h,
            &mut self.hi,
            &mut self.z,
            &mut self.o,
        ]
    }
    #[cold]
    fn grow(&mut self) {
        let want = (2 * self.m.len()).max(64);
        self.cap = super::reserve_all(self.fields().into_iter(), want);
    }
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn push(&mut self, d: [f64; 3], r2: f64, m: f64, h: f64, hi: f64, z: f64, o: f64) {
        let n = self.m.len();
        if n >= self.cap {
            self.grow();
        }
        let xs = [d[0], d[1], d[2], r2, m, h, hi, z, o];
        for (v, x) in self.fields().into_iter().zip(xs) {
            // SAFETY: every field has length n (they grow together, here, and `clear` empties
            // them all) and capacity ≥ cap > n.
            unsafe { super::put(v, n, x) }
        }
    }
    pub fn pad(&mut self) {
        while !self.m.len().is_multiple_of(4) {
            self.push([0.0; 3], 1.0, 0.0, 1.0, 1.0, 0.0, 1.0);
        }
    }
}

/// Particles for the gathered softened pairs ([`avx2::gathered`]): one 64-byte record per
/// particle (x, y, z, m, h, 1/h, ζ, Ω; the walk's are every particle in tree order), and after
/// them one massless entry far away (index [`SoftClose::dummy`]) for the padding lanes. The
/// kernel loads 4 records and transposes them (faster than 8 AVX2 gathers on the measured CPU).
#[derive(Default)]
pub(crate) struct SoftClose {
    pub rec: Vec<Rec>,
}

/// One particle of [`SoftClose`] in one cache line: x, y, z, m, h, 1/h, ζ, Ω.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(crate) struct Rec(pub [f64; 8]);

impl Rec {
    /// Position x, mass, h, 1/h, ζ, Ω.
    #[inline(always)]
    pub fn new(x: [f64; 3], m: f64, h: f64, hi: f64, z: f64, o: f64) -> Self {
        Rec([x[0], x[1], x[2], m, h, hi, z, o])
    }
}

impl SoftClose {
    /// One close particle: position x, mass, h, 1/h, ζ, Ω.
    pub fn push(&mut self, x: [f64; 3], m: f64, h: f64, hi: f64, z: f64, o: f64) {
        self.rec.push(Rec::new(x, m, h, hi, z, o));
    }
    /// Append the padding entry (after the last real one): massless, at 1e30 (finite r², no
    /// softening), h = 1/h = Ω = 1.
    pub fn close_list(&mut self) {
        self.push([1e30; 3], 0.0, 1.0, 1.0, 0.0, 1.0);
    }
    /// Index of the padding entry ([`SoftClose::close_list`] called last).
    pub fn dummy(&self) -> u32 {
        (self.rec.len() - 1) as u32
    }
}

/// The softened pairs of [`super::pair_inv`], 4 per instruction (AVX2 + FMA): every piece of
/// φ̃, φ̃′ and w′ is evaluated in every lane and the lane's own piece (the first with q < hi)
/// selected by blends; lanes with q ≥ R on a side take the Newtonian terms there, lanes with
/// r² = 0 the self term m_b φ̃(0)/h_a. Same formulae as the scalar pair (PM07 eqs. 8–10, 29):
/// force −m_b ½ (F_a + F_b)/r · (x_a − x_b), F = φ̃′(q)/h² + ζ C_norm w′(q)/(h⁴ Ω) (ζ term with
/// `G`), potential m_b φ̃(q_a)/h_a.
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2 {
    use super::{Rec, SoftClose, SoftPairs, Softening};
    use std::arch::x86_64::*;

    use super::{Piece, MAX_COEF};

    /// Horner sum of the first N coefficients of `c` at q (all lanes; N known at compile time,
    /// so the loop unrolls and each coefficient is one broadcast).
    #[inline(always)]
    unsafe fn horner<const N: usize>(c: &[f64; MAX_COEF], q: __m256d) -> __m256d {
        let mut acc = _mm256_set1_pd(c[N - 1]);
        for i in (0..N - 1).rev() {
            acc = _mm256_fmadd_pd(acc, q, _mm256_set1_pd(c[i]));
        }
        acc
    }

    /// (φ̃, φ̃′, w′) at q with 1/q = qi, each lane on its own piece (`PHI`: φ̃ too; `DW`: w′ too),
    /// for NPC pieces with at most NP, ND, NW coefficients (zero above a piece's own count).
    #[inline(always)]
    unsafe fn eval<
        const PHI: bool,
        const DW: bool,
        const NPC: usize,
        const NP: usize,
        const ND: usize,
        const NW: usize,
    >(
        pcs: &[Piece; NPC],
        q: __m256d,
        qi: __m256d,
    ) -> [__m256d; 3] {
        let mut out = [_mm256_setzero_pd(); 3];
        for k in (0..NPC).rev() {
            let p = &pcs[k];
            let mut v = [_mm256_setzero_pd(); 3];
            if PHI {
                v[0] = horner::<NP>(&p.phi, q);
            }
            v[1] = horner::<ND>(&p.dphi, q);
            if p.c != 0.0 {
                let c = _mm256_set1_pd(p.c);
                if PHI {
                    v[0] = _mm256_fnmadd_pd(c, qi, v[0]);
                }
                v[1] = _mm256_fmadd_pd(_mm256_mul_pd(c, qi), qi, v[1]);
            }
            if DW {
                v[2] = horner::<NW>(&p.dw, _mm256_sub_pd(q, _mm256_set1_pd(p.hi)));
            }
            if k + 1 == NPC {
                out = v;
            } else {
                let here = _mm256_cmp_pd::<_CMP_LT_OQ>(q, _mm256_set1_pd(p.hi));
                for i in 0..3 {
                    out[i] = _mm256_blendv_pd(out[i], v[i], here);
                }
            }
        }
        out
    }

    /// The sum over the pairs `p` of target a (h_a, 1/h_a; ζ_a, Ω_a with `G`): (a, φ). Unrolled
    /// for the three kernels' piece shapes; any other softening (≤ 3 pieces) takes the
    /// full-length coefficient arrays.
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[cfg_attr(not(test), allow(dead_code))]
    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn pairs<const G: bool>(
        s: &Softening,
        p: &SoftPairs,
        h: [f64; 2],
        g: [f64; 2],
    ) -> ([f64; 3], f64) {
        const M: usize = MAX_COEF;
        match s.shape() {
            (2, 7, 6, 3) => pairs_n::<G, 2, 7, 6, 3>(s, p, h, g),
            (1, 12, 11, 8) => pairs_n::<G, 1, 12, 11, 8>(s, p, h, g),
            (3, 9, 8, 5) => pairs_n::<G, 3, 9, 8, 5>(s, p, h, g),
            (1, ..) => pairs_n::<G, 1, M, M, M>(s, p, h, g),
            (2, ..) => pairs_n::<G, 2, M, M, M>(s, p, h, g),
            (3, ..) => pairs_n::<G, 3, M, M, M>(s, p, h, g),
            _ => panic!("vector softened pairs: more than 3 kernel pieces"),
        }
    }

    /// The target's constants of [`pairs_n`] and [`gathered_n`] (h_a, 1/h_a; ζ_a, Ω_a).
    struct Target {
        one: __m256d,
        half: __m256d,
        rk: __m256d,
        hav: __m256d,
        haiv: __m256d,
        hai2: __m256d,
        ga: __m256d,
        cn: __m256d,
        self_phi: __m256d,
    }

    #[inline(always)]
    unsafe fn target(s: &Softening, [ha, hai]: [f64; 2], [za, oa]: [f64; 2]) -> Target {
        let set = |x: f64| _mm256_set1_pd(x);
        let hai2 = hai * hai;
        Target {
            one: set(1.0),
            half: set(0.5),
            rk: set(s.radius),
            hav: set(ha),
            haiv: set(hai),
            hai2: set(hai2),
            ga: set(za * s.cnorm * hai2 * hai2 / oa),
            cn: set(s.cnorm),
            self_phi: set(s.phi0 * hai),
        }
    }

    /// One chunk of 4 pairs (separations d, r², m_b, h_b, 1/h_b, ζ_b, Ω_b) added to `acc`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    unsafe fn chunk<
        const G: bool,
        const NPC: usize,
        const NP: usize,
        const ND: usize,
        const NW: usize,
    >(
        pcs: &[Piece; NPC],
        t: &Target,
        d: [__m256d; 3],
        r2: __m256d,
        [m, hb, hbi, zb, ob]: [__m256d; 5],
        acc: &mut [__m256d; 4],
    ) {
        let zero = _mm256_cmp_pd::<_CMP_EQ_OQ>(r2, _mm256_setzero_pd());
        let ri = _mm256_div_pd(t.one, _mm256_sqrt_pd(r2));
        let ri2 = _mm256_mul_pd(ri, ri);
        let r = _mm256_mul_pd(r2, ri);
        let qa = _mm256_mul_pd(r, t.haiv);
        let qb = _mm256_mul_pd(r, hbi);
        // Side a: φ′ and φ.
        let [pa, dpa, dwa] = eval::<true, G, NPC, NP, ND, NW>(pcs, qa, _mm256_mul_pd(t.hav, ri));
        let mut fa = _mm256_mul_pd(dpa, t.hai2);
        if G {
            fa = _mm256_fmadd_pd(t.ga, dwa, fa);
        }
        let ina = _mm256_cmp_pd::<_CMP_LT_OQ>(qa, t.rk);
        let fa = _mm256_blendv_pd(ri2, fa, ina);
        let pa = _mm256_blendv_pd(
            _mm256_sub_pd(_mm256_setzero_pd(), ri),
            _mm256_mul_pd(pa, t.haiv),
            ina,
        );
        // Side b: φ′ only.
        let [_, dpb, dwb] = eval::<false, G, NPC, NP, ND, NW>(pcs, qb, _mm256_mul_pd(hb, ri));
        let hbi2 = _mm256_mul_pd(hbi, hbi);
        let mut fb = _mm256_mul_pd(dpb, hbi2);
        if G {
            let gb = _mm256_div_pd(
                _mm256_mul_pd(_mm256_mul_pd(zb, t.cn), _mm256_mul_pd(hbi2, hbi2)),
                ob,
            );
            fb = _mm256_fmadd_pd(gb, dwb, fb);
        }
        let inb = _mm256_cmp_pd::<_CMP_LT_OQ>(qb, t.rk);
        let fb = _mm256_blendv_pd(ri2, fb, inb);
        let f = _mm256_mul_pd(
            _mm256_mul_pd(_mm256_mul_pd(m, t.half), _mm256_add_pd(fa, fb)),
            ri,
        );
        let f = _mm256_andnot_pd(zero, f);
        let phi = _mm256_blendv_pd(_mm256_mul_pd(m, pa), _mm256_mul_pd(m, t.self_phi), zero);
        acc[0] = _mm256_fnmadd_pd(f, d[0], acc[0]);
        acc[1] = _mm256_fnmadd_pd(f, d[1], acc[1]);
        acc[2] = _mm256_fnmadd_pd(f, d[2], acc[2]);
        acc[3] = _mm256_add_pd(acc[3], phi);
    }

    #[inline(always)]
    unsafe fn finish(acc: &[__m256d; 4]) -> ([f64; 3], f64) {
        let mut out = [0.0; 4];
        for k in 0..4 {
            let mut a = [0.0; 4];
            _mm256_storeu_pd(a.as_mut_ptr(), acc[k]);
            out[k] = (a[0] + a[1]) + (a[2] + a[3]);
        }
        ([out[0], out[1], out[2]], out[3])
    }

    /// [`pairs`] for NPC pieces of at most NP, ND, NW coefficients.
    #[inline(always)]
    unsafe fn pairs_n<
        const G: bool,
        const NPC: usize,
        const NP: usize,
        const ND: usize,
        const NW: usize,
    >(
        s: &Softening,
        p: &SoftPairs,
        h: [f64; 2],
        g: [f64; 2],
    ) -> ([f64; 3], f64) {
        let pcs: &[Piece; NPC] = s.pieces[..].try_into().expect("piece count");
        let n = p.m.len();
        assert!(n.is_multiple_of(4));
        assert!([&p.dx, &p.dy, &p.dz, &p.r2, &p.h, &p.hi]
            .iter()
            .all(|v| v.len() == n));
        assert!(!G || (p.z.len() == n && p.o.len() == n));
        let ld = |v: &[f64], j: usize| _mm256_loadu_pd(v.as_ptr().add(j));
        let t = target(s, h, g);
        let mut acc = [_mm256_setzero_pd(); 4];
        for j in (0..n).step_by(4) {
            let (zb, ob) = if G {
                (ld(&p.z, j), ld(&p.o, j))
            } else {
                (_mm256_setzero_pd(), t.one)
            };
            chunk::<G, NPC, NP, ND, NW>(
                pcs,
                &t,
                [ld(&p.dx, j), ld(&p.dy, j), ld(&p.dz, j)],
                ld(&p.r2, j),
                [ld(&p.m, j), ld(&p.h, j), ld(&p.hi, j), zb, ob],
                &mut acc,
            );
        }
        finish(&acc)
    }

    /// The softened pairs of target a at `xa` with the particles `ck[idx[j]]` of `c`
    /// ([`SoftClose`]; `ck` a group's close list by position in `c`, `idx` the entries of it
    /// within reach), read as records (no staging copy). Each partner is first put at its image
    /// nearest the group's centre `gc`, x_b′ = gc + [x_b − gc], and the separation is
    /// [xa − x_b′] ([·] the per-axis minimum image, sides `l`, 0 on open axes), r² = |d|² with
    /// no FMA (`F` false: the mixed walk's f64 r²) or as d_x² + (d_y² + d_z²) with FMA (`F`:
    /// the f64 close kernel's): the operations of the walk's staged path, so the sums are those
    /// of [`pairs`] on the staged pairs bit for bit. `idx` is padded to a multiple of 4 with an entry of `ck`
    /// naming [`SoftClose::dummy`]. Returns (a, φ, the pairs with r² < R² max(h_a, h_b)², i.e.
    /// the softened ones).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA; every `idx` < `ck.len()`, every `ck` < `c.rec.len()`.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn gathered<const G: bool, const P: bool, const F: bool>(
        s: &Softening,
        c: &SoftClose,
        ck: &[u32],
        idx: &[u32],
        gc: [f64; 3],
        xa: [f64; 3],
        l: [f64; 3],
        h: [f64; 2],
        g: [f64; 2],
    ) -> ([f64; 3], f64, usize) {
        if super::super::pairs::avx512_on() {
            return gathered_vl::<G, P, F>(s, c, ck, idx, gc, xa, l, h, g);
        }
        gathered_avx2::<G, P, F>(s, c, ck, idx, gc, xa, l, h, g)
    }

    /// [`gathered`] compiled for AVX-512 VL: the same 4-lane code (bit for bit the same sums)
    /// with 32 vector registers instead of 16 (the AVX2 build spills the target's constants
    /// and the pieces' temporaries).
    ///
    /// # Safety
    /// As [`gathered`], and the CPU must have AVX-512 F and VL.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
    pub(crate) unsafe fn gathered_vl<const G: bool, const P: bool, const F: bool>(
        s: &Softening,
        c: &SoftClose,
        ck: &[u32],
        idx: &[u32],
        gc: [f64; 3],
        xa: [f64; 3],
        l: [f64; 3],
        h: [f64; 2],
        g: [f64; 2],
    ) -> ([f64; 3], f64, usize) {
        gathered_shapes::<G, P, F>(s, c, ck, idx, gc, xa, l, h, g)
    }

    /// [`gathered`] on AVX2 alone.
    ///
    /// # Safety
    /// As [`gathered`].
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx2,fma")]
    pub(crate) unsafe fn gathered_avx2<const G: bool, const P: bool, const F: bool>(
        s: &Softening,
        c: &SoftClose,
        ck: &[u32],
        idx: &[u32],
        gc: [f64; 3],
        xa: [f64; 3],
        l: [f64; 3],
        h: [f64; 2],
        g: [f64; 2],
    ) -> ([f64; 3], f64, usize) {
        gathered_shapes::<G, P, F>(s, c, ck, idx, gc, xa, l, h, g)
    }

    /// [`gathered_n`] for the softening's piece shape.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    unsafe fn gathered_shapes<const G: bool, const P: bool, const F: bool>(
        s: &Softening,
        c: &SoftClose,
        ck: &[u32],
        idx: &[u32],
        gc: [f64; 3],
        xa: [f64; 3],
        l: [f64; 3],
        h: [f64; 2],
        g: [f64; 2],
    ) -> ([f64; 3], f64, usize) {
        const M: usize = MAX_COEF;
        match s.shape() {
            (2, 7, 6, 3) => gathered_n::<G, P, F, 2, 7, 6, 3>(s, c, ck, idx, gc, xa, l, h, g),
            (1, 12, 11, 8) => gathered_n::<G, P, F, 1, 12, 11, 8>(s, c, ck, idx, gc, xa, l, h, g),
            (3, 9, 8, 5) => gathered_n::<G, P, F, 3, 9, 8, 5>(s, c, ck, idx, gc, xa, l, h, g),
            (1, ..) => gathered_n::<G, P, F, 1, M, M, M>(s, c, ck, idx, gc, xa, l, h, g),
            (2, ..) => gathered_n::<G, P, F, 2, M, M, M>(s, c, ck, idx, gc, xa, l, h, g),
            (3, ..) => gathered_n::<G, P, F, 3, M, M, M>(s, c, ck, idx, gc, xa, l, h, g),
            _ => panic!("vector softened pairs: more than 3 kernel pieces"),
        }
    }

    /// Per-axis minimum image of 4 separations (the scalar `walk::wrap1`: d − L if d > L/2,
    /// d + L if d < −L/2; l = 0 on open axes).
    #[inline(always)]
    unsafe fn wrap<const P: bool>(d: __m256d, l: __m256d, hl: __m256d) -> __m256d {
        if !P {
            return d;
        }
        let up = _mm256_cmp_pd::<_CMP_GT_OQ>(d, hl);
        let dn = _mm256_cmp_pd::<_CMP_LT_OQ>(d, _mm256_sub_pd(_mm256_setzero_pd(), hl));
        let on = _mm256_cmp_pd::<_CMP_GT_OQ>(l, _mm256_setzero_pd());
        let (up, dn) = (_mm256_and_pd(up, on), _mm256_and_pd(dn, on));
        _mm256_blendv_pd(
            _mm256_blendv_pd(d, _mm256_sub_pd(d, l), up),
            _mm256_add_pd(d, l),
            dn,
        )
    }

    /// Rows of 4 records' halves to columns (4 × 4 transpose).
    #[inline(always)]
    unsafe fn transpose4(v: [__m256d; 4]) -> [__m256d; 4] {
        let t0 = _mm256_unpacklo_pd(v[0], v[1]);
        let t1 = _mm256_unpackhi_pd(v[0], v[1]);
        let t2 = _mm256_unpacklo_pd(v[2], v[3]);
        let t3 = _mm256_unpackhi_pd(v[2], v[3]);
        [
            _mm256_permute2f128_pd::<0x20>(t0, t2),
            _mm256_permute2f128_pd::<0x20>(t1, t3),
            _mm256_permute2f128_pd::<0x31>(t0, t2),
            _mm256_permute2f128_pd::<0x31>(t1, t3),
        ]
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    unsafe fn gathered_n<
        const G: bool,
        const P: bool,
        const F: bool,
        const NPC: usize,
        const NP: usize,
        const ND: usize,
        const NW: usize,
    >(
        s: &Softening,
        c: &SoftClose,
        ck: &[u32],
        idx: &[u32],
        gc: [f64; 3],
        xa: [f64; 3],
        l: [f64; 3],
        h: [f64; 2],
        g: [f64; 2],
    ) -> ([f64; 3], f64, usize) {
        let pcs: &[Piece; NPC] = s.pieces[..].try_into().expect("piece count");
        let n = idx.len();
        assert!(n.is_multiple_of(4));
        let t = target(s, h, g);
        let set = |x: f64| _mm256_set1_pd(x);
        let xv = [set(xa[0]), set(xa[1]), set(xa[2])];
        let gv = [set(gc[0]), set(gc[1]), set(gc[2])];
        let lv = [set(l[0]), set(l[1]), set(l[2])];
        let hl = [set(0.5 * l[0]), set(0.5 * l[1]), set(0.5 * l[2])];
        let rk2 = set(s.radius * s.radius);
        let mut acc = [_mm256_setzero_pd(); 4];
        let mut within = 0usize;
        let rec: *const Rec = c.rec.as_ptr();
        for j in (0..n).step_by(4) {
            // The 4 partners' records, transposed: f = x, y, z, m, h, 1/h, ζ, Ω.
            let r0 = rec.add(ck[idx[j] as usize] as usize).cast::<f64>();
            let r1 = rec.add(ck[idx[j + 1] as usize] as usize).cast::<f64>();
            let r2p = rec.add(ck[idx[j + 2] as usize] as usize).cast::<f64>();
            let r3 = rec.add(ck[idx[j + 3] as usize] as usize).cast::<f64>();
            let a = transpose4([
                _mm256_load_pd(r0),
                _mm256_load_pd(r1),
                _mm256_load_pd(r2p),
                _mm256_load_pd(r3),
            ]);
            let b = transpose4([
                _mm256_load_pd(r0.add(4)),
                _mm256_load_pd(r1.add(4)),
                _mm256_load_pd(r2p.add(4)),
                _mm256_load_pd(r3.add(4)),
            ]);
            let mut d = [_mm256_setzero_pd(); 3];
            for k in 0..3 {
                let xb = _mm256_add_pd(gv[k], wrap::<P>(_mm256_sub_pd(a[k], gv[k]), lv[k], hl[k]));
                d[k] = wrap::<P>(_mm256_sub_pd(xv[k], xb), lv[k], hl[k]);
            }
            let r2 = if F {
                _mm256_fmadd_pd(
                    d[0],
                    d[0],
                    _mm256_fmadd_pd(d[1], d[1], _mm256_mul_pd(d[2], d[2])),
                )
            } else {
                _mm256_add_pd(
                    _mm256_add_pd(_mm256_mul_pd(d[0], d[0]), _mm256_mul_pd(d[1], d[1])),
                    _mm256_mul_pd(d[2], d[2]),
                )
            };
            let hb = b[0];
            let hm = _mm256_max_pd(t.hav, hb);
            let inr = _mm256_cmp_pd::<_CMP_LT_OQ>(r2, _mm256_mul_pd(rk2, _mm256_mul_pd(hm, hm)));
            within += (_mm256_movemask_pd(inr) as u32).count_ones() as usize;
            let (zb, ob) = if G {
                (b[2], b[3])
            } else {
                (_mm256_setzero_pd(), t.one)
            };
            chunk::<G, NPC, NP, ND, NW>(pcs, &t, d, r2, [a[3], hb, b[1], zb, ob], &mut acc);
        }
        let (a, p) = finish(&acc);
        (a, p, within)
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
        // The pieces about their upper ends, and the w′ the vector pairs take from them, against
        // kernel.rs (tol 1e-14 of w(0): no expansion about a point where w cancels).
        let (mut worst_hi, mut worst_dw): (f64, f64) = (0.0, 0.0);
        for i in 0..3000 {
            let q = i as f64 * K::RADIUS / 3000.0;
            let k = K::pieces()
                .iter()
                .position(|(lo, hi, _)| q >= *lo && q < *hi)
                .unwrap();
            let t = q - s.pieces[k].hi;
            worst_hi = worst_hi.max((horner(&K::pieces_at_hi()[k], t) - K::w(q)).abs() / K::w(0.0));
            let p = &s.pieces[k];
            worst_dw = worst_dw.max((horner(&p.dw[..p.nw], t) - K::dw(q)).abs() / K::w(0.0));
        }
        eprintln!(
            "{}: pieces about their ends: max |w − w_kernel.rs|/w(0) = {worst_hi:.2e}, \
             |w′ − w′_kernel.rs|/w(0) = {worst_dw:.2e} (tol 1e-14)",
            K::NAME
        );
        assert!(worst_hi < 1e-14 && worst_dw < 1e-14);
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
