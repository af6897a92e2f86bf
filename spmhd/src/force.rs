//! Force loop (spec §3–4): momentum with the MHD stress and the Børve correction, artificial
//! viscosity, energy equation with artificial conductivity and resistive heating, induction for
//! B/ρ with artificial resistivity and cleaning, dψ̃/dt, and the Courant/force/cleaning timesteps.
//!
//! With F_a = C w'(q_a)/(h_a⁴ Ω_a) (< 0) and r̂ = r_ab/|r_ab| (Price et al. 2018 PASA eqs. 34–39,
//! Phantom `force.F90`):
//!   dv_a/dt = −Σ_b m_b [(P_a + ½B_a² + q_a) F_a/ρ_a² + (P_b + ½B_b² + q_b) F_b/ρ_b²] r̂
//!             + Σ_b m_b [B_a (B_a·r̂) F_a/ρ_a² + B_b (B_b·r̂) F_b/ρ_b²]
//!             − f(β_a) B_a Σ_b m_b [(B_a·r̂) F_a/ρ_a² + (B_b·r̂) F_b/ρ_b²]   (Børve et al. 2001)
//!   with f = 1 (β < 2), (10 − β)/8 (2 ≤ β < 10), 0 (β ≥ 10), β = 2P/B²;
//!   q_a = −½ ρ_a v_sig,a (v_ab·r̂), v_sig,a = max(α_a v_w,a − β_AV v_ab·r̂, 0) if v_ab·r̂ < 0;
//!   du_a/dt = (P_a/ρ_a²) Σ_b m_b (v_ab·r̂) F_a + Σ_b m_b (q_a/ρ_a²)(v_ab·r̂) F_a
//!             + Σ_b ½ α_u v_sig,u (u_a − u_b) m_b [F_a/ρ_a + F_b/ρ_b],  v_sig,u = √(|P_a − P_b|/ρ̄)
//!             − ½ Σ_b c_ab |B_ab|²   (resistive heating, `resistivity.rs`);
//!   d(B/ρ)_a/dt = −Σ_b m_b v_ab (B_a·r̂) F_a/ρ_a² + Σ_b c_ab B_ab
//!                 − Σ_b m_b [ψ_a F_a/ρ_a² + ψ_b F_b/ρ_b²] r̂,  ψ = c_h ψ̃
//!                 − Σ_b m_b [D_a × r̂ F_a/ρ_a² + D_b × r̂ F_b/ρ_b²]   (non-ideal, spec §4),
//!   D = −η_O J − η_H J×B̂ + η_A (J×B̂)×B̂ per particle (`nonideal::terms`), with the heating
//!   du_a/dt += (η_O|J_a|² + η_A|J_a×B̂_a|²)/ρ_a and the timesteps dt_O, dt_H, dt_A.
//!   With STS/RKL2 the Ohmic and ambipolar parts are left out here (operator split, `nonideal::split`).
//! The pair terms come from their modules: `mhd::induction` (tension and ideal induction),
//! `sph::viscosity::pair_q`, `sph::conductivity::pair_du`,
//! `mhd::resistivity::pair_coefficient`, `nonideal::terms::pair_induction`, the kernel gradient
//! from `Kernel::grad`.
//! Each pair is evaluated from both sides (a gather loop), so the loop is parallel without
//! write conflicts and every particle's sum is done in a fixed order (bitwise reproducible).
//! For the cubic kernel with MHD (no conductivity, resistivity `none` or `price2018`) the pair sums
//! run eight neighbours at a time in AVX-512 (`avx512`) or four in AVX2 (`avx2`), whichever the
//! CPU has; the same operations restated per lane and the same bits as the scalar `pair_sums`.
//! `SPMHD_SIMD` = `scalar`, `avx2` or `avx512` (`crate::simd`) picks a path (if the CPU has it),
//! to compare them in one binary.
use crate::config::{Physics, Resistivity, TimestepParams, Viscosity};
use crate::kernel::Kernel;
use crate::mhd::borve::borve_taper;
use crate::mhd::cleaning::{cleaning_speed, dpsi_dt};
use crate::mhd::induction;
use crate::mhd::resistivity::{pair_coefficient, tp13_alpha, ResSide};
use crate::neighbours::{Domain, NeighbourList};
use crate::nonideal::terms::{d_vector, heating, pair_induction, timesteps};
use crate::simd::SimdPath;
use crate::sph::conductivity;
use crate::sph::viscosity::pair_q;
use crate::state::Particles;
use crate::timestep::Timesteps;
use crate::vec3::*;
use rayon::prelude::*;

