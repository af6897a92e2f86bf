//! Pieces shared by the coefficient subcommands (`table`, `point`): the library from an optional
//! configuration file, and the error type for unusable arguments or input files (exit status 2).
use nicil::{Config, ConfigError, Nicil};
use std::fmt;
use std::path::Path;

/// An argument or input file the program cannot use: a malformed or unreadable configuration or points
/// file, a missing column, a cell that is not a number, an unknown column name. `main` maps it to exit
/// status 2 (as clap does for its own usage errors); every other failure exits with 1.
#[derive(Debug)]
pub struct InputError(pub String);

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

/// Shorthand for an [`InputError`] wrapped in `anyhow`.
pub fn input_error(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(InputError(msg.into()))
}

/// Folds a multi-line TOML diagnostic (position, source excerpt with caret, message) into one line:
/// "line L, column C: message".
fn one_line(msg: &str) -> String {
    let lines: Vec<&str> = msg.lines().map(str::trim).collect();
    let position = lines
        .iter()
        .find_map(|l| l.split_once(" at ").map(|(_, p)| p.to_string()));
    let text: Vec<&str> = lines
        .iter()
        .skip(1)
        .filter(|l| !l.is_empty() && !l.contains('|'))
        .copied()
        .collect();
    match (position, text.is_empty()) {
        (Some(p), false) => format!("{p}: {}", text.join(" ")),
        _ => lines.join(" "),
    }
}

/// Reads `path` as a flat TOML table of NICIL parameter names (over NICIL's defaults), or takes the
/// defaults without a path. Errors name the file, and the key and line where the library knows them.
pub fn load_config(path: Option<&Path>) -> anyhow::Result<Config> {
    let Some(path) = path else {
        return Ok(Config::default());
    };
    let text = std::fs::read_to_string(path).map_err(|e| {
        input_error(format!(
            "cannot read configuration file {}: {e}",
            path.display()
        ))
    })?;
    Config::from_toml_str(&text).map_err(|e| {
        let detail = match &e {
            ConfigError::Parse { message, .. } => one_line(message),
            other => other.to_string(),
        };
        input_error(format!("configuration file {}: {detail}", path.display()))
    })
}

/// The library object for `cfg`; a configuration the library rejects is an input error naming `origin`.
pub fn build(cfg: Config, origin: Option<&Path>) -> anyhow::Result<Nicil> {
    Nicil::new(cfg).map_err(|e| {
        let origin = origin.map_or("default configuration".to_string(), |p| {
            format!("configuration file {}", p.display())
        });
        input_error(format!("{origin}: {e}"))
    })
}

/// `{:e}` prints the shortest decimal that reads back to the same f64 (a full round trip).
pub fn fmt_f64(out: &mut String, v: f64) {
    use std::fmt::Write;
    let _ = write!(out, "{v:e}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_diagnostic_becomes_one_line() {
        let e = Config::from_toml_str("use_hall = false\nbogus_key = 3\n").unwrap_err();
        let ConfigError::Parse { message: m, .. } = &e else {
            panic!("expected a parse error")
        };
        let line = one_line(m);
        assert!(!line.contains('\n'));
        assert!(line.contains("line 2"), "{line}");
        assert!(line.contains("bogus_key"), "{line}");
    }

    #[test]
    fn shortest_round_trip() {
        for v in [
            1e-22,
            0.1 + 0.2,
            1.0000000104436246e1,
            f64::MIN_POSITIVE,
            -3.5,
        ] {
            let mut s = String::new();
            fmt_f64(&mut s, v);
            assert_eq!(s.parse::<f64>().unwrap(), v);
        }
    }
}
