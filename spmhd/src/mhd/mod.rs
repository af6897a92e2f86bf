//! Magnetic terms of the force loop: the ideal pair terms ([`induction`]: magnetic tension and
//! the induction sum), divergence cleaning, the Børve source-term subtraction and artificial
//! resistivity (one file per variant in [`resistivity`]).
pub mod borve;
pub mod cleaning;
pub mod induction;
pub mod resistivity;
