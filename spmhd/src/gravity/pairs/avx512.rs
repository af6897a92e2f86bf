//! AVX-512 copies of the f32 kernels of [`super`]: 16 lanes per instruction, the lists' last
//! 8 entries (they are padded to 8, not 16) read with masked loads, the within-reach and
//! rejected-leaf indices compacted with `vpcompressd` in a register.
//!
//! Same formulae and units as the AVX2 kernels (module docs of [`super`]); two differences in
//! rounding only: 1/r is `_mm512_rsqrt14_ps` (relative error ≤ 2⁻¹⁴, Intel SDM) refined by the
//! same Newton–Raphson step, ≤ 1.5 (2⁻¹⁴)² ≈ 6e-9 before the step's own f32 rounding (the AVX2
//! estimate's 2e-7 bound holds a fortiori), and the f32 partial sums run over 16 lanes of ≤ 8
//! chunks (128 terms per block, as [`super::BLOCK`] × [`super::L32`]) with the lanes added in a
//! different order. The sums therefore differ from the AVX2 ones by rounding (≈ 1e-7 relative per
//! term), not bit for bit.
use super::{Acc, Nodes32, Parts32, Wrap32, L32, R2_MIN, REACH_MARGIN};
use std::arch::x86_64::*;

/// f32 lanes per instruction.
const L: usize = 16;
/// Chunks of 16 summed in f32 before the partial sums go to f64 (128 terms, as AVX2's blocks).
const BLOCK: usize = 8;
/// The mask of the 8-entry tail.
const TAIL: __mmask16 = 0x00ff;

/// Whether the CPU has what these kernels and `softening::avx2::gathered_vl` need: AVX-512 F,
/// DQ and VL, and POPCNT (the caller checked AVX2 and FMA).
pub(crate) fn detected() -> bool {
    is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx512dq")
        && is_x86_feature_detected!("avx512vl")
        && is_x86_feature_detected!("popcnt")
}

/// f64 accumulators of (a_x, a_y, a_z, φ), 8 lanes each.
type Acc8 = [__m512d; 4];

/// The 16 f32 partial sums of each component added, as two 8-lane f64 halves, to `a`.
#[inline(always)]
unsafe fn flush(a: &mut Acc8, s: &[__m512; 4]) {
    for k in 0..4 {
        let lo = _mm512_cvtps_pd(_mm512_castps512_ps256(s[k]));
        let hi = _mm512_cvtps_pd(_mm512_extractf32x8_ps::<1>(s[k]));
        a[k] = _mm512_add_pd(a[k], _mm512_add_pd(lo, hi));
    }
}

/// The 8-lane f64 sums folded into the caller's 4-lane accumulators.
#[inline(always)]
unsafe fn fold(a: &Acc8, acc: &mut Acc) {
    for k in 0..4 {
        let lo = _mm512_castpd512_pd256(a[k]);
        let hi = _mm512_extractf64x4_pd::<1>(a[k]);
        acc[k] = _mm256_add_pd(acc[k], _mm256_add_pd(lo, hi));
    }
}

/// 1/√r²: the 14-bit estimate and one Newton–Raphson step y (3 − r² y²)/2 (module docs).
#[inline(always)]
unsafe fn rsqrt(r2: __m512) -> __m512 {
    let y = _mm512_rsqrt14_ps(r2);
    let t = _mm512_fnmadd_ps(_mm512_mul_ps(r2, y), y, _mm512_set1_ps(3.0));
    _mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(0.5), y), t)
}

/// 16 entries from j, or with `T` the 8 of the tail (the other lanes 0).
#[inline(always)]
unsafe fn ld<const T: bool>(v: &[f32], j: usize) -> __m512 {
    if T {
        _mm512_maskz_loadu_ps(TAIL, v.as_ptr().add(j))
    } else {
        _mm512_loadu_ps(v.as_ptr().add(j))
    }
}

/// Lanes live in this chunk.
#[inline(always)]
fn live<const T: bool>() -> __mmask16 {
    if T {
        TAIL
    } else {
        0xffff
    }
}

/// [`Wrap32`] in registers.
struct WrapV {
    l: [__m512; 3],
    il: [__m512; 3],
}

#[inline(always)]
unsafe fn wrapv(w: &Wrap32) -> WrapV {
    WrapV {
        l: std::array::from_fn(|k| _mm512_set1_ps(w.l[k])),
        il: std::array::from_fn(|k| _mm512_set1_ps(w.il[k])),
    }
}

