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

/// Write `sim`'s dump to a scratch file `d.bin` (a directory named after `tag` and the process)
/// and continue `scene` from it: the restarted run, or `Simulation::from_dump`'s error (whose
/// message names the file). The scratch directory is removed either way.
pub fn restart_via_dump(
    sim: &spmhd::simulation::Simulation,
    scene: Scene,
    tag: &str,
) -> spmhd::error::Result<spmhd::simulation::Simulation> {
    let dir = std::env::temp_dir().join(format!("spmhd-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("d.bin");
    sim.write_dump(&path).unwrap();
    let restarted = spmhd::simulation::Simulation::from_dump(scene, &path);
    std::fs::remove_dir_all(&dir).ok();
    restarted
}

/// Advance a block-timestep run past its first `min` substeps to a point inside a dt_max interval
/// where the bins differ (a restart there must carry the scheduler); returns the substeps taken.
/// Panics after `limit` substeps without such a point.
pub fn advance_to_mid_interval(
    sim: &mut spmhd::simulation::Simulation,
    min: usize,
    limit: usize,
) -> usize {
    let mut k = 0;
    while k < min || sim.synchronised() || {
        let bins = sim.block.as_ref().unwrap().steps.bins();
        bins.iter().min() == bins.iter().max()
    } {
        sim.advance(None).unwrap();
        k += 1;
        assert!(k < limit, "no mid-interval point with differing bins found");
    }
    k
}

/// A uniform box at one of Phantom's nicil test states (spec §9.1(c)): n_x = 8 close-packed,
/// B = B_x x̂, nicil's network η with `eta_extra` appended inside its table (e.g. a `table = {…}`).
/// Code units: udist = 1e16 cm, umass such that code ρ = 1 is ρ_cgs, G = 1 for utime; c_s set so
/// that T = μ m_p c_s²/k_B is `t_k`.
pub fn network_box(
    rho_cgs: f64,
    b_g: f64,
    t_k: f64,
    eta_extra: &str,
) -> (Scene, spmhd::config::nonideal::Units) {
    let g = 6.67408e-8;
    let udist: f64 = 1e16;
    let umass = rho_cgs * udist * udist * udist;
    let utime = (udist.powi(3) / (g * umass)).sqrt();
    let units = spmhd::config::nonideal::Units {
        udist,
        umass,
        utime,
    };
    let mu = nicil::constants::mu_cold();
    let cs = (nicil::constants::K_B * t_k / (mu * nicil::constants::M_P)).sqrt() / units.velocity();
    let bx = units.b_from_gauss(b_g);
    let text = format!(
        r#"
[setup]
type = "standing_alfven"
nx = 8
amplitude = 0.0
bx = {bx:e}
[physics]
kernel = "cubic"
eos = {{ type = "isothermal", cs = {cs:e} }}
viscosity = {{ type = "none" }}
[physics.mhd]
resistivity = {{ type = "none" }}
[physics.mhd.nonideal]
eta = {{ type = "network"{eta_extra} }}
units = {{ udist = {udist:e}, umass = {umass:e}, utime = {utime:e} }}
[run]
t_end = 1.0
"#
    );
    (Scene::from_toml(&text).unwrap(), units)
}
