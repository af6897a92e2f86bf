//! The `[physics.mhd.nonideal]` table (module docs of [`crate::nonideal`] for the physics): where η
//! comes from, the code units, the integrator of the Ohmic and ambipolar terms and the timestep
//! coefficients, validated once.
use crate::error::{invalid, Result};
use serde::{Deserialize, Serialize};

/// C_diff (NICIL `Cdt_diff`, spec §6): nicil's constant.
pub const C_DIFF: f64 = nicil::CDT_DIFF;
/// C_Hall = 1/(4π) exactly (spec §6), nicil's [`nicil::CDT_HALL`]: NICIL's `Cdt_hall = 0.0795774`
/// literal is this value truncated to seven figures, a 4e-8 relative difference in dt_H that is
/// no physics. spmhd has always used 1/(4π), so no scene's step changes by this choice.
pub const C_HALL: f64 = nicil::CDT_HALL;

/// The code-unit system (cm, g, s per code unit).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Units {
    #[serde(default = "one")]
    pub udist: f64,
    #[serde(default = "one")]
    pub umass: f64,
    #[serde(default = "one")]
    pub utime: f64,
}

fn one() -> f64 {
    1.0
}

impl Default for Units {
    fn default() -> Self {
        Units {
            udist: 1.0,
            umass: 1.0,
            utime: 1.0,
        }
    }
}

impl Units {
    /// umass/udist³ [g cm⁻³].
    pub fn density(&self) -> f64 {
        self.umass / self.udist.powi(3)
    }
    /// udist/utime [cm s⁻¹].
    pub fn velocity(&self) -> f64 {
        self.udist / self.utime
    }
    /// √(4π umass/udist)/utime \[G\] (μ0 = 1 in code units, spec §10).
    pub fn b(&self) -> f64 {
        (4.0 * std::f64::consts::PI * self.umass / self.udist).sqrt() / self.utime
    }
    /// udist²/utime [cm² s⁻¹].
    pub fn eta(&self) -> f64 {
        self.udist * self.udist / self.utime
    }
    /// A field in gauss to code units: B_code = B_G/unit_B.
    pub fn b_from_gauss(&self, b_g: f64) -> f64 {
        b_g / self.b()
    }
    fn validate(&self) -> Result<()> {
        for (k, v) in [
            ("physics.mhd.nonideal.units.udist", self.udist),
            ("physics.mhd.nonideal.units.umass", self.umass),
            ("physics.mhd.nonideal.units.utime", self.utime),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(invalid(k, v, "must be > 0"));
            }
        }
        Ok(())
    }
}

/// Where the coefficients come from (module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum EtaSource {
    /// η_O = C_OR, η_H = C_HE|B|, η_A = C_AD|B|²/ρ in code units; an absent coefficient is off.
    SemiConstant {
        #[serde(default, rename = "C_OR")]
        c_or: Option<f64>,
        #[serde(default, rename = "C_HE")]
        c_he: Option<f64>,
        #[serde(default, rename = "C_AD")]
        c_ad: Option<f64>,
    },
    /// η's in code units; an absent one is off.
    Constant {
        #[serde(default)]
        eta_ohm: Option<f64>,
        #[serde(default)]
        eta_hall: Option<f64>,
        #[serde(default)]
        eta_ambi: Option<f64>,
    },
    /// nicil per particle (`nicil` = NICIL's flat names; its `use_ohm`, `use_hall`, `use_ambi` pick
    /// the terms). `mu` is the mean molecular mass in m_p for T (default nicil's μ_cold). With
    /// `table = { log_rho = [lo, hi], log_T = [lo, hi] }` (cgs; optional `d_log_rho`, `d_log_T`)
    /// η comes from a [`nicil::Table`] built once over that range (error ≤ 1e-3 at the default
    /// resolution, nicil's BENCHMARKS.md); particles outside it are solved exactly, warm.
    Network {
        #[serde(default)]
        nicil: Box<nicil::Config>,
        #[serde(default)]
        mu: Option<f64>,
        #[serde(default)]
        table: Option<NetworkTable>,
    },
}

/// The `table` of the network η: the (ρ, T) range in cgs and the node spacings, and the table once
/// built (shared by clones of the configuration, not serialised).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkTable {
    /// log₁₀ ρ [g cm⁻³] range.
    pub log_rho: [f64; 2],
    /// log₁₀ T \[K\] range.
    #[serde(rename = "log_T")]
    pub log_t: [f64; 2],
    /// Node spacing in log₁₀ ρ (default nicil's 0.1).
    #[serde(default = "d_log_rho")]
    pub d_log_rho: f64,
    /// Node spacing in log₁₀ T below 400 K (default nicil's 0.05; 16 times finer above).
    #[serde(default = "d_log_t", rename = "d_log_T")]
    pub d_log_t: f64,
    #[serde(skip)]
    built: std::sync::Arc<std::sync::OnceLock<nicil::Table>>,
}

