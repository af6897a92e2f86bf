//! Checks baro-sweep CSVs written by the other languages against the Rust library.
//!
//!     cargo run --release -p nicil-capi --example compare -- [--tol 1e-12] NAME=FILE.csv ...
//!
//! For every file: the header must be `rho,T,B,eta_ohm,eta_hall,eta_ambi` and there must be one row per
//! point of the sweep. Each row's ρ, T, B must match the sweep (to `tol`, relative), and its three η must
//! match what the Rust library computes (cold start) **from that row's own ρ, T, B** to `tol` relative
//! (|a−b|/max(|a|,|b|)). Prints the largest difference per file and exits 1 if any file fails.
mod common;
use common::rel_diff;
use nicil::{Config, Nicil};

fn check(nicil: &Nicil, path: &str, tol: f64) -> Result<(f64, f64), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {path}: {e}"))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("").trim();
    if header != "rho,T,B,eta_ohm,eta_hall,eta_ambi" {
        return Err(format!("{path}: bad header `{header}`"));
    }
    let (mut worst_in, mut worst_eta) = (0.0f64, 0.0f64);
    let mut rows = 0;
    for (k, line) in lines.filter(|l| !l.trim().is_empty()).enumerate() {
        let v: Vec<f64> = line
            .split(',')
            .map(|c| c.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{path}:{}: {e} in `{line}`", k + 2))?;
        if v.len() != 6 {
            return Err(format!("{path}:{}: {} columns, expected 6", k + 2, v.len()));
        }
        if k >= common::ROWS {
            return Err(format!("{path}: more than {} rows", common::ROWS));
        }
        let (rho, t, b) = common::baro(k);
        for (got, want) in [(v[0], rho), (v[1], t), (v[2], b)] {
            worst_in = worst_in.max(rel_diff(got, want));
        }
        let mut state = nicil.new_state();
        let o = nicil
            .update(v[0], v[1], v[2], &mut state)
            .map_err(|e| format!("{path}:{}: {e}", k + 2))?;
        for (got, want) in [(v[3], o.eta.ohm), (v[4], o.eta.hall), (v[5], o.eta.ambi)] {
            if !got.is_finite() {
                return Err(format!("{path}:{}: non-finite η", k + 2));
            }
            worst_eta = worst_eta.max(rel_diff(got, want));
        }
        rows += 1;
    }
    if rows != common::ROWS {
        return Err(format!("{path}: {rows} rows, expected {}", common::ROWS));
    }
    if worst_in > tol || worst_eta > tol {
        return Err(format!(
            "{path}: max relative difference inputs {worst_in:.3e}, eta {worst_eta:.3e} > {tol:e}"
        ));
    }
    Ok((worst_in, worst_eta))
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut tol = 1e-12;
    if let Some(p) = args.iter().position(|a| a == "--tol") {
        tol = args
            .get(p + 1)
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| {
                eprintln!("--tol needs a number");
                std::process::exit(2)
            });
        args.drain(p..p + 2);
    }
    if args.is_empty() {
        eprintln!("usage: compare [--tol 1e-12] NAME=FILE.csv ...");
        std::process::exit(2);
    }
    let nicil = Nicil::new(Config::default()).expect("default config");
    let mut ok = true;
    for a in &args {
        let (name, path) = a.split_once('=').unwrap_or((a.as_str(), a.as_str()));
        match check(&nicil, path, tol) {
            Ok((i, e)) => println!(
                "{name:<8} {path}: {} rows, max rel. diff inputs {i:.3e}, eta {e:.3e}  OK",
                common::ROWS
            ),
            Err(m) => {
                println!("{name:<8} FAIL {m}");
                ok = false;
            }
        }
    }
    std::process::exit(if ok { 0 } else { 1 });
}
