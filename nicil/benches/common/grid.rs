//! The bench grid, shared (`#[path]`-included) by the nicil benches and the profiling
//! examples: ρ = 1e-20…1 g cm⁻³ (every decade) × T = 10…1e5 K (every 0.25 dex), B = B_P(ρ), 357 points
//! in that order (ρ outermost).

/// B_P(ρ) [G]: the Wardle & Ng step law of the reference README, 1e-3 (n/1e6)^0.5 below
/// n = 1e6 cm⁻³ and 1e-3 (n/1e6)^0.25 above, n = ρ/(μ0 m_p).
pub fn b_p(rho: f64) -> f64 {
    let n = rho / (2.38095236 * 1.67262158e-24);
    if n < 1e6 {
        1e-3 * (n / 1e6).sqrt()
    } else {
        1e-3 * (n / 1e6).powf(0.25)
    }
}

/// The 357 points (ρ, T, B).
pub fn grid() -> Vec<(f64, f64, f64)> {
    let mut g = vec![];
    for i in 0..=20 {
        let rho = 10f64.powi(-20 + i);
        for k in 0..=16 {
            g.push((rho, 10f64.powf(1.0 + 0.25 * k as f64), b_p(rho)));
        }
    }
    g
}
