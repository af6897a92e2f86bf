//! Mixed-precision kernels of the walk (AVX2 + FMA): the Newtonian pairs and the multipole (M2P)
//! evaluations in 8-lane f32, sums carried in f64. On a CPU with AVX-512 each public kernel runs
//! its 16-lane copy in [`avx512`] instead ([`avx512_on`]; same formulae, different rounding).
//!
//! **Units and range.** Every separation is taken relative to the group's centre c in f64 and
//! only then rounded to f32, in the group's own length unit L_g = s_A + R h_max,A, with masses in
//! units of the tree's total mass M: every accepted node and every leaf beyond the reach lies at
//! r ≥ L_g, a Newtonian close pair at r ≥ R h_a, so r/L_g stays within a few decades of 1 and no
//! term of r⁻³, r⁻⁵ or (d·Q·d) r⁻⁷ (evaluated as (d·Q·d r⁻²) r⁻⁵) leaves the f32 range whatever
//! the units of the scene. The caller multiplies the sums by M/L_g² (a) and M/L_g (φ).
//!
//! **Precision.** A separation x_a − x_b = (x_a − c) − (x_b − c) carries the rounding of both
//! offsets, 2⁻²⁴ |x − c| each, i.e. ≤ 6e-8 (1 + s_A/r) relative for r beyond the reach; 1/r is
//! `_mm256_rsqrt_ps` (relative error ≤ 1.5·2⁻¹², Intel and AMD manuals) refined by one
//! Newton–Raphson step y ← y (3 − r² y²)/2, which squares the error: ≤ 1.5 (1.5·2⁻¹²)² ≈ 2e-7.
//! Each 8-lane block of at most [`BLOCK`] chunks is summed in f32 and then added to f64
//! accumulators, so the rounding of the long sums is that of f64 apart from ≤ 128-term f32
//! partial sums (≈ 1e-6 of the block's largest term at worst). The softened pairs (the PM07
//! potential, the ζ terms) stay f64: the caller recomputes their r² in f64, and the f32 reach mask
//! only routes pairs: a pair within (1 + 1e-4) of the reach in f32 r² goes to the f64 softened
//! pass ([`super::pair_inv`] returns the exact Newtonian pair for q ≥ R), so no pair within the
//! reach is ever taken as Newtonian unless its f32 r² is off by more than 1e-4, which needs
//! |x − c| > 10³ r (the effect is then O((1e-4)²) of the pair: the softened force is C¹ at R).
//!
//! **Periodic boxes** (the kernels with `P`). The caller takes each offset from c at its f64
//! per-axis minimum image, |x_b − c| ≤ L/2 (nodes, particles, the target; for a rejected leaf the
//! target's offset from the leaf's centre), before rounding; each pair's separation d is then
//! wrapped once more in f32 per periodic axis, d ← d − L′ rint(d/L′) with L′ = L/L_g ([`Wrap32`]),
//! the image of the f64 walk's second per-pair wrap (`walk::wrap1`; the two differ only for
//! |d| within rounding of L/2, where both images are at the same r and the minimum-image force
//! jumps anyway). A pair the f32 wrap leaves alone carries the rounding of its two offsets,
//! ≤ 2⁻²⁴ (2 s_A + r), as in the open box. A wrapped pair had |x_b − c| > L/2 − s_A, is at
//! r ≥ L/2 − s_A after the wrap and loses ≤ 2⁻²⁴ (L + s_A) (the offsets, L′, the result), i.e.
//! ≤ 2⁻²⁴ (L + s_A)/(L/2 − s_A) ≤ 5·2⁻²⁴ = 3e-7 relative for s_A ≤ L/4; a rejected leaf's pairs
//! likewise with its size ≤ L/4 (the leaf's offsets e_k). The caller keeps larger groups (one
//! cut by the wrap, its centre across the box from its particles) on the f64 kernels and sums
//! larger leaves from the group's own imaged list. The padding entries land anywhere once
//! wrapped: r² is floored at [`R2_MIN`] there (no 0·∞), and the caller drops the padding's
//! indices from the close list's within-reach output. r/L_g ≤ √3 L′/2 keeps r⁻⁵ normal in f32
//! for L′ ≤ [`MAX_SPAN`].
use super::reserve_all;
use crate::simd::SimdPath;
use crate::vec3::Vec3;
use std::arch::x86_64::*;
use std::sync::atomic::{AtomicU8, Ordering};

