//! Steady isothermal shock of single-fluid non-ideal MHD (Falle 2003, MNRAS 344 1210): the
//! reference for the Hall-effect standing shock of spec §9.1(b) (Phantom's tabulated solution is
//! not available, so it is computed here).
//!
//! In 1D with ∂/∂t = 0 and μ0 = 1: ρv_x = m, B_x, ρv_x² + c_s²ρ + B_⊥²/2 = Π and
//! m v_⊥ − B_x B_⊥ = Q_⊥ are constant, and ∂B/∂t = ∇×(v×B + D) = 0 with
//! D = −η_O J − η_H J×B̂ + η_A (J×B̂)×B̂, J = (0, −B_z', B_y') gives
//! (v×B + D)_y = E_y and (v×B + D)_z = E_z constant. D_⊥ is linear in J_⊥, so each point gives
//! (B_y', B_z') from a 2×2 solve: an ODE for B_⊥(x), with v_x from the momentum quadratic (the
//! supersonic root: |v_x| ≫ c_s on both sides, no sonic point, a smooth C-type shock) and
//! v_⊥ = (Q_⊥ + B_x B_⊥)/m. It is integrated with RK4 from the upstream (right) state, started a
//! distance ε along the eigenvector of the linearised system that grows towards −x, to the
//! downstream (left) state. η_O = C_OR, η_H = C_HE|B|, η_A = C_AD|B|²/ρ (semi-constant form).
//!
//! The steady profile is defined up to a shift in x. It is anchored by mass conservation: the
//! initial step (left state for x < 0, right for x > 0) and the steady profile hold the same mass,
//! ∫(ρ − ρ_step) dx = 0, since the mass fluxes of both states are equal (ρ_L v_L = ρ_R v_R) and the
//! fixed region's net inflow vanishes once only steady states reach its ends. The equal-area
//! condition on B_y (conserved likewise, the two states' E_z being equal) gives a shift which
//! [`ShockProfile::shift_by`] reports so the ambiguity can be measured.

/// Upstream/downstream state of the 1D problem (ρ, v, B; isothermal).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SteadyState {
    pub rho: f64,
    pub v: [f64; 3],
    pub b: [f64; 3],
}

/// Spec §9.1(b) left (downstream) state.
pub const HALL_LEFT: SteadyState = SteadyState {
    rho: 1.7942,
    v: [-0.9759, -0.6561, 0.0],
    b: [1.0, 1.74885, 0.0],
};
/// Spec §9.1(b) right (upstream) state.
pub const HALL_RIGHT: SteadyState = SteadyState {
    rho: 1.0,
    v: [-1.7510, 0.0, 0.0],
    b: [1.0, 0.6, 0.0],
};
/// Spec §9.1(b) semi-constant coefficients (C_OR, C_HE, C_AD) and c_s².
pub const HALL_COEFFS: [f64; 3] = [1.12e-9, -3.53e-2, 7.83e-3];
pub const HALL_CS2: f64 = 0.01;

/// The conserved fluxes of the steady problem, fixed by the upstream state.
#[derive(Clone, Copy, Debug)]
pub struct Fluxes {
    pub m: f64,
    pub bx: f64,
    pub pi: f64,
    pub q: [f64; 2],
    pub e: [f64; 2],
    pub cs2: f64,
    /// (C_OR, C_HE, C_AD).
    pub c: [f64; 3],
}

impl Fluxes {
    pub fn from_state(s: &SteadyState, cs2: f64, c: [f64; 3]) -> Fluxes {
        let m = s.rho * s.v[0];
        let bx = s.b[0];
        let pi = m * s.v[0] + cs2 * s.rho + 0.5 * (s.b[1] * s.b[1] + s.b[2] * s.b[2]);
        let q = [m * s.v[1] - bx * s.b[1], m * s.v[2] - bx * s.b[2]];
        // (v×B)_y = v_z B_x − v_x B_z, (v×B)_z = v_x B_y − v_y B_x (J = 0 at an end state).
        let e = [s.v[2] * bx - s.v[0] * s.b[2], s.v[0] * s.b[1] - s.v[1] * bx];
        Fluxes {
            m,
            bx,
            pi,
            q,
            e,
            cs2,
            c,
        }
    }

