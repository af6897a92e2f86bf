//! # spmhd — smoothed particle magnetohydrodynamics in the Phantom tradition
//!
//! A harness that follows Phantom's SPMHD (Price et al. 2018, PASA 35 e031), written from the
//! equations in `shared/spec/spmhd.md`. A step is: neighbours → density loop (h–ρ with Ω, then
//! ∇·B, J, ∇·v, ∇×v with converged densities) → equation of state → non-ideal η → force loop →
//! timestep → KDK leapfrog, with the split diffusion between the first kick and the drift.
//!
//! ## Code units
//! As in Phantom (spec §10): lengths, masses and times in (udist, umass, utime) chosen by the scene,
//! **μ0 = 1**, so the magnetic pressure is B²/2, v_A² = B²/ρ and J = ∇×B with no 4π or c. A field in
//! Gauss converts as B_code = B_G / √(4π umass/udist)/utime. Setups that quote "B/√(4π)" values
//! (Ryu & Jones; Brio & Wu) enter them directly as code-unit fields.
//!
//! ## Layout (folders follow the pipeline; no module imports one that imports it back)
//! | module | holds |
//! |---|---|
//! | [`config`] | `[physics]`, `[physics.mhd.nonideal]`, `[run]`, `[output]`: serde types validated once |
//! | [`scene`] | a scene = setup + config, parsed from TOML |
//! | [`state`] | particles as a structure of arrays, optional blocks (thermal, MHD, non-ideal), the active set |
//! | [`kernel`] | the kernel trait and its gradient factor, one file per kernel |
//! | [`neighbours`] | the box (`Domain::nearest`), the CSR neighbour list, the search trait (cell list, kd-tree) |
//! | [`sph`] | density and gradients, equation of state, viscosity switch |
//! | [`mhd`] | cleaning, Børve, `resistivity/` one file per artificial-resistivity variant |
//! | [`nonideal`] | η (laws, nicil driver), D/heating/timesteps and their pair sum, split diffusion |
//! | [`gravity`] | tree self-gravity (PM07 softening, quadrupole walk) and its evaluation stage |
//! | [`force`] | the pair loop composing the modules' pair terms |
//! | [`evaluate`] | one evaluation over an active set, as ordered stages |
//! | [`timestep`] | the limits keyed by what sets them |
//! | [`integrate`] | leapfrog, block (individual) timesteps, STS/RKL2 |
//! | [`simulation`] | the run loop with dumps and log (the CLI only calls it) |
//! | [`io`] | dumps (restartable), the CSV step log |
//! | [`diagnostics`] | energies, ∇·B |
//! | [`setups`] | the `Problem` trait and one struct per problem, one registry line each |
//! | [`reference`](mod@reference) | 1-D reference solutions (shock tubes, Hall shock, C-shock), one shared RK4 |
//! | [`simd`] / [`memory`] | the vector width every hot loop obeys (`SPMHD_SIMD`); the allocator setting a driver calls first |
//!
//! Physics a scene does not name is not allocated nor computed.
//!
//! ## Where a newcomer adds …
//! * a **kernel**: a file in `kernel/` implementing [`kernel::Kernel`], its `KernelKind` variant and
//!   one arm of `with_kernel!`;
//! * an **EOS**: a variant of [`sph::eos::Eos`] with its arm in `pressure_soundspeed` (a law with
//!   its own state: a file in `sph/` plus that variant);
//! * a **resistivity variant**: a file in `mhd/resistivity/` with its `coefficient`, one
//!   [`mhd::resistivity::Resistivity`] variant and one arm of `pair_coefficient`;
//! * a **setup**: a struct implementing [`setups::Problem`] in its own file and one line in the
//!   `setups!` registry of `setups/mod.rs`;
//! * a **timestep limit**: a field of [`timestep::Timesteps`] with its [`timestep::Limit`]
//!   (the name in the log) and the line in `Timesteps::choose`; the stage that computes it sets it.
//!
//! ## Scenes and the command line
//! A scene (TOML, [`scene::Scene`]) names a `[setup]` (`standing_alfven`, `circular_alfven`,
//! `orszag_tang`, `current_loop`, `sine_decay`, `shock_tube` with `problem` = `brio_wu`, `ryu_jones1a`,
//! `ryu_jones2a` or `sod`, `hall_shock` — spec §9.1(b), reference in `reference::hall_shock`;
//! `cshock` — spec §9.3, reference in `reference::cshock`; `freefall` and `evrard`, isolated
//! self-gravitating spheres, `setups::collapse`), `[physics]` (kernel, h_fact, eos,
//! viscosity, conductivity and an optional `[physics.mhd]` with `resistivity` = `none` |
//! `price2018` | `tricco_price2013` | `tricco_price2013_averaged` and optional `cleaning`;
//! `neighbours` = `cell_list` (default) | `tree`; an optional `[physics.gravity]` with `theta`
//! (0.5) and `G` (1) turns self-gravity on), `[run]`
//! (t_end, dt_max, dt_fixed, tol_v, timestep coefficients, `timesteps` = `global` | `block`,
//! `dtmax_dratio`) and `[output]` (dir, dump_interval,
//! log_every; honoured by [`simulation::Simulation::run`]). `nimhd run SCENE.toml [--restart
//! DUMP] [--threads N]` runs it (ready scenes in `examples/scenes/`); `nimhd bench spmhd-wave`
//! times the issue-5 benchmark (figures in `spmhd/BENCHMARKS.md`).
//!
//! ## Non-ideal MHD (`nonideal`, `integrate::sts`)
//! `[physics.mhd.nonideal]` with `eta = { type = "semi_constant", C_OR, C_HE, C_AD }` (code units,
//! η_O = C_OR, η_H = C_HE|B|, η_A = C_AD|B|²/ρ), `{ type = "constant", eta_ohm, eta_hall, eta_ambi }`
//! or `{ type = "network", nicil = { <NICIL flat names> }, mu }` (nicil per particle with a warm
//! start kept in [`state::Magnetic::network`]); `units = { udist, umass, utime }` (cgs per code
//! unit, for the network), `c_diff` (0.12), `c_hall` (1/4π exactly, nicil's `CDT_HALL`; NICIL's
//! 0.0795774 literal is its seven-figure truncation) and `integrator` = `explicit` | `sts` |
//! `rkl2`, with `max_ratio` capping a super-step in dt_diff (none for `sts`, 25 for `rkl2`). η is
//! computed once per evaluation after the density pass; the force loop adds
//! −m_b [D_a × r̂ F_a/ρ_a² + D_b × r̂ F_b/ρ_b²] with D = −η_O J − η_H J×B̂ + η_A (J×B̂)×B̂, the heating
//! (η_O|J|² + η_A|J×B̂|²)/ρ and dt_O, dt_H, dt_A (nicil's `timestep::timesteps`; ∞ = no limit;
//! named in the step log: `ohmic`, `hall`, `ambipolar`). With `sts`/`rkl2` the Ohmic and
//! ambipolar parts are operator split and sub-cycled over each Courant/force/Hall step
//! (`integrate`). `nimhd converge` maps error against wall time of the three integrators
//! (figures in `spmhd/BENCHMARKS.md`).
//!
//! ## Individual timesteps (`integrate::block`, `timestep::bins`)
//! `[run] timesteps = "block"` (with `dt_max`; t_end and `dump_interval` whole multiples of it)
//! puts each particle in a power-of-two bin dt_max/2ⁿ from its own Courant, force, cleaning and
//! explicit non-ideal limits, and evaluates only the particles whose steps end (Phantom's
//! scheme, `shared/spec/collapse.md` §4); the others are predicted. `dtmax_dratio` turns on
//! Phantom's dynamic dt_max. Not with `dt_fixed`, `tol_v` (no velocity iteration with individual
//! steps) nor STS/RKL2 (their sub-cycle spans one global step; refused by `Scene::validate`).
//! Dumps fall at interval ends and hold the scheduler, so restarts are exact.
// Component loops over the three axes read like the equations; keep them.
#![allow(clippy::needless_range_loop)]

pub mod config;
pub mod diagnostics;
pub mod error;
pub mod evaluate;
pub mod force;
pub mod gravity;
pub mod integrate;
pub mod io;
pub mod kernel;
pub mod memory;
pub mod mhd;
pub mod neighbours;
pub mod nonideal;
pub mod reference;
pub mod scene;
pub mod setups;
pub mod simd;
pub mod simulation;
pub mod sph;
pub mod state;
pub mod timestep;
pub mod vec3;

pub use error::{Result, SpmhdError};
