//! The non-ideal terms of one particle (D, heating, timesteps) and the one pair sum of D that the
//! force loop and the split diffusion share.
use crate::vec3::*;

/// D = −η_O J − η_H (J×B̂) + η_A (J×B̂)×B̂ with B̂ = B/|B| (0 where B = 0), for the terms switched on
/// by `use_` (Ohm, Hall, ambipolar).
#[inline]
pub fn d_vector(eta: [f64; 3], j: Vec3, b: Vec3, use_: [bool; 3]) -> Vec3 {
    let b2 = norm2(b);
    let bhat = if b2 > 0.0 {
        scale(b, 1.0 / b2.sqrt())
    } else {
        [0.0; 3]
    };
    let jxb = cross(j, bhat);
    let mut d = [0.0; 3];
    if use_[0] {
        axpy(&mut d, -eta[0], j);
    }
    if use_[1] {
        axpy(&mut d, -eta[1], jxb);
    }
    if use_[2] {
        axpy(&mut d, eta[2], cross(jxb, bhat));
    }
    d
}

/// Heating per unit mass (η_O|J|² + η_A|J×B̂|²)/ρ for the terms switched on (Hall does no work).
#[inline]
pub fn heating(eta: [f64; 3], j: Vec3, b: Vec3, rho: f64, ohm: bool, ambi: bool) -> f64 {
    let mut q = 0.0;
    if ohm {
        q += eta[0] * norm2(j);
    }
    if ambi {
        let b2 = norm2(b);
        if b2 > 0.0 {
            q += eta[2] * norm2(cross(j, b)) / b2;
        }
    }
    q / rho
}

/// (dt_O, dt_H, dt_A) = (C_diff h²/η_O, C_Hall h²/|η_H|, C_diff h²/η_A) in code units: nicil's
/// [`nicil::timestep::timesteps`], the one definition (∞ = no limit for a zero or unused η).
#[inline]
pub fn timesteps(eta: [f64; 3], h: f64, c_diff: f64, c_hall: f64) -> [f64; 3] {
    let e = nicil::Eta {
        ohm: eta[0],
        hall: eta[1],
        ambi: eta[2],
    };
    let t = nicil::timestep::timesteps(&e, h, c_diff, c_hall);
    [t.ohm, t.hall, t.ambi]
}

/// The non-ideal pair term of the induction equation, added to d(B/ρ)_a/dt:
/// −m_b [D_a × r̂ F_a/ρ_a² + D_b × r̂ F_b/ρ_b²] (spec §4; Phantom `force.F90`). The force loop
/// (explicit terms) and the split diffusion (Ohmic + ambipolar) both call this.
#[inline(always)]
pub fn pair_induction(
    acc: &mut Vec3,
    mb: f64,
    (da, fa_rho2): (Vec3, f64),
    (db, fb_rho2): (Vec3, f64),
    rhat: Vec3,
) {
    let t = add(
        scale(cross(da, rhat), fa_rho2),
        scale(cross(db, rhat), fb_rho2),
    );
    axpy(acc, -mb, t);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::nonideal::{C_DIFF, C_HALL};

    #[test]
    fn d_vector_components() {
        // J = ŷ, B = x̂: J×B̂ = −ẑ, (J×B̂)×B̂ = −ŷ, so D = −η_O ŷ + η_H ẑ − η_A ŷ.
        let d = d_vector([1.0, 2.0, 3.0], [0.0, 1.0, 0.0], [5.0, 0.0, 0.0], [true; 3]);
        assert_eq!(d, [0.0, -4.0, 2.0]);
        // B = 0: B̂ = 0, only Ohm remains.
        let d = d_vector([1.0, 2.0, 3.0], [0.0, 1.0, 0.0], [0.0; 3], [true; 3]);
        assert_eq!(d, [0.0, -1.0, 0.0]);
        // Heating (η_O|J|² + η_A|J×B̂|²)/ρ; Hall does no work.
        assert_eq!(
            heating(
                [1.0, 2.0, 3.0],
                [0.0, 1.0, 1.0],
                [1.0, 0.0, 0.0],
                2.0,
                true,
                true
            ),
            (2.0 + 6.0) / 2.0
        );
        let t = timesteps([0.5, -0.25, 0.0], 0.1, C_DIFF, C_HALL);
        assert!(
            (t[0] - 0.12 * 0.01 / 0.5).abs() < 1e-15 && (t[1] - C_HALL * 0.01 / 0.25).abs() < 1e-15
        );
        assert!(t[2].is_infinite());
    }
}