/// Per-particle quantities the pair loop reads for both a and b. `repr(C)` with the fields read
/// per neighbour first (x … d), so the vector paths read them by slot (gathered, or for the
/// first sixteen as two rows of eight, `avx512`) and touch 168 of the 232 bytes.
#[derive(Clone, Copy, Default)]
#[repr(C)]
struct Pre {
    x: Vec3,
    v: Vec3,
    b: Vec3,
    m: f64,
    hinv: f64,
    /// C_norm/(h⁴ Ω), [`Kernel::grad_norm`].
    fnorm: f64,
    rho: f64,
    rho2inv: f64,
    /// (P + ½B²)/ρ²
    piso: f64,
    /// v_w = √(c_s² + v_A²)
    vw: f64,
    alpha: f64,
    /// ψ = c_h ψ̃
    psi: f64,
    /// Non-ideal D (zero without non-ideal terms).
    d: Vec3,
    p: f64,
    u: f64,
    res_alpha: f64,
    res_v: f64,
    /// Non-ideal heating per unit mass and (dt_O, dt_H, dt_A).
    q_ni: f64,
    dt_ni: [f64; 3],
}

/// The terms a scene's pair sum includes (fixed for one evaluation).
struct PairTerms<'a> {
    visc_on: bool,
    beta: f64,
    energy: bool,
    cond_on: bool,
    alpha_u: f64,
    has_mhd: bool,
    resist: &'a Resistivity,
    cleaning: bool,
    ni_on: bool,
}

/// One active particle's neighbour sums.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Sums {
    acc: Vec3,
    du: f64,
    du_res: f64,
    db: Vec3,
    divb_sym: f64,
    vsigmax: f64,
}

/// Which implementation of the pair sums a force evaluation uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum PairPath {
    /// [`pair_sums`], one neighbour at a time.
    Scalar,
    /// `avx2::pair_sums_cubic`, four neighbours per step.
    Avx2,
    /// `avx512::pair_sums_cubic`, eight neighbours per step.
    Avx512,
}

impl PairPath {
    /// True if the CPU can run this path.
    fn available(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            let avx2 = is_x86_feature_detected!("avx2");
            match self {
                PairPath::Scalar => true,
                PairPath::Avx2 => avx2,
                PairPath::Avx512 => avx2 && avx512::detected(),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == PairPath::Scalar
        }
    }

    /// The widest available path no wider than [`SimdPath::chosen`] (`SPMHD_SIMD`; read once).
    fn chosen() -> PairPath {
        static CHOSEN: std::sync::OnceLock<PairPath> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| {
            let named = match SimdPath::chosen() {
                SimdPath::Scalar => PairPath::Scalar,
                SimdPath::Avx2 => PairPath::Avx2,
                SimdPath::Avx512 => PairPath::Avx512,
            };
            [named, PairPath::Avx2, PairPath::Scalar]
                .into_iter()
                .filter(|&p| p <= named)
                .find(|p| p.available())
                .unwrap_or(PairPath::Scalar)
        })
    }
}

/// Signal speed for the Courant condition: Phantom's β_AV = 2 whatever the viscosity.
const BETA_DT: f64 = 2.0;

/// Particles per rayon task of the pair loop at most. Rayon splits a parallel loop into about
/// four pieces per thread and splits further only what another thread steals, so the piece a
/// thread is already running stays whole: the active particles of a block substep cluster in
/// index ranges (the dense core), and all of them could sit in one thread's piece while the other
/// thread idles. Capping the piece length (`with_max_len`) keeps every piece small enough to
/// share. The same cap (one chunk per task) is on the density, gradient, η and gravity-walk loops.
const FORCE_TASK: usize = 64;