pub(super) mod avx512;

/// Whether the kernels below run their AVX-512 copies ([`avx512`]) and the softened pairs their
/// AVX-512 VL build (`softening::avx2::gathered_vl`): the CPU has AVX-512 F, DQ and VL and
/// POPCNT ([`avx512::detected`]) and `SPMHD_SIMD` ([`SimdPath::chosen`]) does not name a narrower
/// path (`avx2` or `scalar` keep the walk on its AVX2 kernels). Decided once per process.
pub(crate) fn avx512_on() -> bool {
    static ON: AtomicU8 = AtomicU8::new(0);
    match ON.load(Ordering::Relaxed) {
        1 => false,
        2 => true,
        _ => {
            let on = avx512::detected() && SimdPath::chosen() == SimdPath::Avx512;
            ON.store(1 + on as u8, Ordering::Relaxed);
            on
        }
    }
}

/// f32 lanes per instruction.
pub(super) const L32: usize = 8;
/// Chunks of 8 summed in f32 before the partial sums go to the f64 accumulators.
pub(super) const BLOCK: usize = 16;
/// Offset of a padding entry in group units (massless; r² = 3e8 keeps every power of 1/r normal).
const FAR32: f32 = 1e4;
/// A close pair goes to the f64 softened pass when its f32 r² is below (1 + this) × reach².
const REACH_MARGIN: f32 = 1e-4;
/// Floor of a wrapped r² (group units): a padding entry may wrap onto the target, and with
/// r² ≥ 1e-14, r⁻⁵ ≤ 1e35 stays finite, so its zero mass and quadrupole give exact zeros. Real
/// entries are beyond the reach, r ≫ 1e-7 L_g.
pub(super) const R2_MIN: f32 = 1e-14;
/// Largest box side in group units for the periodic f32 kernels (module docs: r⁻⁵ stays a normal
/// f32 for r ≤ √3·10⁶/2); a group in a box larger than this uses the f64 kernels.
pub(super) const MAX_SPAN: f64 = 1e6;

/// The periodic images in group units (module docs): per axis the side L′ = L/L_g and 1/L′,
/// both 0 on open axes (where the wrap then subtracts exactly 0).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Wrap32 {
    pub l: [f32; 3],
    pub il: [f32; 3],
}

impl Wrap32 {
    /// The images of a box with `sides` (0 on open axes) for a group of length unit 1/`il`.
    pub fn new(sides: Vec3, il: f64) -> Self {
        let l = sides.map(|s| (s * il) as f32);
        Wrap32 {
            l,
            il: l.map(|v| if v > 0.0 { 1.0 / v } else { 0.0 }),
        }
    }
}

/// [`Wrap32`] in registers.
struct WrapV {
    l: [__m256; 3],
    il: [__m256; 3],
}

#[inline(always)]
unsafe fn wrapv(w: &Wrap32) -> WrapV {
    WrapV {
        l: [
            _mm256_set1_ps(w.l[0]),
            _mm256_set1_ps(w.l[1]),
            _mm256_set1_ps(w.l[2]),
        ],
        il: [
            _mm256_set1_ps(w.il[0]),
            _mm256_set1_ps(w.il[1]),
            _mm256_set1_ps(w.il[2]),
        ],
    }
}

/// d − L′ rint(d/L′) for one axis.
#[inline(always)]
unsafe fn wrap1(d: __m256, l: __m256, il: __m256) -> __m256 {
    let n =
        _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(_mm256_mul_ps(d, il));
    _mm256_fnmadd_ps(n, l, d)
}

