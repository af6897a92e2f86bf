//! The `orszag_tang` setup (initial conditions and helpers in `vortices.rs`).
use super::vortices::orszag_tang;
use super::{check_nx, Problem};
use crate::config::Physics;
use crate::error::Result;
use crate::neighbours::Domain;
use crate::state::Particles;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// Orszag–Tang vortex in a thin periodic slab (no known solution: no errors).
pub struct OrszagTang {
    pub nx: usize,
    #[serde(default = "super::six")]
    pub nz: usize,
}

impl Problem for OrszagTang {
    fn validate(&self) -> Result<()> {
        check_nx(self.nx)
    }
    fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        orszag_tang(self.nx, self.nz, physics)
    }
}
