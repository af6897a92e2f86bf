//! Time integration: the KDK leapfrog with the velocity iteration ([`leapfrog`]) and the
//! super-timestepping integrators ([`sts`]: AAG96, RKL2) that advance the split
//! non-ideal diffusion ([`split`]); [`block`] is the leapfrog over individual power-of-two steps.
pub mod block;
pub mod leapfrog;
pub mod split;
pub mod sts;

pub use block::{BlockIntegrator, BlockStepInfo};
pub use leapfrog::{step, StepInfo, MAX_VITER};
