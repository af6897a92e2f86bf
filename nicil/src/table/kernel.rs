//! The per-call arithmetic of table mode, structure of arrays: a cell's carriers in groups of
//! [`LANES`], every step a map over the lanes of a group, so that the loops compile to 256-bit vector
//! code where the CPU has AVX2 and FMA ([`sums_avx2`], intrinsics) and to the same steps one lane at
//! a time elsewhere ([`sums_portable`]); the two agree to rounding (test
//! `avx2_and_portable_sums_agree`).

use std::mem::MaybeUninit;

/// Carriers per group: one 256-bit vector of f64.
pub(super) const LANES: usize = 4;

/// A lane-wide value.
pub(super) type V = [f64; LANES];

/// Four carriers of one cell. With v ∈ [0, 1] the T coordinate, each lane's ln σ and ln g = ln(σ/h) =
/// ln(β/B) on the lower and the upper ρ row are cubics c₀ + c₁v + c₂v² + c₃v³. `w` holds c₁, c₂, c₃
/// of the lower row (rows 0–2) and of the upper (rows 3–5), `c0` the lower row's c₀ (row 0) and the
/// upper's minus that (row 1); in every row lanes 0–3 are ln σ of the four carriers, lanes 4–7 ln g,
/// so one 8-lane f32 vector holds a coefficient of both. f32: ln x to ~3e-6 absolute, so x to ~3e-6
/// relative. A padding lane holds zeros (the used-lane mask drops it from every sum).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(32))]
pub(super) struct Group {
    pub w: [[f32; 2 * LANES]; 6],
    pub c0: [[f32; 2 * LANES]; 2],
}

/// One cell of the table: its groups `groups[start..start + n_groups]`, whose lanes hold first the
/// `neg` negative carriers, then positive ones up to lane `used`, then padding.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Cell {
    pub start: u32,
    pub n_groups: u16,
    pub neg: u16,
    pub used: u16,
    /// Every corner of the cell solved (else the table does not serve it).
    pub ok: bool,
}

/// The sums of one call: σ_O = Σ σ_j, σ_P = Σ P_j, the two forms of σ_H with their absolute sums
/// (Σ s_j P_j/β_j, Σ P_j/β_j, Σ s_j P_j β_j, Σ P_j β_j) and S/σ_P = Σ P_j (s_j β_j − ū)² with
/// ū = Σ P_j s_j β_j/σ_P, where β_j = B g_j, P_j = σ_j/(1 + β_j²) and s_j the charge sign
/// (Wardle & Ng 1999, eqs. 22–24; Wurster 2016, eqs. 22–24, 27). `spread` is computed only if asked.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Sums {
    pub so: f64,
    pub sp: f64,
    pub ha: f64,
    pub ha_abs: f64,
    pub hb: f64,
    pub hb_abs: f64,
    pub spread: f64,
}

/// Groups a call evaluates with stack scratch (40 carriers: all of them for na ≤ 13; beyond, heap).
const MAX_GROUPS: usize = 10;

// Constants of exp_approx / ln_approx, shared with their AVX2 twins so both evaluate the same series.
const MAGIC: f64 = 6755399441055744.0; // 1.5 · 2⁵²
/// e^r ≈ Σ_{k≤7} r^k/k! (Taylor), coefficient k at index k, evaluated by Estrin's scheme
/// ((c₀ + c₁r) + r²(c₂ + c₃r)) + r⁴((c₄ + c₅r) + r²(c₆ + c₇r)): three levels instead of seven
/// dependent multiply-adds.
const EXP_C: [f64; 8] = [
    1.0,
    1.0,
    0.5,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5_040.0,
];
/// atanh(s)/s = Σ_{k≤6} z^k/(2k + 1) with z = s², coefficient k at index k, by Estrin's scheme
/// ((c₀ + c₁z) + z²(c₂ + c₃z)) + z⁴((c₄ + c₅z) + z²c₆).
const LN_C: [f64; 7] = [
    1.0,
    1.0 / 3.0,
    1.0 / 5.0,
    1.0 / 7.0,
    1.0 / 9.0,
    1.0 / 11.0,
    1.0 / 13.0,
];

