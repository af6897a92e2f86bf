//! The committed C header must be what cbindgen generates from the current source.
//! Regenerate with `NICIL_UPDATE_HEADER=1 cargo test -p nicil-capi --test header`.
use std::path::Path;

#[test]
fn committed_header_is_up_to_date() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(dir)
        .with_config(config)
        .generate()
        .expect("cbindgen failed")
        .write(&mut generated);
    let generated = String::from_utf8(generated).expect("utf-8 header");
    let path = dir.join("include/nicil.h");
    if std::env::var_os("NICIL_UPDATE_HEADER").is_some() {
        std::fs::write(&path, &generated).expect("write header");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "include/nicil.h is out of date: run NICIL_UPDATE_HEADER=1 cargo test -p nicil-capi --test header"
    );
}
