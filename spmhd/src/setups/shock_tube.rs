//! Shock tubes (MHD and hydrodynamic) in a doubly periodic 3D tube.
//!
//! The tube is x ∈ [−L, L) (L = 1, or 1.5 for Ryu–Jones 2a) with the left state on x < 0 and the
//! right state on x ≥ 0, periodic in x, y and z: the periodic wrap makes a second, mirrored
//! discontinuity at x = ±L whose waves do not reach |x| < ½ before the end time, so no boundary
//! particles are needed. Cubic lattices of equal-mass particles: dx_R = dx_L (ρ_L/ρ_R)^{1/3} (one
//! lattice and masses ∝ ρ when the contrast is below 2); the cross-section is `nt` right-state
//! spacings wide. Errors are L1 norms over particles with |x| < ½ against the 1D reference of
//! `mhd1d.rs` (2 000 cells per unit length; its own error is ~1e-3 in L1(ρ), see its tests).
//!
//! Neighbour number matters: a planar shock compresses (or a rarefaction stretches) the cubic
//! lattice in x only, 2.7× in Ryu–Jones 1a and 2.4× in the Sod rarefaction. With the cubic
//! kernel at h_fact 1.2 (58 neighbours) the kernel then spans about one lattice row across the
//! flow and the summed density is biased by a few per cent independently of resolution: the Sod
//! plateau pressure settled at 0.39 instead of 0.303 (nx 32–128) and the Ryu–Jones 1a post-shock
//! density at 2.61 instead of 2.68 (nx 32, 64). With h_fact 1.5 (113 neighbours, like Phantom's
//! quintic/Wendland shock builds) both match the reference (2.68–2.69) and L1 errors converge, so
//! the shock-tube scenes and tests set `hfact = 1.5`.
//!
//! * Brio & Wu (1988, JCP 75 400), γ = 2, t = 0.1: left ρ = 1, P = 1, B = (0.75, 1, 0); right
//!   ρ = 0.125, P = 0.1, B = (0.75, −1, 0); v = 0 (B in code units, μ0 = 1).
use super::{check_nx, Problem};
use crate::config::Physics;
use crate::diagnostics::Energies;
use crate::error::{invalid, Result};
use crate::neighbours::Domain;
use crate::reference::mhd1d::{solve, State};
use crate::setups::lattice::{lattice, Lattice};
use crate::sph::eos::Eos;
use crate::state::Particles;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TubeProblem {
    BrioWu,
    /// Sod (1978, JCP 27 1), γ = 1.4, t = 0.2: (ρ, P) = (1, 1) | (0.125, 0.1), v = 0, B = 0.
    /// A hydrodynamic scene (no `[physics.mhd]`) allocates no MHD arrays.
    Sod,
    /// Ryu & Jones (1995, ApJ 442 228) test 2a, γ = 5/3, t = 0.2, all seven MHD waves:
    /// left ρ = 1.08, P = 0.95, v = (1.2, 0.01, 0.5), B = (2, 3.6, 2)/√(4π);
    /// right ρ = 1, P = 1, v = 0, B = (2, 4, 2)/√(4π). Tube half-length 1.5 so the mirrored
    /// interface's waves (fast speed + flow ≈ 3.1) stay out of |x| < ½.
    RyuJones2a,
    /// Ryu & Jones (1995) test 1a, γ = 5/3, t = 0.08, colliding flows:
    /// left ρ = 1, P = 20, v = (10, 0, 0), B = (5, 5, 0)/√(4π);
    /// right ρ = 1, P = 1, v = (−10, 0, 0), B = (5, 5, 0)/√(4π).
    /// The receding flows at a periodic wrap would open a vacuum, so this tube is open in x,
    /// x ∈ [−2, 2], with boundary particles (never kicked) at |x| > 1.5; they move 0.8 inwards by
    /// t = 0.08 and stay outside |x| < ½.
    RyuJones1a,
}

