//! Magnetic terms beyond the ideal induction pair sum of the force loop: divergence cleaning,
//! the Børve source-term subtraction and artificial resistivity (one file per variant in
//! [`resistivity`]).
pub mod borve;
pub mod cleaning;
pub mod resistivity;