    /// Residuals of (m, Π, Q_y, Q_z, E_y, E_z) of a uniform state relative to these fluxes.
    pub fn residuals(&self, s: &SteadyState) -> [f64; 6] {
        let o = Fluxes::from_state(s, self.cs2, self.c);
        [
            o.m - self.m,
            o.pi - self.pi,
            o.q[0] - self.q[0],
            o.q[1] - self.q[1],
            o.e[0] - self.e[0],
            o.e[1] - self.e[1],
        ]
    }

    /// v_x for a transverse field: m v_x² − (Π − B_⊥²/2) v_x + c_s² m = 0, the root with
    /// |v_x| > c_s (the branch of both end states).
    pub fn vx(&self, bt: [f64; 2]) -> f64 {
        let a = self.pi - 0.5 * (bt[0] * bt[0] + bt[1] * bt[1]);
        let disc = (a * a - 4.0 * self.m * self.m * self.cs2).max(0.0);
        // m < 0 here: the supersonic root is (a + √disc)/(2m) in magnitude; pick by |v_x|.
        let r1 = (a + disc.sqrt()) / (2.0 * self.m);
        let r2 = (a - disc.sqrt()) / (2.0 * self.m);
        if r1.abs() > r2.abs() {
            r1
        } else {
            r2
        }
    }

    /// Full state at a transverse field.
    pub fn state(&self, bt: [f64; 2]) -> SteadyState {
        let vx = self.vx(bt);
        SteadyState {
            rho: self.m / vx,
            v: [
                vx,
                (self.q[0] + self.bx * bt[0]) / self.m,
                (self.q[1] + self.bx * bt[1]) / self.m,
            ],
            b: [self.bx, bt[0], bt[1]],
        }
    }

    /// dB_⊥/dx at a transverse field.
    pub fn rhs(&self, bt: [f64; 2]) -> [f64; 2] {
        let s = self.state(bt);
        let b2 = s.b[0] * s.b[0] + s.b[1] * s.b[1] + s.b[2] * s.b[2];
        let bm = b2.sqrt();
        let (bx, by, bz) = (s.b[0] / bm, s.b[1] / bm, s.b[2] / bm);
        let eo = self.c[0];
        let eh = self.c[1] * bm;
        let ea = self.c[2] * b2 / s.rho;
        // D_⊥ = A J_⊥, J_⊥ = (J_y, J_z); (J×b)_y = J_z b_x, (J×b)_z = −J_y b_x,
        // (J×b)×b = b (J·b) − J.
        let a11 = -(eo + ea) + ea * by * by;
        let a12 = -eh * bx + ea * by * bz;
        let a21 = eh * bx + ea * by * bz;
        let a22 = -(eo + ea) + ea * bz * bz;
        // D must equal E − v×B.
        let ry = self.e[0] - (s.v[2] * s.b[0] - s.v[0] * s.b[2]);
        let rz = self.e[1] - (s.v[0] * s.b[1] - s.v[1] * s.b[0]);
        let det = a11 * a22 - a12 * a21;
        let jy = (a22 * ry - a12 * rz) / det;
        let jz = (-a21 * ry + a11 * rz) / det;
        // J_y = −B_z', J_z = B_y'.
        [jz, -jy]
    }
}

/// Steady profile on a uniform grid, x decreasing from the start point.
#[derive(Clone, Debug)]
pub struct ShockProfile {
    /// Ascending x.
    pub x: Vec<f64>,
    pub rho: Vec<f64>,
    pub vx: Vec<f64>,
    pub by: Vec<f64>,
    pub bz: Vec<f64>,
    /// Shift applied so that ∫(ρ − ρ_step) = 0; [`Self::shift_by`] is the B_y equivalent.
    pub shift_rho: f64,
    pub shift_by: f64,
}

/// The upstream fluxes' exact downstream fixed point: B_z = 0 and B_y with (dB_y/dx) = 0 by
/// Newton iteration from the tabulated `down` state's B_y.
pub fn downstream_fixed_point(f: &Fluxes, down: &SteadyState) -> [f64; 2] {
    let mut by = down.b[1];
    for _ in 0..50 {
        let r = f.rhs([by, 0.0])[0];
        let d = 1e-7;
        let dr = (f.rhs([by + d, 0.0])[0] - f.rhs([by - d, 0.0])[0]) / (2.0 * d);
        let step = r / dr;
        by -= step;
        if step.abs() < 1e-15 {
            break;
        }
    }
    [by, 0.0]
}

