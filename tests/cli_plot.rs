//! `nimhd plot`: valid PNG and SVG files of the requested size with the expected content (curves,
//! axis labels with units, legend, colour maps), and the error cases (bad extension, a figure the scene
//! cannot give) leaving no file behind.
use std::path::PathBuf;
use std::process::{Command, Output};

fn nimhd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nimhd"))
        .args(args)
        .output()
        .expect("run nimhd")
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("cli_plot_{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Width and height from a PNG's signature and IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

fn ok(args: &[&str]) {
    let out = nimhd(args);
    assert!(
        out.status.success(),
        "nimhd {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn png_figures_have_the_requested_size() {
    let dir = scratch("png");
    let eta = dir.join("eta.png");
    ok(&[
        "plot",
        "-o",
        eta.to_str().unwrap(),
        "--width",
        "640",
        "--height",
        "480",
    ]);
    let bytes = std::fs::read(&eta).unwrap();
    assert_eq!(png_size(&bytes), (640, 480));
    assert!(
        bytes.len() > 10_000,
        "suspiciously small image: {} bytes",
        bytes.len()
    );

    let map = dir.join("map.png");
    ok(&[
        "plot",
        "--preset",
        "phase",
        "--rho",
        "1e-20:1:11",
        "--temp",
        "10:1e4:7",
        "-o",
        map.to_str().unwrap(),
    ]);
    assert_eq!(png_size(&std::fs::read(&map).unwrap()), (1500, 520));

    let dens = dir.join("dens.png");
    ok(&[
        "plot",
        "--preset",
        "vsT",
        "--figure",
        "densities",
        "-o",
        dens.to_str().unwrap(),
    ]);
    assert_eq!(png_size(&std::fs::read(&dens).unwrap()), (900, 650));
    // Nothing but the three images in the directory (no temporary files).
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 3);
}

#[test]
fn svg_figures_carry_curves_labels_and_legend() {
    let dir = scratch("svg");
    let eta = dir.join("eta.svg");
    ok(&[
        "plot",
        "--preset",
        "vsrho",
        "-o",
        eta.to_str().unwrap(),
        "--width",
        "800",
        "--height",
        "600",
    ]);
    let svg = std::fs::read_to_string(&eta).unwrap();
    assert!(
        svg.starts_with("<svg width=\"800\" height=\"600\""),
        "{}",
        &svg[..80]
    );
    assert!(svg.trim_end().ends_with("</svg>"));
    for text in ["ρ [g cm⁻³]", "η [cm² s⁻¹]", "η_OR", "η_AD", "η_HE"] {
        assert!(svg.contains(text), "SVG lacks {text}");
    }
    assert!(
        svg.matches("<polyline").count() >= 3,
        "expected at least three curves"
    );

    let zeta = dir.join("zeta.svg");
    ok(&["plot", "--preset", "zeta", "-o", zeta.to_str().unwrap()]);
    assert!(std::fs::read_to_string(&zeta).unwrap().contains("ζ [s⁻¹]"));

    let map = dir.join("map.svg");
    ok(&[
        "plot",
        "--preset",
        "phaseT",
        "--temp",
        "10:1e4:5",
        "--bfield",
        "1e-6:1:4",
        "-o",
        map.to_str().unwrap(),
    ]);
    let svg = std::fs::read_to_string(&map).unwrap();
    assert!(svg.contains("T [K]") && svg.contains("B [G]") && svg.contains("log10 η_OR"));
    // 3 panels of 5 x 4 cells plus the colour bars.
    assert!(svg.matches("<rect").count() >= 3 * 20 + 3 * 100);
}

#[test]
fn unusable_requests_exit_2_and_write_nothing() {
    let dir = scratch("errors");
    let jpg = dir.join("eta.jpg");
    let out = nimhd(&["plot", "-o", jpg.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains(".png or .svg"));
    let png = dir.join("map.png");
    let out = nimhd(&["plot", "--figure", "map", "-o", png.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let out = nimhd(&[
        "plot",
        "--preset",
        "vsT",
        "--rho",
        "1e-13",
        "--temp",
        "30",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "a single point cannot be plotted"
    );
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
}
