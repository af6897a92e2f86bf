//! Two-dimensional MHD problems in thin periodic 3D slabs (cubic lattice, n_z = `nz` layers).
//!
//! * Orszag & Tang (1979) vortex, the SPMHD form of Price & Monaghan (2005, MNRAS 364 384 §6.2):
//!   unit box, ρ = 25/(36π), P = 5/(12π), γ = 5/3, v = (−sin 2πy, sin 2πx, 0),
//!   B = B0 (−sin 2πy, sin 4πx, 0), B0 = 1/√(4π).
//! * Current-loop advection (Gardiner & Stone 2005, JCP 205 509 §5.1): box [−1,1]×[−½,½], ρ = 1,
//!   P = 1, v = (2, 1, 0), A_z = A0 (R − r) for r < R = 0.3, A0 = 10⁻³, B = ∇×(A_z ẑ) =
//!   A0 (−y/r, x/r, 0) inside the loop. The exact solution is pure advection, so the loop returns
//!   after t = 1 (box crossing) unchanged; the measured error is the magnetic energy lost.
use crate::config::Physics;
use crate::error::Result;
use crate::neighbours::Domain;
use crate::setups::lattice::{lattice, Lattice};
use crate::setups::waves::set_pressure;
use crate::state::Particles;
use std::f64::consts::PI;

fn slab(
    lo: [f64; 2],
    hi: [f64; 2],
    nx: usize,
    nz: usize,
    rho0: f64,
    physics: &Physics,
) -> Result<(Particles, Domain)> {
    super::require_mhd(physics, "this setup needs a magnetic field")?;
    let dx = (hi[0] - lo[0]) / nx as f64;
    let dom = Domain::periodic_box([lo[0], lo[1], 0.0], [hi[0], hi[1], nz as f64 * dx]);
    let x = lattice(Lattice::Cubic, &dom, nx)?;
    let vol = dom.side(0) * dom.side(1) * dom.side(2);
    let mut p = Particles::new(x.len(), physics);
    let m = rho0 * vol / x.len() as f64;
    let h = physics.hfact() * (m / rho0).cbrt();
    for (i, xi) in x.iter().enumerate() {
        p.x[i] = *xi;
        p.m[i] = m;
        p.h[i] = h;
    }
    Ok((p, dom))
}

pub fn orszag_tang(nx: usize, nz: usize, physics: &Physics) -> Result<(Particles, Domain)> {
    let (mut p, dom) = slab([0.0, 0.0], [1.0, 1.0], nx, nz, 25.0 / (36.0 * PI), physics)?;
    let b0 = 1.0 / (4.0 * PI).sqrt();
    for i in 0..p.len() {
        let [x, y, _] = p.x[i];
        p.v[i] = [-(2.0 * PI * y).sin(), (2.0 * PI * x).sin(), 0.0];
    }
    p.set_b(physics.hfact(), |x| {
        [
            -b0 * (2.0 * PI * x[1]).sin(),
            b0 * (4.0 * PI * x[0]).sin(),
            0.0,
        ]
    });
    set_pressure(&mut p, physics, |_| 5.0 / (12.0 * PI));
    Ok((p, dom))
}

pub const LOOP_R: f64 = 0.3;
pub const LOOP_A0: f64 = 1e-3;

pub fn current_loop(nx: usize, nz: usize, physics: &Physics) -> Result<(Particles, Domain)> {
    let (mut p, dom) = slab([-1.0, -0.5], [1.0, 0.5], nx, nz, 1.0, physics)?;
    for v in p.v.iter_mut() {
        *v = [2.0, 1.0, 0.0];
    }
    p.set_b(physics.hfact(), |x| {
        let r = (x[0] * x[0] + x[1] * x[1]).sqrt();
        if r < LOOP_R && r > 0.0 {
            [-LOOP_A0 * x[1] / r, LOOP_A0 * x[0] / r, 0.0]
        } else {
            [0.0; 3]
        }
    });
    set_pressure(&mut p, physics, |_| 1.0);
    Ok((p, dom))
}
