//! The tree walk: one walk per target leaf ("group"), per-particle evaluation.
//!
//! For a target leaf A (≤ 10 particles) the walk starts at the root. A node S is **accepted** (its
//! multipole used whole) when both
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
    close: Vec<u32>,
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

/// Far field (M2P) of the accepted nodes at the point (x, y, z): (a, φ). With `P`, each
/// separation is taken at its minimum image (box sides `l`, 0 on open axes).
#[inline(always)]
fn far_field<const P: bool>(s: &Scratch, x: f64, y: f64, z: f64, l: Vec3) -> (Vec3, f64) {
    let (mut ax, mut ay, mut az, mut pot) = (0.0, 0.0, 0.0, 0.0);
    let n = s.fm.len();
    let (fx, fy, fz, fm) = (&s.fx[..n], &s.fy[..n], &s.fz[..n], &s.fm[..n]);
    let (q0, q1, q2) = (&s.fq[0][..n], &s.fq[1][..n], &s.fq[2][..n]);
    let (q3, q4, q5) = (&s.fq[3][..n], &s.fq[4][..n], &s.fq[5][..n]);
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
        let t = mr3 + 2.5 * dqd * r5 * ri2;
        ax += qx * r5 - t * dx;
        ay += qy * r5 - t * dy;
        az += qz * r5 - t * dz;
        pot -= fm[j] * ri + 0.5 * dqd * r5;
    }
    ([ax, ay, az], pot)
}

/// Newtonian field of all direct particles at (x, y, z), skipping r = 0: (a, φ).
#[inline(always)]
fn near_newton<const P: bool>(s: &Scratch, x: f64, y: f64, z: f64, l: Vec3) -> (Vec3, f64) {
    let (mut ax, mut ay, mut az, mut pot) = (0.0, 0.0, 0.0, 0.0);
    let n = s.pm.len();
    let (px, py, pz, pm) = (&s.px[..n], &s.py[..n], &s.pz[..n], &s.pm[..n]);
    for j in 0..n {
        let dx = wrap1::<P>(x - px[j], l[0]);
        let dy = wrap1::<P>(y - py[j], l[1]);
        let dz = wrap1::<P>(z - pz[j], l[2]);
        let r2 = dx * dx + dy * dy + dz * dz;
        let ri = if r2 > 0.0 { 1.0 / r2.sqrt() } else { 0.0 };
        let mri = pm[j] * ri;
        let mr3 = mri * ri * ri;
        ax -= mr3 * dx;
        ay -= mr3 * dy;
        az -= mr3 * dz;
        pot -= mri;
    }
    ([ax, ay, az], pot)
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
    let groups: Vec<u32> = (0..tree.nodes.len() as u32)
        .filter(|&k| {
            let nd = &tree.nodes[k as usize];
            nd.is_leaf() && (nd.start..nd.end).any(|j| slot[j as usize] != u32::MAX)
        })
        .collect();
    let rk = soft.radius();
    let periodic = tree.domain.periodic.iter().any(|&p| p);
    let mut sides = [0.0; 3];
    for d in 0..3 {
        if tree.domain.periodic[d] {
            sides[d] = tree.domain.side(d);
        }
    }
    let theta2 = theta * theta;
    type Out = (u32, Vec3, f64);
    let results: Vec<(Vec<Out>, u64, u64)> = groups
        .par_iter()
        .map_init(Scratch::default, |s, &g| {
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
                let maybe_close = tree.box_box_distance2(&gn, nd) < reach * reach;
                for j in nd.start..nd.end {
                    let d = tree.domain.nearest(vec3::sub(tree.x[j as usize], gc));
                    if maybe_close {
                        s.close.push(s.pm.len() as u32);
                    }
                    s.px.push(gc[0] + d[0]);
                    s.py.push(gc[1] + d[1]);
                    s.pz.push(gc[2] + d[2]);
                    s.pm.push(tree.m[j as usize]);
                    s.pk.push(j);
                }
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
                let ((af, pf), (an, pn)) = if periodic {
                    (
                        far_field::<true>(s, xa[0], xa[1], xa[2], sides),
                        near_newton::<true>(s, xa[0], xa[1], xa[2], sides),
                    )
                } else {
                    (
                        far_field::<false>(s, xa[0], xa[1], xa[2], sides),
                        near_newton::<false>(s, xa[0], xa[1], xa[2], sides),
                    )
                };
                let mut acc = vec3::add(af, an);
                let mut phi = pf + pn;
                let ga = gh.as_ref().map(|(z, o)| (z[ka], o[ka]));
                for &c in &s.close {
                    let c = c as usize;
                    let kb = s.pk[c] as usize;
                    let hb = tree.h[kb];
                    let dx =
                        tree.domain
                            .nearest([xa[0] - s.px[c], xa[1] - s.py[c], xa[2] - s.pz[c]]);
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
                n_pairs += s.pm.len() as u64;
                n_nodes += s.fm.len() as u64;
                out.push((sl, acc, phi));
            }
            (out, n_nodes, n_pairs)
        })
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
