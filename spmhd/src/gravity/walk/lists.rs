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
