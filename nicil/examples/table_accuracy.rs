//! Table mode ([`nicil::Table`]) against the truth tables: for each node spacing, the worst and median
//! relative error in η_OR, η_HE, η_AD over every converged row of `v2_baro`, `v2_vsrho` and `v2_vsT`
//! (`data/reference/truth/`), the time per call of the table and of the exact cold and warm solve on
//! the same rows (measured in the same run, so their ratio is meaningful on a loaded machine), and the
//! table's build time and size. CSV to standard output:
//!
//!     cargo run --release -p nicil --example table_accuracy > table_accuracy.csv
use nicil::{Config, Grid, Nicil, Table};
use std::hint::black_box;
use std::time::Instant;

#[path = "../tests/common/truth_rows.rs"]
mod truth_rows;
use truth_rows::{read, Row};

fn time_per_call(rows: &[Row], mut f: impl FnMut(&Row)) -> f64 {
    let reps = 20;
    let start = Instant::now();
    for _ in 0..reps {
        for r in rows {
            f(r);
        }
    }
    start.elapsed().as_nanos() as f64 / (reps * rows.len()) as f64
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rows: Vec<Row> = ["v2_baro", "v2_vsrho", "v2_vsT"]
        .iter()
        .flat_map(|n| read(n))
        .collect();
    let nicil = Nicil::new(Config::default())?;
    let mut s = nicil.new_state();
    let _ = nicil.update(1e-12, 20.0, 1e-3, &mut s); // solves the built-in first guess before timing
    let cold = time_per_call(&rows, |r| {
        s.reset();
        black_box(nicil.update(r.rho, r.t, r.b, &mut s).ok());
    });
    let mut warm_states: Vec<_> = rows
        .iter()
        .map(|r| {
            let mut s = nicil.new_state();
            let _ = nicil.update(r.rho, r.t, r.b, &mut s);
            s
        })
        .collect();
    let mut k = 0;
    let warm = time_per_call(&rows, |r| {
        black_box(
            nicil
                .update(r.rho, r.t, r.b, &mut warm_states[k % rows.len()])
                .ok(),
        );
        k += 1;
    });
    println!("d_log_rho,d_log_T,hot_refine,nodes,build_s,memory_MB,toml_MB,mean_carriers,ns_per_call_table,ns_per_call_exact_cold,ns_per_call_exact_warm,max_rel_eta_ohm,max_rel_eta_hall,max_rel_eta_ambi,median_rel_eta_ambi");
    let res: Vec<(f64, f64)> = match std::env::var("TABLE_RES") {
        // TABLE_RES="0.05:0.05,0.025:0.05" picks the (d log rho, d log T) pairs.
        Ok(v) => v
            .split(',')
            .map(|p| {
                let (a, b) = p.split_once(':').expect("d_rho:d_T");
                (a.parse().unwrap(), b.parse().unwrap())
            })
            .collect(),
        Err(_) => vec![
            (0.25, 0.25),
            (0.1, 0.1),
            (0.1, 0.05),
            (0.05, 0.05),
            (0.05, 0.025),
            (0.025, 0.025),
        ],
    };
    // TABLE_HOT=N divides the T spacing above nicil::table::HOT_T by N (default HOT_REFINE).
    let hot: usize = std::env::var("TABLE_HOT")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(nicil::table::HOT_REFINE);
    for (dr, dt) in res {
        let grid = Grid::covering((-22.5, 0.5), dr, (0.5, 5.5), dt)?;
        let start = Instant::now();
        let table = Table::build_refined(&nicil, grid, hot)?;
        let build_s = start.elapsed().as_secs_f64();
        let mb = if std::env::var_os("TABLE_TOML").is_some() {
            table.to_toml()?.len() as f64 / 1e6
        } else {
            f64::NAN
        };
        let mut worst = [0.0f64; 3];
        let mut ambi = vec![];
        let outside = rows.iter().filter(|r| !table.covers(r.rho, r.t)).count();
        eprintln!(
            "{dr}:{dt}: {outside} of {} rows solved exactly (outside or unsolved corner)",
            rows.len()
        );
        for r in &rows {
            let o = table.eta(r.rho, r.t, r.b)?;
            for (q, (&x, &y)) in [o.ohm, o.hall, o.ambi].iter().zip(&r.eta).enumerate() {
                let e = (x - y).abs() / y.abs();
                // TABLE_WORST=E lists the rows off by more than E on standard error.
                if let Some(lim) = std::env::var("TABLE_WORST")
                    .ok()
                    .and_then(|v| v.parse::<f64>().ok())
                {
                    if e > lim {
                        eprintln!(
                            "d {dr}:{dt} q {q} rho {:e} T {:e} B {:e} err {e:.2e} table {x:e} truth {y:e}",
                            r.rho, r.t, r.b
                        );
                    }
                }
                worst[q] = worst[q].max(e);
                if q == 2 {
                    ambi.push(e);
                }
            }
        }
        ambi.sort_by(f64::total_cmp);
        let ns = time_per_call(&rows, |r| {
            black_box(table.eta(r.rho, r.t, r.b).ok());
        });
        println!(
            "{dr},{dt},{hot},{},{build_s:.2},{:.1},{mb:.1},{:.2},{ns:.0},{cold:.0},{warm:.0},{:.3e},{:.3e},{:.3e},{:.3e}",
            table.nodes().ln_values.len() / (2 * table.nodes().n_carriers),
            table.memory_bytes() as f64 / 1e6,
            table.mean_carriers(),
            worst[0],
            worst[1],
            worst[2],
            ambi[ambi.len() / 2]
        );
    }
    Ok(())
}
