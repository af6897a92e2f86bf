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
use crate::error::{Result, SpmhdError};
use crate::kernel::Kernel;
use crate::neighbours::{concat_par, Domain, NeighbourList, NeighbourSearch};
use crate::state::Particles;
use crate::vec3::*;
use rayon::prelude::*;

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
    let mut stats = DensityStats::default();
    for (i, &h) in p.h.iter().enumerate() {
        if !(h > 0.0 && h.is_finite()) {
            return Err(SpmhdError::BadParticle {
                index: i,
                what: "h",
                value: h,
            });
        }
    }
    let hmax = p.h.iter().cloned().fold(0.0, f64::max);
    let hmin = p.h.iter().cloned().fold(f64::INFINITY, f64::min);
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
    const CHUNK: usize = 256;
    // A partial (block-timestep) evaluation: an inactive particle b's row needs only the active
    // particles within R h_b (the pairs that only b reaches, added to the active rows by
    // `gradients`; inactive rows are never read), found in a search over the active ones alone.
    let active: Vec<usize> = if p.inactive.is_empty() {
        Vec::new()
    } else {
        p.active_indices().collect()
    };
    let x_active: Vec<Vec3> = active.iter().map(|&a| x[a]).collect();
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
            .map(|c| {
                let (lo, hi) = (c * CHUNK, ((c + 1) * CHUNK).min(n));
                let mut buf = Candidates::default();
                let mut outs = Vec::with_capacity(hi - lo);
                let mut js = Vec::with_capacity((hi - lo) * 128);
                let mut counts = Vec::with_capacity(hi - lo);
                for a in lo..hi {
                    let o = if let (Some(near), true) = (near.as_ref(), p.is_inactive(a)) {
                        let o = gather_frozen::<K, S>(
                            a, p.h[a], p.rho[a], p.omega[a], x, near, &mut buf,
                        );
                        for e in buf.j.iter_mut() {
                            *e = active[*e as usize] as u32;
                        }
                        o
                    } else if p.skips_density(a) {
                        gather_frozen::<K, S>(a, p.h[a], p.rho[a], p.omega[a], x, &cl, &mut buf)
                    } else {
                        iterate_h::<K, S>(a, p.h[a], x, m, &cl, hfact, tol_h, &mut buf)
                    };
                    let before = js.len();
                    if let HOutcome::Done { h, .. } = o {
                        let r2max = K::RADIUS * K::RADIUS * h * h;
                        for (&j, &r2) in buf.j.iter().zip(&buf.r2) {
                            if r2 < r2max && j as usize != a {
                                js.push(j);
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
        let mut a = 0;
        for (outs, _, counts) in res {
            for (o, cnt) in outs.into_iter().zip(counts) {
                let last = *list.start.last().unwrap();
                list.start.push(last + cnt as usize);
                if let HOutcome::Done {
                    h,
                    rho,
                    omega,
                    iters,
                } = o
                {
                    p.h[a] = h;
                    p.rho[a] = rho;
                    p.omega[a] = omega;
                    stats.max_iterations = stats.max_iterations.max(iters);
                    if iters > 0 {
                        stats.iterations += iters;
                        stats.iterated += 1;
                    }
                }
                a += 1;
            }
        }
        return Ok((list, stats));
    }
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
    }
}

#[allow(clippy::too_many_arguments)]
#[inline]
fn iterate_h<K: Kernel, S: NeighbourSearch>(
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
        let mut sum_w = 0.0;
        let mut sum_dwdh = 0.0;
        for (&j, &r2) in buf.j.iter().zip(&buf.r2) {
            if r2 < r2max {
                let q = (r2 * hi2).sqrt();
                let (w, dw) = K::w_dw(q);
                let mj = m[j as usize];
                sum_w += mj * w;
                sum_dwdh += mj * (3.0 * w + q * dw);
            }
        }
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
            };
        }
        h = hnew;
    }
    HOutcome::Failed { h, change }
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
    let n = p.len();
    let (x, v, m, h, rho, omega, acc) = (&p.x, &p.v, &p.m, &p.h, &p.rho, &p.omega, &p.a);
    let (b, want_gradb) = match p.mhd.as_ref() {
        Some(mm) => (Some(&mm.b), !mm.gradb.is_empty()),
        None => (None, false),
    };
    const CHUNK: usize = 512;
    #[allow(clippy::type_complexity)]
    let chunks: Vec<(Vec<u32>, Vec<u32>, Vec<Grad>, Vec<(u32, u32)>)> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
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
                let (va, aa) = (v[a], acc[a]);
                let ba = b.map(|bb| bb[a]).unwrap_or([0.0; 3]);
                let mut dv = [[0.0; 3]; 3]; // Σ m v_ab^i r̂^j F
                let mut diva = 0.0;
                let mut db = [[0.0; 3]; 3];
                let xa = x[a];
                // An inactive (or frozen) particle only contributes its list; its sums are kept.
                let skip = p.skips_density(a);
                for &jj in gather.of(a) {
                    let j = jj as usize;
                    let dx = domain.nearest(sub(xa, x[j]));
                    let r2 = norm2(dx);
                    let hj = h[j];
                    js.push(j as u32);
                    if r2 >= K::RADIUS * K::RADIUS * hj * hj {
                        extra.push((j as u32, a as u32));
                    }
                    if !skip {
                        let r = r2.sqrt();
                        let f = K::grad(r, hia, fnorm);
                        let w = m[j] * f / r; // m_b F / r, multiplies dx (= r r̂)
                        let vab = sub(va, v[j]);
                        for i in 0..3 {
                            for k in 0..3 {
                                dv[i][k] += w * vab[i] * dx[k];
                            }
                        }
                        if need_ddivv {
                            diva += w * dot(sub(aa, acc[j]), dx);
                        }
                        if let Some(bb) = b {
                            let bab = sub(ba, bb[j]);
                            for i in 0..3 {
                                for k in 0..3 {
                                    db[i][k] += w * bab[i] * dx[k];
                                }
                            }
                        }
                    }
                }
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
    let mut extra: Vec<(u32, u32)> = chunks.iter().flat_map(|c| c.3.iter().copied()).collect();
    extra.sort_unstable();
    let total: usize = chunks.iter().map(|c| c.0.len()).sum::<usize>() + extra.len();
    let mut list = NeighbourList {
        start: Vec::with_capacity(n + 1),
        j: if extra.is_empty() {
            // Nearly uniform h: every pair is seen from both sides, copy the chunks in parallel.
            concat_par(&chunks.iter().map(|c| &c.0[..]).collect::<Vec<_>>())
        } else {
            Vec::with_capacity(total)
        },
    };
    let merge = !extra.is_empty();
    list.start.push(0);
    let mut a = 0;
    let mut e = 0;
    let mut end = 0;
    for (js, counts, grads, _) in chunks {
        let mut off = 0;
        for (cnt, g) in counts.into_iter().zip(grads) {
            if merge {
                list.j.extend_from_slice(&js[off..off + cnt as usize]);
                while e < extra.len() && extra[e].0 as usize == a {
                    list.j.push(extra[e].1);
                    e += 1;
                }
                end = list.j.len();
            } else {
                end += cnt as usize;
            }
            off += cnt as usize;
            list.start.push(end);
            if p.skips_density(a) {
                a += 1;
                continue;
            }
            p.divv[a] = g.divv;
            p.curlv[a] = g.curlv;
            if need_ddivv {
                p.ddivvdt[a] = g.ddivvdt;
            }
            if let Some(mm) = p.mhd.as_mut() {
                mm.divb[a] = g.divb;
                mm.curlb[a] = g.curlb;
                if want_gradb {
                    mm.gradb[a] = g.gradb;
                }
            }
            a += 1;
        }
    }
    list
}
