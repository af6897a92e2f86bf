//! MRN's Schur system (na = 10, 21 × 21; [`super`]) in rows padded to 24 columns, assembled,
//! equilibrated and factorised by AVX kernels: whole aligned 4-vectors, the same additions and
//! multiplications in the same order as the compact path ([`crate::solve::lu_factor`],
//! [`crate::solve::lu_solve`]), no FMA contraction, so the same bits
//! (`padded_mrn_solve_is_bit_identical_to_the_compact_one`).
//!
//! Row layout: columns 0..21 the matrix, column 21 the right-hand side (carried through the
//! elimination, which then performs the forward substitution L y = P r), columns 22 and 23 zero.
use crate::solve::StepFailed;
use std::arch::x86_64::*;

/// The Schur system's size, 2na + 1.
pub(super) const M: usize = 21;
/// Columns of a padded row.
pub(super) const PAD: usize = 24;

/// The padded system; rows are 192 bytes, so with the 64-byte alignment every 4-vector is aligned.
#[derive(Clone, Debug)]
#[repr(C, align(64))]
pub(super) struct Padded(pub(super) [[f64; PAD]; M]);

impl Default for Padded {
    fn default() -> Padded {
        Padded([[0.0; PAD]; M])
    }
}

/// The inputs of the Schur system of the module documentation of [`super`]: G₀ (20 × 20 row-major),
/// the rank-one factors b, c, the grain rows of u and f, and σ, τ of (q, u_I, f_I).
pub(super) struct SchurInputs<'a> {
    pub g0: &'a [f64; 400],
    pub b: &'a [f64; 20],
    pub c: &'a [f64; 20],
    pub u: &'a [f64; 20],
    pub f: &'a [f64; 20],
    pub sigma: [f64; 3],
    pub tau: [f64; 3],
}

/// Rows 0..20: G₀ − σ_q b cᵀ | u_G − σ_u b | f_G − σ_f b; row 20: w_Gᵀ − τ_q cᵀ | −1 − τ_u | −τ_f; each
/// row with its right-hand side scaled by 1/max|row| (into `scale`; 1 where the maximum is 0 or not
/// finite). The maximum skips NaN as `f64::max` does (`vmaxpd` returns its second operand, the
/// accumulator, when the first is NaN) and does not depend on the order.
#[target_feature(enable = "avx")]
pub(super) fn schur(s: &mut Padded, i: &SchurInputs, scale: &mut [f64; M]) {
    // SAFETY (every load): offsets stay inside the 20-, 400-element arrays.
    let cv: [__m256d; 5] =
        std::array::from_fn(|v| unsafe { _mm256_loadu_pd(i.c.as_ptr().add(4 * v)) });
    let abs = _mm256_castsi256_pd(_mm256_set1_epi64x(i64::MAX));
    // The last vector's lanes: the ν column (kept), the right-hand side and the padding (masked).
    let abs_last = _mm256_castsi256_pd(_mm256_set_epi64x(0, 0, 0, i64::MAX));
    for (r, row) in s.0.iter_mut().enumerate() {
        let mut t = [_mm256_setzero_pd(); 6];
        if r < 20 {
            let bq = _mm256_set1_pd(i.b[r] * i.sigma[0]);
            for (v, tv) in t[..5].iter_mut().enumerate() {
                let g = unsafe { _mm256_loadu_pd(i.g0.as_ptr().add(20 * r + 4 * v)) };
                *tv = _mm256_sub_pd(g, _mm256_mul_pd(bq, cv[v]));
            }
            let (nu, rhs) = (i.u[r] - i.b[r] * i.sigma[1], i.f[r] - i.b[r] * i.sigma[2]);
            t[5] = _mm256_set_pd(0.0, 0.0, rhs, nu);
        } else {
            let tq = _mm256_set1_pd(i.tau[0]);
            let w = _mm256_set_pd(-1.0, 1.0, -1.0, 1.0);
            for (v, tv) in t[..5].iter_mut().enumerate() {
                *tv = _mm256_sub_pd(w, _mm256_mul_pd(tq, cv[v]));
            }
            t[5] = _mm256_set_pd(0.0, 0.0, -i.tau[2], -1.0 - i.tau[1]);
        }
        let mut acc = _mm256_and_pd(t[5], abs_last);
        for tv in &t[..5] {
            acc = _mm256_max_pd(_mm256_and_pd(*tv, abs), acc);
        }
        let half = _mm_max_pd(_mm256_castpd256_pd128(acc), _mm256_extractf128_pd::<1>(acc));
        let big = _mm_cvtsd_f64(_mm_max_sd(half, _mm_unpackhi_pd(half, half)));
        let sc = if big > 0.0 && big.is_finite() {
            1.0 / big
        } else {
            1.0
        };
        let scv = _mm256_set1_pd(sc);
        for (v, tv) in t.iter().enumerate() {
            // SAFETY: 4v + 4 ≤ 24, and the row is 32-byte aligned at every 4-vector.
            unsafe { _mm256_store_pd(row.as_mut_ptr().add(4 * v), _mm256_mul_pd(*tv, scv)) };
        }
        scale[r] = sc;
    }
}

