//! The `circular_alfven` setup (initial conditions and helpers in `waves.rs`).
use super::waves::{circular_alfven, circular_alfven_l1};
use super::{check_nx, Problem};
use crate::config::Physics;
use crate::diagnostics::Energies;
use crate::error::Result;
use crate::neighbours::Domain;
use crate::state::Particles;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// Circularly polarised Alfvén wave (Tóth 2000), exact non-linear solution.
pub struct CircularAlfven {
    pub nx: usize,
    #[serde(default = "super::six")]
    pub ny: usize,
    #[serde(default = "super::amp_big")]
    pub amplitude: f64,
    #[serde(default = "super::p_toth")]
    pub pressure: f64,
}

impl Problem for CircularAlfven {
    fn validate(&self) -> Result<()> {
        check_nx(self.nx)
    }
    fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        circular_alfven(self.nx, self.ny, self.amplitude, self.pressure, physics)
    }
    fn errors(&self, p: &Particles, t: f64, _: &Energies, _: &Physics) -> Vec<(String, f64)> {
        vec![("by_l1".into(), circular_alfven_l1(p, self.amplitude, t))]
    }
}
