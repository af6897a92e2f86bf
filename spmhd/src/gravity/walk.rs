//! The tree walk: one walk per group of particles; far nodes through a group expansion or per
//! particle, near particles exactly.
//!
//! For a target group A (module [`super::groups`]: the largest node with ≤
//! [`WalkTuning::group_size`] particles, or in block steps' partial evaluations the largest with
//! ≤ that many *active* particles, with the centre, size, box and h_max of its active particles;
//! below, "A's" geometry is that one) the walk starts at the root. A node S is **accepted** (its multipole used whole) when both
//!
//! 1. θ² r² > (s_A + s_S)², r the distance between the centres of mass of A and S — Phantom's
//!    criterion with θ = `tree_accuracy` (`kdtree.F90:1673-1675`, collapse.md §3.2). Since
//!    |x_a − x_c,S| ≥ r − s_A, every particle of A sees S under s_S/|x_a − x_c,S| <
//!    θ s_S/(s_S + (1 − θ) s_A) ≤ θ, the Barnes–Hut angle;
//! 2. every particle pair of A and S is farther apart than R max(h_max,A, h_max,S) — shown by the
//!    spheres about the centres of mass (r − s_A − s_S ≥ R h_max, no further node load) or else by
//!    the boxes (periodic: the boxes only) — so no pair within the softening reach is ever
//!    approximated and every softened pair (every SPH neighbour) is computed directly (the
//!    purpose of Phantom's second condition).
//!
//! The traversal is a forward scan over a packed copy of the tree's pre-order node array (centre
//! of mass, size, h_max and a skip pointer to the first node after the subtree): an opened node
//! continues at k + 1, an accepted or finished one at its skip pointer, with no stack (module
//! `lists`, with the list building). A joint scan of 4 groups at once, with the opening test in
//! AVX2, was tried: 20 % fewer traversal instructions but ≈ 3 % more time (`BENCHMARKS.md`,
//! `gwalk3`), so each group scans on its own.
//!
//! Otherwise a leaf S goes to A's direct list and an internal S is opened.
//!
//! **Rejected leaves, per particle.** Condition 1 is far stricter for a small leaf than the
//! Barnes–Hut angle each particle sees (above), so most of A's direct list would be Newtonian
//! pairs that no single particle needs (issue 11's profile: ~1 800 pairs per particle). A leaf
//! that fails condition 1 but passes condition 2 is therefore tested again at each particle a of
//! A: it is used whole (M2P, monopole + quadrupole as below) when s_S < μ θ |x_a − x_c,S| (μ =
//! [`WalkTuning::leaf_ratio`]), i.e. the Barnes–Hut criterion with angle μθ, so its truncation
//! is ≤ (μθ)³ of its monopole force, the order of the group-accepted nodes' own; otherwise its
//! particles are summed directly at a. Condition 2 still holds for the whole group, so no
//! softened pair is ever approximated. The vector kernel evaluates every such leaf's M2P with
//! the rejected lanes masked to zero and then sums the rejected leaves' particles (each leaf's
//! particles padded to the lane width).
//!
//! **Accepted nodes much larger than A** (s_A ≤ λ s_S, λ = [`WalkTuning::taylor_ratio`]) are
//! summed once per group into a local Taylor expansion of the field about A's centre of mass c
//! (the idea of Phantom's `compute_fnode`, collapse.md §3.2; own derivation): with D = c − x_c,S,
//! r = |D| and the node's monopole M and traceless quadrupole Q,
//!
//! * a(D) = −M D/r³ + Q·D/r⁵ − (5/2)(D·Q·D) D/r⁷ and φ(D) = −M/r − (D·Q·D)/(2r⁵);
//! * J_ij = ∂a_i/∂D_j = −M(δ_ij/r³ − 3D_iD_j/r⁵) + Q_ij/r⁵ − 5[(QD)_iD_j + (QD)_jD_i]/r⁷
//!   − (5/2)(D·Q·D)δ_ij/r⁷ + (35/2)(D·Q·D)D_iD_j/r⁹;
//! * H_ijk = ∂²a_i/∂D_j∂D_k = 3M(δ_ijD_k + δ_ikD_j + δ_jkD_i)/r⁵ − 15M D_iD_jD_k/r⁷ (monopole
//!   only);
//!
//! and each particle at x_a = c + δ gets a = a₀ + J δ + ½ H:δδ, φ = φ₀ − a₀·δ − ½ δ·J·δ
//! − ⅙ H⋮δδδ. The truncation is O((s_A/r)³) of the node's monopole force for the monopole and
//! O((s_S/r)²(s_A/r)²) for the quadrupole's missing second derivatives; restricting the expansion
//! to nodes with s_A ≤ λ s_S keeps it at most λ³ of the node's own octupole error (s_S/r)³.
//! Phantom expands *every* accepted node this way (RMS 2.2e-3 at θ = 0.5 in the spec's
//! re-implementation, collapse.md §3.7); the nodes near A — of a size comparable to A's — are
//! instead evaluated at each particle with the monopole and quadrupole (M2P) as above, at d =
//! x_a − x_c,S.
//!
//! **Direct particles** are split by the box test of condition 2: leaves whose box is farther
//! from A's box than R max(h_max,A, h_max,S) hold only Newtonian partners (−m_b r_ab/|r_ab|³, a
//! vectorised loop; with μ > 0 these are the per-particle leaves above); the others' particles
//! are tested pair by pair and the ones within R max(h_a, h_b) get the softened PM07 pair of
//! [`super::pair`] (with 1/h of both kept per particle, one division per pair).
//!
//! **Kernels.** The sums run in AVX2 + FMA kernels when the CPU has them (runtime detection;
//! portable f64 loops otherwise, `Kernels`). The Newtonian pairs and the M2P are evaluated in
//! 8-lane f32 in the group's own units with f64 accumulation (module `pairs`: ≤ 5e-7 relative per
//! particle against f64 in open boxes, tested; periodic boxes as below); the softened pairs and
//! the group expansion stay f64, the softened pairs 4 per instruction (`softening::avx2`), read
//! from a tree-order copy of every particle (`SoftClose`, one 64-byte record each, 4 records
//! transposed per step) through the group's close list of tree positions and the close kernel's
//! within-reach indices, with no per-target staging copy.
//!
//! Periodic boxes: every separation — particle–node and particle–particle — is taken at its
//! per-axis minimum image (Phantom images a node once relative to A's centre of mass; per particle
//! is the same except for groups that straddle the box edge, which a median split can produce when
//! a clump is cut by the wrap). The group expansion is not used in periodic boxes (one image per
//! group would differ from the per-particle image near L/2). No Ewald sum. On the f32 kernels
//! every offset from A's centre (node, particle, target; a rejected leaf's centre from the target)
//! is imaged in f64 first and each pair's f32 separation wrapped once more, the images of
//! `nearest` and `wrap1` here (module `pairs`). A node that fits the group rule but is larger
//! than a quarter of the smallest periodic side is split further (`groups::select`): such a
//! group (the sparse background of a sphere-in-box) accepts almost no node and was summed
//! nearly pair by pair in f64 (8 % of the 8k collapse's evaluations, 18 % of its pairs).
use super::groups::{self, GroupGeom, GroupRule};
use super::softening::{self, SoftClose};
use super::{pair_inv, put, reserve_all, GradH, GravityField, Softening};
use crate::error::{invalid, Result};
use crate::kernel::Kernel;
use crate::neighbours::tree::{Node, Tree};
use crate::vec3::{self, Vec3};
use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
use super::pairs;

mod lists;
pub(super) use lists::walk_nodes;
use lists::WalkNode;
#[cfg(test)]
pub(super) use lists::{EMPTY, INTERNAL, LEAF};

/// Which kernels evaluate the walk's sums.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kernels {
    /// The portable f64 loops (any CPU).
    Portable,
    /// The f64 AVX2 + FMA kernels (tests; the walk's for a group whose units do not suit f32).
    #[cfg_attr(not(test), allow(dead_code))]
    Avx2,
    /// The f32 AVX2 + FMA kernels of [`pairs`] for the Newtonian pairs and the M2P, f64
    /// elsewhere (the walk's when the CPU has AVX2 and FMA, open or periodic).
    Mixed,
}

/// The walk's tuning: group size and which accepted nodes go to the group expansion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WalkTuning {
    /// Particles sharing one walk: the largest nodes with at most this many particles.
    pub group_size: usize,
    /// λ: an accepted node S enters the group's Taylor expansion when s_A ≤ λ s_S (0: never,
    /// every node is evaluated per particle, as before issue 11's speed work).
    pub taylor_ratio: f64,
    /// μ: a leaf that the group criterion rejects (and that is outside the softening reach) is
    /// tested again at each particle a and used whole (M2P) when s_S < μ θ |x_a − x_c,S|;
    /// otherwise its particles are summed directly (0: never, every rejected leaf is direct).
    pub leaf_ratio: f64,
}

/// Measured at N = 10⁵, θ = 0.5 (`nimhd bench gravity --tune`, BENCHMARKS.md): see there for the
/// error and time of each choice (μ = 0.7 and 1 cost the same; 0.7 keeps the lower error).
pub const DEFAULT_TUNING: WalkTuning = WalkTuning {
    group_size: 32,
    taylor_ratio: 1.0,
    leaf_ratio: 0.7,
};

