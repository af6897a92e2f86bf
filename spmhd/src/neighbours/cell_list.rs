//! Neighbour search: a cell list over a periodic or open box.
//!
//! Cells have side ≥ `cell_size`; a query of radius r visits exactly the cells that overlap
//! [p − r, p + r] on each axis, so every particle within r is found and small-h particles in a box
//! with large-h regions scan only their own neighbourhood. Periodic axes are handled by explicit images: a cell
//! index that runs off the grid is wrapped and the query point shifted by the box side, so no
//! minimum-image arithmetic is done per pair. This is exact as long as reach ≤ L/2 on every periodic
//! axis (checked at build), which also guarantees that no two images of one particle are both found.
//! Positions are copied in cell order as three coordinate arrays (SoA), so a query streams through
//! contiguous memory and [`CellList::collect_within`] tests eight candidates per AVX-512
//! instruction (four per AVX2 one; [`ScanPath`] names the paths, chosen at run time).
use super::domain::Domain;
use crate::error::{Result, SpmhdError};
use crate::simd::SimdPath;
use crate::vec3::Vec3;
use rayon::prelude::*;

/// Smallest slice of particles per rayon task in the build's per-particle passes.
const PAR_MIN: usize = 4096;

/// Slots after the last particle in `pos` and `idx`, so that a block of eight (AVX-512) or four
/// (AVX2) starting at any particle's slot can be loaded (its lanes past the run are masked off).
const PAD: usize = 7;

/// Runs of at least this many slots are scanned by the AVX-512 path block by block, skipping the
/// blocks whose bounding box lies beyond the radius.
const SKIP_RUN: usize = 32;

/// The candidate scan of [`CellList::collect_within`]: every path appends the same (j, r²), in the
/// same order, with the same r² bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScanPath {
    /// One slot at a time.
    Scalar,
    /// Four slots per compare, hits left-packed by a permutation table.
    Avx2,
    /// Eight slots per compare (AVX-512 F), hits left-packed by `vcompress` in registers
    /// (AVX-512 VL for the 32-bit indices) and stored whole.
    Avx512,
}

