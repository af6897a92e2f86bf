//! The `current_loop` setup (initial conditions and helpers in `vortices.rs`).
use super::vortices::current_loop;
use super::{check_nx, Problem};
use crate::config::Physics;
use crate::diagnostics::Energies;
use crate::error::Result;
use crate::neighbours::Domain;
use crate::state::Particles;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// Current-loop advection (Gardiner & Stone 2005).
pub struct CurrentLoop {
    pub nx: usize,
    #[serde(default = "super::six")]
    pub nz: usize,
}

impl Problem for CurrentLoop {
    fn validate(&self) -> Result<()> {
        check_nx(self.nx)
    }
    fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        current_loop(self.nx, self.nz, physics)
    }
    fn errors(&self, p: &Particles, _: f64, initial: &Energies, _: &Physics) -> Vec<(String, f64)> {
        let e = crate::diagnostics::energies(p);
        vec![(
            "emag_lost_fraction".into(),
            1.0 - e.magnetic / initial.magnetic,
        )]
    }
}
