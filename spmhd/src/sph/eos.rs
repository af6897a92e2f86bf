//! Equations of state: pressure P and sound speed c_s per particle (Phantom's cons2prim stage).
//!
//! Code units as in Phantom (spec §10): P in units of umass/(udist utime²), μ0 = 1.
use crate::error::{invalid, Result, SpmhdError};
use crate::sph::barotropic::{BarotropicEos, BarotropicParams};
use crate::state::Particles;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Equation of state chosen by a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Eos {
    /// P = c_s² ρ with constant c_s; no energy equation (u is not allocated).
    Isothermal { cs: f64 },
    /// Ideal gas P = (γ − 1) ρ u, c_s = √(γ P/ρ); u is evolved.
    Adiabatic { gamma: f64 },
    /// The piecewise barotropic law used for collapse calculations (Bate, Bonnell & Bromm 2003;
    /// Wurster, Price & Bate 2016 §2; Phantom ieos 8):
    /// P = c_s0² ρ (ρ < ρ₁); P = P(ρ₁)(ρ/ρ₁)^γ₁ (ρ₁ ≤ ρ < ρ₂); P = P(ρ₂)(ρ/ρ₂)^γ₂ (ρ₂ ≤ ρ < ρ₃);
    /// P = P(ρ₃)(ρ/ρ₃)^γ₃ (ρ ≥ ρ₃). Continuous in P; c_s² = γ_i P/ρ in piece i (γ₀ = 1).
    /// Densities in code units; the literature values are 1e-14, 1e-10, 1e-3 g cm⁻³ with
    /// γ = 7/5, 1.1, 5/3 (the defaults of `gamma1..3`).
    Barotropic {
        cs0: f64,
        rho1: f64,
        rho2: f64,
        rho3: f64,
        #[serde(default = "g1")]
        gamma1: f64,
        #[serde(default = "g2")]
        gamma2: f64,
        #[serde(default = "g3")]
        gamma3: f64,
    },
    /// Phantom's `ieos = 8` with the warm-medium transition ([`crate::sph::barotropic`], spec
    /// `collapse.md` §2): `eos = { type = "phantom_barotropic" }`. K = c_s², K₂ = c_s,med² (code
    /// units), the unit density and the thresholds are filled in by a setup that knows them
    /// (`sphere_in_box`, [`crate::setups::Problem::resolve`]); any given here are kept.
    PhantomBarotropic(PhantomBarotropic),
}

/// The `phantom_barotropic` table: what `BarotropicEos::new` needs, each optional until a setup
/// fills it in (a scene without such a setup must give all of them).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhantomBarotropic {
    /// Sound speed of the cold gas, code units (K = cs²).
    #[serde(default)]
    pub cs: Option<f64>,
    /// Sound speed of the warm medium, code units (K₂ = cs_medium²; 0: no medium branch).
    #[serde(default)]
    pub cs_medium: Option<f64>,
    /// Unit density [g cm⁻³] converting the cgs thresholds.
    #[serde(default)]
    pub unit_density: Option<f64>,
    /// Thresholds [g cm⁻³] and exponents (Phantom's `.in` options); absent: Phantom's defaults
    /// with the setup's ρ_crit0.
    #[serde(default)]
    pub params: Option<BarotropicParams>,
}

impl PhantomBarotropic {
    /// The EOS in code units; the error names the first value still missing or out of range.
    pub fn build(&self) -> Result<BarotropicEos> {
        let need = |k: &str, v: Option<f64>| {
            v.ok_or_else(|| {
                invalid(
                    &format!("physics.eos.{k}"),
                    "absent",
                    "needed by phantom_barotropic (the sphere_in_box setup fills it in)",
                )
            })
        };
        let cs = need("cs", self.cs)?;
        let csm = need("cs_medium", self.cs_medium)?;
        let ud = need("unit_density", self.unit_density)?;
        let params = self.params.clone().ok_or_else(|| {
            invalid(
                "physics.eos.params",
                "absent",
                "needed by phantom_barotropic (the sphere_in_box setup fills it in)",
            )
        })?;
        BarotropicEos::new(&params, cs * cs, csm * csm, ud)
    }
}

fn g1() -> f64 {
    1.4
}
fn g2() -> f64 {
    1.1
}
fn g3() -> f64 {
    5.0 / 3.0
}

