//! Files: restartable dumps ([`dump`]), the per-step log ([`log`], CSV) and Phantom's binary dump
//! format ([`phantom`], read by splash and sarracen).
pub mod dump;
pub mod log;
pub mod phantom;