fn jacobian(f: &Fluxes, y0: [f64; 2]) -> [[f64; 2]; 2] {
    let d = 1e-7;
    let mut jac = [[0.0; 2]; 2];
    for k in 0..2 {
        let mut yp = y0;
        let mut ym = y0;
        yp[k] += d;
        ym[k] -= d;
        let (fp, fm) = (f.rhs(yp), f.rhs(ym));
        for i in 0..2 {
            jac[i][k] = (fp[i] - fm[i]) / (2.0 * d);
        }
    }
    jac
}

/// Eigenvalues (re, im) of the linearised system at a state.
pub fn eigenvalues(f: &Fluxes, y0: [f64; 2]) -> [(f64, f64); 2] {
    let j = jacobian(f, y0);
    let tr = j[0][0] + j[1][1];
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    let disc = tr * tr - 4.0 * det;
    if disc >= 0.0 {
        [
            (0.5 * (tr - disc.sqrt()), 0.0),
            (0.5 * (tr + disc.sqrt()), 0.0),
        ]
    } else {
        [
            (0.5 * tr, -0.5 * (-disc).sqrt()),
            (0.5 * tr, 0.5 * (-disc).sqrt()),
        ]
    }
}

/// Integrate with RK4 step `dx` over `length` in +x from the downstream (left) fixed point,
/// which is a saddle (one eigenvalue > 0), started `eps` along the eigenvector that grows towards
/// +x on the side where B_y falls towards the upstream value; the upstream state is a stable
/// focus for +x (complex eigenvalues, Re < 0: the whistler precursor), so the trajectory is
/// unique and spirals into it. (From the upstream focus every direction grows towards −x and only
/// one trajectory meets the saddle: integrating that way is ill-posed.) The profile is then
/// shifted so that ∫(ρ − ρ_step) dx = 0 with the step at x = 0.
pub fn steady_profile(
    up: &SteadyState,
    down: &SteadyState,
    cs2: f64,
    c: [f64; 3],
    dx: f64,
    length: f64,
    eps: f64,
) -> ShockProfile {
    let f = Fluxes::from_state(up, cs2, c);
    let y0 = downstream_fixed_point(&f, down);
    let jac = jacobian(&f, y0);
    let lam = eigenvalues(&f, y0)[1].0;
    assert!(lam > 0.0, "downstream state is not a saddle");
    let v = if jac[0][1].abs() > 1e-300 {
        [jac[0][1], lam - jac[0][0]]
    } else {
        [lam - jac[1][1], jac[1][0]]
    };
    let nv = (v[0] * v[0] + v[1] * v[1]).sqrt();
    let mut dir = [v[0] / nv, v[1] / nv];
    if (up.b[1] - y0[0]) * dir[0] < 0.0 {
        dir = [-dir[0], -dir[1]];
    }
    let n = (length / dx).round() as usize;
    let mut y = [y0[0] + eps * dir[0], y0[1] + eps * dir[1]];
    let mut xs = Vec::with_capacity(n + 1);
    let mut ys = Vec::with_capacity(n + 1);
    for i in 0..=n {
        xs.push(i as f64 * dx);
        ys.push(y);
        y = super::rk4(|y| f.rhs(y), y, dx);
    }
    let states: Vec<SteadyState> = ys.iter().map(|&bt| f.state(bt)).collect();
    let rho: Vec<f64> = states.iter().map(|s| s.rho).collect();
    let vx: Vec<f64> = states.iter().map(|s| s.v[0]).collect();
    let by: Vec<f64> = ys.iter().map(|y| y[0]).collect();
    let bz: Vec<f64> = ys.iter().map(|y| y[1]).collect();
    // Equal area: over [0, X] the profile holds ∫(q − q_up) dx = A (trapezoid rule); a step at
    // x = s holds (q_down − q_up) s, so s = A/(q_down − q_up); shifting by −s puts the step at 0.
    let area = |q: &[f64], qu: f64| -> f64 {
        (0..q.len() - 1)
            .map(|i| 0.5 * dx * ((q[i] - qu) + (q[i + 1] - qu)))
            .sum()
    };
    let s_rho = area(&rho, up.rho) / (rho[0] - up.rho);
    let s_by = area(&by, up.b[1]) / (by[0] - up.b[1]);
    let xs = xs.iter().map(|x| x - s_rho).collect();
    ShockProfile {
        x: xs,
        rho,
        vx,
        by,
        bz,
        shift_rho: -s_rho,
        shift_by: -s_by,
    }
}

