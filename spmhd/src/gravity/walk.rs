//! The tree walk: one walk per group of particles, per-particle evaluation.
//!
//! For a target group A (the largest node with ≤ [`GROUP_SIZE`] particles) the walk starts at
//! the root. A node S is **accepted** (its multipole used whole) when both
//!
//! 1. θ² r² > (s_A + s_S)², r the distance between the centres of mass of A and S — Phantom's
//!    criterion with θ = `tree_accuracy` (`kdtree.F90:1673-1675`, collapse.md §3.2). Since
//!    |x_a − x_c,S| ≥ r − s_A, every particle of A sees S under s_S/|x_a − x_c,S| <
//!    θ s_S/(s_S + (1 − θ) s_A) ≤ θ, the Barnes–Hut angle;
//! 2. the boxes of A and S are farther apart than R max(h_max,A, h_max,S) — no pair within the
//!    softening reach is ever approximated, so every softened pair (every SPH neighbour) is
//!    computed directly (the purpose of Phantom's second condition).
//!
//! Otherwise a leaf S goes to A's direct list and an internal S is opened. The accepted nodes are
//! evaluated at each particle of A with the monopole and traceless quadrupole (M2P):
//! φ = −M/r − (d·Q·d)/(2r⁵), a = −M d/r³ + Q·d/r⁵ − (5/2)(d·Q·d) d/r⁷, d = x_a − x_c,S, so the
//! truncation error per node is the octupole term, O((s_S/|d|)³) relative to M/|d|². Phantom instead
//! sums the nodes into a second-order Taylor expansion about A's centre (dual walk), which adds an
//! O((s_A/r)³) error (RMS 2.2e-3 at θ = 0.5 in the spec's re-implementation, collapse.md §3.7);
//! evaluating per particle costs one multipole evaluation per particle instead of per leaf and
//! removes that term.
//!
//! Periodic boxes: every separation — particle–node and particle–particle — is taken at its
//! per-axis minimum image (Phantom images a node once relative to A's centre of mass; per particle
//! is the same except for groups that straddle the box edge, which a median split can produce when
//! a clump is cut by the wrap). No Ewald sum.
use super::{pair, GradH, GravityField, Softening};
use crate::error::{invalid, Result};
use crate::kernel::Kernel;
use crate::neighbours::tree::Tree;
use crate::vec3::{self, Vec3};
use rayon::prelude::*;

/// Per-thread scratch: the walk stack, the accepted nodes and the direct particles of one group.
#[derive(Default)]
struct Scratch {
    stack: Vec<u32>,
    // Accepted nodes (structure of arrays, images already applied).
    fx: Vec<f64>,
    fy: Vec<f64>,
    fz: Vec<f64>,
    fm: Vec<f64>,
    fq: [Vec<f64>; 6],
    // Direct particles.
    px: Vec<f64>,
    py: Vec<f64>,
    pz: Vec<f64>,
    pm: Vec<f64>,
    pk: Vec<u32>,
    /// Direct particles that may lie within a softening reach of the group (indices into p*).
    close: Vec<(u32, u32)>,
    near_leaves: Vec<u32>,
}

impl Scratch {
    fn clear(&mut self) {
        self.fx.clear();
        self.fy.clear();
        self.fz.clear();
        self.fm.clear();
        for q in self.fq.iter_mut() {
            q.clear();
        }
        self.px.clear();
        self.py.clear();
        self.pz.clear();
        self.pm.clear();
        self.pk.clear();
        self.close.clear();
        self.near_leaves.clear();
    }
}

/// Per-axis minimum image of one separation component (periodic axes have `l` > 0).
#[inline(always)]
fn wrap1<const P: bool>(d: f64, l: f64) -> f64 {
    if P && l > 0.0 {
        if d > 0.5 * l {
            d - l
        } else if d < -0.5 * l {
            d + l
        } else {
            d
        }
    } else {
        d
    }
}

/// Interaction lists are padded to a multiple of this with massless entries far away, and the
/// sums kept in as many independent lanes, so that the loops vectorise (one lane per SIMD slot)
/// without reassociating any single sum.
const LANES: usize = 4;

/// Particles sharing one walk: the largest nodes with at most this many particles. Larger groups
/// walk less per particle but see more direct particles (the near region grows with the group)
/// and, through s_A in the criterion, open more nodes (more accurate). Measured at N = 10⁵,
/// θ = 0.5 (`nimhd bench gravity`, CPU time on a loaded machine): groups of ≤ 10 (leaves)
/// 14.5 µs/particle, RMS error 1.11e-3; ≤ 16: 12.3–13.4 µs, 8.5e-4; ≤ 32: 15.1–18.7 µs, 6.8e-4.
const GROUP_SIZE: usize = 16;

