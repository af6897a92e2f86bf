//! Pressure-free collapse of a uniform sphere at rest (spec `collapse.md` §8; e.g. Spitzer 1978,
//! Binney & Tremaine 2008 §2.9): every mass shell r₀ falls as a Kepler orbit of zero angular
//! momentum about the enclosed mass M(r₀),
//!
//! r/r₀ = cos²ξ,  t/t_ff = (ξ + sin ξ cos ξ)/(π/2),  t_ff = √(3π/(32 G ρ̄₀)),
//!
//! with ρ̄₀ the mean density inside r₀. A uniform sphere collapses homologously (one t_ff for
//! all shells), so its density stays uniform, ρ(t) = ρ₀ (r₀/r)³ = ρ₀ cos⁻⁶ξ, until the singularity
//! at t = t_ff. The inversion ξ(t) is done in η = π/2 − ξ, where the equation reads
//! η − sin η cos η = (π/2)(1 − t/t_ff), with a series for small η (no cancellation near t_ff) and
//! Newton steps kept inside a bisection bracket, so it is accurate up to t_ff itself.
use crate::error::{invalid, Result};
use std::f64::consts::{FRAC_PI_2, PI};

/// t_ff = √(3π/(32 G ρ₀)).
pub fn free_fall_time(rho0: f64, g: f64) -> Result<f64> {
    if !(rho0 > 0.0 && rho0.is_finite()) {
        return Err(invalid("rho0", rho0, "must be > 0 and finite"));
    }
    if !(g > 0.0 && g.is_finite()) {
        return Err(invalid("G", g, "must be > 0 and finite"));
    }
    Ok((3.0 * PI / (32.0 * g * rho0)).sqrt())
}

/// η − sin η cos η = ½(x − sin x), x = 2η, with the Taylor series of x − sin x below x = 0.5
/// (terms to x¹³: truncation < 1e-16 relative there).
fn g_eta(eta: f64) -> f64 {
    let x = 2.0 * eta;
    if x < 0.5 {
        let x2 = x * x;
        // x³/3! − x⁵/5! + x⁷/7! − … − x¹³/13!
        let mut term = x * x2 / 6.0;
        let mut sum = term;
        for k in 1..=5 {
            let n = 2 * k + 3;
            term *= -x2 / ((n - 1) * n) as f64;
            sum += term;
        }
        0.5 * sum
    } else {
        0.5 * (x - x.sin())
    }
}

/// Solve η − sin η cos η = target for η ∈ [0, π/2] (target ∈ [0, π/2]).
fn solve_eta(target: f64) -> Result<f64> {
    if target == 0.0 {
        return Ok(0.0);
    }
    let (mut lo, mut hi) = (0.0, FRAC_PI_2);
    // g ≈ (2/3)η³ for small η; a guess within the bracket either way.
    let mut eta = (1.5 * target).cbrt().min(FRAC_PI_2);
    for _ in 0..200 {
        let f = g_eta(eta) - target;
        if f == 0.0 {
            return Ok(eta);
        }
        if f > 0.0 {
            hi = eta;
        } else {
            lo = eta;
        }
        let dg = 2.0 * eta.sin().powi(2);
        let mut next = if dg > 0.0 { eta - f / dg } else { f64::NAN };
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if (next - eta).abs() <= 4.0 * f64::EPSILON * eta || hi - lo <= 4.0 * f64::EPSILON * hi {
            return Ok(next);
        }
        eta = next;
    }
    Err(invalid(
        "free-fall phase",
        target,
        "Newton/bisection did not converge in 200 iterations",
    ))
}

/// t/t_ff for a phase ξ ∈ [0, π/2]: (ξ + sin ξ cos ξ)/(π/2).
pub fn tau_of_xi(xi: f64) -> Result<f64> {
    if !(0.0..=FRAC_PI_2).contains(&xi) {
        return Err(invalid("xi", xi, "must be in [0, π/2]"));
    }
    Ok(1.0 - g_eta(FRAC_PI_2 - xi) / FRAC_PI_2)
}

/// η = π/2 − ξ at τ = t/t_ff ∈ [0, 1].
fn eta_of_tau(tau: f64) -> Result<f64> {
    if !(0.0..=1.0).contains(&tau) {
        return Err(invalid(
            "t/t_ff",
            tau,
            "the pressure-free solution runs from 0 to the singularity at 1",
        ));
    }
    solve_eta(FRAC_PI_2 * (1.0 - tau))
}

/// The phase ξ ∈ [0, π/2] at τ = t/t_ff ∈ [0, 1].
pub fn xi_of_tau(tau: f64) -> Result<f64> {
    Ok(FRAC_PI_2 - eta_of_tau(tau)?)
}

/// r/r₀ = cos²ξ at τ = t/t_ff (0 at τ = 1).
pub fn radius_ratio(tau: f64) -> Result<f64> {
    Ok(eta_of_tau(tau)?.sin().powi(2))
}

