//! Run-time parameters with NICIL 2.1.1's names and defaults (spec §2), readable from TOML.
//!
//! The TOML form is a flat table of NICIL's own names, e.g.
//! ```toml
//! use_hall = false
//! zeta_cgs = 1.0e-16
//! na = 10          # MRN distribution in 10 bins between an_grain and ax_grain
//! NRtol = 1.0e-10
//! ```
//! Unknown keys and values that fail NICIL's initialisation checks are errors naming key, value and line.
use crate::error::ConfigError;

/// Which constant-coefficient law `eta_constant` selects (spec §9): NICIL's `eta_const_type`.
///
/// In TOML (and so in the C, Fortran and Python layers, which pass TOML) it stays NICIL's integer
/// 1, 2 or 3; any other integer is an error naming the key.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(try_from = "i64", into = "i64"))]
pub enum ConstantEta {
    /// Type 1: η from fixed n_e, ρ_i, ρ_n ("physical").
    Physical = 1,
    /// Type 2: η_OR = C_OR, η_HE = C_HE B/√4π, η_AD = C_AD B²/(4πρ) (NICIL's default).
    #[default]
    SemiConstant = 2,
    /// Type 3: η = (C_OR, C_HE, C_AD).
    Constant = 3,
}

impl TryFrom<i64> for ConstantEta {
    type Error = String;
    fn try_from(v: i64) -> Result<Self, String> {
        match v {
            1 => Ok(Self::Physical),
            2 => Ok(Self::SemiConstant),
            3 => Ok(Self::Constant),
            _ => Err(format!(
                "invalid value {v} for `eta_const_type`: must be 1, 2 or 3"
            )),
        }
    }
}

impl From<ConstantEta> for i64 {
    fn from(e: ConstantEta) -> i64 {
        e as i64
    }
}

