//! One group's traversal and list building (module docs of [`super`]): the forward scan over
//! the packed pre-order node array that sorts every node into accepted (group expansion or
//! M2P), opened, or a rejected leaf; then the rejected leaves sorted into the close list (within
//! the softening reach of A's box), the per-particle candidates (μ > 0) and the Newtonian list.
use super::{beyond_reach, nearest, Ctx, Scratch};
use crate::gravity::groups::GroupGeom;
use crate::neighbours::tree::Tree;
use crate::vec3::{self, Vec3};

/// What the traversal reads of one node, packed (48 bytes, the tree's pre-order): the walk is a
/// forward scan over this array, to `k + 1` when a node is opened and to `skip` (the first node
/// after k's subtree) when it is accepted or finished, so it needs no stack and reads memory in
/// increasing order; the full [`crate::neighbours::tree::Node`] (box, mass, quadrupole) is read
/// only for the box test and for an accepted node.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C)]
pub(in crate::gravity) struct WalkNode {
    com: Vec3,
    size: f64,
    hmax: f64,
    /// First node after this node's subtree.
    pub(in crate::gravity) skip: u32,
    /// 0 internal, 1 leaf, 2 empty (no particle: skipped whole).
    pub(in crate::gravity) kind: u32,
}

pub(in crate::gravity) const INTERNAL: u32 = 0;
pub(in crate::gravity) const LEAF: u32 = 1;
pub(in crate::gravity) const EMPTY: u32 = 2;

/// The packed traversal array of `tree` (see [`WalkNode`]). Pre-order puts the left child at
/// k + 1 and the right child's subtree right after the left's, so skip(left) = right and
/// skip(right) = skip(k), set parent before children in one forward pass.
pub(in crate::gravity) fn walk_nodes(tree: &Tree) -> Vec<WalkNode> {
    let n = tree.nodes.len();
    let mut w = vec![WalkNode::default(); n];
    if n > 0 {
        w[0].skip = n as u32;
    }
    for (k, nd) in tree.nodes.iter().enumerate() {
        let skip = w[k].skip;
        w[k] = WalkNode {
            com: nd.com,
            size: nd.size,
            hmax: nd.hmax,
            skip,
            kind: if nd.is_empty() {
                EMPTY
            } else if nd.is_leaf() {
                LEAF
            } else {
                INTERNAL
            },
        };
        if !nd.is_leaf() {
            debug_assert_eq!(nd.left as usize, k + 1);
            w[nd.left as usize].skip = nd.right;
            w[nd.right as usize].skip = skip;
        }
    }
    w
}

/// A group's constants for the traversal and the lists: the f32 kernels' length and mass units
/// (1/L_g, 1/M), a quarter of the smallest periodic side, and which kernels the lists are for.
pub(super) struct Units {
    pub il: f64,
    pub im: f64,
    pub quarter: f64,
    pub mixed: bool,
    pub gathered: bool,
    /// The close list's particles pushed a leaf at a time in AVX-512
    /// (`pairs::avx512::push_leaf`, the scalar pushes bit for bit): `mixed` and
    /// `pairs::avx512_on`.
    pub push16: bool,
}

/// The traversal for group A (module docs of [`super`], conditions 1 and 2): accepted nodes into
/// the group expansion (`s.loc`, at D = c − x_S) or the M2P list (`s.m32.far` in group units,
/// or `s.far`), rejected leaves into `s.leaves`.
#[inline(never)]
pub(super) fn traverse<const P: bool>(c: &Ctx, s: &mut Scratch, a: &GroupGeom, u: &Units) {
    let tree = c.tree;
    let l = c.sides;
    let (g, gn) = (a.node, &a.shape);
    let (gc, gsize, ghmax) = (gn.com, gn.size, gn.hmax);
    let (il, im) = (u.il, u.im);
    let wn = &c.wn[..];
    let mut k = 0usize;
    while k < wn.len() {
        // SAFETY: k < wn.len().
        let w = unsafe { wn.get_unchecked(k) };
        if w.kind == EMPTY {
            k = w.skip as usize;
            continue;
        }
        if k != g as usize {
            // Image of S's COM nearest to A's COM (Phantom's criterion, collapse.md §3.2).
            let dc = nearest::<P>(vec3::sub(w.com, gc), l);
            let sizes = gsize + w.size;
            let r2 = vec3::norm2(dc);
            if sizes * sizes < c.theta2 * r2 {
                let reach = c.rk * ghmax.max(w.hmax);
                if beyond_reach::<P>(r2, sizes, reach, gn, &tree.nodes[k], l) {
                    let nd = &tree.nodes[k];
                    if gsize <= c.lambda * w.size {
                        s.loc.push(vec3::scale(dc, -1.0), nd.mass, &nd.quad);
                    } else if u.mixed {
                        #[cfg(target_arch = "x86_64")]
                        s.m32.far.push(dc, nd.mass, &nd.quad, il, im);
                    } else {
                        s.far.push(vec3::add(gc, dc), nd.mass, &nd.quad);
                    }
                    k = w.skip as usize;
                    continue;
                }
            }
        }
        if w.kind == LEAF {
            s.leaves.push(k as u32);
            k = w.skip as usize;
        } else {
            k += 1;
        }
    }
    let _ = (il, im);
}

