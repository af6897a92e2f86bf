//! Instruction count per call of table mode and of the exact solve, for `valgrind --tool=callgrind`
//! (wall time is meaningless on a shared machine): on the 357-point grid of `benches/table.rs`,
//! `TABLE_COST_MODE` = `table` | `warm` | `cold` | `none` runs `TABLE_COST_PASSES` passes of that call
//! after the same set-up (a table at `TABLE_COST_D` dex in ρ and T, default 0.25, and every point's
//! warm state). Instructions per call = (Ir(mode) − Ir(none))/(passes · 357):
//!
//!     for m in none table warm cold; do TABLE_COST_MODE=$m valgrind --tool=callgrind \
//!         --callgrind-out-file=/dev/null target/release/examples/table_cost 2>&1 | grep Collected; done
use nicil::{Config, Grid, Nicil, Table};
use std::hint::black_box;

#[path = "../benches/common/grid.rs"]
mod grid;
use grid::grid;

fn main() {
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let mode = env("TABLE_COST_MODE", "table");
    let passes: usize = env("TABLE_COST_PASSES", "4").parse().expect("passes");
    let d: f64 = env("TABLE_COST_D", "0.25").parse().expect("d");
    let points = grid();
    let nicil = Nicil::new(Config::default()).unwrap();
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
    for _ in 0..passes {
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
