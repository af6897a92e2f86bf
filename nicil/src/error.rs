//! Typed errors. Every variant names the offending value so that a caller can act on it.
use thiserror::Error;

/// A rejected configuration: the key (NICIL's own parameter name), its value and why.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub enum ConfigError {
    /// A parameter fails one of NICIL's initialisation checks [V2:665-688].
    Invalid {
        /// NICIL's name of the parameter.
        key: &'static str,
        /// The rejected value as written.
        value: String,
        /// The check it fails.
        reason: &'static str,
        /// Line of the TOML text that set it, if it came from TOML.
        line: Option<usize>,
    },
    /// The TOML text could not be read or written (syntax, unknown key, wrong type); the message
    /// carries line and key, and [`std::error::Error::source`] is the parser's own error.
    Parse {
        /// The parser's message (multi-line for TOML: the offending line and a caret).
        message: String,
        /// The parser's error (`toml::de::Error`, `toml::ser::Error`), shared so that the error stays
        /// `Clone`; None where the message is all there is.
        source: Option<std::sync::Arc<dyn std::error::Error + Send + Sync + 'static>>,
    },
    /// The configuration file could not be read; [`std::error::Error::source`] is the `std::io::Error`.
    Io {
        /// The file's path.
        path: String,
        /// The operating system's message.
        message: String,
        /// The error the read returned (shared, so that the error stays `Clone`).
        source: std::sync::Arc<std::io::Error>,
    },
}

impl ConfigError {
    /// A [`ConfigError::Parse`] carrying the parser's error as its source.
    pub fn parse<E: std::error::Error + Send + Sync + 'static>(e: E) -> ConfigError {
        ConfigError::Parse {
            message: e.to_string(),
            source: Some(std::sync::Arc::new(e)),
        }
    }
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ConfigError::Invalid {
                key,
                value,
                reason,
                line,
            } => {
                write!(f, "invalid value {value} for `{key}`")?;
                if let Some(l) = line {
                    write!(f, " (line {l})")?;
                }
                write!(f, ": {reason}")
            }
            ConfigError::Parse { message, .. } => write!(f, "configuration: {message}"),
            ConfigError::Io { path, message, .. } => {
                write!(f, "cannot read configuration file {path}: {message}")
            }
        }
    }
}

impl std::error::Error for ConfigError {
    /// The `std::io::Error` of [`ConfigError::Io`] and the parser's error of [`ConfigError::Parse`]
    /// (downcastable to them); none for the others.
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ConfigError::Io { source, .. } => Some(source.as_ref()),
            ConfigError::Parse {
                source: Some(s), ..
            } => Some(s.as_ref()),
            _ => None,
        }
    }
}

/// Equal if the variant and its fields are; two I/O errors compare by path, message and error kind.
impl PartialEq for ConfigError {
    fn eq(&self, other: &Self) -> bool {
        use ConfigError::*;
        match (self, other) {
            (
                Invalid {
                    key: a,
                    value: b,
                    reason: c,
                    line: d,
                },
                Invalid {
                    key: e,
                    value: g,
                    reason: h,
                    line: i,
                },
            ) => (a, b, c, d) == (e, g, h, i),
            (Parse { message: a, .. }, Parse { message: b, .. }) => a == b,
            (
                Io {
                    path: a,
                    message: b,
                    source: c,
                },
                Io {
                    path: d,
                    message: e,
                    source: g,
                },
            ) => (a, b, c.kind()) == (d, e, g.kind()),
            _ => false,
        }
    }
}

/// An input or a solve the library refuses to turn into a number.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum NicilError {
    /// ρ ≤ 0, T < 0, B < 0, or a NaN or infinite input.
    #[error("invalid input {name} = {value:?}: {reason}")]
    InvalidInput {
        /// The input's name (`rho`, `T`, `B`, …).
        name: &'static str,
        /// Its value.
        value: f64,
        /// The rule it breaks.
        reason: &'static str,
    },
    /// The caller's state was built for a different number of grain bins.
    #[error("ionisation state holds {found} network unknowns but this library needs {expected} (na = {na})")]
    StateSize {
        /// Length of the state passed in.
        found: usize,
        /// Length this library needs.
        expected: usize,
        /// This library's number of grain bins.
        na: usize,
    },
    /// Per-bin dust fractions: wrong count, or a value outside [0, 1).
    #[error("dust fractions: {reason} (got {value:?} at bin {bin})")]
    DustFraction {
        /// Index of the offending bin (the count received, for a wrong count).
        bin: usize,
        /// The offending value.
        value: f64,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A result came out NaN or infinite (a bug or an input far outside the physics' range).
    #[error("non-finite {quantity} at rho = {rho:e}, T = {temperature:e}, B = {b:e}")]
    NonFinite {
        /// The quantity that came out non-finite.
        quantity: &'static str,
        /// Density [g cm⁻³].
        rho: f64,
        /// Temperature \[K\].
        temperature: f64,
        /// Magnetic field \[G\].
        b: f64,
    },
    /// The thermal (Saha) electron density did not converge (NICIL's fatal `ierr_neTconv`).
    #[error("thermal ionisation did not converge at rho = {rho:e}, T = {temperature:e}: n_e = {n_e:e} after {iterations} iterations")]
    ThermalNotConverged {
        /// Density [g cm⁻³].
        rho: f64,
        /// Temperature \[K\].
        temperature: f64,
        /// Last electron density [cm⁻³].
        n_e: f64,
        /// Iterations used.
        iterations: usize,
    },
}

/// Checks that `value` is finite; `name` is the caller-facing name of the input.
pub(crate) fn finite(name: &'static str, value: f64) -> Result<f64, NicilError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(NicilError::InvalidInput {
            name,
            value,
            reason: "must be finite",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error;

    /// An unreadable file's error keeps the `std::io::Error` as its source (kind intact), a TOML
    /// error the parser's; the errors that wrap nothing have none.
    #[test]
    #[cfg(feature = "toml")]
    fn config_errors_keep_their_source() {
        let missing = std::env::temp_dir().join("nicil-no-such-dir/none.toml");
        let e = crate::Config::from_toml_file(&missing).unwrap_err();
        let io = e
            .source()
            .and_then(|s| s.downcast_ref::<std::io::Error>())
            .expect("the io::Error as source");
        assert_eq!(io.kind(), std::io::ErrorKind::NotFound);
        assert!(e.to_string().contains("none.toml"), "{e}");
        assert_eq!(e.clone(), e);
        // A TOML error keeps the parser's error (with its span) as source, also through a file.
        let bad = crate::Config::from_toml_str("use_hall = false\nbogus_key = 3\n").unwrap_err();
        let de = bad
            .source()
            .and_then(|s| s.downcast_ref::<toml::de::Error>())
            .expect("the toml::de::Error as source");
        assert!(
            de.span().is_some() && bad.to_string().contains("bogus_key"),
            "{bad}"
        );
        let file = std::env::temp_dir().join(format!("nicil-bad-{}.toml", std::process::id()));
        std::fs::write(&file, "bogus_key = 3\n").unwrap();
        let e = crate::Config::from_toml_file(&file).unwrap_err();
        std::fs::remove_file(&file).ok();
        assert!(e.to_string().contains("nicil-bad-"), "{e}");
        assert!(e.source().is_some_and(|s| s.is::<toml::de::Error>()), "{e}");
        let invalid = ConfigError::Invalid {
            key: "na",
            value: "-3".into(),
            reason: "r",
            line: Some(2),
        };
        assert_eq!(invalid.to_string(), "invalid value -3 for `na` (line 2): r");
        assert!(invalid.source().is_none());
    }
}