/// The rejected leaves of `s.leaves` into lists, each particle at the image nearest A's centre:
/// leaves within the softening reach of A's box (the box test of condition 2) to the close list,
/// the others to the per-particle candidates when μ > 0 (not A itself; periodic: not larger
/// than a quarter of the box on the f32 kernels) or else to the Newtonian list. Pads the
/// candidates; the tree positions of the close particles then the padding record go to `s.ck`
/// when the softened pairs are gathered.
#[inline(never)]
pub(super) fn build_lists<const P: bool>(c: &Ctx, s: &mut Scratch, a: &GroupGeom, u: &Units) {
    let tree = c.tree;
    let l = c.sides;
    let (g, gn) = (a.node, &a.shape);
    let (gc, gsize, ghmax) = (gn.com, gn.size, gn.hmax);
    let (il, im, quarter, mixed, gathered) = (u.il, u.im, u.quarter, u.mixed, u.gathered);
    s.cand.clear();
    s.open2.clear();
    s.seg.clear();
    s.len.clear();
    for &lf in &s.leaves {
        let nd = &tree.nodes[lf as usize];
        let reach = c.rk * ghmax.max(nd.hmax);
        let r2 = vec3::norm2(nearest::<P>(vec3::sub(nd.com, gc), l));
        let is_close = !beyond_reach::<P>(r2, gsize + nd.size, reach, gn, nd, l);
        if mixed {
            #[cfg(target_arch = "x86_64")]
            {
                let m = &mut s.m32;
                if is_close {
                    if gathered {
                        s.ck.extend(nd.start..nd.end);
                    }
                    let r = nd.start as usize..nd.end as usize;
                    let (xs, ms, hs) = (&tree.x[r.clone()], &tree.m[r.clone()], &tree.h[r]);
                    if gathered && u.push16 {
                        // SAFETY: `push16` only when the CPU has AVX-512 F and DQ
                        // (`pairs::avx512_on`); the three slices are one range's.
                        unsafe {
                            crate::gravity::pairs::avx512::push_leaf::<P>(
                                &mut m.close,
                                xs,
                                ms,
                                hs,
                                gc,
                                l,
                                il,
                                im,
                            )
                        };
                        continue;
                    }
                    for (i, ((x, &mj), &hj)) in xs.iter().zip(ms).zip(hs).enumerate() {
                        let d = nearest::<P>(vec3::sub(*x, gc), l);
                        if !gathered {
                            s.close.push(vec3::add(gc, d), mj, hj, nd.start + i as u32);
                        }
                        m.close.push::<true>(d, mj, hj, il, im);
                    }
                } else if c.leaf_open > 0.0 && lf != g && (!P || nd.size <= quarter) {
                    let dc = nearest::<P>(vec3::sub(nd.com, gc), l);
                    m.cand.push(dc, nd.mass, &nd.quad, il, im);
                    m.open2
                        .push((nd.size * nd.size * c.leaf_open * il * il) as f32);
                    m.node.push(lf);
                } else {
                    let r = nd.start as usize..nd.end as usize;
                    for (x, &mj) in tree.x[r.clone()].iter().zip(&tree.m[r]) {
                        let d = nearest::<P>(vec3::sub(*x, gc), l);
                        m.newton.push::<false>(d, mj, 0.0, il, im);
                    }
                }
            }
            continue;
        }
        let list = if is_close {
            &mut s.close
        } else if c.leaf_open > 0.0 && lf != g {
            let dc = nearest::<P>(vec3::sub(nd.com, gc), l);
            s.cand.push(vec3::add(gc, dc), nd.mass, &nd.quad);
            s.open2.push(nd.size * nd.size * c.leaf_open);
            s.seg.push(c.leaf_at[lf as usize]);
            s.len.push(nd.len() as u32);
            continue;
        } else {
            &mut s.newton
        };
        for j in nd.start..nd.end {
            let ju = j as usize;
            let d = nearest::<P>(vec3::sub(tree.x[ju], gc), l);
            list.push(vec3::add(gc, d), tree.m[ju], tree.h[ju], j);
        }
    }
    s.ncand = s.cand.len();
    if gathered {
        if !mixed {
            s.ck.extend_from_slice(&s.close.k);
        }
        s.ck.push(c.all.dummy());
    }
    s.cand.pad();
    s.open2.resize(s.cand.len(), 0.0);
    let _ = (il, im, quarter);
}