impl WalkTuning {
    /// The tuning's own checks: group size ≥ 1, λ and μ finite and ≥ 0.
    pub fn validate(&self) -> Result<()> {
        if self.group_size == 0 {
            return Err(invalid("walk group size", 0, "must be ≥ 1"));
        }
        if !(self.taylor_ratio.is_finite() && self.taylor_ratio >= 0.0) {
            return Err(invalid(
                "walk taylor_ratio",
                self.taylor_ratio,
                "must be finite and ≥ 0",
            ));
        }
        if !(self.leaf_ratio.is_finite() && self.leaf_ratio >= 0.0) {
            return Err(invalid(
                "walk leaf_ratio",
                self.leaf_ratio,
                "must be finite and ≥ 0",
            ));
        }
        Ok(())
    }
}

impl Default for WalkTuning {
    fn default() -> Self {
        DEFAULT_TUNING
    }
}

/// Interaction lists are padded to a multiple of this with massless entries, and the sums kept in
/// as many independent lanes: the AVX2 kernels need no remainder loop, and the portable loops add
/// in the same lane order (so both give the same sums up to FMA rounding).
const LANES: usize = 4;

/// Offset of a padding entry from every target (massless, so it contributes exactly 0; finite so
/// that no lane computes inf·0).
const FAR: f64 = 1e30;

/// Accepted nodes evaluated per particle (structure of arrays, images already applied).
#[derive(Default)]
struct NodeList {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    m: Vec<f64>,
    q: [Vec<f64>; 6],
    /// Entries every field has room for (the smallest capacity): `push` checks this once
    /// instead of once per field (the per-field checks were ~5 % of the walk's instructions).
    cap: usize,
    /// Entries written: `push` writes past the fields' lengths and [`NodeList::pad`] sets them
    /// (one length store per list instead of one per field and entry, as `pairs::Nodes32`).
    n: usize,
}

impl NodeList {
    fn clear(&mut self) {
        for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.m] {
            v.clear();
        }
        for v in self.q.iter_mut() {
            v.clear();
        }
        self.n = 0;
    }
    /// Entries pushed (padding included once padded).
    fn len(&self) -> usize {
        self.n
    }
    /// Every field's length to the entries written.
    fn sync(&mut self) {
        let n = self.n;
        // SAFETY: entries < n of every field were written by `push` (capacity ≥ cap ≥ n).
        unsafe {
            for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.m] {
                v.set_len(n);
            }
            for v in self.q.iter_mut() {
                v.set_len(n);
            }
        }
    }
    #[cold]
    fn grow(&mut self) {
        self.sync();
        let want = (2 * self.n).max(64);
        let [x, y, z, m] = [&mut self.x, &mut self.y, &mut self.z, &mut self.m];
        self.cap = reserve_all([x, y, z, m].into_iter().chain(self.q.iter_mut()), want);
    }
    #[inline]
    fn push(&mut self, c: Vec3, m: f64, q: &[f64; 6]) {
        let n = self.n;
        if n >= self.cap {
            self.grow();
        }
        // SAFETY: every field has capacity ≥ cap > n (they grow together, in `grow`); entries
        // ≥ the fields' lengths are written only here, the lengths set in `sync`.
        unsafe {
            self.x.as_mut_ptr().add(n).write(c[0]);
            self.y.as_mut_ptr().add(n).write(c[1]);
            self.z.as_mut_ptr().add(n).write(c[2]);
            self.m.as_mut_ptr().add(n).write(m);
            for k in 0..6 {
                self.q[k].as_mut_ptr().add(n).write(q[k]);
            }
        }
        self.n = n + 1;
    }
    /// Pad to a multiple of LANES with massless entries and set the fields' lengths (before
    /// any kernel reads the list).
    fn pad(&mut self) {
        while !self.n.is_multiple_of(LANES) {
            self.push([FAR; 3], 0.0, &[0.0; 6]);
        }
        self.sync();
    }
}

/// Direct particles (structure of arrays, images relative to the group's centre applied).
#[derive(Default)]
pub(super) struct PartList {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    pub(super) m: Vec<f64>,
    h: Vec<f64>,
    /// Tree position (u32::MAX for padding).
    pub(super) k: Vec<u32>,
    /// As [`NodeList::cap`].
    cap: usize,
}

impl PartList {
    fn clear(&mut self) {
        for v in [
            &mut self.x,
            &mut self.y,
            &mut self.z,
            &mut self.m,
            &mut self.h,
        ] {
            v.clear();
        }
        self.k.clear();
    }
    #[cold]
    fn grow(&mut self) {
        let want = (2 * self.m.len()).max(64);
        let [x, y, z, m, h] = [
            &mut self.x,
            &mut self.y,
            &mut self.z,
            &mut self.m,
            &mut self.h,
        ];
        let cap = reserve_all([x, y, z, m, h].into_iter(), want);
        self.k.reserve(want - self.k.len());
        self.cap = cap.min(self.k.capacity());
    }
    #[inline]
    fn push(&mut self, p: Vec3, m: f64, h: f64, k: u32) {
        let n = self.m.len();
        if n >= self.cap {
            self.grow();
        }
        // SAFETY: as in `NodeList::push`.
        unsafe {
            put(&mut self.x, n, p[0]);
            put(&mut self.y, n, p[1]);
            put(&mut self.z, n, p[2]);
            put(&mut self.m, n, m);
            put(&mut self.h, n, h);
            put(&mut self.k, n, k);
        }
    }
    fn pad(&mut self) {
        while !self.m.len().is_multiple_of(LANES) {
            self.push([FAR; 3], 0.0, f64::MIN_POSITIVE, u32::MAX);
        }
    }
}

/// The local (Taylor) expansion of the far field about a group's centre (module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Local {
    pub phi: f64,
    pub a: Vec3,
    /// ∂a_i/∂x_j: xx, xy, xz, yy, yz, zz.
    pub j: [f64; 6],
    /// ∂²a_i/∂x_j∂x_k: xxx, xxy, xxz, xyy, xyz, xzz, yyy, yyz, yzz, zzz.
    pub h: [f64; 10],
}

impl Local {
    /// Add a node of mass `m` and traceless quadrupole `q` at D = c − x_S from the centre.
    #[inline]
    pub fn add(&mut self, d: Vec3, m: f64, q: &[f64; 6]) {
        let r2 = vec3::norm2(d);
        let ri = 1.0 / r2.sqrt();
        let ri2 = ri * ri;
        let r3 = ri * ri2;
        let r5 = r3 * ri2;
        let r7 = r5 * ri2;
        let r9 = r7 * ri2;
        let [x, y, z] = d;
        // Monopole.
        self.phi -= m * ri;
        let mr3 = m * r3;
        self.a[0] -= mr3 * x;
        self.a[1] -= mr3 * y;
        self.a[2] -= mr3 * z;
        let t = 3.0 * m * r5;
        self.j[0] += t * x * x - mr3;
        self.j[1] += t * x * y;
        self.j[2] += t * x * z;
        self.j[3] += t * y * y - mr3;
        self.j[4] += t * y * z;
        self.j[5] += t * z * z - mr3;
        let (v, u) = (t, 15.0 * m * r7);
        self.h[0] += 3.0 * v * x - u * x * x * x;
        self.h[1] += v * y - u * x * x * y;
        self.h[2] += v * z - u * x * x * z;
        self.h[3] += v * x - u * x * y * y;
        self.h[4] += -u * x * y * z;
        self.h[5] += v * x - u * x * z * z;
        self.h[6] += 3.0 * v * y - u * y * y * y;
        self.h[7] += v * z - u * y * y * z;
        self.h[8] += v * y - u * y * z * z;
        self.h[9] += 3.0 * v * z - u * z * z * z;
        // Quadrupole.
        let qx = q[0] * x + q[1] * y + q[2] * z;
        let qy = q[1] * x + q[3] * y + q[4] * z;
        let qz = q[2] * x + q[4] * y + q[5] * z;
        let p = x * qx + y * qy + z * qz;
        self.phi -= 0.5 * p * r5;
        let c = 2.5 * p * r7;
        self.a[0] += qx * r5 - c * x;
        self.a[1] += qy * r5 - c * y;
        self.a[2] += qz * r5 - c * z;
        let (f, e) = (5.0 * r7, 17.5 * p * r9);
        self.j[0] += q[0] * r5 - f * 2.0 * qx * x - c + e * x * x;
        self.j[1] += q[1] * r5 - f * (qx * y + qy * x) + e * x * y;
        self.j[2] += q[2] * r5 - f * (qx * z + qz * x) + e * x * z;
        self.j[3] += q[3] * r5 - f * 2.0 * qy * y - c + e * y * y;
        self.j[4] += q[4] * r5 - f * (qy * z + qz * y) + e * y * z;
        self.j[5] += q[5] * r5 - f * 2.0 * qz * z - c + e * z * z;
    }

    /// The expansion of every node of `f` (entries at D = c − x_S; padding contributes 0).
    fn of(f: &NodeList) -> Local {
        let mut l = Local::default();
        for j in 0..f.m.len() {
            let q = [
                f.q[0][j], f.q[1][j], f.q[2][j], f.q[3][j], f.q[4][j], f.q[5][j],
            ];
            l.add([f.x[j], f.y[j], f.z[j]], f.m[j], &q);
        }
        l
    }

    /// Field and potential at c + δ.
    #[inline]
    pub fn eval(&self, dl: Vec3) -> (Vec3, f64) {
        let [x, y, z] = dl;
        let (j, h) = (&self.j, &self.h);
        let jd = [
            j[0] * x + j[1] * y + j[2] * z,
            j[1] * x + j[3] * y + j[4] * z,
            j[2] * x + j[4] * y + j[5] * z,
        ];
        let (xx, yy, zz, xy, xz, yz) = (x * x, y * y, z * z, x * y, x * z, y * z);
        let t = [
            0.5 * (h[0] * xx + h[3] * yy + h[5] * zz) + h[1] * xy + h[2] * xz + h[4] * yz,
            0.5 * (h[1] * xx + h[6] * yy + h[8] * zz) + h[3] * xy + h[4] * xz + h[7] * yz,
            0.5 * (h[2] * xx + h[7] * yy + h[9] * zz) + h[4] * xy + h[5] * xz + h[8] * yz,
        ];
        let a = [
            self.a[0] + jd[0] + t[0],
            self.a[1] + jd[1] + t[1],
            self.a[2] + jd[2] + t[2],
        ];
        let phi =
            self.phi - vec3::dot(self.a, dl) - 0.5 * vec3::dot(jd, dl) - vec3::dot(t, dl) / 3.0;
        (a, phi)
    }
}

