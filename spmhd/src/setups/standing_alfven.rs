//! The `standing_alfven` setup (initial conditions and helpers in `waves.rs`).
use super::waves::{damped_bz_rms, standing_alfven, standing_alfven_bz_rms};
use super::{check_nx, Problem};
use crate::config::Physics;
use crate::diagnostics::Energies;
use crate::error::Result;
use crate::neighbours::Domain;
use crate::state::Particles;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// Standing Alfvén wave in the close-packed wave-damping box (spec §9.1(a); the benchmark).
pub struct StandingAlfven {
    pub nx: usize,
    #[serde(default = "super::amp_small")]
    pub amplitude: f64,
    #[serde(default = "super::one")]
    pub bx: f64,
}

impl Problem for StandingAlfven {
    fn validate(&self) -> Result<()> {
        check_nx(self.nx)
    }
    fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        standing_alfven(self.nx, self.amplitude, self.bx, physics)
    }
    /// B_z,rms against the damped solution with η = η_O + η_A of a (semi-)constant scene (both
    /// act on B_z here since J ⊥ B): `Bz_rms` with Phantom's test formula, `Bz_rms_exact` with
    /// the exact linear solution (Phantom's wave-damping L2, spec §9.1(a)).
    fn samples(&self, p: &Particles, t: f64, physics: &Physics) -> Vec<(&'static str, f64)> {
        let Some(m) = p.mhd.as_ref() else {
            return Vec::new();
        };
        let (amplitude, bx) = (self.amplitude, self.bx);
        let eta = super::wave_eta(physics, bx);
        let rms = (m.b.iter().map(|b| b[2] * b[2]).sum::<f64>() / p.len() as f64).sqrt();
        vec![
            ("Bz_rms", damped_bz_rms(amplitude, bx, eta, t, true) - rms),
            (
                "Bz_rms_exact",
                damped_bz_rms(amplitude, bx, eta, t, false) - rms,
            ),
        ]
    }
    fn errors(&self, p: &Particles, t: f64, _: &Energies, _: &Physics) -> Vec<(String, f64)> {
        let m = p.mhd.as_ref().expect("MHD");
        let rms = (m.b.iter().map(|b| b[2] * b[2]).sum::<f64>() / p.len() as f64).sqrt();
        let exact = standing_alfven_bz_rms(self.amplitude, self.bx, t);
        vec![
            ("bz_rms".into(), rms),
            ("bz_rms_exact_undamped".into(), exact),
            ("bz_rms_abs".into(), (rms - exact).abs()),
        ]
    }
}
