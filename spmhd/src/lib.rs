//! # spmhd — smoothed particle magnetohydrodynamics in the Phantom tradition
//!
//! A harness that follows Phantom's SPMHD (Price et al. 2018, PASA 35 e031), written from the
//! equations in `shared/spec/spmhd.md`. A step is: neighbours → density loop (h–ρ with Ω, then
//! ∇·B, J, ∇·v, ∇×v with converged densities) → equation of state → force loop → timestep →
//! KDK leapfrog.
//!
//! ## Code units
//! As in Phantom (spec §10): lengths, masses and times in (udist, umass, utime) chosen by the scene,
//! **μ0 = 1**, so the magnetic pressure is B²/2, v_A² = B²/ρ and J = ∇×B with no 4π or c. A field in
//! Gauss converts as B_code = B_G / √(4π umass/udist)/utime. Setups that quote "B/√(4π)" values
//! (Ryu & Jones; Brio & Wu) enter them directly as code-unit fields.
//!
//! ## Layout (one file per stage)
//! `kernel` (cubic, Wendland C4, quintic), `neighbours` (cell lists, periodic/open), `density`,
//! `eos`, `viscosity` (Cullen–Dehnen), `resistivity` (three artificial-resistivity variants),
//! `cleaning`, `nonideal` (η, D, heating, split diffusion), `sts` (AAG96, RKL2), `force`,
//! `timestep`, `integrate`, `derivs` (one evaluation), `diagnostics`,
//! `setups/`, `scene` (TOML), `dump` (restartable snapshots), `run` (a scene's run loop).
//! Physics a scene does not name is not allocated nor computed.
//!
//! ## Scenes and the command line
//! A scene (TOML, [`scene::Scene`]) names a `[setup]` (`standing_alfven`, `circular_alfven`,
//! `orszag_tang`, `current_loop`, `sine_decay`, `shock_tube` with `problem` = `brio_wu`, `ryu_jones1a`,
//! `ryu_jones2a` or `sod`, `hall_shock` — spec §9.1(b), reference in
//! `setups::hall_shock_reference`; `cshock` — spec §9.3, reference in
//! `setups::cshock_reference`), `[physics]` (kernel, h_fact, eos, viscosity, conductivity and an
//! optional `[physics.mhd]` with `resistivity` = `none` | `price2018` | `tricco_price2013` |
//! `tricco_price2013_averaged` and optional `cleaning`), `[run]` (t_end, dt_max, dt_fixed,
//! tol_v, timestep coefficients) and `[output]`. `nimhd run SCENE.toml [--restart DUMP]
//! [--threads N]` runs it (ready scenes in `examples/scenes/`); `nimhd bench spmhd-wave` times
//! the issue-5 benchmark (figures in `spmhd/BENCHMARKS.md`).
//!
//! ## Non-ideal MHD (`nonideal`, `sts`)
//! `[physics.mhd.nonideal]` with `eta = { type = "semi_constant", C_OR, C_HE, C_AD }` (code units,
//! η_O = C_OR, η_H = C_HE|B|, η_A = C_AD|B|²/ρ), `{ type = "constant", eta_ohm, eta_hall, eta_ambi }`
//! or `{ type = "network", nicil = { <NICIL flat names> }, mu }` (nicil per particle with a warm
//! start kept in [`particles::Magnetic::network`]); `units = { udist, umass, utime }` (cgs per code
//! unit, for the network), `c_diff` (0.12), `c_hall` (1/4π) and `integrator` = `explicit` |
//! `sts` | `rkl2`, with `max_ratio` capping a super-step in dt_diff (none for `sts`, 25 for `rkl2`). η is computed once per evaluation after the density pass; the force loop adds
//! −m_b [D_a × r̂ F_a/ρ_a² + D_b × r̂ F_b/ρ_b²] with D = −η_O J − η_H J×B̂ + η_A (J×B̂)×B̂, the heating
//! (η_O|J|² + η_A|J×B̂|²)/ρ and dt_O, dt_H, dt_A (named in the step log: `ohmic`, `hall`,
//! `ambipolar`). With `sts`/`rkl2` the Ohmic and ambipolar parts are operator split and
//! sub-cycled over each Courant/force/Hall step (`integrate`). `nimhd converge` maps error
//! against wall time of the three integrators (figures in `spmhd/BENCHMARKS.md`).
// Component loops over the three axes read like the equations; keep them.
#![allow(clippy::needless_range_loop)]

pub mod cleaning;
pub mod density;
pub mod derivs;
pub mod diagnostics;
pub mod dump;
pub mod eos;
pub mod error;
pub mod force;
pub mod integrate;
pub mod io;
pub mod kernel;
pub mod neighbours;
pub mod nonideal;
pub mod particles;
pub mod physics;
pub mod resistivity;
pub mod scene;
pub mod setups;
pub mod simulation;
pub mod sts;
pub mod timestep;
pub mod vec3;
pub mod viscosity;

pub use error::{Result, SpmhdError};

#[cfg(test)]
mod test_cshock;
#[cfg(test)]
mod test_derivs;
#[cfg(test)]
mod test_evolve;
#[cfg(test)]
mod test_hall;
#[cfg(test)]
mod test_nonideal;
#[cfg(test)]
mod test_restart;
