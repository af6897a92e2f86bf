//! Initial conditions, one per file.
pub mod lattice;