/// The pair sums of particle `a` over `nbrs`, one neighbour at a time (module docs).
#[inline(always)]
fn pair_sums<K: Kernel>(
    pre: &[Pre],
    a: usize,
    nbrs: &[u32],
    domain: &Domain,
    t: &PairTerms,
) -> Sums {
    let pa = pre[a];
    let mut acc = [0.0; 3];
    let mut du = 0.0;
    let mut du_res = 0.0;
    let mut db = [0.0; 3];
    let mut divb_sym = 0.0;
    let mut vsigmax: f64 = 0.0;
    for &jj in nbrs {
        let pb = &pre[jj as usize];
        let dx = domain.nearest(sub(pa.x, pb.x));
        let r2 = norm2(dx);
        let rinv = 1.0 / r2.sqrt();
        let r = r2 * rinv;
        let rhat = scale(dx, rinv);
        let fa = K::grad(r, pa.hinv, pa.fnorm);
        let fb = K::grad(r, pb.hinv, pb.fnorm);
        let vab = sub(pa.v, pb.v);
        let projv = dot(vab, rhat);
        vsigmax = vsigmax.max(pa.vw.max(pb.vw) - BETA_DT * projv);
        let (qa, qb) = if t.visc_on && projv < 0.0 {
            (
                pair_q(pa.alpha, pa.vw, t.beta, projv, pa.rho),
                pair_q(pb.alpha, pb.vw, t.beta, projv, pb.rho),
            )
        } else {
            (0.0, 0.0)
        };
        let mb = pb.m;
        let fa_r2 = fa * pa.rho2inv;
        let fb_r2 = fb * pb.rho2inv;
        let iso = (pa.piso + qa * pa.rho2inv) * fa + (pb.piso + qb * pb.rho2inv) * fb;
        axpy(&mut acc, -mb * iso, rhat);
        if t.energy {
            du += mb * (pa.p + qa) * fa_r2 * projv;
            if t.cond_on {
                let side = |q: &Pre| conductivity::Side {
                    p: q.p,
                    rho: q.rho,
                    u: q.u,
                };
                du += conductivity::pair_du(t.alpha_u, side(&pa), side(pb), mb, fa, fb);
            }
        }
        if t.has_mhd {
            let (ta, tb) =
                induction::pair_tension(&mut acc, mb, (pa.b, fa_r2), (pb.b, fb_r2), rhat);
            divb_sym += mb * (ta + tb);
            induction::pair_induction(&mut db, mb, ta, vab);
            // Artificial resistivity.
            if !matches!(t.resist, Resistivity::None) {
                let sa = ResSide {
                    f_rho2: fa_r2,
                    alpha: pa.res_alpha,
                    vsig: pa.res_v,
                };
                let sb = ResSide {
                    f_rho2: fb_r2,
                    alpha: pb.res_alpha,
                    vsig: pb.res_v,
                };
                let c = mb * pair_coefficient(t.resist, vab, rhat, sa, sb);
                let bab = sub(pa.b, pb.b);
                axpy(&mut db, c, bab);
                du_res -= 0.5 * c * norm2(bab);
            }
            // Cleaning: symmetric gradient of ψ.
            if t.cleaning {
                axpy(&mut db, -mb * (pa.psi * fa_r2 + pb.psi * fb_r2), rhat);
            }
            // Non-ideal: −m_b [D_a × r̂ F_a/ρ_a² + D_b × r̂ F_b/ρ_b²] (spec §4).
            if t.ni_on {
                pair_induction(&mut db, mb, (pa.d, fa_r2), (pb.d, fb_r2), rhat);
            }
        }
    }
    Sums {
        acc,
        du,
        du_res,
        db,
        divb_sym,
        vsigmax,
    }
}