/// Groups per joint traversal (the f64 lanes of an AVX2 register).
pub(super) const JOINT: usize = 4;

/// One accepted node for group A: into the group expansion when s_A ≤ λ s_S, else the M2P list
/// (module docs of [`super`]); `dc` the image of S's centre nearest A's.
#[inline(always)]
fn accept(c: &Ctx, s: &mut Scratch, gn_size: f64, gc: Vec3, dc: Vec3, k: usize, u: &Units) {
    // SAFETY: k < c.wn.len() = c.tree.nodes.len() (`walk_nodes`), checked by the callers' loops.
    let (nd, size) = unsafe { (c.tree.nodes.get_unchecked(k), c.wn.get_unchecked(k).size) };
    if gn_size <= c.lambda * size {
        s.loc.push(vec3::scale(dc, -1.0), nd.mass, &nd.quad);
    } else if u.mixed {
        #[cfg(target_arch = "x86_64")]
        s.m32.far.push(dc, nd.mass, &nd.quad, u.il, u.im);
    } else {
        s.far.push(vec3::add(gc, dc), nd.mass, &nd.quad);
    }
}

/// The opening test of node k for every lane of a joint traversal: the lanes (bits) that
/// accept it, among the `live` lanes (active, k not the lane's own group). Each lane's decision is
/// that of [`traverse`] for its group, operation for operation: θ² r² > (s_A + s_S)² with r² =
/// (d_x² + d_y²) + d_z², then [`beyond_reach`] (the sphere test in open boxes, then the boxes).
trait LaneTest {
    fn accepts<const P: bool>(&self, c: &Ctx, a: &[GroupGeom], k: usize, live: u32) -> u32;
    /// The lanes active at k (`until` ≤ k) and the lanes whose own group node is k.
    #[inline(always)]
    fn lanes(&self, until: &[u32; JOINT], g: &[u32; JOINT], k: u32) -> (u32, u32) {
        let (mut active, mut own) = (0u32, 0u32);
        for i in 0..JOINT {
            active |= ((until[i] <= k) as u32) << i;
            own |= ((g[i] == k) as u32) << i;
        }
        (active, own)
    }
    /// min(until).
    #[inline(always)]
    fn next(&self, until: &[u32; JOINT]) -> u32 {
        until.iter().copied().fold(u32::MAX, u32::min)
    }
}

/// The lane test one lane at a time.
struct ScalarTest;

impl LaneTest for ScalarTest {
    #[inline(always)]
    fn accepts<const P: bool>(&self, c: &Ctx, a: &[GroupGeom], k: usize, live: u32) -> u32 {
        let w = &c.wn[k];
        let mut acc = 0u32;
        for (i, ga) in a.iter().enumerate() {
            if live & (1 << i) == 0 {
                continue;
            }
            let gn = &ga.shape;
            let dc = nearest::<P>(vec3::sub(w.com, gn.com), c.sides);
            let sizes = gn.size + w.size;
            let r2 = vec3::norm2(dc);
            if sizes * sizes < c.theta2 * r2 {
                let reach = c.rk * gn.hmax.max(w.hmax);
                if beyond_reach::<P>(r2, sizes, reach, gn, &c.tree.nodes[k], c.sides) {
                    acc |= 1 << i;
                }
            }
        }
        acc
    }
}

/// The lane test in AVX2, 4 lanes per instruction; the box test (lanes that pass condition 1
/// but not the sphere test) one lane at a time.
#[cfg(target_arch = "x86_64")]
struct Avx2Test {
    gc: [std::arch::x86_64::__m256d; 3],
    gsize: std::arch::x86_64::__m256d,
    ghmax: std::arch::x86_64::__m256d,
    l: [std::arch::x86_64::__m256d; 3],
    hl: [std::arch::x86_64::__m256d; 3],
    /// The lanes' group nodes (u32::MAX for unused lanes).
    g: std::arch::x86_64::__m128i,
}

