//! The non-ideal MHD coefficients η_OR, η_HE, η_AD from the conductivities, and NICIL's three
//! constant-coefficient laws (spec §8, §9).
use crate::conductivity::Conductivities;
use crate::config::{Config, ConstantEta};
use crate::constants::{C2_OVER_4PI, C_LIGHT, FOUR_PI, M_E, Q_E};

/// η_OR, η_HE, η_AD [cm² s⁻¹]. η_HE carries the sign of σ_H.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Eta {
    /// Ohmic resistivity η_OR [cm² s⁻¹].
    pub ohm: f64,
    /// Hall coefficient η_HE [cm² s⁻¹] (signed).
    pub hall: f64,
    /// Ambipolar diffusion coefficient η_AD [cm² s⁻¹].
    pub ambi: f64,
}

/// Which coefficients are wanted; a switched-off one is exactly 0 and is not computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Terms {
    /// Compute η_OR.
    pub ohm: bool,
    /// Compute η_HE.
    pub hall: bool,
    /// Compute η_AD.
    pub ambi: bool,
}

/// η_OR = c²/(4πσ_O), η_HE = (c²/4π) σ_H/(σ_P²+σ_H²), η_AD = (c²/4π) S/(σ_O(σ_P²+σ_H²))
/// (Wurster 2016, eqs. 25–27). All zero unless σ_O > 0, as in NICIL [V2:2212-2240].
pub fn from_conductivities(c: &Conductivities, terms: Terms) -> Eta {
    if c.sigma_o.is_nan() || c.sigma_o <= 0.0 {
        return Eta::default();
    }
    let mut eta = Eta::default();
    if terms.ohm {
        eta.ohm = C2_OVER_4PI / c.sigma_o;
    }
    if terms.hall && c.sigma_h != 0.0 {
        let r = c.sigma_p.hypot(c.sigma_h);
        eta.hall = C2_OVER_4PI * (c.sigma_h / r) / r;
    }
    if terms.ambi {
        eta.ambi = C2_OVER_4PI * c.ambi_ratio();
    }
    eta
}

/// NICIL's constant-coefficient modes [V2:853-879, 2227-2240], B in gauss, ρ in g cm⁻³:
/// type 3 η = (C_OR, C_HE, C_AD); type 2 η_OR = C_OR, η_HE = C_HE B/√4π, η_AD = C_AD B²/(4πρ);
/// type 1 η_OR = m_e c²/(4π e² n_e), η_HE = ∓ c B/(4π e n_e), η_AD = B² ρ_n^α/(4π γ_AD ρ_i ρ^{α+1}).
pub fn constant(cfg: &Config, law: ConstantEta, rho: f64, b: f64, terms: Terms) -> Eta {
    let (ohm, hall, ambi) = match law {
        ConstantEta::Constant => (cfg.c_or, cfg.c_he, cfg.c_ad),
        ConstantEta::SemiConstant => (
            cfg.c_or,
            cfg.c_he * b / FOUR_PI.sqrt(),
            cfg.c_ad * b * b / (FOUR_PI * rho),
        ),
        ConstantEta::Physical => {
            let ohm = M_E * C_LIGHT * C_LIGHT / (FOUR_PI * Q_E * Q_E * cfg.n_e_cnst);
            let sign = if cfg.hall_lt_zero { -1.0 } else { 1.0 };
            let hall = sign * C_LIGHT * b / (FOUR_PI * Q_E * cfg.n_e_cnst);
            let ambi = b * b * cfg.rho_n_cnst.powf(cfg.alpha_ad)
                / (FOUR_PI * cfg.gamma_ad * cfg.rho_i_cnst * rho.powf(cfg.alpha_ad + 1.0));
            (ohm, hall, ambi)
        }
    };
    Eta {
        ohm: if terms.ohm { ohm } else { 0.0 },
        hall: if terms.hall { hall } else { 0.0 },
        ambi: if terms.ambi { ambi } else { 0.0 },
    }
}
