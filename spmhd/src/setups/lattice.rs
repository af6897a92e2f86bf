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

/// Phantom's close-packed row and layer counts for spacing dx across an l_y × l_z section
/// (`get_ny_nz_closepacked` in Phantom's `src/setup/set_unifdis.f90`, used by spec §9.1(b)):
///   n_y = ⌊(1 − ε) l_y/(dx √3/2)⌋ + 1, then rounded down to even;
///   n_z = ⌊(1 − ε) l_z/(dx √6/3)⌋ + 1, then rounded down to a multiple of 3
/// (ε = machine epsilon: a section holding an exact number of rows gives that number). This differs
/// from [`lattice`], which rounds to nearest before rounding down.
pub fn close_packed_counts(dx: f64, ly: f64, lz: f64) -> (usize, usize) {
    let up = |l: f64, d: f64| ((1.0 - f64::EPSILON) * l / d).floor() as usize + 1;
    let ny = up(ly, dx * 0.75f64.sqrt());
    let nz = up(lz, dx * 6f64.sqrt() / 3.0);
    (ny - ny % 2, nz - nz % 3)
}

/// A close-packed block of n\[0\] × n\[1\] × n\[2\] points with x spacing `dx` kept as given and the
/// rows and layers stretched to fill `ly`, `lz` (dy = l_y/n_y, dz = l_z/n_z; periodic in y, z when
/// n_y is even and n_z a multiple of 3), starting at `lo`, with Phantom's close-packed offsets
/// (`set_unifdis`, `src/setup/set_unifdis.f90`): row j of layer k sits at
/// x = lo_x + (i + ¼ + s) dx, s ∈ {0, ½} alternating with j and shifted by ½ per layer mod 1,
/// y = lo_y + (j + ⅙ + (k mod 3)/3) dy, z = lo_z + (k + ½) dz; x runs fastest, then y, then z.
/// The stacking is [`lattice`]'s, translated by dy/12 in y, and it does not wrap in x: the block
/// spans [lo_x + ¼dx, lo_x + (n_x − ¼) dx]. Phantom's Hall-shock setup places both states this way
/// (spec §9.1(b); the right one with `npy`, `npz` given, which keeps dx as passed).
pub fn close_packed_block(lo: Vec3, dx: f64, n: [usize; 3], ly: f64, lz: f64) -> Vec<Vec3> {
    let (dy, dz) = (ly / n[1] as f64, lz / n[2] as f64);
    let mut x = Vec::with_capacity(n[0] * n[1] * n[2]);
    for k in 0..n[2] {
        let t = k % 3;
        for j in 0..n[1] {
            let s = 0.5 * ((j + t) % 2) as f64;
            for i in 0..n[0] {
                x.push([
                    lo[0] + (i as f64 + 0.25 + s) * dx,
                    lo[1] + (j as f64 + (1.0 + 2.0 * t as f64) / 6.0) * dy,
                    lo[2] + (k as f64 + 0.5) * dz,
                ]);
            }
        }
    }
    x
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
    fn close_packed_counts_follow_phantom_rounding() {
        // Phantom's Hall-shock section (spec §9.1(b)): 12 dx_R √¾ × 12 dx_R √6/3 with
        // dx_R = dx_L 1.7942^{1/3}. At dx_R exactly 12 rows and 12 layers fit; at dx_L
        // 14.58 → 15 → 14 rows (even) and 14.58 → 15 layers (multiple of 3).
        let dxl = 0.75 / 32.0;
        let dxr = dxl * 1.7942f64.cbrt();
        let (ly, lz) = (12.0 * dxr * 0.75f64.sqrt(), 12.0 * dxr * 6f64.sqrt() / 3.0);
        assert_eq!(close_packed_counts(dxr, ly, lz), (12, 12));
        assert_eq!(close_packed_counts(dxl, ly, lz), (14, 15));
        // Rounding to nearest (what `lattice` does) would give 10 rows in 11.4: the ceiling does not.
        assert_eq!(close_packed_counts(dxr, 11.4 / 12.0 * ly, lz), (12, 12));
    }

    #[test]
    fn close_packed_block_matches_lattice_in_a_periodic_box() {
        // Same points as `lattice` (which wraps x into the box), translated by dy/12 in y, when
        // the box holds whole rows and layers: 8 × 4 × 3 here.
        let d = Domain::periodic_box([0.0; 3], [0.5, 0.25 * 0.75f64.sqrt(), 0.25]);
        let a = lattice(Lattice::ClosePacked, &d, 8).unwrap();
        let (ny, nz) = (4, 3);
        let dy = d.side(1) / ny as f64;
        let b: Vec<Vec3> =
            close_packed_block([0.0; 3], 0.5 / 8.0, [8, ny, nz], d.side(1), d.side(2))
                .into_iter()
                .map(|p| [p[0], p[1] + dy / 12.0, p[2]])
                .collect();
        assert_eq!(a.len(), b.len());
        let key = |p: &Vec3| {
            let q = d.wrap(*p);
            q.map(|c| (c * 1e9).round() as i64)
        };
        let mut ka: Vec<_> = a.iter().map(key).collect();
        let mut kb: Vec<_> = b.iter().map(key).collect();
        ka.sort_unstable();
        kb.sort_unstable();
        assert_eq!(ka, kb);
    }

    #[test]
    fn cubic_lattice_count() {
        let d = Domain::periodic_box([0.0; 3], [1.0, 0.5, 0.25]);
        assert_eq!(lattice(Lattice::Cubic, &d, 8).unwrap().len(), 8 * 4 * 2);
    }
}
