//! The constant-η modes against the original Fortran NICIL 2.1.1's tables (`data/reference/`): each
//! `v2_etacnst_*` table is compared with its `_tight` twin at 1e-12 relative (the laws are closed forms,
//! so only rounding separates the two). Every table of the network solve is compared with the solution
//! of NICIL's own equations instead (`truth_tables.rs`, `data/reference/truth/`), which replaces the
//! exclusions this file once needed where the double-precision twin is rounding-limited.
use nicil::{Config, ConstantEta, Nicil};
use std::collections::HashMap;

struct Table {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Table {
    fn read(name: &str) -> Table {
        let path = format!(
            "{}/../data/reference/{name}.csv",
            env!("CARGO_MANIFEST_DIR")
        );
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

fn config_for(name: &str) -> Config {
    let mut c = Config::default();
    for (tag, ty) in [
        ("semi", ConstantEta::SemiConstant),
        ("const_", ConstantEta::Constant),
        ("phys", ConstantEta::Physical),
    ] {
        if name.contains("etacnst") && name.contains(tag) {
            c.eta_constant = true;
            c.eta_const_type = ty;
        }
    }
    c
}

fn check_table(name: &str) {
    let cfg = config_for(name);
    assert!(
        cfg.constant_eta().is_some(),
        "{name}: not a constant-eta table"
    );
    let nicil = Nicil::new(cfg).unwrap();
    let twin = Table::read(&format!("{name}_tight"));
    let ix = twin.index();
    let mut state = nicil.new_state();
    let mut worst = [0.0f64; 3];
    let cols = ["eta_ohm", "eta_hall", "eta_ambi"];
    for row in &twin.rows {
        let (rho, t, b) = (row[0], row[1], row[2]);
        let out = nicil.update(rho, t, b, &mut state).unwrap();
        for (k, got) in [out.eta.ohm, out.eta.hall, out.eta.ambi]
            .into_iter()
            .enumerate()
        {
            let want = row[ix[cols[k]]];
            let e = rel(got, want);
            worst[k] = worst[k].max(e);
            assert!(
                e <= 1e-12,
                "{name} {}: rho={rho:e} T={t:e} B={b:e}: port {got:e} vs {want:e} (rel {e:.2e} > 1e-12)",
                cols[k]
            );
        }
    }
    eprintln!(
        "{name:<24} {} rows, worst rel eta_OR {:.1e}, eta_HE {:.1e}, eta_AD {:.1e} (tolerance 1e-12)",
        twin.rows.len(),
        worst[0],
        worst[1],
        worst[2]
    );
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
