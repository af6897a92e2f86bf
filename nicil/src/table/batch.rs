//! [`Table::eta_batch`]: table mode over slices, several points in flight.
//!
//! A single call is one dependent chain (ln → cell record → its groups → sums → η), and on points
//! scattered over a large table the two loads in it (the cell record, then its groups) each miss the
//! caches. The batch runs a block of [`BLOCK`] points in three stages: the logarithms four points per
//! 4-lane log and every cell located, its record prefetched; then every record read and its groups
//! prefetched; then, four points at a time, each point's first pass over its groups, the lane totals
//! of the four points in one vector per sum, ū of all four in one division, each point's second
//! pass (S), and η of the four in vectors. Each step is the single call's arithmetic lane for lane
//! (the same IEEE operations in the same order; no fused step where the single call has none), so
//! every η is bit-identical to [`Table::eta`]'s; a point whose sums need the single call's special
//! cases (σ_O ≤ 0 or NaN, σ_P or |σ_H| outside 1e±150, more groups than the scratch holds) takes
//! the single call's scalar epilogue.
use super::{kernel, Table};
use crate::error::NicilError;
use crate::{Eta, Terms};
use kernel::{LANES, V};
use std::mem::MaybeUninit;

/// Points per block: enough loads in flight to overlap the misses, few enough that their groups
/// (≈ 12 cache lines each for one grain size) stay in L1/L2 until their sums run.
const BLOCK: usize = 8;

/// A point of [`Table::eta_batch`] the table and the exact solve could not turn into η: its index in
/// the slices and the error [`Table::eta`] returns there.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("point {index}: {error}")]
pub struct BatchError {
    /// Index of the point in the input slices.
    pub index: usize,
    /// What [`Table::eta`] reports at that point (the input's name and value for a bad input).
    #[source]
    pub error: NicilError,
}

