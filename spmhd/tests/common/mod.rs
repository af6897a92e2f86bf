//! Helpers shared by the whole-run tests (each test file includes this module).
#![allow(dead_code)]
use spmhd::scene::Scene;

/// `str::replace` that must match: a test scene patched with a pattern the scene file no longer
/// holds would silently test the unpatched scene.
pub trait Patch {
    fn patch(&self, from: &str, to: &str) -> String;
}

impl Patch for str {
    fn patch(&self, from: &str, to: &str) -> String {
        assert!(
            self.contains(from),
            "test patch: `{from}` not found in the scene text"
        );
        self.replace(from, to)
    }
}

/// Sine-decay scene on a close-packed slab (n_x × 6 × 6), cubic kernel, isothermal c_s = 1, no artificial
/// dissipation; `eta` is the `[physics.mhd.nonideal]` body.
pub fn decay_scene(nx: usize, eta: &str, integrator: &str, t_end: f64, eos: &str) -> Scene {
    let text = format!(
        r#"
[setup]
type = "sine_decay"
nx = {nx}
slab = 6
amplitude = 0.001
[physics]
kernel = "cubic"
eos = {eos}
viscosity = {{ type = "none" }}
[physics.mhd]
resistivity = {{ type = "none" }}
[physics.mhd.nonideal]
eta = {eta}
integrator = "{integrator}"
[run]
t_end = {t_end}
"#
    );
    Scene::from_toml(&text).unwrap()
}
