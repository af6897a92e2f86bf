//! The density loop's sums eight lanes at a time in AVX-512 (f64 zmm lanes, k-mask registers).
//!
//! * [`pair_sums_cubic`]: the gradient pair sums of [`super::pair_sums_body`] for the cubic M4,
//!   eight neighbours per step. Each neighbour's fields come from a packed 128-byte record
//!   ([`Rec`]: x, v, m, h | B, a) as two aligned 64-byte loads, turned into field vectors by two
//!   8 × 8 register transposes (no gathers: on this Zen 4 they cost more than the arithmetic).
//!   Each lane does the scalar operations in their order (no FMA, IEEE √ and ÷, the kernel's two
//!   pieces and the minimum image chosen by mask); the 19 terms of the eight pairs are then
//!   transposed back to one vector per pair and added to the sums pair after pair in row order,
//!   so every sum is the scalar loop's bit for bit.
//! * [`filter_exact`]: the ζ filter of [`super::gather_psi`] (candidates with r² < R²h², j ≠ a):
//!   the kept j, q = √r²/h and m_b left-packed by register compress, eight candidates per step.

use super::{PairInput, PairSums};
use crate::kernel::{CubicM4, Kernel};
use crate::simd::avx512::{dot, dw_cubic, lanes8, nearest, periodic_images, transpose8x8, V8};
use rayon::prelude::*;
use std::arch::x86_64::*;

/// f64 slots of one packed record.
pub(super) const SLOTS: usize = 16;

/// One particle's fields as the pair sums read them: x (0–2), v (3–5), m (6), h (7), B (8–10),
/// the acceleration (11–13), two unused slots; B and a are 0 where the evaluation has none.
#[derive(Clone, Copy, Default)]
#[repr(C, align(64))]
pub(super) struct Rec(pub [f64; SLOTS]);

/// Fill `out` with the records of every particle (in parallel).
pub(super) fn pack(inp: &PairInput, out: &mut Vec<Rec>) {
    let n = inp.x.len();
    out.resize(n, Rec::default());
    out.par_iter_mut()
        .with_min_len(2048)
        .enumerate()
        .for_each(|(j, r)| {
            let (x, v) = (inp.x[j], inp.v[j]);
            let b = inp.b.map_or([0.0; 3], |b| b[j]);
            let a = if inp.need_ddivv { inp.acc[j] } else { [0.0; 3] };
            r.0 = [
                x[0], x[1], x[2], v[0], v[1], v[2], inp.m[j], inp.h[j], b[0], b[1], b[2], a[0],
                a[1], a[2], 0.0, 0.0,
            ];
        });
}