/// The pair sums of `a` on `path`, which must be available on this CPU and, unless it is
/// `Scalar`, supported for the terms (`avx2::supports`); every index in `nbrs` < `pre.len()`,
/// and for `Avx512` `pre.len()` · (f64 slots of a `Pre`) < 2³¹.
#[inline(always)]
fn pair_sums_on<K: Kernel>(
    path: PairPath,
    pre: &[Pre],
    a: usize,
    nbrs: &[u32],
    domain: &Domain,
    t: &PairTerms,
) -> Sums {
    match path {
        PairPath::Scalar => pair_sums::<K>(pre, a, nbrs, domain, t),
        // SAFETY (both): the caller's conditions above.
        #[cfg(target_arch = "x86_64")]
        PairPath::Avx2 => unsafe { avx2::pair_sums_cubic(pre, a, nbrs, domain, t) },
        #[cfg(target_arch = "x86_64")]
        PairPath::Avx512 => unsafe { avx512::pair_sums_cubic(pre, a, nbrs, domain, t) },
        #[cfg(not(target_arch = "x86_64"))]
        _ => unreachable!(),
    }
}

struct Out {
    a: Vec3,
    dudt: f64,
    db: Vec3,
    dpsi: f64,
    dtc: f64,
    dtf: f64,
    dtclean: f64,
    dt_ni: [f64; 3],
}

/// Evaluate all rates. Uses ρ, Ω, P, c_s, ∇·B, ∇·v from the density loop and equation of state.
pub fn force<K: Kernel>(
    p: &mut Particles,
    list: &NeighbourList,
    domain: &Domain,
    physics: &Physics,
    ts: &TimestepParams,
) -> Timesteps {
    force_with::<K>(p, list, domain, physics, ts, PairPath::chosen())
}

/// [`force`] with the pair sums named `path` (`scalar`, `avx2`, `avx512`): `None` if the
/// name is unknown or the CPU lacks that path. For comparing the paths' cost in one process
/// (`examples/force_paths.rs`); the rates are the same bits on every path.
#[doc(hidden)]
pub fn force_on_path<K: Kernel>(
    path: &str,
    p: &mut Particles,
    list: &NeighbourList,
    domain: &Domain,
    physics: &Physics,
    ts: &TimestepParams,
) -> Option<Timesteps> {
    let path = match path {
        "scalar" => PairPath::Scalar,
        "avx2" => PairPath::Avx2,
        "avx512" => PairPath::Avx512,
        _ => return None,
    };
    path.available()
        .then(|| force_with::<K>(p, list, domain, physics, ts, path))
}