/// Per-axis minimum image when P: d − L′ rint(d/L′) (0 on open axes).
#[inline(always)]
unsafe fn wrap<const P: bool>(d: [__m512; 3], w: &WrapV) -> [__m512; 3] {
    if !P {
        return d;
    }
    std::array::from_fn(|k| {
        let n = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
            _mm512_mul_ps(d[k], w.il[k]),
        );
        _mm512_fnmadd_ps(n, w.l[k], d[k])
    })
}

/// r², floored at [`R2_MIN`] when P.
#[inline(always)]
unsafe fn norm2p<const P: bool>(d: &[__m512; 3]) -> __m512 {
    let r2 = _mm512_fmadd_ps(
        d[0],
        d[0],
        _mm512_fmadd_ps(d[1], d[1], _mm512_mul_ps(d[2], d[2])),
    );
    if P {
        _mm512_max_ps(r2, _mm512_set1_ps(R2_MIN))
    } else {
        r2
    }
}

#[inline(always)]
unsafe fn sep(t: [f32; 3]) -> [__m512; 3] {
    std::array::from_fn(|k| _mm512_set1_ps(t[k]))
}

/// t − x for 16 entries from j.
#[inline(always)]
unsafe fn d3<const T: bool>(
    t: &[__m512; 3],
    x: &[f32],
    y: &[f32],
    z: &[f32],
    j: usize,
) -> [__m512; 3] {
    [
        _mm512_sub_ps(t[0], ld::<T>(x, j)),
        _mm512_sub_ps(t[1], ld::<T>(y, j)),
        _mm512_sub_ps(t[2], ld::<T>(z, j)),
    ]
}

/// Monopole + quadrupole field of 16 nodes from j (formulae of `super::m2p8`), ri = 0 in lanes
/// to be dropped.
#[inline(always)]
unsafe fn m2p16<const T: bool>(
    f: &Nodes32,
    j: usize,
    [dx, dy, dz]: [__m512; 3],
    ri: __m512,
    s: &mut [__m512; 4],
) {
    let ri2 = _mm512_mul_ps(ri, ri);
    let ri3 = _mm512_mul_ps(ri, ri2);
    let ri5 = _mm512_mul_ps(ri3, ri2);
    let m = ld::<T>(&f.m, j);
    let q: [__m512; 6] = std::array::from_fn(|k| ld::<T>(&f.q[k], j));
    let qx = _mm512_fmadd_ps(q[0], dx, _mm512_fmadd_ps(q[1], dy, _mm512_mul_ps(q[2], dz)));
    let qy = _mm512_fmadd_ps(q[1], dx, _mm512_fmadd_ps(q[3], dy, _mm512_mul_ps(q[4], dz)));
    let qz = _mm512_fmadd_ps(q[2], dx, _mm512_fmadd_ps(q[4], dy, _mm512_mul_ps(q[5], dz)));
    let dqd = _mm512_fmadd_ps(dx, qx, _mm512_fmadd_ps(dy, qy, _mm512_mul_ps(dz, qz)));
    let u = _mm512_mul_ps(_mm512_mul_ps(dqd, ri2), ri2);
    let tt = _mm512_mul_ps(_mm512_fmadd_ps(_mm512_set1_ps(2.5), u, m), ri3);
    s[0] = _mm512_add_ps(s[0], _mm512_fmsub_ps(qx, ri5, _mm512_mul_ps(tt, dx)));
    s[1] = _mm512_add_ps(s[1], _mm512_fmsub_ps(qy, ri5, _mm512_mul_ps(tt, dy)));
    s[2] = _mm512_add_ps(s[2], _mm512_fmsub_ps(qz, ri5, _mm512_mul_ps(tt, dz)));
    let p = _mm512_mul_ps(_mm512_fmadd_ps(_mm512_set1_ps(0.5), u, m), ri);
    s[3] = _mm512_sub_ps(s[3], p);
}

/// Loop over the chunks of 16 of `lo..hi` (hi − lo a multiple of 8): `$full` on each (index
/// `$j`, f32 partial sums `$s`), `$tail` on the 8-entry tail, the partial sums flushed to `$a`
/// every [`BLOCK`] chunks. (A macro, not a function of closures: the bodies stay inside the
/// caller's `#[target_feature]` function.)
macro_rules! blocks {
    ($lo:expr, $hi:expr, $a:expr, $j:ident, $s:ident, $full:expr, $tail:expr) => {{
        let (lo, hi): (usize, usize) = ($lo, $hi);
        debug_assert!((hi - lo).is_multiple_of(L32));
        let end = lo + (hi - lo) / L * L;
        let mut $j = lo;
        while $j < hi {
            let mut $s = [_mm512_setzero_ps(); 4];
            let stop = end.min($j + L * BLOCK);
            while $j < stop {
                $full;
                $j += L;
            }
            if $j == end && end < hi {
                $tail;
                $j = hi;
            }
            flush($a, &$s);
        }
    }};
}

