//! The non-ideal MHD state kept per particle between evaluations.
use crate::neighbours::NeighbourList;
use std::sync::Arc;

/// Per-particle storage of the network mode: the nicil object (built on first use) and one warm
/// start per particle.
#[derive(Clone, Debug, Default)]
pub struct NetworkState {
    pub nicil: Option<Arc<nicil::Nicil>>,
    pub states: Vec<nicil::Ionisation>,
}

impl PartialEq for NetworkState {
    /// Two network states are equal when their per-particle ionisation states are.
    fn eq(&self, other: &Self) -> bool {
        self.states == other.states
    }
}

/// What the split diffusion of the next step needs from the last evaluation: its neighbour list
/// (at the particles' current positions, shared with the evaluation, not copied) and
/// dt_diff = min(dt_O, dt_A). Compared by value (a restart must restore both).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SplitCache {
    pub list: Arc<NeighbourList>,
    pub dt_diff: f64,
}
