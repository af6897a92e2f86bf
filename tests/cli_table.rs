//! `nimhd table` end to end: the binary's CSV against the library called directly, the points-file
//! contract (bad rows, extra columns, warm/cold), grids, presets, `--columns`, and the error cases.
use nicil::constants::ion;
use nicil::{Config, Nicil};
use std::path::PathBuf;
use std::process::{Command, Output};

fn nimhd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nimhd"))
        .args(args)
        .output()
        .expect("run nimhd")
}

/// A fresh directory for one test's files.
fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("cli_table_{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    fn parse(text: &str) -> Csv {
        let mut rdr = csv::Reader::from_reader(text.as_bytes());
        let header = rdr.headers().unwrap().iter().map(String::from).collect();
        let rows = rdr
            .records()
            .map(|r| r.unwrap().iter().map(String::from).collect())
            .collect();
        Csv { header, rows }
    }
    fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }
    fn get(&self, row: usize, name: &str) -> &str {
        &self.rows[row][self.col(name)]
    }
    fn f(&self, row: usize, name: &str) -> f64 {
        let s = self.get(row, name);
        s.parse()
            .unwrap_or_else(|_| panic!("row {row} {name}: `{s}` is not a number"))
    }
}

fn stdout_csv(args: &[&str]) -> Csv {
    let out = nimhd(args);
    assert!(
        out.status.success(),
        "nimhd {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Csv::parse(&String::from_utf8(out.stdout).unwrap())
}

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

/// Every numeric column of `row` against the library's own output for that point.
fn check_row_against_library(
    csv: &Csv,
    row: usize,
    out: &nicil::Output,
    nicil: &Nicil,
    rho: f64,
    t: f64,
) {
    let pairs = [
        ("eta_ohm", out.eta.ohm),
        ("eta_hall", out.eta.hall),
        ("eta_ambi", out.eta.ambi),
        ("sigma_O", out.sigma_o),
        ("sigma_H", out.sigma_h),
        ("sigma_P", out.sigma_p),
        ("rho_n", out.rho_n),
        ("n_gas", out.n_gas),
        ("n_H2", out.n_h2),
        ("n_H", out.n_h),
        ("n_e", out.n_e),
        ("n_e_thermal", out.n_e_thermal),
        ("n_e_CR", out.n_e_cr),
        ("Zbar_grain", out.zbar),
        ("zeta", out.zeta),
    ];
    for (name, v) in pairs {
        assert_eq!(csv.f(row, name), v, "row {row} {name}");
    }
    for k in 0..ion::COUNT {
        let name = format!("n_{}", ion::COLUMN[k]);
        assert_eq!(csv.f(row, &name), out.ions[k], "row {row} {name}");
    }
    assert_eq!(csv.get(row, "itry"), out.itry.to_string());
    assert_eq!(
        csv.get(row, "converged"),
        if out.converged { "1" } else { "0" }
    );
    assert_eq!(csv.get(row, "error"), "");
    // Grain charge states add up to the bin's total.
    for (j, total) in nicil.grain_number_densities(rho, t).enumerate() {
        let j = j + 1;
        let sum = csv.f(row, &format!("n_gpos_{j}"))
            + csv.f(row, &format!("n_gneu_{j}"))
            + csv.f(row, &format!("n_gneg_{j}"));
        assert!(
            rel(sum, total) < 1e-12,
            "row {row} bin {j}: {sum} vs {total}"
        );
    }
}

#[test]
fn points_file_rejects_bad_rows_and_matches_the_library_elsewhere() {
    let dir = scratch("points");
    let input = dir.join("in.csv");
    // Columns out of order, an extra column, bad rows between good ones.
    let good = [
        (1e-15, 20.0, 1e-4),
        (3.2e-9, 150.0, 0.05),
        (1e-3, 1500.0, 2.0),
    ];
    let mut text = String::from("label,B_G,T_K,rho_cgs\n");
    text += &format!("a,{:e},{:e},{:e}\n", good[0].2, good[0].1, good[0].0);
    text += "zero,1e-3,20,0\n";
    text += &format!("b,{:e},{:e},{:e}\n", good[1].2, good[1].1, good[1].0);
    text += "negT,1e-3,-1,1e-12\n";
    text += "nan,1e-3,NaN,1e-12\n";
    text += &format!("c,{:e},{:e},{:e}\n", good[2].2, good[2].1, good[2].0);
    std::fs::write(&input, text).unwrap();
    let output = dir.join("out.csv");
    let st = nimhd(&[
        "table",
        "--points",
        input.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
    ]);
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let csv = Csv::parse(&std::fs::read_to_string(&output).unwrap());
    assert_eq!(csv.rows.len(), 6);
    assert!(!csv.header.contains(&"label".to_string()));
    assert_eq!(&csv.header[..3], ["rho_cgs", "T_K", "B_G"]);
    // Bad rows: message in `error`, inputs echoed, numeric outputs empty.
    for (row, what) in [(1, "rho"), (3, "T"), (4, "T")] {
        let e = csv.get(row, "error");
        assert!(
            e.contains(what),
            "row {row}: error `{e}` should name {what}"
        );
        assert_eq!(csv.get(row, "eta_ohm"), "");
        assert_eq!(csv.get(row, "converged"), "");
    }
    assert_eq!(csv.f(1, "rho_cgs"), 0.0);
    assert!(csv.f(4, "T_K").is_nan());
    // Good rows: exactly the library's cold-start numbers.
    let nicil = Nicil::new(Config::default()).unwrap();
    for (row, &(rho, t, b)) in [0, 2, 5].iter().zip(&good) {
        assert_eq!(csv.f(*row, "rho_cgs"), rho);
        assert_eq!(csv.f(*row, "T_K"), t);
        assert_eq!(csv.f(*row, "B_G"), b);
        let mut state = nicil.new_state();
        let out = nicil.update(rho, t, b, &mut state).unwrap();
        check_row_against_library(&csv, *row, &out, &nicil, rho, t);
    }
}

#[test]
fn default_run_is_the_baro_sweep_of_the_reference_table() {
    let csv = stdout_csv(&["table", "-q"]);
    assert_eq!(csv.rows.len(), 221);
    // Same inputs as the Fortran driver wrote in v2_baro (ρ, T_M, B_U), to rounding.
    let reference = Csv::parse(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/data/reference/v2_baro.csv"
        ))
        .unwrap(),
    );
    assert_eq!(reference.rows.len(), 221);
    for row in 0..221 {
        for name in ["rho_cgs", "T_K", "B_G"] {
            let (a, b) = (csv.f(row, name), reference.f(row, name));
            assert!(rel(a, b) < 1e-13, "row {row} {name}: {a} vs {b}");
        }
    }
    assert_eq!(csv.f(0, "rho_cgs"), 1e-22);
    assert_eq!(csv.f(220, "rho_cgs"), 1.0);
    let nicil = Nicil::new(Config::default()).unwrap();
    for row in [0, 77, 150, 220] {
        let (rho, t, b) = (csv.f(row, "rho_cgs"), csv.f(row, "T_K"), csv.f(row, "B_G"));
        let out = nicil.update(rho, t, b, &mut nicil.new_state()).unwrap();
        check_row_against_library(&csv, row, &out, &nicil, rho, t);
    }
}