/// A position so far away that a massless padding entry contributes exactly 0.
const FAR: f64 = 1e100;

/// Sum of a padded slice in LANES independent partial sums (vectorises; fixed order).
#[inline(always)]
fn lane_sum(v: &[f64]) -> f64 {
    let mut acc = [0.0f64; LANES];
    for c in v.chunks_exact(LANES) {
        for k in 0..LANES {
            acc[k] += c[k];
        }
    }
    acc.iter().sum()
}

/// Far field (M2P) of the accepted nodes at the point (x, y, z): (a, φ). With `P`, each
/// separation is taken at its minimum image (box sides `l`, 0 on open axes). The terms are
/// written to `t` first (a loop without a reduction, which the compiler vectorises) and summed.
#[inline(always)]
fn far_field<const P: bool>(
    s: &Scratch,
    t: &mut [Vec<f64>; 4],
    x: f64,
    y: f64,
    z: f64,
    l: Vec3,
) -> (Vec3, f64) {
    let n = s.fm.len();
    debug_assert_eq!(n % LANES, 0);
    let (fx, fy, fz, fm) = (&s.fx[..n], &s.fy[..n], &s.fz[..n], &s.fm[..n]);
    let (q0, q1, q2) = (&s.fq[0][..n], &s.fq[1][..n], &s.fq[2][..n]);
    let (q3, q4, q5) = (&s.fq[3][..n], &s.fq[4][..n], &s.fq[5][..n]);
    for v in t.iter_mut() {
        v.resize(n, 0.0);
    }
    let [tx, ty, tz, tp] = t;
    let (tx, ty, tz, tp) = (&mut tx[..n], &mut ty[..n], &mut tz[..n], &mut tp[..n]);
    for j in 0..n {
        let dx = wrap1::<P>(x - fx[j], l[0]);
        let dy = wrap1::<P>(y - fy[j], l[1]);
        let dz = wrap1::<P>(z - fz[j], l[2]);
        let r2 = dx * dx + dy * dy + dz * dz;
        let ri = 1.0 / r2.sqrt();
        let ri2 = ri * ri;
        let mr3 = fm[j] * ri * ri2;
        let qx = q0[j] * dx + q1[j] * dy + q2[j] * dz;
        let qy = q1[j] * dx + q3[j] * dy + q4[j] * dz;
        let qz = q2[j] * dx + q4[j] * dy + q5[j] * dz;
        let dqd = dx * qx + dy * qy + dz * qz;
        let r5 = ri2 * ri2 * ri;
        let tt = mr3 + 2.5 * dqd * r5 * ri2;
        tx[j] = qx * r5 - tt * dx;
        ty[j] = qy * r5 - tt * dy;
        tz[j] = qz * r5 - tt * dz;
        tp[j] = -(fm[j] * ri + 0.5 * dqd * r5);
    }
    ([lane_sum(tx), lane_sum(ty), lane_sum(tz)], lane_sum(tp))
}

/// Newtonian field of all direct particles at (x, y, z), skipping r = 0: (a, φ).
#[inline(always)]
fn near_newton<const P: bool>(
    s: &Scratch,
    t: &mut [Vec<f64>; 4],
    x: f64,
    y: f64,
    z: f64,
    l: Vec3,
) -> (Vec3, f64) {
    let n = s.pm.len();
    debug_assert_eq!(n % LANES, 0);
    let (px, py, pz, pm) = (&s.px[..n], &s.py[..n], &s.pz[..n], &s.pm[..n]);
    for v in t.iter_mut() {
        v.resize(n, 0.0);
    }
    let [tx, ty, tz, tp] = t;
    let (tx, ty, tz, tp) = (&mut tx[..n], &mut ty[..n], &mut tz[..n], &mut tp[..n]);
    for j in 0..n {
        let dx = wrap1::<P>(x - px[j], l[0]);
        let dy = wrap1::<P>(y - py[j], l[1]);
        let dz = wrap1::<P>(z - pz[j], l[2]);
        let r2 = dx * dx + dy * dy + dz * dz;
        let ri = if r2 > 0.0 { 1.0 / r2.sqrt() } else { 0.0 };
        let mri = pm[j] * ri;
        let mr3 = mri * ri * ri;
        tx[j] = -mr3 * dx;
        ty[j] = -mr3 * dy;
        tz[j] = -mr3 * dz;
        tp[j] = -mri;
    }
    ([lane_sum(tx), lane_sum(ty), lane_sum(tz)], lane_sum(tp))
}

