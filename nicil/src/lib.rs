//! NICIL: Non-Ideal mhd Coefficient and Ionisation Library (Rust port of v2.1.1).