/// [`super::m2p`] in 16 lanes.
#[target_feature(enable = "avx512f,avx512dq,avx2,fma,popcnt")]
pub(in crate::gravity) unsafe fn m2p<const P: bool>(
    f: &Nodes32,
    t: [f32; 3],
    w: &Wrap32,
    acc: &mut Acc,
) {
    let n = f.len();
    let tv = sep(t);
    let wv = wrapv(w);
    let mut a = [_mm512_setzero_pd(); 4];
    #[inline(always)]
    unsafe fn one<const P: bool, const T: bool>(
        f: &Nodes32,
        tv: &[__m512; 3],
        wv: &WrapV,
        j: usize,
        s: &mut [__m512; 4],
    ) {
        let d = wrap::<P>(d3::<T>(tv, &f.x, &f.y, &f.z, j), wv);
        let ri = _mm512_maskz_mov_ps(live::<T>(), rsqrt(norm2p::<P>(&d)));
        m2p16::<T>(f, j, d, ri, s);
    }
    blocks!(
        0,
        n,
        &mut a,
        j,
        s,
        one::<P, false>(f, &tv, &wv, j, &mut s),
        one::<P, true>(f, &tv, &wv, j, &mut s)
    );
    fold(&a, acc);
}

/// [`super::newton_in`] in 16 lanes.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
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
    let scv = _mm512_set1_ps(sc);
    let wv = wrapv(w);
    let mut a = [_mm512_setzero_pd(); 4];
    #[inline(always)]
    unsafe fn one<const P: bool, const T: bool>(
        p: &Parts32,
        tv: &[__m512; 3],
        scv: __m512,
        wv: &WrapV,
        j: usize,
        s: &mut [__m512; 4],
    ) {
        let d = wrap::<P>(
            [
                _mm512_fnmadd_ps(ld::<T>(&p.x, j), scv, tv[0]),
                _mm512_fnmadd_ps(ld::<T>(&p.y, j), scv, tv[1]),
                _mm512_fnmadd_ps(ld::<T>(&p.z, j), scv, tv[2]),
            ],
            wv,
        );
        let ri = _mm512_maskz_mov_ps(live::<T>(), rsqrt(norm2p::<P>(&d)));
        let mri = _mm512_mul_ps(ld::<T>(&p.m, j), ri);
        let mr3 = _mm512_mul_ps(mri, _mm512_mul_ps(ri, ri));
        s[0] = _mm512_fnmadd_ps(mr3, d[0], s[0]);
        s[1] = _mm512_fnmadd_ps(mr3, d[1], s[1]);
        s[2] = _mm512_fnmadd_ps(mr3, d[2], s[2]);
        s[3] = _mm512_sub_ps(s[3], mri);
    }
    blocks!(
        lo,
        hi,
        &mut a,
        j,
        s,
        one::<P, false>(p, &tv, scv, &wv, j, &mut s),
        one::<P, true>(p, &tv, scv, &wv, j, &mut s)
    );
    fold(&a, acc);
}

/// [`super::newton`] in 16 lanes.
#[target_feature(enable = "avx512f,avx512dq,avx2,fma,popcnt")]
pub(in crate::gravity) unsafe fn newton<const P: bool>(
    p: &Parts32,
    t: [f32; 3],
    w: &Wrap32,
    acc: &mut Acc,
) {
    newton_in::<P>(p, 0, p.len(), t, 1.0, w, acc);
}

/// [`super::leaf`] in 16 lanes.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f,avx512dq,avx2,fma,popcnt")]
pub(in crate::gravity) unsafe fn leaf<const P: bool>(
    lv: &Parts32,
    lo: usize,
    len: usize,
    t: [f32; 3],
    sc: f32,
    w: &Wrap32,
    acc: &mut Acc,
) {
    newton_in::<P>(lv, lo, lo + len, t, sc, w, acc);
}

/// Append j + k for each set bit k of `bits` (`vpcompressd` in a register, one 16-lane store).
/// The caller reserved room for 16 more entries than it appends in all (no call in the loop:
/// a call would spill every vector register, none is callee-saved).
#[inline(always)]
unsafe fn compact16(v: &mut Vec<u32>, j: u32, bits: __mmask16) {
    let n = v.len();
    debug_assert!(v.capacity() >= n + L);
    let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    let idx = _mm512_add_epi32(iota, _mm512_set1_epi32(j as i32));
    // SAFETY: capacity ≥ n + 16 (caller); the length grows over the written slots only.
    _mm512_storeu_si512(
        v.as_mut_ptr().add(n).cast(),
        _mm512_maskz_compress_epi32(bits, idx),
    );
    v.set_len(n + bits.count_ones() as usize);
}

