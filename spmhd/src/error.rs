//! Errors of the SPMHD harness. Every variant names the value that was wrong.
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SpmhdError {
    #[error("invalid parameter `{key}` = {value}: {why}")]
    InvalidParameter {
        key: String,
        value: String,
        why: String,
    },
    #[error("particle {index}: {what} = {value} is not physical")]
    BadParticle {
        index: usize,
        what: &'static str,
        value: f64,
    },
    #[error(
        "h-rho iteration did not converge for particle {index} after {iterations} iterations \
         (h = {h}, relative change {change})"
    )]
    DensityNotConverged {
        index: usize,
        iterations: usize,
        h: f64,
        change: f64,
    },
    #[error(
        "periodic box side {side} along axis {axis} is smaller than twice the kernel reach {reach}: \
         a particle would see its own image"
    )]
    BoxTooSmall { axis: usize, side: f64, reach: f64 },
    #[error("timestep {dt} at t = {time} is not positive and finite (limit: {limit})")]
    BadTimestep {
        dt: f64,
        time: f64,
        limit: &'static str,
    },
    #[error(
        "divergence error h|div B|/|B| {which} = {value} exceeds the stop threshold {threshold}"
    )]
    DivergenceError {
        which: &'static str,
        value: f64,
        threshold: f64,
    },
    #[error("scene: {0}")]
    Scene(String),
    #[error("dump {path}: {why}")]
    Dump { path: String, why: String },
    #[error("i/o on {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

pub type Result<T> = std::result::Result<T, SpmhdError>;

/// Helper: build an [`SpmhdError::InvalidParameter`].
pub fn invalid(key: &str, value: impl std::fmt::Display, why: &str) -> SpmhdError {
    SpmhdError::InvalidParameter {
        key: key.to_string(),
        value: value.to_string(),
        why: why.to_string(),
    }
}
