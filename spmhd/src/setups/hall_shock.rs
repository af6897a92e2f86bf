//! Hall-effect standing shock with boundary particles (spec §9.1(b); Phantom test_nonidealmhd,
//! Wurster, Price & Bate 2016 Fig. C2): the steady isothermal shock of Falle (2003) set up as a
//! step at x = 0 between the downstream (left) and upstream (right) states of
//! [`crate::reference::hall_shock`], x ∈ [−0.75, x_right] with x_right = 0.75 + 1.751 t_end
//! (2.501 for Phantom's t = 1), open in x and periodic in y, z. Geometry, lattices, the one
//! particle mass and the boundary zones are Phantom's ([`hall_geometry`]): 32 × 14 × 15 left and
//! 87 × 12 × 12 right for n_x = 32. Particles within 6 dx of either x end are boundary particles
//! (never kicked, they drift; after the first derivative call their h and ρ stay as they were,
//! [`crate::state::Particles::boundary_frozen`]). As in Phantom's test, B/ρ = B_state/ρ_state
//! and the Cullen–Dehnen α starts at α_min. Errors: L2 of ρ, v_x, B_y over 0 < x < 0.49 against
//! the computed steady table with Phantom's reversed-weight interpolation, and the boundary checks.
//!
//! The steady equations leave the shock's position free; the reference is anchored by equal mass
//! ([`crate::reference::hall_shock`]), while the run's shock sits where the start-up transient left
//! it. A second comparison (`L2_*_run_anchored`) therefore moves the reference so that its
//! ρ = (ρ_L + ρ_R)/2 crossing falls on the run's own, measured from the particles by
//! [`density_crossing`] — a criterion on the profile's midpoint, not a fit of the shift to the L2.
use super::lattice::{close_packed_block, close_packed_counts};
use super::{check_nx, Problem};
use crate::config::{Physics, Viscosity};
use crate::diagnostics::Energies;
use crate::error::{invalid, Result};
use crate::kernel::Kernel;
use crate::neighbours::Domain;
use crate::reference::hall_shock::{
    rho_mid_level, HallTable, ShockProfile, HALL_CS2, HALL_LEFT, HALL_RIGHT,
};
use crate::sph::eos::Eos;
use crate::state::Particles;
use serde::{Deserialize, Serialize};

pub const X_LEFT: f64 = -0.75;

/// Phantom's Hall-shock geometry (spec §9.1(b); `test_standingshock` in Phantom's
/// `src/tests/test_nonidealmhd.f90` with `get_ny_nz_closepacked` and the close-packed
/// `set_unifdis`): with R the kernel support radius (in h) and h_fact,
/// * dx_L = 0.75/n_x, dx_R⁰ = dx_L (ρ_L/ρ_R)^{1/3};
/// * a = 6 (⌊1.99 R/6⌋ + 1) max(dx_L, dx_R⁰) (= 6 dx_R⁰ for R = 2), cross-section
///   l_y = 2a √¾, l_z = 2a √6/3 (periodic);
/// * left: n_x = ⌊(1−ε) 0.75/dx_L⌋ + 1, (n_y, n_z) = [`close_packed_counts`] at dx_L, spacing
///   0.75/n_x; the particle mass m = ρ_L 0.75 l_y l_z / N_L;
/// * right: (n_y, n_z) = [`close_packed_counts`] at dx_R⁰; the number of particles the right mass
///   ρ_R x_r l_y l_z needs at mass m, N_R* = ρ_R x_r l_y l_z/m, sets
///   dx_R = x_r n_y n_z/N_R* (so the right lattice has ρ_R exactly) and n_x = ⌊(1−ε) x_r/dx_R⌋ + 1
///   (its last column sits at (n_x − ¼) dx_R, just past x_r);
/// * boundary particles: x < x_l + n_b dx_L or x > x_r − n_b dx_R, n_b = nint(2.01 R h_fact)
///   (= 6 for Wendland C4, h_fact 1.5).
///
/// For n_x = 32, x_r = 2.501: 32 × 14 × 15 = 6 720 left and 87 × 12 × 12 = 12 528 right (Phantom's
/// printed counts), 19 248 in all.
#[derive(Clone, Copy, Debug)]
pub struct HallGeometry {
    pub dx_left: f64,
    pub dx_right: f64,
    pub ly: f64,
    pub lz: f64,
    pub n_left: [usize; 3],
    pub n_right: [usize; 3],
    pub mass: f64,
    pub bound_left: f64,
    pub bound_right: f64,
}

