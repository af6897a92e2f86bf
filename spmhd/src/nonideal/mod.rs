//! Non-ideal MHD per particle (spec §4–7, §10): the coefficients η_OR, η_HE, η_AD, the vector
//! D = −η_O J − η_H (J×B̂) + η_A (J×B̂)×B̂ (B̂ = B/|B|, B̂ = 0 where B = 0; Phantom `force.F90`
//! :1654-1665, NICIL `nicil.F90`:2365-2414), the heating du/dt = (η_O|J|² + η_A|J×B̂|²)/ρ (Hall does
//! no work; NICIL :2248-2264), the timesteps dt_O = C_diff h²/η_O, dt_A = C_diff h²/η_A,
//! dt_H = C_Hall h²/|η_H| (C_diff = 0.12, C_Hall = 1/4π; NICIL :2270-2284) and the operator-split
//! Ohmic + ambipolar update used by super-timestepping (`sts.rs`).
//!
//! ## Where η comes from (`[physics.mhd.nonideal] eta = { type = ... }`)
//! * `semi_constant` (NICIL `eta_const_type = 2`, every Phantom test): in code units with μ0 = 1,
//!   η_O = C_OR, η_H = C_HE |B|, η_A = C_AD |B|²/ρ (spec §5: NICIL's 1/√4π, 1/4π cancel the √4π of
//!   unit_B, so the code-unit law is exactly this). No ionisation is solved.
//! * `constant` (type 3): η's given directly in code units.
//! * `network`: nicil's full ionisation network (or any mode of its `Config`, given as a table of
//!   NICIL's flat names under `nicil`), called per particle with its own warm-start
//!   [`nicil::Ionisation`] kept in [`crate::state::Magnetic::network`], at
//!   ρ_cgs = ρ·unit_density, B_G = |B|·unit_B and T = μ m_p (P/ρ)·unit_velocity²/k_B
//!   (μ default nicil's μ_cold = 2.308, m_p and k_B nicil's constants); η_cgs/unit_eta gives code units.
//!
//! A coefficient the scene does not name is exactly 0 and never computed; an ideal scene has no
//! `nonideal` table and nothing here runs.
//!
//! ## Units (spec §10; Phantom `units.f90`:135-143)
//! With code units (udist, umass, utime) in cm, g, s and μ0 = 1:
//! unit_density = umass/udist³, unit_velocity = udist/utime, unit_B = √(4π umass/udist)/utime \[G\],
//! unit_eta = udist²/utime [cm² s⁻¹]. Defaults are 1 (cgs base units, as Phantom's tests).
pub mod eta;
pub mod split;
pub mod terms;

pub use eta::{eta_code_law, temperature, update_eta};
pub use split::SplitDiffusion;
pub use terms::{d_vector, heating, timesteps};
