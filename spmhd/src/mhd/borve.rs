//! Børve et al. (2001) source-term subtraction: the force loop removes −f(β) B_a (∇·B)_a from the
//! acceleration, with Phantom's plasma-β taper f.
/// Plasma-β taper of the Børve correction (Phantom `force.F90`, spec §3).
#[inline]
pub fn borve_taper(p: f64, b2: f64) -> f64 {
    if b2 <= 0.0 {
        return 0.0;
    }
    let beta = 2.0 * p / b2;
    if beta < 2.0 {
        1.0
    } else if beta < 10.0 {
        (10.0 - beta) / 8.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::borve_taper;

    #[test]
    fn borve_taper_follows_phantoms_beta_law() {
        // f = 1 (β < 2), (10 − β)/8 (2 ≤ β < 10), 0 (β ≥ 10), β = 2P/B²; no field, no correction.
        for (p, b2, f) in [
            (0.5, 1.0, 1.0),
            (1.0, 1.0, 1.0),
            (3.0, 1.0, 0.5),
            (5.0, 1.0, 0.0),
            (1.0, 0.0, 0.0),
        ] {
            assert_eq!(borve_taper(p, b2), f, "P = {p}, B² = {b2}");
        }
        assert!((borve_taper(1.5, 1.0) - 7.0 / 8.0).abs() < 1e-15);
    }
}