/// Every NICIL parameter, flat, with NICIL's names. `Config::default()` is NICIL's default.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct Config {
    /// Number of grain-size bins: 1 = single size `a0_grain`; > 1 = MRN between `an_grain` and
    /// `ax_grain`; 0 = no grains at all (the network then has only the ten ions).
    pub na: usize,
    /// Compute η_OR. The ionisation is computed regardless; a switched-off η is exactly 0.
    pub use_ohm: bool,
    /// Compute η_HE.
    pub use_hall: bool,
    /// Compute η_AD.
    pub use_ambi: bool,
    /// Cosmic-ray ionisation on.
    pub ion_rays: bool,
    /// Thermal (Saha) ionisation on.
    pub ion_thermal: bool,
    /// Use ζ(Σ) = ζ₀ exp(−Σ/Σ_CR) + ζ_min (spec §6.7) instead of constant ζ.
    pub zeta_of_rho: bool,
    /// Dust fraction per bin comes from the caller ([`crate::Nicil::update_with_dust`]); no evaporation.
    pub use_fdg_in: bool,
    /// (Semi-)constant coefficients instead of the chemistry (spec §9).
    pub eta_constant: bool,
    /// Also run the strong-coupling checks.
    pub warn_approx: bool,
    /// Dust mass fraction: ρ_dust = fdg ρ, ρ_gas = (1 − fdg) ρ.
    pub fdg: f64,
    /// Grain radius for na = 1 \[cm\].
    pub a0_grain: f64,
    /// Smallest MRN radius \[cm\].
    pub an_grain: f64,
    /// Largest MRN radius \[cm\].
    pub ax_grain: f64,
    /// Slope of dn/da.
    pub grain_slope: f64,
    /// Grain radii passed in \[cm\] (NICIL's `a_grain_in`); each bin then holds an equal dust mass.
    pub a_grain: Option<Vec<f64>>,
    /// Grain material density [g cm⁻³].
    pub rho_bulk: f64,
    /// Largest total dust fraction accepted with `use_fdg_in`.
    pub fdg_max: f64,
    /// Cosmic-ray ionisation rate [s⁻¹] (the unattenuated value with `zeta_of_rho`).
    pub zeta_cgs: f64,
    /// Floor added to ζ(Σ) [s⁻¹].
    pub zeta_cgs_min: f64,
    /// Cosmic-ray attenuation column [g cm⁻²].
    #[cfg_attr(feature = "serde", serde(rename = "SigmaCR"))]
    pub sigma_cr: f64,
    /// Enhancement of the grain–neutral drag rate.
    pub delta_gn: f64,
    /// H2 polarisability \[Å³\].
    #[cfg_attr(feature = "serde", serde(rename = "pnH2"))]
    pub pn_h2: f64,
    /// Sticking probability of ions on grains.
    #[cfg_attr(feature = "serde", serde(rename = "ProbI"))]
    pub prob_i: f64,
    /// Sticking probability of electrons on grains.
    #[cfg_attr(feature = "serde", serde(rename = "ProbE"))]
    pub prob_e: f64,
    /// The constant law (NICIL's integer in TOML: 1 physical, 2 semi-constant, 3 constant).
    pub eta_const_type: ConstantEta,
    /// Constant Ohmic coefficient (types 2, 3).
    #[cfg_attr(feature = "serde", serde(rename = "C_OR"))]
    pub c_or: f64,
    /// Constant Hall coefficient (types 2, 3).
    #[cfg_attr(feature = "serde", serde(rename = "C_HE"))]
    pub c_he: f64,
    /// Constant ambipolar coefficient (types 2, 3).
    #[cfg_attr(feature = "serde", serde(rename = "C_AD"))]
    pub c_ad: f64,
    /// Electron density for type 1 [cm⁻³].
    pub n_e_cnst: f64,
    /// Ion density for type 1 [g cm⁻³].
    #[cfg_attr(feature = "serde", serde(rename = "rho_i_cnst"))]
    pub rho_i_cnst: f64,
    /// Neutral density for type 1 [g cm⁻³].
    #[cfg_attr(feature = "serde", serde(rename = "rho_n_cnst"))]
    pub rho_n_cnst: f64,
    /// Type 1 exponent.
    #[cfg_attr(feature = "serde", serde(rename = "alpha_AD"))]
    pub alpha_ad: f64,
    /// Type 1 ion–neutral drag coefficient [cm³ s⁻¹ g⁻¹].
    #[cfg_attr(feature = "serde", serde(rename = "gamma_AD"))]
    pub gamma_ad: f64,
    /// Type 1: η_HE < 0.
    pub hall_lt_zero: bool,
    /// exp(−χ/T) is taken as 0 when T ≤ Texp_thresh0 χ.
    #[cfg_attr(feature = "serde", serde(rename = "Texp_thresh0"))]
    pub texp_thresh0: f64,
    /// Warn when an η exceeds this [cm² s⁻¹].
    pub eta_thresh_cgs: f64,
    /// Newton iterations per initial guess.
    #[cfg_attr(feature = "serde", serde(rename = "NRctrmax"))]
    pub nr_ctr_max: i64,
    /// Relative Newton tolerance.
    #[cfg_attr(feature = "serde", serde(rename = "NRtol"))]
    pub nr_tol: f64,
    /// Negative results smaller than MPtol·max are round-off.
    #[cfg_attr(feature = "serde", serde(rename = "MPtol"))]
    pub mp_tol: f64,
    /// Dust fractions below this are zeroed.
    #[cfg_attr(feature = "serde", serde(rename = "MPval"))]
    pub mp_val: f64,
    /// Coefficient of the Ohmic and ambipolar timesteps.
    #[cfg_attr(feature = "serde", serde(rename = "Cdt_diff"))]
    pub cdt_diff: f64,
    /// Coefficient of the Hall timestep.
    #[cfg_attr(feature = "serde", serde(rename = "Cdt_hall"))]
    pub cdt_hall: f64,
    /// Port extension: after converging at `NRtol`, polish the network solution to a relative step of
    /// 1e-13 (one extra Newton step from a cold start). `false` reproduces NICIL's own stopping rule.
    pub polish: bool,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            na: 1,
            use_ohm: true,
            use_hall: true,
            use_ambi: true,
            ion_rays: true,
            ion_thermal: true,
            zeta_of_rho: false,
            use_fdg_in: false,
            eta_constant: false,
            warn_approx: false,
            fdg: 0.01,
            a0_grain: 1.0e-5,
            an_grain: 3.0e-6,
            ax_grain: 2.5e-5,
            grain_slope: -3.5,
            a_grain: None,
            rho_bulk: 3.0,
            fdg_max: 0.99,
            zeta_cgs: 1.2e-17,
            zeta_cgs_min: 1.1e-22,
            sigma_cr: 96.0,
            delta_gn: 1.3,
            pn_h2: 0.804,
            prob_i: 1.0,
            prob_e: 0.6,
            eta_const_type: ConstantEta::SemiConstant,
            c_or: 0.1,
            c_he: -0.5,
            c_ad: 0.01,
            n_e_cnst: 1.0e19,
            rho_i_cnst: 3.8e-11,
            rho_n_cnst: 3.8e-8,
            alpha_ad: 0.0,
            gamma_ad: 2.6e13,
            hall_lt_zero: true,
            texp_thresh0: 0.005,
            eta_thresh_cgs: 1.0e25,
            nr_ctr_max: 200,
            nr_tol: 1.0e-8,
            mp_tol: 1.0e-12,
            mp_val: 1.0e-100,
            cdt_diff: 0.12,
            cdt_hall: 0.0795774,
            polish: true,
        }
    }
}

