//! 1-D reference solutions the setups measure their errors against: a finite-volume MHD solver
//! for shock tubes ([`mhd1d`]), the steady Hall-effect shock ([`hall_shock`]) and the ambipolar
//! C-shock ([`cshock`]); the two steady profiles are ODEs in x integrated with the one [`rk4`].
//! Nothing here depends on the particles.
pub mod cshock;
pub mod freefall;
pub mod hall_shock;
pub mod mhd1d;

/// One classical fourth-order Runge–Kutta step of dy/dx = f(y) with step h (Butcher 2008,
/// eq. 235a): k1 = f(y), k2 = f(y + h/2 k1), k3 = f(y + h/2 k2), k4 = f(y + h k3),
/// y + h/6 (k1 + 2k2 + 2k3 + k4).
pub fn rk4<const N: usize>(f: impl Fn([f64; N]) -> [f64; N], y: [f64; N], h: f64) -> [f64; N] {
    let step =
        |a: [f64; N], k: [f64; N], s: f64| -> [f64; N] { std::array::from_fn(|i| a[i] + s * k[i]) };
    let k1 = f(y);
    let k2 = f(step(y, k1, 0.5 * h));
    let k3 = f(step(y, k2, 0.5 * h));
    let k4 = f(step(y, k3, h));
    std::array::from_fn(|i| y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

#[cfg(test)]
mod tests {
    /// dy/dx = y from y = 1 over [0, 1] in n steps: the error against e must fall as h⁴.
    #[test]
    fn rk4_is_fourth_order_on_the_exponential() {
        let err = |n: usize| {
            let h = 1.0 / n as f64;
            let mut y = [1.0];
            for _ in 0..n {
                y = super::rk4(|y| y, y, h);
            }
            (y[0] - std::f64::consts::E).abs()
        };
        let (e10, e20) = (err(10), err(20));
        println!(
            "rk4 error at h = 0.1: {e10:.3e}, h = 0.05: {e20:.3e}, ratio {:.2}",
            e10 / e20
        );
        // Ratio 2⁴ = 16 asymptotically; the leading term gives 15.2 at these h.
        assert!(e10 / e20 > 14.0 && e10 / e20 < 17.0);
        // Local error e h⁵/120 per step, n steps: ~2.3e-6 at h = 0.1.
        assert!(e10 < 3e-6, "{e10:e}");
    }
}