impl ScanPath {
    /// Whether this CPU runs the path.
    pub fn supported(self) -> bool {
        match self {
            ScanPath::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            ScanPath::Avx2 => is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            ScanPath::Avx512 => {
                is_x86_feature_detected!("avx512f")
                    && is_x86_feature_detected!("avx512vl")
                    && is_x86_feature_detected!("popcnt")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The fastest supported path no wider than `SPMHD_SIMD` names ([`SimdPath::chosen`]).
    /// Decided once per process.
    pub fn best() -> ScanPath {
        static BEST: std::sync::OnceLock<ScanPath> = std::sync::OnceLock::new();
        *BEST.get_or_init(|| {
            let chosen = SimdPath::chosen();
            if chosen == SimdPath::Avx512 && ScanPath::Avx512.supported() {
                ScanPath::Avx512
            } else if chosen >= SimdPath::Avx2 && ScanPath::Avx2.supported() {
                ScanPath::Avx2
            } else {
                ScanPath::Scalar
            }
        })
    }
}

/// Per-query counts of [`CellList::scan_stats`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ScanStats {
    /// (z, y) rows whose slab lies within the radius (each costs a chord √ and two floors).
    pub rows: u64,
    /// Non-empty slot ranges scanned (one per row run holding particles).
    pub runs: u64,
    /// Slots tested.
    pub slots: u64,
    /// Slots within the radius.
    pub hits: u64,
    /// Aligned blocks of eight slots touched by the runs.
    pub blocks: u64,
    /// Of those, the blocks whose bounding box (of the run's slots in it) meets the ball.
    pub blocks_near: u64,
}

impl std::ops::AddAssign for ScanStats {
    fn add_assign(&mut self, o: ScanStats) {
        self.rows += o.rows;
        self.runs += o.runs;
        self.slots += o.slots;
        self.hits += o.hits;
        self.blocks += o.blocks;
        self.blocks_near += o.blocks_near;
    }
}

/// Left-packing permutations for the AVX2 scan: row m lists, in increasing order, the 32-bit
/// lanes of the set bits of the 4-lane mask m, `w` 32-bit lanes per element (2 for f64, 1 for
/// u32), padded with lane 0.
const fn pack_table(w: usize) -> [[i32; 8]; 16] {
    let mut t = [[0i32; 8]; 16];
    let mut m = 0;
    while m < 16 {
        let (mut k, mut l) = (0, 0);
        while l < 4 {
            if (m >> l) & 1 == 1 {
                let mut c = 0;
                while c < w {
                    t[m][k * w + c] = (l * w + c) as i32;
                    c += 1;
                }
                k += 1;
            }
            l += 1;
        }
        m += 1;
    }
    t
}
static PACK_F64: [[i32; 8]; 16] = pack_table(2);
static PACK_U32: [[i32; 8]; 16] = pack_table(1);

/// A cell list built for a fixed reach.
#[derive(Clone, Debug)]
pub struct CellList {
    lo: Vec3,
    cell: Vec3,
    /// 1/cell[0], for the per-row chord trimming.
    inv_cell_x: f64,
    side: Vec3,
    n: [i64; 3],
    periodic: [bool; 3],
    start: Vec<u32>,
    /// Coordinates in cell order (slot k is particle `idx[k]`).
    pos: [Vec<f64>; 3],
    idx: Vec<u32>,
    reach: f64,
    /// The scan of [`CellList::collect_within`] ([`ScanPath::best`] at build).
    path: ScanPath,
    /// Bounding box of each aligned block of eight slots (slots ≥ n excluded), as f32 rounded
    /// outwards: low x, y, z then high x, y, z; n.div_ceil(8) + 8 entries, the last eight empty
    /// (+∞ low, −∞ high). A slot within r of q is in a block whose box's distance² from q,
    /// computed as r² is (gap per axis, then (g_x² + g_y²) + g_z²), is ≤ that slot's r²: every
    /// rounding is monotonic and each gap is ≤ |q − x| per axis.
    bbox: [Vec<f32>; 6],
    /// Runs of at least this many slots skip far blocks in the AVX-512 scan ([`SKIP_RUN`]).
    skip_run: usize,
    /// How much nearer than its cell's nominal bounds a particle may lie, per axis: 10⁻⁸ of a
    /// cell (rounding in the cell assignment), ∞ if a particle lies outside the box on a periodic
    /// axis (its cell is then clamped, not its own: the queries scan whole cubes of cells).
    margin: Vec3,
}

impl CellList {
    /// Build for queries of radius ≤ `reach` with cells of side ≥ `cell_size` (about half the
    /// typical query radius is a good choice). The number of cells is capped at 4 per particle.
    pub fn build(x: &[Vec3], domain: &Domain, reach: f64, cell_size: f64) -> Result<Self> {
        if !(reach.is_finite() && reach > 0.0) {
            return Err(crate::error::invalid(
                "neighbour reach",
                reach,
                "must be > 0",
            ));
        }
        if !(cell_size.is_finite() && cell_size > 0.0) {
            return Err(crate::error::invalid("cell size", cell_size, "must be > 0"));
        }
        let mut lo = [0.0; 3];
        let mut side = [0.0; 3];
        for d in 0..3 {
            if domain.periodic[d] {
                lo[d] = domain.lo[d];
                side[d] = domain.side(d);
                if reach > 0.5 * side[d] {
                    return Err(SpmhdError::BoxTooSmall {
                        axis: d,
                        side: side[d],
                        reach,
                    });
                }
            } else {
                let (mn, mx) = x
                    .par_iter()
                    .with_min_len(PAR_MIN)
                    .fold(
                        || (f64::INFINITY, f64::NEG_INFINITY),
                        |(a, b), p| (a.min(p[d]), b.max(p[d])),
                    )
                    .reduce(
                        || (f64::INFINITY, f64::NEG_INFINITY),
                        |(a, b), (c, e)| (a.min(c), b.max(e)),
                    );
                let (mn, mx) = if x.is_empty() { (0.0, 1.0) } else { (mn, mx) };
                lo[d] = mn;
                side[d] = (mx - mn).max(reach) * (1.0 + 1e-12);
            }
        }
        let mut n = [1i64; 3];
        let mut cell = [0.0; 3];
        let mut cs = cell_size;
        loop {
            for d in 0..3 {
                n[d] = ((side[d] / cs).floor() as i64).clamp(1, 1 << 20);
                cell[d] = side[d] / n[d] as f64;
            }
            if (n[0] * n[1] * n[2]) as usize <= 4 * x.len().max(1) {
                break;
            }
            cs *= 1.25;
        }
        let ncell = (n[0] * n[1] * n[2]) as usize;
        let cell_of = |p: &Vec3| -> usize {
            let mut c = [0i64; 3];
            for d in 0..3 {
                c[d] = (((p[d] - lo[d]) / cell[d]).floor() as i64).clamp(0, n[d] - 1);
            }
            ((c[2] * n[1] + c[1]) * n[0] + c[0]) as usize
        };
        let cells: Vec<u32> = x
            .par_iter()
            .with_min_len(PAR_MIN)
            .map(|p| cell_of(p) as u32)
            .collect();
        let mut count = vec![0u32; ncell + 1];
        for &c in &cells {
            count[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            count[c + 1] += count[c];
        }
        let start = count.clone();
        let mut fill = count;
        // PAD slots past the end, never reported: the vector scans load whole blocks.
        let len = x.len() + PAD;
        let mut pos = [vec![0.0; len], vec![0.0; len], vec![0.0; len]];
        let mut idx = vec![0u32; len];
        for (i, &c) in cells.iter().enumerate() {
            let c = c as usize;
            let k = fill[c] as usize;
            fill[c] += 1;
            for d in 0..3 {
                pos[d][k] = x[i][d];
            }
            idx[k] = i as u32;
        }
        let bbox = block_boxes(&pos, x.len());
        let mut margin = [0.0; 3];
        for d in 0..3 {
            let outside = domain.periodic[d]
                && x.par_iter()
                    .with_min_len(PAR_MIN)
                    .any(|p| p[d] < lo[d] || p[d] >= lo[d] + side[d]);
            margin[d] = if outside {
                f64::INFINITY
            } else {
                1e-8 * cell[d]
            };
        }
        Ok(CellList {
            lo,
            cell,
            inv_cell_x: 1.0 / cell[0],
            side,
            n,
            periodic: domain.periodic,
            start,
            pos,
            idx,
            reach,
            path: ScanPath::best(),
            bbox,
            skip_run: SKIP_RUN,
            margin,
        })
    }

    /// The largest query radius this list answers exactly.
    pub fn reach(&self) -> f64 {
        self.reach
    }

    /// The scan [`CellList::collect_within`] runs.
    pub fn path(&self) -> ScanPath {
        self.path
    }

    /// Force the scan of [`CellList::collect_within`] (for tests and comparisons); false, and no
    /// change, if the CPU does not run `path`.
    pub fn set_path(&mut self, path: ScanPath) -> bool {
        let ok = path.supported();
        if ok {
            self.path = path;
        }
        ok
    }

    /// Set the shortest run whose far blocks the AVX-512 scan skips (`usize::MAX`: none), for
    /// comparisons; the answers do not depend on it.
    pub fn set_skip_run(&mut self, slots: usize) {
        self.skip_run = slots.max(1);
    }

    /// The particles in slot order (cell by cell, x fastest; by index within a cell).
    pub fn slot_order(&self) -> &[u32] {
        &self.idx[..self.idx.len() - PAD]
    }

    /// What a query of `radius` at p visits: rows, non-empty runs, slots and hits.
    pub fn scan_stats(&self, p: Vec3, radius: f64) -> ScanStats {
        let r2max = radius * radius;
        let [xs, ys, zs] = &self.pos;
        let mut st = ScanStats::default();
        self.for_each_row(
            p,
            radius,
            || st.rows += 1,
            |q, s, e| {
                st.runs += 1;
                st.slots += (e - s) as u64;
                let mut b = s / 8 * 8;
                while b < e {
                    let (k0, k1) = (b.max(s), (b + 8).min(e));
                    let mut d2 = 0.0;
                    for (d, c) in [xs, ys, zs].iter().enumerate() {
                        let lo = c[k0..k1].iter().cloned().fold(f64::INFINITY, f64::min);
                        let hi = c[k0..k1].iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                        let g = (lo - q[d]).max(q[d] - hi).max(0.0);
                        d2 += g * g;
                    }
                    st.blocks += 1;
                    st.blocks_near += (d2 < r2max) as u64;
                    b += 8;
                }
                for k in s..e {
                    let dx = [q[0] - xs[k], q[1] - ys[k], q[2] - zs[k]];
                    st.hits += (dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2] < r2max) as u64;
                }
            },
        );
        st
    }

    /// Call `f(j, dx, r²)` for every particle j with |p − x_j| < radius, where dx = p − x_j (the
    /// nearest image on periodic axes). `radius` must not exceed [`CellList::reach`].
    #[inline]
    pub fn for_each_within(&self, p: Vec3, radius: f64, mut f: impl FnMut(usize, Vec3, f64)) {
        let r2max = radius * radius;
        let [xs, ys, zs] = &self.pos;
        self.for_each_cell(p, radius, |q, s, e| {
            for k in s..e {
                let dx = [q[0] - xs[k], q[1] - ys[k], q[2] - zs[k]];
                let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
                if r2 < r2max {
                    f(self.idx[k] as usize, dx, r2);
                }
            }
        });
    }

    /// Append (j, r²) of every particle j with |p − x_j| < radius to `js`, `r2s`: the pairs and
    /// order of [`CellList::for_each_within`], r² the same bits (dx = q − x_j per axis, then
    /// (dx² + dy²) + dz², no fused multiply-add), by the scan [`CellList::path`].
    #[inline]
    pub fn collect_within(&self, p: Vec3, radius: f64, js: &mut Vec<u32>, r2s: &mut Vec<f64>) {
        #[cfg(target_arch = "x86_64")]
        match self.path {
            // SAFETY: the path is supported (checked by `best` or `set_path`).
            ScanPath::Avx512 => return unsafe { self.collect_avx512(p, radius, js, r2s) },
            ScanPath::Avx2 => return unsafe { self.collect_avx2(p, radius, js, r2s) },
            ScanPath::Scalar => {}
        }
        let r2max = radius * radius;
        self.for_each_cell(p, radius, |q, s, e| self.scan(q, r2max, s..e, js, r2s));
    }

    /// The scalar pair test over slots `range` (the path without AVX2).
    #[inline(always)]
    fn scan(
        &self,
        q: Vec3,
        r2max: f64,
        range: std::ops::Range<usize>,
        js: &mut Vec<u32>,
        r2s: &mut Vec<f64>,
    ) {
        let [xs, ys, zs] = &self.pos;
        for k in range {
            let dx = [q[0] - xs[k], q[1] - ys[k], q[2] - zs[k]];
            let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
            if r2 < r2max {
                js.push(self.idx[k]);
                r2s.push(r2);
            }
        }
    }

    /// The AVX2 scan: per block of four slots r² and a compare, then the hits' (j, r²) left-packed
    /// by a permutation (table row = the compare's mask) and stored as four lanes, of which the
    /// first popcount(mask) are kept: no branch per hit. A run's last block is masked to the run
    /// (the loads past it read the next cells' slots or the padding, never reported).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    unsafe fn collect_avx2(&self, p: Vec3, radius: f64, js: &mut Vec<u32>, r2s: &mut Vec<f64>) {
        use std::arch::x86_64::*;
        let r2max = radius * radius;
        let [xs, ys, zs] = &self.pos;
        let idx = &self.idx;
        let lim = _mm256_set1_pd(r2max);
        self.for_each_cell(p, radius, |q, s, e| {
            let (qx, qy, qz) = (
                _mm256_set1_pd(q[0]),
                _mm256_set1_pd(q[1]),
                _mm256_set1_pd(q[2]),
            );
            // Room for every slot of the run plus the three lanes a last store writes past it.
            js.reserve(e - s + 3);
            r2s.reserve(e - s + 3);
            let mut w = js.len();
            debug_assert_eq!(w, r2s.len());
            let (jp, rp) = (js.as_mut_ptr(), r2s.as_mut_ptr());
            let mut k = s;
            while k < e {
                // SAFETY: k < e ≤ n, and pos, idx hold n + PAD ≥ k + 4 slots; the stores write
                // lanes w..w + 4 with w ≤ len + (k − s) < len + (e − s): within the reserve.
                unsafe {
                    let (dx, dy, dz) = (
                        _mm256_sub_pd(qx, _mm256_loadu_pd(xs.as_ptr().add(k))),
                        _mm256_sub_pd(qy, _mm256_loadu_pd(ys.as_ptr().add(k))),
                        _mm256_sub_pd(qz, _mm256_loadu_pd(zs.as_ptr().add(k))),
                    );
                    let r2 = _mm256_add_pd(
                        _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                        _mm256_mul_pd(dz, dz),
                    );
                    let mut m = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r2, lim)) as usize;
                    if e - k < 4 {
                        m &= (1 << (e - k)) - 1;
                    }
                    let pf = _mm256_loadu_si256(PACK_F64[m].as_ptr() as *const __m256i);
                    let pu = _mm256_loadu_si256(PACK_U32[m].as_ptr() as *const __m256i);
                    let r2p = _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(r2), pf));
                    let iv = _mm256_castsi128_si256(_mm_loadu_si128(
                        idx.as_ptr().add(k) as *const __m128i
                    ));
                    let ip = _mm256_castsi256_si128(_mm256_permutevar8x32_epi32(iv, pu));
                    _mm256_storeu_pd(rp.add(w), r2p);
                    _mm_storeu_si128(jp.add(w) as *mut __m128i, ip);
                    w += m.count_ones() as usize;
                }
                k += 4;
            }
            // SAFETY: lanes up to w were written above (w ≤ capacity).
            unsafe {
                js.set_len(w);
                r2s.set_len(w);
            }
        });
    }

    /// The AVX-512 scan: per block of eight slots r² (the AVX2 scan's operations) and a compare
    /// into a mask; the hits' r² and j left-packed by `vcompresspd`/`vpcompressd` in registers
    /// (the memory form is slow on Zen 4) and stored as eight lanes, of which the first
    /// popcount(mask) are kept. A run of at least [`SKIP_RUN`] slots (a crowded cell: the dense
    /// core of a collapse, where the cells are capped at 4 per particle) first tests the bounding
    /// boxes of eight aligned blocks per instruction and scans only the blocks whose box is
    /// nearer than the radius ([`CellList::bbox`]: no hit is skipped, the order is kept).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,popcnt")]
    #[inline(never)]
    unsafe fn collect_avx512(&self, p: Vec3, radius: f64, js: &mut Vec<u32>, r2s: &mut Vec<f64>) {
        use std::arch::x86_64::*;
        let r2max = radius * radius;
        let [xs, ys, zs] = &self.pos;
        let idx = &self.idx;
        let lim = _mm512_set1_pd(r2max);
        let zero = _mm512_setzero_pd();
        self.for_each_cell(p, radius, |q, s, e| {
            let (qx, qy, qz) = (
                _mm512_set1_pd(q[0]),
                _mm512_set1_pd(q[1]),
                _mm512_set1_pd(q[2]),
            );
            // Room for every slot of the run plus the eight lanes a last store may write past
            // it (blocks start at or before the run's first slot).
            js.reserve(e - s + 8);
            r2s.reserve(e - s + 8);
            let mut w = js.len();
            debug_assert_eq!(w, r2s.len());
            let (jp, rp) = (js.as_mut_ptr(), r2s.as_mut_ptr());
            // Slots k..k + 8 with lanes outside `valid` masked off.
            // SAFETY (of every call): k + 8 ≤ n + PAD, so pos and idx hold the loaded slots; the
            // stores write lanes w..w + 8 with w ≤ len + (hits so far) ≤ len + (e − s): within
            // the reserve.
            let mut block = |k: usize, valid: u8| unsafe {
                let (dx, dy, dz) = (
                    _mm512_sub_pd(qx, _mm512_loadu_pd(xs.as_ptr().add(k))),
                    _mm512_sub_pd(qy, _mm512_loadu_pd(ys.as_ptr().add(k))),
                    _mm512_sub_pd(qz, _mm512_loadu_pd(zs.as_ptr().add(k))),
                );
                let r2 = _mm512_add_pd(
                    _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)),
                    _mm512_mul_pd(dz, dz),
                );
                let m = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(valid, r2, lim);
                let iv = _mm256_loadu_si256(idx.as_ptr().add(k) as *const __m256i);
                _mm512_storeu_pd(rp.add(w), _mm512_maskz_compress_pd(m, r2));
                _mm256_storeu_si256(
                    jp.add(w) as *mut __m256i,
                    _mm256_maskz_compress_epi32(m, iv),
                );
                w += m.count_ones() as usize;
            };
            if e - s < self.skip_run {
                let mut k = s;
                while k + 8 <= e {
                    block(k, 0xff);
                    k += 8;
                }
                if k < e {
                    block(k, ((1u32 << (e - k)) - 1) as u8);
                }
            } else {
                let [lx, ly, lz, hx, hy, hz] = &self.bbox;
                let (b0, b1) = (s / 8, e.div_ceil(8));
                let mut g = b0;
                while g < b1 {
                    // SAFETY: the box arrays hold n.div_ceil(8) + 8 ≥ g + 8 entries.
                    let near = unsafe {
                        let ld = |v: &Vec<f32>| _mm512_cvtps_pd(_mm256_loadu_ps(v.as_ptr().add(g)));
                        let gap = |lo: __m512d, hi: __m512d, q: __m512d| {
                            _mm512_max_pd(
                                _mm512_max_pd(_mm512_sub_pd(lo, q), _mm512_sub_pd(q, hi)),
                                zero,
                            )
                        };
                        let (gx, gy, gz) = (
                            gap(ld(lx), ld(hx), qx),
                            gap(ld(ly), ld(hy), qy),
                            gap(ld(lz), ld(hz), qz),
                        );
                        let d2 = _mm512_add_pd(
                            _mm512_add_pd(_mm512_mul_pd(gx, gx), _mm512_mul_pd(gy, gy)),
                            _mm512_mul_pd(gz, gz),
                        );
                        _mm512_cmp_pd_mask::<_CMP_LT_OQ>(d2, lim)
                    };
                    let mut near = near as u32 & ((1u32 << (b1 - g).min(8)) - 1);
                    while near != 0 {
                        let k = (g + near.trailing_zeros() as usize) * 8;
                        near &= near - 1;
                        let lo = s.saturating_sub(k).min(8);
                        let hi = (e - k).min(8);
                        block(k, (((1u32 << hi) - 1) & !((1u32 << lo) - 1)) as u8);
                    }
                    g += 8;
                }
            }
            // SAFETY: lanes up to w were written above (w ≤ capacity).
            unsafe {
                js.set_len(w);
                r2s.set_len(w);
            }
        });
    }

    /// Call `g(q, s, e)` for the cells within `radius` of p, in (z, y, x) offset order: q = p
    /// shifted by the cells' periodic image, s..e their slots. Of the cells overlapping
    /// [p − r, p + r] on each axis, a (z, y) row is skipped if its slab is farther than r from p,
    /// and each row keeps only the x cells that overlap its chord ±√(r² − e_y² − e_z²) (e = the
    /// distance from p to the row's cell range on that axis, less [`CellList::margin`] so that
    /// rounding never drops a particle within r). Cells are numbered x fastest and their
    /// slots are consecutive, so a row's run of cells in one image is one slot range: one call
    /// per run. The skipped cells hold no particle within r, so the particles found, their order
    /// and r² are those of a scan of every overlapping cell.
    #[inline(always)]
    fn for_each_cell(&self, p: Vec3, radius: f64, g: impl FnMut(Vec3, usize, usize)) {
        self.for_each_row(p, radius, || {}, g)
    }

    /// [`CellList::for_each_cell`], calling `row()` for every (z, y) row within the radius.
    #[inline(always)]
    fn for_each_row(
        &self,
        p: Vec3,
        radius: f64,
        mut row_hook: impl FnMut(),
        mut g: impl FnMut(Vec3, usize, usize),
    ) {
        debug_assert!(radius <= self.reach * (1.0 + 1e-12));
        let r2max = radius * radius;
        let mut lo_c = [0i64; 3];
        let mut hi_c = [0i64; 3];
        for d in 0..3 {
            lo_c[d] = ((p[d] - radius - self.lo[d]) / self.cell[d]).floor() as i64;
            hi_c[d] = ((p[d] + radius - self.lo[d]) / self.cell[d]).floor() as i64;
            if !self.periodic[d] {
                lo_c[d] = lo_c[d].max(0);
                hi_c[d] = hi_c[d].min(self.n[d] - 1);
            }
        }
        // Distance from p to the cells of offset o on axis d (unwrapped frame), less the margin.
        let gap = |d: usize, o: i64| -> f64 {
            let a = self.lo[d] + o as f64 * self.cell[d];
            let b = a + self.cell[d];
            ((a - p[d]).max(p[d] - b) - self.margin[d]).max(0.0)
        };
        for oz in lo_c[2]..=hi_c[2] {
            let Some((cz, sz)) = self.axis(2, oz) else {
                continue;
            };
            let ez = gap(2, oz);
            let rem_z = r2max - ez * ez;
            if rem_z <= 0.0 {
                continue;
            }
            for oy in lo_c[1]..=hi_c[1] {
                let Some((cy, sy)) = self.axis(1, oy) else {
                    continue;
                };
                let ey = gap(1, oy);
                let rem = rem_z - ey * ey;
                if rem <= 0.0 {
                    continue;
                }
                row_hook();
                let w = rem.sqrt() + self.margin[0];
                // × 1/cell instead of ÷ cell: within a few ulp of the quotient, far inside the
                // chord's margin, so the cells kept still hold every particle within r.
                let x0 = ((p[0] - w - self.lo[0]) * self.inv_cell_x).floor() as i64;
                let x1 = ((p[0] + w - self.lo[0]) * self.inv_cell_x).floor() as i64;
                let row = (cz * self.n[1] + cy) * self.n[0];
                let (mut ox, hx) = (lo_c[0].max(x0), hi_c[0].min(x1));
                while ox <= hx {
                    let Some((cx, sx)) = self.axis(0, ox) else {
                        break;
                    };
                    // Cells cx..=cx + run of this image (up to the row's end).
                    let run = (self.n[0] - 1 - cx).min(hx - ox);
                    let s = self.start[(row + cx) as usize] as usize;
                    let e = self.start[(row + cx + run + 1) as usize] as usize;
                    if s < e {
                        g([p[0] + sx, p[1] + sy, p[2] + sz], s, e);
                    }
                    ox += run + 1;
                }
            }
        }
    }

    /// Wrapped cell index and the shift to add to the query point, or None off an open edge.
    #[inline(always)]
    fn axis(&self, d: usize, c: i64) -> Option<(i64, f64)> {
        let n = self.n[d];
        if c >= 0 && c < n {
            Some((c, 0.0))
        } else if self.periodic[d] {
            let q = c.div_euclid(n);
            Some((c - q * n, -(q as f64) * self.side[d]))
        } else {
            None
        }
    }
}

