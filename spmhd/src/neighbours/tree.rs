//! A kd-tree over the particles for neighbour search (any h distribution) and self-gravity.
//!
//! **Split rule.** A node with more than [`LEAF_SIZE`] particles is cut along the longest side of its
//! particles' bounding box at the *median* particle (half of the particles each side). Phantom cuts at
//! the centre of mass (`kdtree.F90`, spec collapse.md §3.1) and falls back to halving by index when
//! all particles land on one side. The median is chosen here because (i) with equal-mass particles
//! — every set-up of this project — the median *is* the mass-weighted median, so both children hold
//! half the mass as with a mass-centred cut on a smooth distribution; (ii) the depth is exactly
//! ⌈log₂(N/10)⌉ whatever the density contrast (10⁶ in a collapse), so the build is O(N log N) in the
//! worst case (`select_nth_unstable` is linear) and the node count is known in advance, which lets
//! the two halves be built in parallel into disjoint slices of one node array (pre-order layout).
//!
//! **Per node**: particle range (in tree order), mass M, centre of mass x_c, the traceless quadrupole
//! Q_ij = Σ m (3 d_i d_j − d² δ_ij) about x_c (d = x − x_c), the bounding box, the size
//! s = an upper bound on max |x − x_c| (radius about the COM, as Phantom's `size`), and h_max.
//!
//! **Refit or rebuild.** [`Tree::refit`] keeps the topology and recomputes every moment, box, size and
//! h_max from new positions/h in O(N): all queries stay *exact* (boxes are recomputed), only the tree
//! quality (tight, balanced nodes) degrades as particles drift across node boundaries. Use it for
//! the density iterations of one step (h changes, x does not) and for predictor sub-steps; rebuild
//! ([`Tree::build`]) once per step after the drift, as Phantom does (it rebuilds every step and
//! disables its update, `neigh_kdtree.f90:198-204`). A periodic particle that crosses the boundary
//! is re-wrapped by refit and makes its leaf span the box: still exact, but slow, so rebuild.
//!
//! **Periodic boxes** use the per-axis minimum image ([`Domain::nearest`] on wrapped positions),
//! for particle pairs and for node distances alike.
use crate::error::{invalid, Result, SpmhdError};
use crate::neighbours::Domain;
use crate::vec3::Vec3;
use rayon::prelude::*;

/// Largest number of particles in a leaf (Phantom's `minpart`, `config.F90:113`).
pub const LEAF_SIZE: usize = 10;

/// Subtrees larger than this are built in parallel.
const PAR_BUILD: usize = 8192;

/// One kd-tree node. `left == 0` marks a leaf (the root is node 0, so no child is ever 0).
///
/// Laid out (`repr(C)`, 64-byte aligned) so that the gravity walk's opening test reads one cache
/// line (range, children, centre of mass, size, h_max), the box test the next, and only an
/// accepted node the mass and quadrupole (the walk's time went to node loads, issue 11).
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug, Default)]
pub struct Node {
    /// First particle (tree order).
    pub start: u32,
    /// One past the last particle (tree order).
    pub end: u32,
    /// Left child index, or 0 for a leaf.
    pub left: u32,
    /// Right child index, or 0 for a leaf.
    pub right: u32,
    /// Centre of mass (the box centre if the node has no mass).
    pub com: Vec3,
    /// Upper bound on the distance of any particle from `com`.
    pub size: f64,
    /// Largest h of the node's particles.
    pub hmax: f64,
    pub lo: Vec3,
    pub hi: Vec3,
    pub mass: f64,
    /// Traceless quadrupole about `com`: xx, xy, xz, yy, yz, zz.
    pub quad: [f64; 6],
}

impl Node {
    #[inline(always)]
    pub fn is_leaf(&self) -> bool {
        self.left == 0
    }
    #[inline(always)]
    pub fn len(&self) -> usize {
        (self.end - self.start) as usize
    }
    #[inline(always)]
    pub fn is_empty(&self) -> bool {
        self.end == self.start
    }
    #[inline(always)]
    pub fn centre(&self) -> Vec3 {
        [
            0.5 * (self.lo[0] + self.hi[0]),
            0.5 * (self.lo[1] + self.hi[1]),
            0.5 * (self.lo[2] + self.hi[2]),
        ]
    }
    #[inline(always)]
    pub fn half(&self) -> Vec3 {
        [
            0.5 * (self.hi[0] - self.lo[0]),
            0.5 * (self.hi[1] - self.lo[1]),
            0.5 * (self.hi[2] - self.lo[2]),
        ]
    }
}