pub fn hall_geometry(nx: usize, x_right: f64, radkern: f64, hfact: f64) -> HallGeometry {
    let (l, r) = (HALL_LEFT, HALL_RIGHT);
    let ceil_eps = |len: f64, d: f64| ((1.0 - f64::EPSILON) * len / d).floor() as usize + 1;
    let dxl0 = -X_LEFT / nx as f64;
    let dxr0 = dxl0 * (l.rho / r.rho).cbrt();
    let a = 6.0 * ((1.99 * radkern / 6.0).floor() + 1.0) * dxl0.max(dxr0);
    let (ly, lz) = (2.0 * a * 0.75f64.sqrt(), 2.0 * a * 6f64.sqrt() / 3.0);
    let nxl = ceil_eps(-X_LEFT, dxl0);
    let (nyl, nzl) = close_packed_counts(dxl0, ly, lz);
    let dx_left = -X_LEFT / nxl as f64;
    let mass = l.rho * -X_LEFT * ly * lz / (nxl * nyl * nzl) as f64;
    let (nyr, nzr) = close_packed_counts(dxr0, ly, lz);
    let n_star = r.rho * x_right * ly * lz / mass;
    let dx_right = x_right / (n_star / (nyr * nzr) as f64);
    let nxr = ceil_eps(x_right, dx_right);
    let nb = (2.01 * radkern * hfact).round();
    HallGeometry {
        dx_left,
        dx_right,
        ly,
        lz,
        n_left: [nxl, nyl, nzl],
        n_right: [nxr, nyr, nzr],
        mass,
        bound_left: X_LEFT + nb * dx_left,
        bound_right: x_right - nb * dx_right,
    }
}

pub fn hall_shock(nx: usize, x_right: f64, physics: &Physics) -> Result<(Particles, Domain)> {
    match physics.eos {
        Eos::Isothermal { cs } if (cs * cs - HALL_CS2).abs() < 1e-12 => {}
        _ => {
            return Err(invalid(
                "physics.eos",
                format!("{:?}", physics.eos),
                "the Hall shock needs { type = \"isothermal\", cs = 0.1 }",
            ))
        }
    }
    super::require_mhd(physics, "the Hall shock needs a magnetic field")?;
    let (l, r) = (HALL_LEFT, HALL_RIGHT);
    let radkern = crate::with_kernel!(physics.kernel, K, K::RADIUS);
    let hfact = physics.hfact();
    let g = hall_geometry(nx, x_right, radkern, hfact);
    let xl = close_packed_block([X_LEFT, 0.0, 0.0], g.dx_left, g.n_left, g.ly, g.lz);
    let xr = close_packed_block([0.0; 3], g.dx_right, g.n_right, g.ly, g.lz);
    let n = xl.len() + xr.len();
    let mut p = Particles::new(n, physics);
    for (k, (xs, s)) in [(&xl, l), (&xr, r)].into_iter().enumerate() {
        let h = hfact * (g.mass / s.rho).cbrt();
        let off = if k == 0 { 0 } else { xl.len() };
        for (i, x) in xs.iter().enumerate() {
            p.x[off + i] = *x;
            p.m[off + i] = g.mass;
            p.h[off + i] = h;
            p.v[off + i] = s.v;
        }
    }
    let mut dom = Domain::periodic_box([X_LEFT, 0.0, 0.0], [x_right, g.ly, g.lz]);
    dom.periodic[0] = false;
    p.fixed =
        p.x.iter()
            .map(|x| x[0] < g.bound_left || x[0] > g.bound_right)
            .collect();
    crate::with_kernel!(physics.kernel, K, {
        crate::sph::density::density_h::<K, crate::neighbours::CellList>(
            &mut p,
            &dom,
            hfact,
            physics.tol_h,
        )?;
    });
    // As Phantom's test: B/ρ = B_state/ρ_state (so B = B_state ρ/ρ_state follows the summed
    // density across the step), and the Cullen–Dehnen α starts at α_min (`alphaind(1,:) = alpha`).
    for i in 0..n {
        let s = if p.x[i][0] < 0.0 { l } else { r };
        if let Some(m) = p.mhd.as_mut() {
            m.b_rho[i] = [s.b[0] / s.rho, s.b[1] / s.rho, s.b[2] / s.rho];
        }
    }
    if let Viscosity::CullenDehnen { alpha_min, .. } = physics.viscosity {
        p.alpha.fill(alpha_min);
    }
    Ok((p, dom))
}