/// Per-thread scratch of one group's walk (reused: no allocation per group once warm).
#[derive(Default)]
struct Scratch {
    far: NodeList,
    /// Accepted nodes for the group expansion, at D = c − x_S (c the group's centre).
    loc: NodeList,
    leaves: Vec<u32>,
    /// Particles of leaves within the softening reach of the group's box.
    close: PartList,
    /// Particles that are Newtonian for every target of the group.
    newton: PartList,
    /// Per target: r² to each close particle, and the close particles within reach.
    r2: Vec<f64>,
    inside: Vec<u32>,
    /// Leaves tested per particle: multipoles, the squared distance beyond which each is
    /// accepted ((s_S/(μθ))², 0 for padding), and where each one's particles are in the walk's
    /// leaf-padded particle array [`Ctx::parts`] (segments
    /// `seg[j]..seg[j] + len[j]`, padded to LANES).
    cand: NodeList,
    open2: Vec<f64>,
    seg: Vec<u32>,
    len: Vec<u32>,
    /// Candidates before padding.
    ncand: usize,
    /// Per target: the candidate leaves it rejects.
    rej: Vec<u32>,
    /// Tree position of each close particle, then [`Ctx::all`]'s padding entry, for the
    /// gathered softened pairs (`soft_avx2`).
    ck: Vec<u32>,
    /// The f32 lists of the mixed-precision kernels ([`Kernels::Mixed`]), in the group's units.
    #[cfg(target_arch = "x86_64")]
    m32: Lists32,
}

/// A group's lists for the mixed-precision kernels (group units, [`pairs`]): accepted nodes
/// (M2P), Newtonian particles, the close particles (beside their f64 copy in `Scratch::close`),
/// the candidate leaves with their squared opening distances and node indices.
#[cfg(target_arch = "x86_64")]
#[derive(Default)]
struct Lists32 {
    far: pairs::Nodes32,
    newton: pairs::Parts32,
    close: pairs::Parts32,
    cand: pairs::Nodes32,
    open2: Vec<f32>,
    node: Vec<u32>,
    /// Candidates before padding.
    ncand: usize,
    /// Close particles before padding.
    nclose: usize,
    /// The periodic images in the group's units.
    wrap: pairs::Wrap32,
}

/// One target's Newtonian pairs, M2P and leaf test on the mixed-precision kernels (module
/// `pairs`): the target at x (tree units), the group's centre c and length unit 1/`il`; the
/// close pairs within the f32 reach mask are left in `s.inside`. Returns (a, φ, M2P nodes
/// accepted per particle, direct pairs of the rejected leaves). When P, the target's offsets
/// from c and from each rejected leaf's centre are imaged in f64 (`nearest`) before rounding.
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn mixed_fields<const P: bool>(
    c: &Ctx,
    s: &mut Scratch,
    rej: &mut Vec<u32>,
    x: Vec3,
    gc: Vec3,
    ha: f64,
    il: f64,
) -> (Vec3, f64, u64, u64) {
    let m = &s.m32;
    let l = c.sides;
    let to32 = |d: Vec3| [(d[0] * il) as f32, (d[1] * il) as f32, (d[2] * il) as f32];
    let t = to32(nearest::<P>(vec3::sub(x, gc), l));
    let w = &m.wrap;
    let mut acc = pairs::zero();
    pairs::m2p::<P>(&m.far, t, w, &mut acc);
    pairs::newton::<P>(&m.newton, t, w, &mut acc);
    pairs::close::<P>(
        &m.close,
        m.nclose,
        t,
        (ha * il) as f32,
        c.rk as f32,
        w,
        &mut s.inside,
        &mut acc,
    );
    let (mut accepted, mut direct) = (0u64, 0u64);
    if m.ncand > 0 {
        pairs::candidates::<P>(&m.cand, &m.open2, t, w, rej, &mut acc);
        let lv = &c.leaves32;
        for &j in rej.iter() {
            let kn = m.node[j as usize] as usize;
            let nd = &c.tree.nodes[kn];
            let tl = to32(nearest::<P>(vec3::sub(x, nd.com), l));
            let lo = lv.at[kn] as usize;
            pairs::leaf::<P>(
                &lv.p,
                lo,
                nd.len().next_multiple_of(pairs::L32),
                tl,
                il as f32,
                w,
                &mut acc,
            );
            direct += nd.len() as u64;
        }
        accepted = (m.ncand - rej.len()) as u64;
    }
    let [ax, ay, az, p] = pairs::total(&acc);
    // Back to tree units: a × M/L_g², φ × M/L_g.
    let ma = il * il / c.inv_mass;
    let mp = il / c.inv_mass;
    ([ax * ma, ay * ma, az * ma], p * mp, accepted, direct)
}

