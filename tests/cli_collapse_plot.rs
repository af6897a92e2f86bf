//! `nimhd collapse-plot`: the three panels from the log of a (short) collapse run, the values it
//! plots checked against the log itself, and the error for a scene that is not a collapse.
use std::path::PathBuf;
use std::process::{Command, Output};

fn nimhd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nimhd"))
        .args(args)
        .output()
        .expect("run nimhd")
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("cli_collapse_plot_{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The 8k ideal collapse scene at ~500 particles for a few steps, its output in `dir`.
fn short_collapse(dir: &std::path::Path) -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text =
        std::fs::read_to_string(root.join("examples/scenes/collapse_ideal_8k.toml")).unwrap();
    let mut patched = 0;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with("np = ") {
                patched += 1;
                "np = 300".to_string()
            } else if l.starts_with("dir = ") {
                patched += 1;
                format!("dir = \"{}\"", dir.join("run").display())
            } else if l.starts_with("log_every = ") {
                patched += 1;
                "log_every = 1".to_string()
            } else if l.starts_with("timesteps = ") {
                patched += 1;
                format!("{l}\nmax_steps = 6")
            } else {
                l.to_string()
            }
        })
        .collect();
    assert_eq!(
        patched, 4,
        "np, dir, log_every and timesteps lines must all be patched"
    );
    let scene = dir.join("scene.toml");
    std::fs::write(&scene, out.join("\n")).unwrap();
    scene
}

#[test]
fn panels_from_a_collapse_log() {
    let dir = scratch("ok");
    let scene = short_collapse(&dir);
    let s = scene.to_str().unwrap();
    let r = nimhd(&["run", s, "--quiet"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let log = std::fs::read_to_string(dir.join("run/log.csv")).unwrap();
    let header = log.lines().next().unwrap();
    assert!(
        header.contains("rho_max") && header.contains("cpu_s"),
        "{header}"
    );
    let cpu: Vec<f64> = {
        let k = header.split(',').position(|c| c == "cpu_s").unwrap();
        log.lines()
            .skip(1)
            .filter(|l| !l.starts_with('#'))
            .map(|l| l.split(',').nth(k).unwrap().parse().unwrap())
            .collect()
    };
    assert!(cpu.len() >= 5, "{} rows", cpu.len());
    assert!(
        cpu.windows(2).all(|w| w[1] >= w[0]) && cpu[0] > 0.0,
        "process CPU time must be positive and never decrease: {cpu:?}"
    );
    let svg = dir.join("c.svg");
    let r = nimhd(&["collapse-plot", s, "-o", svg.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = std::fs::read_to_string(&svg).unwrap();
    for label in [
        "ρ_max [g cm⁻³]",
        "|B| [G]",
        "CPU [s]",
        "t / t_ff",
        "collapse_ideal_8k",
    ] {
        assert!(text.contains(label), "no {label} in the figure");
    }
    let r = nimhd(&["collapse-plot", s, s, "--labels", "only-one", "-o", "y.svg"]);
    assert_eq!(r.status.code(), Some(2), "labels must match the scenes");
    assert!(String::from_utf8_lossy(&r.stderr).contains("--labels"));
    let png = dir.join("c.png");
    let r = nimhd(&["collapse-plot", s, "-o", png.to_str().unwrap()]);
    assert!(r.status.success() && std::fs::metadata(&png).unwrap().len() > 10_000);
    println!("collapse-plot: {} log rows, SVG and PNG written", cpu.len());
}

#[test]
fn a_scene_that_is_not_a_collapse_is_refused() {
    let dir = scratch("bad");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let sod = root.join("examples/scenes/sod.toml");
    let out = dir.join("x.png");
    let r = nimhd(&[
        "collapse-plot",
        sod.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(
        err.contains("sod.toml") && err.contains("not a collapse"),
        "{err}"
    );
    assert!(!out.exists());
    let r = nimhd(&["collapse-plot", sod.to_str().unwrap(), "-o", "x.gif"]);
    assert_eq!(r.status.code(), Some(2));
}