/// Most carriers a cell can have: e⁻, the ions, n_G± of each of at most `MAX_BINS` grain bins.
const MAX_CARRIERS: usize = 1 + crate::constants::ion::COUNT + 2 * crate::config::MAX_BINS;

/// Charge signs along a line: −1 before [`MAX_CARRIERS`], +1 from it. Lane l of group k of a cell
/// with `neg` negative carriers (the lanes hold them first) reads entry MAX_CARRIERS − neg + 4k + l,
/// which is < MAX_CARRIERS exactly when 4k + l < neg: the group's signs are one unaligned load.
static SIGN_LINE: [f64; 2 * MAX_CARRIERS + LANES] = {
    let mut a = [1.0; 2 * MAX_CARRIERS + LANES];
    let mut i = 0;
    while i < MAX_CARRIERS {
        a[i] = -1.0;
        i += 1;
    }
    a
};

/// Lane masks along a line, as [`SIGN_LINE`]: all bits set before [`MAX_CARRIERS`] (a used lane:
/// entry MAX_CARRIERS − used + 4k + l for 4k + l < used), 0 from it (padding).
static USED_LINE: [u64; 2 * MAX_CARRIERS + LANES] = {
    let mut a = [0; 2 * MAX_CARRIERS + LANES];
    let mut i = 0;
    while i < MAX_CARRIERS {
        a[i] = !0;
        i += 1;
    }
    a
};

/// Where `cell`'s group 0 starts in [`SIGN_LINE`] and [`USED_LINE`] (group k at + 4k). Group k's
/// last entry is ≤ MAX_CARRIERS + 4 n_groups − 1 ≤ MAX_CARRIERS + used + 3, inside the lines.
#[inline(always)]
fn line_starts(cell: &Cell) -> (usize, usize) {
    debug_assert!((cell.used as usize) <= MAX_CARRIERS);
    (
        MAX_CARRIERS - cell.neg as usize,
        MAX_CARRIERS - cell.used as usize,
    )
}

/// e^x for the table's sums, branch-free so that a map over lanes vectorises (std's `exp` is a libm
/// call): x = k ln 2 + r with |r| ≤ ln2/2 (k by the 1.5·2⁵² rounding trick, its low bits then the
/// exponent of 2^k), e^r by its Taylor polynomial to r⁷ ([`EXP_C`]), whose remainder ≤
/// (ln2/2)⁸ e^{ln2/2}/8! ≈ 7.3e-9 relative, 400 times below the f32 coefficients' 3e-6. ln 2 in one
/// double: k ≤ 1024 times its rounding (2.3e-17) is ≤ 2.4e-14 in r. x is clamped to [−708, 709]
/// (e^−708 ≈ 3e-308 stands for 0).
#[inline(always)]
pub(super) fn exp_approx(x: f64) -> f64 {
    let x = x.clamp(-708.0, 709.0);
    let kf = x * std::f64::consts::LOG2_E + MAGIC;
    let bits = kf.to_bits();
    let k = kf - MAGIC;
    let r = x - k * std::f64::consts::LN_2;
    let c = EXP_C;
    let (r2, lin) = (r * r, |i: usize| c[i] + c[i + 1] * r);
    let r4 = r2 * r2;
    let p = (lin(0) + r2 * lin(2)) + r4 * (lin(4) + r2 * lin(6));
    // The low bits of kf hold k (two's complement): they become the exponent field of 2^k.
    p * f64::from_bits(bits.wrapping_add(1023) << 52)
}

