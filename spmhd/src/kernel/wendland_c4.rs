use super::Kernel;

/// Wendland C4 (Wendland 1995; Dehnen & Aly 2012 Table 1):
/// w = (1 − q/2)⁶ (35/12 q² + 3q + 1) for q < 2, w' = −(14/3) q (1 + 5q/2)(1 − q/2)⁵;
/// C_norm = 495/(256π), R = 2, h_fact = 1.5.
#[derive(Clone, Copy, Debug, Default)]
pub struct WendlandC4;

impl Kernel for WendlandC4 {
    const RADIUS: f64 = 2.0;
    const CNORM: f64 = 495.0 / (256.0 * std::f64::consts::PI);
    const HFACT: f64 = 1.5;
    const NAME: &'static str = "wendland_c4";
    #[inline(always)]
    fn w_dw(q: f64) -> (f64, f64) {
        let t = 1.0 - 0.5 * q;
        let t2 = t * t;
        let t5 = t2 * t2 * t;
        let w = t5 * t * (35.0 / 12.0 * q * q + 3.0 * q + 1.0);
        let dw = -(14.0 / 3.0) * q * (1.0 + 2.5 * q) * t5;
        (w, dw)
    }
}
