//! Error against run time for the network solve: for each Newton tolerance `NRtol`, with and without
//! the port's polishing step, the worst relative error against the original's tight tables
//! (`v2_baro_tight`, cold starts) and the mean time per call. Writes CSV to standard output:
//!
//!     cargo run --release -p nicil --example accuracy_cost > tradeoff.csv
use nicil::{Config, Nicil};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/reference/v2_baro_tight.csv"
    );
    let mut rdr = csv::Reader::from_path(path)?;
    let head: Vec<String> = rdr.headers()?.iter().map(str::to_string).collect();
    let col = |name: &str| head.iter().position(|h| h == name).expect(name);
    let (ie, ia, ip, ine) = (col("eta_ohm"), col("eta_ambi"), col("sigma_P"), col("n_e"));
    let rows: Vec<Vec<f64>> = rdr
        .records()
        .map(|r| r.unwrap().iter().map(|v| v.parse().unwrap()).collect())
        .collect();
    // The port's own tightest solve is the second reference: it isolates the solver's error from the
    // rounding limits of the original's tables.
    let tight = Nicil::new(Config {
        nr_tol: 1e-14,
        ..Config::default()
    })?;
    let best: Vec<nicil::Output> = rows
        .iter()
        .map(|r| tight.update(r[0], r[1], r[2], &mut tight.new_state()))
        .collect::<Result<_, _>>()?;
    println!("NRtol,polish,ns_per_call_cold,max_rel_err_eta_ohm,max_rel_err_sigma_P,max_rel_err_n_e,max_rel_err_eta_ambi,self_err_eta_ohm,self_err_eta_hall,self_err_eta_ambi");
    for tol in [1e-1, 1e-2, 1e-4, 1e-6, 1e-8, 1e-10, 1e-12, 1e-14] {
        for polish in [false, true] {
            let nicil = Nicil::new(Config {
                nr_tol: tol,
                polish,
                ..Config::default()
            })?;
            let mut state = nicil.new_state();
            let reps = 5;
            let start = Instant::now();
            let mut outs = Vec::with_capacity(rows.len());
            for _ in 0..reps {
                outs.clear();
                for r in &rows {
                    state.reset();
                    outs.push(nicil.update(r[0], r[1], r[2], &mut state)?);
                }
            }
            let ns = start.elapsed().as_secs_f64() * 1e9 / (reps * rows.len()) as f64;
            let rel = |a: f64, b: f64| {
                if a == b {
                    0.0
                } else {
                    (a - b).abs() / a.abs().max(b.abs())
                }
            };
            let (mut e_o, mut e_p, mut e_n, mut e_a) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
            let (mut s_o, mut s_h, mut s_a) = (0.0f64, 0.0f64, 0.0f64);
            for (o, b) in outs.iter().zip(&best) {
                s_o = s_o.max(rel(o.eta.ohm, b.eta.ohm));
                s_h = s_h.max(rel(o.eta.hall, b.eta.hall));
                s_a = s_a.max(rel(o.eta.ambi, b.eta.ambi));
            }
            for (r, o) in rows.iter().zip(&outs) {
                e_o = e_o.max(rel(o.eta.ohm, r[ie]));
                e_p = e_p.max(rel(o.sigma_p, r[ip]));
                if r[0] < 1e-3 {
                    e_n = e_n.max(rel(o.n_e, r[ine]));
                }
                e_a = e_a.max(rel(o.eta.ambi, r[ia]));
            }
            println!("{tol:e},{polish},{ns:.0},{e_o:.3e},{e_p:.3e},{e_n:.3e},{e_a:.3e},{s_o:.3e},{s_h:.3e},{s_a:.3e}");
        }
    }
    Ok(())
}