/// [`CellList::bbox`] of slots 0..n of `pos`.
fn block_boxes(pos: &[Vec<f64>; 3], n: usize) -> [Vec<f32>; 6] {
    let nb = n.div_ceil(8) + 8;
    let mut out: [Vec<f32>; 6] = std::array::from_fn(|c| {
        vec![
            if c < 3 {
                f32::INFINITY
            } else {
                f32::NEG_INFINITY
            };
            nb
        ]
    });
    let (lo, hi) = out.split_at_mut(3);
    for d in 0..3 {
        lo[d][..n.div_ceil(8)]
            .par_iter_mut()
            .zip(hi[d][..n.div_ceil(8)].par_iter_mut())
            .enumerate()
            .with_min_len(PAR_MIN / 8)
            .for_each(|(b, (l, h))| {
                let c = &pos[d][8 * b..(8 * b + 8).min(n)];
                let (mn, mx) = c
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, z), &v| {
                        (a.min(v), z.max(v))
                    });
                let (mut fl, mut fh) = (mn as f32, mx as f32);
                if fl as f64 > mn {
                    fl = fl.next_down();
                }
                if (fh as f64) < mx {
                    fh = fh.next_up();
                }
                *l = fl;
                *h = fh;
            });
    }
    out
}

impl super::NeighbourSearch for CellList {
    // dx = q − x_j per axis with q = p when no image is involved, then (dx² + dy²) + dz².
    const EXACT_R2: bool = true;
    fn build(x: &[Vec3], domain: &Domain, reach: f64, min_radius: f64) -> Result<Self> {
        CellList::build(x, domain, reach, min_radius)
    }
    fn reach(&self) -> f64 {
        self.reach
    }
    #[inline]
    fn for_each_within<F: FnMut(usize, Vec3, f64)>(&self, p: Vec3, radius: f64, f: F) {
        CellList::for_each_within(self, p, radius, f)
    }
    #[inline]
    fn collect_within(&self, p: Vec3, radius: f64, js: &mut Vec<u32>, r2s: &mut Vec<f64>) {
        CellList::collect_within(self, p, radius, js, r2s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::gravity::problems::uniform;

    /// Brute-force minimum image by rounding, an independent check of [`Domain::nearest`]'s
    /// branches (valid for any separation, not only within one box side).
    fn min_image(domain: &Domain, mut dx: Vec3) -> Vec3 {
        for d in 0..3 {
            if domain.periodic[d] {
                let l = domain.side(d);
                dx[d] -= l * (dx[d] / l).round();
            }
        }
        dx
    }

    fn compare(domain: &Domain, nsub: usize) {
        let reach = 0.23;
        compare_r(domain, reach, reach / nsub as f64, nsub);
        // Queries smaller than the build reach, cells much smaller than the query.
        compare_r(domain, 0.17, 0.03, nsub);
    }

    fn compare_r(domain: &Domain, reach: f64, cell: f64, nsub: usize) {
        let mut seed = 7;
        let x: Vec<Vec3> = (0..2000)
            .map(|_| {
                [
                    domain.lo[0] + uniform(&mut seed) * domain.side(0),
                    domain.lo[1] + uniform(&mut seed) * domain.side(1),
                    domain.lo[2] + uniform(&mut seed) * domain.side(2),
                ]
            })
            .collect();
        let cl = CellList::build(&x, domain, 0.23, cell).unwrap();
        let mut pairs = 0usize;
        for (i, &p) in x.iter().enumerate().step_by(7) {
            let mut got: Vec<(usize, f64)> = Vec::new();
            cl.for_each_within(p, reach, |j, dx, r2| {
                assert!((r2 - (dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2])).abs() < 1e-15);
                got.push((j, r2));
            });
            got.sort_by_key(|a| a.0);
            let mut want: Vec<(usize, f64)> = x
                .iter()
                .enumerate()
                .filter_map(|(j, &q)| {
                    let d = min_image(domain, crate::vec3::sub(p, q));
                    let r2 = crate::vec3::norm2(d);
                    (r2 < reach * reach).then_some((j, r2))
                })
                .collect();
            want.sort_by_key(|a| a.0);
            assert_eq!(got.len(), want.len(), "particle {i}");
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(g.0, w.0);
                assert!((g.1 - w.1).abs() < 1e-14);
            }
            pairs += got.len();
        }
        eprintln!(
            "cell list = brute force for {pairs} pairs (periodic {:?}, nsub {nsub})",
            domain.periodic
        );
    }

