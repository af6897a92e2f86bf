//! Density loop (spec §2): the h–ρ Newton iteration with Ω, then — with every neighbour's converged
//! density — the difference-form gradients ∇·v, ∇×v, ∇·B, J = ∇×B, |∇B| and d(∇·v)/dt.
//!
//! Pass 1, per particle a (Price & Monaghan 2007, MNRAS 374 1347, eqs. 10–12 and Springel &
//! Hernquist 2002):
//!   ρ_a = Σ_b m_b W_ab(h_a) (self included),  ρ_a = m_a (h_fact/h_a)³,
//!   ∂ρ_a/∂h_a = −(C/h_a⁴) Σ_b m_b [3w + q w'],  Ω_a = 1 + (h_a/(3ρ_a)) ∂ρ_a/∂h_a,
//!   Newton on f(h) = ρ_sum(h) − m(h_fact/h)³: h ← h − f h/(3ρ_h Ω), clamped to [0.8h, 1.2h],
//!   converged when |Δh|/h < tol_h (Phantom `dens.F90`, spec §2).
//! Pass 2 (Phantom's second density pass, which it runs only for non-ideal MHD; we always do, so
//! J and ∇·B never see a neighbour's density from another iteration): with F_a = C w'(q_a)/h_a⁴,
//!   (∇·A)_a = −1/(Ω_a ρ_a) Σ_b m_b A_ab·r̂_ab F_a,  (∇×A)_a = 1/(Ω_a ρ_a) Σ_b m_b A_ab × r̂_ab F_a,
//!   (∂_j A^i)_a = −1/(Ω_a ρ_a) Σ_b m_b A_ab^i r̂^j F_a   (Price 2012, JCP 231 759, eqs. 79–81).
//! Pass 2 also records each particle's force neighbours (r < R max(h_a, h_b)).
//! Boundary particles (`fixed`) once `boundary_frozen` is set keep their h, ρ, Ω and gradients:
//! they only gather neighbours at their own h (Phantom's `set_boundaries_to_active`, spec §9.1(b)).
//! So do the particles outside a block-timestep evaluation's active set (`Particles::inactive`):
//! no Newton iteration and no gradient sums, only the gather that completes the active ones'
//! lists (pairs only the inactive side reaches).
use super::psi::Psi;
use crate::error::{Result, SpmhdError};
use crate::gravity::Softening;
use crate::kernel::Kernel;
use crate::neighbours::{concat_par, fill_par, Domain, NeighbourList, NeighbourSearch};
use crate::simd::SimdPath;
use crate::state::{DensitySkips, Particles};
use crate::vec3::*;
use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
mod avx512;

/// Maximum Newton iterations before the density loop gives up (Phantom: 100, spec §2).
pub const MAX_ITER: usize = 100;

/// Candidate radius of the h–ρ iteration over R h. The converged h of an active particle is
/// within a few per cent of its predicted start (the drift's h(1 + dt ∇·v/3)); 1.2 (the Newton
/// clamp) fetched 1.2³ = 1.73 times the neighbours and summed over all of them every iteration.
const RBUF: f64 = 1.05;

/// Summary of one density evaluation.
#[derive(Clone, Copy, Debug, Default)]
pub struct DensityStats {
    pub max_iterations: usize,
    pub rebuilds: usize,
    /// Newton iterations summed over the particles that iterated (the last search pass).
    pub iterations: usize,
    /// Particles that iterated (active, not frozen): `iterations / iterated` is the mean count.
    pub iterated: usize,
}

/// The candidates of one particle's search, in the search's order: particle j and r².
#[derive(Default)]
struct Candidates {
    j: Vec<u32>,
    r2: Vec<f64>,
}

impl Candidates {
    fn clear(&mut self) {
        self.j.clear();
        self.r2.clear();
    }
}

enum HOutcome {
    Done {
        h: f64,
        rho: f64,
        omega: f64,
        iters: usize,
        /// ζ at the converged h and ρ (only when asked for, and only for active particles).
        zeta: Option<f64>,
    },
    NeedReach(f64),
    Failed {
        h: f64,
        change: f64,
    },
}

/// Pass 1: iterate h and ρ for every particle. Returns each particle's gather neighbours
/// (j ≠ a with r < R h_a at the converged h) and iteration statistics.
pub fn density_h<K: Kernel, S: NeighbourSearch>(
    p: &mut Particles,
    domain: &Domain,
    hfact: f64,
    tol_h: f64,
) -> Result<(NeighbourList, DensityStats)> {
    density_h_zeta::<K, S>(p, domain, hfact, tol_h, None)
}

/// [`density_h`], and with `soft` (a scene with self-gravity, `p.gravity` allocated) also ζ of
/// every active particle from the same gather: ζ_a = −(h_a/3ρ_a)(1/h_a²) Σ_b m_b ψ(q_ab), the sum
/// over a itself and its gather row at the converged h and ρ (PM07 eq. 26,
/// [`crate::gravity::zeta`]), so ζ and Ω belong to one iteration. The sum runs in the row's order
/// with r = √r² and q = r/h_a as [`crate::gravity::stage::update_zeta`] does over the finished
/// list, so ζ is that function's bit for bit: r² is the search's own where it is |x_a − x_b|²
/// exactly ([`NeighbourSearch::EXACT_R2`] and a ball R h_a inside the box, so no periodic image is
/// involved), else the nearest image of x_a − x_b.
pub fn density_h_zeta<K: Kernel, S: NeighbourSearch>(
    p: &mut Particles,
    domain: &Domain,
    hfact: f64,
    tol_h: f64,
    soft: Option<&Softening>,
) -> Result<(NeighbourList, DensityStats)> {
    density_h_zeta_with::<K, S>(SimdPath::chosen(), p, domain, hfact, tol_h, soft)
}

