//! The exact solve's bench cases on a grid, shared (`#[path]`-included) by `benches/nicil.rs` and
//! `benches/table.rs`, which time them in the same run as their own cases so that ratios survive a
//! loaded machine: *warm* (each point from its own converged state, as a particle between steps; the
//! first call, outside the timing, also solves the built-in first guess), optionally *warm-perturbed*
//! (every call moves ρ and T by 1 % from the state's last point, alternating between (ρ, T) and
//! (1.01ρ, 1.01T)), and *cold* (state reset before every call).
use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, BenchmarkId};
use nicil::{Ionisation, Nicil};
use std::hint::black_box;

pub fn warm_and_cold(
    group: &mut BenchmarkGroup<'_, WallTime>,
    tag: &str,
    label: &str,
    nicil: &Nicil,
    points: &[(f64, f64, f64)],
    perturbed: bool,
) {
    let mut states: Vec<Ionisation> = points
        .iter()
        .map(|&(r, t, b)| {
            let mut s = nicil.new_state();
            let _ = nicil.update(r, t, b, &mut s);
            s
        })
        .collect();
    group.bench_function(BenchmarkId::new(format!("{tag}warm"), label), |bch| {
        bch.iter(|| {
            for (p, s) in points.iter().zip(states.iter_mut()) {
                black_box(nicil.update(p.0, p.1, p.2, s).ok());
            }
        })
    });
    if perturbed {
        let mut up = false;
        group.bench_function(
            BenchmarkId::new(format!("{tag}warm-perturbed"), label),
            |bch| {
                bch.iter(|| {
                    up = !up;
                    let f = if up { 1.01 } else { 1.0 };
                    for (p, s) in points.iter().zip(states.iter_mut()) {
                        black_box(nicil.update(f * p.0, f * p.1, p.2, s).ok());
                    }
                })
            },
        );
    }
    let mut s = nicil.new_state();
    group.bench_function(BenchmarkId::new(format!("{tag}cold"), label), |bch| {
        bch.iter(|| {
            for p in points {
                s.reset();
                black_box(nicil.update(p.0, p.1, p.2, &mut s).ok());
            }
        })
    });
}
