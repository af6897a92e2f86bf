//! Typed errors. Every variant names the offending value so that a caller can act on it.
use thiserror::Error;

/// A rejected configuration: the key (NICIL's own parameter name), its value and why.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ConfigError {
    /// A parameter fails one of NICIL's initialisation checks [V2:665-688].
    #[error("invalid value {value} for `{key}`{}: {reason}", line.map(|l| format!(" (line {l})")).unwrap_or_default())]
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
    /// The TOML text could not be read (syntax, unknown key, wrong type); the message carries line and key.
    #[error("configuration: {0}")]
    Parse(String),
    /// The configuration file could not be read.
    #[error("cannot read configuration file {path}: {message}")]
    Io {
        /// The file's path.
        path: String,
        /// The operating system's message.
        message: String,
    },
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
        /// Temperature [K].
        temperature: f64,
        /// Magnetic field [G].
        b: f64,
    },
    /// The thermal (Saha) electron density did not converge (NICIL's fatal `ierr_neTconv`).
    #[error("thermal ionisation did not converge at rho = {rho:e}, T = {temperature:e}: n_e = {n_e:e} after {iterations} iterations")]
    ThermalNotConverged {
        /// Density [g cm⁻³].
        rho: f64,
        /// Temperature [K].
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