/// ρ/ρ₀ = cos⁻⁶ξ at τ = t/t_ff < 1.
pub fn density_ratio(tau: f64) -> Result<f64> {
    if tau >= 1.0 {
        return Err(invalid(
            "t/t_ff",
            tau,
            "the density is infinite from t_ff on",
        ));
    }
    Ok(radius_ratio(tau)?.powi(-3))
}

/// τ = t/t_ff at which ρ/ρ₀ reaches `ratio` ≥ 1 (the exact forward map, no inversion).
pub fn tau_of_density_ratio(ratio: f64) -> Result<f64> {
    if !(ratio >= 1.0 && ratio.is_finite()) {
        return Err(invalid("rho/rho0", ratio, "must be ≥ 1 and finite"));
    }
    // sin²η = ratio^{-1/3}
    let eta = ratio.powf(-1.0 / 6.0).asin();
    Ok(1.0 - g_eta(eta) / FRAC_PI_2)
}

/// Radius at time t of the shell that started at rest at r₀ with mean enclosed density ρ̄₀
/// (valid while shells do not cross, e.g. for any ρ̄₀ decreasing outwards).
pub fn shell_radius(r0: f64, rho_mean_enclosed: f64, t: f64, g: f64) -> Result<f64> {
    if !(r0 >= 0.0 && r0.is_finite()) {
        return Err(invalid("r0", r0, "must be ≥ 0 and finite"));
    }
    let tff = free_fall_time(rho_mean_enclosed, g)?;
    Ok(r0 * radius_ratio(t / tff)?)
}

/// The collapse of one uniform sphere of density ρ₀ (G in the caller's units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UniformCollapse {
    pub rho0: f64,
    pub g: f64,
    pub t_ff: f64,
}

