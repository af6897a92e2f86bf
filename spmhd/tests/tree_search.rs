//! The tree as the density loop's neighbour search (`[physics] neighbours = "tree"`) against the
//! cell list on existing scenes: the same neighbour sets, visited in another order, so ρ, h and
//! the accelerations agree to rounding (not bitwise), printed as the largest relative difference.
use spmhd::config::NeighbourSearchKind;
use spmhd::evaluate::derivs;
use spmhd::scene::Scene;
use spmhd::vec3::{norm2, sub};

fn compare(scene_file: &str) {
    let text = std::fs::read_to_string(format!(
        "{}/../examples/scenes/{scene_file}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("scene");
    let scene = Scene::from_toml(&text).expect("scene");
    let mut out = Vec::new();
    for kind in [NeighbourSearchKind::CellList, NeighbourSearchKind::Tree] {
        let mut physics = scene.physics.clone();
        physics.neighbours = kind;
        let (mut p, dom) = scene.setup.build(&physics).expect("build");
        let info = derivs(&mut p, &dom, &physics, &scene.run.timestep).expect("derivs");
        out.push((p, info.list.mean_count()));
    }
    let (a, b) = (&out[0].0, &out[1].0);
    let mut drho: f64 = 0.0;
    let mut dacc: f64 = 0.0;
    let amax = a.a.iter().map(|v| norm2(*v).sqrt()).fold(0.0, f64::max);
    for i in 0..a.len() {
        drho = drho.max((a.rho[i] - b.rho[i]).abs() / a.rho[i]);
        dacc = dacc.max(norm2(sub(a.a[i], b.a[i])).sqrt() / amax);
    }
    // Same sets, other summation order: differences are rounding, amplified at most by the h–ρ
    // Newton iteration's stopping test: measured ≤ 2e-15 (ρ) and ≤ 1.5e-14 (a) on both scenes;
    // tolerance 1e-12 on ρ and on a/max|a| (a few hundred ulps of summation-order rounding).
    eprintln!(
        "{scene_file}: mean neighbours {:.2} vs {:.2}; max |Δρ|/ρ = {drho:.2e}, max |Δa|/max|a| = {dacc:.2e} (tol 1e-12)",
        out[0].1, out[1].1
    );
    assert_eq!(out[0].1, out[1].1);
    assert!(drho < 1e-12 && dacc < 1e-12);
}

#[test]
fn tree_and_cell_list_agree_on_a_periodic_scene() {
    compare("orszag_tang.toml");
}

#[test]
fn tree_and_cell_list_agree_on_an_isolated_sphere() {
    compare("freefall.toml");
}