impl Table {
    /// η_OR, η_HE, η_AD [cm² s⁻¹] at every (ρ\[i\], T\[i\], B\[i\]) into `out[i]`: each exactly (to the
    /// bit) what [`Table::eta`] returns there, from the table inside it and solved exactly (cold)
    /// elsewhere. On the first point that fails, its index and error; `out` before it is written.
    /// Panics if the slices differ in length.
    pub fn eta_batch(
        &self,
        rho: &[f64],
        t: &[f64],
        b: &[f64],
        out: &mut [Eta],
    ) -> Result<(), BatchError> {
        assert!(
            rho.len() == t.len() && t.len() == b.len() && b.len() == out.len(),
            "slice lengths differ"
        );
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only where the CPU reports AVX2 and FMA.
            return unsafe { self.eta_batch_avx2(rho, t, b, out) };
        }
        for (i, o) in out.iter_mut().enumerate() {
            *o = self
                .eta(rho[i], t[i], b[i])
                .map_err(|error| BatchError { index: i, error })?;
        }
        Ok(())
    }

    /// [`Table::eta_batch`] with AVX2 and FMA, in blocks of [`BLOCK`] points.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn eta_batch_avx2(
        &self,
        rho: &[f64],
        t: &[f64],
        b: &[f64],
        out: &mut [Eta],
    ) -> Result<(), BatchError> {
        use std::arch::x86_64::*;
        /// A point's state between the stages.
        #[derive(Clone, Copy, Default)]
        struct Point {
            /// Where it goes: 0 the table (cell `cell`), 1 the off-table path (inputs valid for the
            /// 4-lane log, the table does not serve them), 2 [`Table::eta`] itself (an input the
            /// 4-lane log does not take: B = 0, subnormal, NaN, …).
            route: u8,
            cell: usize,
            wr: f64,
            v: f64,
            ln_b: f64,
        }
        let normal = |x: f64| (f64::MIN_POSITIVE..=f64::MAX).contains(&x);
        let n = rho.len();
        let mut base = 0;
        while base < n {
            let m = BLOCK.min(n - base);
            let mut pts = [Point::default(); BLOCK];
            let mut cells = [kernel::Cell::default(); BLOCK];
            // Stage 1: ln ρ, ln T, ln B of four points per 4-lane log (lanes are independent, so each
            // is the single call's value); the cell; its record prefetched.
            for q in (0..m).step_by(LANES) {
                let nq = LANES.min(m - q);
                let i = base + q;
                let (mut x, ok) = if nq == LANES {
                    // Four points: one load and one range test per input.
                    let load = |s: &[f64]| -> V { s[i..i + LANES].try_into().unwrap() };
                    let x = [load(rho), load(t), load(b)];
                    let normal4 = |v: &V| {
                        let v = _mm256_loadu_pd(v.as_ptr());
                        _mm256_and_pd(
                            _mm256_cmp_pd::<_CMP_GE_OQ>(v, _mm256_set1_pd(f64::MIN_POSITIVE)),
                            _mm256_cmp_pd::<_CMP_LE_OQ>(v, _mm256_set1_pd(f64::MAX)),
                        )
                    };
                    let all = _mm256_and_pd(
                        _mm256_and_pd(normal4(&x[0]), normal4(&x[1])),
                        normal4(&x[2]),
                    );
                    let bits = _mm256_movemask_pd(all);
                    (x, [0, 1, 2, 3].map(|l| bits & (1 << l) != 0))
                } else {
                    let mut x = [[1.0; LANES]; 3];
                    let mut ok = [false; LANES];
                    for l in 0..nq {
                        let (r, tt, bb) = (rho[i + l], t[i + l], b[i + l]);
                        ok[l] = normal(r) && normal(tt) && normal(bb);
                        (x[0][l], x[1][l], x[2][l]) = (r, tt, bb);
                    }
                    (x, ok)
                };
                // Lanes the 4-lane log does not take go the single call's way; their log is of 1.
                for (l, &good) in ok.iter().enumerate() {
                    if !good {
                        x.iter_mut().for_each(|v| v[l] = 1.0);
                    }
                }
                let (lr, lt, lb) = (
                    kernel::ln_avx2(x[0]),
                    kernel::ln_avx2(x[1]),
                    kernel::ln_avx2(x[2]),
                );
                for l in 0..nq {
                    let p = &mut pts[q + l];
                    if !ok[l] {
                        p.route = 2;
                        continue;
                    }
                    match self.locate_ln(t[i + l], lr[l], lt[l]) {
                        Some((c, wr, v)) => {
                            *p = Point {
                                route: 0,
                                cell: c,
                                wr,
                                v,
                                ln_b: lb[l],
                            };
                            _mm_prefetch::<_MM_HINT_T0>(self.cells.as_ptr().add(c).cast());
                        }
                        None => p.route = 1,
                    }
                }
            }
            // Stage 2: each record read, its groups prefetched (a group is 4 cache lines).
            for (p, cell) in pts[..m].iter_mut().zip(cells.iter_mut()) {
                if p.route != 0 {
                    continue;
                }
                // SAFETY: `locate_ln` returned a cell index.
                *cell = *self.cells.get_unchecked(p.cell);
                if !cell.ok {
                    p.route = 1;
                    continue;
                }
                let at = self.groups.as_ptr().add(cell.start as usize).cast::<i8>();
                let lines = cell.n_groups as usize * (std::mem::size_of::<kernel::Group>() / 64);
                for line in 0..lines {
                    _mm_prefetch::<_MM_HINT_T0>(at.add(64 * line));
                }
            }
            // Stage 3, four points at a time: the sums, then η.
            for q in (0..m).step_by(LANES) {
                let nq = LANES.min(m - q);
                let zero = _mm256_setzero_pd();
                // Every lane of every sum is written below (zeros for a point not summed here).
                let mut acc = [[MaybeUninit::<__m256d>::uninit(); LANES]; 7];
                let mut scratch =
                    [[MaybeUninit::<__m256d>::uninit(); 2 * kernel::SCRATCH_GROUPS]; LANES];
                let mut in_vector = [false; LANES];
                for l in 0..LANES {
                    let (p, cell) = (&pts[q + l], &cells[q + l]);
                    let n_groups = cell.n_groups as usize;
                    if l >= nq || p.route != 0 || n_groups > kernel::SCRATCH_GROUPS {
                        acc.iter_mut().for_each(|a| _ = a[l].write(zero));
                    } else {
                        let start = cell.start as usize;
                        // SAFETY: a cell's groups are `groups[start..start + n_groups]`.
                        let groups = self.groups.get_unchecked(start..start + n_groups);
                        let a = kernel::first_pass_avx2(
                            cell,
                            groups,
                            p.wr,
                            p.v,
                            p.ln_b,
                            &mut scratch[l],
                        );
                        for (k, x) in a.into_iter().enumerate() {
                            acc[k][l].write(x);
                        }
                        in_vector[l] = true;
                    }
                }
                let total = |k: usize| {
                    let a = acc[k].map(|x| x.assume_init());
                    kernel::totals4(a[0], a[1], a[2], a[3])
                };
                let s = [0, 1, 2, 3, 4, 5, 6].map(total);
                let terms = self.nicil.terms;
                let spread = if terms.ambi {
                    let mut mean = [0.0; LANES];
                    _mm256_storeu_pd(mean.as_mut_ptr(), _mm256_div_pd(s[6], s[1]));
                    let mut a = [zero; LANES];
                    for l in 0..nq {
                        if in_vector[l] {
                            let n_groups = cells[q + l].n_groups as usize;
                            let mean = _mm256_set1_pd(mean[l]);
                            a[l] = kernel::spread_pass_avx2(&scratch[l], n_groups, mean);
                        }
                    }
                    kernel::totals4(a[0], a[1], a[2], a[3])
                } else {
                    zero
                };
                let (eta, ok) = eta_of_sums4(terms, s, spread);
                for l in 0..nq {
                    let (i, p, cell) = (base + q + l, &pts[q + l], &cells[q + l]);
                    let e = match p.route {
                        0 if in_vector[l] && ok[l] => Ok(eta[l]),
                        0 => Ok(self.eta_cell(cell, p.wr, p.v, b[i], p.ln_b, None, true)),
                        1 => self.eta_off_table(rho[i], t[i], b[i]),
                        _ => self.eta(rho[i], t[i], b[i]),
                    };
                    *out.get_unchecked_mut(i) =
                        e.map_err(|error| BatchError { index: i, error })?;
                }
            }
            base += m;
        }
        Ok(())
    }
}