/// Per-axis minimum image of one separation component (periodic axes have `l` > 0).
#[inline(always)]
pub(super) fn wrap1<const P: bool>(d: f64, l: f64) -> f64 {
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

#[inline(always)]
fn nearest<const P: bool>(d: Vec3, l: Vec3) -> Vec3 {
    [
        wrap1::<P>(d[0], l[0]),
        wrap1::<P>(d[1], l[1]),
        wrap1::<P>(d[2], l[2]),
    ]
}

/// Squared distance between two node boxes (per-axis minimum image when P).
#[inline(always)]
fn box_box2<const P: bool>(a: &Node, b: &Node, l: Vec3) -> f64 {
    let mut s = 0.0;
    for k in 0..3 {
        let d = wrap1::<P>(0.5 * (a.lo[k] + a.hi[k]) - 0.5 * (b.lo[k] + b.hi[k]), l[k]);
        let e = (d.abs() - 0.5 * (a.hi[k] - a.lo[k]) - 0.5 * (b.hi[k] - b.lo[k])).max(0.0);
        s += e * e;
    }
    s
}

/// Whether every particle pair between nodes a and b is at least `reach` apart (condition 2 of
/// the module docs), given r² between their centres of mass and the sum of their sizes: the
/// spheres about the centres of mass (r − s_a − s_b ≥ reach, no node load) or, if that fails,
/// the boxes. Periodic boxes use the box test alone (the per-axis images of the pairs need not
/// follow the image of the centres).
#[inline(always)]
fn beyond_reach<const P: bool>(
    r2: f64,
    sizes: f64,
    reach: f64,
    a: &Node,
    b: &Node,
    l: Vec3,
) -> bool {
    if !P {
        let d = reach + sizes;
        if r2 >= d * d {
            return true;
        }
    }
    box_box2::<P>(a, b, l) >= reach * reach
}

/// Sum of LANES partial sums.
#[inline(always)]
fn hsum(v: [f64; LANES]) -> f64 {
    (v[0] + v[1]) + (v[2] + v[3])
}

/// Far field (M2P) of the per-particle node list at the point x: (a, φ).
#[inline(always)]
fn far_field<const P: bool>(f: &NodeList, x: Vec3, l: Vec3) -> (Vec3, f64) {
    let n = f.m.len();
    debug_assert_eq!(n % LANES, 0);
    let (fx, fy, fz, fm) = (&f.x[..n], &f.y[..n], &f.z[..n], &f.m[..n]);
    let (q0, q1, q2) = (&f.q[0][..n], &f.q[1][..n], &f.q[2][..n]);
    let (q3, q4, q5) = (&f.q[3][..n], &f.q[4][..n], &f.q[5][..n]);
    let mut ax = [0.0; LANES];
    let mut ay = [0.0; LANES];
    let mut az = [0.0; LANES];
    let mut ap = [0.0; LANES];
    for c in (0..n).step_by(LANES) {
        for k in 0..LANES {
            let j = c + k;
            let dx = wrap1::<P>(x[0] - fx[j], l[0]);
            let dy = wrap1::<P>(x[1] - fy[j], l[1]);
            let dz = wrap1::<P>(x[2] - fz[j], l[2]);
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
            ax[k] += qx * r5 - tt * dx;
            ay[k] += qy * r5 - tt * dy;
            az[k] += qz * r5 - tt * dz;
            ap[k] -= fm[j] * ri + 0.5 * dqd * r5;
        }
    }
    ([hsum(ax), hsum(ay), hsum(az)], hsum(ap))
}

/// Newtonian field of particles none of which is within a softening reach of x: (a, φ).
#[inline(always)]
fn newton<const P: bool>(p: &PartList, x: Vec3, l: Vec3) -> (Vec3, f64) {
    let mut acc = [[0.0; LANES]; 4];
    newton_lanes::<P>(p, 0, p.m.len(), x, l, &mut acc);
    ([hsum(acc[0]), hsum(acc[1]), hsum(acc[2])], hsum(acc[3]))
}

/// The Newtonian sum over particles `lo..hi` of `p` (a multiple of LANES long) into the lane
/// accumulators (a_x, a_y, a_z, φ).
#[inline(always)]
fn newton_lanes<const P: bool>(
    p: &PartList,
    lo: usize,
    hi: usize,
    x: Vec3,
    l: Vec3,
    acc: &mut [[f64; LANES]; 4],
) {
    debug_assert_eq!((hi - lo) % LANES, 0);
    let (px, py, pz, pm) = (&p.x[..hi], &p.y[..hi], &p.z[..hi], &p.m[..hi]);
    for c in (lo..hi).step_by(LANES) {
        for k in 0..LANES {
            let j = c + k;
            let dx = wrap1::<P>(x[0] - px[j], l[0]);
            let dy = wrap1::<P>(x[1] - py[j], l[1]);
            let dz = wrap1::<P>(x[2] - pz[j], l[2]);
            let r2 = dx * dx + dy * dy + dz * dz;
            let ri = 1.0 / r2.sqrt();
            let mri = pm[j] * ri;
            let mr3 = mri * ri * ri;
            acc[0][k] -= mr3 * dx;
            acc[1][k] -= mr3 * dy;
            acc[2][k] -= mr3 * dz;
            acc[3][k] -= mri;
        }
    }
}

/// The leaves tested per particle at the point x: M2P of the ones with r² > `open2` (accepted
/// at x), the Newtonian sum over the particles of the others (their indices into `rej`).
/// Returns (a, φ, accepted leaves, direct pairs).
#[inline(always)]
fn candidates<const P: bool>(
    s: &Scratch,
    parts: &PartList,
    rej: &mut Vec<u32>,
    x: Vec3,
    l: Vec3,
) -> (Vec3, f64, u64, u64) {
    let f = &s.cand;
    let n = f.m.len();
    debug_assert_eq!(n % LANES, 0);
    let (fx, fy, fz, fm, o2) = (&f.x[..n], &f.y[..n], &f.z[..n], &f.m[..n], &s.open2[..n]);
    let (q0, q1, q2) = (&f.q[0][..n], &f.q[1][..n], &f.q[2][..n]);
    let (q3, q4, q5) = (&f.q[3][..n], &f.q[4][..n], &f.q[5][..n]);
    let mut acc = [[0.0; LANES]; 4];
    rej.clear();
    for c in (0..n).step_by(LANES) {
        for k in 0..LANES {
            let j = c + k;
            let dx = wrap1::<P>(x[0] - fx[j], l[0]);
            let dy = wrap1::<P>(x[1] - fy[j], l[1]);
            let dz = wrap1::<P>(x[2] - fz[j], l[2]);
            let r2 = dx * dx + dy * dy + dz * dz;
            if r2 <= o2[j] {
                rej.push(j as u32);
                continue;
            }
            let ri = 1.0 / r2.sqrt();
            let ri2 = ri * ri;
            let mr3 = fm[j] * ri * ri2;
            let qx = q0[j] * dx + q1[j] * dy + q2[j] * dz;
            let qy = q1[j] * dx + q3[j] * dy + q4[j] * dz;
            let qz = q2[j] * dx + q4[j] * dy + q5[j] * dz;
            let dqd = dx * qx + dy * qy + dz * qz;
            let r5 = ri2 * ri2 * ri;
            let tt = mr3 + 2.5 * dqd * r5 * ri2;
            acc[0][k] += qx * r5 - tt * dx;
            acc[1][k] += qy * r5 - tt * dy;
            acc[2][k] += qz * r5 - tt * dz;
            acc[3][k] -= fm[j] * ri + 0.5 * dqd * r5;
        }
    }
    let mut pairs = 0u64;
    for &j in rej.iter() {
        let lo = s.seg[j as usize] as usize;
        let len = s.len[j as usize] as usize;
        newton_lanes::<P>(parts, lo, lo + len.next_multiple_of(LANES), x, l, &mut acc);
        pairs += len as u64;
    }
    let accepted = (s.ncand - rej.len()) as u64;
    (
        [hsum(acc[0]), hsum(acc[1]), hsum(acc[2])],
        hsum(acc[3]),
        accepted,
        pairs,
    )
}

/// Newtonian field of the close particles outside the softening reach of the target (x, h_a),
/// r² of every close particle into `r2` (the softened ones are done afterwards).
#[inline(always)]
fn close_newton<const P: bool>(
    p: &PartList,
    r2o: &mut [f64],
    x: Vec3,
    ha: f64,
    rk: f64,
    l: Vec3,
) -> (Vec3, f64) {
    let n = p.m.len();
    debug_assert_eq!(n % LANES, 0);
    let (px, py, pz, pm, ph) = (&p.x[..n], &p.y[..n], &p.z[..n], &p.m[..n], &p.h[..n]);
    let r2o = &mut r2o[..n];
    let rk2 = rk * rk;
    let mut ax = [0.0; LANES];
    let mut ay = [0.0; LANES];
    let mut az = [0.0; LANES];
    let mut ap = [0.0; LANES];
    for c in (0..n).step_by(LANES) {
        for k in 0..LANES {
            let j = c + k;
            let dx = wrap1::<P>(x[0] - px[j], l[0]);
            let dy = wrap1::<P>(x[1] - py[j], l[1]);
            let dz = wrap1::<P>(x[2] - pz[j], l[2]);
            let r2 = dx * dx + dy * dy + dz * dz;
            r2o[j] = r2;
            let hm = ha.max(ph[j]);
            let outside = r2 >= rk2 * hm * hm;
            // Lanes within reach (r = 0 among them) are masked, not multiplied, so no inf·0.
            let ri = if outside { 1.0 / r2.sqrt() } else { 0.0 };
            let mri = pm[j] * ri;
            let mr3 = mri * ri * ri;
            ax[k] -= mr3 * dx;
            ay[k] -= mr3 * dy;
            az[k] -= mr3 * dz;
            ap[k] -= mri;
        }
    }
    ([hsum(ax), hsum(ay), hsum(az)], hsum(ap))
}

/// The three vectorised sums for one target, generic body.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn fields<const P: bool>(
    far: &NodeList,
    nw: &PartList,
    close: &PartList,
    r2: &mut [f64],
    inside: &mut Vec<u32>,
    x: Vec3,
    ha: f64,
    rk: f64,
    l: Vec3,
) -> (Vec3, f64) {
    let (a1, p1) = far_field::<P>(far, x, l);
    let (a2, p2) = newton::<P>(nw, x, l);
    let (a3, p3) = close_newton::<P>(close, r2, x, ha, rk, l);
    let rk2 = rk * rk;
    for (j, (&r2j, &hb)) in r2.iter().zip(&close.h).enumerate() {
        let hm = ha.max(hb);
        if r2j < rk2 * hm * hm {
            inside.push(j as u32);
        }
    }
    (vec3::add(vec3::add(a1, a2), a3), p1 + p2 + p3)
}

