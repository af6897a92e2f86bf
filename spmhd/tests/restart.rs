//! Restarts of non-ideal runs from a dump continue bitwise (dump version 3): the split (STS,
//! RKL2) runs need the last evaluation's neighbour list and dt_diff, the network runs each
//! particle's nicil warm-start state.
// Component and particle loops read like the equations (as in the crate).
#![allow(clippy::needless_range_loop)]
mod common;
use spmhd::scene::Scene;
use spmhd::simulation::Simulation;

/// Runs `steps` steps, dumps, runs `more`; a second run continues from the dump; both must end
/// in identical states (all particle arrays, η, the ionisation states, time and step).
fn restart_is_bitwise(scene: Scene, steps: usize, more: usize, tag: &str) {
    let mut a = Simulation::new(scene.clone()).unwrap();
    for _ in 0..steps {
        a.advance(None).unwrap();
    }
    let mut b = common::restart_via_dump(&a, scene, &format!("restart-{tag}")).unwrap();
    for _ in 0..more {
        a.advance(None).unwrap();
        b.advance(None).unwrap();
    }
    assert_eq!((a.time, a.step), (b.time, b.step), "{tag}");
    let differing = (0..a.particles.len())
        .filter(|&i| {
            a.particles.x[i] != b.particles.x[i]
                || a.particles.mhd.as_ref().unwrap().b[i] != b.particles.mhd.as_ref().unwrap().b[i]
        })
        .count();
    assert!(
        a.particles == b.particles,
        "{tag}: restarted run differs ({differing} particles differ in x or B)"
    );
    eprintln!(
        "{tag}: {} particles identical after {steps} + {more} steps",
        a.particles.len()
    );
}

#[test]
fn split_diffusion_run_restarts_bitwise() {
    for integrator in ["sts", "rkl2"] {
        let scene = common::decay_scene(
            16,
            "{ type = \"semi_constant\", C_OR = 0.05 }",
            integrator,
            1.0,
            "{ type = \"isothermal\", cs = 1.0 }",
        );
        restart_is_bitwise(scene, 3, 3, integrator);
    }
}

#[test]
fn network_run_restarts_bitwise() {
    // Code units: udist = 1e14 cm, code ρ = 1 ↔ 1e-12 g cm⁻³, code velocity 2e4 cm/s (c_s = 1 ↔
    // T ≈ 11.5 K); B_z = 1e-3 code ≈ 7e-5 G. The full nicil network per particle, all three terms.
    let (udist, umass, utime) = (1e14, 1e30, 5e9);
    let text = format!(
        r#"
[setup]
type = "sine_decay"
nx = 16
slab = 6
amplitude = 0.001
[physics]
kernel = "cubic"
eos = {{ type = "isothermal", cs = 1.0 }}
viscosity = {{ type = "none" }}
[physics.mhd]
resistivity = {{ type = "none" }}
[physics.mhd.nonideal]
eta = {{ type = "network" }}
units = {{ udist = {udist:e}, umass = {umass:e}, utime = {utime:e} }}
[run]
t_end = 1.0
"#
    );
    let scene = Scene::from_toml(&text).unwrap();
    restart_is_bitwise(scene, 2, 2, "network");
}
