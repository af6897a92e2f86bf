//! Hall and ambipolar drift velocities and the ion velocity (spec §10 [V2:2340-2414]).
use crate::coefficients::Eta;

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// (v_H, v_A): v_H = −η_HE J/|B| and v_A = η_AD (J×B)/B², both zero if B = 0.
pub fn drift_velocities(eta: &Eta, j: [f64; 3], b: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let b2 = b[0] * b[0] + b[1] * b[1] + b[2] * b[2];
    if b2 <= 0.0 {
        return ([0.0; 3], [0.0; 3]);
    }
    let bmag = b2.sqrt();
    let jxb = cross(j, b);
    (
        j.map(|c| -eta.hall * c / bmag),
        jxb.map(|c| eta.ambi * c / b2),
    )
}

/// v_ion = v + v_H + v_A.
pub fn ion_velocity(eta: &Eta, v: [f64; 3], j: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let (vh, va) = drift_velocities(eta, j, b);
    [
        v[0] + vh[0] + va[0],
        v[1] + vh[1] + va[1],
        v[2] + vh[2] + va[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ambipolar_drift_is_perpendicular_to_b() {
        let eta = Eta {
            ohm: 1.0,
            hall: 2.0,
            ambi: 3.0,
        };
        let (vh, va) = drift_velocities(&eta, [0.0, 1.0, 0.0], [2.0, 0.0, 0.0]);
        assert_eq!(vh, [0.0, -1.0, 0.0]);
        assert_eq!(va, [0.0, 0.0, -1.5]);
        let (vh, va) = drift_velocities(&eta, [0.0, 1.0, 0.0], [0.0; 3]);
        assert_eq!((vh, va), ([0.0; 3], [0.0; 3]));
    }
}