/// x where the density of the points (x, ρ) first reaches `level`, scanning in from the upstream
/// (largest-x) end with bins of width `bin` from the smallest x ([`super::binned_crossing`]). The
/// upstream gas is super-fast and stays at ρ_R, far below the midpoint, so the scan meets the shock
/// first; the steady profile crosses the midpoint once (test `density_crosses_its_midpoint_once`).
pub fn density_crossing(pts: &[(f64, f64)], level: f64, bin: f64) -> Option<f64> {
    super::binned_crossing(pts, level, bin, None)
}

/// `L2_rho`, `L2_vx`, `L2_By` over 0 < x < 0.49 (spec §9.1(b)), the particle count compared, and
/// the boundary checks: the largest ρ/ρ_state − 1 (both zones, and each) and |v − v_state| of the
/// boundary particles; and the largest ρ/ρ_L − 1 of active particles at x < −0.5.
/// `L2_*_direct` compare with the fine profile itself (no table, no reversed weight): Phantom's
/// reversed-weight interpolation of a Δx = 0.01 table alone differs from the profile by an rms of
/// ~1.3e-2 (ρ), 1.6e-2 (v_x), 3.2e-2 (B_y) over 0 < x < 0.49 (spmhd/BENCHMARKS.md).
/// `L2_*_run_anchored` are the same L2 (same particles, reversed weight, Δx = 0.01 table) against
/// the table of `prof` moved by `shock_shift` = x_run − x_ref: x_run the particles' ρ = (ρ_L + ρ_R)/2
/// crossing ([`density_crossing`] over the active particles, bins of width `bin`), x_ref the
/// profile's (`x_mid_run`, `x_mid_ref`; NaN if the particles never reach the midpoint).
pub fn hall_errors(
    p: &Particles,
    table: &HallTable,
    prof: &ShockProfile,
    bin: f64,
) -> Vec<(String, f64)> {
    let level = rho_mid_level();
    let pts: Vec<(f64, f64)> = (0..p.len())
        .filter(|&i| !p.is_boundary(i))
        .map(|i| (p.x[i][0], p.rho[i]))
        .collect();
    let x_run = density_crossing(&pts, level, bin);
    // The upstream-most crossing, as the particle scan (there is one, see density_crossing).
    let x_ref = prof
        .rho_crossings(level)
        .last()
        .copied()
        .unwrap_or(f64::NAN);
    let shift = x_run.map_or(f64::NAN, |x| x - x_ref);
    let table_run = x_run.map(|_| HallTable::from_profile(&prof.shifted(shift)));
    let mut e = [0.0; 3];
    let mut er = [0.0; 3];
    let mut ed = [0.0; 3];
    let mut cnt = 0usize;
    // Largest ρ/ρ_state − 1 of the boundary particles, left and right zone.
    let mut rho_excess = [f64::NEG_INFINITY; 2];
    // Not a Phantom check: the largest ρ/ρ_L − 1 of the active gas well downstream (x < −0.5),
    // which meets the left boundary zone.
    let mut down_excess = f64::NEG_INFINITY;
    let mut dv: f64 = 0.0;
    let m = p.mhd.as_ref().expect("MHD");
    for i in 0..p.len() {
        let x = p.x[i][0];
        if p.is_boundary(i) {
            let (s, side) = if x < 0.0 {
                (HALL_LEFT, 0)
            } else {
                (HALL_RIGHT, 1)
            };
            rho_excess[side] = rho_excess[side].max(p.rho[i] / s.rho - 1.0);
            for k in 0..3 {
                dv = dv.max((p.v[i][k] - s.v[k]).abs());
            }
            continue;
        }
        if x < -0.5 {
            down_excess = down_excess.max(p.rho[i] / HALL_LEFT.rho - 1.0);
        }
        if x > 0.0 && x < 0.49 {
            let (r, v, b) = table.phantom_interp(x);
            e[0] += (r - p.rho[i]).powi(2);
            e[1] += (v - p.v[i][0]).powi(2);
            e[2] += (b - m.b[i][1]).powi(2);
            if let Some(t) = &table_run {
                let (r, v, b) = t.phantom_interp(x);
                er[0] += (r - p.rho[i]).powi(2);
                er[1] += (v - p.v[i][0]).powi(2);
                er[2] += (b - m.b[i][1]).powi(2);
            }
            let (r, v, b) = prof.at(x);
            ed[0] += (r - p.rho[i]).powi(2);
            ed[1] += (v - p.v[i][0]).powi(2);
            ed[2] += (b - m.b[i][1]).powi(2);
            cnt += 1;
        }
    }
    let c = cnt.max(1) as f64;
    let run = |k: usize| {
        if table_run.is_some() {
            (er[k] / c).sqrt()
        } else {
            f64::NAN
        }
    };
    vec![
        ("L2_rho".into(), (e[0] / c).sqrt()),
        ("L2_vx".into(), (e[1] / c).sqrt()),
        ("L2_By".into(), (e[2] / c).sqrt()),
        ("L2_rho_run_anchored".into(), run(0)),
        ("L2_vx_run_anchored".into(), run(1)),
        ("L2_By_run_anchored".into(), run(2)),
        ("shock_shift".into(), shift),
        ("x_mid_run".into(), x_run.unwrap_or(f64::NAN)),
        ("x_mid_ref".into(), x_ref),
        ("L2_rho_direct".into(), (ed[0] / c).sqrt()),
        ("L2_vx_direct".into(), (ed[1] / c).sqrt()),
        ("L2_By_direct".into(), (ed[2] / c).sqrt()),
        ("compared_particles".into(), cnt as f64),
        (
            "boundary_rho_excess_max".into(),
            rho_excess[0].max(rho_excess[1]),
        ),
        ("boundary_rho_excess_left".into(), rho_excess[0]),
        ("boundary_rho_excess_right".into(), rho_excess[1]),
        ("boundary_dv_max".into(), dv),
        ("downstream_rho_excess_max".into(), down_excess),
    ]
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// Hall-effect standing shock with boundary particles (spec §9.1(b)):
/// n_x particles on the left state's 0.75, x ∈ [−0.75, x_right].
pub struct HallShock {
    #[serde(default = "super::thirty_two")]
    pub nx: usize,
    #[serde(default = "super::x_right_hall")]
    pub x_right: f64,
}

impl Problem for HallShock {
    fn validate(&self) -> Result<()> {
        check_nx(self.nx)
    }
    fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        hall_shock(self.nx, self.x_right, physics)
    }
    fn errors(&self, p: &Particles, _: f64, _: &Energies, _: &Physics) -> Vec<(String, f64)> {
        let prof = crate::reference::hall_shock::spec_profile(1e-4);
        let table = HallTable::from_profile(&prof);
        // Density-crossing bins one left-lattice spacing wide (0.75/n_x).
        hall_errors(p, &table, &prof, -X_LEFT / self.nx as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::hall_shock::spec_profile;

    #[test]
    fn density_crossing_recovers_a_shifted_profile() {
        // Particles sampled from the steady profile moved by a known x0: columns of 4 particles
        // at the spacing of equal-mass columns (dx_R ρ_R/ρ, dx_R = 0.0193 as n_x = 32), each
        // particle jittered in x by up to ±0.2 column spacing and in ρ by up to ±1 % (a fixed
        // pseudo-random sequence, standing in for SPH noise). With bins of dx_L = 0.75/32 the
        // measured crossing must land within 0.1 bin of the profile's crossing + x0.
        let prof = spec_profile(1e-4);
        let level = rho_mid_level();
        let x_ref = prof.rho_crossings(level)[0];
        let bin = 0.75 / 32.0;
        let mut seed: u64 = 12345;
        let mut unit = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for x0 in [0.0, 0.0037, -0.0311, 0.1234] {
            let moved = prof.shifted(x0);
            let mut pts = Vec::new();
            let mut x = 1.5;
            while x > -0.5 {
                let (r, _, _) = moved.at(x);
                let sp = 0.0193 / r;
                for _ in 0..4 {
                    let xp = x + 0.2 * sp * unit();
                    let (rp, _, _) = moved.at(xp);
                    pts.push((xp, rp * (1.0 + 0.01 * unit())));
                }
                x -= sp;
            }
            let xm = density_crossing(&pts, level, bin).unwrap();
            let want = x_ref + x0;
            println!(
                "x0 = {x0}: crossing {xm:.6} (true {want:.6}, error {:.3e} = {:.4} bin)",
                xm - want,
                (xm - want) / bin
            );
            assert!((xm - want).abs() < 0.1 * bin, "{xm} vs {want}");
        }
        // Never reaching the level, or no points: no crossing.
        assert!(density_crossing(&[(0.0, 1.0), (0.5, 1.2)], level, bin).is_none());
        assert!(density_crossing(&[], level, bin).is_none());
    }
}
