//! Ambipolar C-shock from colliding flows (Phantom `nimhdshock` case 7, spec §9.3; the oblique
//! C-shock test of Mac Low et al. 1995 and Wurster, Price & Ayliffe 2014): ρ = 1, v_x = +4.45 for
//! x < 0 and −4.45 for x > 0, B = (1, 1, 0)/√2, isothermal (Phantom: c_s² = polyk = 0.01),
//! ambipolar diffusion only with η_A = C_AD v_A², C_AD = 1/(γ_AD ρ_i) = 1e5. The collision
//! launches two fast C-shocks that move outwards at s_f = 0.532 and become steady in their
//! frames; a slow shock and a dense slab stay at the centre (see [`crate::reference::cshock`]).
//!
//! Particles: one close-packed lattice (equal masses) of spacing dx = x0/n_x (x0 = 4e6, Phantom's
//! n_x = 200 gives dx = 2e4) over x ∈ [−x_max, x_max]; Phantom extends its ±4e6 by 4.45 t_max
//! (x_max = 2.18e7 for t_max = 4e6) so that inflowing gas fills the box to the end. The section is
//! `section` rows × `section` layers (Phantom's 12 × 12, 10.4 dx × 9.8 dx), periodic in y, z; x is
//! open. Particles within 6 dx of either x end are boundary particles (never kicked; they drift in
//! at ±4.45), as Phantom's shock setups.
//!
//! ## Errors (`Setup::errors`)
//! For each shock separately, the reference profile is placed at the particles' own B_y midpoint:
//! the x (scanning in from the upstream end) where the mean B_y of particles in bins of width dx
//! first reaches (B_y,up + B_y,down)/2, linearly interpolated between the bins' mean (x, B_y). The left shock
//! is mapped onto the right one by the problem's symmetry (x → −x, v_x → −v_x, v_y → −v_y, B_y and
//! ρ unchanged). Compared are particles with ξ = x − x_mid in [−8e5, 4e5] — from 2.2e5 beyond the
//! profile's 99 % point of the B_y jump (ξ = −5.8e5) to 1.3e5 beyond its 1 % point (2.7e5) — and
//! |x| > 3e5, away from the central slab and its slow shock. L2 = √(mean (reference − particle)²)
//! of ρ, v_x, v_y, B_y over both shocks (absolute, as Phantom's shock tests), plus the measured
//! midpoints.
use super::lattice::{lattice, Lattice};
use super::{check_nx, Problem};
use crate::config::Physics;
use crate::diagnostics::Energies;
use crate::error::{invalid, Result};
use crate::neighbours::Domain;
use crate::reference::cshock::{cshock_profile, CshockProfile, State, CSHOCK_RIGHT};
use crate::sph::eos::Eos;
use crate::state::Particles;
use serde::{Deserialize, Serialize};

/// Phantom's half-width before the inflow extension: dx = X0/n_x.
pub const X0: f64 = 4.0e6;
/// Comparison window in ξ = x − x_mid (module doc).
pub const WINDOW: (f64, f64) = (-8.0e5, 4.0e5);
/// |x| below which no particle is compared (the central slab and slow shock).
pub const CENTRE_EXCLUDED: f64 = 3.0e5;

pub fn cshock(
    nx: usize,
    x_max: f64,
    section: usize,
    physics: &Physics,
) -> Result<(Particles, Domain)> {
    if !matches!(physics.eos, Eos::Isothermal { .. }) {
        return Err(invalid(
            "physics.eos",
            format!("{:?}", physics.eos),
            "the C-shock is isothermal: { type = \"isothermal\", cs = 0.1 } (Phantom's polyk = 0.01)",
        ));
    }
    super::require_mhd(physics, "the C-shock needs a magnetic field")?;
    if nx < 8 || section < 6 || x_max <= 0.0 {
        return Err(invalid(
            "setup",
            format!("nx = {nx}, section = {section}, x_max = {x_max}"),
            "need nx ≥ 8, section ≥ 6 and x_max > 0",
        ));
    }
    let dx = X0 / nx as f64;
    let (wy, wz) = (
        section as f64 * dx * 0.75f64.sqrt(),
        section as f64 * dx * (2.0f64 / 3.0).sqrt(),
    );
    let n_along = (2.0 * x_max / dx).round() as usize;
    let lat = Domain::periodic_box([-x_max, 0.0, 0.0], [x_max, wy, wz]);
    let xs = lattice(Lattice::ClosePacked, &lat, n_along)?;
    let n = xs.len();
    let r = CSHOCK_RIGHT;
    let m = r.rho * 2.0 * x_max * wy * wz / n as f64;
    let hfact = physics.hfact();
    let h = hfact * (m / r.rho).cbrt();
    let mut p = Particles::new(n, physics);
    for (i, x) in xs.iter().enumerate() {
        p.x[i] = *x;
        p.m[i] = m;
        p.h[i] = h;
        let s = side_state(x[0]);
        p.v[i] = [s.vx, s.vy, 0.0];
    }
    let mut dom = lat;
    dom.periodic[0] = false;
    let edge = 6.0 * dx;
    p.fixed = p.x.iter().map(|x| x[0].abs() > x_max - edge).collect();
    crate::with_kernel!(physics.kernel, K, {
        crate::sph::density::density_h::<K, crate::neighbours::CellList>(
            &mut p,
            &dom,
            hfact,
            physics.tol_h,
        )?;
    });
    if let Some(mh) = p.mhd.as_mut() {
        for i in 0..n {
            mh.b_rho[i] = [r.bx / p.rho[i], r.by / p.rho[i], 0.0];
        }
    }
    Ok((p, dom))
}

fn side_state(x: f64) -> State {
    if x < 0.0 {
        CSHOCK_RIGHT.mirrored()
    } else {
        CSHOCK_RIGHT
    }
}