/// ln x for the table's coordinates (std's `ln` is a libm call): x = 2^e m with m ∈ [√½, √2), ln m =
/// 2 atanh(s), s = (m − 1)/(m + 1), |s| ≤ 0.172, by its series to s¹³ ([`LN_C`]; remainder ≤ 2 s¹⁵/15
/// ≈ 4e-13 absolute). Positive normal x; anything else goes to std.
#[inline]
pub(super) fn ln_approx(x: f64) -> f64 {
    if !(f64::MIN_POSITIVE..=f64::MAX).contains(&x) {
        return x.ln();
    }
    let bits = x.to_bits();
    let mut e = ((bits >> 52) & 0x7ff) as i64 - 1023;
    let mut m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    if m > std::f64::consts::SQRT_2 {
        m *= 0.5;
        e += 1;
    }
    let s = (m - 1.0) / (m + 1.0);
    let z = s * s;
    let c = LN_C;
    let (z2, lin) = (z * z, |i: usize| c[i] + c[i + 1] * z);
    let z4 = z2 * z2;
    let p = (lin(0) + z2 * lin(2)) + z4 * (lin(4) + z2 * c[6]);
    e as f64 * std::f64::consts::LN_2 + 2.0 * s * p
}

#[inline(always)]
fn map(f: impl Fn(usize) -> f64) -> V {
    [f(0), f(1), f(2), f(3)]
}

/// ln σ and ln g of the lanes of `g` at (weight `wr` in ρ, coordinate `v` in T). The variation
/// q = v(c₁ + v(c₂ + v c₃)) of each row by Horner in f32 with fused multiply-adds, blended in f32 as
/// q_lo + wr (q_hi − q_lo); then in f64 c₀,lo + wr Δc₀ + q. The f32 steps round to ~6e-8 |q| (|q| is
/// the change of ln x across a cell, ≲ 10), far below the coefficients' own f32 storage; they are
/// the ones [`sums_avx2`] takes, so both paths agree to f64 rounding.
#[inline(always)]
pub(super) fn ln_values(g: &Group, wr: f64, v: f64) -> (V, V) {
    let (v32, wr32) = (v as f32, wr as f32);
    let w = &g.w;
    let q = |l: usize| {
        let row = |o: usize| w[o + 2][l].mul_add(v32, w[o + 1][l]).mul_add(v32, w[o][l]) * v32;
        let (lo, hi) = (row(0), row(3));
        (hi - lo).mul_add(wr32, lo) as f64
    };
    let base = |l: usize| g.c0[0][l] as f64 + wr * g.c0[1][l] as f64;
    (
        map(|l| base(l) + q(l)),
        map(|l| base(LANES + l) + q(LANES + l)),
    )
}

/// The sums of `cell` (its groups `groups`) at (`wr`, `v`) and field B > 0 (ln B = `ln_b`); S only
/// if `spread`. `scratch` holds P_j and s_j β_j between the two passes (2 per group).
#[inline(always)]
fn sums_in(
    cell: &Cell,
    groups: &[Group],
    wr: f64,
    v: f64,
    ln_b: f64,
    spread: bool,
    scratch: &mut [MaybeUninit<V>],
) -> Sums {
    let z = [0.0; LANES];
    let (mut so, mut sp, mut ha, mut ha_abs, mut hb, mut hb_abs, mut um) = (z, z, z, z, z, z, z);
    for (k, g) in groups.iter().enumerate() {
        let (ls, lg) = ln_values(g, wr, v);
        let (s0, u0) = line_starts(cell);
        let s: V = SIGN_LINE[s0 + k * LANES..s0 + (k + 1) * LANES]
            .try_into()
            .unwrap();
        let used = &USED_LINE[u0 + k * LANES..u0 + (k + 1) * LANES];
        let sigma = map(|l| f64::from_bits(exp_approx(ls[l]).to_bits() & used[l]));
        let beta = map(|l| exp_approx(lg[l] + ln_b));
        // fa = P/β = σ/(β(1 + β²)), P = fa β, fb = P β: one division.
        let fa = map(|l| sigma[l] / (beta[l] * (1.0 + beta[l] * beta[l])));
        let p = map(|l| fa[l] * beta[l]);
        let fb = map(|l| p[l] * beta[l]);
        let u = map(|l| s[l] * beta[l]);
        so = map(|l| so[l] + sigma[l]);
        sp = map(|l| sp[l] + p[l]);
        ha = map(|l| ha[l] + s[l] * fa[l]);
        ha_abs = map(|l| ha_abs[l] + fa[l]);
        hb = map(|l| hb[l] + s[l] * fb[l]);
        hb_abs = map(|l| hb_abs[l] + fb[l]);
        um = map(|l| um[l] + p[l] * u[l]);
        scratch[2 * k].write(p);
        scratch[2 * k + 1].write(u);
    }
    let total = |x: V| (x[0] + x[1]) + (x[2] + x[3]);
    let mut out = Sums {
        so: total(so),
        sp: total(sp),
        ha: total(ha),
        ha_abs: total(ha_abs),
        hb: total(hb),
        hb_abs: total(hb_abs),
        spread: 0.0,
    };
    if spread {
        let mean = total(um) / out.sp;
        let mut acc = z;
        for k in 0..groups.len() {
            // SAFETY: the first pass wrote entries 2k and 2k + 1 for every group.
            let (p, u) = unsafe {
                (
                    scratch[2 * k].assume_init(),
                    scratch[2 * k + 1].assume_init(),
                )
            };
            acc = map(|l| acc[l] + p[l] * (u[l] - mean) * (u[l] - mean));
        }
        out.spread = total(acc);
    }
    out
}

