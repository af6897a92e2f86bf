//! Smoothed-particle hydrodynamics: the density loop (h–ρ with Ω, then the gradients ∇·v, ∇×v,
//! ∇·B, J, |∇B|), the equation of state, the viscosity switch and pair term, the artificial
//! conductivity pair term (both summed by `force.rs`). A new equation of
//! state is one variant of [`eos::Eos`] with its `pressure_soundspeed` arm (or, for a separate
//! law such as a barotropic one, a file here plus that variant).
pub mod barotropic;
pub mod conductivity;
pub mod density;
pub mod eos;
mod psi;
pub mod viscosity;
