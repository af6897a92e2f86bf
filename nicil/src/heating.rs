//! Non-ideal heating per unit mass (spec §10 [V2:2290-2330]).
use crate::coefficients::Eta;

/// du/dt = [η_OR J² + η_AD (J² − (J·B)²/B²)]/ρ, with J = ∇×B in the caller's convention (Phantom's, μ0 = 1
/// or 4π, supplies its own factor). The Hall term does no work: the sign of Wurster 2016 eq. 36 is wrong, as
/// NICIL's source notes. B = 0 leaves only the Ohmic term.
pub fn heating_rate(eta: &Eta, j: [f64; 3], b: [f64; 3], rho: f64) -> f64 {
    let j2 = j[0] * j[0] + j[1] * j[1] + j[2] * j[2];
    let b2 = b[0] * b[0] + b[1] * b[1] + b[2] * b[2];
    let jb = j[0] * b[0] + j[1] * b[1] + j[2] * b[2];
    let perp = if b2 > 0.0 {
        (j2 - jb * jb / b2).max(0.0)
    } else {
        0.0
    };
    (eta.ohm * j2 + eta.ambi * perp) / rho
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ambipolar_heating_needs_a_perpendicular_current() {
        let eta = Eta {
            ohm: 0.0,
            hall: 5.0,
            ambi: 2.0,
        };
        assert_eq!(
            heating_rate(&eta, [1.0, 0.0, 0.0], [3.0, 0.0, 0.0], 1.0),
            0.0
        );
        assert_eq!(
            heating_rate(&eta, [0.0, 1.0, 0.0], [3.0, 0.0, 0.0], 2.0),
            1.0
        );
        let eta = Eta {
            ohm: 1.0,
            hall: 0.0,
            ambi: 0.0,
        };
        assert_eq!(
            heating_rate(&eta, [0.0, 2.0, 0.0], [0.0, 0.0, 0.0], 1.0),
            4.0
        );
    }
}