/// [`sums_in`] with its scratch on the stack (on the heap beyond [`MAX_GROUPS`]). A macro, not a
/// function taking a closure: a closure would not inherit [`sums_avx2`]'s target feature.
macro_rules! sums_with_scratch {
    ($cell:expr, $groups:expr, $wr:expr, $v:expr, $ln_b:expr, $spread:expr) => {{
        let mut stack = [MaybeUninit::<V>::uninit(); 2 * MAX_GROUPS];
        let mut heap = Vec::new();
        let scratch: &mut [MaybeUninit<V>] = if $groups.len() <= MAX_GROUPS {
            &mut stack
        } else {
            heap.resize(2 * $groups.len(), MaybeUninit::<V>::uninit());
            &mut heap
        };
        sums_in($cell, $groups, $wr, $v, $ln_b, $spread, scratch)
    }};
}

/// [`sums_in`], one lane at a time (any CPU).
pub(super) fn sums_portable(
    cell: &Cell,
    groups: &[Group],
    wr: f64,
    v: f64,
    ln_b: f64,
    spread: bool,
) -> Sums {
    sums_with_scratch!(cell, groups, wr, v, ln_b, spread)
}

/// [`sums_in`] in AVX2/FMA intrinsics, each lane-wise step one 256-bit operation (the compiler's
/// vectoriser leaves [`sums_in`]'s lane maps mostly scalar). The same steps in the same order, but
/// with fused multiply-adds, so it agrees with [`sums_portable`] to rounding, not bitwise (test
/// `avx2_and_portable_sums_agree`).
///
/// Not a `#[target_feature]` function itself (those cannot be `#[inline(always)]`, and with two
/// callers, the single call and the batch, LLVM no longer inlined it: +25 instructions per call):
/// it is inlined into its callers, which enable AVX2 and FMA, and its intrinsics with it.
///
/// # Safety
/// The CPU must support AVX2 and FMA, and the caller must be compiled with them enabled
/// (`#[target_feature(enable = "avx2,fma")]`), else the intrinsics stay calls.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn sums_avx2(
    cell: &Cell,
    groups: &[Group],
    wr: f64,
    v: f64,
    ln_b: f64,
    spread: bool,
) -> Sums {
    use std::arch::x86_64::*;
    let mut stack = [MaybeUninit::<__m256d>::uninit(); 2 * MAX_GROUPS];
    let mut heap = Vec::new();
    let scratch: &mut [MaybeUninit<__m256d>] = if groups.len() <= MAX_GROUPS {
        &mut stack
    } else {
        heap.resize(2 * groups.len(), MaybeUninit::uninit());
        &mut heap
    };
    let [so, sp, ha, ha_abs, hb, hb_abs, um] = first_pass_avx2(cell, groups, wr, v, ln_b, scratch);
    let zero = _mm256_setzero_pd();
    let lanes = |x: __m256d| {
        let mut t = [0.0; LANES];
        _mm256_storeu_pd(t.as_mut_ptr(), x);
        t
    };
    let [t_so, t_sp, t_ha, t_ha_abs] = lanes(totals4(so, sp, ha, ha_abs));
    let [t_hb, t_hb_abs, t_um, _] = lanes(totals4(hb, hb_abs, um, zero));
    let mut out = Sums {
        so: t_so,
        sp: t_sp,
        ha: t_ha,
        ha_abs: t_ha_abs,
        hb: t_hb,
        hb_abs: t_hb_abs,
        spread: 0.0,
    };
    if spread {
        let mean = _mm256_set1_pd(t_um / out.sp);
        let a = lanes(spread_pass_avx2(scratch, groups.len(), mean));
        out.spread = (a[0] + a[1]) + (a[2] + a[3]);
    }
    out
}