/// Far + near Newtonian field, generic body.
#[inline(always)]
fn fields<const P: bool>(s: &Scratch, t: &mut [Vec<f64>; 4], xa: Vec3, l: Vec3) -> (Vec3, f64) {
    let (af, pf) = far_field::<P>(s, t, xa[0], xa[1], xa[2], l);
    let (an, pn) = near_newton::<P>(s, t, xa[0], xa[1], xa[2], l);
    (vec3::add(af, an), pf + pn)
}

/// The same compiled for AVX2 + FMA (4 doubles per instruction); only called after
/// `is_x86_feature_detected!` confirmed both.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fields_avx2<const P: bool>(
    s: &Scratch,
    t: &mut [Vec<f64>; 4],
    xa: Vec3,
    l: Vec3,
) -> (Vec3, f64) {
    fields::<P>(s, t, xa, l)
}

/// Dispatch to the widest code path this CPU runs.
#[inline]
fn fields_dispatch<const P: bool>(
    s: &Scratch,
    t: &mut [Vec<f64>; 4],
    xa: Vec3,
    l: Vec3,
    avx2: bool,
) -> (Vec3, f64) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: `avx2` is true only when the CPU reports AVX2 and FMA (checked in `walk`).
        return unsafe { fields_avx2::<P>(s, t, xa, l) };
    }
    let _ = avx2;
    fields::<P>(s, t, xa, l)
}