/// ρ halfway between the §9.1(b) end states, (ρ_L + ρ_R)/2 = 1.3971: the level whose crossing
/// places the run-anchored reference ([`crate::setups::hall_shock::hall_errors`]).
pub fn rho_mid_level() -> f64 {
    0.5 * (HALL_LEFT.rho + HALL_RIGHT.rho)
}

impl ShockProfile {
    /// The same profile moved by `dx` in x (every node x → x + dx); the equal-mass and equal-B_y
    /// shifts it was built with are kept as they were.
    pub fn shifted(&self, dx: f64) -> ShockProfile {
        ShockProfile {
            x: self.x.iter().map(|x| x + dx).collect(),
            ..self.clone()
        }
    }

    /// Every x where ρ passes `level`, ascending: x_i + (x_{i+1} − x_i)(level − ρ_i)/(ρ_{i+1} − ρ_i)
    /// for each pair of nodes with ρ_i < level ≤ ρ_{i+1} or ρ_i ≥ level > ρ_{i+1}.
    pub fn rho_crossings(&self, level: f64) -> Vec<f64> {
        let mut out = Vec::new();
        for i in 0..self.x.len() - 1 {
            let (a, b) = (self.rho[i], self.rho[i + 1]);
            if (a < level) != (b < level) {
                out.push(self.x[i] + (self.x[i + 1] - self.x[i]) * (level - a) / (b - a));
            }
        }
        out
    }

    /// Linear (textbook) interpolation at x; end values outside the range.
    pub fn at(&self, x: f64) -> (f64, f64, f64) {
        let n = self.x.len();
        if x <= self.x[0] {
            return (self.rho[0], self.vx[0], self.by[0]);
        }
        if x >= self.x[n - 1] {
            return (self.rho[n - 1], self.vx[n - 1], self.by[n - 1]);
        }
        let dx = self.x[1] - self.x[0];
        let i = (((x - self.x[0]) / dx).floor() as usize).min(n - 2);
        let w = (x - self.x[i]) / dx;
        let l = |q: &[f64]| q[i] + w * (q[i + 1] - q[i]);
        (l(&self.rho), l(&self.vx), l(&self.by))
    }
}

/// The §9.1(b) table: 51 points x = 0, 0.01, …, 0.5 of (ρ, v_x, B_y) from the anchored profile.
pub struct HallTable {
    pub rho: Vec<f64>,
    pub vx: Vec<f64>,
    pub by: Vec<f64>,
}

pub const TABLE_DX: f64 = 0.01;

impl HallTable {
    pub fn from_profile(p: &ShockProfile) -> HallTable {
        let mut t = HallTable {
            rho: Vec::new(),
            vx: Vec::new(),
            by: Vec::new(),
        };
        for i in 0..51 {
            let (r, v, b) = p.at(i as f64 * TABLE_DX);
            t.rho.push(r);
            t.vx.push(v);
            t.by.push(b);
        }
        t
    }

    /// The reference computed with the spec's states and coefficients (dx = 1e-4 RK4).
    pub fn spec() -> HallTable {
        HallTable::from_profile(&spec_profile(1e-4))
    }

    /// Phantom's interpolation as written in the test (spec §9.1(b)): with i = ⌊x/Δx⌋ (0-based
    /// here, the Fortran's ⌊x/Δx⌋ + 1), value = f_i + (f_{i+1} − f_i)(x_{i+1} − x)/Δx: the weight
    /// is the distance to the right node. Reproduced on purpose; valid for 0 ≤ x < 0.5.
    pub fn phantom_interp(&self, x: f64) -> (f64, f64, f64) {
        let i = ((x / TABLE_DX).floor() as usize).min(49);
        let w = ((i + 1) as f64 * TABLE_DX - x) / TABLE_DX;
        let l = |q: &[f64]| q[i] + (q[i + 1] - q[i]) * w;
        (l(&self.rho), l(&self.vx), l(&self.by))
    }
}