/// Largest number of grain bins accepted (the network has 10 + 2na unknowns).
pub const MAX_BINS: usize = 200;

impl Config {
    /// Parses a flat TOML table of NICIL names over the defaults, then validates it.
    #[cfg(feature = "toml")]
    pub fn from_toml_str(text: &str) -> Result<Config, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(ConfigError::parse)?;
        cfg.validate().map_err(|e| match e {
            ConfigError::Invalid {
                key, value, reason, ..
            } => ConfigError::Invalid {
                key,
                value,
                reason,
                line: key_line(text, key),
            },
            other => other,
        })?;
        Ok(cfg)
    }

    /// Reads and validates a TOML file.
    #[cfg(feature = "toml")]
    pub fn from_toml_file(path: impl AsRef<std::path::Path>) -> Result<Config, ConfigError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
            source: std::sync::Arc::new(e),
        })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            ConfigError::Parse { message, source } => ConfigError::Parse {
                message: format!("{}: {message}", path.display()),
                source,
            },
            other => other,
        })
    }

    /// The constant-coefficient law, if `eta_constant`.
    pub fn constant_eta(&self) -> Option<ConstantEta> {
        if !self.eta_constant {
            return None;
        }
        Some(self.eta_const_type)
    }

    /// NICIL's initialisation checks [V2:665-688], plus the ranges the port needs.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn bad(
            key: &'static str,
            value: impl ToString,
            reason: &'static str,
        ) -> Result<(), ConfigError> {
            Err(ConfigError::Invalid {
                key,
                value: value.to_string(),
                reason,
                line: None,
            })
        }
        let finite_nonneg: [(&'static str, f64); 13] = [
            ("a0_grain", self.a0_grain),
            ("an_grain", self.an_grain),
            ("ax_grain", self.ax_grain),
            ("rho_bulk", self.rho_bulk),
            ("zeta_cgs", self.zeta_cgs),
            ("zeta_cgs_min", self.zeta_cgs_min),
            ("delta_gn", self.delta_gn),
            ("pnH2", self.pn_h2),
            ("n_e_cnst", self.n_e_cnst),
            ("rho_i_cnst", self.rho_i_cnst),
            ("rho_n_cnst", self.rho_n_cnst),
            ("gamma_AD", self.gamma_ad),
            ("eta_thresh_cgs", self.eta_thresh_cgs),
        ];
        for (key, v) in finite_nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return bad(key, v, "must be finite and ≥ 0");
            }
        }
        for (key, v) in [
            ("C_OR", self.c_or),
            ("C_HE", self.c_he),
            ("C_AD", self.c_ad),
            ("alpha_AD", self.alpha_ad),
        ] {
            if !v.is_finite() {
                return bad(key, v, "must be finite");
            }
        }
        if !(0.0..1.0).contains(&self.fdg) {
            return bad("fdg", self.fdg, "dust fraction must satisfy 0 ≤ fdg < 1");
        }
        if self.na > MAX_BINS {
            return bad("na", self.na, "at most 200 grain bins");
        }
        if !(self.sigma_cr.is_finite() && self.sigma_cr > 0.0) {
            return bad("SigmaCR", self.sigma_cr, "must be finite and > 0");
        }
        for (key, v) in [("ProbI", self.prob_i), ("ProbE", self.prob_e)] {
            if !(0.0..=1.0).contains(&v) {
                return bad(key, v, "a sticking probability must lie in [0, 1]");
            }
        }
        if !(self.fdg_max > 0.0 && self.fdg_max <= 1.0) {
            return bad("fdg_max", self.fdg_max, "must lie in (0, 1]");
        }
        let grains = self.na > 0 && (self.fdg > 0.0 || self.use_fdg_in);
        if grains {
            if self.rho_bulk <= 0.0 {
                return bad("rho_bulk", self.rho_bulk, "grains need a bulk density > 0");
            }
            if let Some(a) = &self.a_grain {
                if a.len() != self.na {
                    return bad("a_grain", format!("{a:?}"), "needs exactly na radii");
                }
                if let Some(x) = a.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
                    return bad("a_grain", x, "radii must be finite and > 0");
                }
            } else if self.na == 1 {
                if self.a0_grain <= 0.0 {
                    return bad("a0_grain", self.a0_grain, "grain radius must be > 0");
                }
            } else {
                if self.an_grain <= 0.0 {
                    return bad("an_grain", self.an_grain, "smallest MRN radius must be > 0");
                }
                // NICIL accepts ax = an, but the bins then have zero width and the number weights are 0/0.
                if self.ax_grain <= self.an_grain {
                    return bad(
                        "ax_grain",
                        self.ax_grain,
                        "largest MRN radius must exceed an_grain (use a_grain for equal radii)",
                    );
                }
                if !self.grain_slope.is_finite() || self.grain_slope == -1.0 {
                    return bad(
                        "grain_slope",
                        self.grain_slope,
                        "slope must be finite and ≠ −1",
                    );
                }
            }
        }
        if !(1.0e-15..=0.1).contains(&self.nr_tol) {
            return bad(
                "NRtol",
                self.nr_tol,
                "Newton tolerance must lie in [1e-15, 0.1]",
            );
        }
        if self.nr_ctr_max <= 10 {
            return bad("NRctrmax", self.nr_ctr_max, "must exceed 10 iterations");
        }
        if !(self.texp_thresh0.is_finite() && self.texp_thresh0 >= 0.0) {
            return bad("Texp_thresh0", self.texp_thresh0, "must be finite and ≥ 0");
        }
        if !(self.mp_tol.is_finite() && self.mp_tol >= 0.0) {
            return bad("MPtol", self.mp_tol, "must be finite and ≥ 0");
        }
        if !(self.mp_val.is_finite() && self.mp_val >= 0.0) {
            return bad("MPval", self.mp_val, "must be finite and ≥ 0");
        }
        for (key, v) in [("Cdt_diff", self.cdt_diff), ("Cdt_hall", self.cdt_hall)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, v, "timestep coefficient must be > 0");
            }
        }
        Ok(())
    }
}

