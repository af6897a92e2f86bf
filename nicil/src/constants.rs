//! Physical constants, species tables and derived composition (NICIL 2.1.1 values; spec §3).
//!
//! All values are cgs and are the exact numbers NICIL uses, so that the port reproduces its tables.
//! "Masses in m_p" means multiples of the proton mass (NICIL never uses the atomic mass unit).

/// π as NICIL writes it (10 decimals; kept so the port reproduces NICIL's numbers).
#[allow(clippy::approx_constant)]
pub const PI: f64 = 3.1415926536;
/// 4π as NICIL writes it.
pub const FOUR_PI: f64 = 12.5663706144;
/// Speed of light [cm s⁻¹].
pub const C_LIGHT: f64 = 2.997924e10;
/// Elementary charge \[esu\].
pub const Q_E: f64 = 4.8032068e-10;
/// Electron mass \[g\].
pub const M_E: f64 = 9.10938291e-28;
/// Proton mass \[g\].
pub const M_P: f64 = 1.67262158e-24;
/// Boltzmann constant [erg K⁻¹].
pub const K_B: f64 = 1.38066e-16;
/// Gravitational constant \[cgs\].
pub const G_NEWTON: f64 = 6.67408e-8;
/// Planck constant [erg s].
pub const H_PLANCK: f64 = 6.6260755e-27;
/// One electronvolt \[erg\].
pub const EV: f64 = 1.60217657e-12;
/// Machine epsilon as NICIL uses it.
pub const EPS: f64 = f64::EPSILON;
/// ε², NICIL's "zero" threshold for T, B, pivots and absolute floors.
pub const EPS2: f64 = f64::EPSILON * f64::EPSILON;
/// Electron mass in proton masses.
pub const ME_MP: f64 = M_E / M_P;

/// Neutral species, indexing [`ABUNDANCE`] and [`NEUTRAL_MASS`].
pub mod neutral {
    /// Index of H2.
    pub const H2: usize = 0;
    /// Index of H.
    pub const H: usize = 1;
    /// Index of He.
    pub const HE: usize = 2;
    /// Index of C.
    pub const C: usize = 3;
    /// Index of O.
    pub const O: usize = 4;
    /// Index of O2.
    pub const O2: usize = 5;
    /// Index of CO.
    pub const CO: usize = 6;
    /// Index of Si.
    pub const SI: usize = 7;
    /// Index of S.
    pub const S: usize = 8;
    /// Index of Mg.
    pub const MG: usize = 9;
    /// Index of K.
    pub const K: usize = 10;
    /// Index of Na.
    pub const NA: usize = 11;
    /// Number of neutral species.
    pub const COUNT: usize = 12;
    /// Printable names in index order.
    pub const NAMES: [&str; COUNT] = [
        "H2", "H", "He", "C", "O", "O2", "CO", "Si", "S", "Mg", "K", "Na",
    ];
}

/// Ions in NICIL's output order: the ten of the cosmic-ray network, then the three thermal-only ions.
pub mod ion {
    /// Index of H3⁺.
    pub const H3P: usize = 0;
    /// Index of HCO⁺.
    pub const HCOP: usize = 1;
    /// Index of O2⁺.
    pub const O2P: usize = 2;
    /// Index of H⁺.
    pub const HP: usize = 3;
    /// Index of He⁺.
    pub const HEP: usize = 4;
    /// Index of C⁺.
    pub const CP: usize = 5;
    /// Index of O⁺.
    pub const OP: usize = 6;
    /// Index of Si⁺.
    pub const SIP: usize = 7;
    /// Index of S⁺.
    pub const SP: usize = 8;
    /// Index of Mg⁺.
    pub const MGP: usize = 9;
    /// Index of H2⁺.
    pub const H2P: usize = 10;
    /// Index of K⁺.
    pub const KP: usize = 11;
    /// Index of Na⁺.
    pub const NAP: usize = 12;
    /// Ions of the cosmic-ray network.
    pub const N_CR: usize = 10;
    /// All ions (network + thermal-only).
    pub const COUNT: usize = 13;
    /// Printable names in index order.
    pub const NAMES: [&str; COUNT] = [
        "H3+", "HCO+", "O2+", "H+", "He+", "C+", "O+", "Si+", "S+", "Mg+", "H2+", "K+", "Na+",
    ];
    /// Column-name stems used by the reference tables (`n_H3p`, …).
    pub const COLUMN: [&str; COUNT] = [
        "H3p", "HCOp", "O2p", "Hp", "Hep", "Cp", "Op", "Sip", "Sp", "Mgp", "H2p", "Kp", "Nap",
    ];
}

/// Abundances relative to H nuclei with all hydrogen molecular [V2:460-471].
pub const ABUNDANCE: [f64; neutral::COUNT] = [
    0.921 / 2.0, // H2
    0.0,         // H
    0.0784,      // He
    7.74e-5,     // C
    3.78e-6,     // O
    4.42e-6,     // O2
    3.00e-5,     // CO
    1.70e-6,     // Si
    2.80e-5,     // S
    1.56e-6,     // Mg
    2.20e-10,    // K
    3.10e-9,     // Na
];

const M_H: f64 = 1.00784;
const M_HE: f64 = 4.0026;
const M_C: f64 = 12.0107;
const M_O: f64 = 15.9994;
const M_SI: f64 = 28.0855;
const M_S: f64 = 32.065;
const M_MG: f64 = 24.305;
const M_H2: f64 = 2.01410;
const M_K: f64 = 39.0983;
const M_NA: f64 = 22.9898;