/// Per-axis minimum image of 8 separations when P: d − L′ rint(d/L′) (module docs).
#[inline(always)]
unsafe fn wrap<const P: bool>(d: [__m256; 3], w: &WrapV) -> [__m256; 3] {
    if !P {
        return d;
    }
    [
        wrap1(d[0], w.l[0], w.il[0]),
        wrap1(d[1], w.l[1], w.il[1]),
        wrap1(d[2], w.l[2], w.il[2]),
    ]
}

/// r² of 8 separations, floored at [`R2_MIN`] when P (padding, module docs).
#[inline(always)]
unsafe fn norm2p<const P: bool>(d: &[__m256; 3]) -> __m256 {
    let r2 = norm2(d);
    if P {
        _mm256_max_ps(r2, _mm256_set1_ps(R2_MIN))
    } else {
        r2
    }
}

/// Multipoles in group units (SoA, padded to [`L32`]).
#[derive(Default)]
pub(super) struct Nodes32 {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
    pub m: Vec<f32>,
    pub q: [Vec<f32>; 6],
    /// Entries every field has room for (one capacity check per push, as `walk::NodeList`).
    cap: usize,
    /// Entries written: `push` writes past the fields' lengths and only [`Nodes32::pad`] sets
    /// them (one length store per list instead of one per field and entry).
    n: usize,
}

impl Nodes32 {
    pub fn clear(&mut self) {
        for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.m] {
            v.clear();
        }
        for v in self.q.iter_mut() {
            v.clear();
        }
        self.n = 0;
    }
    pub fn len(&self) -> usize {
        self.n
    }
    #[cold]
    fn grow(&mut self) {
        self.sync();
        let want = (2 * self.n).max(64);
        let [x, y, z, m] = [&mut self.x, &mut self.y, &mut self.z, &mut self.m];
        self.cap = reserve_all([x, y, z, m].into_iter().chain(self.q.iter_mut()), want);
    }
    /// Every field's length to the entries written.
    fn sync(&mut self) {
        let n = self.n;
        // SAFETY: entries < n of every field were written by `push` (n ≤ cap ≤ capacity).
        unsafe {
            for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.m] {
                v.set_len(n);
            }
            for v in self.q.iter_mut() {
                v.set_len(n);
            }
        }
    }
    /// A node at d from the centre (f64), mass m, traceless quadrupole q, scaled by 1/L (length)
    /// and 1/M (mass).
    #[inline(always)]
    pub fn push(&mut self, d: Vec3, m: f64, q: &[f64; 6], il: f64, im: f64) {
        let n = self.n;
        if n >= self.cap {
            self.grow();
        }
        let sq = im * il * il;
        // SAFETY: every field has capacity ≥ cap > n (they grow together in `grow`); entries
        // ≥ the fields' lengths are written only here, the lengths set in `sync`.
        unsafe {
            self.x.as_mut_ptr().add(n).write((d[0] * il) as f32);
            self.y.as_mut_ptr().add(n).write((d[1] * il) as f32);
            self.z.as_mut_ptr().add(n).write((d[2] * il) as f32);
            self.m.as_mut_ptr().add(n).write((m * im) as f32);
            for k in 0..6 {
                self.q[k].as_mut_ptr().add(n).write((q[k] * sq) as f32);
            }
        }
        self.n = n + 1;
    }
    /// Pad to a multiple of [`L32`] with massless entries and set the fields' lengths (before
    /// any kernel reads the list).
    pub fn pad(&mut self) {
        while !self.n.is_multiple_of(L32) {
            let d = [FAR32 as f64; 3];
            self.push(d, 0.0, &[0.0; 6], 1.0, 1.0);
        }
        self.sync();
    }
}

/// Particles in group units (SoA, padded to [`L32`]); `h` only for the close list.
#[derive(Default)]
pub(super) struct Parts32 {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
    pub m: Vec<f32>,
    pub h: Vec<f32>,
    /// As [`Nodes32`]'s.
    cap: usize,
    /// As [`Nodes32`]'s (`h` only for lists pushed with `H`).
    n: usize,
    hn: bool,
}

