//! AVX-512 pieces shared by the eight-lane pair loops (`force::avx512`, `sph::density::avx512`):
//! f64 lanes in `__m512d`, each helper the scalar operations in the scalar order (no FMA), so the
//! loops that use them keep the scalar code's bits. Callers must run on a CPU with AVX-512F
//! (they are `#[target_feature]` functions; these inline into them).
use crate::kernel::{CubicM4, Kernel};
use crate::neighbours::Domain;
use std::arch::x86_64::*;

/// Eight f64 lanes.
pub(crate) type V8 = __m512d;

/// Cubic M4 w′(q) per lane: q(9q/4 − 3) for q < 1, −¾(2 − q)² for 1 ≤ q < 2, 0 beyond (and for
/// NaN q), the operations of `kernel::cubic`.
#[inline(always)]
pub(crate) unsafe fn dw_cubic(q: V8) -> V8 {
    let inner = _mm512_mul_pd(
        q,
        _mm512_sub_pd(_mm512_mul_pd(_mm512_set1_pd(2.25), q), _mm512_set1_pd(3.0)),
    );
    let t = _mm512_sub_pd(_mm512_set1_pd(2.0), q);
    let outer = _mm512_mul_pd(_mm512_mul_pd(_mm512_set1_pd(-0.75), t), t);
    let lt1 = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(q, _mm512_set1_pd(1.0));
    let lt2 = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(q, _mm512_set1_pd(CubicM4::RADIUS));
    _mm512_maskz_mov_pd(lt2, _mm512_mask_blend_pd(lt1, outer, inner))
}

/// a · b per lane, (a_x b_x + a_y b_y) + a_z b_z.
#[inline(always)]
pub(crate) unsafe fn dot(a: &[V8; 3], b: &[V8; 3]) -> V8 {
    _mm512_add_pd(
        _mm512_add_pd(_mm512_mul_pd(a[0], b[0]), _mm512_mul_pd(a[1], b[1])),
        _mm512_mul_pd(a[2], b[2]),
    )
}

/// Eight rows of eight → eight columns: `out[f][l] = rows[l][f]` (unpack, then two rounds of
/// 128-bit block shuffles).
#[inline(always)]
pub(crate) unsafe fn transpose8x8(r: [V8; 8]) -> [V8; 8] {
    // t[2k] per block b: (r_2k[2b], r_2k+1[2b]); t[2k+1]: (r_2k[2b+1], r_2k+1[2b+1]).
    let t: [V8; 8] = std::array::from_fn(|i| {
        let (a, b) = (r[i & !1], r[i | 1]);
        if i % 2 == 0 {
            _mm512_unpacklo_pd(a, b)
        } else {
            _mm512_unpackhi_pd(a, b)
        }
    });
    // Blocks (0, 2 | 0, 2) = 0x88 and (1, 3 | 1, 3) = 0xDD of two inputs.
    let (e, o) = (
        |a: V8, b: V8| _mm512_shuffle_f64x2::<0x88>(a, b),
        |a: V8, b: V8| _mm512_shuffle_f64x2::<0xDD>(a, b),
    );
    // j = 0, 1 (even/odd field): v = [t_j, t_j+2] and [t_j+4, t_j+6], blocks (0, 2) and (1, 3).
    let mut out = [_mm512_setzero_pd(); 8];
    for j in 0..2 {
        let (v0, v1) = (e(t[j], t[j + 2]), o(t[j], t[j + 2]));
        let (v2, v3) = (e(t[j + 4], t[j + 6]), o(t[j + 4], t[j + 6]));
        out[j] = e(v0, v2);
        out[j + 4] = o(v0, v2);
        out[j + 2] = e(v1, v3);
        out[j + 6] = o(v1, v3);
    }
    out
}

/// The eight lanes of `v`.
#[inline(always)]
pub(crate) unsafe fn lanes8(v: V8) -> [f64; 8] {
    let mut o = [0.0; 8];
    _mm512_storeu_pd(o.as_mut_ptr(), v);
    o
}

/// Minimum-image constants (L/2, −L/2, L) of each periodic axis of `domain` (`Domain::nearest`).
#[inline(always)]
pub(crate) unsafe fn periodic_images(domain: &Domain) -> [Option<[V8; 3]>; 3] {
    std::array::from_fn(|d| {
        domain.periodic[d].then(|| {
            let l = domain.hi[d] - domain.lo[d];
            [
                _mm512_set1_pd(0.5 * l),
                _mm512_set1_pd(-0.5 * l),
                _mm512_set1_pd(l),
            ]
        })
    })
}

/// d at the minimum image of one axis (`Domain::nearest`): d − L where d > L/2, d + L where
/// d < −L/2, per lane.
#[inline(always)]
pub(crate) unsafe fn nearest(d: V8, image: Option<[V8; 3]>) -> V8 {
    match image {
        Some([hl, mhl, l]) => {
            let gt = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(d, hl);
            let lt = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(d, mhl);
            let d1 = _mm512_mask_blend_pd(lt, d, _mm512_add_pd(d, l));
            _mm512_mask_blend_pd(gt, d1, _mm512_sub_pd(d, l))
        }
        None => d,
    }
}
