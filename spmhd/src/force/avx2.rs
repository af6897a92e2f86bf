//! The pair sums four neighbours at a time in AVX2 (f64 lanes), for the cubic kernel and the
//! terms of the MHD scenes (no conductivity; artificial resistivity `none` or `price2018`). Each
//! lane does the scalar [`super::pair_sums`]' operations in the same order (no FMA, IEEE division and
//! square root, the kernel's two pieces and every switch blended), and the lanes' terms are then
//! added to the sums one neighbour after another in list order, so the sums are the scalar ones
//! bit for bit (`avx2_pair_sums_are_scalar_bit_for_bit`). A short last chunk repeats its last
//! neighbour in the unused lanes, which are never added (the running max may see them: a
//! repeated value does not change a max).

use super::{PairTerms, Pre, Sums, BETA_DT};
use crate::kernel::{CubicM4, Kernel};
use crate::mhd::resistivity::Resistivity;
use crate::neighbours::Domain;
use std::arch::x86_64::*;
use std::mem::offset_of;

/// f64 slots per [`Pre`] record.
const STRIDE: i64 = (std::mem::size_of::<Pre>() / 8) as i64;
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

/// True if this path computes the scene's pair sums (and the CPU has AVX2).
pub(super) fn supports<K: Kernel>(t: &PairTerms) -> bool {
    std::any::TypeId::of::<K>() == std::any::TypeId::of::<CubicM4>()
        && t.has_mhd
        && !t.cond_on
        && matches!(t.resist, Resistivity::None | Resistivity::Price2018 { .. })
        && is_x86_feature_detected!("avx2")
}

/// Cubic M4 w′(q) per lane: q(9q/4 − 3) for q < 1, −¾(2 − q)² for 1 ≤ q < 2, 0 beyond
/// (`kernel::cubic`, the same operations).
#[inline(always)]
unsafe fn dw_cubic(q: __m256d) -> __m256d {
    let inner = _mm256_mul_pd(
        q,
        _mm256_sub_pd(_mm256_mul_pd(_mm256_set1_pd(2.25), q), _mm256_set1_pd(3.0)),
    );
    let t = _mm256_sub_pd(_mm256_set1_pd(2.0), q);
    let outer = _mm256_mul_pd(_mm256_mul_pd(_mm256_set1_pd(-0.75), t), t);
    let lt1 = _mm256_cmp_pd::<_CMP_LT_OQ>(q, _mm256_set1_pd(1.0));
    let lt2 = _mm256_cmp_pd::<_CMP_LT_OQ>(q, _mm256_set1_pd(CubicM4::RADIUS));
    _mm256_and_pd(_mm256_blendv_pd(outer, inner, lt1), lt2)
}

#[inline(always)]
unsafe fn dot(a: &[__m256d; 3], b: &[__m256d; 3]) -> __m256d {
    _mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(a[0], b[0]), _mm256_mul_pd(a[1], b[1])),
        _mm256_mul_pd(a[2], b[2]),
    )
}

#[inline(always)]
unsafe fn cross(a: &[__m256d; 3], b: &[__m256d; 3]) -> [__m256d; 3] {
    [
        _mm256_sub_pd(_mm256_mul_pd(a[1], b[2]), _mm256_mul_pd(a[2], b[1])),
        _mm256_sub_pd(_mm256_mul_pd(a[2], b[0]), _mm256_mul_pd(a[0], b[2])),
        _mm256_sub_pd(_mm256_mul_pd(a[0], b[1]), _mm256_mul_pd(a[1], b[0])),
    ]
}

#[inline(always)]
unsafe fn lanes(v: __m256d) -> [f64; 4] {
    let mut o = [0.0; 4];
    _mm256_storeu_pd(o.as_mut_ptr(), v);
    o
}

/// Rows x, y, z, w of four lanes each → four (x, y, z, w) vectors, one per lane.
#[inline(always)]
unsafe fn transpose(x: __m256d, y: __m256d, z: __m256d, w: __m256d) -> [__m256d; 4] {
    let t0 = _mm256_unpacklo_pd(x, y);
    let t1 = _mm256_unpackhi_pd(x, y);
    let t2 = _mm256_unpacklo_pd(z, w);
    let t3 = _mm256_unpackhi_pd(z, w);
    [
        _mm256_permute2f128_pd::<0x20>(t0, t2),
        _mm256_permute2f128_pd::<0x20>(t1, t3),
        _mm256_permute2f128_pd::<0x31>(t0, t2),
        _mm256_permute2f128_pd::<0x31>(t1, t3),
    ]
}

