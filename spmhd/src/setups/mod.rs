//! Initial conditions, one family per file, and the scene's `[setup]` table.
pub mod collapse_ics;
pub mod cshock;
pub mod cshock_reference;
pub mod freefall_reference;
pub mod hall_shock;
pub mod hall_shock_reference;
pub mod lattice;
pub mod mhd1d;
pub mod shock_tube;
pub mod sphere_in_box;
pub mod vortices;
pub mod waves;

use crate::error::{invalid, Result};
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
    /// Hall-effect standing shock with boundary particles (spec §9.1(b), `hall_shock`):
    /// n_x particles on the left state's 0.75, x ∈ [−0.75, x_right].
    HallShock {
        #[serde(default = "thirty_two")]
        nx: usize,
        #[serde(default = "x_right_hall")]
        x_right: f64,
    },
    /// Ambipolar C-shock from colliding flows (Phantom `nimhdshock` case 7, spec §9.3, `cshock`):
    /// dx = 4e6/n_x, x ∈ [−x_max, x_max], a `section` × `section` close-packed cross-section.
    Cshock {
        #[serde(default = "two_hundred")]
        nx: usize,
        #[serde(default = "x_max_cshock")]
        x_max: f64,
        #[serde(default = "twelve")]
        section: usize,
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
    /// Resistive decay of a sine mode of B_z at rest (`waves::sine_decay`).
    SineDecay {
        nx: usize,
        /// Close-packed slab this many rows and layers thick, a multiple of 6 (absent: the box).
        #[serde(default)]
        slab: Option<usize>,
        #[serde(default = "amp_small")]
        amplitude: f64,
        #[serde(default)]
        bx: f64,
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
fn thirty_two() -> usize {
    32
}
fn x_right_hall() -> f64 {
    2.501
}
fn two_hundred() -> usize {
    200
}
fn twelve() -> usize {
    12
}
/// Phantom's 4e6 + 4.45 t_max for t_max = 4e6.
fn x_max_cshock() -> f64 {
    2.18e7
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
            Setup::SineDecay {
                nx,
                slab,
                amplitude,
                bx,
            } => waves::sine_decay(nx, slab, amplitude, bx, physics),
            Setup::ShockTube { problem, nx, nt } => {
                shock_tube::shock_tube(problem, nx, nt, physics)
            }
            Setup::HallShock { nx, x_right } => hall_shock::hall_shock(nx, x_right, physics),
            Setup::Cshock { nx, x_max, section } => cshock::cshock(nx, x_max, section, physics),
        }
    }

    /// Per-step samples (name, analytic − numerical) whose root mean square over the steps is
    /// reported as `L2_<name>` (Phantom's wave-damping L2, spec §9.1(a)). The standing Alfvén wave
    /// samples B_z,rms against the damped solution with η = η_O + η_A of a (semi-)constant scene
    /// (both act on B_z here since J ⊥ B): `Bz_rms` with Phantom's test formula, `Bz_rms_exact`
    /// with the exact linear solution.
    pub fn samples(&self, p: &Particles, t: f64, physics: &Physics) -> Vec<(&'static str, f64)> {
        match *self {
            Setup::StandingAlfven { amplitude, bx, .. } => {
                let Some(m) = p.mhd.as_ref() else {
                    return Vec::new();
                };
                let eta = wave_eta(physics, bx);
                let rms = (m.b.iter().map(|b| b[2] * b[2]).sum::<f64>() / p.len() as f64).sqrt();
                vec![
                    (
                        "Bz_rms",
                        waves::damped_bz_rms(amplitude, bx, eta, t, true) - rms,
                    ),
                    (
                        "Bz_rms_exact",
                        waves::damped_bz_rms(amplitude, bx, eta, t, false) - rms,
                    ),
                ]
            }
            _ => Vec::new(),
        }
    }

    /// Errors against the known solution at time t, as (quantity, value); empty if none is known.
    /// `initial` is the state at t = 0 where the error is relative to it.
    pub fn errors(
        &self,
        p: &Particles,
        t: f64,
        initial: &crate::diagnostics::Energies,
        physics: &Physics,
    ) -> Vec<(String, f64)> {
        match *self {
            Setup::SineDecay { amplitude, bx, .. } => {
                let eta = decay_eta(physics, amplitude, bx);
                let x0 = -0.5;
                let a = waves::sine_amplitude(p, x0);
                let exact = amplitude * (-eta * 4.0 * std::f64::consts::PI.powi(2) * t).exp();
                vec![
                    ("bz_amplitude".into(), a),
                    ("bz_amplitude_exact".into(), exact),
                    ("bz_amplitude_rel_err".into(), (a - exact).abs() / exact),
                ]
            }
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
            Setup::HallShock { nx, .. } => {
                let prof = hall_shock_reference::spec_profile(1e-4);
                let table = hall_shock_reference::HallTable::from_profile(&prof);
                // Density-crossing bins one left-lattice spacing wide (0.75/n_x).
                hall_shock::hall_errors(p, &table, &prof, -hall_shock::X_LEFT / nx as f64)
            }
            Setup::Cshock { nx, .. } => match cshock::reference(physics) {
                Some(prof) => cshock::cshock_errors(p, t, &prof, cshock::X0 / nx as f64),
                None => vec![(
                    "reference needs isothermal eos and semi-constant C_AD".into(),
                    f64::NAN,
                )],
            },
            Setup::ShockTube { problem, .. } => match shock_tube::tube_errors(problem, p, t) {
                Ok(e) => e,
                Err(e) => vec![(format!("reference failed: {e}"), f64::NAN)],
            },
        }
    }
}