#[cfg(target_arch = "x86_64")]
impl Avx2Test {
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2,fma")]
    unsafe fn new(c: &Ctx, a: &[GroupGeom]) -> Self {
        use std::arch::x86_64::*;
        // Unused lanes: never live, any finite values.
        let lane = |f: &dyn Fn(&GroupGeom) -> f64| {
            let mut v = [0.0; JOINT];
            for (i, ga) in a.iter().enumerate() {
                v[i] = f(ga);
            }
            _mm256_loadu_pd(v.as_ptr())
        };
        let l = c.sides;
        Avx2Test {
            gc: [
                lane(&|g| g.shape.com[0]),
                lane(&|g| g.shape.com[1]),
                lane(&|g| g.shape.com[2]),
            ],
            gsize: lane(&|g| g.shape.size),
            ghmax: lane(&|g| g.shape.hmax),
            l: [
                _mm256_set1_pd(l[0]),
                _mm256_set1_pd(l[1]),
                _mm256_set1_pd(l[2]),
            ],
            hl: [
                _mm256_set1_pd(0.5 * l[0]),
                _mm256_set1_pd(0.5 * l[1]),
                _mm256_set1_pd(0.5 * l[2]),
            ],
            g: {
                let mut g = [u32::MAX; JOINT];
                for (i, ga) in a.iter().enumerate() {
                    g[i] = ga.node;
                }
                _mm_loadu_si128(g.as_ptr().cast())
            },
        }
    }
}

/// x − g at the per-axis minimum image of `nearest`, 4 lanes (only r² is used: the sign of a
/// zero offset does not matter).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn sep<const P: bool>(
    x: f64,
    g: std::arch::x86_64::__m256d,
    l: std::arch::x86_64::__m256d,
    hl: std::arch::x86_64::__m256d,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let d = _mm256_sub_pd(_mm256_set1_pd(x), g);
    if !P {
        return d;
    }
    let nhl = _mm256_sub_pd(_mm256_setzero_pd(), hl);
    let up = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(d, hl), l);
    let dn = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(d, nhl), l);
    _mm256_add_pd(_mm256_sub_pd(d, up), dn)
}

#[cfg(target_arch = "x86_64")]
impl LaneTest for Avx2Test {
    #[inline(always)]
    fn lanes(&self, until: &[u32; JOINT], _g: &[u32; JOINT], k: u32) -> (u32, u32) {
        use std::arch::x86_64::*;
        // SAFETY: SSE2 (x86_64). Node indices and `until` ≤ the node count < 2³¹, so the signed
        // comparison is the unsigned one.
        unsafe {
            let kv = _mm_set1_epi32(k as i32);
            let u = _mm_loadu_si128(until.as_ptr().cast());
            let waiting = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpgt_epi32(u, kv))) as u32;
            let own = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(self.g, kv))) as u32;
            (!waiting & 0xf, own)
        }
    }
    #[inline(always)]
    fn next(&self, until: &[u32; JOINT]) -> u32 {
        use std::arch::x86_64::*;
        // SAFETY: an `Avx2Test` exists only where the CPU has AVX2 (so SSE4.1's min).
        unsafe {
            let u = _mm_loadu_si128(until.as_ptr().cast());
            let m = _mm_min_epu32(u, _mm_shuffle_epi32::<0b01_00_11_10>(u));
            let m = _mm_min_epu32(m, _mm_shuffle_epi32::<0b10_11_00_01>(m));
            _mm_cvtsi128_si32(m) as u32
        }
    }
    #[inline(always)]
    fn accepts<const P: bool>(&self, c: &Ctx, a: &[GroupGeom], k: usize, live: u32) -> u32 {
        use std::arch::x86_64::*;
        // SAFETY: an `Avx2Test` exists only where the CPU has AVX2 (`Avx2Test::new`).
        unsafe {
            let w = c.wn.get_unchecked(k);
            let dx = sep::<P>(w.com[0], self.gc[0], self.l[0], self.hl[0]);
            let dy = sep::<P>(w.com[1], self.gc[1], self.l[1], self.hl[1]);
            let dz = sep::<P>(w.com[2], self.gc[2], self.l[2], self.hl[2]);
            // (dx² + dy²) + dz², no FMA: the scalar `vec3::norm2`.
            let r2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                _mm256_mul_pd(dz, dz),
            );
            let sizes = _mm256_add_pd(self.gsize, _mm256_set1_pd(w.size));
            let open1 = _mm256_cmp_pd::<_CMP_LT_OQ>(
                _mm256_mul_pd(sizes, sizes),
                _mm256_mul_pd(_mm256_set1_pd(c.theta2), r2),
            );
            let pass1 = _mm256_movemask_pd(open1) as u32 & live;
            if pass1 == 0 {
                return 0;
            }
            let mut acc = 0u32;
            let mut boxes = pass1;
            if !P {
                let reach = _mm256_mul_pd(
                    _mm256_set1_pd(c.rk),
                    _mm256_max_pd(self.ghmax, _mm256_set1_pd(w.hmax)),
                );
                let d = _mm256_add_pd(reach, sizes);
                let sph = _mm256_cmp_pd::<_CMP_GE_OQ>(r2, _mm256_mul_pd(d, d));
                acc = _mm256_movemask_pd(sph) as u32 & pass1;
                boxes = pass1 & !acc;
            }
            while boxes != 0 {
                let i = boxes.trailing_zeros() as usize;
                boxes &= boxes - 1;
                let gn = &a.get_unchecked(i).shape;
                let reach = c.rk * gn.hmax.max(w.hmax);
                if super::box_box2::<P>(gn, c.tree.nodes.get_unchecked(k), c.sides) >= reach * reach
                {
                    acc |= 1 << i;
                }
            }
            acc
        }
    }
}

