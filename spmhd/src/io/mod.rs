//! Files: restartable dumps ([`dump`]) and the per-step log ([`log`], CSV).
pub mod dump;
pub mod log;