/// Groups a point of [`first_pass_avx2`] may have with a scratch of 2 [`MAX_GROUPS`] vectors.
#[cfg(target_arch = "x86_64")]
pub(super) const SCRATCH_GROUPS: usize = MAX_GROUPS;

/// The first pass of [`sums_avx2`] over `cell`'s groups: the lane accumulators of σ_O, σ_P, the two
/// σ_H forms with their absolute sums and Σ P s β (in that order), and P_j, s_jβ_j of group k into
/// `scratch[2k]`, `scratch[2k + 1]` (length ≥ 2 groups).
///
/// # Safety
/// As [`sums_avx2`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn first_pass_avx2(
    cell: &Cell,
    groups: &[Group],
    wr: f64,
    v: f64,
    ln_b: f64,
    scratch: &mut [MaybeUninit<std::arch::x86_64::__m256d>],
) -> [std::arch::x86_64::__m256d; 7] {
    use std::arch::x86_64::*;
    let (v8, wr8, wr4) = (
        _mm256_set1_ps(v as f32),
        _mm256_set1_ps(wr as f32),
        _mm256_set1_pd(wr),
    );
    let lnb = _mm256_set1_pd(ln_b);
    let one = _mm256_set1_pd(1.0);
    let z = _mm256_setzero_pd();
    let (s0, u0) = line_starts(cell);
    // SAFETY (the loads below): group k reads entries s0 + 4k … s0 + 4k + 3 and u0 + 4k … u0 + 4k + 3,
    // inside the lines ([`line_starts`]).
    let (sign_at, used_at) = (SIGN_LINE.as_ptr().add(s0), USED_LINE.as_ptr().add(u0));
    let (mut so, mut sp, mut ha, mut ha_abs, mut hb, mut hb_abs, mut um) = (z, z, z, z, z, z, z);
    for (k, (g, sc)) in groups.iter().zip(scratch.chunks_exact_mut(2)).enumerate() {
        // [`ln_values`]' steps: the variation q of both quantities in one 8-lane f32 vector.
        let row = |o: usize| {
            let c = |r: usize| _mm256_load_ps(g.w[o + r].as_ptr());
            let h = _mm256_fmadd_ps(c(2), v8, c(1));
            _mm256_mul_ps(_mm256_fmadd_ps(h, v8, c(0)), v8)
        };
        let (lo, hi) = (row(0), row(3));
        let q = _mm256_fmadd_ps(_mm256_sub_ps(hi, lo), wr8, lo);
        let c0 = |r: usize, h: usize| _mm256_cvtps_pd(_mm_load_ps(g.c0[r][h..].as_ptr()));
        let ls = _mm256_add_pd(
            _mm256_fmadd_pd(wr4, c0(1, 0), c0(0, 0)),
            _mm256_cvtps_pd(_mm256_castps256_ps128(q)),
        );
        let lg = _mm256_add_pd(
            _mm256_fmadd_pd(wr4, c0(1, LANES), c0(0, LANES)),
            _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(q)),
        );
        let s = _mm256_loadu_pd(sign_at.add(k * LANES));
        let is_used = _mm256_loadu_pd(used_at.add(k * LANES).cast());
        let sigma = _mm256_and_pd(exp_avx2(ls), is_used);
        let beta = exp_avx2(_mm256_add_pd(lg, lnb));
        // fa = P/β = σ/(β(1 + β²)), P = fa β, fb = P β: one division.
        let den = _mm256_mul_pd(beta, _mm256_fmadd_pd(beta, beta, one));
        let fa = _mm256_div_pd(sigma, den);
        let p = _mm256_mul_pd(fa, beta);
        let fb = _mm256_mul_pd(p, beta);
        let u = _mm256_mul_pd(s, beta);
        so = _mm256_add_pd(so, sigma);
        sp = _mm256_add_pd(sp, p);
        ha = _mm256_fmadd_pd(s, fa, ha);
        ha_abs = _mm256_add_pd(ha_abs, fa);
        hb = _mm256_fmadd_pd(s, fb, hb);
        hb_abs = _mm256_add_pd(hb_abs, fb);
        um = _mm256_fmadd_pd(p, u, um);
        sc[0].write(p);
        sc[1].write(u);
    }
    [so, sp, ha, ha_abs, hb, hb_abs, um]
}

