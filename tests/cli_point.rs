//! `nimhd point`: the JSON report against the library called directly, the carrier split adding up to the
//! library's conductivities, the timesteps, the text report's sections, and the error cases.
use nicil::constants::ion;
use nicil::{Config, Nicil};
use serde_json::Value;
use std::process::{Command, Output};

fn nimhd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nimhd"))
        .args(args)
        .output()
        .expect("run nimhd")
}

fn json(args: &[&str]) -> Value {
    let out = nimhd(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("valid JSON")
}

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number: {}", v[key]))
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

#[test]
fn json_matches_the_library_and_the_carrier_split_adds_up() {
    let nicil = Nicil::new(Config::default()).unwrap();
    // Grain-dominated, ion-dominated and thermally ionised states.
    for (rho, t, b) in [
        (1e-12, 20.0, 1e-3),
        (1e-18, 30.0, 1e-6),
        (1e-9, 300.0, 0.1),
        (1e-3, 2000.0, 0.1),
    ] {
        let (rs, ts, bs) = (format!("{rho:e}"), format!("{t:e}"), format!("{b:e}"));
        let r = json(&[
            "point", "--rho", &rs, "--temp", &ts, "--bfield", &bs, "--h", "1e14", "--json",
        ]);
        let mut state = nicil.new_state();
        let out = nicil.update(rho, t, b, &mut state).unwrap();
        for (key, v) in [
            ("eta_ohm", out.eta.ohm),
            ("eta_hall", out.eta.hall),
            ("eta_ambi", out.eta.ambi),
            ("sigma_o", out.sigma_o),
            ("sigma_h", out.sigma_h),
            ("sigma_p", out.sigma_p),
            ("n_e", out.n_e),
            ("n_gas", out.n_gas),
            ("zeta", out.zeta),
        ] {
            assert_eq!(f(&r, key), v, "{key} at rho = {rho:e}");
        }
        for k in 0..ion::COUNT {
            assert_eq!(f(&r["ions"], ion::COLUMN[k]), out.ions[k]);
        }
        assert_eq!(r["itry"].as_i64().unwrap(), out.itry as i64);
        let g = &r["grains"][0];
        assert_eq!(f(g, "n_pos"), state.network[0]);
        assert_eq!(f(g, "n_neg"), state.network[1]);
        let total = nicil.grain_number_densities(rho, t).next().unwrap();
        assert!(rel(f(g, "n_pos") + f(g, "n_neu") + f(g, "n_neg"), total) < 1e-12);
        // The split by carrier class reproduces the totals.
        let c = &r["carriers"];
        for (key, whole, tol) in [
            ("sigma_o", out.sigma_o, 1e-12),
            ("sigma_p", out.sigma_p, 1e-12),
            ("sigma_h", out.sigma_h, 1e-6),
        ] {
            let sum: f64 = ["electrons", "ions", "grains"]
                .iter()
                .map(|cl| f(&c[cl], key))
                .sum();
            assert!(
                rel(sum, whole) < tol,
                "{key} at rho = {rho:e}: parts {sum} vs {whole}"
            );
        }
        for d in ["dominant_o", "dominant_h", "dominant_p"] {
            let class = c[d]["class"].as_str().unwrap();
            assert!(["electrons", "ions", "grains"].contains(&class));
        }
        // Timesteps for h = 1e14 cm.
        let dt = nicil.timesteps(&out.eta, 1e14);
        assert_eq!(f(&r, "dt_ohm"), dt.ohm);
        assert_eq!(f(&r, "dt_hall"), dt.hall);
        assert_eq!(f(&r, "dt_ambi"), dt.ambi);
    }
    // Electrons carry the Ohmic current in thermally ionised gas.
    let r = json(&[
        "point", "--rho", "1e-3", "--temp", "2000", "--bfield", "0.1", "--json",
    ]);
    assert_eq!(r["carriers"]["dominant_o"]["class"], "electrons");
    assert!(r["dt_ohm"].is_null(), "no --h, no timesteps");
}

#[test]
fn text_report_has_every_section() {
    let out = nimhd(&[
        "point", "--rho", "1e-12", "--temp", "20", "--bfield", "1e-3", "--h", "1e14",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for needle in [
        "Composition",
        "n_gas",
        "Charged species",
        "Grains",
        "Conductivities",
        "dominated by",
        "eta_OR",
        "eta_HE",
        "eta_AD",
        "dt_OR",
        "dt_HE",
        "dt_AD",
        "itry",
        "network iterations",
    ] {
        assert!(text.contains(needle), "report lacks {needle}:\n{text}");
    }
    for name in ion::NAMES {
        assert!(
            text.contains(&format!("  {name} ")),
            "report lacks ion {name}"
        );
    }
}

#[test]
fn constant_eta_has_no_carrier_split_and_bad_input_is_rejected() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_point");
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("const.toml");
    std::fs::write(&cfg, "eta_constant = true\neta_const_type = 3\n").unwrap();
    let r = json(&[
        "point",
        "--rho",
        "1e-12",
        "--temp",
        "20",
        "--bfield",
        "1e-3",
        "--config",
        cfg.to_str().unwrap(),
        "--json",
    ]);
    assert!(r["carriers"].is_null());
    let nicil = Nicil::new(Config::from_toml_file(&cfg).unwrap()).unwrap();
    let out = nicil
        .update(1e-12, 20.0, 1e-3, &mut nicil.new_state())
        .unwrap();
    assert_eq!(f(&r, "eta_ohm"), out.eta.ohm);

    let bad = nimhd(&[
        "point", "--rho", "1e-12", "--temp", "-1", "--bfield", "1e-3",
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("T = -1"));
    let bad = nimhd(&["point", "--rho", "0", "--temp", "10", "--bfield", "1e-3"]);
    assert_eq!(bad.status.code(), Some(2));
    let bad = nimhd(&[
        "point", "--rho", "1e-12", "--temp", "10", "--bfield", "1e-3", "--h", "0",
    ]);
    assert_eq!(bad.status.code(), Some(2));
    let bad = nimhd(&[
        "point",
        "--rho",
        "1e-12",
        "--temp",
        "10",
        "--bfield",
        "1e-3",
        "--config",
        "/nonexistent/x.toml",
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("/nonexistent/x.toml"));
}
