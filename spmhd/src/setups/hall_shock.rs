//! Hall-effect standing shock with boundary particles (spec §9.1(b); Phantom test_nonidealmhd,
//! Wurster, Price & Bate 2016 Fig. C2): the steady isothermal shock of Falle (2003) set up as a
//! step at x = 0 between the downstream (left) and upstream (right) states of
//! [`super::hall_shock_reference`], x ∈ [−0.75, x_right] with x_right = 0.75 + 1.751 t_end
//! (2.501 for Phantom's t = 1), open in x and periodic in y, z (width 12 dx_L, a multiple of 6 dx as
//! Phantom's). Close-packed lattices, dx_L = 0.75/n_x (n_x = 32: dx_L = 0.0234375),
//! dx_R = dx_L (ρ_L/ρ_R)^{1/3}; the mass per particle is each side's ρV/N (equal to 0.3 % here:
//! the right lattice's row count rounds to 10, not Phantom's 12). Particles within 6 dx of either x
//! end are boundary particles (never kicked, they drift). B/ρ is set from the summed density so B
//! is the states' piecewise-constant field. Errors: L2 of ρ, v_x, B_y over 0 < x < 0.49 against
//! the computed steady table with Phantom's reversed-weight interpolation, and the boundary checks.
use super::hall_shock_reference::{HallTable, ShockProfile, HALL_CS2, HALL_LEFT, HALL_RIGHT};
use super::lattice::{lattice, Lattice};
use crate::eos::Eos;
use crate::error::{invalid, Result};
use crate::neighbours::Domain;
use crate::particles::Particles;
use crate::physics::Physics;

pub const X_LEFT: f64 = -0.75;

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
    let dxl = -X_LEFT / nx as f64;
    let dxr = dxl * (l.rho / r.rho).cbrt();
    let w = 12.0 * dxl;
    let dl = Domain::periodic_box([X_LEFT, 0.0, 0.0], [0.0, w, w]);
    let dr = Domain::periodic_box([0.0, 0.0, 0.0], [x_right, w, w]);
    let xl = lattice(Lattice::ClosePacked, &dl, nx)?;
    let xr = lattice(
        Lattice::ClosePacked,
        &dr,
        ((x_right / dxr).floor() as usize).max(1),
    )?;
    let n = xl.len() + xr.len();
    let mut p = Particles::new(n, physics);
    let hfact = physics.hfact();
    for (k, (xs, s, len)) in [(&xl, l, -X_LEFT), (&xr, r, x_right)]
        .into_iter()
        .enumerate()
    {
        let m = s.rho * len * w * w / xs.len() as f64;
        let h = hfact * (m / s.rho).cbrt();
        let off = if k == 0 { 0 } else { xl.len() };
        for (i, x) in xs.iter().enumerate() {
            p.x[off + i] = *x;
            p.m[off + i] = m;
            p.h[off + i] = h;
            p.v[off + i] = s.v;
        }
    }
    let mut dom = Domain::periodic_box([X_LEFT, 0.0, 0.0], [x_right, w, w]);
    dom.periodic[0] = false;
    p.fixed =
        p.x.iter()
            .map(|x| x[0] < X_LEFT + 6.0 * dxl || x[0] > x_right - 6.0 * dxr)
            .collect();
    crate::with_kernel!(physics.kernel, K, {
        crate::density::density_h::<K>(&mut p, &dom, hfact, physics.tol_h)?;
    });
    for i in 0..n {
        let s = if p.x[i][0] < 0.0 { l } else { r };
        if let Some(m) = p.mhd.as_mut() {
            m.b_rho[i] = [s.b[0] / p.rho[i], s.b[1] / p.rho[i], s.b[2] / p.rho[i]];
        }
    }
    Ok((p, dom))
}

/// `L2_rho`, `L2_vx`, `L2_By` over 0 < x < 0.49 (spec §9.1(b)), the particle count compared, and
/// the boundary checks: the largest ρ/ρ_state − 1 and |v − v_state| of the boundary particles.
/// `L2_*_direct` compare with the fine profile itself (no table, no reversed weight): Phantom's
/// reversed-weight interpolation of a Δx = 0.01 table alone differs from the profile by an rms of
/// ~1.3e-2 (ρ), 1.6e-2 (v_x), 3.2e-2 (B_y) over 0 < x < 0.49 (spmhd/BENCHMARKS.md).
pub fn hall_errors(p: &Particles, table: &HallTable, prof: &ShockProfile) -> Vec<(String, f64)> {
    let mut e = [0.0; 3];
    let mut ed = [0.0; 3];
    let mut cnt = 0usize;
    let mut rho_excess = f64::NEG_INFINITY;
    let mut dv: f64 = 0.0;
    let m = p.mhd.as_ref().expect("MHD");
    for i in 0..p.len() {
        let x = p.x[i][0];
        if !p.fixed.is_empty() && p.fixed[i] {
            let s = if x < 0.0 { HALL_LEFT } else { HALL_RIGHT };
            rho_excess = rho_excess.max(p.rho[i] / s.rho - 1.0);
            for k in 0..3 {
                dv = dv.max((p.v[i][k] - s.v[k]).abs());
            }
            continue;
        }
        if x > 0.0 && x < 0.49 {
            let (r, v, b) = table.phantom_interp(x);
            e[0] += (r - p.rho[i]).powi(2);
            e[1] += (v - p.v[i][0]).powi(2);
            e[2] += (b - m.b[i][1]).powi(2);
            let (r, v, b) = prof.at(x);
            ed[0] += (r - p.rho[i]).powi(2);
            ed[1] += (v - p.v[i][0]).powi(2);
            ed[2] += (b - m.b[i][1]).powi(2);
            cnt += 1;
        }
    }
    let c = cnt.max(1) as f64;
    vec![
        ("L2_rho".into(), (e[0] / c).sqrt()),
        ("L2_vx".into(), (e[1] / c).sqrt()),
        ("L2_By".into(), (e[2] / c).sqrt()),
        ("L2_rho_direct".into(), (ed[0] / c).sqrt()),
        ("L2_vx_direct".into(), (ed[1] / c).sqrt()),
        ("L2_By_direct".into(), (ed[2] / c).sqrt()),
        ("compared_particles".into(), cnt as f64),
        ("boundary_rho_excess_max".into(), rho_excess),
        ("boundary_dv_max".into(), dv),
    ]
}