/// The profile of §9.1(b) from the spec's states and coefficients.
pub fn spec_profile(dx: f64) -> ShockProfile {
    steady_profile(
        &HALL_RIGHT,
        &HALL_LEFT,
        HALL_CS2,
        HALL_COEFFS,
        dx,
        4.0,
        1e-8,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn end_states_satisfy_jump_conditions() {
        let f = Fluxes::from_state(&HALL_RIGHT, HALL_CS2, HALL_COEFFS);
        let r = f.residuals(&HALL_LEFT);
        println!("left-state flux residuals (m, Π, Q_y, Q_z, E_y, E_z) = {r:?}");
        // The table's 4–6 digits: relative 1e-4 of the flux scale (|Π| = 3.256, |m| = 1.751).
        for (k, x) in r.iter().enumerate() {
            assert!(x.abs() < 2e-4, "flux {k} residual {x}");
        }
        // The fluxes' own left state from B_y: v_x, ρ, v_y reproduce the table.
        let s = f.state([HALL_LEFT.b[1], 0.0]);
        println!("left state from fluxes: {s:?}");
        assert!((s.rho - HALL_LEFT.rho).abs() < 2e-4 * HALL_LEFT.rho);
        assert!((s.v[0] - HALL_LEFT.v[0]).abs() < 2e-4);
        assert!((s.v[1] - HALL_LEFT.v[1]).abs() < 2e-4);
    }

    #[test]
    fn profile_reaches_downstream_and_converges() {
        let f = Fluxes::from_state(&HALL_RIGHT, HALL_CS2, HALL_COEFFS);
        let yd = downstream_fixed_point(&f, &HALL_LEFT);
        let sd = f.state(yd);
        println!(
            "downstream fixed point: B_y = {:.6}, ρ = {:.6}, v_x = {:.6}, v_y = {:.6} \
             (table 1.74885, 1.7942, −0.9759, −0.6561)",
            yd[0], sd.rho, sd.v[0], sd.v[1]
        );
        assert!((yd[0] - HALL_LEFT.b[1]).abs() < 5e-5 * HALL_LEFT.b[1]);
        assert!((sd.rho - HALL_LEFT.rho).abs() < 1e-4 * HALL_LEFT.rho);
        println!(
            "eigenvalues: upstream {:?}, downstream {:?}",
            eigenvalues(&f, [0.6, 0.0]),
            eigenvalues(&f, yd)
        );
        let p1 = spec_profile(4e-4);
        let p2 = spec_profile(2e-4);
        let p3 = spec_profile(1e-4);
        let n = p3.x.len() - 1;
        println!(
            "upstream end (x = {:.2}): ρ = {:.8}, v_x = {:.8}, B_y = {:.8}, B_z = {:.2e}; \
             downstream (x = {:.2}): ρ = {:.6}; shift(ρ) = {:.5}, shift(B_y) = {:.5}",
            p3.x[n],
            p3.rho[n],
            p3.vx[n],
            p3.by[n],
            p3.bz[n],
            p3.x[0],
            p3.rho[0],
            p3.shift_rho,
            p3.shift_by
        );
        assert!(
            (p3.rho[n] - HALL_RIGHT.rho).abs() < 1e-8,
            "ρ end {}",
            p3.rho[n]
        );
        assert!((p3.vx[n] - HALL_RIGHT.v[0]).abs() < 1e-8);
        assert!((p3.by[n] - HALL_RIGHT.b[1]).abs() < 1e-8);
        assert!(p3.bz[n].abs() < 1e-8);
        let (t1, t2, t3) = (
            HallTable::from_profile(&p1),
            HallTable::from_profile(&p2),
            HallTable::from_profile(&p3),
        );
        let maxdiff = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        };
        let d12 = maxdiff(&t1.by, &t2.by);
        let d23 = maxdiff(&t2.by, &t3.by);
        println!("table B_y max change: dx 4e-4→2e-4 {d12:.3e}, 2e-4→1e-4 {d23:.3e}");
        // Well below the comparison's 1e-1 L2 tolerance, and shrinking with dx.
        assert!(d23 < 1e-3, "table not converged: {d23}");
        assert!(d23 <= d12 + 1e-12);
        for i in 0..51 {
            println!(
                "x = {:.2}: ρ = {:.5}, v_x = {:.5}, B_y = {:.5}",
                i as f64 * TABLE_DX,
                t3.rho[i],
                t3.vx[i],
                t3.by[i]
            );
        }
    }

    #[test]
    fn reversed_weight_interpolation_error_floor() {
        // What Phantom's reversed-weight interpolation alone costs: its rms difference from the
        // profile over 0 < x < 0.49 (uniform in x) is an error floor a perfect simulation would
        // score. Measured 1.26e-2 (ρ), 1.57e-2 (v_x), 3.23e-2 (B_y) — 60 %, 51 % and 29 % of
        // Phantom's tolerances 2.1e-2, 3.1e-2, 1.1e-1. The textbook weight is ~100× smaller.
        let p = spec_profile(1e-4);
        let t = HallTable::from_profile(&p);
        let n = 4900;
        let (mut er, mut et) = ([0.0; 3], [0.0; 3]);
        for k in 0..n {
            let x = (k as f64 + 0.5) * 0.49 / n as f64;
            let (r, v, b) = p.at(x);
            let (rr, vr, br) = t.phantom_interp(x);
            let i = (x / TABLE_DX).floor() as usize;
            let w = (x - i as f64 * TABLE_DX) / TABLE_DX;
            let lin = |q: &[f64]| q[i] + w * (q[i + 1] - q[i]);
            for (j, (e, f)) in [
                (rr - r, lin(&t.rho) - r),
                (vr - v, lin(&t.vx) - v),
                (br - b, lin(&t.by) - b),
            ]
            .into_iter()
            .enumerate()
            {
                er[j] += e * e / n as f64;
                et[j] += f * f / n as f64;
            }
        }
        let (er, et) = (er.map(f64::sqrt), et.map(f64::sqrt));
        println!("reversed-weight floor (ρ, v_x, B_y) = {er:?}; textbook weight {et:?}");
        assert!(er[0] > 1.0e-2 && er[0] < 1.5e-2, "{er:?}");
        assert!(er[2] > 2.5e-2 && er[2] < 4.0e-2, "{er:?}");
        for j in 0..3 {
            assert!(et[j] < 0.1 * er[j], "{et:?}");
        }
    }

    #[test]
    fn density_crosses_its_midpoint_once() {
        // The run-anchored comparison places the reference by its ρ = (ρ_L + ρ_R)/2 crossing; the
        // whistler precursor makes ρ oscillate upstream, so check that these oscillations stay
        // below the midpoint: exactly one crossing, and the upstream ρ never comes near it.
        let p = spec_profile(1e-4);
        let mid = rho_mid_level();
        let c = p.rho_crossings(mid);
        let xc = c[0];
        let up_max =
            p.x.iter()
                .zip(&p.rho)
                .filter(|(x, _)| **x > xc + 0.05)
                .map(|(_, r)| *r)
                .fold(f64::NEG_INFINITY, f64::max);
        let down_min =
            p.x.iter()
                .zip(&p.rho)
                .filter(|(x, _)| **x < xc - 0.05)
                .map(|(_, r)| *r)
                .fold(f64::INFINITY, f64::min);
        println!(
            "ρ = {mid} crossings (mass-anchored): {c:?}; ρ beyond 0.05 upstream ≤ {up_max:.5}, \
             beyond 0.05 downstream ≥ {down_min:.5}"
        );
        assert_eq!(c.len(), 1, "{c:?}");
        assert!(up_max < mid && down_min > mid);
        // Moving the profile moves its crossing by the same amount.
        let s = p.shifted(0.0123).rho_crossings(mid);
        assert_eq!(s.len(), 1);
        assert!((s[0] - xc - 0.0123).abs() < 1e-12, "{s:?}");
    }

    #[test]
    fn phantom_interp_uses_reversed_weight() {
        let t = HallTable {
            rho: (0..51).map(|i| i as f64).collect(),
            vx: vec![0.0; 51],
            by: vec![0.0; 51],
        };
        // Textbook would give 3.25 at x = 0.0325; the reversed weight gives 3 + 0.75.
        let (r, _, _) = t.phantom_interp(0.0325);
        assert!((r - 3.75).abs() < 1e-12, "{r}");
        // At a node the reversed weight gives the next node's value.
        let (r, _, _) = t.phantom_interp(0.0300000001);
        assert!((r - 4.0).abs() < 1e-6, "{r}");
    }
}