fn d_log_rho() -> f64 {
    nicil::table::DEFAULT_D_LOG_RHO
}
fn d_log_t() -> f64 {
    nicil::table::DEFAULT_D_LOG_T
}

impl PartialEq for NetworkTable {
    fn eq(&self, o: &Self) -> bool {
        self.log_rho == o.log_rho
            && self.log_t == o.log_t
            && self.d_log_rho == o.d_log_rho
            && self.d_log_t == o.d_log_t
    }
}

impl NetworkTable {
    /// The grid these settings ask for.
    pub fn grid(&self) -> Result<nicil::Grid> {
        nicil::Grid::covering(
            (self.log_rho[0], self.log_rho[1]),
            self.d_log_rho,
            (self.log_t[0], self.log_t[1]),
            self.d_log_t,
        )
        .map_err(|e| invalid("physics.mhd.nonideal.eta.table", "range", &e.to_string()))
    }

    /// The table for `nicil`, built on first use (about 1 µs of solving per node, in parallel).
    pub fn get(&self, nicil: &nicil::Nicil) -> Result<&nicil::Table> {
        if let Some(t) = self.built.get() {
            return Ok(t);
        }
        let t = nicil::Table::build(nicil, self.grid()?)
            .map_err(|e| invalid("physics.mhd.nonideal.eta.table", "build", &e.to_string()))?;
        Ok(self.built.get_or_init(|| t))
    }
}

/// How the Ohmic and ambipolar terms are advanced (Hall always goes with the main step).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// In the force loop; dt_O and dt_A limit the step (Phantom today).
    #[default]
    Explicit,
    /// Operator split, AAG96 super-timestepping over the Courant/force/Hall step (spec §7).
    Sts,
    /// Operator split, RKL2 (Meyer, Balsara & Aslam 2014) over the same step.
    Rkl2,
}

impl Integrator {
    pub fn name(self) -> &'static str {
        match self {
            Integrator::Explicit => "explicit",
            Integrator::Sts => "sts",
            Integrator::Rkl2 => "rkl2",
        }
    }
}

/// The `[physics.mhd.nonideal]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NonIdeal {
    pub eta: EtaSource,
    #[serde(default)]
    pub units: Units,
    #[serde(default)]
    pub integrator: Integrator,
    /// C_diff for dt_O, dt_A (default NICIL's 0.12).
    #[serde(default = "c_diff")]
    pub c_diff: f64,
    /// C_Hall for dt_H (default NICIL's 1/4π).
    #[serde(default = "c_hall")]
    pub c_hall: f64,
    /// Largest super-step of the split integrators in units of dt_diff: each step dt is cut into
    /// ⌈dt/(max_ratio dt_diff)⌉ equal super-steps. The time error of a super-step grows with its
    /// length, so this trades cost for accuracy (`nimhd converge` measures both). `inf`: no cap.
    /// Default: for `sts` none, one super-step per step as Phantom (spec §7); for `rkl2`
    /// [`RKL2_MAX_RATIO`].
    #[serde(default)]
    pub max_ratio: Option<f64>,
}

fn c_diff() -> f64 {
    C_DIFF
}
fn c_hall() -> f64 {
    C_HALL
}

/// Which terms are on: nicil's own type.
pub use nicil::Terms;

