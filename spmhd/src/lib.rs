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
//! `cleaning`, `force`, `timestep`, `integrate`, `derivs` (one evaluation), `diagnostics`,
//! `setups/`, `scene` (TOML), `dump` (restartable snapshots), `run` (a scene's run loop).
//! Physics a scene does not name is not allocated nor computed.
//!
//! ## Scenes and the command line
//! A scene (TOML, [`scene::Scene`]) names a `[setup]` (`standing_alfven`, `circular_alfven`,
//! `orszag_tang`, `current_loop`, `shock_tube` with `problem` = `brio_wu`, `ryu_jones1a`,
//! `ryu_jones2a` or `sod`), `[physics]` (kernel, h_fact, eos, viscosity, conductivity and an
//! optional `[physics.mhd]` with `resistivity` = `none` | `price2018` | `tricco_price2013` |
//! `tricco_price2013_averaged` and optional `cleaning`), `[run]` (t_end, dt_max, dt_fixed,
//! tol_v, timestep coefficients) and `[output]`. `nimhd run SCENE.toml [--restart DUMP]
//! [--threads N]` runs it (ready scenes in `examples/scenes/`); `nimhd bench spmhd-wave` times
//! the issue-5 benchmark (figures in `spmhd/BENCHMARKS.md`).
//!
//! ## Extending to non-ideal MHD
//! Constant-coefficient non-ideal terms add a field to [`physics::Mhd`], a per-particle
//! D = −η_O J − η_H J×B̂ + η_A (J×B̂)×B̂ computed after the gradient pass (J is already there,
//! with converged neighbour densities), its pair term at the marked place in `force.rs`, and
//! the η timesteps in `timestep.rs`.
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
mod test_derivs;
#[cfg(test)]
mod test_evolve;
#[cfg(test)]
mod test_nonideal;
