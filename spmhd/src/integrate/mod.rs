//! Time integration: the KDK leapfrog with the velocity iteration ([`leapfrog`]) and the
//! super-timestepping integrators of the split diffusion ([`sts`]: AAG96, RKL2).
pub mod leapfrog;
pub mod sts;

pub use leapfrog::{step, StepInfo, MAX_VITER};
