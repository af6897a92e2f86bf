//! Grain bins, evaporation and grain-charging rate coefficients (spec §6.1, §6.3).
use crate::config::Config;
use crate::constants::{FOUR_PI, K_B, M_P, PI, Q_E};

/// The grain population: one bin (single size) or an MRN-type distribution (spec §6.1).
#[derive(Clone, Debug, PartialEq)]
pub struct GrainBins {
    /// Bin radius a_j \[cm\].
    pub radius: Vec<f64>,
    /// Grain mass m_g,j = (4π/3) a_j³ ρ_bulk \[g\].
    pub mass: Vec<f64>,
    /// n_G,j / ρ before evaporation [cm⁻³ per g cm⁻³] (ρ is the total density).
    pub number_per_rho: Vec<f64>,
}

impl GrainBins {
    /// Builds the bins the configuration asks for; `None` when there are no grains (na = 0 or fdg = 0).
    pub fn from_config(cfg: &Config) -> Option<GrainBins> {
        if cfg.na == 0 || (cfg.fdg <= 0.0 && !cfg.use_fdg_in) {
            return None;
        }
        let na = cfg.na;
        let mass_of = |a: f64| FOUR_PI / 3.0 * a * a * a * cfg.rho_bulk;
        let (radius, number_per_rho) = if let Some(a) = &cfg.a_grain {
            // Radii passed in: each bin holds an equal share of the dust mass [V2:741-764].
            let n = a
                .iter()
                .map(|&r| cfg.fdg / (na as f64 * mass_of(r)))
                .collect();
            (a.clone(), n)
        } else if na == 1 {
            (vec![cfg.a0_grain], vec![cfg.fdg / mass_of(cfg.a0_grain)])
        } else {
            // MRN: log-spaced bins, number weight w_j = a_{j-½}^{s+1} − a_{j+½}^{s+1}, bin radius at the log centre.
            let (lo, hi) = (cfg.an_grain.log10(), cfg.ax_grain.log10());
            let d = (hi - lo) / na as f64;
            let s1 = cfg.grain_slope + 1.0;
            let edge = |k: f64| 10f64.powf(lo + k * d);
            let radius: Vec<f64> = (0..na).map(|j| edge(j as f64 + 0.5)).collect();
            let w: Vec<f64> = (0..na)
                .map(|j| edge(j as f64).powf(s1) - edge(j as f64 + 1.0).powf(s1))
                .collect();
            let mass_weight: f64 = w.iter().zip(&radius).map(|(w, &a)| w * mass_of(a)).sum();
            (
                radius,
                w.iter().map(|w| cfg.fdg * w / mass_weight).collect(),
            )
        };
        let mass = radius.iter().map(|&a| mass_of(a)).collect();
        Some(GrainBins {
            radius,
            mass,
            number_per_rho,
        })
    }

    /// Number of bins.
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    /// True if there are no bins.
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }
}

/// Fraction of the grains that survive evaporation at T \[K\]: a piecewise-linear fit meant to mimic
/// Lenzuni, Gail & Henning (1995), as NICIL 2.1.1 defines it [V2:1432-1455].
pub fn evaporation_factor(t: f64) -> f64 {
    if t <= 725.0 {
        1.0
    } else if t <= 825.0 {
        1.0 - 0.001 * (t - 725.0)
    } else if t <= 1009.0 {
        1.0 - 0.004 * (t - 800.0)
    } else if t <= 1100.0 {
        0.117 - 0.0005 * (t - 1100.0)
    } else if t <= 1225.0 {
        0.117
    } else if t <= 1274.0 {
        0.117 - 0.0007 * (t - 1225.0)
    } else if t <= 1305.0 {
        0.117 - 0.0025 * (t - 1260.0)
    } else if t <= 1670.0 {
        0.005
    } else if t <= 1700.0 {
        0.005 - 0.0001 * (t - 1670.0)
    } else {
        0.0
    }
}