/// [`force`] with the pair sums of `path` where the scene's terms allow a vector path (the
/// scalar sums elsewhere; the tests compare the paths bit for bit). `path` must be available.
fn force_with<K: Kernel>(
    p: &mut Particles,
    list: &NeighbourList,
    domain: &Domain,
    physics: &Physics,
    ts: &TimestepParams,
    path: PairPath,
) -> Timesteps {
    let n = p.len();
    let mhd = physics.mhd.as_ref();
    let cleaning = mhd.and_then(|m| m.cleaning.clone());
    let resist = mhd
        .map(|m| m.resistivity.clone())
        .unwrap_or(Resistivity::None);
    let borve = mhd.map(|m| m.borve).unwrap_or(false);
    let tp13_max = match resist {
        Resistivity::TriccoPrice2013 { alpha_max }
        | Resistivity::TriccoPrice2013Averaged { alpha_max } => Some(alpha_max),
        _ => None,
    };
    let (visc_on, alpha_const, beta) = match physics.viscosity {
        Viscosity::None => (false, 0.0, 0.0),
        Viscosity::Constant { alpha, beta } => (true, alpha, beta),
        Viscosity::CullenDehnen { beta, .. } => (true, 0.0, beta),
    };
    let energy = p.thermal.is_some();
    let alpha_u = physics.conductivity.unwrap_or(0.0);
    let cond_on = energy && alpha_u > 0.0;
    let nonideal = mhd.and_then(|m| m.nonideal.as_ref());
    let (ni_use, ni_c) = match nonideal {
        Some(ni) => {
            let t = ni.terms();
            let split = ni.split();
            (
                [t.ohm && !split, t.hall, t.ambi && !split],
                (ni.c_diff, ni.c_hall),
            )
        }
        None => ([false; 3], (0.0, 0.0)),
    };
    let ni_on = ni_use.iter().any(|&u| u);
    let ni_all = nonideal.map(|ni| ni.terms());

    let pre: Vec<Pre> = (0..n)
        .into_par_iter()
        .map(|i| {
            let rho = p.rho[i];
            let rho2inv = 1.0 / (rho * rho);
            let (b, b2) = match p.mhd.as_ref() {
                Some(m) => (m.b[i], norm2(m.b[i])),
                None => ([0.0; 3], 0.0),
            };
            let cs = p.cs[i];
            let vw = (cs * cs + b2 / rho).sqrt();
            let psi = match (&cleaning, p.mhd.as_ref().and_then(|m| m.cleaning.as_ref())) {
                (Some(c), Some(cl)) => cleaning_speed(c.overcleanfac, cs, b2, rho) * cl.psi[i],
                _ => 0.0,
            };
            let (res_alpha, res_v) = match (tp13_max, p.mhd.as_ref()) {
                (Some(amax), Some(m)) => (tp13_alpha(p.h[i], m.gradb[i], b2, amax), vw),
                _ => (0.0, 0.0),
            };
            let (d, q_ni, dt_ni) = match (ni_all, p.mhd.as_ref()) {
                (Some(all), Some(m)) => {
                    let eta = m.eta[i];
                    let j = m.curlb[i];
                    let d = if ni_on {
                        d_vector(eta, j, b, ni_use)
                    } else {
                        [0.0; 3]
                    };
                    let q = heating(eta, j, b, rho, ni_use[0], ni_use[2]);
                    // All named terms' limits; the split ones only feed `diffusion`.
                    let mut e = eta;
                    if !all.ohm {
                        e[0] = 0.0;
                    }
                    if !all.hall {
                        e[1] = 0.0;
                    }
                    if !all.ambi {
                        e[2] = 0.0;
                    }
                    (d, q, timesteps(e, p.h[i], ni_c.0, ni_c.1))
                }
                _ => ([0.0; 3], 0.0, [f64::INFINITY; 3]),
            };
            Pre {
                x: p.x[i],
                v: p.v[i],
                b,
                m: p.m[i],
                hinv: 1.0 / p.h[i],
                fnorm: K::grad_norm(1.0 / p.h[i], 1.0 / p.omega[i]),
                rho,
                rho2inv,
                p: p.pressure[i],
                piso: (p.pressure[i] + 0.5 * b2) * rho2inv,
                vw,
                alpha: if p.alpha.is_empty() {
                    alpha_const
                } else {
                    p.alpha[i]
                },
                u: p.thermal.as_ref().map(|t| t.u[i]).unwrap_or(0.0),
                psi,
                res_alpha,
                res_v,
                d,
                q_ni,
                dt_ni,
            }
        })
        .collect();

    let has_mhd = p.mhd.is_some();
    let terms = PairTerms {
        visc_on,
        beta,
        energy,
        cond_on,
        alpha_u,
        has_mhd,
        resist: &resist,
        cleaning: cleaning.is_some(),
        ni_on,
    };
    assert!(path.available());
    let path = match path {
        _ if !avx2::supports::<K>(&terms) => PairPath::Scalar,
        // The 32-bit gather offsets of the eight-lane path.
        PairPath::Avx512 if n * std::mem::size_of::<Pre>() / 8 >= i32::MAX as usize => {
            PairPath::Avx2
        }
        p => p,
    };
    let grav = p.gravity.as_ref().map(|g| &g.accel[..]);
    // Inactive particles (block timesteps) keep their rates: only the active ones' pairs are summed.
    let out: Vec<Option<Out>> = (0..n)
        .into_par_iter()
        .with_max_len(FORCE_TASK)
        .map(|a| {
            if p.is_inactive(a) {
                return None;
            }
            let pa = pre[a];
            let nbrs = list.of(a);
            let Sums {
                mut acc,
                mut du,
                du_res,
                db,
                divb_sym,
                vsigmax,
            } = pair_sums_on::<K>(path, &pre, a, nbrs, domain, &terms);
            let h = 1.0 / pa.hinv;
            let mut dpsi = 0.0;
            let mut dtclean = f64::INFINITY;
            if has_mhd {
                let mm = p.mhd.as_ref().unwrap();
                if borve {
                    let f = borve_taper(pa.p, norm2(pa.b));
                    axpy(&mut acc, -f * divb_sym, pa.b);
                }
                if let (Some(c), Some(cl)) = (&cleaning, mm.cleaning.as_ref()) {
                    let ch = cleaning_speed(c.overcleanfac, p.cs[a], norm2(pa.b), pa.rho);
                    dpsi = dpsi_dt(ch, mm.divb[a], cl.psi[a], h, c.psidecayfac, p.divv[a]);
                    if ch > 0.0 {
                        dtclean = ts.c_cour * h / ch;
                    }
                }
            }
            if energy {
                du += du_res + pa.q_ni;
            }
            let vs = vsigmax.max(pa.vw);
            let dtc = if vs > 0.0 {
                ts.c_cour * h / vs
            } else {
                f64::INFINITY
            };
            // Self-gravity (stored by `gravity::stage` for this evaluation's active set): dt_f of
            // the total acceleration, the bins and the global step alike.
            let dtf = if let Some(g) = grav {
                acc = add(acc, g[a]);
                crate::gravity::force_timestep(p.h[a], acc, ts.c_force)
            } else {
                let amag = norm2(acc).sqrt();
                if amag > 0.0 {
                    ts.c_force * (h / amag).sqrt()
                } else {
                    f64::INFINITY
                }
            };
            Some(Out {
                a: acc,
                dudt: du,
                db,
                dpsi,
                dtc,
                dtf,
                dtclean,
                dt_ni: pa.dt_ni,
            })
        })
        .collect();

    let mut t = Timesteps::unlimited();
    let split = nonideal.is_some_and(|ni| ni.split());
    let own = p.dt_own.len() == n;
    for (i, o) in out.into_iter().enumerate() {
        let Some(o) = o else { continue };
        if own {
            // The particle's own step: the bins take it directly (Phantom's individual dt).
            let ni = if split {
                o.dt_ni[1]
            } else {
                o.dt_ni[0].min(o.dt_ni[1]).min(o.dt_ni[2])
            };
            p.dt_own[i] = o.dtc.min(o.dtf).min(o.dtclean).min(ni);
        }
        p.a[i] = o.a;
        if let Some(th) = p.thermal.as_mut() {
            th.dudt[i] = o.dudt;
        }
        if let Some(m) = p.mhd.as_mut() {
            m.db_rho_dt[i] = o.db;
            if let Some(c) = m.cleaning.as_mut() {
                c.dpsidt[i] = o.dpsi;
            }
        }
        t.courant = t.courant.min(o.dtc);
        t.force = t.force.min(o.dtf);
        t.cleaning = t.cleaning.min(o.dtclean);
        t.ohmic = t.ohmic.min(o.dt_ni[0]);
        t.hall = t.hall.min(o.dt_ni[1]);
        t.ambipolar = t.ambipolar.min(o.dt_ni[2]);
    }
    t.diffusion = t.ohmic.min(t.ambipolar);
    if split {
        t.ohmic = f64::INFINITY;
        t.ambipolar = f64::INFINITY;
    }
    t
}

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;

