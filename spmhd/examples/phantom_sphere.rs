//! Writes a Phantom-format dump of a known particle set, and the same set as CSV, for
//! `tests/sarracen/check.py`: a uniform sphere (R = 1, ρ0 = 1 code units) on a cubic lattice of
//! spacing dx, equal masses m = ρ0 dx³, h = h_fact (m/ρ0)^{1/3}, v = Ω ẑ × r, and a divergence-free
//! field B = (0.1, −0.2x, 0.3 + 0.05y) with ∇×B = (0.05, 0, −0.2); η's and n_e/n are known functions
//! of position; one sink particle at (0, 0, 0.5) with m = 0.01, accretion radius 0.05, v = (0, 0.1, 0).
//! Units: udist = 1e16 cm, umass = 1 M☉, G = 1.
//!
//! Usage: `cargo run --release -p spmhd --example phantom_sphere -- OUT_DIR [N_ACROSS]`
//! writes `OUT_DIR/sphere_00000` and `OUT_DIR/sphere_truth.csv`.
use spmhd::io::phantom::{
    GasDump, GasSlices, MhdSlices, NonIdealSlices, RunValues, SinkSlices, Units,
};
use std::io::Write;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(
        args.next()
            .ok_or("usage: phantom_sphere OUT_DIR [N_ACROSS]")?,
    );
    let n_across: i32 = args.next().map_or(Ok(24), |s| s.parse())?;
    if n_across < 4 {
        return Err(format!("N_ACROSS = {n_across}: at least 4").into());
    }
    std::fs::create_dir_all(&dir)?;
    let (rho0, hfact, omega) = (1.0, 1.2, 0.3);
    let dx = 2.0 / n_across as f64;
    let m = rho0 * dx * dx * dx;
    let h0 = hfact * (m / rho0).cbrt();
    let half = n_across / 2;
    let mut x = Vec::new();
    for i in -half..half {
        for j in -half..half {
            for k in -half..half {
                let p = [i, j, k].map(|l| (l as f64 + 0.5) * dx);
                if p.iter().map(|c| c * c).sum::<f64>() < 1.0 {
                    x.push(p);
                }
            }
        }
    }
    let n = x.len();
    let v: Vec<[f64; 3]> = x
        .iter()
        .map(|p| [-omega * p[1], omega * p[0], 0.0])
        .collect();
    // h differs slightly per particle (a known pattern) so that h and ρ = m(h_fact/h)³ are tested
    // beyond one value; the f32 rounding of h is what the check bounds.
    let h: Vec<f64> = x.iter().map(|p| h0 * (1.0 + 0.01 * p[2])).collect();
    let b: Vec<[f64; 3]> = x
        .iter()
        .map(|p| [0.1, -0.2 * p[0], 0.3 + 0.05 * p[1]])
        .collect();
    let curlb = vec![[0.05, 0.0, -0.2]; n];
    let divb = vec![0.0; n];
    let psi: Vec<f64> = x.iter().map(|p| 1e-3 * p[0]).collect();
    let eta: Vec<[f64; 3]> = x
        .iter()
        .map(|p| {
            [
                1e-3 * (1.0 + p[0] * p[0]),
                -2e-4 * p[1],
                5e-3 * (2.0 + p[2]),
            ]
        })
        .collect();
    let ne: Vec<f64> = x.iter().map(|p| 1e-14 * (1.5 + p[0])).collect();
    let mass = vec![m; n];
    let h8 = h.clone();
    let extra: Vec<(&str, &[f64])> = vec![("h8", &h8)];
    let g = 6.672041e-8; // Phantom's physcon G [cgs]
    let (udist, umass) = (1e16, 1.9891e33);
    let run = RunValues {
        time: 0.125,
        dtmax: 0.01,
        hfact,
        rhozero: rho0,
        ieos: 8,
        units: Units {
            udist,
            umass,
            utime: (udist.powi(3) / (g * umass)).sqrt(),
        },
        bounds: [-1.0, 1.0, -1.0, 1.0, -1.0, 1.0],
        version: "spmhd-0.1.0".into(),
        ..RunValues::default()
    };
    let dump = GasDump::build(
        &run,
        &GasSlices {
            x: &x,
            v: &v,
            h: &h,
            mass: &mass,
            itype: None,
            pressure: None,
            alpha: None,
            divv: None,
            mhd: Some(MhdSlices {
                b: &b,
                psi: Some(&psi),
                divb: &divb,
                curlb: &curlb,
                nonideal: Some(NonIdealSlices {
                    eta: &eta,
                    ne_over_n: &ne,
                }),
            }),
            sinks: Some(SinkSlices {
                x: &[[0.0, 0.0, 0.5]],
                v: &[[0.0, 0.1, 0.0]],
                m: &[0.01],
                h: &[0.05],
                hsoft: &[0.0],
                maccreted: &[0.0],
                spin: &[[0.0; 3]],
            }),
            extra: &extra,
        },
    )?;
    let path = dir.join("sphere_00000");
    dump.write(&path)?;
    // Full precision ({:e} of an f64 prints the shortest string that reads back to it).
    let mut csv = std::io::BufWriter::new(std::fs::File::create(dir.join("sphere_truth.csv"))?);
    writeln!(
        csv,
        "x,y,z,vx,vy,vz,h,Bx,By,Bz,psi,eta_OR,eta_HE,eta_AD,ne_n,m,rho0,hfact"
    )?;
    for i in 0..n {
        let row = [
            x[i][0], x[i][1], x[i][2], v[i][0], v[i][1], v[i][2], h[i], b[i][0], b[i][1], b[i][2],
            psi[i], eta[i][0], eta[i][1], eta[i][2], ne[i], m, rho0, hfact,
        ];
        let s: Vec<String> = row.iter().map(|v| format!("{v:e}")).collect();
        writeln!(csv, "{}", s.join(","))?;
    }
    println!("{n} particles: {}", path.display());
    Ok(())
}
