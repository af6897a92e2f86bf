//! The network η from a nicil table (`eta = { type = "network", table = { … } }`) against the exact
//! network, per particle, through the pipeline: Phantom's two test states (spec §9.1(c); as
//! `nicil_eta_through_the_pipeline` in `nonideal.rs`) in a uniform box. The table's resolution is
//! nicil's default, which is within 1e-3 of the truth on every converged truth row; the bound here is
//! that 1e-3 (the exact network is itself within 1e-8 of the truth).
mod common;
use common::network_box;
use spmhd::scene::Scene;
use spmhd::simulation::Simulation;

fn eta_of(scene: &Scene) -> Vec<[f64; 3]> {
    let mut sim = Simulation::new(scene.clone()).unwrap();
    spmhd::evaluate::derivs(
        &mut sim.particles,
        &sim.domain,
        &scene.physics,
        &scene.run.timestep,
    )
    .unwrap();
    sim.particles.mhd.as_ref().unwrap().eta.clone()
}

#[test]
fn table_network_eta_is_within_the_table_error_of_the_exact_network() {
    for (rho, b, t) in [(7.42e-18f64, 8.13e-5, 13.7198f64), (4.6e-3, 192.0, 7638.88)] {
        let (lr, lt) = (rho.log10(), t.log10());
        let range = format!(
            ", table = {{ log_rho = [{}, {}], log_T = [{}, {}] }}",
            lr - 0.5,
            lr + 0.5,
            lt - 0.3,
            lt + 0.3
        );
        let (exact_scene, units) = network_box(rho, b, t, "");
        let (table_scene, _) = network_box(rho, b, t, &range);
        let (exact, table) = (eta_of(&exact_scene), eta_of(&table_scene));
        assert_eq!(exact.len(), table.len());
        let mut worst = [0.0f64; 3];
        for (x, y) in table.iter().zip(&exact) {
            for k in 0..3 {
                worst[k] = worst[k].max((x[k] / y[k] - 1.0).abs());
            }
        }
        eprintln!(
            "rho {rho:e} g/cm3, T {t} K, B {b} G: eta_OR {:.6e} cm2/s; table vs exact network, worst relative (Ohm, Hall, AD) {:.2e} {:.2e} {:.2e} (bound 1e-3)",
            exact[0][0] * units.eta(),
            worst[0],
            worst[1],
            worst[2]
        );
        assert!(worst.iter().all(|&w| w <= 1e-3), "{worst:?}");
        // The table served these particles: its η is not the exact solve's bit for bit.
        assert!(table.iter().zip(&exact).any(|(x, y)| x != y));
    }
}

#[test]
fn a_bad_table_range_is_named() {
    let text = r#"
[setup]
type = "standing_alfven"
nx = 8
amplitude = 0.0
bx = 1.0
[physics]
kernel = "cubic"
eos = { type = "isothermal", cs = 1.0 }
viscosity = { type = "none" }
[physics.mhd]
resistivity = { type = "none" }
[physics.mhd.nonideal]
eta = { type = "network", table = { log_rho = [-10.0, -12.0], log_T = [1.0, 2.0] } }
[run]
t_end = 1.0
"#;
    let e = Scene::from_toml(text).unwrap_err().to_string();
    assert!(e.contains("physics.mhd.nonideal.eta.table"), "{e}");
}
