//! ns per call on the grid: ρ = 1e-20…1 g cm⁻³ (every decade) × T = 10…1e5 K (every 0.25 dex),
//! B = B_P(ρ) (Wardle & Ng step law of the reference README), warm and cold, na = 1 and na = 10.
//! Each criterion iteration runs the whole grid (357 points); criterion's throughput line gives calls/s.
//! `dense-*` takes every Newton step with the dense LU of the whole Jacobian (the port before the
//! structured solve), measured in the same run so that old/new ratios are not skewed by the machine's
//! load. With `NICIL_BENCH_LEGACY` set, `legacy-*` adds the solver before the built-in first guess
//! (NICIL's fallback walk and growth guard, dense LU).
//! *Warm, perturbed*: as warm, but every call moves ρ and T by 1 % from the state's last point (each
//! point alternates between (ρ, T) and (1.01ρ, 1.01T)), as a particle's do between steps, so no saving
//! can come from an unchanged (ρ, T).
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nicil::{Config, Nicil};

#[path = "common/exact.rs"]
mod exact;
#[path = "common/grid.rs"]
mod grid;
use grid::grid;

fn bench(c: &mut Criterion) {
    let points = grid();
    let mut group = c.benchmark_group("nicil_update");
    group.throughput(Throughput::Elements(points.len() as u64));
    group.sample_size(20);
    let mut solvers = vec![("", false, false), ("dense-", true, false)];
    if std::env::var_os("NICIL_BENCH_LEGACY").is_some() {
        solvers.push(("legacy-", true, true));
    }
    for (label, na) in [("na1", 1usize), ("mrn10", 10)] {
        for &(tag, dense, legacy) in &solvers {
            let mut nicil = Nicil::new(Config {
                na,
                ..Config::default()
            })
            .unwrap();
            nicil.set_legacy_solver(legacy);
            nicil.set_dense_solver(dense);
            exact::warm_and_cold(&mut group, tag, label, &nicil, &points, true);
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