/// [`traverse`] for up to [`JOINT`] groups in one forward scan: lane i is *active* at node k
/// when k ≥ `until[i]`, the node after the last subtree lane i accepted or finished. At k every
/// active lane decides as its own traversal would (accept, a rejected leaf, or open); the scan
/// goes to k + 1 when some active lane opens k, else to min(until) — every inactive lane waits
/// for the end of an enclosing subtree, so min(until) ≥ skip(k). Each lane thus meets exactly
/// the nodes of its own traversal, in the same order, and builds the same lists.
pub(super) fn traverse_joint<const P: bool>(
    c: &Ctx,
    s: &mut [Scratch],
    a: &[GroupGeom],
    u: &[Units],
) {
    debug_assert!(a.len() <= JOINT && s.len() >= a.len() && u.len() == a.len());
    #[cfg(target_arch = "x86_64")]
    if c.traversal == super::Traversal::JointAvx2 {
        // SAFETY: `JointAvx2` is chosen only when the CPU has AVX2 and FMA (`walk_rule`).
        unsafe { joint_avx2::<P>(c, s, a, u) };
        return;
    }
    joint::<P, _>(c, s, a, u, &ScalarTest)
}

/// [`joint`] with the AVX2 lane test, compiled for AVX2 so that its intrinsics inline.
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline(never)]
unsafe fn joint_avx2<const P: bool>(c: &Ctx, s: &mut [Scratch], a: &[GroupGeom], u: &[Units]) {
    let t = Avx2Test::new(c, a);
    joint::<P, _>(c, s, a, u, &t)
}

#[inline(always)]
fn joint<const P: bool, T: LaneTest>(
    c: &Ctx,
    s: &mut [Scratch],
    a: &[GroupGeom],
    u: &[Units],
    t: &T,
) {
    let wn = &c.wn[..];
    let end = wn.len() as u32;
    let nl = a.len();
    assert!(nl <= JOINT && s.len() >= nl && u.len() == nl && c.tree.nodes.len() == wn.len());
    // Unused lanes wait past the end.
    let mut until = [end; JOINT];
    until[..nl].fill(0);
    let mut g = [u32::MAX; JOINT];
    for (i, ga) in a.iter().enumerate() {
        g[i] = ga.node;
    }
    let mut k = 0usize;
    while k < wn.len() {
        // SAFETY: k < wn.len().
        let w = unsafe { wn.get_unchecked(k) };
        let ku = k as u32;
        let (active, own) = t.lanes(&until, &g, ku);
        let mut rest = active;
        if w.kind != EMPTY {
            let acc = t.accepts::<P>(c, a, k, active & !own);
            let mut bits = acc;
            while bits != 0 {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                // SAFETY: only lanes < nl are ever active (the others wait past the end), and
                // a, s and u hold ≥ nl entries (asserted above).
                let (ga, si, ui) = unsafe {
                    (
                        a.get_unchecked(i),
                        s.get_unchecked_mut(i),
                        u.get_unchecked(i),
                    )
                };
                let gn = &ga.shape;
                let dc = nearest::<P>(vec3::sub(w.com, gn.com), c.sides);
                accept(c, si, gn.size, gn.com, dc, k, ui);
                until[i & (JOINT - 1)] = w.skip;
            }
            rest &= !acc;
            if w.kind != LEAF && rest != 0 {
                // Opened by the remaining active lanes: they stay active at k + 1.
                k += 1;
                continue;
            }
            let mut bits = rest;
            while bits != 0 {
                let i = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                // SAFETY: as above.
                unsafe { s.get_unchecked_mut(i) }.leaves.push(ku);
            }
        }
        let mut bits = rest;
        while bits != 0 {
            let i = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            until[i & (JOINT - 1)] = w.skip;
        }
        k = t.next(&until) as usize;
    }
}