    #[test]
    fn periodic_matches_brute_force() {
        let d = Domain::periodic_box([-0.5, 0.0, 0.0], [0.5, 0.6, 0.47]);
        compare(&d, 1);
        compare(&d, 2);
        compare(&d, 3);
    }

    #[test]
    fn open_and_mixed_match_brute_force() {
        let mut d = Domain::periodic_box([0.0; 3], [1.0, 0.7, 0.5]);
        d.periodic = [false; 3];
        compare(&d, 2);
        d.periodic = [true, false, true];
        compare(&d, 2);
    }

    #[test]
    fn gather_over_the_active_set_is_the_brute_force_list() {
        use crate::neighbours::NeighbourSearch;
        use crate::state::ActiveSet;
        let d = Domain::periodic_box([0.0; 3], [1.0, 0.8, 0.6]);
        let mut seed = 11;
        let x: Vec<Vec3> = (0..500)
            .map(|_| {
                [
                    uniform(&mut seed),
                    0.8 * uniform(&mut seed),
                    0.6 * uniform(&mut seed),
                ]
            })
            .collect();
        let h: Vec<f64> = (0..x.len()).map(|i| 0.05 + 0.05 * (i % 3) as f64).collect();
        let cl = <CellList as NeighbourSearch>::build(&x, &d, 0.3, 0.05).unwrap();
        let list = cl.gather(&x, &h, 2.0, ActiveSet::all(x.len()).iter());
        let mut pairs = 0;
        for a in 0..x.len() {
            let mut got: Vec<u32> = list.of(a).to_vec();
            got.sort_unstable();
            let want: Vec<u32> = (0..x.len())
                .filter(|&j| {
                    j != a && {
                        let r2 = crate::vec3::norm2(min_image(&d, crate::vec3::sub(x[a], x[j])));
                        r2 < 4.0 * h[a] * h[a]
                    }
                })
                .map(|j| j as u32)
                .collect();
            assert_eq!(got, want, "particle {a}");
            pairs += got.len();
        }
        eprintln!("gather = brute force for {pairs} pairs");
        assert!(pairs > 1000, "the test must see neighbours ({pairs} pairs)");
    }