/// Which pairs a neighbour list holds (both include the particle itself, r = 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Search {
    /// |r_ab| < R h_a (the density loop).
    Gather,
    /// |r_ab| < R max(h_a, h_b) (the force loop).
    GatherScatter,
}

/// Neighbour lists in compressed-sparse-row form: the neighbours of the i-th queried particle
/// are `indices[offsets[i]..offsets[i + 1]]` (original particle indices, in tree order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NeighbourLists {
    pub offsets: Vec<usize>,
    pub indices: Vec<u32>,
}

impl NeighbourLists {
    pub fn of(&self, i: usize) -> &[u32] {
        &self.indices[self.offsets[i]..self.offsets[i + 1]]
    }
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The kd-tree with particle data copied in tree order.
#[derive(Clone, Debug)]
pub struct Tree {
    pub nodes: Vec<Node>,
    /// Tree position → original particle index.
    pub order: Vec<u32>,
    /// Wrapped positions, masses and h in tree order.
    pub x: Vec<Vec3>,
    pub m: Vec<f64>,
    pub h: Vec<f64>,
    pub domain: Domain,
}

/// Number of nodes of the subtree over n particles: (count(n), count(n + 1)), in O(log n).
fn count_pair(n: usize) -> (usize, usize) {
    if n < LEAF_SIZE {
        return (1, 1);
    }
    if n == LEAF_SIZE {
        return (1, 3);
    }
    let k = n / 2;
    let (ck, ck1) = count_pair(k);
    if n & 1 == 0 {
        (1 + 2 * ck, 1 + ck + ck1)
    } else {
        (1 + ck + ck1, 1 + 2 * ck1)
    }
}

/// Number of nodes of the subtree over n particles (left half n/2, right half n − n/2).
pub fn node_count(n: usize) -> usize {
    count_pair(n).0
}

fn check_inputs(x: &[Vec3], m: &[f64], h: &[f64]) -> Result<()> {
    if m.len() != x.len() || h.len() != x.len() {
        return Err(invalid(
            "tree input lengths",
            format!("x {}, m {}, h {}", x.len(), m.len(), h.len()),
            "positions, masses and h must have one entry per particle",
        ));
    }
    if x.len() >= u32::MAX as usize {
        return Err(invalid("particle count", x.len(), "must be < 2³²−1"));
    }
    // The first bad particle, found in parallel (this runs at every build and refit).
    let bad = |i: usize| {
        !(x[i].iter().all(|v| v.is_finite())
            && m[i].is_finite()
            && m[i] >= 0.0
            && h[i].is_finite()
            && h[i] > 0.0)
    };
    if let Some(i) = (0..x.len())
        .into_par_iter()
        .with_min_len(4096)
        .find_first(|&i| bad(i))
    {
        let p = &x[i];
        if let Some(&v) = p.iter().find(|v| !v.is_finite()) {
            return Err(SpmhdError::BadParticle {
                index: i,
                what: "position",
                value: v,
            });
        }
        if !(m[i].is_finite() && m[i] >= 0.0) {
            return Err(SpmhdError::BadParticle {
                index: i,
                what: "mass",
                value: m[i],
            });
        }
        if !(h[i].is_finite() && h[i] > 0.0) {
            return Err(SpmhdError::BadParticle {
                index: i,
                what: "h",
                value: h[i],
            });
        }
    }
    Ok(())
}

fn bbox(x: &[Vec3], idx: &[u32]) -> (Vec3, Vec3) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for &i in idx {
        let p = x[i as usize];
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    (lo, hi)
}

/// Build the topology of the subtree `nodes` (pre-order) over `perm` (positions start..).
fn build_rec(nodes: &mut [Node], perm: &mut [u32], start: usize, index: usize, x: &[Vec3]) {
    let n = perm.len();
    let node = &mut nodes[0];
    node.start = start as u32;
    node.end = (start + n) as u32;
    if n <= LEAF_SIZE {
        node.left = 0;
        node.right = 0;
        return;
    }
    let (lo, hi) = bbox(x, perm);
    let mut axis = 0;
    for d in 1..3 {
        if hi[d] - lo[d] > hi[axis] - lo[axis] {
            axis = d;
        }
    }
    let half = n / 2;
    perm.select_nth_unstable_by(half, |&a, &b| {
        x[a as usize][axis].total_cmp(&x[b as usize][axis])
    });
    let nl = node_count(half);
    node.left = (index + 1) as u32;
    node.right = (index + 1 + nl) as u32;
    let (lp, rp) = perm.split_at_mut(half);
    let (ln, rn) = nodes[1..].split_at_mut(nl);
    if n > PAR_BUILD {
        rayon::join(
            || build_rec(ln, lp, start, index + 1, x),
            || build_rec(rn, rp, start + half, index + 1 + nl, x),
        );
    } else {
        build_rec(ln, lp, start, index + 1, x);
        build_rec(rn, rp, start + half, index + 1 + nl, x);
    }
}

/// Moments of the subtree `nodes` (pre-order, `nodes[0]` has global index `index`), bottom-up.
fn moments_rec(nodes: &mut [Node], index: usize, x: &[Vec3], m: &[f64], h: &[f64]) {
    if nodes[0].is_leaf() {
        leaf_moments(&mut nodes[0], x, m, h);
        return;
    }
    let split = nodes[0].right as usize - index;
    let (me, rest) = nodes.split_first_mut().unwrap();
    let (ln, rn) = rest.split_at_mut(split - 1);
    if me.len() > PAR_BUILD {
        rayon::join(
            || moments_rec(ln, index + 1, x, m, h),
            || moments_rec(rn, index + split, x, m, h),
        );
    } else {
        moments_rec(ln, index + 1, x, m, h);
        moments_rec(rn, index + split, x, m, h);
    }
    combine(me, &ln[0], &rn[0]);
}

fn leaf_moments(node: &mut Node, x: &[Vec3], m: &[f64], h: &[f64]) {
    let (s, e) = (node.start as usize, node.end as usize);
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut mass = 0.0;
    let mut mx = [0.0; 3];
    let mut hmax: f64 = 0.0;
    for k in s..e {
        for d in 0..3 {
            lo[d] = lo[d].min(x[k][d]);
            hi[d] = hi[d].max(x[k][d]);
            mx[d] += m[k] * x[k][d];
        }
        mass += m[k];
        hmax = hmax.max(h[k]);
    }
    let com = if mass > 0.0 {
        [mx[0] / mass, mx[1] / mass, mx[2] / mass]
    } else {
        [
            0.5 * (lo[0] + hi[0]),
            0.5 * (lo[1] + hi[1]),
            0.5 * (lo[2] + hi[2]),
        ]
    };
    let mut quad = [0.0; 6];
    let mut size2: f64 = 0.0;
    for k in s..e {
        let d = crate::vec3::sub(x[k], com);
        let d2 = crate::vec3::norm2(d);
        size2 = size2.max(d2);
        add_quad(&mut quad, m[k], d, d2);
    }
    node.mass = mass;
    node.com = com;
    node.quad = quad;
    node.size = size2.sqrt();
    node.lo = lo;
    node.hi = hi;
    node.hmax = hmax;
}

#[inline(always)]
fn add_quad(q: &mut [f64; 6], m: f64, d: Vec3, d2: f64) {
    q[0] += m * (3.0 * d[0] * d[0] - d2);
    q[1] += m * 3.0 * d[0] * d[1];
    q[2] += m * 3.0 * d[0] * d[2];
    q[3] += m * (3.0 * d[1] * d[1] - d2);
    q[4] += m * 3.0 * d[1] * d[2];
    q[5] += m * (3.0 * d[2] * d[2] - d2);
}

/// Parent moments from the children: parallel-axis shift of the quadrupoles to the new COM.
fn combine(me: &mut Node, l: &Node, r: &Node) {
    let mass = l.mass + r.mass;
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    for d in 0..3 {
        lo[d] = l.lo[d].min(r.lo[d]);
        hi[d] = l.hi[d].max(r.hi[d]);
    }
    let com = if mass > 0.0 {
        let mut c = [0.0; 3];
        for d in 0..3 {
            c[d] = (l.mass * l.com[d] + r.mass * r.com[d]) / mass;
        }
        c
    } else {
        [
            0.5 * (lo[0] + hi[0]),
            0.5 * (lo[1] + hi[1]),
            0.5 * (lo[2] + hi[2]),
        ]
    };
    let mut quad = [0.0; 6];
    let mut size: f64 = 0.0;
    for c in [l, r] {
        let d = crate::vec3::sub(c.com, com);
        let d2 = crate::vec3::norm2(d);
        for k in 0..6 {
            quad[k] += c.quad[k];
        }
        add_quad(&mut quad, c.mass, d, d2);
        size = size.max(d2.sqrt() + c.size);
    }
    // The box corners also bound the size; keep the smaller bound.
    let mut corner2 = 0.0;
    for d in 0..3 {
        let e = (com[d] - lo[d]).max(hi[d] - com[d]);
        corner2 += e * e;
    }
    me.mass = mass;
    me.com = com;
    me.quad = quad;
    me.size = size.min(corner2.sqrt());
    me.lo = lo;
    me.hi = hi;
    me.hmax = l.hmax.max(r.hmax);
}

impl Tree {
    /// Build over positions `x` (wrapped into the box on periodic axes), masses `m` ≥ 0 and
    /// smoothing lengths `h` > 0. O(N log N), parallel over subtrees.
    pub fn build(x: &[Vec3], m: &[f64], h: &[f64], domain: &Domain) -> Result<Tree> {
        check_inputs(x, m, h)?;
        let n = x.len();
        if n == 0 {
            return Err(invalid("particle count", 0, "a tree needs particles"));
        }
        let xw: Vec<Vec3> = x.par_iter().map(|&p| domain.wrap(p)).collect();
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut nodes = vec![Node::default(); node_count(n)];
        build_rec(&mut nodes, &mut order, 0, 0, &xw);
        let mut tree = Tree {
            nodes,
            order,
            x: Vec::new(),
            m: Vec::new(),
            h: Vec::new(),
            domain: domain.clone(),
        };
        tree.fill(&xw, m, h);
        Ok(tree)
    }