/// [`super::close`] in 16 lanes (the caller drops the padding's indices when P).
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f,avx512dq,avx2,fma,popcnt")]
pub(in crate::gravity) unsafe fn close<const P: bool>(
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
    let hav = _mm512_set1_ps(ha);
    let rk2 = _mm512_set1_ps(rk * rk * (1.0 + REACH_MARGIN));
    let wv = wrapv(w);
    let mut a = [_mm512_setzero_pd(); 4];
    // Room for every entry and one 16-lane store past them (`compact16`).
    inside.reserve(n + L);
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    unsafe fn one<const P: bool, const T: bool>(
        p: &Parts32,
        tv: &[__m512; 3],
        hav: __m512,
        rk2: __m512,
        wv: &WrapV,
        inside: &mut Vec<u32>,
        j: usize,
        s: &mut [__m512; 4],
    ) {
        let d = wrap::<P>(d3::<T>(tv, &p.x, &p.y, &p.z, j), wv);
        let r2 = norm2p::<P>(&d);
        let hm = _mm512_max_ps(hav, ld::<T>(&p.h, j));
        let within = _mm512_mask_cmp_ps_mask::<_CMP_LT_OQ>(
            live::<T>(),
            r2,
            _mm512_mul_ps(rk2, _mm512_mul_ps(hm, hm)),
        );
        // Within reach (r = 0 among them) and dead lanes: ri = 0.
        let ri = _mm512_maskz_mov_ps(live::<T>() & !within, rsqrt(r2));
        compact16(inside, j as u32, within);
        let mri = _mm512_mul_ps(ld::<T>(&p.m, j), ri);
        let mr3 = _mm512_mul_ps(mri, _mm512_mul_ps(ri, ri));
        s[0] = _mm512_fnmadd_ps(mr3, d[0], s[0]);
        s[1] = _mm512_fnmadd_ps(mr3, d[1], s[1]);
        s[2] = _mm512_fnmadd_ps(mr3, d[2], s[2]);
        s[3] = _mm512_sub_ps(s[3], mri);
    }
    blocks!(
        0,
        n,
        &mut a,
        j,
        s,
        one::<P, false>(p, &tv, hav, rk2, &wv, inside, j, &mut s),
        one::<P, true>(p, &tv, hav, rk2, &wv, inside, j, &mut s)
    );
    fold(&a, acc);
}

/// [`super::candidates`] in 16 lanes.
#[target_feature(enable = "avx512f,avx512dq,avx2,fma,popcnt")]
pub(in crate::gravity) unsafe fn candidates<const P: bool>(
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
    rej.reserve(n + L);
    let mut a = [_mm512_setzero_pd(); 4];
    #[inline(always)]
    unsafe fn one<const P: bool, const T: bool>(
        f: &Nodes32,
        open2: &[f32],
        tv: &[__m512; 3],
        wv: &WrapV,
        rej: &mut Vec<u32>,
        j: usize,
        s: &mut [__m512; 4],
    ) {
        let d = wrap::<P>(d3::<T>(tv, &f.x, &f.y, &f.z, j), wv);
        let r2 = norm2p::<P>(&d);
        let open = _mm512_mask_cmp_ps_mask::<_CMP_LE_OQ>(live::<T>(), r2, ld::<T>(open2, j));
        compact16(rej, j as u32, open);
        let ri = _mm512_maskz_mov_ps(live::<T>() & !open, rsqrt(r2));
        m2p16::<T>(f, j, d, ri, s);
    }
    blocks!(
        0,
        n,
        &mut a,
        j,
        s,
        one::<P, false>(f, open2, &tv, &wv, rej, j, &mut s),
        one::<P, true>(f, open2, &tv, &wv, rej, j, &mut s)
    );
    fold(&a, acc);
}