#[test]
fn warm_follows_file_order_and_agrees_with_cold() {
    let dir = scratch("warm");
    let cold = stdout_csv(&["table", "--preset", "baro", "-q"]);
    // Write the sweep as a points file and run it warm.
    let input = dir.join("baro.csv");
    let mut text = String::from("rho_cgs,T_K,B_G\n");
    for row in 0..cold.rows.len() {
        text += &format!(
            "{},{},{}\n",
            cold.get(row, "rho_cgs"),
            cold.get(row, "T_K"),
            cold.get(row, "B_G")
        );
    }
    std::fs::write(&input, text).unwrap();
    let warm = stdout_csv(&["table", "--points", input.to_str().unwrap(), "--warm", "-q"]);
    assert_eq!(warm.rows.len(), 221);
    // The warm state is carried in file order: identical to sequential calls with one state.
    let nicil = Nicil::new(Config::default()).unwrap();
    let mut state = nicil.new_state();
    let mut carried = false;
    for row in 0..221 {
        let (rho, t, b) = (
            warm.f(row, "rho_cgs"),
            warm.f(row, "T_K"),
            warm.f(row, "B_G"),
        );
        let out = nicil.update(rho, t, b, &mut state).unwrap();
        check_row_against_library(&warm, row, &out, &nicil, rho, t);
        carried |= warm.get(row, "itry") != cold.get(row, "itry");
        let (w, c) = (warm.f(row, "eta_ohm"), cold.f(row, "eta_ohm"));
        assert!(rel(w, c) < 1e-6, "row {row}: warm {w} vs cold {c}");
    }
    assert!(
        carried,
        "warm and cold runs should start from different guesses somewhere"
    );
}

