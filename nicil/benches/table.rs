//! Table mode against the exact solve, ns per call on the grid (as `benches/nicil.rs`):
//! ρ = 1e-20…1 g cm⁻³ (every decade) × T = 10…1e5 K (every 0.25 dex), B = B_P(ρ), na = 1 and na = 10.
//! `table` is [`nicil::Table::eta`] at the default resolution over that range; `warm` and `cold` are
//! [`nicil::Nicil::update`], measured in the same run so that the ratios survive a loaded machine.
//! Each criterion iteration runs the whole grid (357 points).
//!
//! The grid walks 357 cells in order, whose coefficients stay in the L2 cache. `scattered` is the
//! same table (and the exact warm call) on 4096 points uniform in log ρ ∈ [−20, 0], log T ∈ [1, 5]
//! (fixed seed), each in a different part of the table, so that a call mostly misses the caches as a
//! simulation's particles in a large table would.
//!
//! `nicil_table_batch` is [`nicil::Table::eta_batch`] over the same two point sets (one call per
//! iteration over the slices), its own group: it is not the single call and is reported apart.
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nicil::{Config, Eta, Nicil, Table};
use std::hint::black_box;

#[path = "common/exact.rs"]
mod exact;
#[path = "common/grid.rs"]
mod grid;
use grid::{b_p, grid};

/// 4096 points uniform in (log ρ, log T) over the bench grid's range, from a fixed 64-bit LCG
/// (Knuth's MMIX constants), B = B_P(ρ).
fn scattered() -> Vec<(f64, f64, f64)> {
    let mut s: u64 = 0x2545_f491_4f6c_dd1d;
    let mut uniform = || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..4096)
        .map(|_| {
            let rho = 10f64.powf(-20.0 + 20.0 * uniform());
            let t = 10f64.powf(1.0 + 4.0 * uniform());
            (rho, t, b_p(rho))
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let points = grid();
    let far = scattered();
    for (label, na) in [("na1", 1usize), ("mrn10", 10)] {
        let nicil = Nicil::new(Config {
            na,
            ..Config::default()
        })
        .unwrap();
        let table = Table::build(
            &nicil,
            Table::default_grid((-20.5, 0.5), (0.9, 5.1)).unwrap(),
        )
        .unwrap();
        assert!(points.iter().all(|p| table.covers(p.0, p.1)));
        assert!(far.iter().all(|p| table.covers(p.0, p.1)));
        let mut group = c.benchmark_group("nicil_table");
        group.throughput(Throughput::Elements(points.len() as u64));
        group.sample_size(20);
        group.bench_function(BenchmarkId::new("table", label), |bch| {
            bch.iter(|| {
                for p in &points {
                    black_box(table.eta(black_box(p.0), p.1, p.2).ok());
                }
            })
        });
        exact::warm_and_cold(&mut group, "", label, &nicil, &points, false);
        group.finish();
        let mut group = c.benchmark_group("nicil_table_scattered");
        group.throughput(Throughput::Elements(far.len() as u64));
        group.sample_size(10);
        group.bench_function(BenchmarkId::new("table", label), |bch| {
            bch.iter(|| {
                for p in &far {
                    black_box(table.eta(black_box(p.0), p.1, p.2).ok());
                }
            })
        });
        let mut states: Vec<_> = far
            .iter()
            .map(|&(r, t, b)| {
                let mut s = nicil.new_state();
                let _ = nicil.update(r, t, b, &mut s);
                s
            })
            .collect();
        group.bench_function(BenchmarkId::new("warm", label), |bch| {
            bch.iter(|| {
                for (p, s) in far.iter().zip(states.iter_mut()) {
                    black_box(nicil.update(p.0, p.1, p.2, s).ok());
                }
            })
        });
        group.finish();
        let mut group = c.benchmark_group("nicil_table_batch");
        group.sample_size(20);
        for (case, pts) in [("grid", &points), ("scattered", &far)] {
            let column = |f: fn(&(f64, f64, f64)) -> f64| pts.iter().map(f).collect::<Vec<f64>>();
            let (rho, t, b) = (column(|p| p.0), column(|p| p.1), column(|p| p.2));
            let mut out = vec![Eta::default(); pts.len()];
            group.throughput(Throughput::Elements(pts.len() as u64));
            group.bench_function(BenchmarkId::new(case, label), |bch| {
                bch.iter(|| {
                    table.eta_batch(black_box(&rho), &t, &b, &mut out).unwrap();
                    black_box(&out);
                })
            });
        }
        group.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
