//! The physics a scene composes: kernel, equation of state, shock capturing, MHD options.
//! What a scene does not name is not computed (a hydro scene has `mhd = None`).
use crate::error::{invalid, Result};
use crate::kernel::KernelKind;
use crate::sph::eos::Eos;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Physics {
    #[serde(default)]
    pub kernel: KernelKind,
    /// h = h_fact (m/ρ)^{1/3}; defaults to the kernel's value (spec §1).
    #[serde(default)]
    pub hfact: Option<f64>,
    /// Relative tolerance of the h–ρ iteration (Phantom default 1e-4, spec §2).
    #[serde(default = "default_tol_h")]
    pub tol_h: f64,
    pub eos: Eos,
    #[serde(default)]
    pub viscosity: Viscosity,
    /// Artificial conductivity α_u (needs an energy equation). Absent: off.
    #[serde(default)]
    pub conductivity: Option<f64>,
    /// Magnetic fields. Absent: pure hydrodynamics, no MHD arrays are allocated.
    #[serde(default)]
    pub mhd: Option<Mhd>,
    /// The neighbour search of the density loop (default: the cell list).
    #[serde(default)]
    pub neighbours: NeighbourSearchKind,
    /// Self-gravity (`gravity`). Absent: no gravity storage, no tree walk, no ζ.
    #[serde(default)]
    pub gravity: Option<GravityConfig>,
}

/// `[physics] neighbours`: which [`crate::neighbours::NeighbourSearch`] the density loop uses.
/// Both give the same neighbour sets; the order of the candidates differs, so results agree to
/// rounding (tests/gravity_collapse.rs). The default stays the cell list until a benchmark
/// shows where the tree wins.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NeighbourSearchKind {
    #[default]
    CellList,
    Tree,
}

/// `[physics.gravity]`: tree self-gravity with the PM07 softening of the scene's kernel
/// (`gravity` module docs). Open axes of the box are isolated boundaries, periodic ones use the
/// minimum image (no Ewald sum).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GravityConfig {
    /// Opening angle θ (Phantom's `tree_accuracy`, default 0.5), in (0, 1).
    #[serde(default = "default_theta")]
    pub theta: f64,
    /// Gravitational constant in code units (default 1).
    #[serde(rename = "G", default = "one")]
    pub g: f64,
}

fn default_theta() -> f64 {
    crate::gravity::DEFAULT_THETA
}

impl GravityConfig {
    fn validate(&self) -> Result<()> {
        if !(self.theta > 0.0 && self.theta < 1.0) {
            return Err(invalid(
                "physics.gravity.theta",
                self.theta,
                "the opening angle must be in (0, 1)",
            ));
        }
        if !(self.g > 0.0 && self.g.is_finite()) {
            return Err(invalid(
                "physics.gravity.G",
                self.g,
                "must be > 0 and finite",
            ));
        }
        Ok(())
    }
    /// The tree-gravity parameters for the scene's kernel.
    pub fn params(&self, kernel: KernelKind) -> crate::gravity::GravityParams {
        crate::gravity::GravityParams {
            theta: self.theta,
            kernel,
            g: self.g,
        }
    }
}

fn default_tol_h() -> f64 {
    1e-4
}

impl Physics {
    pub fn hfact(&self) -> f64 {
        self.hfact.unwrap_or(self.kernel.default_hfact())
    }
    pub fn validate(&self) -> Result<()> {
        let hf = self.hfact();
        if !(hf > 0.0 && hf.is_finite()) {
            return Err(invalid("physics.hfact", hf, "must be > 0"));
        }
        if !(self.tol_h > 0.0 && self.tol_h < 0.1) {
            return Err(invalid("physics.tol_h", self.tol_h, "must be in (0, 0.1)"));
        }
        self.eos.validate()?;
        self.viscosity.validate()?;
        if let Some(a) = self.conductivity {
            if !self.eos.has_energy() {
                return Err(invalid(
                    "physics.conductivity",
                    a,
                    "artificial conductivity needs an energy equation (eos type = \"adiabatic\")",
                ));
            }
            if !(a >= 0.0 && a.is_finite()) {
                return Err(invalid("physics.conductivity", a, "must be ≥ 0"));
            }
        }
        if let Some(m) = &self.mhd {
            m.validate()?;
        }
        if let Some(g) = &self.gravity {
            g.validate()?;
        }
        Ok(())
    }
}

/// Artificial viscosity (spec §3): q_a = −½ ρ_a v_sig,a (v_ab·r̂_ab) for approaching pairs with
/// v_sig,a = max(α_a v_w,a − β v_ab·r̂_ab, 0), v_w = √(c_s² + v_A²).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Viscosity {
    /// No artificial viscosity at all (neither α nor β terms).
    None,
    /// Constant α for every particle.
    Constant {
        alpha: f64,
        #[serde(default = "default_beta")]
        beta: f64,
    },
    /// Cullen & Dehnen (2010) switch with Phantom's defaults α ∈ [0, 1] (spec §3).
    CullenDehnen {
        #[serde(default)]
        alpha_min: f64,
        #[serde(default = "one")]
        alpha_max: f64,
        #[serde(default = "default_beta")]
        beta: f64,
    },
}

fn default_beta() -> f64 {
    2.0
}
fn one() -> f64 {
    1.0
}

