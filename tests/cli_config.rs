//! `nimhd config`: the printed defaults are a complete, valid configuration equal to NICIL's defaults, and
//! `--check` accepts good files and rejects bad ones with exit status 2.
use std::process::{Command, Output};

fn nimhd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nimhd"))
        .args(args)
        .output()
        .expect("run nimhd")
}

#[test]
fn defaults_round_trip_and_check() {
    let out = nimhd(&["config", "--defaults"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.lines()
            .filter(|l| l.contains(" = ") && !l.starts_with('#'))
            .count()
            >= 40
    );
    let cfg = nicil::Config::from_toml_str(&text).unwrap();
    assert_eq!(cfg, nicil::Config::default());

    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_config");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("defaults.toml");
    std::fs::write(&file, &text).unwrap();
    let ok = nimhd(&["config", "--check", file.to_str().unwrap()]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    // The shipped example configurations are valid.
    for name in ["mrn10.toml", "ohm_only.toml"] {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/").to_string() + name;
        let ok = nimhd(&["config", "--check", &path]);
        assert!(
            ok.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&ok.stderr)
        );
    }
    // A value of the wrong type: one line naming the file, the key and the line.
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "na = 1\nzeta_cgs = \"high\"\n").unwrap();
    let out = nimhd(&["config", "--check", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("line 2"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}