impl Eos {
    /// True if the internal energy u is evolved.
    pub fn has_energy(&self) -> bool {
        matches!(self, Eos::Adiabatic { .. })
    }

    pub fn validate(&self) -> Result<()> {
        match *self {
            Eos::Isothermal { cs } => {
                if !(cs >= 0.0 && cs.is_finite()) {
                    return Err(invalid("eos.cs", cs, "must be finite and ≥ 0"));
                }
            }
            Eos::Adiabatic { gamma } => {
                if !(gamma > 1.0 && gamma.is_finite()) {
                    return Err(invalid("eos.gamma", gamma, "must be > 1"));
                }
            }
            Eos::Barotropic {
                cs0,
                rho1,
                rho2,
                rho3,
                gamma1,
                gamma2,
                gamma3,
            } => {
                if !(cs0 > 0.0 && cs0.is_finite()) {
                    return Err(invalid("eos.cs0", cs0, "must be > 0"));
                }
                if !(rho1 > 0.0 && rho2 > rho1 && rho3 > rho2 && rho3.is_finite()) {
                    return Err(invalid(
                        "eos.rho1/rho2/rho3",
                        format!("{rho1}/{rho2}/{rho3}"),
                        "must satisfy 0 < rho1 < rho2 < rho3",
                    ));
                }
                for (k, g) in [
                    ("eos.gamma1", gamma1),
                    ("eos.gamma2", gamma2),
                    ("eos.gamma3", gamma3),
                ] {
                    if !(g >= 1.0 && g.is_finite()) {
                        return Err(invalid(k, g, "must be ≥ 1"));
                    }
                }
            }
            Eos::PhantomBarotropic(ref b) => {
                b.build()?;
            }
        }
        Ok(())
    }

    /// (P, c_s) from ρ and (for the adiabatic law) u. `phantom_barotropic` builds its EOS on every
    /// call here (and gives NaN for a bad density or an unfilled table): [`equation_of_state`]
    /// builds it once per pass instead and returns errors.
    #[inline]
    pub fn pressure_soundspeed(&self, rho: f64, u: f64) -> (f64, f64) {
        match *self {
            Eos::Isothermal { cs } => (cs * cs * rho, cs),
            Eos::Adiabatic { gamma } => {
                let p = (gamma - 1.0) * rho * u;
                (p, (gamma * p / rho).max(0.0).sqrt())
            }
            Eos::Barotropic {
                cs0,
                rho1,
                rho2,
                rho3,
                gamma1,
                gamma2,
                gamma3,
            } => {
                let c2 = cs0 * cs0;
                let p1 = c2 * rho1;
                let p2 = p1 * (rho2 / rho1).powf(gamma1);
                let p3 = p2 * (rho3 / rho2).powf(gamma2);
                let (p, g) = if rho < rho1 {
                    (c2 * rho, 1.0)
                } else if rho < rho2 {
                    (p1 * (rho / rho1).powf(gamma1), gamma1)
                } else if rho < rho3 {
                    (p2 * (rho / rho2).powf(gamma2), gamma2)
                } else {
                    (p3 * (rho / rho3).powf(gamma3), gamma3)
                };
                (p, (g * p / rho).sqrt())
            }
            Eos::PhantomBarotropic(ref b) => match b.build().and_then(|e| e.state(rho)) {
                Ok(st) => (st.pressure, st.sound_speed),
                Err(_) => (f64::NAN, f64::NAN),
            },
        }
    }
}

/// P and c_s per particle from the equation of state (Phantom's cons2prim, spec §2).
pub fn equation_of_state(p: &mut Particles, eos: &Eos) -> Result<()> {
    if let Eos::PhantomBarotropic(b) = eos {
        return barotropic_pass(p, &b.build()?);
    }
    let rho = &p.rho;
    let u = p.thermal.as_ref().map(|t| &t.u);
    p.pressure
        .par_iter_mut()
        .zip(p.cs.par_iter_mut())
        .enumerate()
        .for_each(|(i, (pr, cs))| {
            let ui = u.map(|u| u[i]).unwrap_or(0.0);
            let (pp, c) = eos.pressure_soundspeed(rho[i], ui);
            *pr = pp;
            *cs = c;
        });
    if let Some(t) = p.thermal.as_ref() {
        if let Some((i, &ui)) =
            t.u.iter()
                .enumerate()
                .find(|(_, &u)| !(u >= 0.0 && u.is_finite()))
        {
            return Err(SpmhdError::BadParticle {
                index: i,
                what: "u",
                value: ui,
            });
        }
    }
    Ok(())
}