/// [`density_h_zeta`] on the vector path `path` (the same bits on every path; an unavailable
/// path falls back to a narrower one).
pub fn density_h_zeta_with<K: Kernel, S: NeighbourSearch>(
    path: SimdPath,
    p: &mut Particles,
    domain: &Domain,
    hfact: f64,
    tol_h: f64,
    soft: Option<&Softening>,
) -> Result<(NeighbourList, DensityStats)> {
    let path = usable(path);
    let soft = soft.filter(|_| p.gravity.is_some());
    let psi0 = soft.map_or(0.0, |s| s.psi(0.0));
    let psi = soft.map(|s| Psi::on(s, path));
    let soft = psi.as_ref();
    let inner = InnerBox::new(domain);
    let mut stats = DensityStats::default();
    if let Some(i) =
        p.h.par_iter()
            .position_first(|&h| !(h > 0.0 && h.is_finite()))
    {
        return Err(SpmhdError::BadParticle {
            index: i,
            what: "h",
            value: p.h[i],
        });
    }
    let (hmin, hmax) =
        p.h.par_iter()
            .with_min_len(4096)
            .fold(
                || (f64::INFINITY, 0.0f64),
                |(lo, hi), &h| (lo.min(h), hi.max(h)),
            )
            .reduce(
                || (f64::INFINITY, 0.0f64),
                |(a, b), (c, d)| (a.min(c), b.max(d)),
            );
    // Reach of the cell list: R h_max with a 25 % margin for h growing in the iteration, but no
    // more than half the shortest periodic side (thin slabs), where the images would overlap.
    let half_min = (0..3)
        .filter(|&d| domain.periodic[d])
        .map(|d| 0.5 * domain.side(d))
        .fold(f64::INFINITY, f64::min);
    let mut reach = (K::RADIUS * hmax * 1.25).min(half_min.max(K::RADIUS * hmax));
    let cell = 0.5 * K::RADIUS * hmin * 1.25;
    let x = &p.x;
    let m = &p.m;
    let n = x.len();
    // Particles per rayon task: small, so that the active particles of a block step, which
    // cluster in index ranges (the dense core), spread over many tasks.
    const CHUNK: usize = 64;
    // A partial (block-timestep) evaluation: an inactive particle b's row needs only the active
    // particles within R h_b (the pairs that only b reaches, added to the active rows by
    // `gradients`; inactive rows are never read), found in a search over the active ones alone.
    let active: Vec<usize> = if p.inactive.is_empty() {
        Vec::new()
    } else {
        p.active_indices().collect()
    };
    let x_active: Vec<Vec3> = active.iter().map(|&a| x[a]).collect();
    let abox = (!x_active.is_empty()).then(|| ActiveBox::new(&x_active, domain));
    loop {
        let cl = S::build(x, domain, reach, cell)?;
        let near = if active.is_empty() {
            None
        } else {
            Some(S::build(&x_active, domain, reach, cell)?)
        };
        #[allow(clippy::type_complexity)]
        let res: Vec<(Vec<HOutcome>, Vec<u32>, Vec<u32>)> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            // One chunk per task (`force::FORCE_TASK` says why).
            .with_max_len(1)
            .map(|c| {
                let (lo, hi) = (c * CHUNK, ((c + 1) * CHUNK).min(n));
                let mut buf = Candidates::default();
                let mut zs = PsiScratch::default();
                let mut outs = Vec::with_capacity(hi - lo);
                let mut js = Vec::with_capacity((hi - lo) * 128);
                let mut counts = Vec::with_capacity(hi - lo);
                for a in lo..hi {
                    let mut o = if let (Some(near), true) = (near.as_ref(), p.is_inactive(a)) {
                        let r = K::RADIUS * p.h[a];
                        if r <= near.reach() && abox.as_ref().is_some_and(|b| b.far(x[a], r)) {
                            // No active particle within R h: the row is empty.
                            buf.clear();
                            HOutcome::Done {
                                h: p.h[a],
                                rho: p.rho[a],
                                omega: p.omega[a],
                                iters: 0,
                                zeta: None,
                            }
                        } else {
                            let o = gather_frozen::<K, S>(
                                a, p.h[a], p.rho[a], p.omega[a], x, near, &mut buf,
                            );
                            for e in buf.j.iter_mut() {
                                *e = active[*e as usize] as u32;
                            }
                            o
                        }
                    } else if p.skips_density(a) {
                        gather_frozen::<K, S>(a, p.h[a], p.rho[a], p.omega[a], x, &cl, &mut buf)
                    } else {
                        iterate_h::<K, S>(path, a, p.h[a], x, m, &cl, hfact, tol_h, &mut buf)
                    };
                    let before = js.len();
                    if let HOutcome::Done {
                        h,
                        rho,
                        ref mut zeta,
                        ..
                    } = o
                    {
                        let r2max = K::RADIUS * K::RADIUS * h * h;
                        match soft.filter(|_| !p.is_inactive(a)) {
                            None => {
                                for (&j, &r2) in buf.j.iter().zip(&buf.r2) {
                                    if r2 < r2max && j as usize != a {
                                        js.push(j);
                                    }
                                }
                            }
                            Some(sf) => {
                                let exact = S::EXACT_R2 && inner.holds(x[a], K::RADIUS * h);
                                let s = gather_psi(
                                    path,
                                    sf,
                                    a,
                                    h,
                                    m[a] * psi0,
                                    x,
                                    m,
                                    domain,
                                    &buf,
                                    r2max,
                                    exact,
                                    &mut js,
                                    &mut zs,
                                );
                                *zeta = Some(crate::gravity::zeta(h, rho, s));
                            }
                        }
                    }
                    counts.push((js.len() - before) as u32);
                    outs.push(o);
                }
                (outs, js, counts)
            })
            .collect();
        let mut need = 0.0f64;
        for (c, (outs, _, _)) in res.iter().enumerate() {
            for (k, o) in outs.iter().enumerate() {
                match *o {
                    HOutcome::NeedReach(r) => need = need.max(r),
                    HOutcome::Failed { h, change } => {
                        return Err(SpmhdError::DensityNotConverged {
                            index: c * CHUNK + k,
                            iterations: MAX_ITER,
                            h,
                            change,
                        })
                    }
                    HOutcome::Done { .. } => {}
                }
            }
        }
        if need > 0.0 {
            stats.rebuilds += 1;
            reach = need * 1.1;
            if stats.rebuilds > 20 {
                return Err(SpmhdError::DensityNotConverged {
                    index: 0,
                    iterations: MAX_ITER,
                    h: reach,
                    change: f64::NAN,
                });
            }
            continue;
        }
        let mut list = NeighbourList {
            start: Vec::with_capacity(n + 1),
            j: concat_par(&res.iter().map(|r| &r.1[..]).collect::<Vec<_>>()),
        };
        list.start.push(0);
        for (_, _, counts) in &res {
            for &cnt in counts {
                let last = *list.start.last().unwrap();
                list.start.push(last + cnt as usize);
            }
        }
        // h, ρ, Ω (and ζ) into the particle arrays, chunk by chunk in parallel.
        let zeta_chunks: Vec<Option<&mut [f64]>> = match p.gravity.as_mut() {
            Some(g) => g.zeta.chunks_mut(CHUNK).map(Some).collect(),
            None => (0..res.len()).map(|_| None).collect(),
        };
        let (max_iter, iters, iterated) =
            p.h.par_chunks_mut(CHUNK)
                .zip(p.rho.par_chunks_mut(CHUNK))
                .zip(p.omega.par_chunks_mut(CHUNK))
                .zip(zeta_chunks)
                .zip(res.par_iter())
                .with_max_len(4)
                .map(|((((hs, rhos), omegas), mut zs), (outs, _, _))| {
                    let mut st = (0, 0, 0);
                    for (k, o) in outs.iter().enumerate() {
                        if let HOutcome::Done {
                            h,
                            rho,
                            omega,
                            iters,
                            zeta,
                        } = *o
                        {
                            hs[k] = h;
                            rhos[k] = rho;
                            omegas[k] = omega;
                            if let (Some(z), Some(zs)) = (zeta, zs.as_mut()) {
                                zs[k] = z;
                            }
                            st.0 = st.0.max(iters);
                            if iters > 0 {
                                st.1 += iters;
                                st.2 += 1;
                            }
                        }
                    }
                    st
                })
                .reduce(|| (0, 0, 0), |a, b| (a.0.max(b.0), a.1 + b.1, a.2 + b.2));
        stats.max_iterations = stats.max_iterations.max(max_iter);
        stats.iterations += iters;
        stats.iterated += iterated;
        return Ok((list, stats));
    }
}

/// The bounding box of a partial evaluation's active particles: an inactive particle whose ball
/// R h misses it has no active particle within R h, so its gather is skipped (its row is empty
/// either way).
struct ActiveBox {
    centre: Vec3,
    half: Vec3,
    /// Box side on periodic axes (nearest image), None on open ones.
    period: [Option<f64>; 3],
    /// Slack against rounding in the distance: 10⁻⁹ of the coordinates' scale.
    eps: f64,
}

impl ActiveBox {
    fn new(x: &[Vec3], domain: &Domain) -> Self {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in x {
            for d in 0..3 {
                lo[d] = lo[d].min(p[d]);
                hi[d] = hi[d].max(p[d]);
            }
        }
        let mut scale = 0.0f64;
        let mut b = ActiveBox {
            centre: [0.0; 3],
            half: [0.0; 3],
            period: [None; 3],
            eps: 0.0,
        };
        for d in 0..3 {
            b.centre[d] = 0.5 * (lo[d] + hi[d]);
            b.half[d] = 0.5 * (hi[d] - lo[d]);
            if domain.periodic[d] {
                b.period[d] = Some(domain.side(d));
                scale = scale.max(domain.lo[d].abs().max(domain.hi[d].abs()));
            }
            scale = scale.max(lo[d].abs().max(hi[d].abs()));
        }
        b.eps = 1e-9 * scale;
        b
    }