impl TubeProblem {
    pub fn states(self) -> (State, State) {
        match self {
            TubeProblem::BrioWu => brio_wu_states(),
            TubeProblem::Sod => (
                State {
                    rho: 1.0,
                    p: 1.0,
                    v: [0.0; 3],
                    b: [0.0; 3],
                },
                State {
                    rho: 0.125,
                    p: 0.1,
                    v: [0.0; 3],
                    b: [0.0; 3],
                },
            ),
            TubeProblem::RyuJones1a => {
                let f = 1.0 / (4.0 * std::f64::consts::PI).sqrt();
                (
                    State {
                        rho: 1.0,
                        p: 20.0,
                        v: [10.0, 0.0, 0.0],
                        b: [5.0 * f, 5.0 * f, 0.0],
                    },
                    State {
                        rho: 1.0,
                        p: 1.0,
                        v: [-10.0, 0.0, 0.0],
                        b: [5.0 * f, 5.0 * f, 0.0],
                    },
                )
            }
            TubeProblem::RyuJones2a => {
                let f = 1.0 / (4.0 * std::f64::consts::PI).sqrt();
                (
                    State {
                        rho: 1.08,
                        p: 0.95,
                        v: [1.2, 0.01, 0.5],
                        b: [2.0 * f, 3.6 * f, 2.0 * f],
                    },
                    State {
                        rho: 1.0,
                        p: 1.0,
                        v: [0.0; 3],
                        b: [2.0 * f, 4.0 * f, 2.0 * f],
                    },
                )
            }
        }
    }
    pub fn gamma(self) -> f64 {
        match self {
            TubeProblem::BrioWu => 2.0,
            TubeProblem::Sod => 1.4,
            TubeProblem::RyuJones2a | TubeProblem::RyuJones1a => 5.0 / 3.0,
        }
    }
    /// The time the problem is usually shown at.
    pub fn t_end(self) -> f64 {
        match self {
            TubeProblem::BrioWu => 0.1,
            TubeProblem::Sod | TubeProblem::RyuJones2a => 0.2,
            TubeProblem::RyuJones1a => 0.08,
        }
    }
    /// Half-length L of the periodic tube x ∈ [−L, L).
    pub fn half_length(self) -> f64 {
        match self {
            TubeProblem::BrioWu | TubeProblem::Sod => 1.0,
            TubeProblem::RyuJones2a => 1.5,
            TubeProblem::RyuJones1a => 2.0,
        }
    }
    /// For open tubes: |x| beyond which particles are boundary particles.
    pub fn boundary_from(self) -> Option<f64> {
        match self {
            TubeProblem::RyuJones1a => Some(1.5),
            _ => None,
        }
    }
    /// The reference is computed on [−W, W] (W ≥ ½ beyond the fastest wave at t_end, so its
    /// zero-gradient ends do not matter in |x| < ½).
    fn reference_half_width(self) -> f64 {
        match self {
            TubeProblem::BrioWu | TubeProblem::Sod => 0.5,
            TubeProblem::RyuJones2a | TubeProblem::RyuJones1a => 1.0,
        }
    }
}

pub fn brio_wu_states() -> (State, State) {
    (
        State {
            rho: 1.0,
            p: 1.0,
            v: [0.0; 3],
            b: [0.75, 1.0, 0.0],
        },
        State {
            rho: 0.125,
            p: 0.1,
            v: [0.0; 3],
            b: [0.75, -1.0, 0.0],
        },
    )
}

