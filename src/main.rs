//! `nimhd`: command-line front end for the `nicil` coefficient library and the `spmhd` harness.
fn main() {}