    /// The ball of radius r about p (nearest image on periodic axes) misses the box, by more
    /// than the rounding slack.
    #[inline]
    fn far(&self, p: Vec3, r: f64) -> bool {
        let mut d2 = 0.0;
        for d in 0..3 {
            let mut t = (p[d] - self.centre[d]).abs();
            if let Some(l) = self.period[d] {
                t = t.rem_euclid(l);
                t = t.min(l - t);
            }
            let g = t - self.half[d] - self.eps;
            if g > 0.0 {
                d2 += g * g;
            }
        }
        d2 > r * r
    }
}

/// The periodic box less a slack: a ball R h about p inside it on every periodic axis has no
/// neighbour through a periodic image, so the search's q − x_b (its query point unshifted) is
/// x_a − x_b, the nearest image, exactly.
struct InnerBox {
    lo: Vec3,
    hi: Vec3,
    periodic: [bool; 3],
    /// 10⁻⁹ of the box coordinates' scale, far above the rounding of x ± r.
    eps: f64,
}

impl InnerBox {
    fn new(domain: &Domain) -> Self {
        let scale = (0..3)
            .filter(|&d| domain.periodic[d])
            .map(|d| domain.lo[d].abs().max(domain.hi[d].abs()))
            .fold(0.0f64, f64::max);
        InnerBox {
            lo: domain.lo,
            hi: domain.hi,
            periodic: domain.periodic,
            eps: 1e-9 * scale,
        }
    }

    #[inline]
    fn holds(&self, p: Vec3, r: f64) -> bool {
        let r = r * (1.0 + 1e-9) + self.eps;
        (0..3).all(|d| !self.periodic[d] || (p[d] - r > self.lo[d] && p[d] + r < self.hi[d]))
    }
}

/// The gather row's q = r/h and m_b of [`gather_psi`] (reused over a task's particles).
#[derive(Default)]
struct PsiScratch {
    q: Vec<f64>,
    m: Vec<f64>,
}

/// Append the gather row of a (candidates with r² < `r2max`, j ≠ a, in order) to `js` and return
/// `self_term` + Σ_b m_b ψ(r_ab/h) over it, r = √r² from the search if `exact`, else from the
/// nearest image: the sum of [`crate::gravity::stage::update_zeta`], term by term and in its
/// order (ψ of the whole row first, four or eight per instruction, then the sum). On the AVX-512
/// path an `exact` row is filtered by [`avx512::filter_exact`] (the same j, q and m_b).
#[allow(clippy::too_many_arguments)]
#[inline]
fn gather_psi(
    path: SimdPath,
    psi: &Psi,
    a: usize,
    h: f64,
    self_term: f64,
    x: &[Vec3],
    m: &[f64],
    domain: &Domain,
    buf: &Candidates,
    r2max: f64,
    exact: bool,
    js: &mut Vec<u32>,
    zs: &mut PsiScratch,
) -> f64 {
    let hi = 1.0 / h;
    zs.q.clear();
    zs.m.clear();
    #[cfg(target_arch = "x86_64")]
    if exact && path == SimdPath::Avx512 {
        // SAFETY: AVX-512 F/VL/DQ checked by `usable`; the candidates index m.
        unsafe { avx512::filter_exact(a, hi, r2max, m, &buf.j, &buf.r2, js, &mut zs.q, &mut zs.m) };
        psi.fill(&mut zs.q);
        let mut s = self_term;
        for (&mb, &ps) in zs.m.iter().zip(&zs.q) {
            s += mb * ps;
        }
        return s;
    }
    let xa = x[a];
    for (&j, &r2) in buf.j.iter().zip(&buf.r2) {
        if r2 < r2max && j as usize != a {
            js.push(j);
            let r = if exact {
                r2.sqrt()
            } else {
                norm2(domain.nearest(sub(xa, x[j as usize]))).sqrt()
            };
            zs.q.push(r * hi);
            zs.m.push(m[j as usize]);
        }
    }
    psi.fill(&mut zs.q);
    let mut s = self_term;
    for (&mb, &ps) in zs.m.iter().zip(&zs.q) {
        s += mb * ps;
    }
    s
}

/// A frozen boundary particle: no iteration, its stored h, ρ, Ω; only the candidates within R h
/// for the neighbour list.
fn gather_frozen<K: Kernel, S: NeighbourSearch>(
    a: usize,
    h: f64,
    rho: f64,
    omega: f64,
    x: &[Vec3],
    cl: &S,
    buf: &mut Candidates,
) -> HOutcome {
    if K::RADIUS * h > cl.reach() {
        return HOutcome::NeedReach(1.2 * K::RADIUS * h);
    }
    buf.clear();
    cl.collect_within(x[a], K::RADIUS * h, &mut buf.j, &mut buf.r2);
    HOutcome::Done {
        h,
        rho,
        omega,
        iters: 0,
        zeta: None,
    }
}

#[allow(clippy::too_many_arguments)]
#[inline]
fn iterate_h<K: Kernel, S: NeighbourSearch>(
    path: SimdPath,
    a: usize,
    h0: f64,
    x: &[Vec3],
    m: &[f64],
    cl: &S,
    hfact: f64,
    tol_h: f64,
    buf: &mut Candidates,
) -> HOutcome {
    let xa = x[a];
    let ma = m[a];
    let mut h = h0;
    // Candidates within a buffer radius RBUF · R h, searched again if h outgrows it. The sums
    // read only the candidates within R h, in the search's fixed order, so the buffer decides the
    // cost, never the result.
    let mut rbuf = 0.0;
    let mut change = f64::INFINITY;
    for it in 1..=MAX_ITER {
        if K::RADIUS * h > rbuf {
            rbuf = RBUF * K::RADIUS * h;
            if rbuf > cl.reach() {
                if K::RADIUS * h > cl.reach() {
                    return HOutcome::NeedReach(rbuf);
                }
                rbuf = cl.reach();
            }
            buf.clear();
            cl.collect_within(xa, rbuf, &mut buf.j, &mut buf.r2);
        }
        let hi = 1.0 / h;
        let hi2 = hi * hi;
        let r2max = K::RADIUS * K::RADIUS * h * h;
        let (sum_w, sum_dwdh) = newton_sums::<K>(path, buf, m, hi2, r2max);
        let c = K::CNORM * hi2 * hi;
        let rho_sum = c * sum_w;
        let drhodh = -c * hi * sum_dwdh;
        let rho_h = ma * (hfact * hi).powi(3);
        let omega_raw = 1.0 + h / (3.0 * rho_h) * drhodh;
        // Ω ≤ 0 (ρ_sum rising faster than ρ(h) with h, e.g. a medium particle just outside the
        // dense sphere of the sphere-in-box): Phantom takes |Ω + ε| in the Newton step
        // (`dens.F90:1425-1431`, spec collapse.md §1.4); growing h instead ran away there.
        let omega = if omega_raw > 0.0 {
            omega_raw
        } else {
            (omega_raw + f64::EPSILON).abs().max(f64::EPSILON)
        };
        let f = rho_sum - rho_h;
        let mut hnew = h - f * h / (3.0 * rho_h * omega);
        hnew = hnew.clamp(0.8 * h, 1.2 * h);
        change = (hnew - h).abs() / h;
        if change < tol_h {
            // Report ρ and Ω at the converged h (one more sum would change them at O(tol_h)).
            return HOutcome::Done {
                h,
                rho: rho_h,
                omega,
                iters: it,
                zeta: None,
            };
        }
        h = hnew;
    }
    HOutcome::Failed { h, change }
}

