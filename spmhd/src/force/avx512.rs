//! The pair sums eight neighbours at a time in AVX-512 (f64 zmm lanes), for the same kernel and
//! terms as [`super::avx2`] (cubic M4, MHD, no conductivity, resistivity `none` or `price2018`).
//! The neighbours' first sixteen slots are read as rows of eight and transposed in registers, not
//! gathered (on this Zen 4 gathers are the costliest part of the pair term).
//! Each lane does the scalar [`super::pair_sums`]' operations in the scalar order (no FMA, IEEE
//! division and square root, the kernel's two pieces, the minimum image and the viscosity switch
//! chosen by mask); the lanes' (x, y, z, w) terms are then added to the 256-bit sums one
//! neighbour after another in list order, exactly as in the AVX2 path, so the sums are the scalar
//! ones bit for bit (`force::tests`). A short last chunk repeats its last neighbour in the unused
//! lanes, which are never added (a repeated value does not change the running max).

use super::{PairTerms, Pre, Sums, BETA_DT};
use crate::mhd::resistivity::Resistivity;
use crate::neighbours::Domain;
use crate::simd::avx512::{dot, dw_cubic, lanes8, nearest, periodic_images, transpose8x8, V8};
use std::arch::x86_64::*;
use std::mem::offset_of;

/// f64 slots per [`Pre`] record.
const SLOTS: usize = std::mem::size_of::<Pre>() / 8;
const X: usize = offset_of!(Pre, x) / 8;
const V: usize = offset_of!(Pre, v) / 8;
const B: usize = offset_of!(Pre, b) / 8;
const M: usize = offset_of!(Pre, m) / 8;
const HINV: usize = offset_of!(Pre, hinv) / 8;
const FNORM: usize = offset_of!(Pre, fnorm) / 8;
const RHO: usize = offset_of!(Pre, rho) / 8;
const RHO2INV: usize = offset_of!(Pre, rho2inv) / 8;
const PISO: usize = offset_of!(Pre, piso) / 8;
const VW: usize = offset_of!(Pre, vw) / 8;
const ALPHA: usize = offset_of!(Pre, alpha) / 8;
const PSI: usize = offset_of!(Pre, psi) / 8;
const D: usize = offset_of!(Pre, d) / 8;
// Slots 0–15 are loaded as two rows of eight: x, v, b, m, hinv, fnorm, rho, rho2inv, piso, vw.
const _: () = assert!(
    X == 0
        && V == 3
        && B == 6
        && M == 9
        && HINV == 10
        && FNORM == 11
        && RHO == 12
        && RHO2INV == 13
        && PISO == 14
        && VW == 15
        && SLOTS >= 16
);

/// True if the CPU has the AVX-512 subsets this path uses (F, VL, DQ).
pub(super) fn detected() -> bool {
    is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx512vl")
        && is_x86_feature_detected!("avx512dq")
}

#[inline(always)]
unsafe fn cross(a: &[V8; 3], b: &[V8; 3]) -> [V8; 3] {
    [
        _mm512_sub_pd(_mm512_mul_pd(a[1], b[2]), _mm512_mul_pd(a[2], b[1])),
        _mm512_sub_pd(_mm512_mul_pd(a[2], b[0]), _mm512_mul_pd(a[0], b[2])),
        _mm512_sub_pd(_mm512_mul_pd(a[0], b[1]), _mm512_mul_pd(a[1], b[0])),
    ]
}

/// Rows x, y, z, w of eight lanes each → eight (x, y, z, w) vectors, one per lane.
#[inline(always)]
unsafe fn transpose(x: V8, y: V8, z: V8, w: V8) -> [__m256d; 8] {
    // Per 128-bit block k: t0 = (x_2k, y_2k), t1 = (x_2k+1, y_2k+1), t2, t3 the same for z, w.
    let t0 = _mm512_unpacklo_pd(x, y);
    let t1 = _mm512_unpackhi_pd(x, y);
    let t2 = _mm512_unpacklo_pd(z, w);
    let t3 = _mm512_unpackhi_pd(z, w);
    // Lanes (2k, 2k + 2) of blocks 0, 1 and (4, 6) of blocks 2, 3.
    let lo = _mm512_set_epi64(11, 10, 3, 2, 9, 8, 1, 0);
    let hi = _mm512_set_epi64(15, 14, 7, 6, 13, 12, 5, 4);
    let u0 = _mm512_permutex2var_pd(t0, lo, t2); // neighbours 0, 2
    let u1 = _mm512_permutex2var_pd(t1, lo, t3); // 1, 3
    let u2 = _mm512_permutex2var_pd(t0, hi, t2); // 4, 6
    let u3 = _mm512_permutex2var_pd(t1, hi, t3); // 5, 7
    let (l, h) = (
        |v: V8| _mm512_castpd512_pd256(v),
        |v: V8| _mm512_extractf64x4_pd::<1>(v),
    );
    [l(u0), l(u1), h(u0), h(u1), l(u2), l(u3), h(u2), h(u3)]
}