/// P and c_s of every particle from Phantom's ieos 8; the error names the first bad density.
fn barotropic_pass(p: &mut Particles, eos: &BarotropicEos) -> Result<()> {
    let rho = &p.rho;
    let bad = p
        .pressure
        .par_iter_mut()
        .zip(p.cs.par_iter_mut())
        .enumerate()
        .filter_map(|(i, (pr, cs))| match eos.state(rho[i]) {
            Ok(st) => {
                *pr = st.pressure;
                *cs = st.sound_speed;
                None
            }
            Err(_) => Some(i),
        })
        .min();
    match bad {
        Some(i) => Err(SpmhdError::BadParticle {
            index: i,
            what: "rho (barotropic EOS)",
            value: p.rho[i],
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isothermal_and_adiabatic_match_their_laws() {
        let (p, c) = Eos::Isothermal { cs: 0.3 }.pressure_soundspeed(2.0, 0.0);
        assert_eq!((p, c), (0.09 * 2.0, 0.3));
        let (p, c) = Eos::Adiabatic { gamma: 5.0 / 3.0 }.pressure_soundspeed(2.0, 1.5);
        let (pe, ce) = (
            2.0 / 3.0 * 2.0 * 1.5,
            (5.0f64 / 3.0 * 2.0 * 1.5 * 2.0 / 3.0 / 2.0).sqrt(),
        );
        eprintln!("adiabatic P = {p} (exact {pe}), c_s = {c} (exact {ce}); tol 1e-15 relative");
        assert!((p - pe).abs() <= 1e-15 * pe && (c - ce).abs() <= 1e-15 * ce);
    }

    #[test]
    fn barotropic_is_continuous_with_the_stated_exponents() {
        let eos = Eos::Barotropic {
            cs0: 0.2,
            rho1: 1e-4,
            rho2: 1.0,
            rho3: 1e7,
            gamma1: 1.4,
            gamma2: 1.1,
            gamma3: 5.0 / 3.0,
        };
        eos.validate().unwrap();
        // Continuity: P just below and at each threshold, relative jump < 1e-9 (ε = 1e-12 offset).
        for rc in [1e-4, 1.0, 1e7] {
            let (pl, _) = eos.pressure_soundspeed(rc * (1.0 - 1e-12), 0.0);
            let (pr, _) = eos.pressure_soundspeed(rc, 0.0);
            let jump = (pr - pl).abs() / pr;
            eprintln!("barotropic jump at rho = {rc:e}: {jump:.2e} (tol 1e-9)");
            assert!(jump < 1e-9);
        }
        // Local exponent d ln P / d ln ρ in each piece equals γ_i to 1e-6 (centred difference).
        for (rho, g) in [(1e-6, 1.0), (1e-2, 1.4), (1e3, 1.1), (1e9, 5.0 / 3.0)] {
            let e = 1e-4;
            let (pp, _) = eos.pressure_soundspeed(rho * (1.0 + e), 0.0);
            let (pm, _) = eos.pressure_soundspeed(rho * (1.0 - e), 0.0);
            let slope = (pp.ln() - pm.ln()) / ((1.0 + e).ln() - (1.0 - e).ln());
            let (p, c) = eos.pressure_soundspeed(rho, 0.0);
            eprintln!(
                "rho {rho:e}: dlnP/dlnrho = {slope:.8} (gamma {g}), c_s² ρ/P = {}",
                c * c * rho / p
            );
            assert!((slope - g).abs() < 1e-6);
            assert!((c * c * rho / p - g).abs() < 1e-12);
        }
        let bad = Eos::Barotropic {
            cs0: 0.2,
            rho1: 1.0,
            rho2: 0.5,
            rho3: 2.0,
            gamma1: 1.4,
            gamma2: 1.1,
            gamma3: 1.6,
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("1/0.5/2"), "{e}");
    }
}
