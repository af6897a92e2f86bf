//! The port against the solution of NICIL 2.1.1's own equations (`data/reference/truth/`: the original
//! built in IEEE binary128, σ_H, η_HE and η_AD recomputed without cancellation), by the rule of that
//! folder's README and `compare_truth.py`, row by row. No row is excluded for ill-conditioning:
//!
//! | quantity | relative tolerance |
//! |---|---|
//! | η_OR, σ_O, σ_P | 1e-8 |
//! | n_e, σ_H, η_HE, η_AD | max(1e-8, 10 ε κ_e) |
//! | ions and grain charge states with truth > 1e-30 n_gas | 1e-8; 1e-3 at T ≥ 3e4 K |
//! | unsolved rows (`converged = 0` or `quad-noguard`) | 1e-6 for η and n_e; species not compared |
//! | switched-off η | exactly 0 |
//! | T = 0 or B = 0 | η_HE = η_AD = 0 |
//! | ρ = 0, fully ionised | finite outputs or a row error |
//! | truth n_e < 1e-30 n_gas | n_e, σ_H, η_HE, η_AD not compared; η_OR, σ at 1e-5 |
//!
//! The 10 ε κ_e bound is the rounding of n_e as a sum of charges of both signs (κ_e is that sum's
//! condition number, a column of the truth table); 1e-8 is the port's own target (Newton polished to a
//! relative step of 1e-13, conductivities in cancellation-free forms). The `quad-noguard` rows
//! (where NICIL gives up) get the 1e-6 of the rule when the port falls back and, where the port
//! converges there, the full rule including species (`noguard_rows_are_solved`).
use nicil::constants::ion;
use nicil::{Config, Ionisation, Nicil, Output};
use std::collections::HashMap;

const EPS: f64 = f64::EPSILON;

struct Truth {
    ix: HashMap<String, usize>,
    rows: Vec<Vec<f64>>,
    source: Vec<String>,
}

impl Truth {
    fn read(name: &str) -> Truth {
        let path = format!(
            "{}/../data/reference/truth/{name}_truth.csv",
            env!("CARGO_MANIFEST_DIR")
        );
        let mut rdr = csv::Reader::from_path(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let header: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
        let ix: HashMap<String, usize> = header
            .iter()
            .enumerate()
            .map(|(i, h)| (h.clone(), i))
            .collect();
        let src_col = ix["truth_source"];
        let (mut rows, mut source) = (vec![], vec![]);
        for r in rdr.records() {
            let r = r.unwrap();
            source.push(r[src_col].trim().to_string());
            rows.push(
                r.iter()
                    .enumerate()
                    .map(|(i, v)| {
                        // As compare_truth.py's f(): an empty or non-numeric field is NaN.
                        if i == src_col {
                            f64::NAN
                        } else {
                            v.trim().parse::<f64>().unwrap_or(f64::NAN)
                        }
                    })
                    .collect(),
            );
        }
        Truth { ix, rows, source }
    }
    fn get(&self, row: usize, col: &str) -> f64 {
        self.rows[row][self.ix[col]]
    }
    fn has(&self, col: &str) -> bool {
        self.ix.contains_key(col)
    }
}

/// e ≤ tol, false for a NaN error (as `compare_truth.py`'s `not e <= tol`).
fn within(e: f64, tol: f64) -> bool {
    e <= tol
}

/// Relative error as `compare_truth.py` defines it: |a − b|/|b|, 0 if equal, ∞ against a zero truth.
fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else if b == 0.0 {
        f64::INFINITY
    } else {
        (a - b).abs() / b.abs()
    }
}

pub fn config_for(name: &str) -> Config {
    let mut c = Config::default();
    if name.contains("mrn") {
        c.na = 10;
    }
    if name.contains("ohmonly") {
        c.use_hall = false;
        c.use_ambi = false;
    }
    if name.contains("zeta1e-16") {
        c.zeta_cgs = 1e-16;
    }
    c
}

/// What one call gave at one row: the output and the grain charge states (n_G+, n_G0, n_G−) per bin.
type RowResult = Option<(Output, Vec<[f64; 3]>)>;

/// Runs the port over the table's rows, cold (state reset per row, as the truth was solved) or warm
/// (state carried row to row).
fn run(nicil: &Nicil, t: &Truth, warm: bool) -> Vec<RowResult> {
    let mut state: Ionisation = nicil.new_state();
    let (ir, it, ib) = (t.ix["rho_cgs"], t.ix["T_K"], t.ix["B_G"]);
    t.rows
        .iter()
        .map(|row| {
            if !warm {
                state.reset();
            }
            let (rho, temp, b) = (row[ir], row[it], row[ib]);
            let out = nicil.update(rho, temp, b, &mut state).ok()?;
            let na = nicil.bins();
            let totals: Vec<f64> = nicil.grain_number_densities(rho, temp).collect();
            let grains = (0..na)
                .map(|j| {
                    let (gp, gm) = (state.network[2 * j], state.network[2 * j + 1]);
                    [gp, totals[j] - gp - gm, gm]
                })
                .collect();
            Some((out, grains))
        })
        .collect()
}

