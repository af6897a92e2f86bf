//! MRN's grain–grain terms (na = 10) of the structured assembly in AVX: the terms of
//! [`super::grain_grain_terms`] (neutralisation k_gg, charge transfer k_ct) with every product and
//! every sum the same floating-point operation in the same order per entry, so the same bits
//! (`mrn_pair_terms_are_bit_identical_to_the_pair_loop` in [`crate::structured`]).
//!
//! The pair loop's products, per pair (j, l), are formed first, in 4-vectors along l:
//! B = k x_G+j, A = k x_G−l, R = B x_G−l (neutralisation rate), D = k_c n_G0,l, E = (−k_c) x_G+j,
//! F = (−k_c) x_G−j, P = (k_c x_G+j) n_G0,l, Q = (k_c x_G−j) n_G0,l. An entry of G₀ outside the
//! diagonal 2 × 2 blocks receives two terms, one from pair (j, l) and one from (l, j) (or two from
//! (j, l) for (G+_j, G−_l)), taken in pair order: a blend on l < j picks the order. The diagonal
//! blocks and the residual f_G sum up to 28 terms each in pair order, scalar.
use std::arch::x86_64::*;

const N: usize = 10;
/// Products by pair, [j][l], rows padded to three 4-vectors.
type Products = [[f64; 12]; N];

