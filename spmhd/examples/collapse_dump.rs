//! Runs a small non-ideal sphere-in-box collapse (`type = "sphere_in_box"`, np = 1000, nicil's
//! network) for two steps with `[output] phantom = true`, so that the run loop writes its Phantom
//! dumps, and writes the final state as CSV (shortest round-trip floats) for
//! `tests/sarracen/check.py`.
//!
//! Usage: `cargo run --release -p spmhd --example collapse_dump -- OUT_DIR`
//! writes `OUT_DIR/phantom_0000000`, `OUT_DIR/phantom_0000002` and `OUT_DIR/collapse_truth.csv`
//! (the state of `phantom_0000002`).
use spmhd::scene::Scene;
use spmhd::simulation::{phantom_path, Simulation};
use std::io::Write;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .ok_or("usage: collapse_dump OUT_DIR")?,
    );
    std::fs::create_dir_all(&dir)?;
    let scene = Scene::from_toml(&format!(
        r#"
name = "collapse-dump"
[setup]
type = "sphere_in_box"
np = 1000
[physics]
kernel = "cubic"
eos = {{ type = "phantom_barotropic" }}
[physics.mhd]
resistivity = {{ type = "price2018", alpha_b = 1.0 }}
cleaning = {{}}
[physics.mhd.nonideal]
eta = {{ type = "network" }}
[physics.gravity]
[run]
t_end = 10.7517767103835
dt_max = 0.0888576587635
max_steps = 2
[output]
dir = "{}"
phantom = true
"#,
        dir.display()
    ))?;
    let mut sim = Simulation::new(scene)?;
    sim.run(|_, _| {})?;
    let p = &sim.particles;
    let m = p.mhd.as_ref().ok_or("no MHD state")?;
    let psi = &m.cleaning.as_ref().ok_or("no cleaning")?.psi;
    let path = dir.join("collapse_truth.csv");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path)?);
    writeln!(
        f,
        "x,y,z,vx,vy,vz,h,Bx,By,Bz,psi,eta_OR,eta_HE,eta_AD,m,hfact,time"
    )?;
    for (i, psi_i) in psi.iter().enumerate() {
        let (x, v, b, e) = (p.x[i], p.v[i], m.b[i], m.eta[i]);
        writeln!(
            f,
            "{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
            x[0],
            x[1],
            x[2],
            v[0],
            v[1],
            v[2],
            p.h[i],
            b[0],
            b[1],
            b[2],
            psi_i,
            e[0],
            e[1],
            e[2],
            p.m[i],
            sim.scene.physics.hfact(),
            sim.time
        )?;
    }
    f.flush()?;
    println!(
        "{} particles; {} and {}",
        p.len(),
        phantom_path(&dir, sim.step).display(),
        path.display()
    );
    Ok(())
}