    /// `collect_within` against `for_each_within`: the same pairs in the
    /// same order with the same r² bits, on periodic, open and mixed boxes, cells from a few
    /// slots to crowded ones (the tails of the 8- and 4-wide blocks included), on every scan path.
    #[test]
    fn collect_within_is_for_each_within_bit_for_bit() {
        let mut seed = 5;
        let mut pairs = 0usize;
        for (periodic, cell) in [
            ([true; 3], 0.05),
            ([false; 3], 0.05),
            ([true, false, true], 0.12),
            ([true; 3], 0.2),
        ] {
            let mut d = Domain::periodic_box([-0.5, 0.0, 0.0], [0.5, 0.6, 0.47]);
            d.periodic = periodic;
            // Half uniform, half in a clump (crowded cells).
            let x: Vec<Vec3> = (0..3000)
                .map(|i| {
                    let u = [uniform(&mut seed), uniform(&mut seed), uniform(&mut seed)];
                    let f = if i % 2 == 0 { 1.0 } else { 0.05 };
                    [
                        d.lo[0] + (0.3 + f * (u[0] - 0.3)) * d.side(0),
                        d.lo[1] + (0.3 + f * (u[1] - 0.3)) * d.side(1),
                        d.lo[2] + (0.3 + f * (u[2] - 0.3)) * d.side(2),
                    ]
                })
                .collect();
            let built = CellList::build(&x, &d, 0.23, cell).unwrap();
            // Every scan this CPU runs (the test asserts which ran).
            // AVX-512 with far blocks skipped in every run, in long runs only, and never.
            let paths = [
                (ScanPath::Avx512, 1),
                (ScanPath::Avx512, SKIP_RUN),
                (ScanPath::Avx512, usize::MAX),
                (ScanPath::Avx2, SKIP_RUN),
                (ScanPath::Scalar, SKIP_RUN),
            ];
            for (path, skip) in paths {
                let mut cl = built.clone();
                if !cl.set_path(path) {
                    eprintln!("{path:?} not supported on this CPU: not tested");
                    continue;
                }
                assert_eq!(cl.path(), path);
                cl.set_skip_run(skip);
                for (i, &p) in x.iter().enumerate().step_by(5) {
                    let r = 0.01 + 0.22 * (i % 11) as f64 / 10.0;
                    let mut want: Vec<(u32, u64)> = Vec::new();
                    cl.for_each_within(p, r, |j, _, r2| want.push((j as u32, r2.to_bits())));
                    let (mut js, mut r2s) = (vec![7], vec![-1.0]);
                    cl.collect_within(p, r, &mut js, &mut r2s);
                    assert_eq!((js[0], r2s[0]), (7, -1.0), "appends");
                    let got: Vec<(u32, u64)> = js[1..]
                        .iter()
                        .zip(&r2s[1..])
                        .map(|(&j, &r2)| (j, r2.to_bits()))
                        .collect();
                    assert_eq!(
                        got, want,
                        "particle {i}, periodic {periodic:?}, {path:?}, skip runs ≥ {skip}"
                    );
                    pairs += got.len();
                }
            }
        }
        eprintln!("collect_within = for_each_within bit for bit: {pairs} pairs");
        assert!(pairs > 100_000, "{pairs}");
    }