    /// Copy the particle data in tree order (x already wrapped) and compute every node's moments.
    fn fill(&mut self, xw: &[Vec3], m: &[f64], h: &[f64]) {
        self.x = self.order.par_iter().map(|&i| xw[i as usize]).collect();
        self.m = self.order.par_iter().map(|&i| m[i as usize]).collect();
        self.h = self.order.par_iter().map(|&i| h[i as usize]).collect();
        moments_rec(&mut self.nodes, 0, &self.x, &self.m, &self.h);
    }

    /// Keep the topology, update every node from new positions, masses and h (original order).
    /// O(N); queries stay exact (see the module docs for when to rebuild instead).
    pub fn refit(&mut self, x: &[Vec3], m: &[f64], h: &[f64]) -> Result<()> {
        check_inputs(x, m, h)?;
        if x.len() != self.order.len() {
            return Err(invalid(
                "refit particle count",
                x.len(),
                &format!("the tree was built over {} particles", self.order.len()),
            ));
        }
        // In place: the wrap and the gather in tree order in one pass per array.
        let (order, domain) = (&self.order, &self.domain);
        self.x
            .par_iter_mut()
            .zip(order.par_iter())
            .with_min_len(4096)
            .for_each(|(y, &i)| *y = domain.wrap(x[i as usize]));
        self.m
            .par_iter_mut()
            .zip(order.par_iter())
            .with_min_len(4096)
            .for_each(|(y, &i)| *y = m[i as usize]);
        self.h
            .par_iter_mut()
            .zip(order.par_iter())
            .with_min_len(4096)
            .for_each(|(y, &i)| *y = h[i as usize]);
        moments_rec(&mut self.nodes, 0, &self.x, &self.m, &self.h);
        Ok(())
    }

