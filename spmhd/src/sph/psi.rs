//! ψ(q) = −(φ̃(q) + q φ̃′(q)) of a [`Softening`] (so that ∂φ(r, h)/∂h = ψ(q)/h², PM07 eq. 26)
//! over an array of q, four per AVX2 instruction or eight per AVX-512 one: the ζ sum of the
//! density loop.
//!
//! Each lane does the operations of [`Softening::psi`] in its order: the piece containing q (the
//! first with q < hi), Horner from the highest coefficient starting at 0, then −c/q and +(c/q)/q
//! on a piece with a 1/q term, then −(φ̃ + q φ̃′); 0 for q ≥ R. Multiplications and additions stay
//! separate (no fused multiply-add is formed), and 1/q is a correctly rounded division, so every
//! value is `Softening::psi`'s bit for bit (test `vector_psi_is_softening_psi_bit_for_bit`). A
//! vector evaluates every piece that one of its lanes needs and selects per lane.
use crate::gravity::Softening;
use crate::simd::SimdPath;

#[derive(Clone)]
struct Piece {
    hi: f64,
    c: f64,
    phi: Vec<f64>,
    dphi: Vec<f64>,
}

/// The pieces of one softening, copied for the vector evaluation.
pub(crate) struct Psi {
    radius: f64,
    pieces: Vec<Piece>,
    /// The vector path ([`super::simd`]): scalar, AVX2 or AVX-512 (masked last step).
    path: SimdPath,
}

#[inline(always)]
fn horner(p: &[f64], q: f64) -> f64 {
    p.iter().rev().fold(0.0, |acc, &a| acc * q + a)
}

impl Psi {
    pub(crate) fn new(soft: &Softening) -> Self {
        let pieces = soft
            .psi_pieces()
            .into_iter()
            .map(|(hi, c, phi, dphi)| Piece { hi, c, phi, dphi })
            .collect();
        Psi {
            radius: soft.radius(),
            pieces,
            path: SimdPath::chosen(),
        }
    }

    /// The same on `path` (which the CPU must have).
    pub(crate) fn on(soft: &Softening, path: SimdPath) -> Self {
        let mut p = Psi::new(soft);
        p.path = path;
        p
    }

    /// ψ(q), one value ([`Softening::psi`]'s operations).
    #[inline]
    pub(crate) fn one(&self, q: f64) -> f64 {
        if q >= self.radius {
            return 0.0;
        }
        let last = self.pieces.len() - 1;
        let p = self
            .pieces
            .iter()
            .find(|p| q < p.hi)
            .unwrap_or(&self.pieces[last]);
        let qi = 1.0 / q;
        let (mut f, mut df) = (horner(&p.phi, q), horner(&p.dphi, q));
        if p.c != 0.0 {
            f -= p.c * qi;
            df += p.c * qi * qi;
        }
        -(f + q * df)
    }