/// The second pass of [`sums_avx2`]: the lane accumulator of Σ P_j (s_jβ_j − ū)² over the `n`
/// groups whose P_j and s_jβ_j [`first_pass_avx2`] left in `scratch`, ū in every lane of `mean`.
///
/// # Safety
/// As [`sums_avx2`]; `scratch[..2n]` written by [`first_pass_avx2`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn spread_pass_avx2(
    scratch: &[MaybeUninit<std::arch::x86_64::__m256d>],
    n: usize,
    mean: std::arch::x86_64::__m256d,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let mut acc = _mm256_setzero_pd();
    for sc in scratch[..2 * n].chunks_exact(2) {
        let (p, u) = (sc[0].assume_init(), sc[1].assume_init());
        let d = _mm256_sub_pd(u, mean);
        acc = _mm256_fmadd_pd(_mm256_mul_pd(p, d), d, acc);
    }
    acc
}

/// The lane totals (x₀ + x₁) + (x₂ + x₃) of four vectors, total of `a` in lane 0, …, `d` in lane 3
/// ([`sums_in`]'s order): hadd pairs the lanes, the 128-bit halves are then swapped and added.
///
/// # Safety
/// As [`sums_avx2`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(super) unsafe fn totals4(
    a: std::arch::x86_64::__m256d,
    b: std::arch::x86_64::__m256d,
    c: std::arch::x86_64::__m256d,
    d: std::arch::x86_64::__m256d,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let (ab, cd) = (_mm256_hadd_pd(a, b), _mm256_hadd_pd(c, d));
    let lo = _mm256_permute2f128_pd::<0x20>(ab, cd);
    let hi = _mm256_permute2f128_pd::<0x31>(ab, cd);
    _mm256_add_pd(lo, hi)
}

