//! Old against new solver on the bench grid (357 points), interleaved: each repetition times one pass
//! of the grid with each solver, in alternating order, so that the machine's load drifts over both
//! alike; the median of the per-repetition ratios is the figure to quote.
//!     cargo run --release -p nicil --example solver_ab -- [REPS]
//! Solvers: `structured` (the default) and `dense` (`Nicil::set_dense_solver`: every Newton step by
//! the dense LU, as before the structured solve). Cases: warm/cold × na = 1 / MRN na = 10.
use nicil::{Config, Ionisation, Nicil};
use std::hint::black_box;
use std::time::Instant;

#[path = "../benches/common/grid.rs"]
mod grid;
use grid::grid;

struct Case {
    nicil: Nicil,
    warm: Vec<Ionisation>,
    cold: Ionisation,
}

impl Case {
    fn new(na: usize, dense: bool, points: &[(f64, f64, f64)]) -> Case {
        let mut nicil = Nicil::new(Config {
            na,
            ..Config::default()
        })
        .unwrap();
        nicil.set_dense_solver(dense);
        let warm = points
            .iter()
            .map(|&(r, t, b)| {
                let mut s = nicil.new_state();
                let _ = nicil.update(r, t, b, &mut s);
                s
            })
            .collect();
        let cold = nicil.new_state();
        Case { nicil, warm, cold }
    }

    /// Seconds for one pass of the grid.
    fn pass(&mut self, points: &[(f64, f64, f64)], warm: bool) -> f64 {
        let start = Instant::now();
        if warm {
            for (p, s) in points.iter().zip(self.warm.iter_mut()) {
                black_box(self.nicil.update(p.0, p.1, p.2, s).ok());
            }
        } else {
            for p in points {
                self.cold.reset();
                black_box(self.nicil.update(p.0, p.1, p.2, &mut self.cold).ok());
            }
        }
        start.elapsed().as_secs_f64()
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn quartiles(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 4], v[3 * v.len() / 4])
}

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let points = grid();
    let np = points.len() as f64;
    println!("case,reps,structured_ns_per_call,dense_ns_per_call,ratio_median,ratio_q1,ratio_q3");
    for (label, na) in [("na1", 1usize), ("mrn10", 10)] {
        let mut new = Case::new(na, false, &points);
        let mut old = Case::new(na, true, &points);
        for warm in [true, false] {
            // Cold MRN passes are ~100x slower: fewer repetitions.
            let n = if warm || na == 1 { reps } else { reps / 10 }.max(5);
            let (mut tn, mut to, mut ratio) = (vec![], vec![], vec![]);
            for rep in 0..n {
                let (a, b) = if rep % 2 == 0 {
                    let a = new.pass(&points, warm);
                    (a, old.pass(&points, warm))
                } else {
                    let b = old.pass(&points, warm);
                    (new.pass(&points, warm), b)
                };
                tn.push(a);
                to.push(b);
                ratio.push(a / b);
            }
            let (q1, q3) = quartiles(&mut ratio);
            println!(
                "{}-{label},{n},{:.0},{:.0},{:.3},{:.3},{:.3}",
                if warm { "warm" } else { "cold" },
                median(&mut tn) / np * 1e9,
                median(&mut to) / np * 1e9,
                median(&mut ratio),
                q1,
                q3
            );
        }
    }
}