impl Parts32 {
    pub fn clear(&mut self) {
        for v in [
            &mut self.x,
            &mut self.y,
            &mut self.z,
            &mut self.m,
            &mut self.h,
        ] {
            v.clear();
        }
        self.n = 0;
    }
    pub fn len(&self) -> usize {
        self.n
    }
    /// Every field's length to the entries written (`h` too if the list is pushed with `H`).
    fn sync(&mut self) {
        let n = self.n;
        // SAFETY: as in `Nodes32::sync`; `h` only when its entries were written (`hn`).
        unsafe {
            for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.m] {
                v.set_len(n);
            }
            if self.hn {
                self.h.set_len(n);
            }
        }
    }
    #[cold]
    fn grow(&mut self) {
        self.sync();
        let want = (2 * self.n).max(64);
        let [x, y, z, m, h] = [
            &mut self.x,
            &mut self.y,
            &mut self.z,
            &mut self.m,
            &mut self.h,
        ];
        self.cap = reserve_all([x, y, z, m, h].into_iter(), want);
    }
    /// A particle at d from the centre with mass m (and smoothing length h when `H`), scaled.
    /// A list is pushed with one `H` only.
    #[inline(always)]
    pub fn push<const H: bool>(&mut self, d: Vec3, m: f64, h: f64, il: f64, im: f64) {
        let n = self.n;
        if n >= self.cap {
            self.grow();
        }
        self.hn = H;
        // SAFETY: as in `Nodes32::push` (a list is pushed with one H only, so with H every
        // entry < n of `h` is written).
        unsafe {
            self.x.as_mut_ptr().add(n).write((d[0] * il) as f32);
            self.y.as_mut_ptr().add(n).write((d[1] * il) as f32);
            self.z.as_mut_ptr().add(n).write((d[2] * il) as f32);
            self.m.as_mut_ptr().add(n).write((m * im) as f32);
            if H {
                self.h.as_mut_ptr().add(n).write((h * il) as f32);
            }
        }
        self.n = n + 1;
    }
    /// As [`Nodes32::pad`].
    pub fn pad<const H: bool>(&mut self) {
        while !self.n.is_multiple_of(L32) {
            self.push::<H>([FAR32 as f64; 3], 0.0, 0.0, 1.0, 1.0);
        }
        self.hn = H;
        self.sync();
    }
}

/// Every leaf's particles as offsets from the leaf's centre of mass (tree units, f32) and masses
/// in units of the tree's mass, each leaf padded to [`L32`], with each leaf's first entry by node
/// index (u32::MAX for internal nodes). Built once per walk; a group's rejected leaf is summed
/// from here with the offsets scaled to the group's units inside the kernel.
#[derive(Default)]
pub(super) struct Leaves32 {
    pub p: Parts32,
    pub at: Vec<u32>,
}

impl Leaves32 {
    pub fn of(tree: &crate::neighbours::tree::Tree, im: f64) -> Self {
        let mut p = Parts32::default();
        let mut at = vec![u32::MAX; tree.nodes.len()];
        for (k, nd) in tree.nodes.iter().enumerate() {
            if nd.is_leaf() {
                at[k] = p.len() as u32;
                for j in nd.start as usize..nd.end as usize {
                    let d = crate::vec3::sub(tree.x[j], nd.com);
                    p.push::<false>(d, tree.m[j], 0.0, 1.0, im);
                }
                p.pad::<false>();
            }
        }
        Leaves32 { p, at }
    }
}

/// f64 accumulators of (a_x, a_y, a_z, φ), 4 lanes each.
pub(super) type Acc = [__m256d; 4];

#[inline(always)]
unsafe fn flush(acc: &mut Acc, f: &[__m256; 4]) {
    for k in 0..4 {
        let lo = _mm256_cvtps_pd(_mm256_castps256_ps128(f[k]));
        let hi = _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(f[k]));
        acc[k] = _mm256_add_pd(acc[k], _mm256_add_pd(lo, hi));
    }
}

/// Sum of the 4 lanes of each accumulator.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn total(acc: &Acc) -> [f64; 4] {
    let mut out = [0.0; 4];
    for k in 0..4 {
        let mut a = [0.0; 4];
        _mm256_storeu_pd(a.as_mut_ptr(), acc[k]);
        out[k] = (a[0] + a[1]) + (a[2] + a[3]);
    }
    out
}

