//! `nimhd render`: PNG and SVG of a Phantom-format dump written by `spmhd::io::phantom`, the CSV of
//! the pixels against the analytic column density of a single particle, and the error cases (bad
//! extension, an array the dump does not hold, a file that is not a dump) leaving no image behind.
use spmhd::io::phantom::{GasDump, GasSlices, MhdSlices, RunValues, Units};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn nimhd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nimhd"))
        .args(args)
        .output()
        .expect("run nimhd")
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("cli_render_{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A dump of `x` with h = 0.3, m = 0.01 each and a uniform field B = (1, 2, 0).
fn write_dump(path: &Path, x: &[[f64; 3]]) {
    let n = x.len();
    let h = vec![0.3; n];
    let m = vec![0.01; n];
    let b = vec![[1.0, 2.0, 0.0]; n];
    let zero = vec![0.0; n];
    let run = RunValues {
        hfact: 1.2,
        units: Units {
            udist: 1e16,
            umass: 2e33,
            utime: 1e12,
        },
        ..RunValues::default()
    };
    let dump = GasDump::build(
        &run,
        &GasSlices {
            x,
            v: &b,
            h: &h,
            mass: &m,
            itype: None,
            pressure: None,
            alpha: None,
            divv: None,
            mhd: Some(MhdSlices {
                b: &b,
                psi: None,
                divb: &zero,
                curlb: &b,
                nonideal: None,
            }),
            sinks: None,
            extra: &[],
        },
    )
    .unwrap();
    dump.write(path).unwrap();
}

fn lattice() -> Vec<[f64; 3]> {
    let mut x = Vec::new();
    for i in 0..6 {
        for j in 0..6 {
            for k in 0..6 {
                x.push([i, j, k].map(|l| (l as f64 - 2.5) * 0.25));
            }
        }
    }
    x
}

#[test]
fn png_and_svg_of_a_dump() {
    let dir = scratch("images");
    let dump = dir.join("cube_00000");
    write_dump(&dump, &lattice());
    let d = dump.to_str().unwrap();
    for (out, extra) in [
        ("col.png", vec![]),
        ("edge.svg", vec!["--axis", "x", "--npix", "40"]),
        ("slice.png", vec!["--slice", "By", "--at", "0.1"]),
        ("rho.png", vec!["--slice", "rho", "--axis", "y"]),
    ] {
        let o = dir.join(out);
        let mut args = vec!["render", d, "-o", o.to_str().unwrap()];
        args.extend(extra);
        let r = nimhd(&args);
        assert!(
            r.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        let bytes = std::fs::read(&o).unwrap();
        if out.ends_with(".png") {
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{out} is not a PNG");
        } else {
            let text = String::from_utf8(bytes).unwrap();
            assert!(text.starts_with("<svg"), "{out}");
            assert!(text.contains("log10 Σ [g cm⁻²]"), "{out}: colour bar label");
        }
    }
}

/// One particle at the origin: Σ at a pixel centre is m/h² F(r/h). At the centre pixel of an odd
/// grid (r = 0) F(0) = 3/(2π) for the cubic kernel, so Σ = m/h² × 3/(2π) with h the dump's real*4
/// h (0.3 rounded to f32).
#[test]
fn csv_holds_the_single_particle_column() {
    let dir = scratch("csv");
    let dump = dir.join("one_00000");
    write_dump(&dump, &[[0.0, 0.0, 0.0]]);
    let (png, csv) = (dir.join("one.png"), dir.join("one.csv"));
    let r = nimhd(&[
        "render",
        dump.to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
        "--data",
        csv.to_str().unwrap(),
        "--extent",
        "-1",
        "1",
        "-1",
        "1",
        "--npix",
        "21",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!((rows.len(), rows[0].len()), (21, 21));
    let h = 0.3f32 as f64;
    let want = 0.01 / (h * h) * 1.5 / std::f64::consts::PI;
    let got = rows[10][10];
    println!("centre pixel Σ = {got:.10e}, m/h² F(0) = {want:.10e}");
    // F is tabulated (4000 points) and interpolated linearly: at q = 0 it is a table point.
    assert!((got / want - 1.0).abs() < 1e-8, "{got} vs {want}");
    // Outside the support (r ≥ 2h = 0.6) nothing.
    assert_eq!(rows[0][0], 0.0);
    // Symmetric about the particle (pixel centres mirror to rounding).
    assert!((rows[10][7] / rows[10][13] - 1.0).abs() < 1e-12);
    assert!((rows[7][10] / rows[10][7] - 1.0).abs() < 1e-12);
}

#[test]
fn errors_name_the_problem_and_leave_no_image() {
    let dir = scratch("errors");
    let dump = dir.join("cube_00000");
    write_dump(&dump, &lattice());
    let d = dump.to_str().unwrap();
    let cases: [(Vec<&str>, &str); 3] = [
        (vec!["-o", "x.jpg"], "must end in .png or .svg"),
        (
            vec!["-o", "x.png", "--slice", "nope"],
            "--slice nope: the dump has no such array",
        ),
        (
            vec!["-o", "x.png", "--extent", "1", "0", "0", "1"],
            "--extent",
        ),
    ];
    for (extra, msg) in cases {
        let mut args = vec!["render", d];
        let extra: Vec<String> = extra
            .iter()
            .map(|a| {
                if a.ends_with(".png") || a.ends_with(".jpg") {
                    dir.join(a).to_string_lossy().into_owned()
                } else {
                    a.to_string()
                }
            })
            .collect();
        args.extend(extra.iter().map(|s| s.as_str()));
        let r = nimhd(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(msg), "{args:?}: {err}");
    }
    assert!(!dir.join("x.png").exists() && !dir.join("x.jpg").exists());
    let not_dump = dir.join("notes.txt");
    std::fs::write(&not_dump, "not a dump").unwrap();
    let r = nimhd(&[
        "render",
        not_dump.to_str().unwrap(),
        "-o",
        dir.join("y.png").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains("notes.txt"), "{err}");
    assert!(!dir.join("y.png").exists());
}

/// The picture does not depend on the number of threads (rows are split into bands; each pixel
/// sums its particles in index order).
#[test]
fn pixels_are_the_same_on_one_and_two_threads() {
    let dir = scratch("threads");
    let dump = dir.join("cube_00000");
    write_dump(&dump, &lattice());
    let csv = |t: &str| {
        let (png, csv) = (dir.join(format!("t{t}.png")), dir.join(format!("t{t}.csv")));
        let r = Command::new(env!("CARGO_BIN_EXE_nimhd"))
            .env("RAYON_NUM_THREADS", t)
            .args([
                "render",
                dump.to_str().unwrap(),
                "-o",
                png.to_str().unwrap(),
                "--data",
                csv.to_str().unwrap(),
                "--npix",
                "64",
            ])
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        std::fs::read(csv).unwrap()
    };
    assert_eq!(csv("1"), csv("2"));
}
