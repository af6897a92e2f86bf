//! The h–ρ candidate scan on a dump: what a query visits and each scan path's time, in one
//! process.
//!
//! Usage: `cargo run --release -p spmhd --example cell_scan -- DUMP [ROUNDS]`.
//! Builds the cell list as `sph::density` does (reach 1.25 R h_max, cells of side ≥ ½ · 1.25 R
//! h_min, R = 2 for the cubic kernel) and queries every particle at the density loop's buffer
//! radius 1.05 R h (capped at the reach). Prints per query the (z, y) rows within the radius,
//! the non-empty runs, the slots tested and the hits (and the hits within R h), then per round
//! and path the seconds of all queries, paths alternated; every path's (j, r²) are checked
//! equal to the scalar path's.
use spmhd::neighbours::{CellList, ScanPath, ScanStats};
use std::time::Instant;

const R: f64 = 2.0;
const RBUF: f64 = 1.05;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).expect("usage: cell_scan DUMP [ROUNDS]");
    let rounds: usize = args.get(2).map_or(3, |s| s.parse().expect("rounds"));
    // `cells`: query in the cell list's slot order (spatial) instead of index order; `core`: the
    // quarter of the particles with the smallest h only (the dense core), in index order.
    let cell_order = args.get(3).is_some_and(|s| s == "cells");
    let core = args.get(3).is_some_and(|s| s == "core");
    let snap = spmhd::io::dump::read(std::path::Path::new(path)).expect("dump");
    let (x, h, domain) = (&snap.particles.x, &snap.particles.h, &snap.domain);
    let n = x.len();
    let hmin = h.iter().cloned().fold(f64::INFINITY, f64::min);
    let hmax = h.iter().cloned().fold(0.0, f64::max);
    let half_min = (0..3)
        .filter(|&d| domain.periodic[d])
        .map(|d| 0.5 * domain.side(d))
        .fold(f64::INFINITY, f64::min);
    let reach = (R * hmax * 1.25).min(half_min.max(R * hmax));
    let cell = 0.5 * R * hmin * 1.25;
    let t0 = Instant::now();
    let mut cl = CellList::build(x, domain, reach, cell).expect("build");
    let tb = t0.elapsed().as_secs_f64();
    println!(
        "# {n} particles, periodic {:?}, h {hmin:.3e}..{hmax:.3e}, reach {reach:.3e}, cell ≥ {cell:.3e}, build {:.2} ms, best path {:?}",
        domain.periodic,
        tb * 1e3,
        cl.path()
    );
    let radius = |a: usize| (RBUF * R * h[a]).min(reach);
    // CELL_SCAN_QUICK=1: no block statistics (for callgrind).
    let quick = std::env::var("CELL_SCAN_QUICK").is_ok_and(|v| v == "1");
    let mut st = ScanStats::default();
    let mut within = 0u64;
    for a in (0..n).filter(|_| !quick) {
        st += cl.scan_stats(x[a], radius(a));
        let st2 = cl.scan_stats(x[a], R * h[a]);
        within += st2.hits;
    }
    let q = n as f64;
    println!(
        "blocks of 8 per query {:.1}, of which near the ball {:.1}",
        st.blocks as f64 / q,
        st.blocks_near as f64 / q
    );
    // The dense half: the queries with the smallest h.
    let mut by_h: Vec<usize> = (0..n).collect();
    by_h.sort_by(|&a, &b| h[a].total_cmp(&h[b]));
    let mut sd = ScanStats::default();
    for &a in by_h[..n / 4].iter().filter(|_| !quick) {
        sd += cl.scan_stats(x[a], radius(a));
    }
    let qd = (n / 4) as f64;
    println!(
        "smallest-h quarter per query: rows {:.1}, runs {:.1}, slots {:.1}, hits {:.1}, blocks {:.1}, near {:.1}",
        sd.rows as f64 / qd,
        sd.runs as f64 / qd,
        sd.slots as f64 / qd,
        sd.hits as f64 / qd,
        sd.blocks as f64 / qd,
        sd.blocks_near as f64 / qd
    );
    println!(
        "per query: rows {:.1}, runs {:.1}, slots {:.1}, hits {:.1} (within R h {:.1}); slots per run {:.2}, hits per slot {:.3}",
        st.rows as f64 / q,
        st.runs as f64 / q,
        st.slots as f64 / q,
        st.hits as f64 / q,
        within as f64 / q,
        st.slots as f64 / st.runs.max(1) as f64,
        st.hits as f64 / st.slots.max(1) as f64
    );
    // (path, shortest run whose far blocks are skipped)
    let paths: Vec<(ScanPath, usize)> = [
        (ScanPath::Scalar, usize::MAX),
        (ScanPath::Avx2, usize::MAX),
        (ScanPath::Avx512, usize::MAX),
        (ScanPath::Avx512, 16),
        (ScanPath::Avx512, 32),
        (ScanPath::Avx512, 64),
    ]
    .into_iter()
    .filter(|p| p.0.supported())
    .collect();
    let mut best = vec![f64::INFINITY; paths.len()];
    let order: Vec<usize> = if cell_order {
        cl.slot_order().iter().map(|&i| i as usize).collect()
    } else if core {
        let mut by_h: Vec<usize> = (0..n).collect();
        by_h.sort_by(|&a, &b| h[a].total_cmp(&h[b]));
        by_h.truncate(n / 4);
        by_h.sort_unstable();
        by_h
    } else {
        (0..n).collect()
    };
    let q = order.len() as f64;
    let run = |cl: &CellList| -> (f64, Vec<u32>, Vec<u64>) {
        let (mut js, mut r2s) = (Vec::with_capacity(512), Vec::with_capacity(512));
        let (mut jall, mut rall) = (Vec::new(), Vec::new());
        let t = Instant::now();
        let mut sum = 0usize;
        for &a in &order {
            js.clear();
            r2s.clear();
            cl.collect_within(x[a], radius(a), &mut js, &mut r2s);
            sum += js.len();
            if a % 97 == 0 {
                jall.extend_from_slice(&js);
                rall.extend(r2s.iter().map(|r: &f64| r.to_bits()));
            }
        }
        let s = t.elapsed().as_secs_f64();
        assert!(quick || core || sum as u64 == st.hits);
        (s, jall, rall)
    };
    cl.set_path(ScanPath::Scalar);
    let (_, jref, rref) = run(&cl);
    for r in 0..rounds {
        let mut line = format!("round {r}:");
        for (i, &(p, skip)) in paths.iter().enumerate() {
            assert!(cl.set_path(p));
            cl.set_skip_run(skip);
            let (s, j, r2) = run(&cl);
            assert!(
                j == jref && r2 == rref,
                "{p:?} differs from the scalar scan"
            );
            line += &format!(" {p:?}/{skip} {:.1}", s * 1e9 / q);
            best[i] = best[i].min(s * 1e9 / q);
        }
        println!("{line} ns/query");
    }
    let mut line = "best:".to_string();
    for (i, &(p, skip)) in paths.iter().enumerate() {
        line += &format!(" {p:?}/{skip} {:.1}", best[i]);
    }
    println!("{line} ns/query");
}
