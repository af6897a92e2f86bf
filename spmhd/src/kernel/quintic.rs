use super::Kernel;

/// Quintic M6 B-spline (Schoenberg 1946; Phantom `kernel_quintic.f90`):
/// w = (3−q)⁵ − 6(2−q)⁵ + 15(1−q)⁵ (q < 1), (3−q)⁵ − 6(2−q)⁵ (1 ≤ q < 2), (3−q)⁵ (2 ≤ q < 3);
/// C_norm = 1/(120π), R = 3, h_fact = 1.0.
#[derive(Clone, Copy, Debug, Default)]
pub struct Quintic;

impl Kernel for Quintic {
    const RADIUS: f64 = 3.0;
    const CNORM: f64 = 1.0 / (120.0 * std::f64::consts::PI);
    const HFACT: f64 = 1.0;
    const NAME: &'static str = "quintic";
    #[inline(always)]
    fn w_dw(q: f64) -> (f64, f64) {
        let t3 = 3.0 - q;
        let t3_4 = t3 * t3 * t3 * t3;
        let mut w = t3_4 * t3;
        let mut dw = -5.0 * t3_4;
        if q < 2.0 {
            let t2 = 2.0 - q;
            let t2_4 = t2 * t2 * t2 * t2;
            w -= 6.0 * t2_4 * t2;
            dw += 30.0 * t2_4;
            if q < 1.0 {
                let t1 = 1.0 - q;
                let t1_4 = t1 * t1 * t1 * t1;
                w += 15.0 * t1_4 * t1;
                dw -= 75.0 * t1_4;
            }
        }
        (w, dw)
    }
}
