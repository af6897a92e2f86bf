//! The operator-split Ohmic + ambipolar operator L(y) that STS or RKL2 integrate (`integrate::split`).
use super::eta::eta_code_law;
use super::terms::{d_vector, heating, pair_induction};
use crate::config::nonideal::{NonIdeal, Terms};
use crate::kernel::Kernel;
use crate::neighbours::{Domain, NeighbourList};
use crate::state::Particles;
use crate::vec3::*;
use rayon::prelude::*;

/// The operator-split Ohmic + ambipolar update dy/dt = L(y) at fixed positions, h, ρ, Ω and
/// neighbour list (from the last density pass). y = (B/ρ)_a (3 per particle), followed by u_a if
/// there is an energy equation. L: B = ρ y, J_a = (1/ρ_a) Σ_b m_b (B_a − B_b) × r̂ F_a
/// (the density loop's difference curl, a-kernel), η from the law (network: η of the evaluation,
/// held), D_a = −η_O J_a + η_A (J_a×B̂_a)×B̂_a, then
/// d(B/ρ)_a/dt = −Σ_b m_b [D_a × r̂ F_a/ρ_a² + D_b × r̂ F_b/ρ_b²] and
/// du_a/dt = (η_O|J_a|² + η_A|J_a×B̂_a|²)/ρ_a. Boundary particles get zero rates.
pub struct SplitDiffusion<'a, K: Kernel> {
    p: &'a Particles,
    list: &'a NeighbourList,
    domain: &'a Domain,
    ni: &'a NonIdeal,
    energy: bool,
    terms: Terms,
    /// F_a/(ρ_a²) factor pieces: h⁻¹, C/(h⁴ Ω).
    hinv: Vec<f64>,
    fnorm: Vec<f64>,
    /// Scratch of `rate`, allocated once: B = ρ y and (J, D, η) per particle.
    b: Vec<Vec3>,
    jd: Vec<(Vec3, Vec3, [f64; 3])>,
    pub evaluations: usize,
    _k: std::marker::PhantomData<K>,
}

impl<'a, K: Kernel> SplitDiffusion<'a, K> {
    pub fn new(
        p: &'a Particles,
        list: &'a NeighbourList,
        domain: &'a Domain,
        ni: &'a NonIdeal,
    ) -> Self {
        let hinv: Vec<f64> = p.h.iter().map(|h| 1.0 / h).collect();
        let fnorm = (0..p.len())
            .map(|i| K::grad_norm(hinv[i], 1.0 / p.omega[i]))
            .collect();
        SplitDiffusion {
            p,
            list,
            domain,
            ni,
            energy: p.thermal.is_some(),
            terms: ni.terms(),
            hinv,
            fnorm,
            b: vec![[0.0; 3]; p.len()],
            jd: vec![([0.0; 3], [0.0; 3], [0.0; 3]); p.len()],
            evaluations: 0,
            _k: std::marker::PhantomData,
        }
    }

    /// Pack (B/ρ, u) into y.
    pub fn pack(&self) -> Vec<f64> {
        let m = self.p.mhd.as_ref().expect("MHD");
        let mut y: Vec<f64> = m.b_rho.iter().flat_map(|b| b.iter().copied()).collect();
        if let Some(t) = self.p.thermal.as_ref() {
            y.extend_from_slice(&t.u);
        }
        y
    }

    /// F_a(r) = C w'(r/h_a)/(h_a⁴ Ω_a), 0 outside the kernel.
    #[inline]
    fn f(&self, a: usize, r: f64) -> f64 {
        K::grad(r, self.hinv[a], self.fnorm[a])
    }
}

impl<K: Kernel> SplitDiffusion<'_, K> {
    /// dydt = L(y) (the struct docs); `integrate::sts` drives it through its `Diffusion` trait.
    pub fn rate(&mut self, y: &[f64], dydt: &mut [f64]) {
        self.evaluations += 1;
        let p = self.p;
        let n = p.len();
        let rho = &p.rho;
        // The scratch is moved out for the parallel loops (no allocation) and back at the end.
        let mut b = std::mem::take(&mut self.b);
        let mut jd = std::mem::take(&mut self.jd);
        b.par_iter_mut()
            .enumerate()
            .for_each(|(i, bi)| *bi = scale([y[3 * i], y[3 * i + 1], y[3 * i + 2]], rho[i]));
        let b_ref = &b;
        let held = p.mhd.as_ref().map(|m| &m.eta).expect("MHD");
        let network = self.ni.uses_network();
        let use_ = [self.terms.ohm, false, self.terms.ambi];
        // J and D per particle.
        jd.par_iter_mut().enumerate().for_each(|(a, out)| {
            let b = b_ref;
            let mut j = [0.0; 3];
            for &jj in self.list.of(a) {
                let bb = jj as usize;
                let dx = self.domain.nearest(sub(p.x[a], p.x[bb]));
                let r = norm2(dx).sqrt();
                let fa = self.f(a, r);
                if fa != 0.0 {
                    let rhat = scale(dx, 1.0 / r);
                    axpy(&mut j, p.m[bb] * fa, cross(sub(b[a], b[bb]), rhat));
                }
            }
            // J_a = (1/ρ_a) Σ m_b (B_a − B_b) × ∇_aW_ab with ∇_aW = r̂ F_a (Ω in F_a).
            let j = scale(j, 1.0 / rho[a]);
            let eta = if network {
                held[a]
            } else {
                eta_code_law(&self.ni.eta, rho[a], norm2(b[a]).sqrt())
            };
            *out = (j, d_vector(eta, j, b[a], use_), eta);
        });
        let fixed = &p.fixed;
        let energy = self.energy;
        let terms = self.terms;
        let (db, du) = dydt.split_at_mut(3 * n);
        db.par_chunks_mut(3).enumerate().for_each(|(a, out)| {
            let mut acc = [0.0; 3];
            if fixed.is_empty() || !fixed[a] {
                let ra2 = 1.0 / (rho[a] * rho[a]);
                for &jj in self.list.of(a) {
                    let bb = jj as usize;
                    let dx = self.domain.nearest(sub(p.x[a], p.x[bb]));
                    let r = norm2(dx).sqrt();
                    let rhat = scale(dx, 1.0 / r);
                    let fa = self.f(a, r) * ra2;
                    let fb = self.f(bb, r) / (rho[bb] * rho[bb]);
                    pair_induction(&mut acc, p.m[bb], (jd[a].1, fa), (jd[bb].1, fb), rhat);
                }
            }
            out.copy_from_slice(&acc);
        });
        if energy {
            du.par_iter_mut().enumerate().for_each(|(a, d)| {
                *d = if fixed.is_empty() || !fixed[a] {
                    heating(jd[a].2, jd[a].0, b[a], rho[a], terms.ohm, terms.ambi)
                } else {
                    0.0
                };
            });
        }
        self.b = b;
        self.jd = jd;
    }
}
