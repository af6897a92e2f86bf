//! The operator-split Ohmic + ambipolar update integrated by STS or RKL2 (`integrate::sts`).
use super::eta::eta_code_law;
use super::terms::{d_vector, heating, pair_induction};
use crate::config::nonideal::{Integrator, NonIdeal, Terms};
use crate::error::{invalid, Result};
use crate::integrate::sts::{self, Diffusion};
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

impl<K: Kernel> Diffusion for SplitDiffusion<'_, K> {
    fn rate(&mut self, y: &[f64], dydt: &mut [f64]) {
        self.evaluations += 1;
        let p = self.p;
        let n = p.len();
        let rho = &p.rho;
        let b: Vec<Vec3> = (0..n)
            .into_par_iter()
            .map(|i| scale([y[3 * i], y[3 * i + 1], y[3 * i + 2]], rho[i]))
            .collect();
        let held = p.mhd.as_ref().map(|m| &m.eta).expect("MHD");
        let network = self.ni.uses_network();
        let use_ = [self.terms.ohm, false, self.terms.ambi];
        // J and D per particle.
        let jd: Vec<(Vec3, Vec3, [f64; 3])> = (0..n)
            .into_par_iter()
            .map(|a| {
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
                (j, d_vector(eta, j, b[a], use_), eta)
            })
            .collect();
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
    }
}

/// Number of equal super-steps dt is cut into: ⌈dt/(max_ratio dt_diff)⌉ (1 without a cap).
pub fn super_steps(dt: f64, dt_diff: f64, max_ratio: Option<f64>) -> usize {
    match max_ratio {
        Some(r) if dt > r * dt_diff => (dt / (r * dt_diff)).ceil().min(1e6) as usize,
        _ => 1,
    }
}

/// Advance the Ohmic + ambipolar part by dt with STS or RKL2 (operator split, between the first
/// kick and the drift, `integrate`), in [`super_steps`] equal super-steps under the cap in effect;
/// `dt_diff` = min(dt_O, dt_A) of the last evaluation. Returns the number of evaluations of L.
pub fn diffuse<K: Kernel>(
    p: &mut Particles,
    list: &NeighbourList,
    domain: &Domain,
    ni: &NonIdeal,
    dt: f64,
    dt_diff: f64,
) -> Result<usize> {
    if !dt_diff.is_finite() {
        return Ok(0); // η = 0 everywhere: nothing to diffuse
    }
    let mut y;
    let evals;
    {
        let mut op = SplitDiffusion::<K>::new(p, list, domain, ni);
        y = op.pack();
        let mut scr = sts::Scratch::default();
        let map = |e: sts::StsError| {
            invalid(
                "physics.mhd.nonideal.integrator",
                ni.integrator.name(),
                &e.to_string(),
            )
        };
        let pieces = super_steps(dt, dt_diff, ni.super_step_cap());
        let dt_s = dt / pieces as f64;
        for _ in 0..pieces {
            match ni.integrator {
                Integrator::Explicit => return Ok(0),
                Integrator::Sts => {
                    sts::sts_step(&mut op, &mut y, dt_s, dt_diff, &mut scr).map_err(map)?;
                }
                Integrator::Rkl2 => {
                    let s = sts::rkl2_stages(dt_s, dt_diff).map_err(map)?;
                    sts::rkl2_step(&mut op, &mut y, dt_s, s, &mut scr);
                }
            }
        }
        evals = op.evaluations;
    }
    let n = p.len();
    if let Some(m) = p.mhd.as_mut() {
        for i in 0..n {
            m.b_rho[i] = [y[3 * i], y[3 * i + 1], y[3 * i + 2]];
        }
    }
    if let Some(t) = p.thermal.as_mut() {
        t.u.copy_from_slice(&y[3 * n..]);
    }
    Ok(evals)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::nonideal::RKL2_MAX_RATIO;

    #[test]
    fn super_step_cap_splits_the_step() {
        assert_eq!(super_steps(10.0, 1.0, None), 1);
        assert_eq!(super_steps(10.0, 1.0, Some(25.0)), 1);
        assert_eq!(super_steps(100.0, 1.0, Some(25.0)), 4);
        assert_eq!(super_steps(100.1, 1.0, Some(25.0)), 5);
        let scene = |extra: &str| {
            crate::scene::Scene::from_toml(&format!(
                r#"
[setup]
type = "sine_decay"
nx = 8
slab = 6
[physics]
eos = {{ type = "isothermal", cs = 1.0 }}
[physics.mhd.nonideal]
eta = {{ type = "semi_constant", C_OR = 0.1 }}
{extra}
[run]
t_end = 1.0
"#
            ))
        };
        let cap = |extra: &str| {
            scene(extra)
                .unwrap()
                .physics
                .mhd
                .unwrap()
                .nonideal
                .unwrap()
                .super_step_cap()
        };
        assert_eq!(cap("integrator = \"sts\""), None);
        assert_eq!(cap("integrator = \"rkl2\""), Some(RKL2_MAX_RATIO));
        assert_eq!(cap("integrator = \"sts\"\nmax_ratio = 5"), Some(5.0));
        assert_eq!(
            super_steps(1e9, 1.0, cap("integrator = \"rkl2\"\nmax_ratio = inf")),
            1
        );
        let e = scene("integrator = \"rkl2\"\nmax_ratio = 0.5")
            .unwrap_err()
            .to_string();
        assert!(e.contains("max_ratio") && e.contains("0.5"), "{e}");
    }
}
