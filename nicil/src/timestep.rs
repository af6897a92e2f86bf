//! Non-ideal diffusion timesteps (spec §10; Wurster 2016 eq. 39 as used by Phantom [V2:2248-2280]).
use crate::coefficients::Eta;

/// dt_OR, dt_HE, dt_AD [s] for smoothing length h [cm].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timesteps {
    pub ohm: f64,
    pub hall: f64,
    pub ambi: f64,
}

impl Timesteps {
    /// The most restrictive of the three.
    pub fn min(&self) -> f64 {
        self.ohm.min(self.hall).min(self.ambi)
    }
}

/// dt_OR = C_diff h²/η_OR, dt_AD = C_diff h²/η_AD, dt_HE = |C_Hall h²/η_HE|; `f64::MAX` where η ≤ tiny (term off).
pub fn timesteps(eta: &Eta, h: f64, c_diff: f64, c_hall: f64) -> Timesteps {
    let h2 = h * h;
    let step = |c: f64, e: f64| {
        if e.abs() > f64::MIN_POSITIVE {
            (c * h2 / e).abs()
        } else {
            f64::MAX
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
        let dt = timesteps(&eta, 1e14, 0.12, 1.0 / (4.0 * std::f64::consts::PI));
        assert_eq!(dt.ohm, 0.12 * 1e28 / 1e18);
        assert!((dt.hall - 1e28 / (4.0 * std::f64::consts::PI) / 2e18).abs() < 1e-6 * dt.hall);
        assert_eq!(dt.ambi, f64::MAX);
        assert_eq!(dt.min(), dt.hall);
    }
}