/// [`super::pair_sums`] for `CubicM4`, four neighbours per step (module docs).
///
/// # Safety
/// The CPU must support AVX2, and [`supports`] must hold for `t`; every index in `nbrs` must
/// be < `pre.len()`.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn pair_sums_cubic(
    pre: &[Pre],
    a: usize,
    nbrs: &[u32],
    domain: &Domain,
    t: &PairTerms,
) -> Sums {
    let pa = &pre[a];
    let base = pre.as_ptr() as *const f64;
    let set = |x: f64| _mm256_set1_pd(x);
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
    let zero = _mm256_setzero_pd();
    let neg0 = set(-0.0);
    let (beta, beta_dt, mhalf, half) = (set(t.beta), set(BETA_DT), set(-0.5), set(0.5));
    let res_ab = match *t.resist {
        Resistivity::Price2018 { alpha_b } => Some(set(0.5 * alpha_b)),
        _ => None,
    };
    // Minimum image (`Domain::nearest`): (L/2, −L/2, L) per periodic axis.
    let per: [Option<[__m256d; 3]>; 3] = std::array::from_fn(|d| {
        domain.periodic[d].then(|| {
            let l = domain.hi[d] - domain.lo[d];
            [set(0.5 * l), set(-0.5 * l), set(l)]
        })
    });
    let mut s = Sums::default();
    let mut vmax = zero;
    let (mut acc4, mut db4) = (zero, zero);
    for chunk in nbrs.chunks(4) {
        let n = chunk.len();
        let last = chunk[n - 1];
        let idx: [i64; 4] =
            std::array::from_fn(|l| chunk.get(l).copied().unwrap_or(last) as i64 * STRIDE);
        let vi = _mm256_loadu_si256(idx.as_ptr() as *const __m256i);
        macro_rules! g {
            ($slot:expr) => {
                _mm256_i64gather_pd::<8>(base.add($slot), vi)
            };
        }
        let mut dx = [zero; 3];
        for k in 0..3 {
            let d = _mm256_sub_pd(xa[k], g!(X + k));
            dx[k] = match per[k] {
                Some([hl, mhl, l]) => {
                    let gt = _mm256_cmp_pd::<_CMP_GT_OQ>(d, hl);
                    let lt = _mm256_cmp_pd::<_CMP_LT_OQ>(d, mhl);
                    let d1 = _mm256_blendv_pd(d, _mm256_add_pd(d, l), lt);
                    _mm256_blendv_pd(d1, _mm256_sub_pd(d, l), gt)
                }
                None => d,
            };
        }
        let r2 = dot(&dx, &dx);
        let rinv = _mm256_div_pd(set(1.0), _mm256_sqrt_pd(r2));
        let r = _mm256_mul_pd(r2, rinv);
        let rh = [
            _mm256_mul_pd(dx[0], rinv),
            _mm256_mul_pd(dx[1], rinv),
            _mm256_mul_pd(dx[2], rinv),
        ];
        let fa = _mm256_mul_pd(dw_cubic(_mm256_mul_pd(r, hinv_a)), fnorm_a);
        let fb = _mm256_mul_pd(dw_cubic(_mm256_mul_pd(r, g!(HINV))), g!(FNORM));
        let vab = [
            _mm256_sub_pd(va[0], g!(V)),
            _mm256_sub_pd(va[1], g!(V + 1)),
            _mm256_sub_pd(va[2], g!(V + 2)),
        ];
        let projv = dot(&vab, &rh);
        let vw_b = g!(VW);
        let vsig = _mm256_sub_pd(_mm256_max_pd(vw_a, vw_b), _mm256_mul_pd(beta_dt, projv));
        // NaN-ignoring like f64::max: the running max is the second operand.
        vmax = _mm256_max_pd(vsig, vmax);
        let (rho_b, r2i_b) = (g!(RHO), g!(RHO2INV));
        let (qa, qb) = if t.visc_on {
            let approach = _mm256_cmp_pd::<_CMP_LT_OQ>(projv, zero);
            let q = |alpha: __m256d, vw: __m256d, rho: __m256d| {
                let vs = _mm256_max_pd(
                    _mm256_sub_pd(_mm256_mul_pd(alpha, vw), _mm256_mul_pd(beta, projv)),
                    zero,
                );
                let q = _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(mhalf, rho), vs), projv);
                _mm256_and_pd(q, approach)
            };
            (q(alpha_a, vw_a, rho_a), q(g!(ALPHA), vw_b, rho_b))
        } else {
            (zero, zero)
        };
        let mb = g!(M);
        let nmb = _mm256_xor_pd(mb, neg0);
        let fa_r2 = _mm256_mul_pd(fa, r2i_a);
        let fb_r2 = _mm256_mul_pd(fb, r2i_b);
        let iso = _mm256_add_pd(
            _mm256_mul_pd(_mm256_add_pd(piso_a, _mm256_mul_pd(qa, r2i_a)), fa),
            _mm256_mul_pd(_mm256_add_pd(g!(PISO), _mm256_mul_pd(qb, r2i_b)), fb),
        );
        let s_iso = _mm256_mul_pd(nmb, iso);
        let t_du = t.energy.then(|| {
            lanes(_mm256_mul_pd(
                _mm256_mul_pd(_mm256_mul_pd(mb, _mm256_add_pd(p_a, qa)), fa_r2),
                projv,
            ))
        });
        // Ideal MHD (`mhd::induction`).
        let bb = [g!(B), g!(B + 1), g!(B + 2)];
        let ta = _mm256_mul_pd(dot(&ba, &rh), fa_r2);
        let tb = _mm256_mul_pd(dot(&bb, &rh), fb_r2);
        let (sa, sb) = (_mm256_mul_pd(mb, ta), _mm256_mul_pd(mb, tb));
        // Per-neighbour (x, y, z, w) terms of [acc, ∇·B_sym] and [d(B/ρ)/dt, du_res]; w = −0
        // where a set has nothing for that sum (x + (−0) = x exactly).
        let t_iso = transpose(
            _mm256_mul_pd(s_iso, rh[0]),
            _mm256_mul_pd(s_iso, rh[1]),
            _mm256_mul_pd(s_iso, rh[2]),
            _mm256_mul_pd(mb, _mm256_add_pd(ta, tb)),
        );
        let t_ta = transpose(
            _mm256_mul_pd(sa, ba[0]),
            _mm256_mul_pd(sa, ba[1]),
            _mm256_mul_pd(sa, ba[2]),
            neg0,
        );
        let t_tb = transpose(
            _mm256_mul_pd(sb, bb[0]),
            _mm256_mul_pd(sb, bb[1]),
            _mm256_mul_pd(sb, bb[2]),
            neg0,
        );
        let si = _mm256_mul_pd(nmb, ta);
        let t_ind = transpose(
            _mm256_mul_pd(si, vab[0]),
            _mm256_mul_pd(si, vab[1]),
            _mm256_mul_pd(si, vab[2]),
            neg0,
        );
        // Artificial resistivity, Price et al. (2018) (`mhd::resistivity::price2018`); the
        // heating −½ c |B_ab|² goes in w as an added negation (x − h = x + (−h) exactly).
        let t_res = res_ab.map(|hab| {
            let cr = cross(&vab, &rh);
            let vs = _mm256_sqrt_pd(dot(&cr, &cr));
            let c = _mm256_mul_pd(
                mb,
                _mm256_mul_pd(_mm256_mul_pd(hab, vs), _mm256_add_pd(fa_r2, fb_r2)),
            );
            let bab = [
                _mm256_sub_pd(ba[0], bb[0]),
                _mm256_sub_pd(ba[1], bb[1]),
                _mm256_sub_pd(ba[2], bb[2]),
            ];
            let heat = _mm256_mul_pd(_mm256_mul_pd(half, c), dot(&bab, &bab));
            transpose(
                _mm256_mul_pd(c, bab[0]),
                _mm256_mul_pd(c, bab[1]),
                _mm256_mul_pd(c, bab[2]),
                _mm256_xor_pd(heat, neg0),
            )
        });
        let t_clean = t.cleaning.then(|| {
            let sc = _mm256_mul_pd(
                nmb,
                _mm256_add_pd(_mm256_mul_pd(psi_a, fa_r2), _mm256_mul_pd(g!(PSI), fb_r2)),
            );
            transpose(
                _mm256_mul_pd(sc, rh[0]),
                _mm256_mul_pd(sc, rh[1]),
                _mm256_mul_pd(sc, rh[2]),
                neg0,
            )
        });
        // Non-ideal (`nonideal::terms::pair_induction`).
        let t_ni = t.ni_on.then(|| {
            let db_ = [g!(D), g!(D + 1), g!(D + 2)];
            let (ca, cb) = (cross(&da, &rh), cross(&db_, &rh));
            let term = |k: usize| {
                _mm256_mul_pd(
                    nmb,
                    _mm256_add_pd(_mm256_mul_pd(ca[k], fa_r2), _mm256_mul_pd(cb[k], fb_r2)),
                )
            };
            transpose(term(0), term(1), term(2), neg0)
        });
        // The neighbours' terms in list order, each sum in the scalar loop's order.
        let mut add = |l: usize| {
            acc4 = _mm256_add_pd(acc4, t_iso[l]);
            acc4 = _mm256_add_pd(acc4, t_ta[l]);
            acc4 = _mm256_add_pd(acc4, t_tb[l]);
            if let Some(e) = &t_du {
                s.du += e[l];
            }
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
        };
        if n == 4 {
            for l in 0..4 {
                add(l);
            }
        } else {
            for l in 0..n {
                add(l);
            }
        }
    }
    let (a4, d4) = (lanes(acc4), lanes(db4));
    s.acc = [a4[0], a4[1], a4[2]];
    s.divb_sym = a4[3];
    s.db = [d4[0], d4[1], d4[2]];
    s.du_res = d4[3];
    if !nbrs.is_empty() {
        s.vsigmax = lanes(vmax).into_iter().fold(0.0, f64::max);
    }
    s
}
