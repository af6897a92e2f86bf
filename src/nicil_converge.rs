//! `nimhd converge --nicil`: nicil's error against cost in one CSV and one figure. Every converged
//! (`quad`) row of the truth tables `v2_baro`, `v2_vsrho` and `v2_vsT` (`data/reference/truth/`) is
//! evaluated by the exact solve at several NRtol, with and without the polishing step, cold and warm
//! (each row from its own converged state, as a particle between steps), and by `nicil::Table` at
//! several resolutions. Per setting: ns per call (all settings timed in the same run, so ratios hold
//! on a loaded machine), the worst relative error in η_OR, η_HE and η_AD against the truth and the
//! median in η_AD; for tables also nodes, memory and build time.
use crate::figure::{self, Drawing};
use anyhow::Context;
use nicil::{Config, Eta, Grid, Nicil, Table};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::hint::black_box;
use std::io::Write as _;
use std::path::Path;
use std::time::Instant;

#[derive(Clone)]
struct Row {
    rho: f64,
    t: f64,
    b: f64,
    eta: [f64; 3],
}

fn read(name: &str) -> anyhow::Result<Vec<Row>> {
    let path = format!(
        "{}/data/reference/truth/{name}_truth.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut rdr = csv::Reader::from_path(&path).with_context(|| format!("reading {path}"))?;
    let head: Vec<String> = rdr.headers()?.iter().map(String::from).collect();
    let col = |n: &str| {
        head.iter()
            .position(|h| h == n)
            .with_context(|| format!("{path}: no column {n}"))
    };
    let (ir, it, ib, io, ih, ia, is) = (
        col("rho_cgs")?,
        col("T_K")?,
        col("B_G")?,
        col("eta_ohm")?,
        col("eta_hall")?,
        col("eta_ambi")?,
        col("truth_source")?,
    );
    let mut rows = vec![];
    for r in rdr.records() {
        let r = r?;
        if r[is].trim() != "quad" {
            continue;
        }
        let v = |i: usize| {
            r[i].trim()
                .parse::<f64>()
                .with_context(|| format!("{path}: {}", &r[i]))
        };
        rows.push(Row {
            rho: v(ir)?,
            t: v(it)?,
            b: v(ib)?,
            eta: [v(io)?, v(ih)?, v(ia)?],
        });
    }
    Ok(rows)
}

/// Worst relative error of each η and the median of η_AD.
fn errors(rows: &[Row], got: &[Eta]) -> ([f64; 3], f64) {
    let mut worst = [0.0f64; 3];
    let mut ambi = vec![];
    for (r, e) in rows.iter().zip(got) {
        for (q, (x, y)) in [e.ohm, e.hall, e.ambi].into_iter().zip(r.eta).enumerate() {
            let err = (x - y).abs() / y.abs();
            worst[q] = worst[q].max(err);
            if q == 2 {
                ambi.push(err);
            }
        }
    }
    ambi.sort_by(f64::total_cmp);
    (worst, ambi[ambi.len() / 2])
}

/// ns per call of `f` over the rows, `reps` passes.
fn time_per_call(rows: &[Row], reps: usize, mut f: impl FnMut(usize, &Row)) -> f64 {
    let start = Instant::now();
    for _ in 0..reps {
        for (i, r) in rows.iter().enumerate() {
            f(i, r);
        }
    }
    start.elapsed().as_nanos() as f64 / (reps * rows.len()) as f64
}

/// One measured setting.
struct Point {
    series: String,
    label: String,
    ns: f64,
    worst: f64,
}

pub fn run(out: &Path, fig: &Path) -> anyhow::Result<()> {
    figure::is_svg(fig)?;
    let rows: Vec<Row> = ["v2_baro", "v2_vsrho", "v2_vsT"]
        .iter()
        .map(|n| read(n))
        .collect::<anyhow::Result<Vec<_>>>()?
        .concat();
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).ok();
    }
    let mut csv =
        std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    writeln!(csv, "method,start,nr_tol,polish,d_log_rho,d_log_T,nodes,memory_MB,build_s,ns_per_call,max_rel_eta_ohm,max_rel_eta_hall,max_rel_eta_ambi,median_rel_eta_ambi")?;
    let mut points = vec![];
    let mut line = |csv: &mut std::fs::File,
                    p: Point,
                    fields: String,
                    worst: [f64; 3],
                    median: f64|
     -> anyhow::Result<()> {
        writeln!(
            csv,
            "{fields},{:.0},{:.3e},{:.3e},{:.3e},{:.3e}",
            p.ns, worst[0], worst[1], worst[2], median
        )?;
        println!(
            "{fields:<48} {:>8.0} ns  worst {:.2e} {:.2e} {:.2e}",
            p.ns, worst[0], worst[1], worst[2]
        );
        points.push(p);
        Ok(())
    };
    for polish in [true, false] {
        for nr_tol in [1e-2, 1e-4, 1e-6, 1e-8, 1e-12] {
            let nicil = Nicil::new(Config {
                nr_tol,
                polish,
                ..Config::default()
            })?;
            let mut s = nicil.new_state();
            let _ = nicil.update(1e-12, 20.0, 1e-3, &mut s); // the built-in first guess, untimed
            let mut got = vec![Eta::default(); rows.len()];
            let cold = time_per_call(&rows, 3, |i, r| {
                s.reset();
                got[i] = black_box(nicil.eta(r.rho, r.t, r.b, &mut s).unwrap_or_default());
            });
            let (w, m) = errors(&rows, &got);
            let p = |start: &str, ns: f64, w: [f64; 3]| Point {
                series: format!("exact {start}{}", if polish { "" } else { ", no polish" }),
                label: format!("{nr_tol:e}"),
                ns,
                worst: w.iter().cloned().fold(0.0, f64::max),
            };
            line(
                &mut csv,
                p("cold", cold, w),
                format!("exact,cold,{nr_tol:e},{polish},,,,,"),
                w,
                m,
            )?;
            let mut states: Vec<_> = rows
                .iter()
                .map(|r| {
                    let mut s = nicil.new_state();
                    let _ = nicil.update(r.rho, r.t, r.b, &mut s);
                    s
                })
                .collect();
            let warm = time_per_call(&rows, 10, |i, r| {
                got[i] = black_box(
                    nicil
                        .eta(r.rho, r.t, r.b, &mut states[i])
                        .unwrap_or_default(),
                );
            });
            let (w, m) = errors(&rows, &got);
            line(
                &mut csv,
                p("warm", warm, w),
                format!("exact,warm,{nr_tol:e},{polish},,,,,"),
                w,
                m,
            )?;
        }
    }
    let nicil = Nicil::new(Config::default())?;
    for (dr, dt) in [(0.5, 0.25), (0.25, 0.1), (0.1, 0.1), (0.1, 0.05)] {
        let start = Instant::now();
        let table = Table::build(&nicil, Grid::covering((-22.5, 0.5), dr, (0.5, 5.5), dt)?)?;
        let build = start.elapsed().as_secs_f64();
        let mut got = vec![Eta::default(); rows.len()];
        let ns = time_per_call(&rows, 20, |i, r| {
            got[i] = black_box(table.eta(r.rho, r.t, r.b).unwrap_or_default());
        });
        let (w, m) = errors(&rows, &got);
        let nodes = table.nodes().ln_values.len() / (2 * table.nodes().n_carriers);
        let p = Point {
            series: "table".into(),
            label: format!("{dr}/{dt}"),
            ns,
            worst: w.iter().cloned().fold(0.0, f64::max),
        };
        let fields = format!(
            "table,,,,{dr},{dt},{nodes},{:.1},{build:.2}",
            table.memory_bytes() as f64 / 1e6
        );
        line(&mut csv, p, fields, w, m)?;
    }
    println!("csv {}", out.display());
    // The figure as given, and as PNG beside it.
    for path in [fig.to_path_buf(), fig.with_extension("png")] {
        figure::save(&path, (900, 600), &Figure { points: &points })
            .with_context(|| format!("writing {}", path.display()))?;
        println!("figure {}", path.display());
    }
    Ok(())
}

/// Worst relative error in η against ns per call, log–log, one line per method (labels: NRtol, or the
/// table's d log ρ / d log T).
struct Figure<'a> {
    points: &'a [Point],
}

impl Drawing for Figure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()> {
        let points: Vec<figure::CostPoint> = self
            .points
            .iter()
            .map(|p| figure::CostPoint {
                series: &p.series,
                cost: p.ns,
                error: p.worst,
                label: p.label.clone(),
            })
            .collect();
        let axes = figure::CostAxes {
            caption: "nicil: worst relative error in η vs the truth tables against cost",
            x_desc: "ns per call (one thread, same run)",
            y_desc: "max relative error (η_OR, η_HE, η_AD)",
            x_decades: 6.0,
            y_decades: 12.0,
            empty: "nothing to plot",
        };
        figure::error_cost_chart(root, &axes, &points)
    }
}