/// [`ln_approx`] on four lanes, each a positive normal number (FMA in the series): the exponent
/// field to a double by the 2⁵² trick (AVX2 has no i64 → f64 conversion), the same reduction to
/// m ∈ [√½, √2) and the same series.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) unsafe fn ln_avx2(x: V) -> V {
    use std::arch::x86_64::*;
    let bits = _mm256_loadu_si256(x.as_ptr().cast());
    // 2⁵² + e_biased as a double, minus (2⁵² + 1023): the unbiased exponent.
    let two52 = _mm256_set1_epi64x(0x4330_0000_0000_0000);
    let e_biased = _mm256_or_si256(_mm256_srli_epi64::<52>(bits), two52);
    let mut e = _mm256_sub_pd(
        _mm256_castsi256_pd(e_biased),
        _mm256_set1_pd(4503599627370496.0 + 1023.0),
    );
    let mantissa = _mm256_or_si256(
        _mm256_and_si256(bits, _mm256_set1_epi64x(0x000f_ffff_ffff_ffff)),
        _mm256_set1_epi64x(0x3ff0_0000_0000_0000),
    );
    let mut m = _mm256_castsi256_pd(mantissa);
    let big = _mm256_cmp_pd::<_CMP_GT_OQ>(m, _mm256_set1_pd(std::f64::consts::SQRT_2));
    m = _mm256_blendv_pd(m, _mm256_mul_pd(m, _mm256_set1_pd(0.5)), big);
    e = _mm256_add_pd(e, _mm256_and_pd(big, _mm256_set1_pd(1.0)));
    let one = _mm256_set1_pd(1.0);
    let s = _mm256_div_pd(_mm256_sub_pd(m, one), _mm256_add_pd(m, one));
    let z = _mm256_mul_pd(s, s);
    let c = |i: usize| _mm256_set1_pd(LN_C[i]);
    let lin = |i: usize| _mm256_fmadd_pd(c(i + 1), z, c(i));
    let z2 = _mm256_mul_pd(z, z);
    let z4 = _mm256_mul_pd(z2, z2);
    let p = _mm256_fmadd_pd(
        z4,
        _mm256_fmadd_pd(z2, c(6), lin(4)),
        _mm256_fmadd_pd(z2, lin(2), lin(0)),
    );
    let two_s = _mm256_add_pd(s, s);
    let l = _mm256_fmadd_pd(
        e,
        _mm256_set1_pd(std::f64::consts::LN_2),
        _mm256_mul_pd(two_s, p),
    );
    let mut out = [0.0; LANES];
    _mm256_storeu_pd(out.as_mut_ptr(), l);
    out
}