    /// Update only h (and the h_max of every node) after a density iteration, O(N).
    pub fn refit_h(&mut self, h: &[f64]) -> Result<()> {
        if h.len() != self.order.len() {
            return Err(invalid(
                "refit_h length",
                h.len(),
                &format!("the tree was built over {} particles", self.order.len()),
            ));
        }
        if let Some((i, &v)) = h
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && **v > 0.0))
        {
            return Err(SpmhdError::BadParticle {
                index: i,
                what: "h",
                value: v,
            });
        }
        self.h = self.order.par_iter().map(|&i| h[i as usize]).collect();
        for k in (0..self.nodes.len()).rev() {
            let nd = self.nodes[k];
            self.nodes[k].hmax = if nd.is_leaf() {
                self.h[nd.start as usize..nd.end as usize]
                    .iter()
                    .fold(0.0, |a: f64, &b| a.max(b))
            } else {
                self.nodes[nd.left as usize]
                    .hmax
                    .max(self.nodes[nd.right as usize].hmax)
            };
        }
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.order.len()
    }
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// Squared distance from point p to the node's box (minimum image on periodic axes).
    #[inline(always)]
    pub fn box_distance2(&self, p: Vec3, node: &Node) -> f64 {
        let c = node.centre();
        let hw = node.half();
        let d = self.domain.nearest(crate::vec3::sub(p, c));
        let mut s = 0.0;
        for k in 0..3 {
            let e = (d[k].abs() - hw[k]).max(0.0);
            s += e * e;
        }
        s
    }

    /// Squared distance between two node boxes (minimum image on periodic axes).
    #[inline(always)]
    pub fn box_box_distance2(&self, a: &Node, b: &Node) -> f64 {
        let d = self
            .domain
            .nearest(crate::vec3::sub(a.centre(), b.centre()));
        let (ha, hb) = (a.half(), b.half());
        let mut s = 0.0;
        for k in 0..3 {
            let e = (d[k].abs() - ha[k] - hb[k]).max(0.0);
            s += e * e;
        }
        s
    }

    /// Call `f(tree_position, dx, r²)` for every particle within `radius(h_node_max)` of p, where the
    /// pruning radius of a node is `reach(node.hmax)` and the pair test is `r² < pair2(h_b)`.
    /// `WRAP = false` skips the minimum image: exact when the query ball lies inside the box on
    /// every periodic axis (no image of any particle is then within reach, and a separation
    /// shorter than half a side is the one `nearest` returns unchanged), so the found set, its
    /// order and every dx are the same bits either way.
    #[inline]
    fn visit<const WRAP: bool>(
        &self,
        p: Vec3,
        reach: impl Fn(f64) -> f64,
        pair2: impl Fn(f64) -> f64,
        stack: &mut Vec<u32>,
        mut f: impl FnMut(usize, Vec3, f64),
    ) {
        stack.clear();
        stack.push(0);
        while let Some(k) = stack.pop() {
            let nd = &self.nodes[k as usize];
            let r = reach(nd.hmax);
            let d2 = if WRAP {
                self.box_distance2(p, nd)
            } else {
                direct_box_distance2(p, nd)
            };
            if d2 >= r * r {
                continue;
            }
            if nd.is_leaf() {
                for j in nd.start as usize..nd.end as usize {
                    let d = crate::vec3::sub(p, self.x[j]);
                    let dx = if WRAP { self.domain.nearest(d) } else { d };
                    let r2 = crate::vec3::norm2(dx);
                    if r2 < pair2(self.h[j]) {
                        f(j, dx, r2);
                    }
                }
            } else {
                stack.push(nd.right);
                stack.push(nd.left);
            }
        }
    }

    /// Neighbours of the particles `active` (original indices) within `radius`·h (R of the kernel):
    /// |r_ab| < R h_a ([`Search::Gather`]) or |r_ab| < R max(h_a, h_b) ([`Search::GatherScatter`]),
    /// in CSR form, the particle itself included. Errors if R h exceeds half a periodic side.
    pub fn neighbours(
        &self,
        active: &[usize],
        radius: f64,
        search: Search,
    ) -> Result<NeighbourLists> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(invalid("kernel radius", radius, "must be > 0"));
        }
        let hmax_all = self.nodes[0].hmax;
        for d in 0..3 {
            if self.domain.periodic[d] {
                let reach = radius * hmax_all;
                if reach > 0.5 * self.domain.side(d) {
                    return Err(SpmhdError::BoxTooSmall {
                        axis: d,
                        side: self.domain.side(d),
                        reach,
                    });
                }
            }
        }
        // Tree position of each original index, for the positions and h of the queried particles.
        let n = self.len();
        if let Some(&a) = active.iter().find(|&&a| a >= n) {
            return Err(invalid(
                "active particle",
                a,
                &format!("only {n} particles in the tree"),
            ));
        }
        let mut rank = vec![0u32; n];
        for (k, &i) in self.order.iter().enumerate() {
            rank[i as usize] = k as u32;
        }
        const CHUNK: usize = 512;
        let parts: Vec<(Vec<usize>, Vec<u32>)> = active
            .par_chunks(CHUNK)
            .map(|chunk| {
                let mut stack = Vec::with_capacity(64);
                let mut counts = Vec::with_capacity(chunk.len());
                let mut idx = Vec::with_capacity(chunk.len() * 64);
                for &a in chunk {
                    let ka = rank[a] as usize;
                    let (p, ha) = (self.x[ka], self.h[ka]);
                    let before = idx.len();
                    let rha = radius * ha;
                    match search {
                        Search::Gather => self.visit::<true>(
                            p,
                            |_| rha,
                            |_| rha * rha,
                            &mut stack,
                            |j, _, _| idx.push(self.order[j]),
                        ),
                        Search::GatherScatter => self.visit::<true>(
                            p,
                            |hn| radius * hn.max(ha),
                            |hb| {
                                let r = radius * hb.max(ha);
                                r * r
                            },
                            &mut stack,
                            |j, _, _| idx.push(self.order[j]),
                        ),
                    }
                    counts.push(idx.len() - before);
                }
                (counts, idx)
            })
            .collect();
        let total: usize = parts.iter().map(|p| p.1.len()).sum();
        let mut offsets = Vec::with_capacity(active.len() + 1);
        let mut indices = Vec::with_capacity(total);
        offsets.push(0);
        for (counts, idx) in parts {
            for c in counts {
                offsets.push(offsets.last().unwrap() + c);
            }
            indices.extend_from_slice(&idx);
        }
        Ok(NeighbourLists { offsets, indices })
    }
}