#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn zero() -> Acc {
    [_mm256_setzero_pd(); 4]
}

/// 1/√r² to ≈ 2e-7: the hardware estimate and one Newton–Raphson step (module docs).
#[inline(always)]
unsafe fn rsqrt(r2: __m256) -> __m256 {
    let y = _mm256_rsqrt_ps(r2);
    let t = _mm256_fnmadd_ps(_mm256_mul_ps(r2, y), y, _mm256_set1_ps(3.0));
    _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(0.5), y), t)
}

#[inline(always)]
unsafe fn ld(v: &[f32], j: usize) -> __m256 {
    _mm256_loadu_ps(v.as_ptr().add(j))
}

/// Monopole + quadrupole field of 8 nodes at separation d (target − node), `ri` = 1/r (0 in
/// lanes to be dropped), added to the f32 partial sums: a = −m d/r³ + Q·d/r⁵ − (5/2)(d·Q·d) d/r⁷,
/// φ = −m/r − (d·Q·d)/(2r⁵) (module `walk`).
#[inline(always)]
unsafe fn m2p8(f: &Nodes32, j: usize, d: [__m256; 3], ri: __m256, s: &mut [__m256; 4]) {
    let [dx, dy, dz] = d;
    let ri2 = _mm256_mul_ps(ri, ri);
    let ri3 = _mm256_mul_ps(ri, ri2);
    let ri5 = _mm256_mul_ps(ri3, ri2);
    let m = ld(&f.m, j);
    let q: [__m256; 6] = std::array::from_fn(|k| ld(&f.q[k], j));
    let qx = _mm256_fmadd_ps(q[0], dx, _mm256_fmadd_ps(q[1], dy, _mm256_mul_ps(q[2], dz)));
    let qy = _mm256_fmadd_ps(q[1], dx, _mm256_fmadd_ps(q[3], dy, _mm256_mul_ps(q[4], dz)));
    let qz = _mm256_fmadd_ps(q[2], dx, _mm256_fmadd_ps(q[4], dy, _mm256_mul_ps(q[5], dz)));
    let dqd = _mm256_fmadd_ps(dx, qx, _mm256_fmadd_ps(dy, qy, _mm256_mul_ps(dz, qz)));
    // u = (d·Q·d) r⁻⁴ (no r⁻⁷ intermediate): a = Q·d r⁻⁵ − (m + 5u/2) r⁻³ d, φ = −(m + u/2)/r.
    let u = _mm256_mul_ps(_mm256_mul_ps(dqd, ri2), ri2);
    let tt = _mm256_mul_ps(_mm256_fmadd_ps(_mm256_set1_ps(2.5), u, m), ri3);
    s[0] = _mm256_add_ps(s[0], _mm256_fmsub_ps(qx, ri5, _mm256_mul_ps(tt, dx)));
    s[1] = _mm256_add_ps(s[1], _mm256_fmsub_ps(qy, ri5, _mm256_mul_ps(tt, dy)));
    s[2] = _mm256_add_ps(s[2], _mm256_fmsub_ps(qz, ri5, _mm256_mul_ps(tt, dz)));
    let p = _mm256_mul_ps(_mm256_fmadd_ps(_mm256_set1_ps(0.5), u, m), ri);
    s[3] = _mm256_sub_ps(s[3], p);
}

#[inline(always)]
unsafe fn sep(t: [f32; 3]) -> [__m256; 3] {
    [
        _mm256_set1_ps(t[0]),
        _mm256_set1_ps(t[1]),
        _mm256_set1_ps(t[2]),
    ]
}

#[inline(always)]
unsafe fn d3(t: &[__m256; 3], x: &[f32], y: &[f32], z: &[f32], j: usize) -> [__m256; 3] {
    [
        _mm256_sub_ps(t[0], ld(x, j)),
        _mm256_sub_ps(t[1], ld(y, j)),
        _mm256_sub_ps(t[2], ld(z, j)),
    ]
}

