//! SPMHD harness (work in progress).