/// Squared distance from p to the node's box without images (see `Tree::visit`).
#[inline(always)]
fn direct_box_distance2(p: Vec3, node: &Node) -> f64 {
    let (c, hw) = (node.centre(), node.half());
    let mut s = 0.0;
    for k in 0..3 {
        let e = ((p[k] - c[k]).abs() - hw[k]).max(0.0);
        s += e * e;
    }
    s
}

/// The kd-tree as a fixed-radius [`crate::neighbours::NeighbourSearch`] (`[physics] neighbours =
/// "tree"`): built over positions only (unit masses and h, which a radius query does not read),
/// queried by the same pruned walk as [`Tree::neighbours`]. Candidates come in tree order (fixed
/// by the build), not the cell list's order, so sums over them agree with the cell list's to
/// rounding, not bitwise.
#[derive(Clone, Debug)]
pub struct TreeSearch {
    tree: Tree,
    reach: f64,
}

impl crate::neighbours::NeighbourSearch for TreeSearch {
    fn build(x: &[Vec3], domain: &Domain, reach: f64, _min_radius: f64) -> Result<Self> {
        if !(reach.is_finite() && reach > 0.0) {
            return Err(invalid("neighbour reach", reach, "must be > 0"));
        }
        for d in 0..3 {
            if domain.periodic[d] && reach > 0.5 * domain.side(d) {
                return Err(SpmhdError::BoxTooSmall {
                    axis: d,
                    side: domain.side(d),
                    reach,
                });
            }
        }
        let n = x.len();
        let tree = Tree::build(x, &vec![1.0; n], &vec![1.0; n], domain)?;
        Ok(TreeSearch { tree, reach })
    }
    fn reach(&self) -> f64 {
        self.reach
    }
    fn for_each_within<F: FnMut(usize, Vec3, f64)>(&self, p: Vec3, radius: f64, mut f: F) {
        // One walk stack per thread, kept between queries (a query is ~1 µs; an allocation
        // per query was a measurable part of it).
        thread_local! {
            static STACK: std::cell::RefCell<Vec<u32>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        let dom = &self.tree.domain;
        let p = dom.wrap(p);
        let order = &self.tree.order;
        let inside = (0..3)
            .all(|d| !dom.periodic[d] || (p[d] - radius >= dom.lo[d] && p[d] + radius < dom.hi[d]));
        STACK.with(|s| {
            // A nested query (from inside `f`) would find the stack borrowed: give it its own.
            let mut own = Vec::new();
            let mut guard = s.try_borrow_mut();
            let stack = match guard.as_mut() {
                Ok(v) => &mut **v,
                Err(_) => &mut own,
            };
            let g = |j: usize, dx, r2| f(order[j] as usize, dx, r2);
            if inside {
                self.tree
                    .visit::<false>(p, |_| radius, |_| radius * radius, stack, g);
            } else {
                self.tree
                    .visit::<true>(p, |_| radius, |_| radius * radius, stack, g);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours::CellList;

    use crate::gravity::problems::uniform;

    #[test]
    fn node_count_matches_the_build() {
        for n in [1, 9, 10, 11, 20, 21, 22, 99, 1000, 12345] {
            let mut want = 0usize;
            fn rec(n: usize, c: &mut usize) {
                *c += 1;
                if n > LEAF_SIZE {
                    rec(n / 2, c);
                    rec(n - n / 2, c);
                }
            }
            rec(n, &mut want);
            assert_eq!(node_count(n), want, "n = {n}");
        }
    }

    /// Particles: uniform in the box, or condensed (ρ ∝ r⁻² about the box centre); h either
    /// uniform-ish or spanning a factor `h_range` log-uniformly.
    fn particles(n: usize, d: &Domain, condensed: bool, h_range: f64) -> (Vec<Vec3>, Vec<f64>) {
        let mut s = 3;
        let c = [
            0.5 * (d.lo[0] + d.hi[0]),
            0.5 * (d.lo[1] + d.hi[1]),
            0.5 * (d.lo[2] + d.hi[2]),
        ];
        let mut x = Vec::with_capacity(n);
        while x.len() < n {
            let u = [uniform(&mut s), uniform(&mut s), uniform(&mut s)];
            let p = if condensed {
                // r uniform in [0, 0.45 L_min) gives ρ ∝ r⁻²; random direction.
                let r = 0.45 * (0..3).map(|k| d.side(k)).fold(f64::INFINITY, f64::min) * u[0];
                let ct = 2.0 * u[1] - 1.0;
                let st = (1.0 - ct * ct).sqrt();
                let ph = 2.0 * std::f64::consts::PI * u[2];
                [
                    c[0] + r * st * ph.cos(),
                    c[1] + r * st * ph.sin(),
                    c[2] + r * ct,
                ]
            } else {
                [
                    d.lo[0] + u[0] * d.side(0),
                    d.lo[1] + u[1] * d.side(1),
                    d.lo[2] + u[2] * d.side(2),
                ]
            };
            x.push(p);
        }
        let h0 = 0.05;
        let h = (0..n)
            .map(|_| h0 * h_range.powf(uniform(&mut s) - 1.0))
            .collect();
        (x, h)
    }

    fn brute(x: &[Vec3], h: &[f64], d: &Domain, a: usize, r: f64, s: Search) -> Vec<u32> {
        let mut v: Vec<u32> = (0..x.len())
            .filter(|&b| {
                let dx = d.nearest(crate::vec3::sub(x[a], x[b]));
                let hh = match s {
                    Search::Gather => h[a],
                    Search::GatherScatter => h[a].max(h[b]),
                };
                crate::vec3::norm2(dx) < (r * hh) * (r * hh)
            })
            .map(|b| b as u32)
            .collect();
        v.sort_unstable();
        v
    }

    fn compare(d: &Domain, condensed: bool, h_range: f64) {
        let n = 4000;
        let (x, h) = particles(n, d, condensed, h_range);
        let m = vec![1.0; n];
        let tree = Tree::build(&x, &m, &h, d).unwrap();
        let active: Vec<usize> = (0..n).step_by(3).collect();
        let r = 2.0;
        let mut pairs = 0;
        for s in [Search::Gather, Search::GatherScatter] {
            let lists = tree.neighbours(&active, r, s).unwrap();
            assert_eq!(lists.len(), active.len());
            for (i, &a) in active.iter().enumerate() {
                let mut got = lists.of(i).to_vec();
                got.sort_unstable();
                assert_eq!(got, brute(&x, &h, d, a, r, s), "particle {a} {s:?}");
                pairs += got.len();
            }
        }
        // Against the existing cell list (gather), built for the largest reach.
        let reach = r * h.iter().cloned().fold(0.0, f64::max);
        let cl = CellList::build(&x, d, reach, 0.5 * reach).unwrap();
        let lists = tree.neighbours(&active, r, Search::Gather).unwrap();
        for (i, &a) in active.iter().enumerate() {
            let mut want = Vec::new();
            cl.for_each_within(d.wrap(x[a]), r * h[a], |j, _, _| want.push(j as u32));
            want.sort_unstable();
            let mut got = lists.of(i).to_vec();
            got.sort_unstable();
            assert_eq!(got, want, "cell list, particle {a}");
        }
        eprintln!(
            "tree lists = brute force = cell list: {pairs} pairs (periodic {:?}, condensed {condensed}, h range {h_range})",
            d.periodic
        );
    }

    #[test]
    fn neighbours_match_brute_force_and_cell_list() {
        let mut open = Domain::periodic_box([-0.5, -0.4, -0.3], [0.5, 0.6, 0.5]);
        open.periodic = [false; 3];
        let per = Domain::periodic_box([-0.5, -0.4, -0.3], [0.5, 0.6, 0.5]);
        for d in [&open, &per] {
            compare(d, false, 1.0);
            // h over a factor 30 (strongly non-uniform) and a condensed ρ ∝ r⁻² distribution.
            compare(d, false, 30.0);
            compare(d, true, 30.0);
        }
        let mut mixed = per.clone();
        mixed.periodic = [true, false, true];
        compare(&mixed, true, 10.0);
    }

    #[test]
    fn moments_are_those_of_the_particles() {
        let d = Domain::periodic_box([0.0; 3], [1.0; 3]);
        let (x, h) = particles(3000, &d, true, 5.0);
        let mut s = 11;
        let m: Vec<f64> = (0..x.len()).map(|_| 0.5 + uniform(&mut s)).collect();
        let tree = Tree::build(
            &x,
            &m,
            &h,
            &Domain {
                periodic: [false; 3],
                ..d
            },
        )
        .unwrap();
        let mut worst: f64 = 0.0;
        for nd in &tree.nodes {
            let r = nd.start as usize..nd.end as usize;
            assert!(nd.len() <= LEAF_SIZE || !nd.is_leaf());
            let mass: f64 = tree.m[r.clone()].iter().sum();
            let mut com = [0.0; 3];
            for k in r.clone() {
                crate::vec3::axpy(&mut com, tree.m[k] / mass, tree.x[k]);
            }
            let mut q = [0.0; 6];
            let mut smax: f64 = 0.0;
            let mut hmax: f64 = 0.0;
            for k in r.clone() {
                let dd = crate::vec3::sub(tree.x[k], com);
                let d2 = crate::vec3::norm2(dd);
                smax = smax.max(d2.sqrt());
                hmax = hmax.max(tree.h[k]);
                add_quad(&mut q, tree.m[k], dd, d2);
            }
            worst = worst.max((nd.mass - mass).abs() / mass);
            for k in 0..3 {
                worst = worst.max((nd.com[k] - com[k]).abs());
            }
            let qs = q.iter().map(|v| v.abs()).fold(0.0, f64::max).max(1e-300);
            for k in 0..6 {
                worst = worst.max((nd.quad[k] - q[k]).abs() / qs);
            }
            assert!(nd.size >= smax * (1.0 - 1e-12), "size bound");
            assert_eq!(nd.hmax, hmax);
            assert!((nd.quad[0] + nd.quad[3] + nd.quad[5]).abs() <= 1e-10 * qs);
        }
        eprintln!("node moments vs direct sums: worst relative difference {worst:.2e} (tol 1e-11)");
        assert!(worst < 1e-11);
    }

    #[test]
    fn refit_keeps_lists_exact() {
        let mut d = Domain::periodic_box([0.0; 3], [1.0; 3]);
        d.periodic = [false; 3];
        let (mut x, h) = particles(3000, &d, false, 3.0);
        let m = vec![1.0; x.len()];
        let mut tree = Tree::build(&x, &m, &h, &d).unwrap();
        let mut s = 5;
        for p in x.iter_mut() {
            for k in 0..3 {
                p[k] += 0.03 * (uniform(&mut s) - 0.5);
            }
        }
        let h2: Vec<f64> = h.iter().map(|v| v * 1.1).collect();
        tree.refit(&x, &m, &h2).unwrap();
        let active: Vec<usize> = (0..x.len()).step_by(5).collect();
        let lists = tree
            .neighbours(&active, 2.0, Search::GatherScatter)
            .unwrap();
        for (i, &a) in active.iter().enumerate() {
            let mut got = lists.of(i).to_vec();
            got.sort_unstable();
            assert_eq!(got, brute(&x, &h2, &d, a, 2.0, Search::GatherScatter));
        }
        // h alone (after a density iteration): h_max of every node follows.
        let h3: Vec<f64> = h2
            .iter()
            .enumerate()
            .map(|(i, v)| v * (0.7 + 0.1 * (i % 7) as f64))
            .collect();
        tree.refit_h(&h3).unwrap();
        let lists = tree
            .neighbours(&active, 2.0, Search::GatherScatter)
            .unwrap();
        for (i, &a) in active.iter().enumerate() {
            let mut got = lists.of(i).to_vec();
            got.sort_unstable();
            assert_eq!(got, brute(&x, &h3, &d, a, 2.0, Search::GatherScatter));
        }
        eprintln!(
            "refit after drift + h change, then refit_h: lists exact for {} particles",
            active.len()
        );
    }

    #[test]
    fn bad_inputs_are_named() {
        let d = Domain::periodic_box([0.0; 3], [1.0; 3]);
        let e = Tree::build(
            &[[0.1; 3], [0.2, f64::NAN, 0.0]],
            &[1.0, 1.0],
            &[0.1, 0.1],
            &d,
        )
        .unwrap_err();
        assert!(e.to_string().contains("particle 1"), "{e}");
        let e = Tree::build(&[[0.1; 3]], &[1.0], &[-0.1], &d).unwrap_err();
        assert!(e.to_string().contains("h = -0.1"), "{e}");
        let t = Tree::build(&[[0.1; 3], [0.5; 3]], &[1.0, 1.0], &[0.3, 0.3], &d).unwrap();
        let e = t.neighbours(&[0], 2.0, Search::Gather).unwrap_err();
        assert!(e.to_string().contains("axis 0"), "{e}");
    }
}