/// The three sums written with AVX2 + FMA intrinsics (4 doubles per instruction; the compiler
/// did not vectorise the lane loops above by itself, measured in `perf annotate`). Same
/// arithmetic as the portable loops, with fused multiply-adds.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Local, NodeList, PartList, Scratch, LANES};
    use crate::vec3::Vec3;
    use std::arch::x86_64::*;

    /// Per-axis minimum image of 4 separations (l = 0 on open axes leaves them alone).
    #[inline(always)]
    unsafe fn wrap<const P: bool>(d: __m256d, l: __m256d, hl: __m256d) -> __m256d {
        if !P {
            return d;
        }
        let nhl = _mm256_sub_pd(_mm256_setzero_pd(), hl);
        let up = _mm256_and_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(d, hl), l);
        let dn = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(d, nhl), l);
        _mm256_add_pd(_mm256_sub_pd(d, up), dn)
    }

    #[inline(always)]
    unsafe fn hsum(v: __m256d) -> f64 {
        let mut a = [0.0; LANES];
        _mm256_storeu_pd(a.as_mut_ptr(), v);
        (a[0] + a[1]) + (a[2] + a[3])
    }

    struct Sep {
        x: [__m256d; 3],
        l: [__m256d; 3],
        hl: [__m256d; 3],
    }

    #[inline(always)]
    unsafe fn sep(x: Vec3, l: Vec3) -> Sep {
        Sep {
            x: [
                _mm256_set1_pd(x[0]),
                _mm256_set1_pd(x[1]),
                _mm256_set1_pd(x[2]),
            ],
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
        }
    }

    #[inline(always)]
    unsafe fn d3<const P: bool>(
        s: &Sep,
        px: &[f64],
        py: &[f64],
        pz: &[f64],
        j: usize,
    ) -> [__m256d; 3] {
        let dx = _mm256_sub_pd(s.x[0], _mm256_loadu_pd(px.as_ptr().add(j)));
        let dy = _mm256_sub_pd(s.x[1], _mm256_loadu_pd(py.as_ptr().add(j)));
        let dz = _mm256_sub_pd(s.x[2], _mm256_loadu_pd(pz.as_ptr().add(j)));
        [
            wrap::<P>(dx, s.l[0], s.hl[0]),
            wrap::<P>(dy, s.l[1], s.hl[1]),
            wrap::<P>(dz, s.l[2], s.hl[2]),
        ]
    }

    /// See [`super::far_field`].
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn far_field<const P: bool>(f: &NodeList, x: Vec3, l: Vec3) -> (Vec3, f64) {
        let n = f.m.len();
        assert!(n.is_multiple_of(LANES) && f.x.len() == n && f.y.len() == n && f.z.len() == n);
        assert!(f.q.iter().all(|q| q.len() == n));
        let s = sep(x, l);
        let one = _mm256_set1_pd(1.0);
        let half = _mm256_set1_pd(0.5);
        let c25 = _mm256_set1_pd(2.5);
        let (mut ax, mut ay, mut az, mut ap) = (
            _mm256_setzero_pd(),
            _mm256_setzero_pd(),
            _mm256_setzero_pd(),
            _mm256_setzero_pd(),
        );
        let q = &f.q;
        for j in (0..n).step_by(LANES) {
            let [dx, dy, dz] = d3::<P>(&s, &f.x, &f.y, &f.z, j);
            let r2 = _mm256_fmadd_pd(dx, dx, _mm256_fmadd_pd(dy, dy, _mm256_mul_pd(dz, dz)));
            let ri = _mm256_div_pd(one, _mm256_sqrt_pd(r2));
            let ri2 = _mm256_mul_pd(ri, ri);
            let m = _mm256_loadu_pd(f.m.as_ptr().add(j));
            let mr3 = _mm256_mul_pd(m, _mm256_mul_pd(ri, ri2));
            let q0 = _mm256_loadu_pd(q[0].as_ptr().add(j));
            let q1 = _mm256_loadu_pd(q[1].as_ptr().add(j));
            let q2 = _mm256_loadu_pd(q[2].as_ptr().add(j));
            let q3 = _mm256_loadu_pd(q[3].as_ptr().add(j));
            let q4 = _mm256_loadu_pd(q[4].as_ptr().add(j));
            let q5 = _mm256_loadu_pd(q[5].as_ptr().add(j));
            let qx = _mm256_fmadd_pd(q0, dx, _mm256_fmadd_pd(q1, dy, _mm256_mul_pd(q2, dz)));
            let qy = _mm256_fmadd_pd(q1, dx, _mm256_fmadd_pd(q3, dy, _mm256_mul_pd(q4, dz)));
            let qz = _mm256_fmadd_pd(q2, dx, _mm256_fmadd_pd(q4, dy, _mm256_mul_pd(q5, dz)));
            let dqd = _mm256_fmadd_pd(dx, qx, _mm256_fmadd_pd(dy, qy, _mm256_mul_pd(dz, qz)));
            let r5 = _mm256_mul_pd(_mm256_mul_pd(ri2, ri2), ri);
            let tt = _mm256_fmadd_pd(_mm256_mul_pd(c25, dqd), _mm256_mul_pd(r5, ri2), mr3);
            ax = _mm256_add_pd(ax, _mm256_fnmadd_pd(tt, dx, _mm256_mul_pd(qx, r5)));
            ay = _mm256_add_pd(ay, _mm256_fnmadd_pd(tt, dy, _mm256_mul_pd(qy, r5)));
            az = _mm256_add_pd(az, _mm256_fnmadd_pd(tt, dz, _mm256_mul_pd(qz, r5)));
            let p = _mm256_fmadd_pd(m, ri, _mm256_mul_pd(half, _mm256_mul_pd(dqd, r5)));
            ap = _mm256_sub_pd(ap, p);
        }
        ([hsum(ax), hsum(ay), hsum(az)], hsum(ap))
    }

    /// See [`super::newton`] and [`super::close_newton`]: with CLOSE, the r² of every
    /// particle goes to `r2o`, the ones within R max(h_a, h_b) are masked out and their indices
    /// pushed to `inside`.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn newton<const P: bool, const CLOSE: bool>(
        p: &PartList,
        r2o: &mut [f64],
        inside: &mut Vec<u32>,
        x: Vec3,
        ha: f64,
        rk: f64,
        l: Vec3,
    ) -> (Vec3, f64) {
        let n = p.m.len();
        assert!(n.is_multiple_of(LANES) && p.x.len() == n && p.y.len() == n && p.z.len() == n);
        assert!(!CLOSE || (p.h.len() == n && r2o.len() >= n));
        let s = sep(x, l);
        let one = _mm256_set1_pd(1.0);
        let hav = _mm256_set1_pd(ha);
        let rk2 = _mm256_set1_pd(rk * rk);
        let (mut ax, mut ay, mut az, mut ap) = (
            _mm256_setzero_pd(),
            _mm256_setzero_pd(),
            _mm256_setzero_pd(),
            _mm256_setzero_pd(),
        );
        for j in (0..n).step_by(LANES) {
            let [dx, dy, dz] = d3::<P>(&s, &p.x, &p.y, &p.z, j);
            let r2 = _mm256_fmadd_pd(dx, dx, _mm256_fmadd_pd(dy, dy, _mm256_mul_pd(dz, dz)));
            let mut ri = _mm256_div_pd(one, _mm256_sqrt_pd(r2));
            if CLOSE {
                _mm256_storeu_pd(r2o.as_mut_ptr().add(j), r2);
                let hm = _mm256_max_pd(hav, _mm256_loadu_pd(p.h.as_ptr().add(j)));
                let reach2 = _mm256_mul_pd(rk2, _mm256_mul_pd(hm, hm));
                // Lanes within reach (r = 0 among them, ri = inf) are masked, not multiplied.
                let within = _mm256_cmp_pd::<_CMP_LT_OQ>(r2, reach2);
                ri = _mm256_andnot_pd(within, ri);
                compact(inside, j as u32, _mm256_movemask_pd(within) as u32);
            }
            let mri = _mm256_mul_pd(_mm256_loadu_pd(p.m.as_ptr().add(j)), ri);
            let mr3 = _mm256_mul_pd(mri, _mm256_mul_pd(ri, ri));
            ax = _mm256_fnmadd_pd(mr3, dx, ax);
            ay = _mm256_fnmadd_pd(mr3, dy, ay);
            az = _mm256_fnmadd_pd(mr3, dz, az);
            ap = _mm256_sub_pd(ap, mri);
        }
        ([hsum(ax), hsum(ay), hsum(az)], hsum(ap))
    }

    /// Append j + k for each set bit k of the 4-bit `bits`, without a branch per bit (the bit
    /// loop's mispredictions took half the close-pair kernel's time in `perf annotate`).
    #[inline(always)]
    fn compact(v: &mut Vec<u32>, j: u32, bits: u32) {
        let n = v.len();
        v.reserve(LANES);
        // SAFETY: capacity ≥ n + 4 after `reserve`; the length only grows over written slots.
        unsafe {
            let p = v.as_mut_ptr().add(n);
            let mut w = 0usize;
            for k in 0..LANES as u32 {
                *p.add(w) = j + k;
                w += ((bits >> k) & 1) as usize;
            }
            v.set_len(n + w);
        }
    }

    /// Newtonian sum over `lo..hi` of `p` into the accumulators (a_x, a_y, a_z, φ).
    #[inline(always)]
    unsafe fn newton_acc<const P: bool>(
        p: &PartList,
        lo: usize,
        hi: usize,
        s: &Sep,
        acc: &mut [__m256d; 4],
    ) {
        let one = _mm256_set1_pd(1.0);
        for j in (lo..hi).step_by(LANES) {
            let [dx, dy, dz] = d3::<P>(s, &p.x, &p.y, &p.z, j);
            let r2 = _mm256_fmadd_pd(dx, dx, _mm256_fmadd_pd(dy, dy, _mm256_mul_pd(dz, dz)));
            let ri = _mm256_div_pd(one, _mm256_sqrt_pd(r2));
            let mri = _mm256_mul_pd(_mm256_loadu_pd(p.m.as_ptr().add(j)), ri);
            let mr3 = _mm256_mul_pd(mri, _mm256_mul_pd(ri, ri));
            acc[0] = _mm256_fnmadd_pd(mr3, dx, acc[0]);
            acc[1] = _mm256_fnmadd_pd(mr3, dy, acc[1]);
            acc[2] = _mm256_fnmadd_pd(mr3, dz, acc[2]);
            acc[3] = _mm256_sub_pd(acc[3], mri);
        }
    }

    /// See [`super::Local::add`]: the same terms for 4 nodes per instruction, summed over the
    /// lanes at the end.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn m2l(f: &NodeList) -> Local {
        let n = f.m.len();
        assert!(n.is_multiple_of(LANES) && f.x.len() == n && f.y.len() == n && f.z.len() == n);
        assert!(f.q.iter().all(|q| q.len() == n));
        let set = |v: f64| _mm256_set1_pd(v);
        let (one, half, c25, three, five, c15, c175) = (
            set(1.0),
            set(0.5),
            set(2.5),
            set(3.0),
            set(5.0),
            set(15.0),
            set(17.5),
        );
        let mut phi = _mm256_setzero_pd();
        let mut a = [_mm256_setzero_pd(); 3];
        let mut jj = [_mm256_setzero_pd(); 6];
        let mut hh = [_mm256_setzero_pd(); 10];
        let ld = |v: &[f64], j: usize| _mm256_loadu_pd(v.as_ptr().add(j));
        let (add, sub, mul) = (_mm256_add_pd, _mm256_sub_pd, _mm256_mul_pd);
        let fma = |a, b, c| _mm256_fmadd_pd(a, b, c);
        for j in (0..n).step_by(LANES) {
            let (x, y, z, m) = (ld(&f.x, j), ld(&f.y, j), ld(&f.z, j), ld(&f.m, j));
            let q: [__m256d; 6] = std::array::from_fn(|k| ld(&f.q[k], j));
            let r2 = fma(x, x, fma(y, y, mul(z, z)));
            let ri = _mm256_div_pd(one, _mm256_sqrt_pd(r2));
            let ri2 = mul(ri, ri);
            let r3 = mul(ri, ri2);
            let r5 = mul(r3, ri2);
            let r7 = mul(r5, ri2);
            let r9 = mul(r7, ri2);
            // Monopole.
            phi = _mm256_fnmadd_pd(m, ri, phi);
            let mr3 = mul(m, r3);
            a[0] = _mm256_fnmadd_pd(mr3, x, a[0]);
            a[1] = _mm256_fnmadd_pd(mr3, y, a[1]);
            a[2] = _mm256_fnmadd_pd(mr3, z, a[2]);
            let t = mul(three, mul(m, r5));
            let (tx, ty, tz) = (mul(t, x), mul(t, y), mul(t, z));
            jj[0] = add(jj[0], _mm256_fmsub_pd(tx, x, mr3));
            jj[1] = fma(tx, y, jj[1]);
            jj[2] = fma(tx, z, jj[2]);
            jj[3] = add(jj[3], _mm256_fmsub_pd(ty, y, mr3));
            jj[4] = fma(ty, z, jj[4]);
            jj[5] = add(jj[5], _mm256_fmsub_pd(tz, z, mr3));
            let u = mul(c15, mul(m, r7));
            let (ux, uy, uz) = (mul(u, x), mul(u, y), mul(u, z));
            let (uxx, uyy, uzz) = (mul(ux, x), mul(uy, y), mul(uz, z));
            hh[0] = add(hh[0], _mm256_fnmadd_pd(uxx, x, mul(three, tx)));
            hh[1] = add(hh[1], _mm256_fnmadd_pd(uxx, y, ty));
            hh[2] = add(hh[2], _mm256_fnmadd_pd(uxx, z, tz));
            hh[3] = add(hh[3], _mm256_fnmadd_pd(uyy, x, tx));
            hh[4] = _mm256_fnmadd_pd(mul(ux, y), z, hh[4]);
            hh[5] = add(hh[5], _mm256_fnmadd_pd(uzz, x, tx));
            hh[6] = add(hh[6], _mm256_fnmadd_pd(uyy, y, mul(three, ty)));
            hh[7] = add(hh[7], _mm256_fnmadd_pd(uyy, z, tz));
            hh[8] = add(hh[8], _mm256_fnmadd_pd(uzz, y, ty));
            hh[9] = add(hh[9], _mm256_fnmadd_pd(uzz, z, mul(three, tz)));
            // Quadrupole.
            let qx = fma(q[0], x, fma(q[1], y, mul(q[2], z)));
            let qy = fma(q[1], x, fma(q[3], y, mul(q[4], z)));
            let qz = fma(q[2], x, fma(q[4], y, mul(q[5], z)));
            let p = fma(x, qx, fma(y, qy, mul(z, qz)));
            phi = _mm256_fnmadd_pd(mul(half, p), r5, phi);
            let c = mul(mul(c25, p), r7);
            a[0] = add(a[0], _mm256_fmsub_pd(qx, r5, mul(c, x)));
            a[1] = add(a[1], _mm256_fmsub_pd(qy, r5, mul(c, y)));
            a[2] = add(a[2], _mm256_fmsub_pd(qz, r5, mul(c, z)));
            let ff = mul(five, r7);
            let e = mul(mul(c175, p), r9);
            let (ex, ey, ez) = (mul(e, x), mul(e, y), mul(e, z));
            // q_k r⁵ − f (…) − c δ + e d_i d_j, term by term as in the scalar code.
            let two = add(ff, ff);
            jj[0] = add(
                jj[0],
                sub(
                    fma(ex, x, _mm256_fnmadd_pd(mul(two, qx), x, mul(q[0], r5))),
                    c,
                ),
            );
            jj[1] = add(
                jj[1],
                fma(
                    ex,
                    y,
                    _mm256_fnmadd_pd(ff, fma(qx, y, mul(qy, x)), mul(q[1], r5)),
                ),
            );
            jj[2] = add(
                jj[2],
                fma(
                    ex,
                    z,
                    _mm256_fnmadd_pd(ff, fma(qx, z, mul(qz, x)), mul(q[2], r5)),
                ),
            );
            jj[3] = add(
                jj[3],
                sub(
                    fma(ey, y, _mm256_fnmadd_pd(mul(two, qy), y, mul(q[3], r5))),
                    c,
                ),
            );
            jj[4] = add(
                jj[4],
                fma(
                    ey,
                    z,
                    _mm256_fnmadd_pd(ff, fma(qy, z, mul(qz, y)), mul(q[4], r5)),
                ),
            );
            jj[5] = add(
                jj[5],
                sub(
                    fma(ez, z, _mm256_fnmadd_pd(mul(two, qz), z, mul(q[5], r5))),
                    c,
                ),
            );
        }
        Local {
            phi: hsum(phi),
            a: [hsum(a[0]), hsum(a[1]), hsum(a[2])],
            j: std::array::from_fn(|k| hsum(jj[k])),
            h: std::array::from_fn(|k| hsum(hh[k])),
        }
    }

    /// See [`super::candidates`]: the M2P lanes of leaves rejected at x are masked to 0.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn candidates<const P: bool>(
        sc: &Scratch,
        p: &PartList,
        rej: &mut Vec<u32>,
        x: Vec3,
        l: Vec3,
    ) -> (Vec3, f64, u64, u64) {
        let f = &sc.cand;
        let n = f.m.len();
        assert!(n.is_multiple_of(LANES) && f.x.len() == n && f.y.len() == n && f.z.len() == n);
        assert!(f.q.iter().all(|q| q.len() == n) && sc.open2.len() == n);
        assert!(sc.seg.len() >= sc.ncand && sc.len.len() >= sc.ncand);
        let np = p.m.len();
        assert!(p.x.len() == np && p.y.len() == np && p.z.len() == np);
        let s = sep(x, l);
        let one = _mm256_set1_pd(1.0);
        let half = _mm256_set1_pd(0.5);
        let c25 = _mm256_set1_pd(2.5);
        let mut acc = [_mm256_setzero_pd(); 4];
        let q = &f.q;
        rej.clear();
        for j in (0..n).step_by(LANES) {
            let [dx, dy, dz] = d3::<P>(&s, &f.x, &f.y, &f.z, j);
            let r2 = _mm256_fmadd_pd(dx, dx, _mm256_fmadd_pd(dy, dy, _mm256_mul_pd(dz, dz)));
            let open = _mm256_cmp_pd::<_CMP_LE_OQ>(r2, _mm256_loadu_pd(sc.open2.as_ptr().add(j)));
            compact(rej, j as u32, _mm256_movemask_pd(open) as u32);
            // Rejected lanes: ri = 0 zeroes every term (r² > 0 there: the leaf is beyond reach).
            let ri = _mm256_andnot_pd(open, _mm256_div_pd(one, _mm256_sqrt_pd(r2)));
            let ri2 = _mm256_mul_pd(ri, ri);
            let m = _mm256_loadu_pd(f.m.as_ptr().add(j));
            let mr3 = _mm256_mul_pd(m, _mm256_mul_pd(ri, ri2));
            let q0 = _mm256_loadu_pd(q[0].as_ptr().add(j));
            let q1 = _mm256_loadu_pd(q[1].as_ptr().add(j));
            let q2 = _mm256_loadu_pd(q[2].as_ptr().add(j));
            let q3 = _mm256_loadu_pd(q[3].as_ptr().add(j));
            let q4 = _mm256_loadu_pd(q[4].as_ptr().add(j));
            let q5 = _mm256_loadu_pd(q[5].as_ptr().add(j));
            let qx = _mm256_fmadd_pd(q0, dx, _mm256_fmadd_pd(q1, dy, _mm256_mul_pd(q2, dz)));
            let qy = _mm256_fmadd_pd(q1, dx, _mm256_fmadd_pd(q3, dy, _mm256_mul_pd(q4, dz)));
            let qz = _mm256_fmadd_pd(q2, dx, _mm256_fmadd_pd(q4, dy, _mm256_mul_pd(q5, dz)));
            let dqd = _mm256_fmadd_pd(dx, qx, _mm256_fmadd_pd(dy, qy, _mm256_mul_pd(dz, qz)));
            let r5 = _mm256_mul_pd(_mm256_mul_pd(ri2, ri2), ri);
            let tt = _mm256_fmadd_pd(_mm256_mul_pd(c25, dqd), _mm256_mul_pd(r5, ri2), mr3);
            acc[0] = _mm256_add_pd(acc[0], _mm256_fnmadd_pd(tt, dx, _mm256_mul_pd(qx, r5)));
            acc[1] = _mm256_add_pd(acc[1], _mm256_fnmadd_pd(tt, dy, _mm256_mul_pd(qy, r5)));
            acc[2] = _mm256_add_pd(acc[2], _mm256_fnmadd_pd(tt, dz, _mm256_mul_pd(qz, r5)));
            let pp = _mm256_fmadd_pd(m, ri, _mm256_mul_pd(half, _mm256_mul_pd(dqd, r5)));
            acc[3] = _mm256_sub_pd(acc[3], pp);
        }
        let mut pairs = 0u64;
        for &j in rej.iter() {
            let lo = sc.seg[j as usize] as usize;
            let len = sc.len[j as usize] as usize;
            let hi = lo + len.next_multiple_of(LANES);
            assert!(hi <= np);
            newton_acc::<P>(p, lo, hi, &s, &mut acc);
            pairs += len as u64;
        }
        let accepted = (sc.ncand - rej.len()) as u64;
        (
            [hsum(acc[0]), hsum(acc[1]), hsum(acc[2])],
            hsum(acc[3]),
            accepted,
            pairs,
        )
    }
}

