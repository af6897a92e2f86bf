//! Artificial resistivity: the three variants Wurster (2018 Phantom workshop talk) compares.
//! Each adds to the induction equation for B/ρ a pair term
//!   d(B/ρ)_a/dt += Σ_b c_ab (B_a − B_b),
//! and to the energy equation the matching Ohmic heating du_a/dt += −½ c_ab |B_a − B_b|², so that
//! Σ_a m_a [du_a/dt + ρ_a (B/ρ)_a·d(B/ρ)_a/dt] = 0 at fixed density (the resistive term only moves
//! magnetic into thermal energy; tested in `tests/derivs.rs`). With F_a = C w'(q_a)/(h_a⁴ Ω_a) < 0:
//!
//! * `Price2018` (Price et al. 2018, PASA 35 e031, eq. 40; Phantom's only form, spec §4):
//!   c_ab = ½ m_b α_B v_sig,ab [F_a/ρ_a² + F_b/ρ_b²], v_sig,ab = |v_ab × r̂_ab|, α_B constant.
//! * `TriccoPrice2013` (Tricco & Price 2013, MNRAS 436 2810, as written in the talk):
//!   c_ab = ½ m_b [α_a v_a F_a/ρ_a² + α_b v_b F_b/ρ_b²], α_a = min(h_a|∇B_a|/|B_a|, α_max),
//!   v_a = √(c_s,a² + v_A,a²).
//! * `TriccoPrice2013Averaged`: the talk's "alternate averaging", read as averaging the switch and
//!   the signal speed over the pair before the kernel average:
//!   c_ab = ½ m_b ᾱ_ab v̄_ab [F_a/ρ_a² + F_b/ρ_b²], ᾱ = (α_a + α_b)/2, v̄ = (v_a + v_b)/2.
//!
//! For uniform α v_sig the pair sum is the SPH second derivative and gives dB/dt = η ∇²B with
//! η = (2/3) ⟨q⟩ α v_sig h, ⟨q⟩ = ∫ q w C 4π q² dq (Taylor-expanding B_b about r_a; the talk's
//! "η ≈ ½ α v_sig h"); this is checked against a sine mode in `tests/derivs.rs`.
//!
//! A new variant is one file here with its `coefficient`, one enum variant and one match arm.
use crate::error::{invalid, Result};
use crate::vec3::Vec3;
use serde::{Deserialize, Serialize};

mod price2018;
mod tricco_price2013;
mod tricco_price2013_averaged;

pub use tricco_price2013::tp13_alpha;

fn one() -> f64 {
    1.0
}

/// Artificial resistivity: the `[physics.mhd] resistivity` table (module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Resistivity {
    None,
    /// Price et al. (2018, PASA 35 e031, eq. 40): v_sig = |v_ab × r̂_ab|, constant α_B (default 1).
    Price2018 {
        #[serde(default = "one")]
        alpha_b: f64,
    },
    /// Tricco & Price (2013, MNRAS 436 2810) as in the talk: α_B,a = min(h_a|∇B_a|/|B_a|, α_max),
    /// v_sig,a = √(c_s,a² + v_A,a²), each side of the pair with its own α v_sig.
    TriccoPrice2013 {
        #[serde(default = "one")]
        alpha_max: f64,
    },
    /// The same switch with the alternate averaging: α and v_sig averaged over the pair.
    TriccoPrice2013Averaged {
        #[serde(default = "one")]
        alpha_max: f64,
    },
}

impl Default for Resistivity {
    fn default() -> Self {
        Resistivity::Price2018 { alpha_b: 1.0 }
    }
}

impl Resistivity {
    pub(crate) fn validate(&self) -> Result<()> {
        match *self {
            Resistivity::None => {}
            Resistivity::Price2018 { alpha_b } => {
                if !(alpha_b >= 0.0 && alpha_b.is_finite()) {
                    return Err(invalid(
                        "physics.mhd.resistivity.alpha_b",
                        alpha_b,
                        "must be ≥ 0",
                    ));
                }
            }
            Resistivity::TriccoPrice2013 { alpha_max }
            | Resistivity::TriccoPrice2013Averaged { alpha_max } => {
                if !(alpha_max >= 0.0 && alpha_max.is_finite()) {
                    return Err(invalid(
                        "physics.mhd.resistivity.alpha_max",
                        alpha_max,
                        "must be ≥ 0",
                    ));
                }
            }
        }
        Ok(())
    }
    /// True if the switch needs |∇B| per particle (`sph::density`).
    pub fn needs_gradb(&self) -> bool {
        matches!(
            self,
            Resistivity::TriccoPrice2013 { .. } | Resistivity::TriccoPrice2013Averaged { .. }
        )
    }
}

/// The per-particle inputs the pair coefficient needs.
#[derive(Clone, Copy, Debug, Default)]
pub struct ResSide {
    /// F/ρ² for this side (kernel gradient with its own h, Ω, ρ).
    pub f_rho2: f64,
    /// Tricco–Price switch α (unused by Price2018).
    pub alpha: f64,
    /// Tricco–Price signal speed √(c_s² + v_A²) (unused by Price2018).
    pub vsig: f64,
}

/// c_ab / m_b for the chosen variant (see module docs). Returns 0 for `Resistivity::None`.
#[inline(always)]
pub fn pair_coefficient(kind: &Resistivity, vab: Vec3, rhat: Vec3, a: ResSide, b: ResSide) -> f64 {
    match *kind {
        Resistivity::None => 0.0,
        Resistivity::Price2018 { alpha_b } => price2018::coefficient(alpha_b, vab, rhat, a, b),
        Resistivity::TriccoPrice2013 { .. } => tricco_price2013::coefficient(a, b),
        Resistivity::TriccoPrice2013Averaged { .. } => tricco_price2013_averaged::coefficient(a, b),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn switch_and_coefficients() {
        assert_eq!(tp13_alpha(0.1, 2.0, 1.0, 1.0), 0.2);
        assert_eq!(tp13_alpha(1.0, 2.0, 1.0, 1.0), 1.0);
        assert_eq!(tp13_alpha(1.0, 0.0, 0.0, 1.0), 0.0);
        assert_eq!(tp13_alpha(1.0, 1.0, 0.0, 0.7), 0.7);
        let a = ResSide {
            f_rho2: -2.0,
            alpha: 0.5,
            vsig: 2.0,
        };
        let b = ResSide {
            f_rho2: -4.0,
            alpha: 1.0,
            vsig: 1.0,
        };
        // Price2018: v_sig = |v × r̂| ignores the component along r̂.
        let c = pair_coefficient(
            &Resistivity::Price2018 { alpha_b: 1.0 },
            [3.0, 4.0, 0.0],
            [1.0, 0.0, 0.0],
            a,
            b,
        );
        assert_eq!(c, 0.5 * 4.0 * -6.0);
        let c = pair_coefficient(
            &Resistivity::TriccoPrice2013 { alpha_max: 1.0 },
            [0.0; 3],
            [1.0, 0.0, 0.0],
            a,
            b,
        );
        assert_eq!(c, 0.5 * (0.5 * 2.0 * -2.0 + 1.0 * 1.0 * -4.0));
        let c = pair_coefficient(
            &Resistivity::TriccoPrice2013Averaged { alpha_max: 1.0 },
            [0.0; 3],
            [1.0, 0.0, 0.0],
            a,
            b,
        );
        assert_eq!(c, 0.5 * 0.75 * 1.5 * -6.0);
    }
}
