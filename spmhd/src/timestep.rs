//! Timestep limits (spec §6; Phantom `force.F90`, `timestep.f90`):
//!   Courant  dt_C = C_cour h_a / max(v_sig,max,a, v_w,a),  v_sig = max(v_w − β v_ab·r̂_ab, 0)
//!            over neighbours and both sides' v_w, C_cour = 0.3;
//!   force    dt_f = C_force √(h_a/|a_a|), C_force = 0.25;
//!   cleaning dt_ψ = C_cour h_a / c_h,a (binding only when overcleanfac > 1).
//! The global step is the minimum over particles and limits, capped by dt_max.
use serde::{Deserialize, Serialize};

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

/// Which limit set the step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limit {
    Courant,
    Force,
    Cleaning,
    DtMax,
    Fixed,
}

impl Limit {
    pub fn name(self) -> &'static str {
        match self {
            Limit::Courant => "courant",
            Limit::Force => "force",
            Limit::Cleaning => "cleaning",
            Limit::DtMax => "dt_max",
            Limit::Fixed => "fixed",
        }
    }
}

/// Minimum timesteps found in one force evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timesteps {
    pub courant: f64,
    pub force: f64,
    pub cleaning: f64,
}

impl Timesteps {
    /// The global step min(dt_C, dt_f, dt_ψ, dt_max) and the limit that set it.
    pub fn choose(&self, dt_max: f64) -> (f64, Limit) {
        let mut best = (dt_max, Limit::DtMax);
        for (dt, l) in [
            (self.courant, Limit::Courant),
            (self.force, Limit::Force),
            (self.cleaning, Limit::Cleaning),
        ] {
            if dt < best.0 {
                best = (dt, l);
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn chooses_the_smallest_limit() {
        let t = Timesteps {
            courant: 0.2,
            force: 0.1,
            cleaning: f64::INFINITY,
        };
        assert_eq!(t.choose(1.0), (0.1, Limit::Force));
        assert_eq!(t.choose(0.05), (0.05, Limit::DtMax));
    }
}
