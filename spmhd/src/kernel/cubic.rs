use super::Kernel;

/// Cubic M4 B-spline (Monaghan & Lattanzio 1985; Phantom `kernel_cubic.f90`):
/// w = 1 − 3/2 q² + 3/4 q³ (q < 1), ¼(2 − q)³ (1 ≤ q < 2); C_norm = 1/π, R = 2, h_fact = 1.2.
#[derive(Clone, Copy, Debug, Default)]
pub struct CubicM4;

impl Kernel for CubicM4 {
    const RADIUS: f64 = 2.0;
    const CNORM: f64 = 1.0 / std::f64::consts::PI;
    const HFACT: f64 = 1.2;
    const NAME: &'static str = "cubic";
    #[inline(always)]
    fn w_dw(q: f64) -> (f64, f64) {
        if q < 1.0 {
            (1.0 - 1.5 * q * q + 0.75 * q * q * q, q * (2.25 * q - 3.0))
        } else {
            let t = 2.0 - q;
            (0.25 * t * t * t, -0.75 * t * t)
        }
    }
}