/// η acting on B_z of the standing wave (B = B_x x̂, ρ = 1, J ∥ ŷ): η_O + η_A, with η_A = C_AD B_x²
/// in semi-constant mode; 0 without non-ideal terms or with the network.
pub fn wave_eta(physics: &Physics, bx: f64) -> f64 {
    use crate::nonideal::EtaSource;
    match physics
        .mhd
        .as_ref()
        .and_then(|m| m.nonideal.as_ref())
        .map(|n| &n.eta)
    {
        Some(EtaSource::SemiConstant { c_or, c_ad, .. }) => {
            c_or.unwrap_or(0.0) + c_ad.unwrap_or(0.0) * bx * bx
        }
        Some(EtaSource::Constant {
            eta_ohm, eta_ambi, ..
        }) => eta_ohm.unwrap_or(0.0) + eta_ambi.unwrap_or(0.0),
        _ => 0.0,
    }
}

/// η of the sine decay: η_O, plus η_A when it is constant (the semi-constant η_A ∝ |B|² makes the
/// decay non-linear and is left out).
pub fn decay_eta(physics: &Physics, _amplitude: f64, _bx: f64) -> f64 {
    use crate::nonideal::EtaSource;
    match physics
        .mhd
        .as_ref()
        .and_then(|m| m.nonideal.as_ref())
        .map(|n| &n.eta)
    {
        Some(EtaSource::SemiConstant { c_or, .. }) => c_or.unwrap_or(0.0),
        Some(EtaSource::Constant {
            eta_ohm, eta_ambi, ..
        }) => eta_ohm.unwrap_or(0.0) + eta_ambi.unwrap_or(0.0),
        _ => 0.0,
    }
}

/// The error every magnetised setup gives when the scene has no `[physics.mhd]`; `why` names the setup.
pub(crate) fn require_mhd(physics: &Physics, why: &str) -> Result<()> {
    if physics.mhd.is_none() {
        return Err(invalid("physics.mhd", "absent", why));
    }
    Ok(())
}

/// x where the binned profile of the points (x, f) first reaches `level`, scanning in from the
/// largest x (the upstream end of both shock setups): points are binned in x with width `bin`
/// from `origin` (points below it ignored; None: from the smallest x), each bin taken as
/// (mean x, mean f), and the crossing interpolated linearly between the first bin with
/// mean f ≥ `level` and the non-empty bin upstream of it. Mean x rather than the bin centre
/// because the particles crowd towards a bin's dense side. None if no bin reaches `level`.
/// Used to place the steady references at the run's own shock (`cshock`, `hall_shock`).
pub fn binned_crossing(
    pts: &[(f64, f64)],
    level: f64,
    bin: f64,
    origin: Option<f64>,
) -> Option<f64> {
    let lo = origin.unwrap_or_else(|| pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min));
    let kept = || pts.iter().filter(move |p| p.0 >= lo);
    let xmax = kept().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() || !xmax.is_finite() {
        return None;
    }
    let nb = ((xmax - lo) / bin).floor() as usize + 1;
    let (mut sx, mut sf, mut cnt) = (vec![0.0; nb], vec![0.0; nb], vec![0usize; nb]);
    for &(x, f) in kept() {
        let k = (((x - lo) / bin) as usize).min(nb - 1);
        sx[k] += x;
        sf[k] += f;
        cnt[k] += 1;
    }
    let mut prev: Option<(f64, f64)> = None;
    for k in (0..nb).rev() {
        if cnt[k] == 0 {
            continue;
        }
        let (xc, f) = (sx[k] / cnt[k] as f64, sf[k] / cnt[k] as f64);
        if f >= level {
            return Some(match prev {
                Some((xp, fp)) => xc + (xp - xc) * (f - level) / (f - fp),
                None => xc,
            });
        }
        prev = Some((xc, f));
    }
    None
}