/// [`super::pair_sums_body`] for `CubicM4` from the packed records (module docs).
///
/// # Safety
/// The CPU must support AVX-512F/VL/DQ; `recs` must hold the records of `inp`'s particles
/// ([`pack`]) and every index in `row` must be < `recs.len()`.
#[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq")]
pub(super) unsafe fn pair_sums_cubic(
    recs: &[Rec],
    inp: &PairInput,
    a: usize,
    row: &[u32],
    hia: f64,
    fnorm: f64,
    extra: &mut Vec<(u32, u32)>,
) -> PairSums {
    let ra = &recs[a].0;
    let set = |x: f64| _mm512_set1_pd(x);
    let xa = [set(ra[0]), set(ra[1]), set(ra[2])];
    let va = [set(ra[3]), set(ra[4]), set(ra[5])];
    let ba = [set(ra[8]), set(ra[9]), set(ra[10])];
    let aa = [set(ra[11]), set(ra[12]), set(ra[13])];
    let with_b = inp.b.is_some();
    let with_acc = inp.need_ddivv;
    let zero = _mm512_setzero_pd();
    let (vhia, vfnorm, r2k) = (set(hia), set(fnorm), set(CubicM4::RADIUS * CubicM4::RADIUS));
    let per = periodic_images(inp.domain);
    let base = recs.as_ptr() as *const f64;
    // Sums: dv[0][0..3], dv[1][0..3], dv[2][0..2] | dv[2][2], diva, db[0][0..3], db[1][0..3] |
    // db[2][0..3].
    let (mut s0, mut s1, mut s2) = (zero, zero, zero);
    let a32 = a as u32;
    for chunk in row.chunks(8) {
        let n = chunk.len();
        let last = chunk[n - 1];
        let rec: [*const f64; 8] = std::array::from_fn(|l| {
            base.add(chunk.get(l).copied().unwrap_or(last) as usize * SLOTS)
        });
        let f0 = transpose8x8(std::array::from_fn(|l| _mm512_load_pd(rec[l])));
        let dx: [V8; 3] = std::array::from_fn(|k| nearest(_mm512_sub_pd(xa[k], f0[k]), per[k]));
        let r2 = dot(&dx, &dx);
        // r ≥ R h_j: the pair that only j's row would not hold.
        let lim = _mm512_mul_pd(_mm512_mul_pd(r2k, f0[7]), f0[7]);
        let mut one = _mm512_cmp_pd_mask::<_CMP_GE_OQ>(r2, lim) & (((1u32 << n) - 1) as u8);
        while one != 0 {
            let l = one.trailing_zeros() as usize;
            extra.push((chunk[l], a32));
            one &= one - 1;
        }
        let r = _mm512_sqrt_pd(r2);
        // F = w′(r/h_a) · fnorm (`Kernel::grad`), w = m_b F / r.
        let dw = dw_cubic(_mm512_mul_pd(r, vhia));
        let w = _mm512_div_pd(_mm512_mul_pd(f0[6], _mm512_mul_pd(dw, vfnorm)), r);
        let tv: [V8; 3] =
            std::array::from_fn(|i| _mm512_mul_pd(w, _mm512_sub_pd(va[i], f0[3 + i])));
        let dv = |i: usize, k: usize| _mm512_mul_pd(tv[i], dx[k]);
        let (f1, tb) = if with_b || with_acc {
            let f1 = transpose8x8(std::array::from_fn(|l| _mm512_load_pd(rec[l].add(8))));
            let tb: [V8; 3] =
                std::array::from_fn(|i| _mm512_mul_pd(w, _mm512_sub_pd(ba[i], f1[i])));
            (f1, tb)
        } else {
            ([zero; 8], [zero; 3])
        };
        let diva = if with_acc {
            let u: [V8; 3] = std::array::from_fn(|i| _mm512_sub_pd(aa[i], f1[3 + i]));
            _mm512_mul_pd(w, dot(&u, &dx))
        } else {
            zero
        };
        let db = |i: usize, k: usize| _mm512_mul_pd(tb[i], dx[k]);
        let g0 = transpose8x8([
            dv(0, 0),
            dv(0, 1),
            dv(0, 2),
            dv(1, 0),
            dv(1, 1),
            dv(1, 2),
            dv(2, 0),
            dv(2, 1),
        ]);
        let g1 = transpose8x8([
            dv(2, 2),
            diva,
            db(0, 0),
            db(0, 1),
            db(0, 2),
            db(1, 0),
            db(1, 1),
            db(1, 2),
        ]);
        for l in 0..n {
            s0 = _mm512_add_pd(s0, g0[l]);
            s1 = _mm512_add_pd(s1, g1[l]);
        }
        if with_b {
            let g2 = transpose8x8([db(2, 0), db(2, 1), db(2, 2), zero, zero, zero, zero, zero]);
            for &g in &g2[..n] {
                s2 = _mm512_add_pd(s2, g);
            }
        }
    }
    let (l0, l1, l2) = (lanes8(s0), lanes8(s1), lanes8(s2));
    let mut s = PairSums::default();
    for i in 0..3 {
        for k in 0..3 {
            let t = 3 * i + k;
            s.dv[i][k] = if t < 8 { l0[t] } else { l1[0] };
            if with_b {
                s.db[i][k] = if t < 6 { l1[2 + t] } else { l2[t - 6] };
            }
        }
    }
    if with_acc {
        s.diva = l1[1];
    }
    s
}