/// The three vectorised sums with the AVX2 kernels; only called after `is_x86_feature_detected!`
/// confirmed AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn fields_avx2<const P: bool>(
    far: &NodeList,
    nw: &PartList,
    close: &PartList,
    r2: &mut [f64],
    inside: &mut Vec<u32>,
    x: Vec3,
    ha: f64,
    rk: f64,
    l: Vec3,
) -> (Vec3, f64) {
    let (a1, p1) = avx2::far_field::<P>(far, x, l);
    let (a2, p2) = avx2::newton::<P, false>(nw, r2, inside, x, ha, rk, l);
    let (a3, p3) = avx2::newton::<P, true>(close, r2, inside, x, ha, rk, l);
    (vec3::add(vec3::add(a1, a2), a3), p1 + p2 + p3)
}

/// The particles of every leaf, in tree order, each leaf padded to a multiple of LANES, and each
/// leaf's first entry by node index: the per-particle leaf test sums a rejected leaf straight
/// from here (no copy per group; every separation is wrapped in the kernel).
pub(super) fn leaf_parts(tree: &Tree) -> (PartList, Vec<u32>) {
    let mut p = PartList::default();
    let mut at = vec![u32::MAX; tree.nodes.len()];
    for (k, nd) in tree.nodes.iter().enumerate() {
        if nd.is_leaf() {
            at[k] = p.m.len() as u32;
            for j in nd.start..nd.end {
                let ju = j as usize;
                p.push(tree.x[ju], tree.m[ju], tree.h[ju], j);
            }
            p.pad();
        }
    }
    (p, at)
}

