//! Particle lattices in a periodic box.
//!
//! * cubic: n_x × n_y × n_z points at lo + (i + ½) dx;
//! * close-packed (face-centred cubic, ABC stacking): rows dy = dx √3/2 apart, layers
//!   dz = dx √(2/3) apart; alternate rows shift by dx/2, layer k by (k mod 3)(dx/2, dy/3). Periodicity
//!   of the stacking needs n_y even and n_z a multiple of 3, so n_y and n_z are rounded down to those
//!   and dy, dz stretched to fill the box (as Phantom's `set_lattice` does, spec §9.1(a): n_x = 32 in
//!   the wave box gives 32 × 32 × 30 = 30 720 particles).
use crate::error::{invalid, Result};
use crate::neighbours::Domain;
use crate::vec3::Vec3;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Lattice {
    Cubic,
    ClosePacked,
}

/// Lattice points filling `domain` with spacing dx = L_x/n_x along x.
pub fn lattice(kind: Lattice, domain: &Domain, nx: usize) -> Result<Vec<Vec3>> {
    if nx < 1 {
        return Err(invalid("setup.nx", nx, "must be ≥ 1"));
    }
    let (lx, ly, lz) = (domain.side(0), domain.side(1), domain.side(2));
    if !(lx > 0.0 && ly > 0.0 && lz > 0.0) {
        return Err(invalid(
            "box",
            format!("{lx}×{ly}×{lz}"),
            "sides must be > 0",
        ));
    }
    let dx = lx / nx as f64;
    let lo = domain.lo;
    let mut x = Vec::new();
    match kind {
        Lattice::Cubic => {
            let ny = ((ly / dx).round() as usize).max(1);
            let nz = ((lz / dx).round() as usize).max(1);
            let (dy, dz) = (ly / ny as f64, lz / nz as f64);
            x.reserve(nx * ny * nz);
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        x.push([
                            lo[0] + (i as f64 + 0.5) * dx,
                            lo[1] + (j as f64 + 0.5) * dy,
                            lo[2] + (k as f64 + 0.5) * dz,
                        ]);
                    }
                }
            }
        }
        Lattice::ClosePacked => {
            let dy0 = dx * 3f64.sqrt() / 2.0;
            let dz0 = dx * (2.0f64 / 3.0).sqrt();
            let mut ny = (ly / dy0).round() as usize;
            ny -= ny % 2;
            let mut nz = (lz / dz0).round() as usize;
            nz -= nz % 3;
            if ny < 2 || nz < 3 {
                return Err(invalid(
                    "setup.nx",
                    nx,
                    "too few close-packed rows/layers for a periodic box (need ≥ 2 rows and 3 layers)",
                ));
            }
            let (dy, dz) = (ly / ny as f64, lz / nz as f64);
            x.reserve(nx * ny * nz);
            for k in 0..nz {
                let t = (k % 3) as f64;
                for j in 0..ny {
                    let sx = 0.5 * (j % 2) as f64 + 0.5 * t;
                    for i in 0..nx {
                        let mut xi = lo[0] + (i as f64 + 0.25 + sx) * dx;
                        if xi >= domain.hi[0] {
                            xi -= lx;
                        }
                        x.push([
                            xi,
                            lo[1] + (j as f64 + 0.25 + t / 3.0) * dy,
                            lo[2] + (k as f64 + 0.5) * dz,
                        ]);
                    }
                }
            }
        }
    }
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours::CellList;

    #[test]
    fn close_packed_wave_box_has_30720_particles_with_12_equidistant_neighbours() {
        let d = Domain::periodic_box(
            [-0.5, -3f64.sqrt() / 4.0, -6f64.sqrt() / 6.0],
            [0.5, 3f64.sqrt() / 4.0, 6f64.sqrt() / 6.0],
        );
        let x = lattice(Lattice::ClosePacked, &d, 32).unwrap();
        eprintln!("close-packed n_x = 32: {} particles (spec 30 720)", x.len());
        assert_eq!(x.len(), 30720);
        // In an unstretched close-packed lattice every point has 12 nearest neighbours at dx;
        // here dz is stretched by 0.02722/0.02552, so count neighbours within 1.1 dx: 12 expected.
        let dx = 1.0 / 32.0;
        let cl = CellList::build(&x, &d, 1.2 * dx, 1.2 * dx).unwrap();
        for (i, &p) in x.iter().enumerate().step_by(97) {
            let mut c = 0;
            cl.for_each_within(p, 1.1 * dx, |j, _, _| c += (j != i) as usize);
            assert_eq!(c, 12, "particle {i} at {p:?}");
        }
    }

    #[test]
    fn cubic_lattice_count() {
        let d = Domain::periodic_box([0.0; 3], [1.0, 0.5, 0.25]);
        assert_eq!(lattice(Lattice::Cubic, &d, 8).unwrap().len(), 8 * 4 * 2);
    }
}