/// Adds the grain–grain terms to f's grain rows (after its other terms) and to G₀ (20 × 20
/// row-major, whose diagonal 2 × 2 blocks hold their other terms; every other entry is assigned).
#[target_feature(enable = "avx")]
pub(super) fn grain_grain_mrn(
    x: &[f64; 30],
    total: &[f64; N],
    kgg: &[f64; N * N],
    kct: &[f64; N * N],
    f: &mut [f64; 30],
    jg: &mut [f64; 400],
) {
    let (mut xp, mut xm, mut g0) = ([0.0f64; 12], [0.0f64; 12], [0.0f64; 12]);
    for b in 0..N {
        xp[b] = x[2 * b];
        xm[b] = x[2 * b + 1];
        g0[b] = total[b] - x[2 * b] - x[2 * b + 1];
    }
    // SAFETY (loads and stores here and below): every offset stays inside its array; the masked
    // load reads only the row's last two entries.
    let vec = |p: &[f64; 12], v: usize| unsafe { _mm256_loadu_pd(p.as_ptr().add(4 * v)) };
    let (xmv, g0v) = (
        [0, 1, 2].map(|v| vec(&xm, v)),
        [0, 1, 2].map(|v| vec(&g0, v)),
    );
    let tail = _mm256_set_epi64x(0, 0, -1, -1);
    let row = |k: &[f64; N * N], j: usize| unsafe {
        let p = k.as_ptr().add(N * j);
        [
            _mm256_loadu_pd(p),
            _mm256_loadu_pd(p.add(4)),
            _mm256_maskload_pd(p.add(8), tail),
        ]
    };
    // Every lane of the eight product arrays is stored below before it is read.
    let mut products = std::mem::MaybeUninit::<[Products; 8]>::uninit();
    let base_products = products.as_mut_ptr() as *mut Products;
    let put = |m: usize, j: usize, v: usize, y: __m256d| unsafe {
        _mm256_storeu_pd((*base_products.add(m))[j].as_mut_ptr().add(4 * v), y)
    };
    let sign = _mm256_set1_pd(-0.0);
    for j in 0..N {
        let (k, kc) = (row(kgg, j), row(kct, j));
        let (xpj, xmj) = (_mm256_set1_pd(xp[j]), _mm256_set1_pd(xm[j]));
        for v in 0..3 {
            let b = _mm256_mul_pd(k[v], xpj);
            put(0, j, v, b);
            put(1, j, v, _mm256_mul_pd(k[v], xmv[v]));
            put(2, j, v, _mm256_mul_pd(b, xmv[v]));
            let neg = _mm256_xor_pd(kc[v], sign);
            put(3, j, v, _mm256_mul_pd(kc[v], g0v[v]));
            put(4, j, v, _mm256_mul_pd(neg, xpj));
            put(5, j, v, _mm256_mul_pd(neg, xmj));
            put(6, j, v, _mm256_mul_pd(_mm256_mul_pd(kc[v], xpj), g0v[v]));
            put(7, j, v, _mm256_mul_pd(_mm256_mul_pd(kc[v], xmj), g0v[v]));
        }
    }
    // SAFETY: all 8 × 10 × 12 lanes were stored in the loop above.
    let [pb, pa, pr, pd, pe, pf, pp, pq] = unsafe { products.assume_init_ref() };
    // The diagonal blocks and f_G: their terms in pair order, from the values already there.
    let mut diag = [[0.0f64; 4]; N];
    let mut fg = [[0.0f64; 2]; N];
    for a in 0..N {
        let (p, m) = (2 * a, 2 * a + 1);
        let (mut vpp, mut vmm) = (jg[p * 20 + p], jg[m * 20 + m]);
        let (mut vpm, mut vmp) = (jg[p * 20 + m], jg[m * 20 + p]);
        let (mut fp, mut fm) = (f[p], f[m]);
        for j in 0..a {
            vpp += pe[j][a];
            vmm -= pb[j][a];
            vmm += pf[j][a];
            vpm += pe[j][a];
            vmp += pf[j][a];
            fp += pp[j][a];
            fm -= pr[j][a];
            fm += pq[j][a];
        }
        // Pairs (a, l): l < a, l = a, l > a.
        for l in 0..a {
            vpp -= pa[a][l];
            vpp -= pd[a][l];
            vmm -= pd[a][l];
            fp -= pr[a][l];
            fp -= pp[a][l];
            fm -= pq[a][l];
        }
        vpp -= pa[a][a];
        vmm -= pb[a][a];
        vpm -= pb[a][a];
        vmp -= pa[a][a];
        fp -= pr[a][a];
        fm -= pr[a][a];
        for l in a + 1..N {
            vpp -= pa[a][l];
            vpp -= pd[a][l];
            vmm -= pd[a][l];
            fp -= pr[a][l];
            fp -= pp[a][l];
            fm -= pq[a][l];
        }
        for j in a + 1..N {
            vpp += pe[j][a];
            vmm -= pb[j][a];
            vmm += pf[j][a];
            vpm += pe[j][a];
            vmp += pf[j][a];
            fp += pp[j][a];
            fm -= pr[j][a];
            fm += pq[j][a];
        }
        diag[a] = [vpp, vpm, vmp, vmm];
        fg[a] = [fp, fm];
    }
    // The other entries, rows G+_a and G−_a: columns G±_b from pairs (a, b) and (b, a).
    let z = _mm256_setzero_pd();
    let lanes = [
        _mm256_set_pd(3.0, 2.0, 1.0, 0.0),
        _mm256_set_pd(7.0, 6.0, 5.0, 4.0),
        _mm256_set_pd(11.0, 10.0, 9.0, 8.0),
    ];
    let base = jg.as_mut_ptr();
    for a in 0..N {
        let below = _mm256_set1_pd(a as f64);
        // Columns a of A and D: A[b][a], D[b][a] along b (padding lanes 0).
        let (mut at, mut dt) = ([0.0f64; 12], [0.0f64; 12]);
        for b in 0..N {
            at[b] = pa[b][a];
            dt[b] = pd[b][a];
        }
        // SAFETY: rows 2a and 2a + 1 of the 20 × 20 matrix.
        let (rp, rm) = unsafe { (base.add(40 * a), base.add(40 * a + 20)) };
        for (v, &lane) in lanes.iter().enumerate() {
            // b < a: pair (b, a) came first.
            let early = _mm256_cmp_pd::<_CMP_LT_OQ>(lane, below);
            let (b, e, f, d, t) = (
                vec(&pb[a], v),
                vec(&pe[a], v),
                vec(&pf[a], v),
                vec(&dt, v),
                vec(&at, v),
            );
            let pm = _mm256_sub_pd(_mm256_sub_pd(z, b), e);
            let pp_ = _mm256_blendv_pd(
                _mm256_add_pd(_mm256_sub_pd(z, e), d),
                _mm256_sub_pd(_mm256_add_pd(z, d), e),
                early,
            );
            let mp = _mm256_blendv_pd(
                _mm256_sub_pd(_mm256_sub_pd(z, f), t),
                _mm256_sub_pd(_mm256_sub_pd(z, t), f),
                early,
            );
            let mm = _mm256_blendv_pd(
                _mm256_add_pd(_mm256_sub_pd(z, f), d),
                _mm256_sub_pd(_mm256_add_pd(z, d), f),
                early,
            );
            for (out, (even, odd)) in [(rp, (pp_, pm)), (rm, (mp, mm))] {
                let (lo, hi) = (_mm256_unpacklo_pd(even, odd), _mm256_unpackhi_pd(even, odd));
                // SAFETY: columns 8v..8v + 8 of a 20-column row; the last vector's upper half
                // (bins 10, 11: padding) is not stored.
                unsafe {
                    _mm256_storeu_pd(out.add(8 * v), _mm256_permute2f128_pd::<0x20>(lo, hi));
                    if v < 2 {
                        _mm256_storeu_pd(
                            out.add(8 * v + 4),
                            _mm256_permute2f128_pd::<0x31>(lo, hi),
                        );
                    }
                }
            }
        }
    }
    for a in 0..N {
        let (p, m) = (2 * a, 2 * a + 1);
        let [vpp, vpm, vmp, vmm] = diag[a];
        jg[p * 20 + p] = vpp;
        jg[p * 20 + m] = vpm;
        jg[m * 20 + p] = vmp;
        jg[m * 20 + m] = vmm;
        [f[p], f[m]] = fg[a];
    }
}