/// The reference for the scene's c_s and C_AD (RK4 step 200, 1/5000 of the shock width).
pub fn reference(physics: &Physics) -> Option<CshockProfile> {
    use crate::config::nonideal::EtaSource;
    let Eos::Isothermal { cs } = physics.eos else {
        return None;
    };
    let c_ad = match physics
        .mhd
        .as_ref()
        .and_then(|m| m.nonideal.as_ref())
        .map(|n| &n.eta)
    {
        Some(EtaSource::SemiConstant { c_ad: Some(c), .. }) => *c,
        _ => return None,
    };
    Some(cshock_profile(&CSHOCK_RIGHT, cs * cs, c_ad, 200.0, 1e-8))
}

/// x of the B_y midpoint of the shock on the side x > 0 (after mirroring): bins of width `bin`
/// from x = 0, scanned in from the upstream end ([`super::binned_crossing`]); None if B_y never
/// reaches it.
pub fn midpoint(xs: &[(f64, f64)], mid: f64, bin: f64) -> Option<f64> {
    super::binned_crossing(xs, mid, bin, Some(0.0))
}

/// `L2_rho`, `L2_vx`, `L2_vy`, `L2_By` over both shocks (module doc), the midpoints and counts.
pub fn cshock_errors(p: &Particles, t: f64, prof: &CshockProfile, dx: f64) -> Vec<(String, f64)> {
    let m = p.mhd.as_ref().expect("MHD");
    let mid = 0.5 * (prof.up.by + prof.down.by);
    let mut out = Vec::new();
    let mut e = [0.0; 4];
    let mut cnt = 0usize;
    for (side, sign) in [("right", 1.0), ("left", -1.0)] {
        // Mirrored coordinates: this side's shock as the right one.
        let pts: Vec<(f64, f64)> = (0..p.len())
            .filter(|&i| !p.is_boundary(i))
            .map(|i| (sign * p.x[i][0], m.b[i][1]))
            .collect();
        let Some(xm) = midpoint(&pts, mid, dx) else {
            out.push((format!("x_mid_{side}"), f64::NAN));
            continue;
        };
        out.push((format!("x_mid_{side}"), xm));
        for i in 0..p.len() {
            if p.is_boundary(i) {
                continue;
            }
            let x = sign * p.x[i][0];
            let xi = x - xm;
            if x < CENTRE_EXCLUDED || xi < WINDOW.0 || xi > WINDOW.1 {
                continue;
            }
            let r = prof.at(xi);
            let num = [p.rho[i], sign * p.v[i][0], sign * p.v[i][1], m.b[i][1]];
            for k in 0..4 {
                e[k] += (r[k] - num[k]).powi(2);
            }
            cnt += 1;
        }
    }
    let c = cnt.max(1) as f64;
    let mut v = vec![
        ("L2_rho".to_string(), (e[0] / c).sqrt()),
        ("L2_vx".to_string(), (e[1] / c).sqrt()),
        ("L2_vy".to_string(), (e[2] / c).sqrt()),
        ("L2_By".to_string(), (e[3] / c).sqrt()),
        ("compared_particles".to_string(), cnt as f64),
        ("shock_speed_ref".to_string(), prof.s_fast),
        ("x_mid_ref_s_t".to_string(), prof.s_fast * t),
    ];
    v.extend(out);
    v
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// Ambipolar C-shock from colliding flows (Phantom `nimhdshock` case 7, spec §9.3):
/// dx = 4e6/n_x, x ∈ [−x_max, x_max], a `section` × `section` close-packed cross-section.
pub struct Cshock {
    #[serde(default = "super::two_hundred")]
    pub nx: usize,
    #[serde(default = "super::x_max_cshock")]
    pub x_max: f64,
    #[serde(default = "super::twelve")]
    pub section: usize,
}

impl Problem for Cshock {
    fn validate(&self) -> Result<()> {
        check_nx(self.nx)
    }
    fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        cshock(self.nx, self.x_max, self.section, physics)
    }
    fn errors(&self, p: &Particles, t: f64, _: &Energies, physics: &Physics) -> Vec<(String, f64)> {
        match reference(physics) {
            Some(prof) => cshock_errors(p, t, &prof, X0 / self.nx as f64),
            None => vec![(
                "reference needs isothermal eos and semi-constant C_AD".into(),
                f64::NAN,
            )],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::cshock::{case7_profile, CSHOCK_CS2};

    #[test]
    fn midpoint_recovers_a_shifted_profile() {
        // The reference sampled at a compressed-lattice-like set of points (spacing ∝ 1/ρ,
        // upstream 2e5 as n_x = 20) and shifted by x0: the binned midpoint must find x0 to a small
        // fraction of the bin (the bins average B_y over a width dx, a bias of order
        // B_y''dx²/(24 B_y') of the curved profile).
        let prof = case7_profile(CSHOCK_CS2, 200.0);
        let x0 = 1.234e6;
        let dx = 2.0e5;
        let mut pts = Vec::new();
        let mut x = 4.0e6;
        while x > 3.0e5 {
            let r = prof.at(x - x0);
            pts.push((x, r[3]));
            x -= dx / r[0];
        }
        let mid = 0.5 * (prof.up.by + prof.down.by);
        let xm = midpoint(&pts, mid, dx).unwrap();
        println!(
            "midpoint {xm:.6e} (true {x0:.6e}, error {:.3e} = {:.4} dx)",
            xm - x0,
            (xm - x0) / dx
        );
        assert!((xm - x0).abs() < 0.1 * dx, "{xm} vs {x0}");
        // A profile that never reaches the midpoint has none.
        assert!(midpoint(&[(1.0, 0.7), (2.0, 0.7)], mid, dx).is_none());
    }
}