/// Everything one group's walk reads.
struct Ctx<'a> {
    tree: &'a Tree,
    /// The packed traversal array ([`walk_nodes`]).
    wn: Vec<WalkNode>,
    /// The particles in tree order, each leaf's padded to a multiple of LANES with massless
    /// entries, and where each leaf starts in it (by node index; [`leaf_parts`]).
    parts: PartList,
    leaf_at: Vec<u32>,
    soft: &'a Softening,
    theta2: f64,
    rk: f64,
    /// λ, or a negative value when the group expansion is off.
    lambda: f64,
    /// 1/(μθ)², or a negative value when rejected leaves are not tested per particle.
    leaf_open: f64,
    gh: Option<(Vec<f64>, Vec<f64>)>,
    /// 1/h in tree order.
    hinv: Vec<f64>,
    /// Every particle in tree order for the gathered softened pairs (x, m, h, 1/h, ζ, Ω; then a
    /// padding entry), empty unless `soft_avx2`.
    all: SoftClose,
    slot: Vec<u32>,
    sides: Vec3,
    avx2: bool,
    /// The walk on the mixed-precision kernels ([`Kernels::Mixed`]).
    mixed: bool,
    /// The softened pairs on the vector kernel (`avx2` and the softening is the walk's kernel's).
    soft_avx2: bool,
    /// 1/M, M the tree's total mass (1 if massless): the f32 kernels' mass unit.
    inv_mass: f64,
    /// The leaves' particles for the mixed-precision leaf test (empty unless `mixed`).
    #[cfg(target_arch = "x86_64")]
    leaves32: pairs::Leaves32,
    /// The target groups' rule ([`super::groups`]).
    rule: GroupRule,
}

/// Interaction counts of one group: (per-particle nodes, expansion nodes, pairs, softened pairs),
/// each summed over the group's active particles.
type Counts = [u64; 4];

/// Walk for group `a` and evaluate its active particles into `out` (tree order from the group's
/// first particle; entries of inactive particles are left alone). A's centre, size, box and h_max
/// are those of `a.shape` ([`super::groups`]), its particle range that of node `a.node`.
fn group<K: Kernel, const P: bool>(
    c: &Ctx,
    s: &mut Scratch,
    a: &GroupGeom,
    out: &mut [(Vec3, f64)],
) -> Counts {
    let u = start::<P>(c, s, a);
    lists::traverse::<P>(c, s, a, &u);
    finish::<K, P>(c, s, a, &u, out)
}

/// A group's units ([`lists::Units`]) and its lists cleared, before the traversal.
fn start<const P: bool>(c: &Ctx, s: &mut Scratch, a: &GroupGeom) -> lists::Units {
    let l = c.sides;
    // The group A's geometry, read here only: centre, size, h_max, box (via `gn`) and range
    // (`super::groups`: the node's, or its active particles').
    let gn = &a.shape;
    let (gsize, ghmax) = (gn.size, gn.hmax);
    s.far.clear();
    s.loc.clear();
    s.leaves.clear();
    s.close.clear();
    s.newton.clear();
    s.ck.clear();
    // The mixed-precision kernels' units (module `pairs`): L_g = s_A + R h_max,A and 1/M.
    let il = 1.0 / (gsize + c.rk * ghmax);
    // A quarter of the smallest periodic side: groups and per-particle leaves up to this size
    // keep the f32 rounding of wrapped pairs small (module `pairs`).
    let quarter = 0.25
        * l.iter()
            .filter(|&&side| side > 0.0)
            .fold(f64::INFINITY, |a, &b| a.min(b));
    // (A group of h = 0 particles has no length unit, one far smaller than the box has its f32
    // r⁻⁵ out of range, and one larger than a quarter of it (cut by the wrap) would round its
    // wrapped pairs at 2⁻²⁴ L/r: f64 kernels.)
    #[cfg(target_arch = "x86_64")]
    let mixed = c.mixed
        && il.is_finite()
        && (!P || (gsize <= quarter && l.iter().all(|&side| side * il <= pairs::MAX_SPAN)));
    #[cfg(not(target_arch = "x86_64"))]
    let mixed = false;
    let im = c.inv_mass;
    // The vector softened pairs gather the close particles from `Ctx::all` by tree position
    // (`s.ck`, `softening::avx2::gathered`); the scalar ones read `s.close`.
    let gathered = c.soft_avx2;
    #[cfg(target_arch = "x86_64")]
    if mixed {
        let m = &mut s.m32;
        m.far.clear();
        m.newton.clear();
        m.close.clear();
        m.cand.clear();
        m.open2.clear();
        m.node.clear();
        m.wrap = pairs::Wrap32::new(l, il);
    }
    #[cfg(target_arch = "x86_64")]
    let push16 = mixed && pairs::avx512_on();
    #[cfg(not(target_arch = "x86_64"))]
    let push16 = false;
    lists::Units {
        il,
        im,
        quarter,
        mixed,
        gathered,
        push16,
    }
}