/// [`exp_approx`] on four lanes (FMA in the reduction and the series, the same Estrin tree).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn exp_avx2(x: std::arch::x86_64::__m256d) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let x = _mm256_min_pd(
        _mm256_max_pd(x, _mm256_set1_pd(-708.0)),
        _mm256_set1_pd(709.0),
    );
    let kf = _mm256_fmadd_pd(
        x,
        _mm256_set1_pd(std::f64::consts::LOG2_E),
        _mm256_set1_pd(MAGIC),
    );
    let k = _mm256_sub_pd(kf, _mm256_set1_pd(MAGIC));
    let r = _mm256_fnmadd_pd(k, _mm256_set1_pd(std::f64::consts::LN_2), x);
    let c = |i: usize| _mm256_set1_pd(EXP_C[i]);
    let lin = |i: usize| _mm256_fmadd_pd(c(i + 1), r, c(i));
    let r2 = _mm256_mul_pd(r, r);
    let r4 = _mm256_mul_pd(r2, r2);
    let p = _mm256_fmadd_pd(
        r4,
        _mm256_fmadd_pd(r2, lin(6), lin(4)),
        _mm256_fmadd_pd(r2, lin(2), lin(0)),
    );
    let bits = _mm256_slli_epi64::<52>(_mm256_add_epi64(
        _mm256_castpd_si256(kf),
        _mm256_set1_epi64x(1023),
    ));
    _mm256_mul_pd(p, _mm256_castsi256_pd(bits))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table's own exp and ln against std over their ranges: exp to 1e-8 relative (series
    /// remainder ≤ 7.3e-9 plus rounding), ln to 1e-12 absolute (remainder 4e-13 plus rounding).
    #[test]
    fn exp_and_ln_approximations_match_std() {
        let (mut we, mut wl) = (0.0f64, 0.0f64);
        let mut x = -700.0;
        while x < 700.0 {
            we = we.max((exp_approx(x) / x.exp() - 1.0).abs());
            x += 0.0137;
        }
        let mut l = -300.0;
        while l < 300.0 {
            let v = 10f64.powf(l);
            wl = wl.max((ln_approx(v) - v.ln()).abs());
            l += 0.00731;
        }
        eprintln!("exp_approx worst relative {we:.2e} (bound 1e-8); ln_approx worst absolute {wl:.2e} (bound 1e-12)");
        assert!(we < 1e-8 && wl < 1e-12);
        assert_eq!(exp_approx(-1e9), exp_approx(-708.0));
        assert!(ln_approx(0.0) == f64::NEG_INFINITY && ln_approx(-1.0).is_nan());
    }

    /// The four-lane ln against the scalar one it vectorises, over 1e-300 … 1e300: the same series
    /// and reduction with FMA, so within 1e-15 absolute plus 4 ε relative.
    #[test]
    fn ln_avx2_matches_ln_approx() {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            let mut worst = 0.0f64;
            let mut l = -300.0;
            while l < 300.0 {
                let x = [10f64.powf(l), 10f64.powf(l + 0.1), 1.0, 10f64.powf(-l)];
                // SAFETY: the CPU has AVX2 and FMA (checked above).
                let v = unsafe { ln_avx2(x) };
                for (a, &xi) in v.iter().zip(&x) {
                    let s = ln_approx(xi);
                    worst = worst.max((a - s).abs() / (1e-15 + 4.0 * f64::EPSILON * s.abs()));
                }
                l += 0.0731;
            }
            eprintln!("ln_avx2 vs ln_approx: worst difference {worst:.2} of the bound");
            assert!(worst <= 1.0);
        }
    }

    /// The sums of one group against the formulas written out per carrier in f64 with std's exp:
    /// within 1e-7 relative (exp_approx's 7.3e-9 per factor; a term of S holds σ once and β up to
    /// four times, so ≤ 5 × 7.3e-9 plus roundings; the sums here are of positive terms or of terms of
    /// one sign, so nothing cancels).
    #[test]
    fn sums_match_the_formulas() {
        let mut g = Group::default();
        // Three carriers: one negative (lane 0), two positive; lane 3 padding. Constant in v, with a
        // slope in ρ so that the blend matters.
        let ls = [(-2.0, -1.0), (-5.0, -4.5), (-9.0, -8.0)];
        let lgs = [(3.0, 2.5), (-1.0, -1.2), (-6.0, -5.0)];
        for l in 0..3 {
            g.c0[0][l] = ls[l].0;
            g.c0[1][l] = ls[l].1 - ls[l].0;
            g.c0[0][LANES + l] = lgs[l].0;
            g.c0[1][LANES + l] = lgs[l].1 - lgs[l].0;
        }
        let cell = Cell {
            start: 0,
            n_groups: 1,
            neg: 1,
            used: 3,
            ok: true,
        };
        let (wr, b) = (0.3, 2.0f64);
        let s = sums_portable(&cell, &[g], wr, 0.7, b.ln(), true);
        let (mut so, mut sp, mut hb, mut um) = (0.0, 0.0, 0.0, 0.0);
        let mut terms = vec![];
        for l in 0..3 {
            let sg = if l == 0 { -1.0 } else { 1.0 };
            let sigma = ((1.0 - wr) * ls[l].0 as f64 + wr * ls[l].1 as f64).exp();
            let beta = b * ((1.0 - wr) * lgs[l].0 as f64 + wr * lgs[l].1 as f64).exp();
            let p = sigma / (1.0 + beta * beta);
            so += sigma;
            sp += p;
            hb += p * beta;
            um += p * sg * beta;
            terms.push((p, sg * beta));
        }
        let mean = um / sp;
        let spread: f64 = terms.iter().map(|&(p, u)| p * (u - mean).powi(2)).sum();
        let rel = |a: f64, b: f64| ((a - b) / b).abs();
        let worst = rel(s.so, so)
            .max(rel(s.sp, sp))
            .max(rel(s.hb_abs, hb))
            .max(rel(s.spread, spread));
        eprintln!("sums against the formulas: worst relative {worst:.2e} (bound 1e-7)");
        assert!(worst < 1e-7);
    }
}
