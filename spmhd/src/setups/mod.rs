//! Initial conditions, one family per file, and the scene's `[setup]` table.
pub mod lattice;
pub mod mhd1d;
pub mod shock_tube;
pub mod vortices;
pub mod waves;

use crate::error::Result;
use crate::neighbours::Domain;
use crate::particles::Particles;
use crate::physics::Physics;
use serde::{Deserialize, Serialize};

/// The `[setup]` table of a scene (`type = "..."`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Setup {
    /// Standing Alfvén wave in the close-packed wave-damping box (spec §9.1(a); the benchmark).
    StandingAlfven {
        nx: usize,
        #[serde(default = "amp_small")]
        amplitude: f64,
        #[serde(default = "one")]
        bx: f64,
    },
    /// Circularly polarised Alfvén wave (Tóth 2000), exact non-linear solution.
    CircularAlfven {
        nx: usize,
        #[serde(default = "six")]
        ny: usize,
        #[serde(default = "amp_big")]
        amplitude: f64,
        #[serde(default = "p_toth")]
        pressure: f64,
    },
    /// Orszag–Tang vortex in a thin periodic slab.
    OrszagTang {
        nx: usize,
        #[serde(default = "six")]
        nz: usize,
    },
    /// MHD shock tube (Brio–Wu) in a doubly periodic tube, with a 1D reference solution.
    ShockTube {
        problem: shock_tube::TubeProblem,
        nx: usize,
        #[serde(default = "eight")]
        nt: usize,
    },
    /// Current-loop advection (Gardiner & Stone 2005).
    CurrentLoop {
        nx: usize,
        #[serde(default = "six")]
        nz: usize,
    },
}

fn amp_small() -> f64 {
    0.01
}
fn amp_big() -> f64 {
    0.1
}
fn one() -> f64 {
    1.0
}
fn six() -> usize {
    6
}
fn eight() -> usize {
    8
}
fn p_toth() -> f64 {
    0.1
}

impl Setup {
    pub fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        match *self {
            Setup::StandingAlfven { nx, amplitude, bx } => {
                waves::standing_alfven(nx, amplitude, bx, physics)
            }
            Setup::CircularAlfven {
                nx,
                ny,
                amplitude,
                pressure,
            } => waves::circular_alfven(nx, ny, amplitude, pressure, physics),
            Setup::OrszagTang { nx, nz } => vortices::orszag_tang(nx, nz, physics),
            Setup::CurrentLoop { nx, nz } => vortices::current_loop(nx, nz, physics),
            Setup::ShockTube { problem, nx, nt } => {
                shock_tube::shock_tube(problem, nx, nt, physics)
            }
        }
    }

    /// Errors against the known solution at time t, as (quantity, value); empty if none is known.
    /// `initial` is the state at t = 0 where the error is relative to it.
    pub fn errors(
        &self,
        p: &Particles,
        t: f64,
        initial: &crate::diagnostics::Energies,
    ) -> Vec<(String, f64)> {
        match *self {
            Setup::StandingAlfven { amplitude, bx, .. } => {
                let m = p.mhd.as_ref().expect("MHD");
                let rms = (m.b.iter().map(|b| b[2] * b[2]).sum::<f64>() / p.len() as f64).sqrt();
                let exact = waves::standing_alfven_bz_rms(amplitude, bx, t);
                vec![
                    ("bz_rms".into(), rms),
                    ("bz_rms_exact_undamped".into(), exact),
                    ("bz_rms_abs".into(), (rms - exact).abs()),
                ]
            }
            Setup::CircularAlfven { amplitude, .. } => {
                vec![("by_l1".into(), waves::circular_alfven_l1(p, amplitude, t))]
            }
            Setup::CurrentLoop { .. } => {
                let e = crate::diagnostics::energies(p);
                vec![(
                    "emag_lost_fraction".into(),
                    1.0 - e.magnetic / initial.magnetic,
                )]
            }
            Setup::OrszagTang { .. } => Vec::new(),
            Setup::ShockTube { problem, .. } => match shock_tube::tube_errors(problem, p, t) {
                Ok(e) => e,
                Err(e) => vec![(format!("reference failed: {e}"), f64::NAN)],
            },
        }
    }
}