#[inline(always)]
unsafe fn norm2(d: &[__m256; 3]) -> __m256 {
    _mm256_fmadd_ps(
        d[0],
        d[0],
        _mm256_fmadd_ps(d[1], d[1], _mm256_mul_ps(d[2], d[2])),
    )
}

/// M2P of every node of `f` at the target t (group units) into `acc` (images `w` when P).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn m2p<const P: bool>(f: &Nodes32, t: [f32; 3], w: &Wrap32, acc: &mut Acc) {
    let n = f.len();
    assert!(n.is_multiple_of(L32) && f.x.len() == n && f.y.len() == n && f.z.len() == n);
    assert!(f.q.iter().all(|q| q.len() == n));
    if avx512_on() {
        return avx512::m2p::<P>(f, t, w, acc);
    }
    m2p_avx2::<P>(f, t, w, acc)
}

/// [`m2p`] on 8 lanes.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn m2p_avx2<const P: bool>(f: &Nodes32, t: [f32; 3], w: &Wrap32, acc: &mut Acc) {
    let n = f.len();
    let tv = sep(t);
    let wv = wrapv(w);
    for b in (0..n).step_by(L32 * BLOCK) {
        let mut s = [_mm256_setzero_ps(); 4];
        for j in (b..n.min(b + L32 * BLOCK)).step_by(L32) {
            let d = wrap::<P>(d3(&tv, &f.x, &f.y, &f.z, j), &wv);
            let ri = rsqrt(norm2p::<P>(&d));
            m2p8(f, j, d, ri, &mut s);
        }
        flush(acc, &s);
    }
}

/// Newtonian sum over entries `lo..hi` (a multiple of 8) of `p` at the target t, the entries'
/// positions scaled by `sc` first (1 for a group's own lists; L/L_g for a leaf's offsets, t then
/// being the target's offset from the leaf's centre): a = −m d/r³, φ = −m/r (images `w` when P).
#[inline(always)]
unsafe fn newton_in<const P: bool>(
    p: &Parts32,
    lo: usize,
    hi: usize,
    t: [f32; 3],
    sc: f32,
    w: &Wrap32,
    acc: &mut Acc,
) {
    let tv = sep(t);
    let scv = _mm256_set1_ps(sc);
    let wv = wrapv(w);
    for b in (lo..hi).step_by(L32 * BLOCK) {
        let mut s = [_mm256_setzero_ps(); 4];
        for j in (b..hi.min(b + L32 * BLOCK)).step_by(L32) {
            let [dx, dy, dz] = wrap::<P>(
                [
                    _mm256_fnmadd_ps(ld(&p.x, j), scv, tv[0]),
                    _mm256_fnmadd_ps(ld(&p.y, j), scv, tv[1]),
                    _mm256_fnmadd_ps(ld(&p.z, j), scv, tv[2]),
                ],
                &wv,
            );
            let ri = rsqrt(norm2p::<P>(&[dx, dy, dz]));
            let mri = _mm256_mul_ps(ld(&p.m, j), ri);
            let mr3 = _mm256_mul_ps(mri, _mm256_mul_ps(ri, ri));
            s[0] = _mm256_fnmadd_ps(mr3, dx, s[0]);
            s[1] = _mm256_fnmadd_ps(mr3, dy, s[1]);
            s[2] = _mm256_fnmadd_ps(mr3, dz, s[2]);
            s[3] = _mm256_sub_ps(s[3], mri);
        }
        flush(acc, &s);
    }
}

/// Newtonian sum over all of `p` (entries beyond every target's reach) at t.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn newton<const P: bool>(p: &Parts32, t: [f32; 3], w: &Wrap32, acc: &mut Acc) {
    let n = p.len();
    assert!(n.is_multiple_of(L32) && p.x.len() == n && p.y.len() == n && p.z.len() == n);
    assert!(p.m.len() == n);
    if avx512_on() {
        return avx512::newton::<P>(p, t, w, acc);
    }
    newton_avx2::<P>(p, t, w, acc)
}