/// Neutral masses in m_p [V2:474-486].
pub const NEUTRAL_MASS: [f64; neutral::COUNT] = [
    M_H2,
    M_H,
    M_HE,
    M_C,
    M_O,
    2.0 * M_O,
    M_C + M_O,
    M_SI,
    M_S,
    M_MG,
    M_K,
    M_NA,
];

/// Ion masses in m_p [V2:489-495]: X⁺ = m_X − m_e, except H3⁺ (3.02293) and HCO⁺ = m_H + m_C + m_O − m_e.
pub const ION_MASS: [f64; ion::COUNT] = [
    3.02293,
    M_H + M_C + M_O - ME_MP,
    2.0 * M_O - ME_MP,
    M_H - ME_MP,
    M_HE - ME_MP,
    M_C - ME_MP,
    M_O - ME_MP,
    M_SI - ME_MP,
    M_S - ME_MP,
    M_MG - ME_MP,
    M_H2 - ME_MP,
    M_K - ME_MP,
    M_NA - ME_MP,
];

/// Neutral parent of each network ion, used for the fallback guesses (H3⁺ has none) [V2:1566-1620].
pub const ION_PARENT: [Option<usize>; ion::N_CR] = [
    None,
    Some(neutral::CO),
    Some(neutral::O2),
    Some(neutral::H),
    Some(neutral::HE),
    Some(neutral::C),
    Some(neutral::O),
    Some(neutral::SI),
    Some(neutral::S),
    Some(neutral::MG),
];

/// One thermally ionisable species: its neutral, its ion, χ \[eV\] and g(ion)/g(neutral) \[V2:501-524\].
#[derive(Clone, Copy, Debug)]
pub struct SahaSpecies {
    /// Index in [`neutral`].
    pub neutral: usize,
    /// Index in [`ion`].
    pub ion: usize,
    /// Ionisation potential χ \[eV\].
    pub chi_ev: f64,
    /// Statistical-weight ratio g(ion)/g(neutral).
    pub g_ratio: f64,
}

/// The ten species NICIL ionises thermally (CO and O2 never are).
pub const SAHA_SPECIES: [SahaSpecies; 10] = [
    SahaSpecies {
        neutral: neutral::H,
        ion: ion::HP,
        chi_ev: 13.60,
        g_ratio: 0.5,
    },
    SahaSpecies {
        neutral: neutral::HE,
        ion: ion::HEP,
        chi_ev: 24.59,
        g_ratio: 2.0,
    },
    SahaSpecies {
        neutral: neutral::C,
        ion: ion::CP,
        chi_ev: 11.26,
        g_ratio: 2.0,
    },
    SahaSpecies {
        neutral: neutral::O,
        ion: ion::OP,
        chi_ev: 13.62,
        g_ratio: 2.0,
    },
    SahaSpecies {
        neutral: neutral::SI,
        ion: ion::SIP,
        chi_ev: 8.15,
        g_ratio: 2.0,
    },
    SahaSpecies {
        neutral: neutral::S,
        ion: ion::SP,
        chi_ev: 10.36,
        g_ratio: 2.0,
    },
    SahaSpecies {
        neutral: neutral::MG,
        ion: ion::MGP,
        chi_ev: 7.65,
        g_ratio: 2.0,
    },
    SahaSpecies {
        neutral: neutral::H2,
        ion: ion::H2P,
        chi_ev: 15.60,
        g_ratio: 0.5,
    },
    SahaSpecies {
        neutral: neutral::K,
        ion: ion::KP,
        chi_ev: 4.34,
        g_ratio: 0.5,
    },
    SahaSpecies {
        neutral: neutral::NA,
        ion: ion::NAP,
        chi_ev: 5.14,
        g_ratio: 0.5,
    },
];

/// H2 dissociation energy \[eV\] \[V2:498\].
pub const CHI_H2_DISSOCIATION_EV: f64 = 4.476;

/// Converts an energy in eV to a temperature χ/k_B \[K\].
pub fn ev_to_kelvin(chi_ev: f64) -> f64 {
    chi_ev * EV / K_B
}

/// Cold mean molecular mass μ_cold = Σ a_k m_k / Σ a_k over all neutrals [V2:714-721] (= 2.3082451254).
pub fn mu_cold() -> f64 {
    let num: f64 = ABUNDANCE
        .iter()
        .zip(NEUTRAL_MASS.iter())
        .map(|(a, m)| a * m)
        .sum();
    let den: f64 = ABUNDANCE.iter().sum();
    num / den
}

/// c²/4π, turning a conductivity [s⁻¹] into a diffusivity [cm² s⁻¹] (spec §8).
pub const C2_OVER_4PI: f64 = C_LIGHT * C_LIGHT / FOUR_PI;

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn mean_molecular_mass_matches_nicil_log() {
        // NICIL's start-up log prints 2.3082451254138321 for the driver's meanmolmass.
        assert_relative_eq!(mu_cold(), 2.308_245_125_413_832, max_relative = 1e-15);
        assert_relative_eq!(ABUNDANCE.iter().sum::<f64>(), 0.539047, max_relative = 1e-6);
    }

    #[test]
    fn derived_constants_match_spec() {
        assert_relative_eq!(C2_OVER_4PI, 7.15206e19, max_relative = 1e-5);
        assert_relative_eq!(ev_to_kelvin(1.0), 11604.425, max_relative = 1e-6);
        let saha = (2.0 * PI * M_E * K_B / (H_PLANCK * H_PLANCK)).powf(1.5);
        assert_relative_eq!(saha, 2.4147e15, max_relative = 1e-4);
    }
}