    /// Every cell overlapping [p − r, p + r], cell by cell (the scan before the row runs and the
    /// chord trimming), as the reference order.
    fn cube_scan(cl: &CellList, p: Vec3, radius: f64) -> Vec<(u32, u64)> {
        let mut out = Vec::new();
        let mut lo_c = [0i64; 3];
        let mut hi_c = [0i64; 3];
        for d in 0..3 {
            lo_c[d] = ((p[d] - radius - cl.lo[d]) / cl.cell[d]).floor() as i64;
            hi_c[d] = ((p[d] + radius - cl.lo[d]) / cl.cell[d]).floor() as i64;
            if !cl.periodic[d] {
                lo_c[d] = lo_c[d].max(0);
                hi_c[d] = hi_c[d].min(cl.n[d] - 1);
            }
        }
        for oz in lo_c[2]..=hi_c[2] {
            let Some((cz, sz)) = cl.axis(2, oz) else {
                continue;
            };
            for oy in lo_c[1]..=hi_c[1] {
                let Some((cy, sy)) = cl.axis(1, oy) else {
                    continue;
                };
                for ox in lo_c[0]..=hi_c[0] {
                    let Some((cx, sx)) = cl.axis(0, ox) else {
                        continue;
                    };
                    let c = ((cz * cl.n[1] + cy) * cl.n[0] + cx) as usize;
                    let q = [p[0] + sx, p[1] + sy, p[2] + sz];
                    for k in cl.start[c] as usize..cl.start[c + 1] as usize {
                        let dx = [
                            q[0] - cl.pos[0][k],
                            q[1] - cl.pos[1][k],
                            q[2] - cl.pos[2][k],
                        ];
                        let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
                        if r2 < radius * radius {
                            out.push((cl.idx[k], r2.to_bits()));
                        }
                    }
                }
            }
        }
        out
    }