/// Neighbours per block of [`newton_sums`].
const NEWTON_BLOCK: usize = 32;

/// Σ_b m_b w(q_ab) and Σ_b m_b (3w + q w′) over the candidates with r² < `r2max`, q = √(r² /h²).
/// Per block of candidates the terms first (a loop without a carried dependence, which the
/// AVX2 build may run several candidates per instruction; a candidate outside R h gives +0),
/// then the two sums in the candidates' order. A +0 term leaves a sum unchanged (neither sum
/// can be −0: they start at +0 and no term is −0), so the sums are those of one loop that
/// skips the outside candidates, bit for bit (no fused multiply-add is formed). `path`: the cubic
/// kernel's AVX2 or AVX-512 intrinsics ([`avx512::newton_sums_cubic`]), the same sums.
#[inline]
fn newton_sums<K: Kernel>(
    path: SimdPath,
    buf: &Candidates,
    m: &[f64],
    hi2: f64,
    r2max: f64,
) -> (f64, f64) {
    #[cfg(target_arch = "x86_64")]
    if path == SimdPath::Avx512 && K::NAME == crate::kernel::CubicM4::NAME {
        // SAFETY: AVX-512 F/VL/DQ checked by `usable`; the candidates index m.
        return unsafe { avx512::newton_sums_cubic(&buf.j, &buf.r2, m, hi2, r2max) };
    }
    #[cfg(target_arch = "x86_64")]
    if path.avx2() {
        // SAFETY: AVX2 is available.
        return unsafe { newton_sums_avx2::<K>(buf, m, hi2, r2max) };
    }
    newton_sums_body::<K>(buf, m, hi2, r2max)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn newton_sums_avx2<K: Kernel>(
    buf: &Candidates,
    m: &[f64],
    hi2: f64,
    r2max: f64,
) -> (f64, f64) {
    if K::NAME == crate::kernel::CubicM4::NAME {
        // SAFETY: AVX2 is enabled here.
        return unsafe { newton_sums_cubic_avx2(buf, m, hi2, r2max) };
    }
    newton_sums_body::<K>(buf, m, hi2, r2max)
}

/// [`newton_sums_body`] for the cubic M4 in AVX2 intrinsics, four candidates per instruction:
/// each lane evaluates both pieces of `CubicM4::w_dw` with its operations in its order and
/// selects by q < 1; the terms of candidates outside R h are +0; the sums then run lane by lane
/// in the candidates' order, so the result is the scalar loop's bit for bit.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn newton_sums_cubic_avx2(buf: &Candidates, m: &[f64], hi2: f64, r2max: f64) -> (f64, f64) {
    use std::arch::x86_64::*;
    debug_assert!(m.len() < i32::MAX as usize);
    let n = buf.r2.len();
    let n4 = n / 4 * 4;
    let set = |v: f64| _mm256_set1_pd(v);
    let (vhi2, vlim) = (set(hi2), set(r2max));
    let (mut sum_w, mut sum_dwdh) = (0.0, 0.0);
    let (mut ws, mut ds) = ([0.0f64; 4], [0.0f64; 4]);
    let mut k = 0;
    while k < n4 {
        // SAFETY: k + 4 ≤ n = len of r2 and j; every j indexes m.
        unsafe {
            let r2 = _mm256_loadu_pd(buf.r2.as_ptr().add(k));
            let q = _mm256_sqrt_pd(_mm256_mul_pd(r2, vhi2));
            // q < 1: w = 1 − 1.5 q q + 0.75 q q q, w′ = q (2.25 q − 3).
            let w_in = _mm256_add_pd(
                _mm256_sub_pd(set(1.0), _mm256_mul_pd(_mm256_mul_pd(set(1.5), q), q)),
                _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(set(0.75), q), q), q),
            );
            let dw_in = _mm256_mul_pd(q, _mm256_sub_pd(_mm256_mul_pd(set(2.25), q), set(3.0)));
            // 1 ≤ q: t = 2 − q, w = 0.25 t t t, w′ = −0.75 t t.
            let t = _mm256_sub_pd(set(2.0), q);
            let w_out = _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(set(0.25), t), t), t);
            let dw_out = _mm256_mul_pd(_mm256_mul_pd(set(-0.75), t), t);
            let lt1 = _mm256_cmp_pd::<_CMP_LT_OQ>(q, set(1.0));
            let w = _mm256_blendv_pd(w_out, w_in, lt1);
            let dw = _mm256_blendv_pd(dw_out, dw_in, lt1);
            let idx = _mm_loadu_si128(buf.j.as_ptr().add(k) as *const __m128i);
            let mj = _mm256_i32gather_pd::<8>(m.as_ptr(), idx);
            let inside = _mm256_cmp_pd::<_CMP_LT_OQ>(r2, vlim);
            let tw = _mm256_and_pd(_mm256_mul_pd(mj, w), inside);
            let td = _mm256_and_pd(
                _mm256_mul_pd(
                    mj,
                    _mm256_add_pd(_mm256_mul_pd(set(3.0), w), _mm256_mul_pd(q, dw)),
                ),
                inside,
            );
            _mm256_storeu_pd(ws.as_mut_ptr(), tw);
            _mm256_storeu_pd(ds.as_mut_ptr(), td);
        }
        for l in 0..4 {
            sum_w += ws[l];
            sum_dwdh += ds[l];
        }
        k += 4;
    }
    for (&j, &r2) in buf.j[n4..].iter().zip(&buf.r2[n4..]) {
        if r2 < r2max {
            let q = (r2 * hi2).sqrt();
            let (w, dw) = crate::kernel::CubicM4::w_dw(q);
            let mj = m[j as usize];
            sum_w += mj * w;
            sum_dwdh += mj * (3.0 * w + q * dw);
        }
    }
    (sum_w, sum_dwdh)
}

#[inline(always)]
fn newton_sums_body<K: Kernel>(buf: &Candidates, m: &[f64], hi2: f64, r2max: f64) -> (f64, f64) {
    let mut ws = [0.0f64; NEWTON_BLOCK];
    let mut ds = [0.0f64; NEWTON_BLOCK];
    let (mut sum_w, mut sum_dwdh) = (0.0, 0.0);
    for (bj, br2) in buf.j.chunks(NEWTON_BLOCK).zip(buf.r2.chunks(NEWTON_BLOCK)) {
        let nb = bj.len();
        for k in 0..nb {
            let r2 = br2[k];
            let q = (r2 * hi2).sqrt();
            let (w, dw) = K::w_dw(q);
            let mj = m[bj[k] as usize];
            let inside = r2 < r2max;
            ws[k] = if inside { mj * w } else { 0.0 };
            ds[k] = if inside { mj * (3.0 * w + q * dw) } else { 0.0 };
        }
        for k in 0..nb {
            sum_w += ws[k];
            sum_dwdh += ds[k];
        }
    }
    (sum_w, sum_dwdh)
}

/// `path` if the CPU has it, else the widest narrower one it has.
fn usable(path: SimdPath) -> SimdPath {
    [path, SimdPath::Avx2, SimdPath::Scalar]
        .into_iter()
        .find(|q| *q <= path && q.available())
        .unwrap_or(SimdPath::Scalar)
}

/// B = ρ (B/ρ) with the converged density (spec §2).
pub fn recover_b(p: &mut Particles) {
    if let Some(mhd) = p.mhd.as_mut() {
        mhd.b
            .par_iter_mut()
            .zip(mhd.b_rho.par_iter())
            .zip(p.rho.par_iter())
            .for_each(|((b, br), &rho)| *b = scale(*br, rho));
    }
}

