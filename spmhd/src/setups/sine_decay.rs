//! The `sine_decay` setup (initial conditions and helpers in `waves.rs`).
use super::waves::{sine_amplitude, sine_decay};
use super::{check_nx, Problem};
use crate::config::Physics;
use crate::diagnostics::Energies;
use crate::error::Result;
use crate::neighbours::Domain;
use crate::state::Particles;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// Resistive decay of a sine mode of B_z at rest ([`sine_decay`]).
pub struct SineDecay {
    pub nx: usize,
    /// Close-packed slab this many rows and layers thick, a multiple of 6 (absent: the box).
    #[serde(default)]
    pub slab: Option<usize>,
    #[serde(default = "super::amp_small")]
    pub amplitude: f64,
    #[serde(default)]
    pub bx: f64,
}

impl Problem for SineDecay {
    fn validate(&self) -> Result<()> {
        check_nx(self.nx)
    }
    fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        sine_decay(self.nx, self.slab, self.amplitude, self.bx, physics)
    }
    fn errors(&self, p: &Particles, t: f64, _: &Energies, physics: &Physics) -> Vec<(String, f64)> {
        let amplitude = self.amplitude;
        let eta = super::decay_eta(physics);
        let a = sine_amplitude(p, -0.5);
        let exact = amplitude * (-eta * 4.0 * PI.powi(2) * t).exp();
        vec![
            ("bz_amplitude".into(), a),
            ("bz_amplitude_exact".into(), exact),
            ("bz_amplitude_rel_err".into(), (a - exact).abs() / exact),
        ]
    }
}