#[derive(Default)]
struct Report {
    compared: usize,
    failures: Vec<String>,
    /// Worst error/tolerance per quantity, with the error and the row.
    worst: HashMap<&'static str, (f64, f64, usize)>,
    fallback_rows: usize,
    /// Strict noguard rows whose species are not compared (the truth's own n_H rounding-limited).
    quad_limited: usize,
}

impl Report {
    fn see(&mut self, q: &'static str, err: f64, tol: f64, row: usize) {
        let ratio = if tol > 0.0 {
            err / tol
        } else if err == 0.0 {
            0.0
        } else {
            f64::INFINITY
        };
        let w = self.worst.entry(q).or_insert((0.0, 0.0, row));
        if ratio > w.0 {
            *w = (ratio, err, row);
        }
        if !within(err, tol) {
            self.failures
                .push(format!("row {row}: {q} rel {err:.2e} > {tol:.1e}"));
        }
    }
}

/// The rule of `compare_truth.py`, applied to every row. `strict_noguard` compares the `quad-noguard`
/// rows as solved rows (η, n_e and species at the converged tolerances) when the port converged there.
fn check(
    name: &str,
    nicil: &Nicil,
    t: &Truth,
    results: &[RowResult],
    strict_noguard: bool,
) -> Report {
    let cfg = nicil.config();
    let mut rep = Report::default();
    let ions: Vec<String> = ion::COLUMN.iter().map(|c| format!("n_{c}")).collect();
    for (i, res) in results.iter().enumerate() {
        let src = t.source[i].as_str();
        if let Some((o, _)) = res {
            let vals = [
                o.eta.ohm, o.eta.hall, o.eta.ambi, o.sigma_o, o.sigma_h, o.sigma_p, o.n_e,
            ];
            if vals.iter().any(|v| !v.is_finite()) {
                rep.failures.push(format!("row {i}: non-finite output"));
                continue;
            }
        }
        match src {
            "invalid-input" | "fully-ionised" | "special" => continue,
            "zero-T" | "zero-B" => {
                if let Some((o, _)) = res {
                    if o.eta.hall != 0.0 || o.eta.ambi != 0.0 {
                        rep.failures
                            .push(format!("row {i}: {src} row with eta_HE/eta_AD not 0"));
                    }
                }
                continue;
            }
            _ => {}
        }
        rep.compared += 1;
        let Some((o, grains)) = res else {
            rep.failures
                .push(format!("row {i}: error where the truth exists"));
            continue;
        };
        let n_gas = t.get(i, "n_gas");
        let ne_truth = t.get(i, "n_e");
        let kappa_e = t.get(i, "kappa_e");
        let port_fell_back = o.itry == 262 || !o.converged;
        let noguard = src == "quad-noguard";
        let fallback = port_fell_back || (noguard && !strict_noguard);
        if fallback {
            rep.fallback_rows += 1;
        }
        let below = ne_truth < 1e-30 * n_gas;
        let t_ohm = if fallback {
            1e-6
        } else if below {
            1e-5
        } else {
            1e-8
        };
        let t_ne = if fallback {
            1e-6
        } else {
            1e-8f64.max(10.0 * EPS * kappa_e)
        };
        let mut checks: Vec<(&'static str, f64, f64)> = vec![
            ("eta_ohm", o.eta.ohm, t_ohm),
            ("sigma_O", o.sigma_o, t_ohm),
            ("sigma_P", o.sigma_p, t_ohm),
        ];
        if !below {
            checks.extend([
                ("n_e", o.n_e, t_ne),
                ("sigma_H", o.sigma_h, t_ne),
                ("eta_hall", o.eta.hall, t_ne),
                ("eta_ambi", o.eta.ambi, t_ne),
            ]);
        }
        for (q, x, tol) in checks {
            if q == "sigma_H" && !cfg.use_hall && !cfg.use_ambi {
                continue;
            }
            let off = match q {
                "eta_ohm" => !cfg.use_ohm,
                "eta_hall" => !cfg.use_hall,
                "eta_ambi" => !cfg.use_ambi,
                _ => false,
            };
            if off {
                rep.see(q, x.abs(), 0.0, i);
            } else {
                rep.see(q, rel(x, t.get(i, q)), tol, i);
            }
        }
        // Strict check of a noguard row only: the quad truth's neutral H remainder n_H = n_H,tot − n_H⁺
        // is itself rounding-limited where n_H < 1e-27 n_gas (ρ = 1e-30, T = 1e7 K: 3e-33 of n_H,tot,
        // 17 ε of binary128), and so are the trace ions made through CR H⁺ (O2⁺ there: 7.7 %).
        let quad_limited = noguard && strict_noguard && t.get(i, "n_H") < 1e-27 * n_gas;
        if quad_limited {
            rep.quad_limited += 1;
        }
        if !fallback && !quad_limited {
            let tol = if t.get(i, "T_K") < 3e4 { 1e-8 } else { 1e-3 };
            for (k, c) in ions.iter().enumerate() {
                let y = t.get(i, c);
                if y > 1e-30 * n_gas {
                    let e = rel(o.ions[k], y);
                    if !within(e, tol) {
                        rep.failures
                            .push(format!("row {i}: {c} port {:e} truth {y:e}", o.ions[k]));
                    }
                    rep.see("species", e, tol, i);
                }
            }
            for (j, g) in grains.iter().enumerate() {
                for (s, c) in ["pos", "neu", "neg"].iter().enumerate() {
                    let col = format!("n_g{c}_{}", j + 1);
                    if !t.has(&col) {
                        continue;
                    }
                    let y = t.get(i, &col);
                    if y > 1e-30 * n_gas {
                        let e = rel(g[s], y);
                        if !within(e, tol) {
                            rep.failures
                                .push(format!("row {i}: {col} port {:e} truth {y:e}", g[s]));
                        }
                        rep.see("species", e, tol, i);
                    }
                }
            }
        }
    }
    let mut keys: Vec<_> = rep.worst.keys().copied().collect();
    keys.sort();
    for q in keys {
        let (ratio, err, row) = rep.worst[q];
        eprintln!(
            "{name:<28} {q:<9} worst rel {err:.2e} = {ratio:.2e} of its tolerance (row {row})"
        );
    }
    eprintln!(
        "{name:<28} {} rows compared, {} at the fallback tolerance, {} failing; species not compared in {} rows (quad truth's n_H rounding-limited)",
        rep.compared,
        rep.fallback_rows,
        rep.failures.len(),
        rep.quad_limited
    );
    rep
}

