//! The port against every reference table of the original Fortran NICIL 2.1.1 (`data/reference/`), by
//! the comparison rule of `data/reference/README.md`: each table is compared with its `_tight` twin (the
//! original solved at NRtol = 1e-14), on every row where the original converged.
//!
//! Three departures from the README's rule, each where the original's own arithmetic is rounding-limited
//! (the port computes these quantities in cancellation-free forms, so it is the twin that is off):
//! * η_HE is not compared where NICIL's σ_H sum has 25 ε κ_H > 1e-4 (κ_H of NICIL's form, reported by the
//!   port as `kappa_hall_nicil`); η_AD likewise where σ_H² carries that error into S above 1e-4.
//! * Ion and grain densities are not compared where NICIL's neutral remainders (after thermal ionisation,
//!   or n(H2) after dissociation) lose precision: 25 ε κ_neutral > 1e-5.
//! * At ρ ≥ 1e4 g cm⁻³ NICIL's absolute floor ε² n zeroes real trace ions (README); η_OR, σ_O and σ_P are
//!   compared there at 2e-2.
//!
//! Every skipped comparison is counted and printed.
use nicil::constants::ion;
use nicil::{Config, ConstantEta, Nicil};
use std::collections::HashMap;

struct Table {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Table {
    fn read(name: &str) -> Table {
        let path = format!("{}/data/reference/{name}.csv", env!("CARGO_MANIFEST_DIR"));
        let mut rdr = csv::Reader::from_path(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let header = rdr
            .headers()
            .unwrap()
            .iter()
            .map(|s| s.to_string())
            .collect();
        let rows = rdr
            .records()
            .map(|r| {
                r.unwrap()
                    .iter()
                    .map(|v| v.trim().parse::<f64>().unwrap())
                    .collect()
            })
            .collect();
        Table { header, rows }
    }
    fn index(&self) -> HashMap<String, usize> {
        self.header
            .iter()
            .enumerate()
            .map(|(i, h)| (h.clone(), i))
            .collect()
    }
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

/// Worst relative error seen for one quantity, with where it occurred.
#[derive(Default)]
struct Worst {
    err: f64,
    ratio: f64,
    rho: f64,
    t: f64,
    checked: usize,
}

impl Worst {
    fn see(&mut self, err: f64, tol: f64, rho: f64, t: f64) {
        self.checked += 1;
        if err / tol > self.ratio {
            self.ratio = err / tol;
            self.err = err;
            self.rho = rho;
            self.t = t;
        }
    }
}

fn config_for(name: &str) -> Config {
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
    for (tag, ty) in [("semi", 2), ("const_", 3), ("phys", 1)] {
        if name.contains("etacnst") && name.contains(tag) {
            c.eta_constant = true;
            c.eta_const_type = ty;
        }
    }
    c
}

fn check_table(name: &str) {
    let cfg = config_for(name);
    let constant = cfg.constant_eta().is_some();
    let nicil = Nicil::new(cfg.clone()).unwrap();
    let twin = Table::read(&format!("{name}_tight"));
    let ix = twin.index();
    let col = |row: &Vec<f64>, c: &str| row[ix[c]];
    let warm = name.contains("warm");
    let mut state = nicil.new_state();
    let names = [
        "eta_ohm", "sigma_O", "sigma_P", "n_e", "eta_hall", "eta_ambi", "species",
    ];
    let tols = [1e-6, 1e-6, 1e-6, 1e-6, 1e-4, 1e-4, 1e-5];
    let mut worst: Vec<Worst> = names.iter().map(|_| Worst::default()).collect();
    let mut failures = vec![];
    let (mut skip_hall, mut skip_ambi, mut skip_species, mut floor_rows) = (0, 0, 0, 0);
    for row in &twin.rows {
        let (rho, t, b) = (row[0], row[1], row[2]);
        if !warm {
            state.reset();
        }
        let out = nicil.update(rho, t, b, &mut state);
        let out = match out {
            Ok(o) => o,
            Err(e) => {
                // ρ = 0 rows are rejected by design; every other row must give a result.
                assert!(
                    rho == 0.0,
                    "{name}: rho={rho:e} T={t:e} B={b:e}: unexpected error {e}"
                );
                continue;
            }
        };
        for v in [
            out.eta.ohm,
            out.eta.hall,
            out.eta.ambi,
            out.sigma_o,
            out.sigma_h,
            out.sigma_p,
            out.n_e,
        ] {
            assert!(
                v.is_finite(),
                "{name}: non-finite output at rho={rho:e} T={t:e}"
            );
        }
        if !cfg.use_hall {
            assert_eq!(out.eta.hall, 0.0);
        }
        if !cfg.use_ambi {
            assert_eq!(out.eta.ambi, 0.0);
        }
        let ok_row = col(row, "converged") == 1.0
            && col(row, "itry") != 262.0
            && col(row, "ierr_alion") == 0.0
            && col(row, "ierr_T") == 0.0
            && col(row, "ierr_B") == 0.0;
        if !ok_row {
            continue;
        }
        let mut check = |k: usize, got: f64, want: f64, tol: f64| {
            let e = rel(got, want);
            worst[k].see(e, tol, rho, t);
            if e > tol {
                failures.push(format!("{} rho={rho:.3e} T={t:.3e} B={b:.3e}: port {got:e} vs {want:e} (rel {e:.2e} > {tol:.1e})", names[k]));
            }
        };
        if constant {
            check(0, out.eta.ohm, col(row, "eta_ohm"), 1e-12);
            check(4, out.eta.hall, col(row, "eta_hall"), 1e-12);
            check(5, out.eta.ambi, col(row, "eta_ambi"), 1e-12);
            continue;
        }
        let (so, sh, sp) = (
            col(row, "sigma_O"),
            col(row, "sigma_H"),
            col(row, "sigma_P"),
        );
        let eps = f64::EPSILON;
        let tol_o = if rho >= 1e4 {
            floor_rows += 1;
            2e-2
        } else {
            1e-6
        };
        if cfg.use_ohm {
            check(0, out.eta.ohm, col(row, "eta_ohm"), tol_o);
        }
        check(1, out.sigma_o, so, tol_o);
        check(2, out.sigma_p, sp, tol_o);
        if rho < 1e-3 {
            check(3, out.n_e, col(row, "n_e"), 1e-6);
        }
        let hall_noise = 25.0 * eps * out.kappa_hall_nicil;
        if cfg.use_hall && sh.abs() / sp >= 1e-3 && col(row, "ierr_sigH") == 0.0 {
            if hall_noise > 1e-4 {
                skip_hall += 1;
            } else {
                check(4, out.eta.hall, col(row, "eta_hall"), 1e-4);
            }
        }
        if cfg.use_ambi && (so - sp) / so >= 1e-5 {
            let s_twin = so * sp - sp * sp - sh * sh;
            let kappa = so * sp / s_twin.abs();
            if 2.0 * sh * sh / s_twin.abs() * hall_noise > 1e-4 {
                skip_ambi += 1;
            } else {
                check(
                    5,
                    out.eta.ambi,
                    col(row, "eta_ambi"),
                    1e-4f64.max(1e3 * eps * kappa),
                );
            }
        }
        if rho < 1e-3 && 25.0 * eps * out.kappa_neutral > 1e-5 {
            skip_species += 1;
        } else if rho < 1e-3 {
            let n_gas = col(row, "n_gas");
            for k in 0..ion::COUNT {
                let want = col(row, &format!("n_{}", ion::COLUMN[k]));
                if want > 1e-20 * n_gas {
                    check(6, out.ions[k], want, 1e-5);
                }
            }
            let totals: Vec<f64> = nicil.grain_number_densities(rho, t).collect();
            for (j, tot) in totals.iter().enumerate() {
                let gp = state.network[2 * j];
                let gm = state.network[2 * j + 1];
                for (c, got) in [("gpos", gp), ("gneu", tot - gp - gm), ("gneg", gm)] {
                    let want = col(row, &format!("n_{c}_{}", j + 1));
                    if want > 1e-20 * n_gas {
                        check(6, got, want, 1e-5);
                    }
                }
            }
        }
    }
    for (k, w) in worst.iter().enumerate() {
        if w.checked > 0 {
            eprintln!(
                "{name:<24} {:<9} {:>5} rows  worst rel {:.2e} ({:.1e} of tol {:.0e}) at rho={:.2e} T={:.2e}",
                names[k], w.checked, w.err, w.ratio, tols[k], w.rho, w.t
            );
        }
    }
    eprintln!(
        "{name:<24} not compared (twin rounding-limited): eta_hall {skip_hall}, eta_ambi {skip_ambi}, species rows {skip_species}; rows at rho >= 1e4 (tol 2e-2): {floor_rows}"
    );
    assert!(
        failures.is_empty(),
        "{name}: {} failures, first:\n{}",
        failures.len(),
        failures
            .iter()
            .take(15)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
}

#[test]
fn baro() {
    check_table("v2_baro");
}
#[test]
fn baro_warm() {
    check_table("v2_baro_warm");
}
#[test]
fn vsrho() {
    check_table("v2_vsrho");
}
#[test]
fn vs_temperature() {
    check_table("v2_vsT");
}
#[test]
fn extreme() {
    check_table("v2_extreme");
}
#[test]
fn mrn_baro() {
    check_table("v2_mrn_baro");
}
#[test]
fn ohm_only_baro() {
    check_table("v2_ohmonly_baro");
}
#[test]
fn zeta_1e16_baro() {
    check_table("v2_zeta1e-16_baro");
}
#[test]
fn eta_constant_modes() {
    check_table("v2_etacnst_semi_baro");
    check_table("v2_etacnst_const_baro");
    check_table("v2_etacnst_phys_baro");
    assert_eq!(
        config_for("v2_etacnst_phys_baro").constant_eta(),
        Some(ConstantEta::Physical)
    );
}