#[test]
fn grids_are_log_spaced_products_with_exact_ends() {
    let csv = stdout_csv(&[
        "table",
        "-q",
        "--rho",
        "1e-20:1e-10:11",
        "--temp",
        "10:1000:3",
        "--bfield-law",
        "const:1e-3",
        "--columns",
        "inputs",
    ]);
    assert_eq!(csv.header, ["rho_cgs", "T_K", "B_G"]);
    assert_eq!(csv.rows.len(), 33);
    // ρ outermost, T inner.
    assert_eq!(csv.f(0, "rho_cgs"), 1e-20);
    assert_eq!(csv.f(32, "rho_cgs"), 1e-10);
    assert_eq!(csv.f(0, "T_K"), 10.0);
    assert_eq!(csv.f(2, "T_K"), 1000.0);
    assert!(rel(csv.f(1, "T_K"), 100.0) < 1e-14);
    assert!(rel(csv.f(3, "rho_cgs"), 1e-19) < 1e-14);
    assert!((0..33).all(|r| csv.f(r, "B_G") == 1e-3));
    // A field axis of its own and the default barotropic temperature.
    let csv = stdout_csv(&[
        "table",
        "-q",
        "--rho",
        "1e-12",
        "--bfield",
        "1e-6:1:7",
        "--columns",
        "inputs,eta",
    ]);
    assert_eq!(csv.rows.len(), 7);
    assert_eq!(csv.f(6, "B_G"), 1.0);
    assert_eq!(csv.f(0, "T_K"), csv.f(6, "T_K"));
}

#[test]
fn presets_have_their_documented_sizes() {
    for (preset, n) in [
        ("vsrho", 221),
        ("vsT", 87),
        ("baro", 221),
        ("phaseT", 33 * 33),
        ("zeta", 33),
    ] {
        let csv = stdout_csv(&[
            "table",
            "-q",
            "--preset",
            preset,
            "--columns",
            "inputs,zeta,error",
        ]);
        assert_eq!(csv.rows.len(), n, "preset {preset}");
        assert!(
            (0..n).all(|r| csv.get(r, "error").is_empty()),
            "preset {preset}"
        );
    }
    // vsT: the reference table's inputs.
    let csv = stdout_csv(&["table", "-q", "--preset", "vsT", "--columns", "inputs"]);
    let reference = Csv::parse(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/data/reference/v2_vsT.csv"
        ))
        .unwrap(),
    );
    for row in 0..87 {
        for name in ["rho_cgs", "T_K", "B_G"] {
            assert!(
                rel(csv.f(row, name), reference.f(row, name)) < 1e-13,
                "vsT row {row} {name}"
            );
        }
    }
    // zeta: the rate used follows the axis, ends exact, at fixed ρ, T, B.
    let csv = stdout_csv(&[
        "table",
        "-q",
        "--preset",
        "zeta",
        "--columns",
        "inputs,zeta,n_e",
    ]);
    assert_eq!(csv.f(0, "zeta"), 1e-20);
    assert_eq!(csv.f(32, "zeta"), 1e-12);
    assert!((1..33).all(|r| csv.f(r, "rho_cgs") == 1e-13 && csv.f(r, "n_e") > csv.f(r - 1, "n_e")));
    // An axis option replaces the preset's axis.
    let csv = stdout_csv(&[
        "table",
        "-q",
        "--preset",
        "vsrho",
        "--rho",
        "1e-18:1e-8:6",
        "--columns",
        "inputs",
    ]);
    assert_eq!(csv.rows.len(), 6);
    assert!((0..6).all(|r| csv.f(r, "T_K") == 30.0));
}