impl UniformCollapse {
    pub fn new(rho0: f64, g: f64) -> Result<Self> {
        Ok(Self {
            rho0,
            g,
            t_ff: free_fall_time(rho0, g)?,
        })
    }
    /// ρ(t) = ρ₀ cos⁻⁶ξ (the central, and every, density of the uniform sphere).
    pub fn central_density(&self, t: f64) -> Result<f64> {
        Ok(self.rho0 * density_ratio(t / self.t_ff)?)
    }
    /// r(t) of the shell starting at r₀ (all shells: same t_ff).
    pub fn shell_radius(&self, r0: f64, t: f64) -> Result<f64> {
        shell_radius(r0, self.rho0, t, self.g)
    }
    /// dr/dt of that shell: −√(2 G M(r₀)(1/r − 1/r₀)), M(r₀) = (4π/3) ρ₀ r₀³ (energy conservation).
    pub fn shell_velocity(&self, r0: f64, t: f64) -> Result<f64> {
        let r = self.shell_radius(r0, t)?;
        if r == 0.0 {
            return Err(invalid("t", t, "the shell has reached the centre"));
        }
        let gm = self.g * 4.0 / 3.0 * PI * self.rho0 * r0.powi(3);
        Ok(-(2.0 * gm * (1.0 / r - 1.0 / r0)).max(0.0).sqrt())
    }
    /// The time at which ρ reaches ρ₀·ratio.
    pub fn time_of_density_ratio(&self, ratio: f64) -> Result<f64> {
        Ok(self.t_ff * tau_of_density_ratio(ratio)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_density_milestones() {
        // Spec §8: ρ/ρ₀ = 2, 10, 100, 10³, 10⁴, 10⁶ at the quoted t/t_ff (6 digits, so ±5e-7),
        // both by the forward map and by inverting the quoted times.
        for (ratio, tau) in [
            (2.0, 0.557758),
            (10.0, 0.840328),
            (100.0, 0.954447),
            (1e3, 0.986153),
            (1e4, 0.995695),
            (1e6, 0.999574),
        ] {
            let t = tau_of_density_ratio(ratio).unwrap();
            let back = tau_of_density_ratio(density_ratio(t).unwrap()).unwrap();
            println!(
                "ρ/ρ0 = {ratio:e}: τ = {t:.9} (spec {tau}), ρ/ρ0(τ) rel err {:.1e}",
                density_ratio(t).unwrap() / ratio - 1.0
            );
            assert!((t - tau).abs() <= 5e-7);
            assert!((back - t).abs() < 1e-15);
            // d ln ρ/dτ grows as 1/(1 − τ); the inversion keeps ρ to ~ε/(1 − τ).
            let tol = 1e-14 / (1.0 - t);
            assert!((density_ratio(t).unwrap() / ratio - 1.0).abs() < tol);
        }
    }

    #[test]
    fn inversion_round_trip_to_the_singularity() {
        let mut worst: f64 = 0.0;
        for i in 0..=2000 {
            // Dense near 1: τ = 1 − 10^{−k}, k up to 12, plus a uniform grid.
            let tau = if i <= 1000 {
                i as f64 / 1000.0
            } else {
                1.0 - 10f64.powf(-12.0 * (i - 1000) as f64 / 1000.0)
            };
            let xi = xi_of_tau(tau).unwrap();
            let err = (tau_of_xi(xi).unwrap() - tau).abs();
            worst = worst.max(err);
        }
        println!("worst |τ(ξ(τ)) − τ| = {worst:.1e}");
        // Forming 1 − g/(π/2) and π/2 − ξ costs a few ε absolute in τ: 8ε.
        assert!(worst < 8.0 * f64::EPSILON);
        // In η the residual is relative: near the singularity η ~ (1.5·(π/2)(1 − τ))^{1/3}.
        for k in [3, 6, 9, 12] {
            let tau = 1.0 - 10f64.powi(-k);
            let eta = eta_of_tau(tau).unwrap();
            let target = FRAC_PI_2 * (1.0 - tau);
            let rel = (g_eta(eta) - target).abs() / target;
            let approx = (1.5 * target).cbrt();
            println!("τ = 1 − 1e-{k}: η = {eta:.6e} (≈ {approx:.6e}), residual rel {rel:.1e}");
            assert!(rel < 1e-12);
            assert!((eta / approx - 1.0).abs() < eta * eta);
        }
        assert_eq!(xi_of_tau(1.0).unwrap(), FRAC_PI_2);
        assert_eq!(radius_ratio(1.0).unwrap(), 0.0);
        assert!(density_ratio(1.0).is_err());
        assert!(xi_of_tau(1.0 + 1e-12).is_err() && xi_of_tau(-1e-12).is_err());
        assert!(xi_of_tau(f64::NAN).is_err());
    }

    #[test]
    fn series_near_t0() {
        // From r̈ = −GM/r² with r(0) = r₀, ṙ(0) = 0 and GM/r₀³ = π²/(8 t_ff²), the Taylor series
        // in a = πτ/4 is r/r₀ = 1 − a² − a⁴/3 − 11a⁶/45 + O(a⁸) (coefficients derived
        // independently of the parametric solution, by matching powers of t in the ODE).
        let mut ratios = Vec::new();
        for tau in [0.02, 0.05, 0.1, 0.2] {
            let a = PI * tau / 4.0;
            let series = 1.0 - a * a - a.powi(4) / 3.0 - 11.0 * a.powi(6) / 45.0;
            let res = radius_ratio(tau).unwrap() - series;
            let r8 = res / a.powi(8);
            println!("τ = {tau}: residual {res:.3e}, residual/a⁸ = {r8:.4}");
            ratios.push(r8);
            // The a⁸ remainder: its coefficient is O(1) (measured ≈ −0.23).
            assert!(res.abs() < a.powi(8) + 1e-15);
        }
        // The residual is an a⁸ term: its ratio to a⁸ settles (rounding dominates at τ = 0.02).
        assert!((ratios[2] - ratios[3]).abs() < 0.05 * ratios[3].abs());
    }

    #[test]
    fn solves_the_equation_of_motion() {
        // r̈ = −G M/r² by central differences of r(t), and ½ṙ² − GM/r = −GM/r₀; ρ0 = 1, G = 1.
        let c = UniformCollapse::new(1.0, 1.0).unwrap();
        let gm = 4.0 / 3.0 * PI;
        for tau in [0.1, 0.5, 0.8, 0.95, 0.99] {
            let t = tau * c.t_ff;
            let dt = 1e-4 * c.t_ff * (1.0 - tau);
            let r = |t: f64| c.shell_radius(1.0, t).unwrap();
            let acc = (r(t + dt) - 2.0 * r(t) + r(t - dt)) / (dt * dt);
            let vel = (r(t + dt) - r(t - dt)) / (2.0 * dt);
            let want_acc = -gm / r(t).powi(2);
            let v = c.shell_velocity(1.0, t).unwrap();
            // Central differences: relative error ~ (dt/τ_dyn)² with τ_dyn ~ t_ff(1 − τ), ≈ 1e-8;
            // round-off in the second difference ~ ε r/dt², ≈ 1e-7 relative at τ = 0.99.
            println!(
                "τ = {tau}: r̈/(−GM/r²) − 1 = {:.1e}, ṙ/v − 1 = {:.1e}",
                acc / want_acc - 1.0,
                vel / v - 1.0
            );
            assert!((acc / want_acc - 1.0).abs() < 1e-5);
            assert!((vel / v - 1.0).abs() < 1e-7);
            assert!((0.5 * v * v - gm / r(t) + gm).abs() < 1e-12 * gm / r(t));
        }
        // Density from radius: ρ = ρ₀ (r₀/r)³.
        let t = 0.9 * c.t_ff;
        let rho = c.central_density(t).unwrap();
        assert!((rho * c.shell_radius(1.0, t).unwrap().powi(3) - 1.0).abs() < 1e-14);
        // t_ff of the anchor sphere (spec §1.2: 8.88576588 with Phantom's π; 1e-11 apart).
        let tff = free_fall_time(3.73019398e-3, 1.0).unwrap();
        assert!((tff / 8.88576588 - 1.0).abs() < 5e-9);
        assert!(free_fall_time(0.0, 1.0).is_err());
        assert!((c.time_of_density_ratio(100.0).unwrap() / c.t_ff - 0.954447).abs() < 5e-7);
    }
}