/// Field at the active particles (original indices) from the tree; see the module docs.
pub(crate) fn walk<K: Kernel>(
    tree: &Tree,
    soft: &Softening,
    theta: f64,
    gradh: Option<GradH>,
    active: &[usize],
) -> Result<GravityField> {
    let n = tree.len();
    let mut slot = vec![u32::MAX; n]; // tree position → index in `active`
    let mut rank = vec![0u32; n];
    for (k, &i) in tree.order.iter().enumerate() {
        rank[i as usize] = k as u32;
    }
    for (s, &a) in active.iter().enumerate() {
        if a >= n {
            return Err(invalid(
                "active particle",
                a,
                &format!("only {n} particles in the tree"),
            ));
        }
        let k = rank[a] as usize;
        if slot[k] != u32::MAX {
            return Err(invalid("active particle", a, "listed twice"));
        }
        slot[k] = s as u32;
    }
    // ζ and Ω in tree order.
    let gh: Option<(Vec<f64>, Vec<f64>)> = gradh.map(|g| {
        (
            tree.order.iter().map(|&i| g.zeta[i as usize]).collect(),
            tree.order.iter().map(|&i| g.omega[i as usize]).collect(),
        )
    });
    // Groups: the largest nodes of at most GROUP_SIZE particles (leaves if the tree is small)
    // that hold an active particle; each group shares one walk.
    let mut groups: Vec<u32> = Vec::new();
    let mut stack = vec![0u32];
    while let Some(k) = stack.pop() {
        let nd = &tree.nodes[k as usize];
        if nd.is_leaf() || nd.len() <= GROUP_SIZE {
            if (nd.start..nd.end).any(|j| slot[j as usize] != u32::MAX) {
                groups.push(k);
            }
        } else {
            stack.push(nd.right);
            stack.push(nd.left);
        }
    }
    let rk = soft.radius();
    let periodic = tree.domain.periodic.iter().any(|&p| p);
    let mut sides = [0.0; 3];
    for d in 0..3 {
        if tree.domain.periodic[d] {
            sides[d] = tree.domain.side(d);
        }
    }
    let theta2 = theta * theta;
    #[cfg(target_arch = "x86_64")]
    let avx2 = is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    let avx2 = false;
    type Out = (u32, Vec3, f64);
    let results: Vec<(Vec<Out>, u64, u64)> = groups
        .par_iter()
        .map_init(
            || (Scratch::default(), <[Vec<f64>; 4]>::default()),
            |(s, terms), &g| {
                s.clear();
                let gn = tree.nodes[g as usize];
                let gc = gn.centre();
                // --- walk ---
                s.stack.clear();
                s.stack.push(0);
                while let Some(k) = s.stack.pop() {
                    let nd = &tree.nodes[k as usize];
                    if nd.is_empty() {
                        continue;
                    }
                    if k != g {
                        // Image of S's COM nearest to A's COM (Phantom's criterion, collapse.md §3.2).
                        let dc = tree.domain.nearest(vec3::sub(nd.com, gn.com));
                        let d2 = vec3::norm2(dc);
                        let sizes = gn.size + nd.size;
                        let reach = rk * gn.hmax.max(nd.hmax);
                        if sizes * sizes < theta2 * d2
                            && tree.box_box_distance2(&gn, nd) >= reach * reach
                        {
                            let c = vec3::add(gn.com, dc);
                            s.fx.push(c[0]);
                            s.fy.push(c[1]);
                            s.fz.push(c[2]);
                            s.fm.push(nd.mass);
                            for q in 0..6 {
                                s.fq[q].push(nd.quad[q]);
                            }
                            continue;
                        }
                    }
                    if nd.is_leaf() {
                        s.near_leaves.push(k);
                    } else {
                        s.stack.push(nd.right);
                        s.stack.push(nd.left);
                    }
                }
                // --- direct particles, at the image nearest to A's centre ---
                for li in 0..s.near_leaves.len() {
                    let l = s.near_leaves[li];
                    let nd = &tree.nodes[l as usize];
                    let reach = rk * gn.hmax.max(nd.hmax);
                    if tree.box_box_distance2(&gn, nd) < reach * reach {
                        // this leaf may hold softened partners: (leaf, first slot in p*)
                        s.close.push((l, s.pm.len() as u32));
                    }
                    for j in nd.start..nd.end {
                        let d = tree.domain.nearest(vec3::sub(tree.x[j as usize], gc));
                        s.px.push(gc[0] + d[0]);
                        s.py.push(gc[1] + d[1]);
                        s.pz.push(gc[2] + d[2]);
                        s.pm.push(tree.m[j as usize]);
                        s.pk.push(j);
                    }
                }
                let (n_far, n_near) = (s.fm.len() as u64, s.pm.len() as u64);
                while s.fm.len() % LANES != 0 {
                    s.fx.push(FAR);
                    s.fy.push(FAR);
                    s.fz.push(FAR);
                    s.fm.push(0.0);
                    for q in 0..6 {
                        s.fq[q].push(0.0);
                    }
                }
                while s.pm.len() % LANES != 0 {
                    s.px.push(FAR);
                    s.py.push(FAR);
                    s.pz.push(FAR);
                    s.pm.push(0.0);
                    s.pk.push(u32::MAX);
                }
                // --- per particle ---
                let mut out = Vec::with_capacity(gn.len());
                let mut n_pairs = 0u64;
                let mut n_nodes = 0u64;
                for ka in gn.start..gn.end {
                    let sl = slot[ka as usize];
                    if sl == u32::MAX {
                        continue;
                    }
                    let ka = ka as usize;
                    let xa = vec3::add(gc, tree.domain.nearest(vec3::sub(tree.x[ka], gc)));
                    let ha = tree.h[ka];
                    let (mut acc, mut phi) = if periodic {
                        fields_dispatch::<true>(s, terms, xa, sides, avx2)
                    } else {
                        fields_dispatch::<false>(s, terms, xa, sides, avx2)
                    };
                    let ga = gh.as_ref().map(|(z, o)| (z[ka], o[ka]));
                    for &(l, off) in &s.close {
                        let nd = &tree.nodes[l as usize];
                        let reach = rk * ha.max(nd.hmax);
                        if tree.box_distance2(xa, nd) >= reach * reach {
                            continue;
                        }
                        for c in off as usize..off as usize + nd.len() {
                            let kb = s.pk[c] as usize;
                            let hb = tree.h[kb];
                            let dx = tree.domain.nearest([
                                xa[0] - s.px[c],
                                xa[1] - s.py[c],
                                xa[2] - s.pz[c],
                            ]);
                            let r2 = vec3::norm2(dx);
                            let reach = rk * ha.max(hb);
                            if r2 >= reach * reach {
                                continue;
                            }
                            let mb = s.pm[c];
                            // Replace the Newtonian term added above by the softened pair.
                            if r2 > 0.0 {
                                let ri = 1.0 / r2.sqrt();
                                vec3::axpy(&mut acc, mb * ri * ri * ri, dx);
                                phi += mb * ri;
                            }
                            let gb = gh.as_ref().map(|(z, o)| (z[kb], o[kb]));
                            let (f, p) = pair::<K>(soft, r2, ha, hb, mb, ga, gb, kb == ka);
                            vec3::axpy(&mut acc, f, dx);
                            phi += p;
                        }
                    }
                    n_pairs += n_near;
                    n_nodes += n_far;
                    out.push((sl, acc, phi));
                }
                (out, n_nodes, n_pairs)
            },
        )
        .collect();
    let mut field = GravityField {
        accel: vec![[0.0; 3]; active.len()],
        phi: vec![0.0; active.len()],
        node_interactions: 0,
        pair_interactions: 0,
    };
    for (out, nn, np) in results {
        field.node_interactions += nn;
        field.pair_interactions += np;
        for (sl, a, p) in out {
            field.accel[sl as usize] = a;
            field.phi[sl as usize] = p;
        }
    }
    Ok(field)
}