#[cfg(feature = "toml")]
/// Line (1-based) where `key = …` appears in a flat TOML text.
fn key_line(text: &str, key: &str) -> Option<usize> {
    text.lines()
        .position(|l| {
            let l = l.trim_start();
            l.strip_prefix(key)
                .is_some_and(|rest| rest.trim_start().starts_with('='))
        })
        .map(|i| i + 1)
}

#[cfg(all(test, feature = "toml"))]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_round_trip() {
        let d = Config::default();
        d.validate().unwrap();
        let text = toml::to_string(&d).unwrap();
        assert_eq!(Config::from_toml_str(&text).unwrap(), d);
        assert_eq!(Config::from_toml_str("").unwrap(), d);
    }

    #[test]
    fn flat_nicil_names_are_accepted() {
        let c = Config::from_toml_str(
            "use_hall = false\nC_OR = 0.2\nNRtol = 1e-10\nna = 10\nSigmaCR = 90.0",
        )
        .unwrap();
        assert!(!c.use_hall);
        assert_eq!(c.c_or, 0.2);
        assert_eq!(c.nr_tol, 1e-10);
        assert_eq!(c.na, 10);
        assert_eq!(c.sigma_cr, 90.0);
    }

    #[test]
    fn bad_value_names_key_value_and_line() {
        let e = Config::from_toml_str("use_ohm = true\nfdg = 1.5\n").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("`fdg`") && msg.contains("1.5") && msg.contains("line 2"),
            "{msg}"
        );
        let e = Config::from_toml_str("NRtol = 1e-20")
            .unwrap_err()
            .to_string();
        assert!(e.contains("NRtol") && e.contains("line 1"), "{e}");
        let e = Config::from_toml_str("eta_const_type = 4")
            .unwrap_err()
            .to_string();
        assert!(e.contains("eta_const_type") && e.contains("line 1"), "{e}");
        for (i, law) in [
            ConstantEta::Physical,
            ConstantEta::SemiConstant,
            ConstantEta::Constant,
        ]
        .into_iter()
        .enumerate()
        {
            let text = format!("eta_const_type = {}", i + 1);
            let c = Config::from_toml_str(&text).unwrap();
            assert_eq!(c.eta_const_type, law);
            // Written back as NICIL's integer, not a variant name.
            assert!(toml::to_string(&c).unwrap().contains(&text));
        }
        let e = Config::from_toml_str("na = 3\ngrain_slope = -1.0")
            .unwrap_err()
            .to_string();
        assert!(e.contains("grain_slope") && e.contains("line 2"), "{e}");
    }

    #[test]
    fn unknown_key_is_an_error_with_its_line() {
        let e = Config::from_toml_str("fdg = 0.01\nzeta = 1e-17\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("zeta") && e.contains("line 2"), "{e}");
    }
}