/// One leaf's particles appended to a close list (`Parts32` with h), 8 per step, each as
/// `Parts32::push::<true>((x − c) at its per-axis minimum image, m, h, il, im)` would append it:
/// the same f64 subtraction, the image d − l (d > l/2) or d + l (d < −l/2) on the periodic axes
/// (`l` > 0, only when P), the products by 1/L_g and 1/M in f64, each rounded once to f32; so the
/// list is bit for bit the scalar loop's. The 8 positions (24 contiguous f64) are read with
/// (masked) loads and split into x, y, z by two `vpermt2pd` each; every chunk stores 8 entries,
/// past the length in the tail (the list's capacity is grown to cover them first).
///
/// # Safety
/// The CPU must have AVX-512 F and DQ; `xs`, `ms` and `hs` must have the same length.
#[target_feature(enable = "avx512f,avx512dq,avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(in crate::gravity) unsafe fn push_leaf<const P: bool>(
    list: &mut Parts32,
    xs: &[crate::vec3::Vec3],
    ms: &[f64],
    hs: &[f64],
    c: crate::vec3::Vec3,
    l: crate::vec3::Vec3,
    il: f64,
    im: f64,
) {
    let len = xs.len();
    debug_assert!(ms.len() == len && hs.len() == len);
    while list.n + len + 8 > list.cap {
        list.grow();
    }
    list.hn = true;
    let px = xs.as_ptr() as *const f64;
    let (cv, lv, hl, per): ([__m512d; 3], [__m512d; 3], [__m512d; 3], [bool; 3]) = {
        let mut cv = [_mm512_setzero_pd(); 3];
        let mut lv = cv;
        let mut hl = cv;
        let mut per = [false; 3];
        for k in 0..3 {
            cv[k] = _mm512_set1_pd(c[k]);
            lv[k] = _mm512_set1_pd(l[k]);
            hl[k] = _mm512_set1_pd(0.5 * l[k]);
            per[k] = P && l[k] > 0.0;
        }
        (cv, lv, hl, per)
    };
    let (ilv, imv) = (_mm512_set1_pd(il), _mm512_set1_pd(im));
    // Lane k of x, y, z: f64 3k, 3k+1, 3k+2 of the 24 loaded; stage one picks the first 6 (x)
    // or 5 (y, z) from the first two registers, stage two the rest from the third (index 8+).
    let s1 = [
        _mm512_setr_epi64(0, 3, 6, 9, 12, 15, 0, 0),
        _mm512_setr_epi64(1, 4, 7, 10, 13, 0, 0, 0),
        _mm512_setr_epi64(2, 5, 8, 11, 14, 0, 0, 0),
    ];
    let s2 = [
        _mm512_setr_epi64(0, 1, 2, 3, 4, 5, 10, 13),
        _mm512_setr_epi64(0, 1, 2, 3, 4, 8, 11, 14),
        _mm512_setr_epi64(0, 1, 2, 3, 4, 9, 12, 15),
    ];
    let mut j = 0usize;
    while j < len {
        let r = (len - j).min(8);
        // Masks of the 3r valid f64 over the three registers, and of the r valid lanes.
        let bits = (1u32 << (3 * r)) - 1;
        let (k0, k1, k2) = (bits as u8, (bits >> 8) as u8, (bits >> 16) as u8);
        let p = px.add(3 * j);
        let v0 = _mm512_maskz_loadu_pd(k0, p);
        let v1 = _mm512_maskz_loadu_pd(k1, p.add(8));
        let v2 = _mm512_maskz_loadu_pd(k2, p.add(16));
        let lanes = ((1u32 << r) - 1) as u8;
        let n = list.n;
        let out = [&mut list.x, &mut list.y, &mut list.z];
        for k in 0..3 {
            let t = _mm512_permutex2var_pd(v0, s1[k], v1);
            let x = _mm512_permutex2var_pd(t, s2[k], v2);
            let mut d = _mm512_sub_pd(x, cv[k]);
            if per[k] {
                let gt = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(d, hl[k]);
                let lt =
                    _mm512_cmp_pd_mask::<_CMP_LT_OQ>(d, _mm512_sub_pd(_mm512_setzero_pd(), hl[k]));
                d = _mm512_mask_sub_pd(d, gt, d, lv[k]);
                d = _mm512_mask_add_pd(d, lt, d, lv[k]);
            }
            let f = _mm512_cvtpd_ps(_mm512_mul_pd(d, ilv));
            _mm256_storeu_ps(out[k].as_mut_ptr().add(n), f);
        }
        let m = _mm512_maskz_loadu_pd(lanes, ms.as_ptr().add(j));
        let h = _mm512_maskz_loadu_pd(lanes, hs.as_ptr().add(j));
        _mm256_storeu_ps(
            list.m.as_mut_ptr().add(n),
            _mm512_cvtpd_ps(_mm512_mul_pd(m, imv)),
        );
        _mm256_storeu_ps(
            list.h.as_mut_ptr().add(n),
            _mm512_cvtpd_ps(_mm512_mul_pd(h, ilv)),
        );
        list.n = n + r;
        j += r;
    }
}