/// [`newton`] on 8 lanes.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn newton_avx2<const P: bool>(
    p: &Parts32,
    t: [f32; 3],
    w: &Wrap32,
    acc: &mut Acc,
) {
    newton_in::<P>(p, 0, p.len(), t, 1.0, w, acc);
}

/// For each 8-bit mask, the positions of its set bits in increasing order (then zeros).
static SET_BITS: [[u32; L32]; 256] = {
    let mut t = [[0u32; L32]; 256];
    let mut b = 0;
    while b < 256 {
        let (mut k, mut w) = (0, 0);
        while k < L32 {
            if b >> k & 1 == 1 {
                t[b][w] = k as u32;
                w += 1;
            }
            k += 1;
        }
        b += 1;
    }
    t
};

/// Number of set bits of each 8-bit mask (no `popcnt` needed beyond AVX2 + FMA).
static SET_COUNT: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut b = 0;
    while b < 256 {
        t[b] = (b as u32).count_ones() as u8;
        b += 1;
    }
    t
};

/// Append j + k for each set bit k of the 8-bit `bits`: one table load, add and store. The
/// caller reserved room for 8 more entries than it appends in all (no call in the loop: a call
/// would spill every vector register, none is callee-saved).
#[inline(always)]
unsafe fn compact8(v: &mut Vec<u32>, j: u32, bits: u32) {
    let n = v.len();
    debug_assert!(v.capacity() >= n + L32);
    // SAFETY: capacity ≥ n + 8 (caller); the length grows over the written slots only.
    let ks = _mm256_loadu_si256(SET_BITS[(bits & 0xff) as usize].as_ptr().cast());
    let idx = _mm256_add_epi32(ks, _mm256_set1_epi32(j as i32));
    _mm256_storeu_si256(v.as_mut_ptr().add(n).cast(), idx);
    v.set_len(n + SET_COUNT[(bits & 0xff) as usize] as usize);
}

/// Newtonian sum over the close list at the target (t, h_a in group units), the pairs within
/// (1 + 1e-4) R max(h_a, h_b) in f32 masked out and their indices pushed to `inside` (module
/// docs: the f64 softened pass decides them). When P, with the images `w`, and the padding's
/// indices (≥ `real`, the entries before padding) dropped from `inside`.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn close<const P: bool>(
    p: &Parts32,
    real: usize,
    t: [f32; 3],
    ha: f32,
    rk: f32,
    w: &Wrap32,
    inside: &mut Vec<u32>,
    acc: &mut Acc,
) {
    let n = p.len();
    assert!(n.is_multiple_of(L32) && p.x.len() == n && p.y.len() == n && p.z.len() == n);
    assert!(p.h.len() == n && p.m.len() == n);
    if avx512_on() {
        avx512::close::<P>(p, t, ha, rk, w, inside, acc);
    } else {
        close_avx2::<P>(p, t, ha, rk, w, inside, acc);
    }
    if P {
        // The indices are increasing and the padding is last.
        while inside.last().is_some_and(|&j| j as usize >= real) {
            inside.pop();
        }
    }
}

/// [`close`] on 8 lanes, the padding's indices kept.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn close_avx2<const P: bool>(
    p: &Parts32,
    t: [f32; 3],
    ha: f32,
    rk: f32,
    w: &Wrap32,
    inside: &mut Vec<u32>,
    acc: &mut Acc,
) {
    let n = p.len();
    let tv = sep(t);
    let hav = _mm256_set1_ps(ha);
    let rk2 = _mm256_set1_ps(rk * rk * (1.0 + REACH_MARGIN));
    let wv = wrapv(w);
    // Room for every entry and one 8-lane store past them (`compact8`).
    inside.reserve(n + L32);
    for b in (0..n).step_by(L32 * BLOCK) {
        let mut s = [_mm256_setzero_ps(); 4];
        for j in (b..n.min(b + L32 * BLOCK)).step_by(L32) {
            let d = wrap::<P>(d3(&tv, &p.x, &p.y, &p.z, j), &wv);
            let r2 = norm2p::<P>(&d);
            let hm = _mm256_max_ps(hav, ld(&p.h, j));
            let within = _mm256_cmp_ps::<_CMP_LT_OQ>(r2, _mm256_mul_ps(rk2, _mm256_mul_ps(hm, hm)));
            // Lanes within reach (r = 0 among them: NaN there) are masked, not multiplied.
            let ri = _mm256_andnot_ps(within, rsqrt(r2));
            compact8(inside, j as u32, _mm256_movemask_ps(within) as u32);
            let mri = _mm256_mul_ps(ld(&p.m, j), ri);
            let mr3 = _mm256_mul_ps(mri, _mm256_mul_ps(ri, ri));
            s[0] = _mm256_fnmadd_ps(mr3, d[0], s[0]);
            s[1] = _mm256_fnmadd_ps(mr3, d[1], s[1]);
            s[2] = _mm256_fnmadd_ps(mr3, d[2], s[2]);
            s[3] = _mm256_sub_ps(s[3], mri);
        }
        flush(acc, &s);
    }
}