impl NonIdeal {
    pub fn terms(&self) -> Terms {
        match &self.eta {
            EtaSource::SemiConstant { c_or, c_he, c_ad } => Terms {
                ohm: c_or.is_some(),
                hall: c_he.is_some(),
                ambi: c_ad.is_some(),
            },
            EtaSource::Constant {
                eta_ohm,
                eta_hall,
                eta_ambi,
            } => Terms {
                ohm: eta_ohm.is_some(),
                hall: eta_hall.is_some(),
                ambi: eta_ambi.is_some(),
            },
            EtaSource::Network { nicil, .. } => Terms {
                ohm: nicil.use_ohm,
                hall: nicil.use_hall,
                ambi: nicil.use_ambi,
            },
        }
    }
    /// True if the Ohmic/ambipolar part is operator split (STS or RKL2).
    pub fn split(&self) -> bool {
        let t = self.terms();
        self.integrator != Integrator::Explicit && (t.ohm || t.ambi)
    }
    /// The super-step cap in effect (see [`NonIdeal::max_ratio`]).
    pub fn super_step_cap(&self) -> Option<f64> {
        match (self.max_ratio, self.integrator) {
            (Some(r), _) => Some(r),
            (None, Integrator::Rkl2) => Some(RKL2_MAX_RATIO),
            (None, _) => None,
        }
    }
    pub fn uses_network(&self) -> bool {
        matches!(self.eta, EtaSource::Network { .. })
    }
    pub fn validate(&self) -> Result<()> {
        self.units.validate()?;
        if !(self.c_diff > 0.0 && self.c_diff.is_finite()) {
            return Err(invalid(
                "physics.mhd.nonideal.c_diff",
                self.c_diff,
                "must be > 0",
            ));
        }
        if !(self.c_hall > 0.0 && self.c_hall.is_finite()) {
            return Err(invalid(
                "physics.mhd.nonideal.c_hall",
                self.c_hall,
                "must be > 0",
            ));
        }
        if let Some(r) = self.max_ratio {
            if r.is_nan() || r < 1.0 {
                return Err(invalid(
                    "physics.mhd.nonideal.max_ratio",
                    r,
                    "must be ≥ 1 (super-step / dt_diff; inf for no cap)",
                ));
            }
        }
        let nonneg = |k: &str, v: Option<f64>| -> Result<()> {
            match v {
                Some(x) if !(x >= 0.0 && x.is_finite()) => Err(invalid(k, x, "must be ≥ 0")),
                _ => Ok(()),
            }
        };
        let finite = |k: &str, v: Option<f64>| -> Result<()> {
            match v {
                Some(x) if !x.is_finite() => Err(invalid(k, x, "must be finite")),
                _ => Ok(()),
            }
        };
        match &self.eta {
            EtaSource::SemiConstant { c_or, c_he, c_ad } => {
                nonneg("physics.mhd.nonideal.eta.C_OR", *c_or)?;
                finite("physics.mhd.nonideal.eta.C_HE", *c_he)?;
                nonneg("physics.mhd.nonideal.eta.C_AD", *c_ad)?;
            }
            EtaSource::Constant {
                eta_ohm,
                eta_hall,
                eta_ambi,
            } => {
                nonneg("physics.mhd.nonideal.eta.eta_ohm", *eta_ohm)?;
                finite("physics.mhd.nonideal.eta.eta_hall", *eta_hall)?;
                nonneg("physics.mhd.nonideal.eta.eta_ambi", *eta_ambi)?;
            }
            EtaSource::Network { nicil, mu, table } => {
                if let Some(t) = table {
                    t.grid()?;
                }
                if let Some(m) = mu {
                    if !(*m > 0.0 && m.is_finite()) {
                        return Err(invalid("physics.mhd.nonideal.eta.mu", m, "must be > 0"));
                    }
                }
                nicil::Nicil::new((**nicil).clone()).map_err(|e| {
                    invalid("physics.mhd.nonideal.eta.nicil", "table", &e.to_string())
                })?;
            }
        }
        if self.terms()
            == (Terms {
                ohm: false,
                hall: false,
                ambi: false,
            })
        {
            return Err(invalid(
                "physics.mhd.nonideal.eta",
                "no term",
                "name at least one of the Ohmic, Hall, ambipolar coefficients (or remove the table)",
            ));
        }
        Ok(())
    }
}

/// Default super-step cap of RKL2, in dt_diff. On the sine decay of `nimhd converge` (0.5 e-fold,
/// 2 304 particles, spatial error 2.9e-4) RKL2 differs from the explicit run by 2.1e-5–2.9e-5 with
/// this cap at dt_Courant/dt_diff = 20–400, against 4.8e-4 (R = 100) and 8.9e-3 (R = 400) uncapped;
/// the cap costs up to 4.1× the uncapped evaluations there (R = 400) and still 5.8–8.8× less wall
/// time than explicit steps (spmhd/BENCHMARKS.md).
pub const RKL2_MAX_RATIO: f64 = 25.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_convert_exactly() {
        // Spec §10: unit_B = √(4π umass/udist)/utime, unit_eta = udist²/utime.
        let u = Units {
            udist: 1e16,
            umass: 1.989e33,
            utime: 3.0e12,
        };
        let ub = (4.0 * std::f64::consts::PI * 1.989e33 / 1e16).sqrt() / 3.0e12;
        assert_eq!(u.b(), ub);
        assert_eq!(u.eta(), 1e32 / 3.0e12);
        assert_eq!(u.density(), 1.989e33 / 1e48);
        assert!((u.b_from_gauss(ub) - 1.0).abs() < 1e-15);
    }
}
