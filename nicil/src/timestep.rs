//! Non-ideal diffusion timesteps (spec §10; Wurster 2016 eq. 39 as used by Phantom [V2:2248-2280]).
//!
//! The one definition of dt_OR, dt_HE, dt_AD: `spmhd` calls [`timesteps`] for its particles, in
//! code units (the formula is unit-free). "No limit" is `f64::INFINITY`: it is the identity of
//! `min`, so the smallest step over terms and particles needs no special case, and it prints
//! and serialises as `inf` (f64::MAX, used before, is a finite step of 1.8e308 s that a caller had
//! to recognise by value).
use crate::coefficients::Eta;

/// C_diff = 0.12 for dt_OR and dt_AD (NICIL `Cdt_diff`).
pub const CDT_DIFF: f64 = 0.12;
/// C_Hall = 1/(4π) for dt_HE (NICIL's `Cdt_hall = 0.0795774` is this value rounded to seven
/// figures; [`crate::Config`] keeps the literal so the tables match the Fortran, callers that
/// want the physical constant use this one).
pub const CDT_HALL: f64 = 0.25 / std::f64::consts::PI;

/// dt_OR, dt_HE, dt_AD \[s\] for smoothing length h \[cm\].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Timesteps {
    /// dt_OR \[s\].
    pub ohm: f64,
    /// dt_HE \[s\].
    pub hall: f64,
    /// dt_AD \[s\].
    pub ambi: f64,
}

impl Timesteps {
    /// The most restrictive of the three.
    pub fn min(&self) -> f64 {
        self.ohm.min(self.hall).min(self.ambi)
    }
}

/// dt_OR = C_diff h²/|η_OR|, dt_HE = C_Hall h²/|η_HE|, dt_AD = C_diff h²/|η_AD|;
/// `f64::INFINITY` (no limit) where η = 0 (term off or vanishing).
#[inline]
pub fn timesteps(eta: &Eta, h: f64, c_diff: f64, c_hall: f64) -> Timesteps {
    let step = |c: f64, e: f64| {
        if e.abs() > 0.0 {
            c * h * h / e.abs()
        } else {
            f64::INFINITY
        }
    };
    Timesteps {
        ohm: step(c_diff, eta.ohm),
        hall: step(c_hall, eta.hall),
        ambi: step(c_diff, eta.ambi),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timesteps_scale_as_h_squared_over_eta() {
        let eta = Eta {
            ohm: 1e18,
            hall: -2e18,
            ambi: 0.0,
        };
        let dt = timesteps(&eta, 1e14, CDT_DIFF, CDT_HALL);
        // Rounding of three products and a quotient: a few ulp.
        assert!((dt.ohm - 0.12 * 1e28 / 1e18).abs() < 4e-16 * dt.ohm);
        assert!((dt.hall - 1e28 / (4.0 * std::f64::consts::PI) / 2e18).abs() < 4e-16 * dt.hall);
        assert_eq!(dt.ambi, f64::INFINITY);
        assert_eq!(dt.min(), dt.hall);
        // NICIL's literal is 1/4π to seven figures.
        assert!((0.0795774 - CDT_HALL).abs() < 1e-7 && 0.0795774 != CDT_HALL);
    }
}
