//! Neutral composition: number densities from ρ_gas, H2 dissociation and the neutral mean mass (spec §4.3, §5.1).
use crate::constants::{neutral, ABUNDANCE, H_PLANCK, K_B, M_P, NEUTRAL_MASS, PI};

/// Neutral number densities n_k = a_k n_gas with n_gas = ρ_gas/(μ_cold m_p) [V2:1206-1207].
///
/// The a_k are per H nucleus while n_gas counts particles, so the neutrals carry Σ a_k m_k/μ_cold ≈ 54 % of
/// ρ_gas. This is NICIL's convention and is kept so the port reproduces its tables.
pub fn neutral_densities(n_gas: f64) -> [f64; neutral::COUNT] {
    ABUNDANCE.map(|a| a * n_gas)
}

/// Dissociation constant K(T) = (π m_p k_B T/h²)^{3/2} exp(−χ_diss/T) [cm⁻³] of H2 ⇌ 2H [V2:2171-2202].
pub fn h2_dissociation_constant(t: f64, chi_k: f64) -> f64 {
    (PI * M_P * K_B * t / (H_PLANCK * H_PLANCK)).powf(1.5) * (-chi_k / t).exp()
}

/// Splits the all-molecular hydrogen N = n(H2) into n(H2) = (1−x)N and n(H) = 2xN, with x the positive root
/// of N x² + K x − K = 0, x = 1 if 8e7 N < K, and x = 0 below T = `threshold`·χ_diss [V2:2171-2202].
///
/// x = 2K/(K + √(K(K+4N))) and 1 − x = 4KN/(K + √(K(K+4N)))² are the cancellation-free forms of the root.
/// Returns K/(2N(1−x)), the factor by which NICIL's own form (√(K(K+4N)) − K)/(2N) amplifies rounding
/// in n(H2) (1 when nothing is dissociated).
pub fn dissociate_h2(n: &mut [f64; neutral::COUNT], t: f64, chi_k: f64, threshold: f64) -> f64 {
    let big_n = n[neutral::H2];
    if t <= threshold * chi_k || big_n <= 0.0 {
        return 1.0;
    }
    let k = h2_dissociation_constant(t, chi_k);
    let (x, one_minus_x) = if 8.0e7 * big_n < k {
        (1.0, 0.0)
    } else {
        let root = (k * (k + 4.0 * big_n)).sqrt();
        let d = k + root;
        (2.0 * k / d, 4.0 * k * big_n / (d * d))
    };
    n[neutral::H2] = one_minus_x * big_n;
    n[neutral::H] += 2.0 * x * big_n;
    if one_minus_x > 0.0 {
        (k / (2.0 * big_n * one_minus_x)).max(1.0)
    } else {
        1.0
    }
}

/// Neutral mean mass μ_n = Σ n_k m_k / Σ n_k in m_p (used by every collision rate).
pub fn neutral_mean_mass(n: &[f64; neutral::COUNT]) -> f64 {
    let num: f64 = n.iter().zip(NEUTRAL_MASS.iter()).map(|(n, m)| n * m).sum();
    let den: f64 = n.iter().sum();
    num / den
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constants::{ev_to_kelvin, mu_cold, CHI_H2_DISSOCIATION_EV};
    use approx::assert_relative_eq;

    #[test]
    fn cold_gas_is_molecular_and_has_mu_cold() {
        let mut n = neutral_densities(1e6);
        dissociate_h2(&mut n, 100.0, ev_to_kelvin(CHI_H2_DISSOCIATION_EV), 0.005);
        assert_eq!(n[neutral::H], 0.0);
        assert_relative_eq!(neutral_mean_mass(&n), mu_cold(), max_relative = 1e-15);
    }

    #[test]
    fn dissociation_root_solves_the_quadratic_and_conserves_nuclei() {
        let chi = ev_to_kelvin(CHI_H2_DISSOCIATION_EV);
        for &(ng, t) in &[
            (1e10, 2000.0),
            (1e18, 3000.0),
            (1e4, 1200.0),
            (1e20, 8000.0),
        ] {
            let mut n = neutral_densities(ng);
            let big_n = n[neutral::H2];
            dissociate_h2(&mut n, t, chi, 0.005);
            let x = n[neutral::H] / (2.0 * big_n);
            let k = h2_dissociation_constant(t, chi);
            if 8e7 * big_n >= k {
                let resid = big_n * x * x + k * x - k;
                assert!(
                    resid.abs() <= 1e-12 * k.max(big_n * x * x),
                    "residual {resid} at n={ng}, T={t}"
                );
            }
            assert_relative_eq!(
                n[neutral::H2] * 2.0 + n[neutral::H],
                2.0 * big_n,
                max_relative = 1e-14
            );
        }
    }
}