#[cfg(not(target_arch = "x86_64"))]
mod avx2 {
    pub(super) fn supports<K: crate::kernel::Kernel>(_: &super::PairTerms) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::CubicM4;

    /// A small deterministic generator (64-bit LCG, top 53 bits) for the test's records.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    /// 600 random records in a unit box periodic in x and y (open in z), h from 0.05 to 0.15 so
    /// that pairs fall inside q < 1, 1 ≤ q < 2 and beyond 2h on either side, approach and recede,
    /// cross the periodic edges, and list lengths are not multiples of 4; each list in a shuffled
    /// order. The AVX2 and AVX-512 sums equal the scalar sums bit for bit for every combination
    /// of the terms the vector paths cover (viscosity, energy, Price 2018 resistivity, cleaning,
    /// non-ideal D).
    #[test]
    fn vector_pair_sums_are_scalar_bit_for_bit() {
        let paths = vector_paths();
        if paths.is_empty() {
            eprintln!("no AVX2: nothing to compare");
            return;
        }
        let mut g = Lcg(12345);
        let n = 600;
        let domain = Domain {
            lo: [0.0; 3],
            hi: [1.0; 3],
            periodic: [true, true, false],
        };
        let pre: Vec<Pre> = (0..n)
            .map(|_| {
                let h = g.range(0.05, 0.15);
                let rho = g.range(0.5, 2.0);
                let p = g.range(0.1, 1.0);
                let b = [g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0)];
                let b2 = norm2(b);
                Pre {
                    x: [g.next(), g.next(), g.next()],
                    v: [g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0)],
                    b,
                    m: g.range(0.5, 1.5) / n as f64,
                    hinv: 1.0 / h,
                    fnorm: CubicM4::grad_norm(1.0 / h, 1.0 / g.range(0.8, 1.2)),
                    rho,
                    rho2inv: 1.0 / (rho * rho),
                    piso: (p + 0.5 * b2) / (rho * rho),
                    vw: g.range(0.1, 2.0),
                    alpha: g.range(0.0, 1.0),
                    psi: g.range(-0.1, 0.1),
                    d: [g.range(-0.1, 0.1), g.range(-0.1, 0.1), g.range(-0.1, 0.1)],
                    p,
                    ..Pre::default()
                }
            })
            .collect();
        let mut lists: Vec<Vec<u32>> = (0..n)
            .map(|a| {
                (0..n)
                    .filter(|&b| {
                        let r = norm2(domain.nearest(sub(pre[a].x, pre[b].x))).sqrt();
                        b != a && r < 2.0 / pre[a].hinv.min(pre[b].hinv)
                    })
                    .map(|b| b as u32)
                    .collect()
            })
            .collect();
        for l in lists.iter_mut() {
            for i in (1..l.len()).rev() {
                let j = (g.next() * (i + 1) as f64) as usize;
                l.swap(i, j.min(i));
            }
        }
        let lengths: Vec<usize> = lists.iter().map(|l| l.len()).collect();
        assert!(lengths.iter().any(|&l| l % 4 != 0) && lengths.iter().all(|&l| l > 4));
        let bits = |s: &Sums| {
            let mut v: Vec<u64> = s.acc.iter().chain(&s.db).map(|x| x.to_bits()).collect();
            v.extend([s.du, s.du_res, s.divb_sym, s.vsigmax].map(f64::to_bits));
            v
        };
        let mut combos = 0;
        for mask in 0..32u32 {
            let resist = if mask & 4 != 0 {
                Resistivity::Price2018 { alpha_b: 0.7 }
            } else {
                Resistivity::None
            };
            let t = PairTerms {
                visc_on: mask & 1 != 0,
                beta: 2.0,
                energy: mask & 2 != 0,
                cond_on: false,
                alpha_u: 0.0,
                has_mhd: true,
                resist: &resist,
                cleaning: mask & 8 != 0,
                ni_on: mask & 16 != 0,
            };
            assert!(avx2::supports::<CubicM4>(&t));
            for a in 0..n {
                let s = pair_sums::<CubicM4>(&pre, a, &lists[a], &domain, &t);
                for &path in &paths {
                    let v = pair_sums_on::<CubicM4>(path, &pre, a, &lists[a], &domain, &t);
                    assert_eq!(
                        bits(&s),
                        bits(&v),
                        "{path:?}, particle {a}, terms {mask:#07b}"
                    );
                }
            }
            combos += 1;
        }
        let pairs: usize = lengths.iter().sum();
        eprintln!("{combos} term sets x {pairs} pairs: {paths:?} = scalar bit for bit");
    }

    /// The vector paths this CPU can run.
    fn vector_paths() -> Vec<PairPath> {
        [PairPath::Avx2, PairPath::Avx512]
            .into_iter()
            .filter(|p| p.available())
            .collect()
    }

    /// The whole force evaluation with and without the vector pair sums, on a perturbed 10³ lattice
    /// in a periodic box (adiabatic, constant viscosity, Price 2018 resistivity, cleaning, Børve;
    /// random v, u, ψ and a field with random components): every rate and timestep the same bits,
    /// all particles active and with every third one active.
    #[test]
    fn force_with_and_without_simd_is_bit_for_bit() {
        use crate::config::{Cleaning, Mhd};
        use crate::kernel::KernelKind;
        use crate::setups::lattice::{lattice, Lattice};
        use crate::sph::eos::Eos;
        let paths = vector_paths();
        if paths.is_empty() {
            eprintln!("no AVX2: nothing to compare");
            return;
        }
        let ph = Physics {
            kernel: KernelKind::Cubic,
            hfact: None,
            tol_h: 1e-5,
            eos: Eos::Adiabatic { gamma: 5.0 / 3.0 },
            viscosity: Viscosity::Constant {
                alpha: 1.0,
                beta: 2.0,
            },
            conductivity: None,
            mhd: Some(Mhd {
                resistivity: Resistivity::Price2018 { alpha_b: 1.0 },
                cleaning: Some(Cleaning::default()),
                borve: true,
                ..Mhd::default()
            }),
            gravity: None,
            neighbours: Default::default(),
        };
        let ts = TimestepParams::default();
        let dom = Domain::periodic_box([0.0; 3], [1.0; 3]);
        let n = 10;
        let dx = 1.0 / n as f64;
        let x = lattice(Lattice::Cubic, &dom, n).unwrap();
        let np = x.len();
        let mut g = Lcg(777);
        let mut p = Particles::new(np, &ph);
        for i in 0..np {
            let jig = [g.range(-0.3, 0.3), g.range(-0.3, 0.3), g.range(-0.3, 0.3)];
            p.x[i] = dom.wrap(add(x[i], scale(jig, dx)));
            p.m[i] = 1.0 / np as f64;
            p.h[i] = ph.hfact() * dx;
            p.v[i] = [g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0)];
            p.thermal.as_mut().unwrap().u[i] = g.range(0.5, 1.5);
            p.mhd.as_mut().unwrap().cleaning.as_mut().unwrap().psi[i] = g.range(-0.1, 0.1);
        }
        let bs: Vec<Vec3> = (0..np)
            .map(|_| [g.range(-1.0, 1.0), g.range(-1.0, 1.0), g.range(-1.0, 1.0)])
            .collect();
        let xs = p.x.clone();
        p.set_b(ph.hfact(), |y| bs[xs.iter().position(|&z| z == y).unwrap()]);
        let info = crate::evaluate::derivs(&mut p, &dom, &ph, &ts).unwrap();
        let rates = |q: &Particles| {
            let m = q.mhd.as_ref().unwrap();
            let mut v: Vec<u64> =
                q.a.iter()
                    .chain(&m.db_rho_dt)
                    .flatten()
                    .map(|x| x.to_bits())
                    .collect();
            v.extend(q.thermal.as_ref().unwrap().dudt.iter().map(|x| x.to_bits()));
            v.extend(
                m.cleaning
                    .as_ref()
                    .unwrap()
                    .dpsidt
                    .iter()
                    .map(|x| x.to_bits()),
            );
            v.extend(q.dt_own.iter().map(|x| x.to_bits()));
            v
        };
        for every in [1, 3] {
            let mut base = p.clone();
            if every > 1 {
                base.inactive = (0..np).map(|i| i % every != 0).collect();
            }
            let mut p0 = base.clone();
            let t0 = force_with::<CubicM4>(&mut p0, &info.list, &dom, &ph, &ts, PairPath::Scalar);
            for &path in &paths {
                let mut p1 = base.clone();
                let t1 = force_with::<CubicM4>(&mut p1, &info.list, &dom, &ph, &ts, path);
                assert_eq!(format!("{t1:?}"), format!("{t0:?}"), "{path:?}");
                assert!(
                    rates(&p1) == rates(&p0),
                    "{path:?}: rates differ (every {every})"
                );
            }
        }
        eprintln!(
            "{np} particles, {} pairs: {paths:?} force = scalar force bit for bit",
            info.list.j.len()
        );
    }
}
