//! Instruction count per call of table mode and of the exact solve, for `valgrind --tool=callgrind`
//! (wall time is meaningless on a shared machine): on the 357-point grid of `benches/table.rs`,
//! `TABLE_COST_MODE` = `table` | `batch` | `warm` | `cold` | `none` runs `TABLE_COST_PASSES` passes
//! of that call (`batch`: one [`Table::eta_batch`] over the 357 points per pass) after the same
//! set-up (a table at `TABLE_COST_D` dex in ρ and T, default 0.25, `TABLE_COST_NA` grain sizes,
//! default 1, and every point's warm state). Instructions per call = (Ir(mode) − Ir(none))/(passes ·
//! 357), or (Ir(44 passes) − Ir(4 passes))/(40 · 357) to drop the first pass's one-time costs:
//!
//!     for m in none table warm cold; do TABLE_COST_MODE=$m valgrind --tool=callgrind \
//!         --callgrind-out-file=/dev/null target/release/examples/table_cost 2>&1 | grep Collected; done
use nicil::{Config, Eta, Grid, Nicil, Table};
use std::hint::black_box;

#[path = "../benches/common/grid.rs"]
mod grid;
use grid::grid;

fn main() {
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let mode = env("TABLE_COST_MODE", "table");
    let passes: usize = env("TABLE_COST_PASSES", "4").parse().expect("passes");
    let d: f64 = env("TABLE_COST_D", "0.25").parse().expect("d");
    let na: usize = env("TABLE_COST_NA", "1").parse().expect("na");
    let points = grid();
    let nicil = Nicil::new(Config {
        na,
        ..Config::default()
    })
    .unwrap();
    let grid = Grid::covering((-20.5, 0.5), d, (0.9, 5.1), d).unwrap();
    let table = Table::build(&nicil, grid).unwrap();
    let mut states: Vec<_> = points
        .iter()
        .map(|&(r, t, b)| {
            let mut s = nicil.new_state();
            let _ = nicil.update(r, t, b, &mut s);
            s
        })
        .collect();
    let mut cold = nicil.new_state();
    let mut acc = 0.0;
    let column = |f: fn(&(f64, f64, f64)) -> f64| points.iter().map(f).collect::<Vec<f64>>();
    let (rho, t, b) = (column(|p| p.0), column(|p| p.1), column(|p| p.2));
    let mut out = vec![Eta::default(); points.len()];
    for _ in 0..passes {
        if mode == "batch" {
            table.eta_batch(black_box(&rho), &t, &b, &mut out).unwrap();
            acc += black_box(&out).iter().map(|e| e.ohm).sum::<f64>();
            continue;
        }
        for (p, s) in points.iter().zip(states.iter_mut()) {
            acc += match mode.as_str() {
                "table" => black_box(table.eta(black_box(p.0), p.1, p.2)).unwrap().ohm,
                "warm" => {
                    black_box(nicil.update(black_box(p.0), p.1, p.2, s))
                        .unwrap()
                        .eta
                        .ohm
                }
                "cold" => {
                    cold.reset();
                    black_box(nicil.update(black_box(p.0), p.1, p.2, &mut cold))
                        .unwrap()
                        .eta
                        .ohm
                }
                _ => 0.0,
            };
        }
    }
    println!(
        "{mode} {acc:e} table memory {:.1} MB",
        table.memory_bytes() as f64 / 1e6
    );
}