    /// The row runs with chord trimming find what the cell-by-cell cube scan finds, in its order
    /// and with its r² bits: periodic, open and mixed boxes, crowded and sparse cells, queries
    /// from near zero to the reach, and particles outside a periodic box (no trimming there).
    #[test]
    fn trimmed_rows_are_the_cube_scan_bit_for_bit() {
        let mut seed = 17;
        let mut pairs = 0usize;
        for (periodic, cell, spill) in [
            ([true; 3], 0.04, 0.0),
            ([false; 3], 0.04, 0.0),
            ([true, false, true], 0.1, 0.0),
            ([true; 3], 0.02, 0.0),
            ([true; 3], 0.04, 0.03),
        ] {
            let mut d = Domain::periodic_box([-0.5, 0.0, 0.0], [0.5, 0.6, 0.47]);
            d.periodic = periodic;
            let x: Vec<Vec3> = (0..3000)
                .map(|i| {
                    let u = [uniform(&mut seed), uniform(&mut seed), uniform(&mut seed)];
                    let f = if i % 3 == 0 { 0.03 } else { 1.0 };
                    std::array::from_fn(|k| {
                        d.lo[k] + (0.7 + f * (u[k] - 0.7)) * d.side(k) * (1.0 + spill)
                            - 0.5 * spill * d.side(k)
                    })
                })
                .collect();
            let cl = CellList::build(&x, &d, 0.23, cell).unwrap();
            if spill > 0.0 {
                assert!(cl.margin.iter().all(|m| m.is_infinite()));
            }
            for (i, &p) in x.iter().enumerate().step_by(3) {
                let r = 0.23 * ((i % 13) as f64 / 12.0).max(0.01);
                let mut got = Vec::new();
                cl.for_each_within(p, r, |j, _, r2| got.push((j as u32, r2.to_bits())));
                assert_eq!(
                    got,
                    cube_scan(&cl, p, r),
                    "particle {i}, periodic {periodic:?}"
                );
                pairs += got.len();
            }
        }
        eprintln!("trimmed rows = cube scan bit for bit: {pairs} pairs");
        assert!(pairs > 100_000, "{pairs}");
    }