/// The leaves tested per particle: M2P of the ones with r² > `open2` (group units) at t, the
/// others' indices into `rej` (their particles are summed by [`leaf`]); images `w` when P (the
/// padding, open2 = 0, is never rejected: r² ≥ [`R2_MIN`] there).
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn candidates<const P: bool>(
    f: &Nodes32,
    open2: &[f32],
    t: [f32; 3],
    w: &Wrap32,
    rej: &mut Vec<u32>,
    acc: &mut Acc,
) {
    let n = f.len();
    assert!(n.is_multiple_of(L32) && f.x.len() == n && f.y.len() == n && f.z.len() == n);
    assert!(f.q.iter().all(|q| q.len() == n) && open2.len() == n && f.m.len() == n);
    if avx512_on() {
        return avx512::candidates::<P>(f, open2, t, w, rej, acc);
    }
    candidates_avx2::<P>(f, open2, t, w, rej, acc)
}

/// [`candidates`] on 8 lanes.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn candidates_avx2<const P: bool>(
    f: &Nodes32,
    open2: &[f32],
    t: [f32; 3],
    w: &Wrap32,
    rej: &mut Vec<u32>,
    acc: &mut Acc,
) {
    let n = f.len();
    let tv = sep(t);
    let wv = wrapv(w);
    rej.clear();
    rej.reserve(n + L32);
    for b in (0..n).step_by(L32 * BLOCK) {
        let mut s = [_mm256_setzero_ps(); 4];
        for j in (b..n.min(b + L32 * BLOCK)).step_by(L32) {
            let d = wrap::<P>(d3(&tv, &f.x, &f.y, &f.z, j), &wv);
            let r2 = norm2p::<P>(&d);
            let open = _mm256_cmp_ps::<_CMP_LE_OQ>(r2, ld(open2, j));
            compact8(rej, j as u32, _mm256_movemask_ps(open) as u32);
            // Rejected lanes: ri = 0 zeroes every term (r² > 0 there: the leaf is beyond reach).
            let ri = _mm256_andnot_ps(open, rsqrt(r2));
            m2p8(f, j, d, ri, &mut s);
        }
        flush(acc, &s);
    }
}

/// Newtonian sum over one leaf's particles (entries `lo..lo + len` of `lv`, len a multiple of 8)
/// at t, the target's offset from the leaf's centre in group units; `sc` = 1/L_g in tree units;
/// images `w` when P.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn leaf<const P: bool>(
    lv: &Parts32,
    lo: usize,
    len: usize,
    t: [f32; 3],
    sc: f32,
    w: &Wrap32,
    acc: &mut Acc,
) {
    let hi = lo + len;
    assert!(len.is_multiple_of(L32) && hi <= lv.m.len());
    assert!(lv.x.len() == lv.m.len() && lv.y.len() == lv.m.len() && lv.z.len() == lv.m.len());
    // A leaf of ≤ 8 particles fills half a 16-lane chunk: the 8-lane kernel is cheaper there.
    if len > L32 && avx512_on() {
        return avx512::leaf::<P>(lv, lo, len, t, sc, w, acc);
    }
    newton_in::<P>(lv, lo, hi, t, sc, w, acc);
}