/// `nx` particles per unit length in the left state; cross-section `nt` right-state spacings.
pub fn shock_tube(
    problem: TubeProblem,
    nx: usize,
    nt: usize,
    physics: &Physics,
) -> Result<(Particles, Domain)> {
    let gamma = problem.gamma();
    match physics.eos {
        Eos::Adiabatic { gamma: g } if g == gamma => {}
        _ => {
            return Err(invalid(
                "physics.eos",
                format!("{:?}", physics.eos),
                &format!("this shock tube needs {{ type = \"adiabatic\", gamma = {gamma} }}"),
            ))
        }
    }
    let (l, r) = problem.states();
    if physics.mhd.is_none() && (l.b != [0.0; 3] || r.b != [0.0; 3]) {
        return Err(invalid(
            "physics.mhd",
            "absent",
            "an MHD shock tube needs a magnetic field",
        ));
    }
    let hl = problem.half_length();
    let dxl = 1.0 / nx as f64;
    // Equal masses (spacing ∝ ρ^{-1/3}) for real contrasts; for ρ_L/ρ_R within [½, 2] the
    // spacing ratio would not fit one cross-section, so use one lattice and masses ∝ ρ.
    let ratio = l.rho / r.rho;
    let dxr = if (0.5..=2.0).contains(&ratio) {
        dxl
    } else {
        dxl * ratio.cbrt()
    };
    let w = nt as f64 * dxr;
    let dl = Domain::periodic_box([-hl, 0.0, 0.0], [0.0, w, w]);
    let dr = Domain::periodic_box([0.0, 0.0, 0.0], [hl, w, w]);
    let xl = lattice(Lattice::Cubic, &dl, ((hl / dxl).round() as usize).max(1))?;
    let xr = lattice(Lattice::Cubic, &dr, ((hl / dxr).round() as usize).max(1))?;
    let n = xl.len() + xr.len();
    let mut p = Particles::new(n, physics);
    let hfact = physics.hfact();
    for (k, (xs, s)) in [(&xl, l), (&xr, r)].into_iter().enumerate() {
        let m = s.rho * hl * w * w / xs.len() as f64;
        let h = hfact * (m / s.rho).cbrt();
        let off = if k == 0 { 0 } else { xl.len() };
        for (i, x) in xs.iter().enumerate() {
            p.x[off + i] = *x;
            p.m[off + i] = m;
            p.h[off + i] = h;
            p.v[off + i] = s.v;
            if let Some(t) = p.thermal.as_mut() {
                t.u[off + i] = s.p / ((gamma - 1.0) * s.rho);
            }
        }
    }
    let mut dom = Domain::periodic_box([-hl, 0.0, 0.0], [hl, w, w]);
    if let Some(xb) = problem.boundary_from() {
        dom.periodic[0] = false;
        p.fixed = p.x.iter().map(|x| x[0].abs() > xb).collect();
    }
    // The SPH density is smooth across the interface over ~2h; setting u from the state's nominal
    // ρ would make P = (γ−1)ρu jump by up to ρ_L/ρ_R there and launch spurious waves. Instead set
    // u = P_state/((γ−1)ρ_SPH) with the summed density, so the initial pressure is exactly the
    // piecewise-constant P of the problem (and B/ρ from the same ρ).
    crate::with_kernel!(physics.kernel, K, {
        crate::sph::density::density_h::<K, crate::neighbours::CellList>(
            &mut p,
            &dom,
            hfact,
            physics.tol_h,
        )?;
    });
    for i in 0..n {
        let s = if p.x[i][0] < 0.0 { l } else { r };
        if let Some(t) = p.thermal.as_mut() {
            t.u[i] = s.p / ((gamma - 1.0) * p.rho[i]);
        }
        if let Some(m) = p.mhd.as_mut() {
            m.b_rho[i] = [s.b[0] / p.rho[i], s.b[1] / p.rho[i], s.b[2] / p.rho[i]];
        }
    }
    Ok((p, dom))
}

/// L1 errors of ρ, v_x, B_y and P over particles with |x| < ½ against the reference at time t.
pub fn tube_errors(problem: TubeProblem, p: &Particles, t: f64) -> Result<Vec<(String, f64)>> {
    let (l, r) = problem.states();
    let rw = problem.reference_half_width();
    let prof = solve(
        l,
        r,
        0.0,
        -rw,
        rw,
        (4000.0 * rw).round() as usize,
        problem.gamma(),
        t,
    )?;
    let m = p.mhd.as_ref();
    let mut e = [0.0; 4];
    let mut cnt = 0usize;
    for i in 0..p.len() {
        let x = p.x[i][0];
        if x.abs() >= 0.5 {
            continue;
        }
        cnt += 1;
        e[0] += (p.rho[i] - prof.at(|k| prof.rho[k], x)).abs();
        e[1] += (p.v[i][0] - prof.at(|k| prof.v[k][0], x)).abs();
        if let Some(m) = m {
            e[2] += (m.b[i][1] - prof.at(|k| prof.b[k][1], x)).abs();
        }
        e[3] += (p.pressure[i] - prof.at(|k| prof.p[k], x)).abs();
    }
    let c = cnt.max(1) as f64;
    let mut out = vec![("rho_l1".into(), e[0] / c), ("vx_l1".into(), e[1] / c)];
    if m.is_some() {
        out.push(("by_l1".into(), e[2] / c));
    }
    out.push(("p_l1".into(), e[3] / c));
    Ok(out)
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
/// MHD shock tube in a doubly periodic tube, with a 1D reference solution (`reference::mhd1d`).
pub struct ShockTube {
    pub problem: TubeProblem,
    pub nx: usize,
    #[serde(default = "super::eight")]
    pub nt: usize,
}

impl Problem for ShockTube {
    fn validate(&self) -> Result<()> {
        check_nx(self.nx)
    }
    fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        shock_tube(self.problem, self.nx, self.nt, physics)
    }
    fn errors(&self, p: &Particles, t: f64, _: &Energies, _: &Physics) -> Vec<(String, f64)> {
        match tube_errors(self.problem, p, t) {
            Ok(e) => e,
            Err(e) => vec![(format!("reference failed: {e}"), f64::NAN)],
        }
    }
}