#[test]
fn columns_select_and_order() {
    let csv = stdout_csv(&[
        "table",
        "-q",
        "--preset",
        "vsT",
        "--columns",
        "eta_hall,T_K,n_gneg_1,warnings",
    ]);
    assert_eq!(csv.header, ["eta_hall", "T_K", "n_gneg_1", "warnings"]);
    let all = stdout_csv(&["table", "-q", "--preset", "vsT", "--columns", "all"]);
    for row in [0, 40, 86] {
        assert_eq!(csv.get(row, "eta_hall"), all.get(row, "eta_hall"));
        assert_eq!(csv.get(row, "n_gneg_1"), all.get(row, "n_gneg_1"));
    }
    let bad = nimhd(&["table", "--columns", "eta_ohm,eta_bogus"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("eta_bogus"));
}

#[test]
fn config_file_sets_bins_and_errors_name_key_and_line() {
    let dir = scratch("config");
    let mrn = dir.join("mrn.toml");
    std::fs::write(&mrn, "# MRN grains\nna = 3\n").unwrap();
    let csv = stdout_csv(&[
        "table",
        "-q",
        "--preset",
        "vsT",
        "--config",
        mrn.to_str().unwrap(),
        "--columns",
        "grains",
    ]);
    assert_eq!(csv.header.len(), 9);
    assert_eq!(csv.header[8], "n_gneg_3");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "use_hall = false\nzeta_cgs_bogus = 1e-17\n").unwrap();
    let out = nimhd(&["table", "--config", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("zeta_cgs_bogus") && err.contains("line 2"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    let invalid = dir.join("invalid.toml");
    std::fs::write(&invalid, "\nfdg = -0.5\n").unwrap();
    let out = nimhd(&["table", "--config", invalid.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("fdg") && err.contains("line 2"), "{err}");
}

#[test]
fn unusable_files_fail_with_their_name_and_leave_no_output() {
    let dir = scratch("errors");
    let missing = dir.join("no_such_points.csv");
    let out = nimhd(&["table", "--points", missing.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no_such_points.csv"));

    let nocol = dir.join("nocol.csv");
    std::fs::write(&nocol, "rho_cgs,T_K\n1e-12,10\n").unwrap();
    let output = dir.join("out.csv");
    let out = nimhd(&[
        "table",
        "--points",
        nocol.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("nocol.csv") && err.contains("B_G"), "{err}");

    let text = dir.join("text.csv");
    std::fs::write(&text, "rho_cgs,T_K,B_G\n1e-12,10,1e-3\n1e-12,ten,1e-3\n").unwrap();
    let out = nimhd(&[
        "table",
        "--points",
        text.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("text.csv") && err.contains("line 3") && err.contains("T_K"),
        "{err}"
    );

    let out = nimhd(&[
        "table",
        "--config",
        dir.join("absent.toml").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("absent.toml"));

    let out = nimhd(&["table", "--rho", "1e-12:0:3"]);
    assert_eq!(out.status.code(), Some(2));
    // No output and no temporary file left behind by any failed run.
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("out.csv"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn output_dash_is_stdout_and_files_are_complete() {
    let dir = scratch("output");
    let file = dir.join("t.csv");
    let out = nimhd(&[
        "table",
        "-q",
        "--preset",
        "vsT",
        "-o",
        file.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    assert!(out.stdout.is_empty());
    let to_file = std::fs::read_to_string(&file).unwrap();
    let out = nimhd(&["table", "-q", "--preset", "vsT", "-o", "-"]);
    assert_eq!(String::from_utf8(out.stdout).unwrap(), to_file);
    // Thread count changes nothing.
    let out = nimhd(&["table", "-q", "--preset", "vsT", "--threads", "1"]);
    assert_eq!(String::from_utf8(out.stdout).unwrap(), to_file);
}

#[test]
fn help_documents_every_column_with_its_unit() {
    let out = nimhd(&["table", "--help"]);
    assert!(out.status.success());
    let help = String::from_utf8(out.stdout).unwrap();
    let columns = &help[help.find("\nColumns").expect("a Columns section in --help")..];
    let all = stdout_csv(&["table", "-q", "--preset", "vsT", "--columns", "all"]);
    for name in &all.header {
        let generic = name
            .strip_suffix("_1")
            .filter(|s| s.starts_with("n_g"))
            .map(|s| format!("{s}_j"))
            .unwrap_or_else(|| name.clone());
        let line = columns
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{generic} ")))
            .unwrap_or_else(|| panic!("column {name} not documented in --help"));
        assert!(
            line.contains('[') && line.contains(']'),
            "no unit for {name}: {line}"
        );
    }
    for preset in ["vsrho", "vsT", "baro", "phase", "phaseB", "phaseT", "zeta"] {
        assert!(
            help.contains(&format!("  {preset} ")),
            "preset {preset} not in --help"
        );
    }
}

#[test]
fn large_table_off_a_terminal_prints_only_the_summary() {
    // 21 000 rows: above the progress-bar threshold, but stderr is a pipe here, so no bar.
    let out = nimhd(&[
        "table",
        "--rho",
        "1e-20:1e-4:150",
        "--temp",
        "10:1e4:140",
        "--columns",
        "eta",
    ]);
    assert!(out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("nimhd table: 21000 rows (0 rejected"),
        "{err}"
    );
    assert_eq!(
        String::from_utf8(out.stdout).unwrap().lines().count(),
        21001
    );
}

#[test]
fn warm_run_goes_on_past_rejected_rows() {
    let dir = scratch("warm_bad");
    let input = dir.join("in.csv");
    std::fs::write(
        &input,
        "rho_cgs,T_K,B_G\n1e-14,15,1e-4\n1e-13,inf,1e-4\n1e-12,20,-1\n1e-12,20,1e-3\n",
    )
    .unwrap();
    let csv = stdout_csv(&["table", "-q", "--warm", "--points", input.to_str().unwrap()]);
    assert_eq!(csv.rows.len(), 4);
    assert!(csv.get(1, "error").contains("T"));
    assert!(csv.get(2, "error").contains("B"));
    // The library sees the same sequence with one state; rejected calls leave the state alone.
    let nicil = Nicil::new(Config::default()).unwrap();
    let mut state = nicil.new_state();
    for (row, (rho, t, b)) in [(0, (1e-14, 15.0, 1e-4)), (3, (1e-12, 20.0, 1e-3))] {
        if row == 3 {
            assert!(nicil
                .update(1e-13, f64::INFINITY, 1e-4, &mut state)
                .is_err());
            assert!(nicil.update(1e-12, 20.0, -1.0, &mut state).is_err());
        }
        let out = nicil.update(rho, t, b, &mut state).unwrap();
        check_row_against_library(&csv, row, &out, &nicil, rho, t);
    }
}

#[test]
fn readme_section_documents_every_column() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let start = readme
        .find("\n## nimhd table")
        .expect("README has a `## nimhd table` section");
    let section = &readme[start..];
    let all = stdout_csv(&["table", "-q", "--preset", "vsT", "--columns", "all"]);
    for name in &all.header {
        let generic = name
            .strip_suffix("_1")
            .filter(|s| s.starts_with("n_g"))
            .map(|s| format!("{s}_j"))
            .unwrap_or_else(|| name.clone());
        assert!(
            section.contains(&format!("`{generic}`")),
            "README lacks column {name}"
        );
    }
}

/// `--table` (table mode, `--interp`): the saved table reloads to the same rows (`--table-load`), and
/// at the default resolution η is within 1e-3 of the exact solve (the goal the default meets on every
/// truth row; BENCHMARKS.md has the error against the truth tables).
#[test]
fn interp_table_mode_round_trips_and_is_close_to_exact() {
    let dir = scratch("interp");
    let (table, a, b) = (dir.join("t.toml"), dir.join("a.csv"), dir.join("b.csv"));
    let grid = [
        "--rho",
        "1e-15:1e-10:6",
        "--temp",
        "12:150:5",
        "--columns",
        "inputs,eta",
        "-q",
    ];
    let run = |extra: &[&str], out: &PathBuf| {
        let mut args = vec!["table"];
        args.extend_from_slice(&grid);
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", out.to_str().unwrap()]);
        let o = nimhd(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        Csv::parse(&std::fs::read_to_string(out).unwrap())
    };
    let t = table.to_str().unwrap();
    let interp = run(&["--table", "--table-save", t], &a);
    let loaded = run(&["--table-load", t], &b);
    assert_eq!(interp.rows, loaded.rows);
    let exact = run(&[], &dir.join("exact.csv"));
    let mut worst: f64 = 0.0;
    for (r, e) in interp.rows.iter().zip(&exact.rows) {
        for c in ["eta_ohm", "eta_hall", "eta_ambi"] {
            let (x, y): (f64, f64) = (
                r[interp.col(c)].parse().unwrap(),
                e[exact.col(c)].parse().unwrap(),
            );
            worst = worst.max((x - y).abs() / y.abs());
        }
    }
    eprintln!(
        "--table against the exact solve: worst relative error in eta {worst:.2e} (bound 1e-3)"
    );
    assert!(worst < 1e-3);
    // Columns the table does not hold are empty in its rows (itry = -3), not 0.
    let out = nimhd(&[
        "table",
        "--rho",
        "1e-14:1e-12:3",
        "--temp",
        "20",
        "--columns",
        "eta_ohm,n_H2,zeta,n_e,itry",
        "--table",
        "-q",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let c = Csv::parse(&String::from_utf8_lossy(&out.stdout));
    assert_eq!(c.rows.len(), 3);
    for r in &c.rows {
        assert_eq!(r[c.col("itry")], "-3", "{r:?}");
        assert_eq!(
            (r[c.col("n_H2")].as_str(), r[c.col("zeta")].as_str()),
            ("", ""),
            "{r:?}"
        );
        assert!(r[c.col("n_e")].parse::<f64>().unwrap() > 0.0, "{r:?}");
    }
}