/// η of four points from their sums (lane l of each vector: point l; in order σ_O, σ_P, the two σ_H
/// forms with their absolute sums, Σ P s β, and S/σ_P in `spread`), the steps of [`Table::eta_cell`]
/// in vectors: the better-conditioned σ_H form, σ_H = 0 below the rounding of its parts, η_OR =
/// c²/(4π σ_O), η_HE = c² σ_H/(4π σ_⊥²), η_AD = c² σ_P (S/σ_P)/(4π σ_O σ_⊥²). A lane is valid (true)
/// where σ_O > 0 and max(σ_P, |σ_H|) lies in (1e-150, 1e150), the case in which
/// [`Table::eta_cell`] takes these same operations; elsewhere its own epilogue must run.
///
/// # Safety
/// The CPU must support AVX2 and FMA, and the caller must enable them.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn eta_of_sums4(
    terms: Terms,
    s: [std::arch::x86_64::__m256d; 7],
    spread: std::arch::x86_64::__m256d,
) -> ([Eta; LANES], [bool; LANES]) {
    use crate::constants::{C2_OVER_4PI, EPS};
    use std::arch::x86_64::*;
    let [so, sp, ha, ha_abs, hb, hb_abs, _] = s;
    let (zero, one, c) = (
        _mm256_setzero_pd(),
        _mm256_set1_pd(1.0),
        _mm256_set1_pd(C2_OVER_4PI),
    );
    let sign = _mm256_set1_pd(-0.0);
    let abs = |x: __m256d| _mm256_andnot_pd(sign, x);
    let good = _mm256_cmp_pd::<_CMP_GT_OQ>(so, zero);
    let inv_so = _mm256_div_pd(one, so);
    let ohm = if terms.ohm {
        _mm256_mul_pd(c, inv_so)
    } else {
        zero
    };
    let use_a = _mm256_cmp_pd::<_CMP_LE_OQ>(
        _mm256_mul_pd(ha_abs, abs(hb)),
        _mm256_mul_pd(hb_abs, abs(ha)),
    );
    let net = _mm256_blendv_pd(_mm256_xor_pd(hb, sign), ha, use_a);
    let parts = _mm256_blendv_pd(hb_abs, ha_abs, use_a);
    let a_net = abs(net);
    let keep = _mm256_cmp_pd::<_CMP_GE_OQ>(
        a_net,
        _mm256_mul_pd(_mm256_set1_pd(5.0 * EPS), _mm256_add_pd(parts, a_net)),
    );
    let sh = if terms.hall || terms.ambi {
        _mm256_and_pd(keep, net)
    } else {
        zero
    };
    // f64::max and max_pd agree unless |σ_H| is NaN, which then fails the range test.
    let big = _mm256_max_pd(sp, abs(sh));
    let in_range = _mm256_and_pd(
        _mm256_cmp_pd::<_CMP_GT_OQ>(big, _mm256_set1_pd(1e-150)),
        _mm256_cmp_pd::<_CMP_LT_OQ>(big, _mm256_set1_pd(1e150)),
    );
    let inv_r2 = _mm256_div_pd(
        one,
        _mm256_add_pd(_mm256_mul_pd(sp, sp), _mm256_mul_pd(sh, sh)),
    );
    let hall = if terms.hall {
        _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_NEQ_UQ>(sh, zero),
            _mm256_mul_pd(_mm256_mul_pd(c, sh), inv_r2),
        )
    } else {
        zero
    };
    let ambi = if terms.ambi {
        let x = _mm256_mul_pd(c, _mm256_mul_pd(sp, spread));
        _mm256_mul_pd(_mm256_mul_pd(x, inv_so), inv_r2)
    } else {
        zero
    };
    let lanes = |x: __m256d| {
        let mut a = [0.0; LANES];
        _mm256_storeu_pd(a.as_mut_ptr(), x);
        a
    };
    let (ohm, hall, ambi) = (lanes(ohm), lanes(hall), lanes(ambi));
    let valid = _mm256_movemask_pd(_mm256_and_pd(good, in_range));
    (
        [0, 1, 2, 3].map(|l| Eta {
            ohm: ohm[l],
            hall: hall[l],
            ambi: ambi[l],
        }),
        [0, 1, 2, 3].map(|l| valid & (1 << l) != 0),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Config, Grid, Nicil};

    /// [`eta_of_sums4`] against the single call's epilogue ([`super::super::eta_of_sums`]) on 40 000
    /// synthetic sums per choice of terms: random magnitudes over 1e-30 … 1e30 and the edge cases
    /// (σ_O = 0, < 0, NaN; a net σ_H of exactly ±0 with zero parts; σ_P or |σ_H| beyond 1e±150).
    /// Every lane it marks valid is bit-identical to the scalar η, and it marks valid exactly the lanes
    /// with σ_O > 0 and max(σ_P, |σ_H|) in (1e-150, 1e150).
    #[test]
    fn vector_epilogue_is_bit_identical_to_the_scalar_one() {
        #[cfg(target_arch = "x86_64")]
        {
            use kernel::Sums;
            use std::arch::x86_64::*;
            if !(std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma"))
            {
                return;
            }
            #[target_feature(enable = "avx2,fma")]
            unsafe fn four(terms: Terms, s: &[Sums; 4]) -> ([Eta; 4], [bool; 4]) {
                let v = |f: fn(&Sums) -> f64| {
                    let a = s.each_ref().map(f);
                    _mm256_loadu_pd(a.as_ptr())
                };
                let sums = [
                    v(|x| x.so),
                    v(|x| x.sp),
                    v(|x| x.ha),
                    v(|x| x.ha_abs),
                    v(|x| x.hb),
                    v(|x| x.hb_abs),
                    _mm256_setzero_pd(),
                ];
                eta_of_sums4(terms, sums, v(|x| x.spread))
            }
            let mut seed: u64 = 0x1234_5678_9abc_def1;
            let mut uniform = || {
                seed = seed
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                (seed >> 11) as f64 / (1u64 << 53) as f64
            };
            let mag = |lo: f64, hi: f64, u: f64| 10f64.powf(lo + (hi - lo) * u);
            let mut sums = Vec::new();
            for n in 0..40_000 {
                let (u0, u1, u2, u3, u4, u5) = (
                    uniform(),
                    uniform(),
                    uniform(),
                    uniform(),
                    uniform(),
                    uniform(),
                );
                let so = mag(-30.0, 30.0, u0);
                let sp = so * mag(-12.0, 0.0, u1);
                let (ha_abs, hb_abs) = (sp * mag(-6.0, 3.0, u2), sp * mag(-6.0, 3.0, u3));
                let (ha, hb) = (ha_abs * (2.0 * u4 - 1.0), hb_abs * (2.0 * u5 - 1.0));
                let mut s = Sums {
                    so,
                    sp,
                    ha,
                    ha_abs,
                    hb,
                    hb_abs,
                    spread: sp * mag(-8.0, 8.0, u0 * u1),
                };
                match n % 50 {
                    0 => s.so = 0.0,
                    1 => s.so = -1.0,
                    2 => s.so = f64::NAN,
                    3 => (s.ha, s.ha_abs, s.hb, s.hb_abs) = (0.0, 0.0, -0.0, 0.0),
                    4 => (s.ha, s.ha_abs, s.hb, s.hb_abs) = (-0.0, 0.0, 0.0, 0.0),
                    5 => s.sp = 1e-160,
                    6 => (s.so, s.sp) = (1e170, 1e160),
                    7 => (s.ha, s.ha_abs) = (1e155, 1e155),
                    8 => s.ha = s.ha_abs * (1.0 - 1e-16),
                    _ => {}
                }
                sums.push(s);
            }
            let (mut valid, mut n) = (0, 0);
            for (ohm, hall, ambi) in [
                (true, true, true),
                (true, false, false),
                (false, true, false),
                (false, false, true),
                (true, false, true),
            ] {
                let terms = Terms { ohm, hall, ambi };
                for q in sums.chunks_exact(4) {
                    let q: &[Sums; 4] = q.try_into().unwrap();
                    // SAFETY: the CPU has AVX2 and FMA (checked above).
                    let (eta, ok) = unsafe { four(terms, q) };
                    for l in 0..4 {
                        let e = super::super::eta_of_sums(terms, &q[l], None);
                        let s = &q[l];
                        let net = if s.ha_abs * s.hb.abs() <= s.hb_abs * s.ha.abs() {
                            s.ha
                        } else {
                            -s.hb
                        };
                        let sh_big = if hall || ambi { net.abs() } else { 0.0 };
                        let big = s.sp.max(sh_big);
                        let expect = s.so > 0.0 && big > 1e-150 && big < 1e150;
                        assert_eq!(ok[l], expect, "{s:?} {terms:?}");
                        if ok[l] {
                            let bits = |e: &Eta| [e.ohm, e.hall, e.ambi].map(f64::to_bits);
                            assert_eq!(bits(&eta[l]), bits(&e), "{s:?} {terms:?}");
                            valid += 1;
                        }
                        n += 1;
                    }
                }
            }
            eprintln!(
                "{n} sums: {valid} valid lanes, every one bit-identical to the scalar epilogue"
            );
            assert!(valid > 150_000);
        }
    }

    /// The batch against the single call, bit for bit: the bench grid's range swept on a 37 × 41
    /// lattice and 3 000 random points (fixed seed, including points off the table, at B = 0, with a
    /// subnormal B and unsorted), at one grain size, MRN and 16 sizes (cells of more than 10 groups,
    /// the scalar epilogue with heap scratch), for batch lengths that leave every
    /// remainder of a block; and the index and error of a bad input.
    #[test]
    fn batch_is_bit_identical_to_single_calls() {
        let mut s: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut uniform = || {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pts = Vec::new();
        for i in 0..37 {
            for k in 0..41 {
                let rho = 10f64.powf(-20.0 + 20.0 * i as f64 / 36.0);
                let t = 10f64.powf(1.0 + 4.0 * k as f64 / 40.0);
                pts.push((rho, t, 1e-3 * rho.sqrt().max(1e-12) * 1e6));
            }
        }
        for n in 0..3000 {
            let rho = 10f64.powf(-21.0 + 22.0 * uniform());
            let t = 10f64.powf(0.8 + 4.4 * uniform());
            let b = match n % 97 {
                0 => 0.0,
                1 => 1e-310,
                _ => 10f64.powf(-8.0 + 10.0 * uniform()),
            };
            pts.push((rho, t, b));
        }
        for na in [1, 10, 16] {
            let nicil = Nicil::new(Config {
                na,
                ..Config::default()
            })
            .unwrap();
            let table = Table::build(
                &nicil,
                Grid::covering((-20.5, 0.5), 0.5, (0.9, 5.1), 0.25).unwrap(),
            )
            .unwrap();
            let column = |f: fn(&(f64, f64, f64)) -> f64| pts.iter().map(f).collect::<Vec<f64>>();
            let (rho, t, b) = (column(|p| p.0), column(|p| p.1), column(|p| p.2));
            let single: Vec<Eta> = pts
                .iter()
                .map(|&(r, t, b)| table.eta(r, t, b).unwrap())
                .collect();
            let mut off = 0;
            for len in [1, 3, 4, 5, 7, 8, 9, 15, 17, pts.len()] {
                let len = len.min(pts.len() - off);
                let mut out = vec![Eta::default(); len];
                let r = off..off + len;
                table
                    .eta_batch(&rho[r.clone()], &t[r.clone()], &b[r.clone()], &mut out)
                    .unwrap();
                for (a, e) in out.iter().zip(&single[r]) {
                    assert_eq!(
                        [a.ohm, a.hall, a.ambi].map(f64::to_bits),
                        [e.ohm, e.hall, e.ambi].map(f64::to_bits)
                    );
                }
                off = (off + len) % pts.len();
            }
            let mut out = vec![Eta::default(); pts.len()];
            table.eta_batch(&rho, &t, &b, &mut out).unwrap();
            let same = out.iter().zip(&single).all(|(a, e)| {
                [a.ohm, a.hall, a.ambi].map(f64::to_bits)
                    == [e.ohm, e.hall, e.ambi].map(f64::to_bits)
            });
            let served = pts.iter().filter(|p| table.covers(p.0, p.1)).count();
            let wide = table.cells.iter().filter(|c| c.n_groups > 10).count();
            eprintln!(
                "na = {na}: {} points ({served} in the table; {wide} cells of > 10 groups), batch \
                 bit-identical: {same}",
                pts.len()
            );
            assert!(same && served > 3000);
            let mut bad_b = b.clone();
            bad_b[13] = -2.0;
            let e = table.eta_batch(&rho, &t, &bad_b, &mut out).unwrap_err();
            assert_eq!(e.index, 13);
            assert!(
                matches!(e.error, NicilError::InvalidInput { name: "B", value, .. } if value == -2.0)
            );
        }
    }
}
