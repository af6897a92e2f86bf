//! `nimhd point --table [D]`: the table's η beside the exact one. At the default resolution the
//! table is within 1e-3 of the truth tables everywhere (nicil/tests/table_truth.rs), so its relative
//! difference from the exact η (itself within 1e-8 of the truth) must be ≤ 1e-3 at any point; the
//! report's exact η is the JSON's own `eta_*`, so the difference is checked from both sides.
use serde_json::Value;
use std::process::Command;

fn json(args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_nimhd"))
        .args(args)
        .output()
        .expect("run nimhd");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("valid JSON")
}

#[test]
fn point_table_reports_eta_within_the_table_error() {
    for (rho, t, b) in [
        ("1e-13", "30", "1e-3"),
        ("3e-9", "2300", "0.1"),
        ("1e-18", "12", "3e-6"),
    ] {
        let v = json(&[
            "point", "--rho", rho, "--temp", t, "--bfield", b, "--table", "--json",
        ]);
        let tab = &v["table"];
        assert_eq!(tab["covered"], Value::Bool(true), "{tab}");
        for (k, e) in [
            ("ohm", "eta_ohm"),
            ("hall", "eta_hall"),
            ("ambi", "eta_ambi"),
        ] {
            let err = tab[format!("rel_err_{k}")].as_f64().unwrap();
            let (x, y) = (tab[e].as_f64().unwrap(), v[e].as_f64().unwrap());
            eprintln!(
                "rho {rho} T {t} B {b}: {e} table {x:e} exact {y:e} rel {err:.2e} (bound 1e-3)"
            );
            assert!(err <= 1e-3 && ((x - y) / y).abs() <= 1e-3);
        }
    }
}

#[test]
fn point_table_rejects_a_bad_spacing() {
    let out = Command::new(env!("CARGO_BIN_EXE_nimhd"))
        .args([
            "point", "--rho", "1e-13", "--temp", "30", "--bfield", "1e-3", "--table", "0",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--table 0"));
}