#[inline(always)]
unsafe fn lanes4(v: __m256d) -> [f64; 4] {
    let mut o = [0.0; 4];
    _mm256_storeu_pd(o.as_mut_ptr(), v);
    o
}

/// `f(l)` for the lanes `l < n` in order (unrolled for a full chunk).
#[inline(always)]
fn lanes_upto(n: usize, mut f: impl FnMut(usize)) {
    if n == 8 {
        for l in 0..8 {
            f(l);
        }
    } else {
        for l in 0..n {
            f(l);
        }
    }
}

/// [`super::pair_sums`] for `CubicM4`, eight neighbours per step (module docs).
///
/// # Safety
/// The CPU must support AVX-512F/VL/DQ ([`detected`]), `super::avx2::supports` must hold for
/// `t`; every index in `nbrs` must be < `pre.len()`, and `pre.len()` · (slots of a `Pre`) < 2³¹
/// (32-bit gather offsets).
#[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq")]
pub(super) unsafe fn pair_sums_cubic(
    pre: &[Pre],
    a: usize,
    nbrs: &[u32],
    domain: &Domain,
    t: &PairTerms,
) -> Sums {
    let pa = &pre[a];
    let base = pre.as_ptr() as *const f64;
    let set = |x: f64| _mm512_set1_pd(x);
    let v3 = |x: [f64; 3]| [set(x[0]), set(x[1]), set(x[2])];
    let (xa, va, ba, da) = (v3(pa.x), v3(pa.v), v3(pa.b), v3(pa.d));
    let (hinv_a, fnorm_a, rho_a, r2i_a) =
        (set(pa.hinv), set(pa.fnorm), set(pa.rho), set(pa.rho2inv));
    let (piso_a, vw_a, alpha_a, psi_a, p_a) = (
        set(pa.piso),
        set(pa.vw),
        set(pa.alpha),
        set(pa.psi),
        set(pa.p),
    );
    let zero = _mm512_setzero_pd();
    let neg0 = set(-0.0);
    let (beta, beta_dt, mhalf, half) = (set(t.beta), set(BETA_DT), set(-0.5), set(0.5));
    let res_ab = match *t.resist {
        Resistivity::Price2018 { alpha_b } => Some(set(0.5 * alpha_b)),
        _ => None,
    };
    let per = periodic_images(domain);
    let stride = _mm256_set1_epi32(SLOTS as i32);
    let mut s = Sums::default();
    let mut vmax = zero;
    let (mut acc4, mut db4) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    for chunk in nbrs.chunks(8) {
        let n = chunk.len();
        let last = chunk[n - 1];
        let idx: [u32; 8] = std::array::from_fn(|l| chunk.get(l).copied().unwrap_or(last));
        // Slots 0–15 (x … vw) of the eight records: two 8 × 8 transposes of contiguous loads,
        // much cheaper than gathers on Zen 4; the later slots (alpha, psi, d) are gathered (a third
        // transpose for them was slower: more live registers).
        let rec: [*const f64; 8] = std::array::from_fn(|l| base.add(idx[l] as usize * SLOTS));
        let lo8 = transpose8x8(std::array::from_fn(|l| _mm512_loadu_pd(rec[l])));
        let hi8 = transpose8x8(std::array::from_fn(|l| _mm512_loadu_pd(rec[l].add(8))));
        let vi = _mm256_mullo_epi32(_mm256_loadu_si256(idx.as_ptr() as *const __m256i), stride);
        macro_rules! g {
            ($slot:expr) => {
                if $slot < 8 {
                    lo8[$slot % 8]
                } else if $slot < 16 {
                    hi8[$slot % 8]
                } else {
                    _mm512_i32gather_pd::<8>(vi, base.add($slot))
                }
            };
        }
        let mut dx = [zero; 3];
        for k in 0..3 {
            dx[k] = nearest(_mm512_sub_pd(xa[k], g!(X + k)), per[k]);
        }
        let r2 = dot(&dx, &dx);
        let rinv = _mm512_div_pd(set(1.0), _mm512_sqrt_pd(r2));
        let r = _mm512_mul_pd(r2, rinv);
        let rh = [
            _mm512_mul_pd(dx[0], rinv),
            _mm512_mul_pd(dx[1], rinv),
            _mm512_mul_pd(dx[2], rinv),
        ];
        let fa = _mm512_mul_pd(dw_cubic(_mm512_mul_pd(r, hinv_a)), fnorm_a);
        let fb = _mm512_mul_pd(dw_cubic(_mm512_mul_pd(r, g!(HINV))), g!(FNORM));
        let vab = [
            _mm512_sub_pd(va[0], g!(V)),
            _mm512_sub_pd(va[1], g!(V + 1)),
            _mm512_sub_pd(va[2], g!(V + 2)),
        ];
        let projv = dot(&vab, &rh);
        let vw_b = g!(VW);
        let vsig = _mm512_sub_pd(_mm512_max_pd(vw_a, vw_b), _mm512_mul_pd(beta_dt, projv));
        // NaN-ignoring like f64::max: the running max is the second operand.
        vmax = _mm512_max_pd(vsig, vmax);
        let (rho_b, r2i_b) = (g!(RHO), g!(RHO2INV));
        let (qa, qb) = if t.visc_on {
            let approach = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(projv, zero);
            let q = |alpha: V8, vw: V8, rho: V8| {
                let vs = _mm512_max_pd(
                    _mm512_sub_pd(_mm512_mul_pd(alpha, vw), _mm512_mul_pd(beta, projv)),
                    zero,
                );
                let q = _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(mhalf, rho), vs), projv);
                _mm512_maskz_mov_pd(approach, q)
            };
            (q(alpha_a, vw_a, rho_a), q(g!(ALPHA), vw_b, rho_b))
        } else {
            (zero, zero)
        };
        let mb = g!(M);
        let nmb = _mm512_xor_pd(mb, neg0);
        let fa_r2 = _mm512_mul_pd(fa, r2i_a);
        let fb_r2 = _mm512_mul_pd(fb, r2i_b);
        let iso = _mm512_add_pd(
            _mm512_mul_pd(_mm512_add_pd(piso_a, _mm512_mul_pd(qa, r2i_a)), fa),
            _mm512_mul_pd(_mm512_add_pd(g!(PISO), _mm512_mul_pd(qb, r2i_b)), fb),
        );
        let s_iso = _mm512_mul_pd(nmb, iso);
        let t_du = t.energy.then(|| {
            lanes8(_mm512_mul_pd(
                _mm512_mul_pd(_mm512_mul_pd(mb, _mm512_add_pd(p_a, qa)), fa_r2),
                projv,
            ))
        });
        // Ideal MHD (`mhd::induction`).
        let bb = [g!(B), g!(B + 1), g!(B + 2)];
        let ta = _mm512_mul_pd(dot(&ba, &rh), fa_r2);
        let tb = _mm512_mul_pd(dot(&bb, &rh), fb_r2);
        let (sa, sb) = (_mm512_mul_pd(mb, ta), _mm512_mul_pd(mb, tb));
        // Per-neighbour (x, y, z, w) terms of [acc, ∇·B_sym] and [d(B/ρ)/dt, du_res]; w = −0
        // where a set has nothing for that sum (x + (−0) = x exactly).
        let t_iso = transpose(
            _mm512_mul_pd(s_iso, rh[0]),
            _mm512_mul_pd(s_iso, rh[1]),
            _mm512_mul_pd(s_iso, rh[2]),
            _mm512_mul_pd(mb, _mm512_add_pd(ta, tb)),
        );
        let t_ta = transpose(
            _mm512_mul_pd(sa, ba[0]),
            _mm512_mul_pd(sa, ba[1]),
            _mm512_mul_pd(sa, ba[2]),
            neg0,
        );
        let t_tb = transpose(
            _mm512_mul_pd(sb, bb[0]),
            _mm512_mul_pd(sb, bb[1]),
            _mm512_mul_pd(sb, bb[2]),
            neg0,
        );
        // The acceleration sums first, then those of d(B/ρ)/dt (two independent chains; fewer
        // transposed terms live at once), each in list order and the scalar loop's term order.
        lanes_upto(n, |l| {
            acc4 = _mm256_add_pd(acc4, t_iso[l]);
            acc4 = _mm256_add_pd(acc4, t_ta[l]);
            acc4 = _mm256_add_pd(acc4, t_tb[l]);
        });
        if let Some(e) = &t_du {
            for &e in &e[..n] {
                s.du += e;
            }
        }
        let si = _mm512_mul_pd(nmb, ta);
        let t_ind = transpose(
            _mm512_mul_pd(si, vab[0]),
            _mm512_mul_pd(si, vab[1]),
            _mm512_mul_pd(si, vab[2]),
            neg0,
        );
        // Artificial resistivity, Price et al. (2018) (`mhd::resistivity::price2018`); the
        // heating −½ c |B_ab|² goes in w as an added negation (x − h = x + (−h) exactly).
        let t_res = res_ab.map(|hab| {
            let cr = cross(&vab, &rh);
            let vs = _mm512_sqrt_pd(dot(&cr, &cr));
            let c = _mm512_mul_pd(
                mb,
                _mm512_mul_pd(_mm512_mul_pd(hab, vs), _mm512_add_pd(fa_r2, fb_r2)),
            );
            let bab = [
                _mm512_sub_pd(ba[0], bb[0]),
                _mm512_sub_pd(ba[1], bb[1]),
                _mm512_sub_pd(ba[2], bb[2]),
            ];
            let heat = _mm512_mul_pd(_mm512_mul_pd(half, c), dot(&bab, &bab));
            transpose(
                _mm512_mul_pd(c, bab[0]),
                _mm512_mul_pd(c, bab[1]),
                _mm512_mul_pd(c, bab[2]),
                _mm512_xor_pd(heat, neg0),
            )
        });
        let t_clean = t.cleaning.then(|| {
            let sc = _mm512_mul_pd(
                nmb,
                _mm512_add_pd(_mm512_mul_pd(psi_a, fa_r2), _mm512_mul_pd(g!(PSI), fb_r2)),
            );
            transpose(
                _mm512_mul_pd(sc, rh[0]),
                _mm512_mul_pd(sc, rh[1]),
                _mm512_mul_pd(sc, rh[2]),
                neg0,
            )
        });
        // Non-ideal (`nonideal::terms::pair_induction`).
        let t_ni = t.ni_on.then(|| {
            let db_ = [g!(D), g!(D + 1), g!(D + 2)];
            let (ca, cb) = (cross(&da, &rh), cross(&db_, &rh));
            let term = |k: usize| {
                _mm512_mul_pd(
                    nmb,
                    _mm512_add_pd(_mm512_mul_pd(ca[k], fa_r2), _mm512_mul_pd(cb[k], fb_r2)),
                )
            };
            transpose(term(0), term(1), term(2), neg0)
        });
        lanes_upto(n, |l| {
            db4 = _mm256_add_pd(db4, t_ind[l]);
            if let Some(tr) = &t_res {
                db4 = _mm256_add_pd(db4, tr[l]);
            }
            if let Some(tc) = &t_clean {
                db4 = _mm256_add_pd(db4, tc[l]);
            }
            if let Some(tn) = &t_ni {
                db4 = _mm256_add_pd(db4, tn[l]);
            }
        });
    }
    let (a4, d4) = (lanes4(acc4), lanes4(db4));
    s.acc = [a4[0], a4[1], a4[2]];
    s.divb_sym = a4[3];
    s.db = [d4[0], d4[1], d4[2]];
    s.du_res = d4[3];
    if !nbrs.is_empty() {
        s.vsigmax = lanes8(vmax).into_iter().fold(0.0, f64::max);
    }
    s
}