    /// Replace every q in `q` by ψ(q).
    pub(crate) fn fill(&self, q: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if self.path == SimdPath::Avx512 {
            // SAFETY: the path is one the CPU has.
            unsafe { self.fill_avx512(q) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if self.path.avx2() {
            // SAFETY: the path is one the CPU has.
            unsafe { self.fill_avx2(q) };
            return;
        }
        for v in q.iter_mut() {
            *v = self.one(*v);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn fill_avx2(&self, q: &mut [f64]) {
        use std::arch::x86_64::*;
        let n4 = q.len() / 4 * 4;
        let (zero, one, rad) = (
            _mm256_setzero_pd(),
            _mm256_set1_pd(1.0),
            _mm256_set1_pd(self.radius),
        );
        let horner4 = |p: &[f64], x: __m256d| {
            p.iter().rev().fold(zero, |acc, &a| {
                _mm256_add_pd(_mm256_mul_pd(acc, x), _mm256_set1_pd(a))
            })
        };
        let mut k = 0;
        while k < n4 {
            // SAFETY: k + 4 ≤ n4 ≤ q.len().
            let x = unsafe { _mm256_loadu_pd(q.as_ptr().add(k)) };
            let qi = _mm256_div_pd(one, x);
            // Lanes still without a piece; a lane takes the first piece with q < hi, the last
            // piece if none (as `one`), and ψ = 0 for q ≥ R.
            let inside = _mm256_cmp_pd::<_CMP_LT_OQ>(x, rad);
            let mut open = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
            let mut out = zero;
            for (i, p) in self.pieces.iter().enumerate() {
                let take = if i + 1 == self.pieces.len() {
                    open
                } else {
                    _mm256_and_pd(open, _mm256_cmp_pd::<_CMP_LT_OQ>(x, _mm256_set1_pd(p.hi)))
                };
                if _mm256_movemask_pd(_mm256_and_pd(take, inside)) != 0 {
                    let (mut f, mut df) = (horner4(&p.phi, x), horner4(&p.dphi, x));
                    if p.c != 0.0 {
                        let c = _mm256_set1_pd(p.c);
                        f = _mm256_sub_pd(f, _mm256_mul_pd(c, qi));
                        df = _mm256_add_pd(df, _mm256_mul_pd(_mm256_mul_pd(c, qi), qi));
                    }
                    let s = _mm256_add_pd(f, _mm256_mul_pd(x, df));
                    let psi = _mm256_xor_pd(s, _mm256_set1_pd(-0.0)); // −s, exactly
                    out = _mm256_blendv_pd(out, psi, take);
                }
                open = _mm256_andnot_pd(take, open);
            }
            out = _mm256_and_pd(out, inside);
            // SAFETY: as the load.
            unsafe { _mm256_storeu_pd(q.as_mut_ptr().add(k), out) };
            k += 4;
        }
        for v in q[n4..].iter_mut() {
            *v = self.one(*v);
        }
    }

    /// [`Psi::fill_avx2`] eight lanes at a time, the last step masked.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq")]
    unsafe fn fill_avx512(&self, q: &mut [f64]) {
        use std::arch::x86_64::*;
        let set = |v: f64| _mm512_set1_pd(v);
        let zero = _mm512_setzero_pd();
        let horner8 = |p: &[f64], x: __m512d| {
            p.iter()
                .rev()
                .fold(zero, |acc, &a| _mm512_add_pd(_mm512_mul_pd(acc, x), set(a)))
        };
        let (one, rad, neg0) = (set(1.0), set(self.radius), set(-0.0));
        let last = self.pieces.len() - 1;
        let mut k = 0;
        while k < q.len() {
            let len = (q.len() - k).min(8);
            let tail = (((1u32 << len) - 1) & 0xff) as u8;
            // SAFETY: the lanes < len are inside q.
            let x = unsafe { _mm512_maskz_loadu_pd(tail, q.as_ptr().add(k)) };
            let qi = _mm512_div_pd(one, x);
            let inside = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(x, rad) & tail;
            let mut open: u8 = 0xff;
            let mut out = zero;
            for (i, p) in self.pieces.iter().enumerate() {
                let take = if i == last {
                    open
                } else {
                    open & _mm512_cmp_pd_mask::<_CMP_LT_OQ>(x, set(p.hi))
                };
                if take & inside != 0 {
                    let (mut f, mut df) = (horner8(&p.phi, x), horner8(&p.dphi, x));
                    if p.c != 0.0 {
                        let c = set(p.c);
                        f = _mm512_sub_pd(f, _mm512_mul_pd(c, qi));
                        df = _mm512_add_pd(df, _mm512_mul_pd(_mm512_mul_pd(c, qi), qi));
                    }
                    let s = _mm512_add_pd(f, _mm512_mul_pd(x, df));
                    let psi = _mm512_xor_pd(s, neg0); // −s, exactly
                    out = _mm512_mask_blend_pd(take, out, psi);
                }
                open &= !take;
            }
            out = _mm512_maskz_mov_pd(inside, out);
            // SAFETY: as the load.
            unsafe { _mm512_mask_storeu_pd(q.as_mut_ptr().add(k), tail, out) };
            k += 8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::{CubicM4, Quintic, WendlandC4};

    /// Every kernel's ψ, vector and scalar paths, against `Softening::psi` bit for bit: q on a
    /// fine grid over [0, 1.1 R] (piece edges, 0 and R included) and random q.
    #[test]
    fn vector_psi_is_softening_psi_bit_for_bit() {
        let mut seed = 3;
        for soft in [
            Softening::of::<CubicM4>(),
            Softening::of::<Quintic>(),
            Softening::of::<WendlandC4>(),
        ] {
            let r = soft.radius();
            let mut q: Vec<f64> = (0..=4400).map(|i| i as f64 * 1.1 * r / 4400.0).collect();
            q.extend((0..5001).map(|_| 1.1 * r * crate::gravity::problems::uniform(&mut seed)));
            for p in soft.psi_pieces() {
                q.extend([p.0, f64::from_bits(p.0.to_bits() - 1), 1e-300]);
            }
            let want: Vec<u64> = q.iter().map(|&x| soft.psi(x).to_bits()).collect();
            let paths = [SimdPath::Avx512, SimdPath::Avx2, SimdPath::Scalar];
            for path in paths.into_iter().filter(|p| p.available()) {
                let p = Psi::on(&soft, path);
                // Every length of the masked last step.
                for len in 0..9.min(q.len()) {
                    let mut a = q[..len].to_vec();
                    p.fill(&mut a);
                    for (v, &w) in a.iter().zip(&want) {
                        assert_eq!(v.to_bits(), w, "{path:?} len {len}");
                    }
                }
                let mut got = q.clone();
                p.fill(&mut got);
                let got: Vec<u64> = got.iter().map(|v| v.to_bits()).collect();
                let bad = got.iter().zip(&want).position(|(a, b)| a != b);
                assert!(
                    bad.is_none(),
                    "{}: {path:?}, q = {:?}",
                    soft.kernel_name(),
                    bad.map(|i| q[i])
                );
            }
        }
    }
}