/// The ζ filter of [`super::gather_psi`] for a ball with no periodic image (`exact`): append to
/// `js`, `q`, `mb` the j, √r² · `hi` and m_j of the candidates with r² < `r2max` and j ≠ a, in
/// order. Same values as the scalar filter (q = √r² then × 1/h).
///
/// # Safety
/// The CPU must support AVX-512F/VL/DQ; every j must index `m`, and `m.len()` < 2³¹.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq")]
pub(super) unsafe fn filter_exact(
    a: usize,
    hi: f64,
    r2max: f64,
    m: &[f64],
    cj: &[u32],
    cr2: &[f64],
    js: &mut Vec<u32>,
    q: &mut Vec<f64>,
    mb: &mut Vec<f64>,
) {
    let n = cj.len().min(cr2.len());
    // Each step stores eight lanes at the current end.
    js.reserve(n + 8);
    q.reserve(n + 8);
    mb.reserve(n + 8);
    let (vlim, vhi, va) = (
        _mm512_set1_pd(r2max),
        _mm512_set1_pd(hi),
        _mm256_set1_epi32(a as i32),
    );
    let (mut nj, mut nq) = (js.len(), q.len());
    let mut k = 0;
    while k < n {
        let len = (n - k).min(8);
        let tail = (((1u32 << len) - 1) & 0xff) as u8;
        let r2 = _mm512_maskz_loadu_pd(tail, cr2.as_ptr().add(k));
        let j = _mm256_maskz_loadu_epi32(tail, cj.as_ptr().add(k) as *const i32);
        let keep =
            _mm512_cmp_pd_mask::<_CMP_LT_OQ>(r2, vlim) & _mm256_cmpneq_epi32_mask(j, va) & tail;
        let qv = _mm512_mul_pd(_mm512_sqrt_pd(r2), vhi);
        let mv = _mm512_mask_i32gather_pd::<8>(_mm512_setzero_pd(), keep, j, m.as_ptr());
        _mm256_storeu_si256(
            js.as_mut_ptr().add(nj) as *mut __m256i,
            _mm256_maskz_compress_epi32(keep, j),
        );
        _mm512_storeu_pd(q.as_mut_ptr().add(nq), _mm512_maskz_compress_pd(keep, qv));
        _mm512_storeu_pd(mb.as_mut_ptr().add(nq), _mm512_maskz_compress_pd(keep, mv));
        let c = keep.count_ones() as usize;
        nj += c;
        nq += c;
        k += 8;
    }
    js.set_len(nj);
    q.set_len(nq);
    mb.set_len(nq);
}

/// [`super::newton_sums_body`] for the cubic M4, eight candidates per step: both pieces of
/// `CubicM4::w_dw` per lane with its operations in its order, selected by q < 1; candidates
/// outside R h give +0 terms (which leave the sums unchanged: neither sum can be −0); the last
/// step's lanes past the end are masked off and never added. The sums run lane by lane in the
/// candidates' order, so the result is the skipping scalar loop's bit for bit.
///
/// # Safety
/// The CPU must support AVX-512F/VL/DQ; every j must index `m`, and `m.len()` < 2³¹.
#[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq")]
pub(super) unsafe fn newton_sums_cubic(
    cj: &[u32],
    cr2: &[f64],
    m: &[f64],
    hi2: f64,
    r2max: f64,
) -> (f64, f64) {
    let n = cj.len().min(cr2.len());
    let set = |v: f64| _mm512_set1_pd(v);
    let (vhi2, vlim) = (set(hi2), set(r2max));
    let (mut sum_w, mut sum_dwdh) = (0.0, 0.0);
    let mut k = 0;
    while k < n {
        let len = (n - k).min(8);
        let tail = (((1u32 << len) - 1) & 0xff) as u8;
        let r2 = _mm512_maskz_loadu_pd(tail, cr2.as_ptr().add(k));
        let q = _mm512_sqrt_pd(_mm512_mul_pd(r2, vhi2));
        // q < 1: w = 1 − 1.5 q q + 0.75 q q q, w′ = q (2.25 q − 3).
        let w_in = _mm512_add_pd(
            _mm512_sub_pd(set(1.0), _mm512_mul_pd(_mm512_mul_pd(set(1.5), q), q)),
            _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(set(0.75), q), q), q),
        );
        let dw_in = _mm512_mul_pd(q, _mm512_sub_pd(_mm512_mul_pd(set(2.25), q), set(3.0)));
        // 1 ≤ q: t = 2 − q, w = 0.25 t t t, w′ = −0.75 t t.
        let t = _mm512_sub_pd(set(2.0), q);
        let w_out = _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(set(0.25), t), t), t);
        let dw_out = _mm512_mul_pd(_mm512_mul_pd(set(-0.75), t), t);
        let lt1 = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(q, set(1.0));
        let w = _mm512_mask_blend_pd(lt1, w_out, w_in);
        let dw = _mm512_mask_blend_pd(lt1, dw_out, dw_in);
        let inside = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(r2, vlim) & tail;
        let idx = _mm256_maskz_loadu_epi32(tail, cj.as_ptr().add(k) as *const i32);
        let mj = _mm512_mask_i32gather_pd::<8>(_mm512_setzero_pd(), inside, idx, m.as_ptr());
        let tw = _mm512_maskz_mov_pd(inside, _mm512_mul_pd(mj, w));
        let td = _mm512_maskz_mov_pd(
            inside,
            _mm512_mul_pd(
                mj,
                _mm512_add_pd(_mm512_mul_pd(set(3.0), w), _mm512_mul_pd(q, dw)),
            ),
        );
        let (ws, ds) = (lanes8(tw), lanes8(td));
        for l in 0..len {
            sum_w += ws[l];
            sum_dwdh += ds[l];
        }
        k += 8;
    }
    (sum_w, sum_dwdh)
}
