//! Runs the bench grid (357 points) warm or cold in a loop, for profilers (perf, callgrind):
//!     [LEGACY=1] [DENSE=1] cargo run --release -p nicil --example grid_profile -- warm|perturbed|cold|into|list|eta NA REPS
//! `into`: warm through `update_into` with one reused `Output` (the particle-loop form).
//! `eta`: each point cold, then warm at (1.01ρ, 1.01T): η_OR, η_HE, η_AD and n_e to 17 digits, and κ_e (old/new diffs).
//! `perturbed`: warm, but each rep moves ρ and T by 1 % (alternating (ρ, T) and (1.01ρ, 1.01T)).
use nicil::{Config, Nicil};
use std::hint::black_box;

#[path = "../benches/common/grid.rs"]
mod grid;
use grid::grid;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).map_or("warm", |s| s.as_str()).to_string();
    let na: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let reps: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(100);
    let points = grid();
    let mut nicil = Nicil::new(Config {
        na,
        ..Config::default()
    })
    .unwrap();
    // LEGACY=1: the port's previous solver (for old/new comparisons).
    nicil.set_legacy_solver(std::env::var_os("LEGACY").is_some());
    // DENSE=1: every Newton step by the dense LU (the port before the structured solve).
    nicil.set_dense_solver(std::env::var_os("DENSE").is_some());
    let mut states: Vec<_> = points
        .iter()
        .map(|&(r, t, b)| {
            let mut s = nicil.new_state();
            let _ = nicil.update(r, t, b, &mut s);
            s
        })
        .collect();
    if mode == "eta" {
        for p in &points {
            let mut s = nicil.new_state();
            for f in [1.0, 1.01] {
                match nicil.update(f * p.0, f * p.1, p.2, &mut s) {
                    Ok(o) => {
                        // κ_e: the charges' total over n_e, the condition number of n_e as a sum.
                        let charges: f64 =
                            s.network.iter().map(|v| v.abs()).sum::<f64>() + s.n_e_thermal;
                        println!(
                            "{:.1e} {:.3e} {f} {:.17e} {:.17e} {:.17e} {:.17e} {:.3e}",
                            p.0,
                            p.1,
                            o.eta.ohm,
                            o.eta.hall,
                            o.eta.ambi,
                            o.n_e,
                            charges / o.n_e
                        )
                    }
                    Err(e) => println!("{:.1e} {:.3e} {f} error {e}", p.0, p.1),
                }
            }
        }
        return;
    }
    if mode == "list" {
        for p in &points {
            let mut s = nicil.new_state();
            match nicil.update(p.0, p.1, p.2, &mut s) {
                Ok(o) => println!(
                    "{:.1e} {:.3e} itry {} iters {} conv {}",
                    p.0, p.1, o.itry, o.diag.network_iterations, o.converged
                ),
                Err(e) => println!("{:.1e} {:.3e} error {e}", p.0, p.1),
            }
        }
        return;
    }
    let start = std::time::Instant::now();
    let (mut iters, mut guesses) = (0u64, 0u64);
    if mode == "into" {
        // Warm through `update_into` (a particle loop's call: the caller's `Output` reused).
        let mut o = nicil::Output::default();
        for _ in 0..reps {
            for (p, s) in points.iter().zip(states.iter_mut()) {
                if black_box(nicil.update_into(p.0, p.1, p.2, s, &mut o)).is_ok() {
                    iters += o.diag.network_iterations;
                }
            }
        }
    }
    for rep in 0..if mode == "into" { 0 } else { reps } {
        let f = if mode == "perturbed" && rep % 2 == 0 {
            1.01
        } else {
            1.0
        };
        for (p, s) in points.iter().zip(states.iter_mut()) {
            if mode == "cold" {
                s.reset();
            }
            if let Ok(o) = black_box(nicil.update(f * p.0, f * p.1, p.2, s)) {
                iters += o.diag.network_iterations;
                guesses += o.diag.fallback_guesses;
            }
        }
    }
    let n = (reps * points.len()) as f64;
    println!(
        "{mode} na={na}: {:.0} ns/call, {:.2} Newton iterations/call, {:.2} fallback guesses/call",
        start.elapsed().as_nanos() as f64 / n,
        iters as f64 / n,
        guesses as f64 / n
    );
}