    /// Every block's stored box holds its slots' coordinates (as f64) and the padding boxes are
    /// empty, with crowded and sparse cells and a last block of one slot.
    #[test]
    fn block_boxes_bound_their_slots() {
        let mut seed = 23;
        let d = Domain::periodic_box([-0.5, 0.0, 0.0], [0.5, 0.6, 0.47]);
        let x: Vec<Vec3> = (0..2001)
            .map(|i| {
                let f = if i % 2 == 0 { 1.0 } else { 0.02 };
                std::array::from_fn(|k| {
                    d.lo[k] + (0.4 + f * (uniform(&mut seed) - 0.4)) * d.side(k)
                })
            })
            .collect();
        let cl = CellList::build(&x, &d, 0.23, 0.05).unwrap();
        let n = x.len();
        let nb = n.div_ceil(8);
        assert_eq!(cl.bbox[0].len(), nb + 8);
        for b in 0..nb + 8 {
            for dd in 0..3 {
                let (lo, hi) = (cl.bbox[dd][b] as f64, cl.bbox[dd + 3][b] as f64);
                if b >= nb {
                    assert!(lo == f64::INFINITY && hi == f64::NEG_INFINITY);
                    continue;
                }
                for k in 8 * b..(8 * b + 8).min(n) {
                    let v = cl.pos[dd][k];
                    assert!(
                        lo <= v && v <= hi,
                        "block {b} axis {dd}: {v} not in [{lo}, {hi}]"
                    );
                }
            }
        }
    }

    #[test]
    fn box_too_small_is_an_error() {
        let d = Domain::periodic_box([0.0; 3], [1.0, 0.3, 1.0]);
        let e = CellList::build(&[[0.5; 3]], &d, 0.2, 0.1).unwrap_err();
        assert!(e.to_string().contains("axis 1"), "{e}");
    }
}