/// The arrays pass 2 reads per pair.
struct PairInput<'a> {
    x: &'a [Vec3],
    v: &'a [Vec3],
    m: &'a [f64],
    h: &'a [f64],
    acc: &'a [Vec3],
    b: Option<&'a Vec<Vec3>>,
    domain: &'a Domain,
    need_ddivv: bool,
}

/// Σ_b m_b F_a/r (A_a − A_b)^i dx^k of pass 2 for A = v, B, and Σ_b m_b F_a/r (a_a − a_b)·dx.
#[derive(Default)]
struct PairSums {
    dv: [[f64; 3]; 3],
    diva: f64,
    db: [[f64; 3]; 3],
}

/// Neighbours per block of [`pair_sums`].
const PAIR_BLOCK: usize = 32;

/// Pass 2's sums of active particle a over its gather row, and the pairs (j, a) that only j
/// reaches (r ≥ R h_j) appended to `extra`. Per block of neighbours: the separations, then
/// w = m_b F(r)/r with r = √r² for the block (a loop without a carried dependence, which the
/// AVX2 build may run several pairs per instruction), then the sums in the row's order. Every
/// pair's operations and the order of every sum are those of one loop over the row, so the
/// result is the same bit for bit with or without AVX2 (no fused multiply-add is formed). With
/// `recs` (the AVX-512 path, cubic kernel) the sums of [`avx512::pair_sums_cubic`], the same bits.
#[allow(clippy::too_many_arguments)]
#[inline]
fn pair_sums<K: Kernel>(
    path: SimdPath,
    #[cfg(target_arch = "x86_64")] recs: Option<&[avx512::Rec]>,
    #[cfg(not(target_arch = "x86_64"))] _recs: Option<&[()]>,
    inp: &PairInput,
    a: usize,
    row: &[u32],
    hia: f64,
    fnorm: f64,
    extra: &mut Vec<(u32, u32)>,
) -> PairSums {
    #[cfg(target_arch = "x86_64")]
    if let Some(recs) = recs.filter(|_| K::NAME == crate::kernel::CubicM4::NAME) {
        // SAFETY: AVX-512 F/VL/DQ checked by `usable` (the records exist only on that path);
        // `recs` packs every particle of `inp`.
        return unsafe { avx512::pair_sums_cubic(recs, inp, a, row, hia, fnorm, extra) };
    }
    #[cfg(target_arch = "x86_64")]
    if path.avx2() {
        // SAFETY: AVX2 is available.
        return unsafe { pair_sums_avx2::<K>(inp, a, row, hia, fnorm, extra) };
    }
    pair_sums_body::<K>(inp, a, row, hia, fnorm, extra)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn pair_sums_avx2<K: Kernel>(
    inp: &PairInput,
    a: usize,
    row: &[u32],
    hia: f64,
    fnorm: f64,
    extra: &mut Vec<(u32, u32)>,
) -> PairSums {
    pair_sums_body::<K>(inp, a, row, hia, fnorm, extra)
}

#[inline(always)]
fn pair_sums_body<K: Kernel>(
    inp: &PairInput,
    a: usize,
    row: &[u32],
    hia: f64,
    fnorm: f64,
    extra: &mut Vec<(u32, u32)>,
) -> PairSums {
    let (x, v, m, h, acc) = (inp.x, inp.v, inp.m, inp.h, inp.acc);
    let xa = x[a];
    let (va, aa) = (v[a], acc[a]);
    let ba = inp.b.map(|bb| bb[a]).unwrap_or([0.0; 3]);
    let mut s = PairSums::default();
    let mut dxs = [[0.0f64; 3]; PAIR_BLOCK];
    let mut r2s = [0.0f64; PAIR_BLOCK];
    let mut ws = [0.0f64; PAIR_BLOCK];
    for blk in row.chunks(PAIR_BLOCK) {
        let nb = blk.len();
        for (k, &jj) in blk.iter().enumerate() {
            let j = jj as usize;
            let dx = inp.domain.nearest(sub(xa, x[j]));
            let r2 = norm2(dx);
            dxs[k] = dx;
            r2s[k] = r2;
            if r2 >= K::RADIUS * K::RADIUS * h[j] * h[j] {
                extra.push((jj, a as u32));
            }
        }
        for k in 0..nb {
            let r = r2s[k].sqrt();
            let f = K::grad(r, hia, fnorm);
            ws[k] = m[blk[k] as usize] * f / r; // m_b F / r, multiplies dx (= r r̂)
        }
        for (k, &jj) in blk.iter().enumerate() {
            let j = jj as usize;
            let w = ws[k];
            let dx = dxs[k];
            let vab = sub(va, v[j]);
            for i in 0..3 {
                for kk in 0..3 {
                    s.dv[i][kk] += w * vab[i] * dx[kk];
                }
            }
            if inp.need_ddivv {
                s.diva += w * dot(sub(aa, acc[j]), dx);
            }
            if let Some(bb) = inp.b {
                let bab = sub(ba, bb[j]);
                for i in 0..3 {
                    for kk in 0..3 {
                        s.db[i][kk] += w * bab[i] * dx[kk];
                    }
                }
            }
        }
    }
    s
}

struct Grad {
    divv: f64,
    curlv: Vec3,
    ddivvdt: f64,
    divb: f64,
    curlb: Vec3,
    gradb: f64,
}

/// Pass 2: gradients with converged densities and the force neighbour list. Each particle gathers
/// j with r < R h_a; pairs that only the other side sees (R h_a ≤ r < R h_j) are added to a's list
/// afterwards, so the list is {j : r < R max(h_a, h_j)} without scanning R h_max around everyone.
/// `need_ddivv`: compute d(∇·v)/dt for the Cullen–Dehnen switch from the stored accelerations,
/// d(∇·v)/dt = ∇·a − Σ_ij ∂_i v^j ∂_j v^i (Cullen & Dehnen 2010, MNRAS 408 669, eq. 10; without
/// their linear-exactness correction matrix).
pub fn gradients<K: Kernel>(
    p: &mut Particles,
    gather: &NeighbourList,
    domain: &Domain,
    need_ddivv: bool,
) -> NeighbourList {
    gradients_with::<K>(SimdPath::chosen(), p, gather, domain, need_ddivv)
}

/// The packed records of the AVX-512 pair sums, kept between evaluations (no allocation and no
/// page faults per call); a caller that finds it in use packs into its own.
#[cfg(target_arch = "x86_64")]
static PACKED: std::sync::Mutex<Vec<avx512::Rec>> = std::sync::Mutex::new(Vec::new());

/// [`gradients`] on the vector path `path` (the same bits on every path).
pub fn gradients_with<K: Kernel>(
    path: SimdPath,
    p: &mut Particles,
    gather: &NeighbourList,
    domain: &Domain,
    need_ddivv: bool,
) -> NeighbourList {
    let path = usable(path);
    let n = p.len();
    let (x, v, m, h, rho, omega, acc) = (&p.x, &p.v, &p.m, &p.h, &p.rho, &p.omega, &p.a);
    let (b, want_gradb) = match p.mhd.as_ref() {
        Some(mm) => (Some(&mm.b), !mm.gradb.is_empty()),
        None => (None, false),
    };
    // The AVX-512 sums read packed records of every particle: O(N) to build, so only where the
    // active pairs outweigh it (a partial evaluation with few active particles takes AVX2).
    let eight = path == SimdPath::Avx512
        && K::NAME == crate::kernel::CubicM4::NAME
        && (p.inactive.is_empty() || 8 * p.active_indices().count() >= n);
    #[cfg(target_arch = "x86_64")]
    let mut own = Vec::new();
    #[cfg(target_arch = "x86_64")]
    let mut guard = eight.then(|| PACKED.try_lock().ok()).flatten();
    #[cfg(target_arch = "x86_64")]
    let recs: Option<&[avx512::Rec]> = if eight {
        let inp = PairInput {
            x,
            v,
            m,
            h,
            acc,
            b,
            domain,
            need_ddivv,
        };
        let buf = match guard.as_mut() {
            Some(g) => &mut **g,
            None => &mut own,
        };
        avx512::pack(&inp, buf);
        Some(&buf[..])
    } else {
        None
    };
    #[cfg(not(target_arch = "x86_64"))]
    let recs: Option<&[()]> = None;
    // Particles per rayon task (small for the block steps' clustered active sets, as above).
    const CHUNK: usize = 128;
    #[allow(clippy::type_complexity)]
    let chunks: Vec<(Vec<u32>, Vec<u32>, Vec<Grad>, Vec<(u32, u32)>)> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        // One chunk per task (`force::FORCE_TASK` says why).
        .with_max_len(1)
        .map(|c| {
            let lo = c * CHUNK;
            let hi = (lo + CHUNK).min(n);
            let mut js = Vec::with_capacity((hi - lo) * 120);
            let mut counts = Vec::with_capacity(hi - lo);
            let mut grads = Vec::with_capacity(hi - lo);
            let mut extra = Vec::new();
            for a in lo..hi {
                let before = js.len();
                let ha = h[a];
                let hia = 1.0 / ha;
                // Bare ∇W (Ω enters through the −1/(Ω ρ) normalisation below).
                let fnorm = K::grad_norm(hia, 1.0);
                let xa = x[a];
                // An inactive (or frozen) particle only contributes its list; its sums are kept.
                let row = gather.of(a);
                js.extend_from_slice(row);
                let s = if p.skips_density(a) {
                    for &jj in row {
                        let j = jj as usize;
                        let r2 = norm2(domain.nearest(sub(xa, x[j])));
                        if r2 >= K::RADIUS * K::RADIUS * h[j] * h[j] {
                            extra.push((jj, a as u32));
                        }
                    }
                    PairSums::default()
                } else {
                    let inp = PairInput {
                        x,
                        v,
                        m,
                        h,
                        acc,
                        b,
                        domain,
                        need_ddivv,
                    };
                    pair_sums::<K>(path, recs, &inp, a, row, hia, fnorm, &mut extra)
                };
                let (dv, diva, db) = (s.dv, s.diva, s.db);
                let norm = -1.0 / (omega[a] * rho[a]);
                // ∂_k v^i = norm · dv[i][k]
                let gv = |i: usize, k: usize| norm * dv[i][k];
                let divv = gv(0, 0) + gv(1, 1) + gv(2, 2);
                let curlv = [
                    gv(2, 1) - gv(1, 2),
                    gv(0, 2) - gv(2, 0),
                    gv(1, 0) - gv(0, 1),
                ];
                let ddivvdt = if need_ddivv {
                    let mut tr = 0.0;
                    for i in 0..3 {
                        for k in 0..3 {
                            tr += gv(i, k) * gv(k, i);
                        }
                    }
                    norm * diva - tr
                } else {
                    0.0
                };
                let gb = |i: usize, k: usize| norm * db[i][k];
                let divb = gb(0, 0) + gb(1, 1) + gb(2, 2);
                let curlb = [
                    gb(2, 1) - gb(1, 2),
                    gb(0, 2) - gb(2, 0),
                    gb(1, 0) - gb(0, 1),
                ];
                let gradb = if want_gradb {
                    let mut s = 0.0;
                    for row in &db {
                        for &e in row {
                            s += e * e;
                        }
                    }
                    norm.abs() * s.sqrt()
                } else {
                    0.0
                };
                counts.push((js.len() - before) as u32);
                grads.push(Grad {
                    divv,
                    curlv,
                    ddivvdt,
                    divb,
                    curlb,
                    gradb,
                });
            }
            (js, counts, grads, extra)
        })
        .collect();
    // The pairs only the other side reaches, grouped by the row j that receives them: a
    // counting sort on j, stable, so each row gets its a's in increasing order (the chunks and
    // the rows within them were gathered in index order), as a sort of the (j, a) pairs would.
    let mut first = vec![0u32; n + 1];
    for c in &chunks {
        for &(j, _) in &c.3 {
            first[j as usize + 1] += 1;
        }
    }
    for j in 0..n {
        first[j + 1] += first[j];
    }
    let mut extra = vec![0u32; first[n] as usize];
    {
        let mut fill = first.clone();
        for c in &chunks {
            for &(j, a) in &c.3 {
                extra[fill[j as usize] as usize] = a;
                fill[j as usize] += 1;
            }
        }
    }
    // Row a: its own gather, then its one-sided pairs. The rows of each chunk are written into
    // their own part of the list, the chunks in parallel.
    let mut list = NeighbourList {
        start: Vec::with_capacity(n + 1),
        j: Vec::new(),
    };
    list.start.push(0);
    let mut a = 0;
    for (_, counts, _, _) in &chunks {
        for &cnt in counts {
            let last = *list.start.last().unwrap();
            list.start
                .push(last + cnt as usize + (first[a + 1] - first[a]) as usize);
            a += 1;
        }
    }
    let lens: Vec<usize> = (0..chunks.len())
        .map(|c| list.start[((c + 1) * CHUNK).min(n)] - list.start[c * CHUNK])
        .collect();
    list.j = fill_par(&lens, |c, out| {
        let (js, counts) = (&chunks[c].0, &chunks[c].1);
        let (mut off, mut w) = (0, 0);
        for (a, &cnt) in (c * CHUNK..).zip(counts) {
            let cnt = cnt as usize;
            for (d, &s) in out[w..w + cnt].iter_mut().zip(&js[off..off + cnt]) {
                d.write(s);
            }
            off += cnt;
            w += cnt;
            let (e0, e1) = (first[a] as usize, first[a + 1] as usize);
            for (d, &s) in out[w..w + e1 - e0].iter_mut().zip(&extra[e0..e1]) {
                d.write(s);
            }
            w += e1 - e0;
        }
        w
    });
    // The sums into the particle arrays, chunk by chunk in parallel; a skipped particle (inactive
    // or frozen) keeps its own.
    let kept = DensitySkips::of(&p.fixed, p.boundary_frozen, &p.inactive);
    let grads: Vec<&[Grad]> = chunks.iter().map(|c| &c.2[..]).collect();
    scatter(&mut p.divv, &grads, CHUNK, kept, |g| g.divv);
    scatter(&mut p.curlv, &grads, CHUNK, kept, |g| g.curlv);
    if need_ddivv {
        scatter(&mut p.ddivvdt, &grads, CHUNK, kept, |g| g.ddivvdt);
    }
    if let Some(mm) = p.mhd.as_mut() {
        scatter(&mut mm.divb, &grads, CHUNK, kept, |g| g.divb);
        scatter(&mut mm.curlb, &grads, CHUNK, kept, |g| g.curlb);
        if want_gradb {
            scatter(&mut mm.gradb, &grads, CHUNK, kept, |g| g.gradb);
        }
    }
    list
}

/// `dst[a] = f(sums[a])` for every particle a that `kept` does not skip, with the sums in chunks
/// of `chunk` particles, in parallel over the chunks.
fn scatter<S: Sync, T: Send>(
    dst: &mut [T],
    sums: &[&[S]],
    chunk: usize,
    kept: DensitySkips,
    f: impl Fn(&S) -> T + Sync,
) {
    dst.par_chunks_mut(chunk)
        .zip(sums.par_iter())
        .enumerate()
        .with_max_len(4)
        .for_each(|(c, (d, s))| {
            for (k, (d, s)) in d.iter_mut().zip(s.iter()).enumerate() {
                if !kept.skips(c * chunk + k) {
                    *d = f(s);
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::CubicM4;
    use crate::neighbours::CellList;

    use crate::gravity::problems::uniform;

    /// Particles for the ζ test: half uniform in the box, half in a clump about `c` (which may
    /// straddle a periodic face), masses varying by 2×, h near its converged value.
    fn zeta_cloud(domain: &Domain, c: Vec3, n: usize, seed: &mut u64) -> Particles {
        use crate::state::Storage;
        let mut p = Particles::new(
            n,
            Storage {
                gravity: true,
                ..Default::default()
            },
        );
        for i in 0..n {
            let u = [uniform(seed), uniform(seed), uniform(seed)];
            p.x[i] = std::array::from_fn(|d| {
                let l = domain.side(d);
                let t = if i % 2 == 0 {
                    domain.lo[d] + u[d] * l
                } else {
                    c[d] + 0.15 * l * (u[d] - 0.5)
                };
                if domain.periodic[d] {
                    domain.wrap([t; 3])[d]
                } else {
                    t
                }
            });
            p.m[i] = (0.5 + 0.5 * uniform(seed)) / n as f64;
            p.h[i] = if i % 2 == 0 { 0.08 } else { 0.03 } * (0.9 + 0.2 * uniform(seed));
        }
        p
    }

    /// The paths this CPU can run.
    fn paths() -> Vec<SimdPath> {
        [SimdPath::Scalar, SimdPath::Avx2, SimdPath::Avx512]
            .into_iter()
            .filter(|q| q.available())
            .collect()
    }

    fn zeta_case<S: NeighbourSearch>(p: Particles, domain: &Domain) -> (usize, usize) {
        let mut out = (0, 0);
        for path in paths() {
            out = zeta_case_on::<S>(path, p.clone(), domain);
        }
        out
    }

    fn zeta_case_on<S: NeighbourSearch>(
        path: SimdPath,
        mut p: Particles,
        domain: &Domain,
    ) -> (usize, usize) {
        let soft = Softening::of::<CubicM4>();
        let hfact = 1.2;
        // Reference: density_h, then the separate ζ pass over its gather list.
        let mut q = p.clone();
        let (want_list, _) = density_h::<CubicM4, S>(&mut q, domain, hfact, 1e-4).unwrap();
        crate::gravity::stage::update_zeta(&mut q, &want_list, domain, &soft);
        let (list, _) =
            density_h_zeta_with::<CubicM4, S>(path, &mut p, domain, hfact, 1e-4, Some(&soft))
                .unwrap();
        assert_eq!(list, want_list);
        let same = |u: &[f64], v: &[f64], what: &str| {
            let bad = u
                .iter()
                .zip(v)
                .position(|(a, b)| a.to_bits() != b.to_bits());
            assert!(
                bad.is_none(),
                "{what} of particle {bad:?} differs ({path:?})"
            );
        };
        same(&p.h, &q.h, "h");
        same(&p.rho, &q.rho, "ρ");
        same(&p.omega, &q.omega, "Ω");
        let (zp, zq) = (
            &p.gravity.as_ref().unwrap().zeta,
            &q.gravity.as_ref().unwrap().zeta,
        );
        same(zp, zq, "ζ");
        let inner = InnerBox::new(domain);
        let edge = (0..p.len())
            .filter(|&a| !p.is_inactive(a) && !inner.holds(p.x[a], CubicM4::RADIUS * p.h[a]))
            .count();
        let set = (0..p.len()).filter(|&a| zp[a] != 0.0).count();
        (set, edge)
    }

    /// ζ summed inside the h–ρ loop is the separate pass `update_zeta` over the finished gather
    /// list, bit for bit (and h, ρ, Ω, the list unchanged): cell list and tree, periodic (balls
    /// through a face included), open and mixed boxes, all active, a partial active set (the
    /// inactive keep their ζ) and frozen boundary particles (ζ from their stored h and ρ).
    #[test]
    fn zeta_in_the_density_loop_is_update_zeta_bit_for_bit() {
        let mut seed = 23;
        let (mut set, mut edge) = (0, 0);
        for periodic in [[true; 3], [false; 3], [true, false, true]] {
            let mut d = Domain::periodic_box([-0.5, 0.0, 0.0], [0.5, 1.0, 1.0]);
            d.periodic = periodic;
            for c in [[0.1, 0.5, 0.5], [0.49, 0.02, 0.97]] {
                let p = zeta_cloud(&d, c, 3000, &mut seed);
                for (s, e) in [
                    zeta_case::<CellList>(p.clone(), &d),
                    zeta_case::<crate::neighbours::tree::TreeSearch>(p.clone(), &d),
                ] {
                    assert_eq!(s, p.len());
                    set += s;
                    edge += e;
                }
                // Converged h, then a partial evaluation with frozen boundary particles.
                let mut p = p;
                density_h::<CubicM4, CellList>(&mut p, &d, 1.2, 1e-4).unwrap();
                p.inactive = (0..p.len()).map(|i| i % 3 != 0).collect();
                p.fixed = (0..p.len()).map(|i| i % 7 == 0).collect();
                p.boundary_frozen = true;
                let (s, _) = zeta_case::<CellList>(p.clone(), &d);
                let want = (0..p.len()).filter(|&a| !p.is_inactive(a)).count();
                assert_eq!(s, want, "ζ of the active ones only");
                zeta_case::<crate::neighbours::tree::TreeSearch>(p, &d);
            }
        }
        eprintln!("ζ bit for bit: {set} particles, {edge} with a ball through a periodic face");
        assert!(edge > 500, "{edge}");
    }

    fn newton_case<K: Kernel>(seed: &mut u64) -> usize {
        let n = 2000;
        let m: Vec<f64> = (0..n).map(|_| 1e-3 * (0.5 + uniform(seed))).collect();
        let mut count = 0;
        for len in [0usize, 1, 3, 31, 32, 33, 77, 150, 400] {
            let h = 0.1 * (0.5 + uniform(seed));
            let rbuf = RBUF * K::RADIUS * h;
            let buf = Candidates {
                j: (0..len)
                    .map(|_| (uniform(seed) * n as f64) as u32)
                    .collect(),
                r2: (0..len).map(|_| (rbuf * uniform(seed)).powi(2)).collect(),
            };
            let hi = 1.0 / h;
            let (hi2, r2max) = (hi * hi, K::RADIUS * K::RADIUS * h * h);
            let got: Vec<_> = paths()
                .into_iter()
                .map(|path| newton_sums::<K>(path, &buf, &m, hi2, r2max))
                .collect();
            let (mut sw, mut sd) = (0.0f64, 0.0f64);
            for (&j, &r2) in buf.j.iter().zip(&buf.r2) {
                if r2 < r2max {
                    let q = (r2 * hi2).sqrt();
                    let (w, dw) = K::w_dw(q);
                    let mj = m[j as usize];
                    sw += mj * w;
                    sd += mj * (3.0 * w + q * dw);
                    count += 1;
                }
            }
            for g in got {
                assert_eq!(g.0.to_bits(), sw.to_bits(), "{} len {len}", K::NAME);
                assert_eq!(g.1.to_bits(), sd.to_bits(), "{} len {len}", K::NAME);
            }
        }
        count
    }

    /// The blocked Newton sums (AVX2 build where available) equal the loop that skips the
    /// candidates outside R h, bit for bit, for every kernel and block tails.
    #[test]
    fn blocked_newton_sums_are_the_skipping_loop_bit_for_bit() {
        let mut seed = 31;
        let mut inside = 0;
        for _ in 0..20 {
            inside += newton_case::<CubicM4>(&mut seed);
            inside += newton_case::<crate::kernel::Quintic>(&mut seed);
            inside += newton_case::<crate::kernel::WendlandC4>(&mut seed);
        }
        assert!(inside > 20_000, "{inside}");
    }

    /// Every path's pair sums (the blocked scalar loop, its AVX2 build, the AVX-512 sums from
    /// packed records) equal one plain loop over the row, bit for bit: same pairs, same
    /// operations, same order of every sum, same one-sided pairs; with and without B and
    /// d(∇·v)/dt, in a periodic and an open box.
    #[test]
    fn pair_sums_of_every_path_are_the_plain_loop_bit_for_bit() {
        let mut seed = 11;
        let n = 3000;
        let mut r = || uniform(&mut seed);
        let x: Vec<Vec3> = (0..n).map(|_| [r(), r(), r()]).collect();
        let v: Vec<Vec3> = (0..n).map(|_| [r() - 0.5, r() - 0.5, r() - 0.5]).collect();
        let acc: Vec<Vec3> = (0..n).map(|_| [r() - 0.5, r() - 0.5, r() - 0.5]).collect();
        let b: Vec<Vec3> = (0..n).map(|_| [r() - 0.5, r() - 0.5, r() - 0.5]).collect();
        let m: Vec<f64> = (0..n).map(|_| 1e-3 * (0.5 + r())).collect();
        // h varying by 3× so that some pairs are reached from one side only.
        let h: Vec<f64> = (0..n).map(|_| 0.04 + 0.08 * r()).collect();
        let (mut pairs, mut extras, mut runs) = (0, 0, 0);
        for periodic in [true, false] {
            let mut domain = Domain::periodic_box([0.0; 3], [1.0; 3]);
            domain.periodic = [periodic; 3];
            for (with_b, need_ddivv) in [(true, true), (false, true), (true, false), (false, false)]
            {
                let inp = PairInput {
                    x: &x,
                    v: &v,
                    m: &m,
                    h: &h,
                    acc: &acc,
                    b: with_b.then_some(&b),
                    domain: &domain,
                    need_ddivv,
                };
                #[cfg(target_arch = "x86_64")]
                let mut recs = Vec::new();
                #[cfg(target_arch = "x86_64")]
                avx512::pack(&inp, &mut recs);
                for a in (0..n).step_by(7) {
                    // Row: every j ≠ a within 2 h_a, in index order (cell order not needed).
                    let rr = CubicM4::RADIUS * h[a];
                    let row: Vec<u32> = (0..n)
                        .filter(|&j| j != a && norm2(domain.nearest(sub(x[a], x[j]))) < rr * rr)
                        .map(|j| j as u32)
                        .collect();
                    let hia = 1.0 / h[a];
                    let fnorm = CubicM4::grad_norm(hia, 1.0);
                    // The plain loop of one pass over the row.
                    let mut want = PairSums::default();
                    let mut e2 = Vec::new();
                    for &jj in &row {
                        let j = jj as usize;
                        let dx = domain.nearest(sub(x[a], x[j]));
                        let r2 = norm2(dx);
                        if r2 >= CubicM4::RADIUS * CubicM4::RADIUS * h[j] * h[j] {
                            e2.push((jj, a as u32));
                        }
                        let r = r2.sqrt();
                        let w = m[j] * CubicM4::grad(r, hia, fnorm) / r;
                        let vab = sub(v[a], v[j]);
                        let bab = sub(b[a], b[j]);
                        for i in 0..3 {
                            for k in 0..3 {
                                want.dv[i][k] += w * vab[i] * dx[k];
                                if with_b {
                                    want.db[i][k] += w * bab[i] * dx[k];
                                }
                            }
                        }
                        if need_ddivv {
                            want.diva += w * dot(sub(acc[a], acc[j]), dx);
                        }
                    }
                    for path in paths() {
                        #[cfg(target_arch = "x86_64")]
                        let rp = (path == SimdPath::Avx512).then_some(&recs[..]);
                        #[cfg(not(target_arch = "x86_64"))]
                        let rp: Option<&[()]> = None;
                        let mut e1 = Vec::new();
                        let got =
                            pair_sums::<CubicM4>(path, rp, &inp, a, &row, hia, fnorm, &mut e1);
                        assert_eq!(e1, e2, "{path:?}");
                        for i in 0..3 {
                            for k in 0..3 {
                                let (g, w) = (got.dv[i][k], want.dv[i][k]);
                                assert_eq!(g.to_bits(), w.to_bits(), "dv a {a} {path:?}");
                                let (g, w) = (got.db[i][k], want.db[i][k]);
                                assert_eq!(g.to_bits(), w.to_bits(), "db a {a} {path:?}");
                            }
                        }
                        assert_eq!(got.diva.to_bits(), want.diva.to_bits(), "a {a} {path:?}");
                        runs += 1;
                    }
                    pairs += row.len();
                    extras += e2.len();
                }
            }
        }
        eprintln!("{pairs} pairs, {extras} one-sided, {runs} path runs");
        assert!(
            pairs > 100_000 && extras > 5_000,
            "{pairs} pairs, {extras} one-sided"
        );
    }

    /// `gradients` on every path gives the scalar path's gradients and force list bit for bit,
    /// all active and in a partial evaluation (which may take the AVX2 sums).
    #[test]
    fn gradients_of_every_path_are_scalar_bit_for_bit() {
        use crate::state::Storage;
        let mut seed = 5;
        let n = 4000;
        let mut p = Particles::new(
            n,
            Storage {
                mhd: Some(crate::state::MhdStorage {
                    gradb: true,
                    ..Default::default()
                }),
                alpha0: Some(1.0),
                ..Default::default()
            },
        );
        for i in 0..n {
            p.x[i] = [uniform(&mut seed), uniform(&mut seed), uniform(&mut seed)];
            p.v[i] = [uniform(&mut seed) - 0.5, uniform(&mut seed), 0.1];
            p.a[i] = [uniform(&mut seed), 0.2, uniform(&mut seed) - 0.5];
            p.m[i] = 1.0 / n as f64;
            p.h[i] = 0.06 * (0.8 + 0.4 * uniform(&mut seed));
        }
        if let Some(mm) = p.mhd.as_mut() {
            for i in 0..n {
                mm.b_rho[i] = [uniform(&mut seed), 1.0, uniform(&mut seed) - 0.5];
            }
        }
        let d = Domain::periodic_box([0.0; 3], [1.0; 3]);
        let (gather, _) = density_h::<CubicM4, CellList>(&mut p, &d, 1.2, 1e-4).unwrap();
        recover_b(&mut p);
        for inactive in [
            vec![],
            (0..n).map(|i| i % 5 != 0).collect(),
            (0..n).map(|i| i % 40 != 0).collect(),
        ] {
            let mut q = p.clone();
            q.inactive = inactive;
            let want_list = gradients_with::<CubicM4>(SimdPath::Scalar, &mut q, &gather, &d, true);
            for path in paths() {
                let mut r = p.clone();
                r.inactive = q.inactive.clone();
                let list = gradients_with::<CubicM4>(path, &mut r, &gather, &d, true);
                assert_eq!(list, want_list, "{path:?}");
                let bits = |p: &Particles| -> Vec<u64> {
                    let mm = p.mhd.as_ref().unwrap();
                    p.divv
                        .iter()
                        .chain(&p.ddivvdt)
                        .chain(p.curlv.iter().flatten())
                        .chain(&mm.divb)
                        .chain(mm.curlb.iter().flatten())
                        .chain(&mm.gradb)
                        .map(|x| x.to_bits())
                        .collect()
                };
                assert_eq!(bits(&r), bits(&q), "{path:?}");
            }
        }
    }
}
