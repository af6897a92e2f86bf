//! Table mode against the exact solve, ns per call on the grid (as `benches/nicil.rs`):
//! ρ = 1e-20…1 g cm⁻³ (every decade) × T = 10…1e5 K (every 0.25 dex), B = B_P(ρ), na = 1 and na = 10.
//! `table` is [`nicil::Table::eta`] at the default resolution over that range; `warm` and `cold` are
//! [`nicil::Nicil::update`], measured in the same run so that the ratios survive a loaded machine.
//! Each criterion iteration runs the whole grid (357 points).
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nicil::{Config, Nicil, Table};
use std::hint::black_box;

#[path = "common/exact.rs"]
mod exact;
#[path = "common/grid.rs"]
mod grid;
use grid::grid;

fn bench(c: &mut Criterion) {
    let points = grid();
    let mut group = c.benchmark_group("nicil_table");
    group.throughput(Throughput::Elements(points.len() as u64));
    group.sample_size(20);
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
        group.bench_function(BenchmarkId::new("table", label), |bch| {
            bch.iter(|| {
                for p in &points {
                    black_box(table.eta(black_box(p.0), p.1, p.2).ok());
                }
            })
        });
        exact::warm_and_cold(&mut group, "", label, &nicil, &points, false);
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