/// LU with partial pivoting (Golub & Van Loan Alg. 3.4.1) of the padded system in place, the
/// right-hand side column turned into y = L⁻¹ P r on the way; `perm` as from
/// [`crate::solve::lu_factor`]. Fails, as it does, on a zero or non-finite pivot.
#[target_feature(enable = "avx")]
pub(super) fn lu(a: &mut Padded, perm: &mut [usize; M]) -> Result<(), StepFailed> {
    for (i, p) in perm.iter_mut().enumerate() {
        *p = i;
    }
    macro_rules! steps {
        ($($k:literal)*) => { $( lu_step::<$k>(&mut a.0, perm)?; )* };
    }
    steps!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20);
    Ok(())
}

/// Pivot search and row exchange of step K (the first row of largest |a_rK|, as `lu_factor`); fails
/// on a zero or non-finite pivot.
#[inline(always)]
fn pivot<const K: usize>(a: &mut [[f64; PAD]; M], perm: &mut [usize; M]) -> Result<(), StepFailed> {
    let (mut piv, mut big) = (K, 0.0f64);
    for (r, row) in a.iter().enumerate().skip(K) {
        if row[K].abs() > big {
            big = row[K].abs();
            piv = r;
        }
    }
    if big == 0.0 || !big.is_finite() {
        return Err(StepFailed);
    }
    if piv != K {
        a.swap(K, piv);
        perm.swap(K, piv);
    }
    Ok(())
}

/// Step K of [`lu`]: pivot, swap, then each lower row updated in the 4-vectors from the one holding
/// column K + 1 (lanes at or left of K blended back); a zero multiplier skips the row's matrix part as
/// `lu_factor` does, but its right-hand side still takes the −0·y of `lu_solve`'s substitution.
#[target_feature(enable = "avx")]
#[inline]
fn lu_step<const K: usize>(
    a: &mut [[f64; PAD]; M],
    perm: &mut [usize; M],
) -> Result<(), StepFailed> {
    pivot::<K>(a, perm)?;
    let first = (K + 1) / 4;
    let (top, bottom) = a.split_at_mut(K + 1);
    let urow = &top[K];
    let inv = 1.0 / urow[K];
    let rhs = urow[M];
    let mut u = [_mm256_setzero_pd(); 6];
    for (v, uv) in u.iter_mut().enumerate().skip(first) {
        // SAFETY: 4v + 4 ≤ 24, aligned.
        *uv = unsafe { _mm256_load_pd(urow.as_ptr().add(4 * v)) };
    }
    let lane = |q: usize| if 4 * first + q <= K { -1i64 } else { 0 };
    let keep = _mm256_castsi256_pd(_mm256_set_epi64x(lane(3), lane(2), lane(1), lane(0)));
    for row in bottom.iter_mut() {
        let l = row[K] * inv;
        if l != 0.0 {
            let lv = _mm256_set1_pd(l);
            let p = row.as_mut_ptr();
            for (v, uv) in u.iter().enumerate().skip(first) {
                // SAFETY: 4v + 4 ≤ 24, aligned.
                unsafe {
                    let x = _mm256_load_pd(p.add(4 * v));
                    let mut y = _mm256_sub_pd(x, _mm256_mul_pd(lv, *uv));
                    if v == first {
                        y = _mm256_blendv_pd(y, x, keep);
                    }
                    _mm256_store_pd(p.add(4 * v), y);
                }
            }
        } else {
            row[M] -= l * rhs;
        }
        row[K] = l;
    }
    Ok(())
}

/// Back substitution U x = y on [`lu`]'s factors (y overwritten by x), in `lu_solve`'s order.
#[inline(always)]
pub(super) fn back(a: &Padded, y: &mut [f64; M]) {
    for i in (0..M).rev() {
        let row = &a.0[i];
        let mut s = y[i];
        for k in i + 1..M {
            s -= row[k] * y[k];
        }
        y[i] = s / row[i];
    }
}

/// L U x = P b (b overwritten by x) on [`lu`]'s factors, as `lu_solve`.
#[inline(always)]
pub(super) fn solve(a: &Padded, perm: &[usize; M], b: &mut [f64; M]) {
    let mut y = [0.0f64; M];
    for (i, row) in a.0.iter().enumerate() {
        let mut s = b[perm[i]];
        for k in 0..i {
            s -= row[k] * y[k];
        }
        y[i] = s;
    }
    back(a, &mut y);
    *b = y;
}
