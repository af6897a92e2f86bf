//! The `[run]` and `[output]` tables: run control, timestep coefficients, dump and log schedule.
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunControl {
    pub t_end: f64,
    /// Upper limit on dt (default: no limit).
    #[serde(default)]
    pub dt_max: Option<f64>,
    /// Fixed dt instead of the computed one (the run stops with an error if the computed step is
    /// ever smaller, as Phantom's fixed-step tests do).
    #[serde(default)]
    pub dt_fixed: Option<f64>,
    /// Phantom's velocity iteration tolerance tol_v (absent: off).
    #[serde(default)]
    pub tol_v: Option<f64>,
    #[serde(default)]
    pub max_steps: Option<u64>,
    #[serde(default)]
    pub timestep: TimestepParams,
    /// `"global"` (default: one step for all, the KDK leapfrog) or `"block"` (individual
    /// power-of-two steps below dt_max, `integrate::block`; needs `dt_max`).
    #[serde(default)]
    pub timesteps: Timestepping,
    /// Block steps only: Phantom's dynamic dt_max, the density ratio per bin change (absent: off).
    #[serde(default)]
    pub dtmax_dratio: Option<f64>,
    /// Stop at the end of the first step whose ρ_max ≥ this [g cm⁻³] (Phantom's `rhofinal_cgs`;
    /// needs a setup with code units, e.g. `sphere_in_box`). Absent: off.
    #[serde(default)]
    pub rho_max: Option<f64>,
}

/// Global or individual (block) timesteps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Timestepping {
    #[default]
    Global,
    Block,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Directory for the log and dumps (created).
    #[serde(default = "default_dir")]
    pub dir: String,
    /// Simulated time between dumps (absent: only the final dump).
    #[serde(default)]
    pub dump_interval: Option<f64>,
    /// Log every n-th step (default 1).
    #[serde(default = "one")]
    pub log_every: u64,
    /// Also write each dump in Phantom's format (`phantom_<step>`, read by sarracen and splash;
    /// needs a setup with code units). Default false.
    #[serde(default)]
    pub phantom: bool,
}

fn default_dir() -> String {
    "out".into()
}
fn one() -> u64 {
    1
}

impl Default for Output {
    fn default() -> Self {
        Output {
            dir: default_dir(),
            dump_interval: None,
            log_every: 1,
            phantom: false,
        }
    }
}

/// Courant and force coefficients (spec §6; `timestep`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimestepParams {
    #[serde(default = "c_cour")]
    pub c_cour: f64,
    #[serde(default = "c_force")]
    pub c_force: f64,
}

fn c_cour() -> f64 {
    0.3
}
fn c_force() -> f64 {
    0.25
}

impl Default for TimestepParams {
    fn default() -> Self {
        TimestepParams {
            c_cour: 0.3,
            c_force: 0.25,
        }
    }
}
