//! Timestep limits (spec §6; Phantom `force.F90`, `timestep.f90`):
//!   Courant  dt_C = C_cour h_a / max(v_sig,max,a, v_w,a),  v_sig = max(v_w − β v_ab·r̂_ab, 0)
//!            over neighbours and both sides' v_w, C_cour = 0.3;
//!   force    dt_f = C_force √(h_a/|a_a|), C_force = 0.25;
//!   cleaning dt_ψ = C_cour h_a / c_h,a (binding only when overcleanfac > 1);
//!   non-ideal dt_O = C_diff h²/η_O, dt_A = C_diff h²/η_A, dt_H = C_Hall h²/|η_H| (NICIL
//!            `nicil.F90`:2270-2284; C_diff = 0.12, C_Hall = 1/4π). With an operator-split
//!            Ohmic/ambipolar integrator (STS, RKL2) dt_O and dt_A leave the step and only set
//!            `diffusion` = min(dt_O, dt_A), the explicit limit of the sub-cycle (spec §7).
//! The global step is the minimum over particles and limits, capped by dt_max. "No limit" is
//! `f64::INFINITY` everywhere (nicil's `timestep::timesteps` included), the identity of `min`.
//! The coefficients (`c_cour`, `c_force`) are configuration (`config::TimestepParams`). [`bins`] is
//! the block-step scheduler (per-particle dt → power-of-two bins → the particles due); the
//! evaluation already takes the active set.

pub mod bins;

/// Which limit set the step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limit {
    Courant,
    Force,
    Cleaning,
    Ohmic,
    Hall,
    Ambipolar,
    DtMax,
    Fixed,
}

impl Limit {
    pub fn name(self) -> &'static str {
        match self {
            Limit::Courant => "courant",
            Limit::Force => "force",
            Limit::Cleaning => "cleaning",
            Limit::Ohmic => "ohmic",
            Limit::Hall => "hall",
            Limit::Ambipolar => "ambipolar",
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
    /// dt_O, dt_H, dt_A joining the step (∞ when off or operator split).
    pub ohmic: f64,
    pub hall: f64,
    pub ambipolar: f64,
    /// min(dt_O, dt_A) whatever the integrator (∞ without those terms).
    pub diffusion: f64,
}

impl Timesteps {
    /// All limits infinite.
    pub fn unlimited() -> Self {
        Timesteps {
            courant: f64::INFINITY,
            force: f64::INFINITY,
            cleaning: f64::INFINITY,
            ohmic: f64::INFINITY,
            hall: f64::INFINITY,
            ambipolar: f64::INFINITY,
            diffusion: f64::INFINITY,
        }
    }

    /// The global step min(dt_C, dt_f, dt_ψ, dt_O, dt_H, dt_A, dt_max) and the limit that set it.
    pub fn choose(&self, dt_max: f64) -> (f64, Limit) {
        let mut best = (dt_max, Limit::DtMax);
        for (dt, l) in [
            (self.courant, Limit::Courant),
            (self.force, Limit::Force),
            (self.cleaning, Limit::Cleaning),
            (self.ohmic, Limit::Ohmic),
            (self.hall, Limit::Hall),
            (self.ambipolar, Limit::Ambipolar),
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
            ..Timesteps::unlimited()
        };
        assert_eq!(t.choose(1.0), (0.1, Limit::Force));
        assert_eq!(t.choose(0.05), (0.05, Limit::DtMax));
        let t = Timesteps {
            hall: 0.03,
            ambipolar: 0.02,
            diffusion: 0.001, // not a limit by itself
            ..t
        };
        assert_eq!(t.choose(1.0), (0.02, Limit::Ambipolar));
    }
}