fn table(name: &str, warm: bool) {
    let nicil = Nicil::new(config_for(name)).unwrap();
    let t = Truth::read(name);
    let results = run(&nicil, &t, warm);
    let label = format!("{name}{}", if warm { " (warm)" } else { "" });
    let rep = check(&label, &nicil, &t, &results, false);
    assert!(rep.compared > 0, "{label}: no row compared");
    assert!(
        rep.failures.is_empty(),
        "{label}: {} failures, first:\n{}",
        rep.failures.len(),
        rep.failures[..rep.failures.len().min(15)].join("\n")
    );
}

#[test]
fn baro() {
    table("v2_baro", false);
}
#[test]
fn baro_warm() {
    table("v2_baro", true);
}
#[test]
fn vsrho() {
    table("v2_vsrho", false);
}
#[test]
fn vs_temperature() {
    table("v2_vsT", false);
}
#[test]
fn vs_temperature_warm() {
    table("v2_vsT", true);
}
#[test]
fn extreme() {
    table("v2_extreme", false);
}
#[test]
fn mrn_baro() {
    table("v2_mrn_baro", false);
}
#[test]
fn mrn_baro_warm() {
    table("v2_mrn_baro", true);
}
#[test]
fn ohm_only_baro() {
    table("v2_ohmonly_baro", false);
}
#[test]
fn zeta_1e16_baro() {
    table("v2_zeta1e-16_baro", false);
}

/// Where NICIL gives up (its growth guard rejects the real solution: the `quad-noguard` rows, ρ ≤ 1e-22,
/// T ≥ 1e4 K), the port converges and its solution meets the converged rule — η_OR, σ to 1e-8, n_e,
/// σ_H, η_HE, η_AD to max(1e-8, 10 ε κ_e), ions and grain charges above 1e-30 n_gas to 1e-8 (1e-3 at
/// T ≥ 3e4 K) — not only the 1e-6 the rule allows a thermal-only fallback.
#[test]
fn noguard_rows_are_solved() {
    let name = "v2_extreme";
    let nicil = Nicil::new(config_for(name)).unwrap();
    let t = Truth::read(name);
    let results = run(&nicil, &t, false);
    let mut noguard = 0;
    for (i, r) in results.iter().enumerate() {
        if t.source[i] == "quad-noguard" {
            noguard += 1;
            let (o, _) = r.as_ref().expect("a result on every quad-noguard row");
            assert!(
                o.converged && o.itry != 262,
                "row {i}: not converged (itry {})",
                o.itry
            );
        }
    }
    eprintln!("{noguard} quad-noguard rows, every one converged");
    assert!(noguard > 0);
    let rep = check("v2_extreme (noguard strict)", &nicil, &t, &results, true);
    assert_eq!(rep.fallback_rows, 0, "a row fell back");
    assert!(
        rep.failures.is_empty(),
        "{} failures, first:\n{}",
        rep.failures.len(),
        rep.failures[..rep.failures.len().min(15)].join("\n")
    );
}