/// τ = a k_B T / e², the reduced temperature of Draine & Sutin (1987) for a grain of radius a.
pub fn reduced_temperature(a: f64, t: f64) -> f64 {
    a * K_B * t / (Q_E * Q_E)
}

/// Coulomb focusing for a charged particle meeting a neutral grain: 1 + sqrt(π/(2τ))
/// (Draine & Sutin 1987, eq. 3.3 with polarisation; NICIL [V2:618-631]).
#[inline]
pub fn focus_neutral(tau: f64) -> f64 {
    1.0 + (PI / (2.0 * tau)).sqrt()
}

/// Coulomb focusing for opposite charges (|Z| = 1): (1 + 1/τ)[1 + sqrt(2/(2+τ))] (Draine & Sutin 1987, eq. 3.4).
#[inline]
pub fn focus_opposite(tau: f64) -> f64 {
    (1.0 + 1.0 / tau) * (1.0 + (2.0 / (2.0 + tau)).sqrt())
}

/// The geometric collision factor S a² sqrt(8π k_B/m) that multiplies sqrt(T) and the focusing factor.
pub fn collision_prefactor(sticking: f64, a: f64, m_grams: f64) -> f64 {
    sticking * a * a * (8.0 * PI * K_B / m_grams).sqrt()
}

/// Grain mass in proton masses.
pub fn mass_mp(m_grams: f64) -> f64 {
    m_grams / M_P
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn single_grain_number_density() {
        // 0.1 μm grains, fdg = 0.01, ρ_bulk = 3: n_G = 7.958e11 ρ and m_g = 7.513e9 m_p (spec §3, §6.1).
        let g = GrainBins::from_config(&Config::default()).unwrap();
        assert_relative_eq!(g.number_per_rho[0], 7.958e11, max_relative = 1e-4);
        assert_relative_eq!(mass_mp(g.mass[0]), 7.513e9, max_relative = 1e-4);
        assert_relative_eq!(Q_E * Q_E / (g.radius[0] * K_B), 167.1, max_relative = 1e-3);
    }

    #[test]
    fn mrn_bins_conserve_dust_mass_and_match_nicil_fractions() {
        let cfg = Config {
            na: 10,
            ..Config::default()
        };
        let g = GrainBins::from_config(&cfg).unwrap();
        let mass: f64 = g
            .number_per_rho
            .iter()
            .zip(&g.mass)
            .map(|(n, m)| n * m)
            .sum();
        assert_relative_eq!(mass, cfg.fdg, max_relative = 1e-13);
        let frac: Vec<f64> = g
            .number_per_rho
            .iter()
            .zip(&g.mass)
            .map(|(n, m)| n * m / cfg.fdg)
            .collect();
        // Spec §6.1: the relative mass fractions for na = 10 run from 0.059 to 0.154.
        assert_relative_eq!(frac[0], 0.059, max_relative = 1e-2);
        assert_relative_eq!(frac[9], 0.154, max_relative = 1e-2);
        assert_relative_eq!(
            g.radius[0],
            10f64.powf(3e-6f64.log10() + 0.05 * (2.5e-5f64 / 3e-6).log10()),
            max_relative = 1e-14
        );
    }

    #[test]
    fn evaporation_is_continuous_enough_and_bounded() {
        assert_eq!(evaporation_factor(700.0), 1.0);
        assert_eq!(evaporation_factor(2000.0), 0.0);
        let mut t = 700.0;
        while t < 1800.0 {
            let f = evaporation_factor(t);
            assert!((0.0..=1.0).contains(&f), "F({t}) = {f}");
            t += 0.5;
        }
        assert_relative_eq!(evaporation_factor(1200.0), 0.117);
    }

    #[test]
    fn no_grains_when_switched_off() {
        assert!(GrainBins::from_config(&Config {
            fdg: 0.0,
            ..Config::default()
        })
        .is_none());
        assert!(GrainBins::from_config(&Config {
            na: 0,
            ..Config::default()
        })
        .is_none());
    }
}