/// After the traversal: the leaves' lists ([`lists::build_lists`]) and the sums at every active
/// particle of the group into `out`.
fn finish<K: Kernel, const P: bool>(
    c: &Ctx,
    s: &mut Scratch,
    a: &GroupGeom,
    u: &lists::Units,
    out: &mut [(Vec3, f64)],
) -> Counts {
    let tree = c.tree;
    let l = c.sides;
    let gn = &a.shape;
    let gc = gn.com;
    let (il, mixed, gathered) = (u.il, u.mixed, u.gathered);
    lists::build_lists::<P>(c, s, a, u);
    let n_local = s.loc.len() as u64;
    s.loc.pad();
    #[cfg(target_arch = "x86_64")]
    let local = if c.avx2 {
        // SAFETY: `avx2` is true only when the CPU reports AVX2 and FMA (checked in `walk`).
        unsafe { avx2::m2l(&s.loc) }
    } else {
        Local::of(&s.loc)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let local = Local::of(&s.loc);
    let mut n_far = s.far.len() as u64;
    let mut n_pairs = (s.close.m.len() + s.newton.m.len()) as u64;
    #[cfg(target_arch = "x86_64")]
    if mixed {
        let m = &mut s.m32;
        n_far = m.far.len() as u64;
        n_pairs = (m.close.len() + m.newton.len()) as u64;
        m.ncand = m.cand.len();
        m.nclose = m.close.len();
        m.far.pad();
        m.newton.pad::<false>();
        m.close.pad::<true>();
        m.cand.pad();
        m.open2.resize(m.cand.len(), 0.0);
    }
    s.far.pad();
    s.close.pad();
    s.newton.pad();
    let mut rej = std::mem::take(&mut s.rej);
    s.r2.resize(s.close.m.len(), 0.0);
    let mut counts = [0u64; 4];
    for ka in gn.start..gn.end {
        if c.slot[ka as usize] == u32::MAX {
            continue;
        }
        let ka = ka as usize;
        let xa = vec3::add(gc, nearest::<P>(vec3::sub(tree.x[ka], gc), l));
        let ha = tree.h[ka];
        s.inside.clear();
        #[cfg(target_arch = "x86_64")]
        let (mut acc, mut phi) = if mixed {
            // SAFETY: `mixed` is true only when the CPU reports AVX2 and FMA (checked in `walk`).
            let (a, p, na, np) =
                unsafe { mixed_fields::<P>(c, s, &mut rej, tree.x[ka], gc, ha, il) };
            counts[0] += na;
            counts[2] += np;
            (a, p)
        } else if c.avx2 {
            // SAFETY: `avx2` is true only when the CPU reports AVX2 and FMA (checked in `walk`).
            unsafe {
                fields_avx2::<P>(
                    &s.far,
                    &s.newton,
                    &s.close,
                    &mut s.r2,
                    &mut s.inside,
                    xa,
                    ha,
                    c.rk,
                    l,
                )
            }
        } else {
            fields::<P>(
                &s.far,
                &s.newton,
                &s.close,
                &mut s.r2,
                &mut s.inside,
                xa,
                ha,
                c.rk,
                l,
            )
        };
        #[cfg(not(target_arch = "x86_64"))]
        let (mut acc, mut phi) = fields::<P>(
            &s.far,
            &s.newton,
            &s.close,
            &mut s.r2,
            &mut s.inside,
            xa,
            ha,
            c.rk,
            l,
        );
        if s.ncand > 0 && !mixed {
            #[cfg(target_arch = "x86_64")]
            let (a, p, na, np) = if c.avx2 {
                // SAFETY: as above.
                unsafe { avx2::candidates::<P>(s, &c.parts, &mut rej, xa, l) }
            } else {
                candidates::<P>(s, &c.parts, &mut rej, xa, l)
            };
            #[cfg(not(target_arch = "x86_64"))]
            let (a, p, na, np) = candidates::<P>(s, &c.parts, &mut rej, xa, l);
            acc = vec3::add(acc, a);
            phi += p;
            counts[0] += na;
            counts[2] += np;
        }
        if n_local > 0 {
            let (a, p) = local.eval(vec3::sub(xa, gc));
            acc = vec3::add(acc, a);
            phi += p;
        }
        let mut ni = s.inside.len();
        let hai = c.hinv[ka];
        // Mixed kernels: the pairs the f32 reach mask routed here, with r² in f64 (module
        // `pairs`); counted as softened when within R max(h_a, h_b).
        let rk2 = c.rk * c.rk;
        if mixed {
            ni = 0;
        }
        let ga = c.gh.as_ref().map(|(z, o)| (z[ka], o[ka]));
        #[cfg(target_arch = "x86_64")]
        if gathered {
            let dummy = (s.ck.len() - 1) as u32;
            while !s.inside.len().is_multiple_of(4) {
                s.inside.push(dummy);
            }
            let g = ga.unwrap_or((0.0, 1.0));
            // SAFETY: `gathered` is `soft_avx2`, which implies `avx2`: the CPU reports AVX2 and
            // FMA; the indices are the close list's (the kernels never report a padding entry:
            // `pairs::close` drops them, the f64 ones are beyond every reach) and the dummy.
            // r² as the close kernel took it: without FMA on the mixed kernels (f64 from the
            // f64 offsets), with FMA on the f64 ones (`avx2::newton`).
            let (a, p, nw) = unsafe {
                use softening::avx2::gathered as gat;
                let (cl, ck, ix) = (&c.all, &s.ck[..], &s.inside[..]);
                let (h, g) = ([ha, hai], [g.0, g.1]);
                match (ga.is_some(), mixed) {
                    (true, true) => gat::<true, P, false>(c.soft, cl, ck, ix, gc, xa, l, h, g),
                    (false, true) => gat::<false, P, false>(c.soft, cl, ck, ix, gc, xa, l, h, g),
                    (true, false) => gat::<true, P, true>(c.soft, cl, ck, ix, gc, xa, l, h, g),
                    (false, false) => gat::<false, P, true>(c.soft, cl, ck, ix, gc, xa, l, h, g),
                }
            };
            acc = vec3::add(acc, a);
            phi += p;
            counts[0] += n_far;
            counts[1] += n_local;
            counts[2] += n_pairs;
            counts[3] += nw as u64;
            out[ka - gn.start as usize] = (acc, phi);
            continue;
        }
        for &j in &s.inside {
            let j = j as usize;
            let kb = s.close.k[j] as usize;
            let dx = nearest::<P>(
                [
                    xa[0] - s.close.x[j],
                    xa[1] - s.close.y[j],
                    xa[2] - s.close.z[j],
                ],
                l,
            );
            let gb = c.gh.as_ref().map(|(z, o)| (z[kb], o[kb]));
            let r2 = if mixed {
                let r2 = vec3::norm2(dx);
                let hm = ha.max(s.close.h[j]);
                ni += (r2 < rk2 * hm * hm) as usize;
                r2
            } else {
                s.r2[j]
            };
            let (f, p) = pair_inv::<K>(
                c.soft,
                r2,
                [ha, hai],
                [s.close.h[j], c.hinv[kb]],
                s.close.m[j],
                ga,
                gb,
                kb == ka,
            );
            vec3::axpy(&mut acc, f, dx);
            phi += p;
        }
        counts[0] += n_far;
        counts[1] += n_local;
        counts[2] += n_pairs;
        counts[3] += ni as u64;
        out[ka - gn.start as usize] = (acc, phi);
    }
    s.rej = rej;
    counts
}

/// Field at the active particles (original indices) from the tree, target groups by `rule`
/// ([`super::groups`]); see the module docs.
pub(crate) fn walk<K: Kernel>(
    tree: &Tree,
    soft: &Softening,
    theta: f64,
    tuning: WalkTuning,
    rule: GroupRule,
    gradh: Option<GradH>,
    active: &[usize],
) -> Result<GravityField> {
    walk_rule::<K>(tree, soft, theta, tuning, rule, gradh, active, None)
}

/// [`walk`] with the node groups ([`GroupRule::Nodes`], the solver's default) and the kernels
/// `kernels` (tests; [`Kernels::Avx2`] and [`Kernels::Mixed`] fall back to the portable loops on
/// a CPU without AVX2 and FMA).
#[cfg(test)]
pub(crate) fn walk_with<K: Kernel>(
    tree: &Tree,
    soft: &Softening,
    theta: f64,
    tuning: WalkTuning,
    gradh: Option<GradH>,
    active: &[usize],
    kernels: Kernels,
) -> Result<GravityField> {
    walk_rule::<K>(
        tree,
        soft,
        theta,
        tuning,
        GroupRule::Nodes,
        gradh,
        active,
        Some(kernels),
    )
}

/// [`walk_with`] with the group rule given; `kernels` None: the best the CPU has.
#[allow(clippy::too_many_arguments)]
pub(crate) fn walk_rule<K: Kernel>(
    tree: &Tree,
    soft: &Softening,
    theta: f64,
    tuning: WalkTuning,
    rule: GroupRule,
    gradh: Option<GradH>,
    active: &[usize],
    kernels: Option<Kernels>,
) -> Result<GravityField> {
    let n = tree.len();
    tuning.validate()?;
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
    let periodic = tree.domain.periodic.iter().any(|&p| p);
    let mut sides = [0.0; 3];
    for d in 0..3 {
        if tree.domain.periodic[d] {
            sides[d] = tree.domain.side(d);
        }
    }
    // Groups by `rule` (module `groups`), in tree order (disjoint, increasing particle ranges);
    // periodic: none larger than a quarter of the smallest periodic side unless a leaf (the
    // f32 kernels' limit, `start`).
    let max_size = 0.25
        * sides
            .iter()
            .filter(|&&side| side > 0.0)
            .fold(f64::INFINITY, |a, &b| a.min(b));
    let groups = groups::select(
        tree,
        &groups::active_prefix(&slot),
        tuning.group_size,
        rule,
        max_size,
    );
    #[cfg(target_arch = "x86_64")]
    let avx2 = kernels != Some(Kernels::Portable)
        && is_x86_feature_detected!("avx2")
        && is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    let avx2 = {
        let _ = kernels;
        false
    };
    let mixed = avx2 && kernels.is_none_or(|k| k == Kernels::Mixed);
    let (parts, leaf_at) = leaf_parts(tree);
    let mass = tree.nodes.first().map_or(0.0, |r| r.mass);
    let inv_mass = if mass > 0.0 && mass.is_finite() {
        1.0 / mass
    } else {
        1.0
    };
    let hinv: Vec<f64> = tree.h.iter().map(|&h| 1.0 / h).collect();
    let soft_avx2 = avx2 && soft.kernel_name() == K::NAME && soft.shape().0 <= 3;
    let mut all = SoftClose::default();
    if soft_avx2 {
        all.rec = (0..n)
            .into_par_iter()
            .map(|k| {
                let (z, o) = gh.as_ref().map_or((0.0, 1.0), |(z, o)| (z[k], o[k]));
                softening::Rec::new(tree.x[k], tree.m[k], tree.h[k], hinv[k], z, o)
            })
            .collect();
        all.close_list();
    }
    let ctx = Ctx {
        tree,
        wn: walk_nodes(tree),
        parts,
        leaf_at,
        soft,
        theta2: theta * theta,
        rk: soft.radius(),
        lambda: if periodic || tuning.taylor_ratio == 0.0 {
            -1.0
        } else {
            tuning.taylor_ratio
        },
        leaf_open: if tuning.leaf_ratio > 0.0 {
            1.0 / (tuning.leaf_ratio * theta).powi(2)
        } else {
            -1.0
        },
        gh,
        hinv,
        all,
        slot,
        sides,
        avx2,
        mixed,
        soft_avx2,
        inv_mass,
        #[cfg(target_arch = "x86_64")]
        leaves32: if mixed {
            pairs::Leaves32::of(tree, inv_mass)
        } else {
            Default::default()
        },
        rule,
    };
    // Results in tree order; each group owns the disjoint slice of its particle range.
    let mut res: Vec<(Vec3, f64)> = vec![([0.0; 3], 0.0); n];
    let mut jobs: Vec<(u32, &mut [(Vec3, f64)])> = Vec::with_capacity(groups.len());
    {
        let mut rest: &mut [(Vec3, f64)] = &mut res;
        let mut at = 0usize;
        for &g in &groups {
            let nd = &tree.nodes[g as usize];
            let (_, tail) = std::mem::take(&mut rest).split_at_mut(nd.start as usize - at);
            let (mine, tail) = tail.split_at_mut(nd.len());
            jobs.push((g, mine));
            rest = tail;
            at = nd.end as usize;
        }
    }
    let counts: Counts = jobs
        .into_par_iter()
        // One group per task (`force::FORCE_TASK` says why).
        .with_max_len(1)
        .map_init(Scratch::default, |s, (g, out)| {
            let a = groups::geometry(ctx.tree, &ctx.slot, g, ctx.rule);
            if periodic {
                group::<K, true>(&ctx, s, &a, out)
            } else {
                group::<K, false>(&ctx, s, &a, out)
            }
        })
        .reduce(
            || [0; 4],
            |a, b| [a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]],
        );
    let mut field = GravityField {
        accel: vec![[0.0; 3]; active.len()],
        phi: vec![0.0; active.len()],
        node_interactions: counts[0],
        local_interactions: counts[1],
        pair_interactions: counts[2],
        softened_pairs: counts[3],
    };
    for (k, &sl) in ctx.slot.iter().enumerate() {
        if sl != u32::MAX {
            field.accel[sl as usize] = res[k].0;
            field.phi[sl as usize] = res[k].1;
        }
    }
    Ok(field)
}