impl Default for Viscosity {
    fn default() -> Self {
        Viscosity::CullenDehnen {
            alpha_min: 0.0,
            alpha_max: 1.0,
            beta: 2.0,
        }
    }
}

impl Viscosity {
    pub fn beta(&self) -> f64 {
        match *self {
            Viscosity::None => 0.0,
            Viscosity::Constant { beta, .. } | Viscosity::CullenDehnen { beta, .. } => beta,
        }
    }
    fn validate(&self) -> Result<()> {
        match *self {
            Viscosity::None => {}
            Viscosity::Constant { alpha, beta } => {
                if !(alpha >= 0.0 && alpha.is_finite()) {
                    return Err(invalid("physics.viscosity.alpha", alpha, "must be ≥ 0"));
                }
                if !(beta >= 0.0 && beta.is_finite()) {
                    return Err(invalid("physics.viscosity.beta", beta, "must be ≥ 0"));
                }
            }
            Viscosity::CullenDehnen {
                alpha_min,
                alpha_max,
                beta,
            } => {
                if !(alpha_min >= 0.0 && alpha_max >= alpha_min && alpha_max.is_finite()) {
                    return Err(invalid(
                        "physics.viscosity.alpha_min/alpha_max",
                        format!("{alpha_min}/{alpha_max}"),
                        "must satisfy 0 ≤ alpha_min ≤ alpha_max",
                    ));
                }
                if !(beta >= 0.0 && beta.is_finite()) {
                    return Err(invalid("physics.viscosity.beta", beta, "must be ≥ 0"));
                }
            }
        }
        Ok(())
    }
}

pub use crate::mhd::resistivity::Resistivity;

/// Constrained hyperbolic/parabolic cleaning (Tricco & Price 2012; Tricco, Price & Bate 2016).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cleaning {
    /// c_h = overcleanfac √(c_s² + v_A²) (Phantom default 1).
    #[serde(default = "one")]
    pub overcleanfac: f64,
    /// σ in 1/τ = σ c_h/h (Phantom `psidecayfac`, default 1).
    #[serde(default = "one")]
    pub psidecayfac: f64,
}

impl Default for Cleaning {
    fn default() -> Self {
        Cleaning {
            overcleanfac: 1.0,
            psidecayfac: 1.0,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mhd {
    #[serde(default)]
    pub resistivity: Resistivity,
    /// Absent: no cleaning, no ψ array.
    #[serde(default)]
    pub cleaning: Option<Cleaning>,
    /// Børve et al. (2001) source-term subtraction with Phantom's β taper (default on).
    #[serde(default = "yes")]
    pub borve: bool,
    /// Stop when mean h|∇·B|/|B| exceeds this (Phantom 0.1).
    #[serde(default = "default_divb_mean")]
    pub divb_stop_mean: f64,
    /// Stop when max h|∇·B|/|B| exceeds this (Phantom 100).
    #[serde(default = "default_divb_max")]
    pub divb_stop_max: f64,
    /// Non-ideal MHD (`config::nonideal`, `nonideal/`). Absent: ideal MHD, no η arrays, nothing computed.
    #[serde(default)]
    pub nonideal: Option<super::nonideal::NonIdeal>,
}

fn yes() -> bool {
    true
}
fn default_divb_mean() -> f64 {
    0.1
}
fn default_divb_max() -> f64 {
    100.0
}

impl Default for Mhd {
    fn default() -> Self {
        Mhd {
            resistivity: Resistivity::default(),
            cleaning: Some(Cleaning::default()),
            borve: true,
            divb_stop_mean: 0.1,
            divb_stop_max: 100.0,
            nonideal: None,
        }
    }
}

impl Mhd {
    fn validate(&self) -> Result<()> {
        self.resistivity.validate()?;
        if let Some(ni) = &self.nonideal {
            ni.validate()?;
        }
        if let Some(c) = &self.cleaning {
            if !(c.overcleanfac > 0.0 && c.overcleanfac.is_finite()) {
                return Err(invalid(
                    "physics.mhd.cleaning.overcleanfac",
                    c.overcleanfac,
                    "must be > 0",
                ));
            }
            if !(c.psidecayfac >= 0.0 && c.psidecayfac.is_finite()) {
                return Err(invalid(
                    "physics.mhd.cleaning.psidecayfac",
                    c.psidecayfac,
                    "must be ≥ 0",
                ));
            }
        }
        Ok(())
    }
    /// True if the resistivity switch needs |∇B| per particle.
    pub fn needs_gradb(&self) -> bool {
        self.resistivity.needs_gradb()
    }
}

impl From<&Physics> for crate::state::Storage {
    /// The arrays a scene's physics needs (and nothing else).
    fn from(physics: &Physics) -> Self {
        crate::state::Storage {
            energy: physics.eos.has_energy(),
            alpha0: match physics.viscosity {
                Viscosity::CullenDehnen { alpha_max, .. } => Some(alpha_max),
                _ => None,
            },
            mhd: physics.mhd.as_ref().map(|m| crate::state::MhdStorage {
                gradb: m.needs_gradb(),
                cleaning: m.cleaning.is_some(),
                eta: m.nonideal.is_some(),
                network: m.nonideal.as_ref().is_some_and(|ni| ni.uses_network()),
            }),
            gravity: physics.gravity.is_some(),
        }
    }
}
