//! The `baro` sweep of `../shared/reference/README.md`, shared by the cargo examples.

/// μ0 and m_p of NICIL's example driver.
pub const MU0: f64 = 2.38095236;
pub const M_P: f64 = 1.67262158e-24;
/// Rows in the sweep (i = 0..=220).
pub const ROWS: usize = 221;

/// Row i: ρ = 10^(−22 + 0.1 i) g cm⁻³, T = T_M(ρ) (barotropic law), B = B_U(ρ) = 1.43e-7 √n G.
pub fn baro(i: usize) -> (f64, f64, f64) {
    let rho = 10f64.powf(-22.0 + 0.1 * i as f64);
    let n = rho / (MU0 * M_P);
    let t = 10.0
        * (1.0 + (n / 1e11).powf(0.8)).sqrt()
        * (1.0 + n / 1e16).powf(-0.3)
        * (1.0 + n / 1e21).powf(0.56667);
    (rho, t, 1.43e-7 * n.sqrt())
}

/// |a − b| / max(|a|, |b|), 0 when both are 0.
#[allow(dead_code)] // used by `compare`, not by `baro`
pub fn rel_diff(a: f64, b: f64) -> f64 {
    let m = a.abs().max(b.abs());
    if m == 0.0 {
        0.0
    } else {
        (a - b).abs() / m
    }
}
