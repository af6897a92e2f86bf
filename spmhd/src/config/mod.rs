//! Configuration: serde types of a scene's `[physics]`, `[run]` and `[output]` tables, each
//! validated once (`Scene::validate`); the algorithms read them and never re-check.
pub mod nonideal;
pub mod physics;
pub mod run;

pub use nonideal::NonIdeal;
pub use physics::{
    Cleaning, GravityConfig, Mhd, NeighbourSearchKind, Physics, Resistivity, Viscosity,
};
pub use run::{Output, RunControl, TimestepParams, Timestepping};
