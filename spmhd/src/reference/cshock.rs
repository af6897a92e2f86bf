//! Steady oblique isothermal C-shock (the oblique C-shock test of Mac Low, Norman, Königl & Wardle
//! 1995, ApJ 442 726, and of Wurster, Price & Ayliffe 2014, MNRAS 444 1104; Phantom's
//! `nimhdshock` case 7, spec §9.3): the reference for the `cshock` setup, computed here.
//!
//! ## The model (strong coupling, ion inertia and pressure neglected)
//! Neutrals carry the mass ρ, the momentum and the isothermal pressure c_s²ρ. The ions (constant
//! density ρ_i) feel the Lorentz force and the drag γ ρ_i ρ (v_n − v_i) only, so their force
//! balance is J×B = γ ρ_i ρ (v_i − v_n) (Mac Low et al. 1995, with ion inertia dropped), and
//! the field is frozen into the ions, ∂B/∂t = ∇×(v_i×B). Substituting v_i gives the single-fluid
//! induction equation with ambipolar term (the strong-coupling form of Wurster et al. 2014):
//! ∂B/∂t = ∇×[v×B + η_A (J×B̂)×B̂], η_A = |B|²/(γ ρ_i ρ),
//! whose D = η_A (J×B̂)×B̂ is Phantom's (spec §4) and η_A Phantom's semi-constant law
//! η_A = C_AD |B|²/ρ with C_AD = 1/(γ ρ_i) (spec §5). (The papers' equation
//! numbers were not checked here, so none are quoted.)
//!
//! ## Steady 1D equations (μ0 = 1, coplanar: B_z = v_z = 0, J = (0, 0, B_y'))
//! In the frame of the shock, with u = v_x − s (s the lab-frame shock speed), ∂/∂t = 0 and ∂/∂x
//! only, mass, x- and y-momentum and the z-component of the induction equation integrate to
//! * ρ u = m,
//! * ρ u² + c_s² ρ + B_y²/2 = Π,
//! * m v_y − B_x B_y = Q,
//! * u B_y − v_y B_x − η_A B_y' = E (= E_z of v×B + D, since (J×B̂)×B̂ = −J here),
//!
//! with B_x constant (∇·B = 0), all four fixed by the upstream state. Given B_y, u is the
//! supersonic root of m u² − (Π − B_y²/2) u + c_s² m = 0 (|u| ≫ c_s through the whole shock:
//! no sonic point, no viscous subshock — the C-type case), v_y = (Q + B_x B_y)/m, and
//! B_y' = (u B_y − v_y B_x − E)/η_A(ρ, B) is the ODE, integrated with RK4 from the upstream state
//! (perturbed by ε B_y, as the upstream fixed point repels along the flow) to the downstream one.
//!
//! ## The shock speed (jump conditions)
//! Both end states are fixed points of the ODE, i.e. they satisfy the isothermal MHD
//! Rankine–Hugoniot conditions (the four invariants with B_y' = 0). Eliminating v_y and B_y for a
//! downstream density ρ₂ (u₂ = m/ρ₂): B_y₂ = (mE + B_xQ)/(m u₂ − B_x²), and
//! h(ρ₂) = m u₂ + c_s²ρ₂ + B_y₂²/2 − Π = 0. The fast-shock root lies in ρ₁ < ρ₂ < m²/B_x²
//! (super-Alfvénic normal flow on both sides), the slow-shock root above max(ρ₁, m²/B_x²).
//!
//! Phantom's colliding flows (ρ = 1, v_x = ±4.45, B = (1, 1, 0)/√2) are symmetric under the
//! rotation by π about z combined with B → −B, so ρ(−x) = ρ(x), v_x(−x) = −v_x(x),
//! v_y(−x) = −v_y(x), B_y(−x) = B_y(x), and the centre is at rest: v_x = v_y = 0. A fast shock
//! alone cannot bring v_y to 0 (it gives v_y ≈ 0.84 behind it), so, as in the ideal Riemann
//! problem, a slow shock travels outwards behind each fast shock into a dense central slab
//! (ρ ≈ 550 for c_s = 0.1). The fast-shock speed s_f and the slow-shock speed s_s are the pair
//! for which the state behind the slow shock has v_x = v_y = 0 ([`colliding_flow`]). They give
//! s_f = 0.533, an upstream speed in the fast shock's frame of 4.98 ≈ 5 = Mach 50, Alfvén Mach
//! 5 at θ = 45°, Mac Low et al.'s case. (A reflecting wall, downstream v_x = 0 with v_y free,
//! would give s_f = 0.620 instead: [`wall_speed`].)
//!
//! The sound speed is the scene's isothermal c_s. Phantom's case 7 sets polyk = c_s² = 0.01
//! (c_s = 0.1, Mach 50); the state's "P = 0.006" is not read by its isothermal build.

/// A uniform coplanar state in the lab frame (B_z = v_z = 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    pub rho: f64,
    pub vx: f64,
    pub vy: f64,
    pub bx: f64,
    pub by: f64,
}

/// Phantom case 7 right (x > 0) state: ρ = 1, v_x = −4.45, B = (1, 1, 0)/√2 (spec §9.3).
pub const CSHOCK_RIGHT: State = State {
    rho: 1.0,
    vx: -4.45,
    vy: 0.0,
    bx: std::f64::consts::FRAC_1_SQRT_2,
    by: std::f64::consts::FRAC_1_SQRT_2,
};
/// c_s² of Phantom's case 7 (polyk = 0.01).
pub const CSHOCK_CS2: f64 = 0.01;
/// C_AD = 1/(γ_AD ρ_i) with γ_AD = 1, ρ_i = 1e-5 (spec §9.3).
pub const CSHOCK_C_AD: f64 = 1.0e5;

impl State {
    /// The left (x < 0) state: the mirror image under the problem's symmetry.
    pub fn mirrored(&self) -> State {
        State {
            vx: -self.vx,
            vy: -self.vy,
            ..*self
        }
    }
}

/// The invariants (m, Π, Q, E) in the frame of a shock moving at s, and c_s².
#[derive(Clone, Copy, Debug)]
pub struct Invariants {
    pub m: f64,
    pub pi: f64,
    pub q: f64,
    pub e: f64,
    pub bx: f64,
    pub cs2: f64,
    pub s: f64,
}

impl Invariants {
    pub fn new(st: &State, s: f64, cs2: f64) -> Invariants {
        let u = st.vx - s;
        let m = st.rho * u;
        Invariants {
            m,
            pi: m * u + cs2 * st.rho + 0.5 * st.by * st.by,
            q: m * st.vy - st.bx * st.by,
            e: u * st.by - st.vy * st.bx,
            bx: st.bx,
            cs2,
            s,
        }
    }

    /// (m, Π, Q, E) of `st` minus these (a uniform state: B_y' = 0).
    pub fn residuals(&self, st: &State) -> [f64; 4] {
        let o = Invariants::new(st, self.s, self.cs2);
        [o.m - self.m, o.pi - self.pi, o.q - self.q, o.e - self.e]
    }

    /// The supersonic root u of m u² − (Π − B_y²/2) u + c_s² m = 0.
    pub fn u(&self, by: f64) -> f64 {
        let a = self.pi - 0.5 * by * by;
        let disc = (a * a - 4.0 * self.m * self.m * self.cs2).max(0.0);
        // Product of the roots is c_s²: the larger |u| is (a + √disc)/(2m) for a > 0.
        (a + disc.sqrt()) / (2.0 * self.m)
    }

    /// The lab-frame state with transverse field B_y on the supersonic branch.
    pub fn state(&self, by: f64) -> State {
        let u = self.u(by);
        State {
            rho: self.m / u,
            vx: u + self.s,
            vy: (self.q + self.bx * by) / self.m,
            bx: self.bx,
            by,
        }
    }

    /// The Hugoniot h(ρ₂) (module doc) and the state it implies.
    fn hugoniot(&self, rho2: f64) -> (f64, State) {
        let u2 = self.m / rho2;
        let by = (self.m * self.e + self.bx * self.q) / (self.m * u2 - self.bx * self.bx);
        let st = State {
            rho: rho2,
            vx: u2 + self.s,
            vy: (self.q + self.bx * by) / self.m,
            bx: self.bx,
            by,
        };
        (self.m * u2 + self.cs2 * rho2 + 0.5 * by * by - self.pi, st)
    }

    /// The first root of h in (lo, hi) found by a log-spaced scan and bisection.
    fn root(&self, lo: f64, hi: f64) -> Option<State> {
        let n = 4000;
        let r = (hi / lo).ln();
        let at = |k: usize| lo * (r * k as f64 / n as f64).exp();
        let mut a = at(0);
        let mut fa = self.hugoniot(a).0;
        for k in 1..=n {
            let b = at(k);
            let fb = self.hugoniot(b).0;
            if fa.is_finite() && fb.is_finite() && fa * fb <= 0.0 {
                let (mut a, mut b, mut fa) = (a, b, fa);
                for _ in 0..200 {
                    let c = 0.5 * (a + b);
                    let fc = self.hugoniot(c).0;
                    if fa * fc <= 0.0 {
                        b = c;
                    } else {
                        a = c;
                        fa = fc;
                    }
                    if b - a <= 1e-15 * b {
                        break;
                    }
                }
                return Some(self.hugoniot(0.5 * (a + b)).1);
            }
            a = b;
            fa = fb;
        }
        None
    }
}

/// Downstream state of a fast shock moving at s into `up` (lab frame), or None.
pub fn fast_shock(up: &State, s: f64, cs2: f64) -> Option<State> {
    let inv = Invariants::new(up, s, cs2);
    let rho_a = inv.m * inv.m / (inv.bx * inv.bx);
    if rho_a <= up.rho {
        return None;
    }
    inv.root(up.rho * (1.0 + 1e-9), rho_a * (1.0 - 1e-12))
}

/// Downstream state of a slow shock moving at s into `up` (lab frame), or None.
pub fn slow_shock(up: &State, s: f64, cs2: f64) -> Option<State> {
    let inv = Invariants::new(up, s, cs2);
    let rho_a = inv.m * inv.m / (inv.bx * inv.bx);
    let lo = up.rho.max(rho_a) * (1.0 + 1e-9);
    inv.root(lo, lo * 1e6)
}

/// Bisection for the sign change of f on [a, b] (f(a), f(b) of opposite signs).
fn bisect(mut a: f64, mut b: f64, f: impl Fn(f64) -> f64) -> f64 {
    let mut fa = f(a);
    for _ in 0..200 {
        let c = 0.5 * (a + b);
        let fc = f(c);
        if fa * fc <= 0.0 {
            b = c;
        } else {
            a = c;
            fa = fc;
        }
        if (b - a).abs() < 1e-15 {
            break;
        }
    }
    0.5 * (a + b)
}

/// The fast-shock speed into `right` for which the shocked gas is at rest in x (a reflecting
/// wall, v_y left free): the alternative to [`colliding_flow`] that Phantom's colliding flows do
/// not realise; kept to show how much the central slow shock matters.
pub fn wall_speed(right: &State, cs2: f64) -> f64 {
    let f = |s: f64| fast_shock(right, s, cs2).map(|d| d.vx).unwrap_or(f64::NAN);
    bisect(1e-3, 5.0, f)
}

/// The outer structure of the colliding flows (module doc): fast-shock speed s_f, slow-shock
/// speed s_s (lab frame, the right-moving pair), the state between them (behind the fast shock)
/// and the central state (v_x = v_y = 0).
#[derive(Clone, Copy, Debug)]
pub struct CollidingFlow {
    pub s_fast: f64,
    pub s_slow: f64,
    pub post_fast: State,
    pub centre: State,
}

/// Solve for s_f, s_s: for each s_f below the wall speed (gas behind the fast shock moving
/// towards the centre, v_x < 0) the slow-shock speed with v_x = 0 behind it (inner bisection),
/// then the s_f with v_y = 0 there too (outer bisection).
pub fn colliding_flow(right: &State, cs2: f64) -> CollidingFlow {
    let s_wall = wall_speed(right, cs2);
    // Inner: slow-shock speed ss ∈ (0, ·) with v_x = 0 behind it, for a post-fast state.
    let inner = |post: &State| -> Option<(f64, State)> {
        let g = |ss: f64| slow_shock(post, ss, cs2).map(|c| c.vx);
        // v_x behind < 0 at ss → 0⁺ (mass flux ρ₁v₁ < 0), > 0 once ss exceeds ≈ ρ₁|v₁|/ρ₂.
        let mut a = 1e-12;
        let ga = g(a)?;
        if ga >= 0.0 {
            return None;
        }
        let mut b = 1e-6;
        while g(b).map(|v| v < 0.0).unwrap_or(true) {
            a = b;
            b *= 1.5;
            if b > 1.0 {
                return None;
            }
        }
        let ss = bisect(a, b, |x| g(x).unwrap_or(f64::NAN));
        Some((ss, slow_shock(post, ss, cs2)?))
    };
    let vy_centre = |sf: f64| -> f64 {
        let Some(post) = fast_shock(right, sf, cs2) else {
            return f64::NAN;
        };
        inner(&post).map(|(_, c)| c.vy).unwrap_or(f64::NAN)
    };
    // Outer bracket: scan down from the wall speed (where no slow shock fits: NaN) for the sign
    // change of v_y at the centre between consecutive finite values.
    let (mut lo, mut hi) = (f64::NAN, f64::NAN);
    let mut prev: Option<(f64, f64)> = None;
    for k in 1..=400 {
        let sf = s_wall * (1.0 - 0.0025 * k as f64);
        let f = vy_centre(sf);
        if !f.is_finite() {
            continue;
        }
        if let Some((sp, fp)) = prev {
            if f * fp <= 0.0 {
                (lo, hi) = (sf, sp);
                break;
            }
        }
        prev = Some((sf, f));
    }
    assert!(
        lo.is_finite(),
        "no colliding-flow solution below the wall speed {s_wall}"
    );
    let sf = bisect(lo, hi, vy_centre);
    let post = fast_shock(right, sf, cs2).expect("fast shock");
    let (ss, centre) = inner(&post).expect("slow shock");
    CollidingFlow {
        s_fast: sf,
        s_slow: ss,
        post_fast: post,
        centre,
    }
}

/// The steady C-shock profile in the fast shock's frame, x relative to the point where B_y is
/// half-way between its end values (B_y = (B_y,up + B_y,down)/2 at x = 0); upstream at +x.
#[derive(Clone, Debug)]
pub struct CshockProfile {
    /// Ascending x.
    pub x: Vec<f64>,
    pub rho: Vec<f64>,
    /// Lab-frame v_x, v_y.
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    pub by: Vec<f64>,
    pub up: State,
    pub down: State,
    pub inv: Invariants,
    pub c_ad: f64,
    /// The lab-frame fast-shock speed and the slow-shock speed behind it.
    pub s_fast: f64,
    pub s_slow: f64,
}

/// dB_y/dx of the steady equations (module doc) at B_y.
pub fn rhs(inv: &Invariants, c_ad: f64, by: f64) -> f64 {
    let st = inv.state(by);
    let u = st.vx - inv.s;
    let eta = c_ad * (st.bx * st.bx + by * by) / st.rho;
    (u * by - st.vy * st.bx - inv.e) / eta
}

/// B_y at x = 0, −dx, −2dx, … from `by0` by RK4 until within 1e-10 of the jump from `by_down`
/// (or n_max steps).
pub fn integrate(
    inv: &Invariants,
    c_ad: f64,
    by0: f64,
    dx: f64,
    n_max: usize,
    by_down: f64,
) -> Vec<f64> {
    let jump = (by_down - by0).abs();
    let mut by = by0;
    let mut out = vec![by];
    for _ in 0..n_max {
        by = super::rk4(|y: [f64; 1]| [rhs(inv, c_ad, y[0])], [by], -dx)[0];
        out.push(by);
        if (by_down - by).abs() < 1e-10 * jump {
            break;
        }
    }
    out
}

/// Integrate the C-shock into `right` (the x > 0 state; the shock moves to +x) with RK4 step
/// `dx`, from B_y = B_y,up (1 + eps) towards −x (downstream) until B_y is within 1e-10 of the
/// downstream value (relative to the jump) or `max_len` is covered.
pub fn cshock_profile(right: &State, cs2: f64, c_ad: f64, dx: f64, eps: f64) -> CshockProfile {
    let cf = colliding_flow(right, cs2);
    let inv = Invariants::new(right, cf.s_fast, cs2);
    let down = cf.post_fast;
    let max_len = 2e3 * c_ad.max(1.0) * (right.bx * right.bx + right.by * right.by)
        / right.rho
        / (right.vx - cf.s_fast).abs();
    let n_max = (max_len / dx).ceil() as usize;
    let mut bys = integrate(&inv, c_ad, right.by * (1.0 + eps), dx, n_max, down.by);
    let mut xs: Vec<f64> = (0..bys.len()).map(|k| -(k as f64) * dx).collect();
    xs.reverse();
    bys.reverse();
    // Shift so that B_y crosses the midpoint at x = 0 (linear interpolation; B_y is monotone).
    let mid = 0.5 * (right.by + down.by);
    let i = bys
        .iter()
        .position(|&b| b < mid)
        .expect("profile crosses the midpoint");
    let w = (bys[i - 1] - mid) / (bys[i - 1] - bys[i]);
    let x0 = xs[i - 1] + w * (xs[i] - xs[i - 1]);
    let states: Vec<State> = bys.iter().map(|&b| inv.state(b)).collect();
    CshockProfile {
        x: xs.iter().map(|x| x - x0).collect(),
        rho: states.iter().map(|s| s.rho).collect(),
        vx: states.iter().map(|s| s.vx).collect(),
        vy: states.iter().map(|s| s.vy).collect(),
        by: bys,
        up: *right,
        down,
        inv,
        c_ad,
        s_fast: cf.s_fast,
        s_slow: cf.s_slow,
    }
}

impl CshockProfile {
    /// (ρ, v_x, v_y, B_y) at x (relative to the midpoint) by linear interpolation; the end states
    /// beyond the integrated range.
    pub fn at(&self, x: f64) -> [f64; 4] {
        let n = self.x.len();
        if x <= self.x[0] {
            let d = self.down;
            return [d.rho, d.vx, d.vy, d.by];
        }
        if x >= self.x[n - 1] {
            let u = self.up;
            return [u.rho, u.vx, u.vy, u.by];
        }
        let dx = self.x[1] - self.x[0];
        let i = (((x - self.x[0]) / dx).floor() as usize).min(n - 2);
        let w = (x - self.x[i]) / dx;
        let l = |q: &[f64]| q[i] + w * (q[i + 1] - q[i]);
        [l(&self.rho), l(&self.vx), l(&self.vy), l(&self.by)]
    }

    /// The width over which B_y covers `lo`…`hi` of its jump (e.g. 0.01…0.99): (x_lo, x_hi).
    pub fn extent(&self, lo: f64, hi: f64) -> (f64, f64) {
        let j = self.down.by - self.up.by;
        let frac = |b: f64| (b - self.up.by) / j;
        let x_hi = self
            .x
            .iter()
            .zip(&self.by)
            .rev()
            .find(|(_, &b)| frac(b) >= lo)
            .map(|(x, _)| *x)
            .unwrap_or(0.0);
        let x_lo = self
            .x
            .iter()
            .zip(&self.by)
            .find(|(_, &b)| frac(b) <= hi)
            .map(|(x, _)| *x)
            .unwrap_or(0.0);
        (x_lo, x_hi)
    }
}

/// The profile of Phantom's case 7 (c_s² given; C_AD = 1e5) with RK4 step `dx`.
pub fn case7_profile(cs2: f64, dx: f64) -> CshockProfile {
    cshock_profile(&CSHOCK_RIGHT, cs2, CSHOCK_C_AD, dx, 1e-8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shock_speeds_and_jump_conditions() {
        let cf = colliding_flow(&CSHOCK_RIGHT, CSHOCK_CS2);
        let sw = wall_speed(&CSHOCK_RIGHT, CSHOCK_CS2);
        println!("colliding flow: {cf:#?}\nwall speed {sw:.6}");
        // Fast shock: the invariants of the upstream state in its frame hold downstream.
        let inv = Invariants::new(&CSHOCK_RIGHT, cf.s_fast, CSHOCK_CS2);
        let r = inv.residuals(&cf.post_fast);
        println!("fast-shock residuals (m, Π, Q, E) = {r:?}");
        // The roots are bisected to 1e-15 relative in ρ; the invariants are O(10), so 1e-11
        // absolute leaves four orders for the rounding of Π ≈ 25.
        for x in r {
            assert!(x.abs() < 1e-11, "{r:?}");
        }
        // Slow shock, in its own frame, from the post-fast state to the centre.
        let inv2 = Invariants::new(&cf.post_fast, cf.s_slow, CSHOCK_CS2);
        let r2 = inv2.residuals(&cf.centre);
        println!("slow-shock residuals = {r2:?}");
        for x in r2 {
            assert!(x.abs() < 1e-9, "{r2:?}");
        }
        // The centre is at rest (symmetry), to the bisection tolerance.
        assert!(cf.centre.vx.abs() < 1e-9 && cf.centre.vy.abs() < 1e-9);
        // Evolutionary: fast shock super-fast → sub-fast (super-Alfvénic normal flow on both
        // sides), compressive; slow shock behind it, slower.
        let u1 = CSHOCK_RIGHT.vx - cf.s_fast;
        let u2 = cf.post_fast.vx - cf.s_fast;
        assert!(u1 * u1 * CSHOCK_RIGHT.rho > CSHOCK_RIGHT.bx.powi(2));
        assert!(u2 * u2 * cf.post_fast.rho > cf.post_fast.bx.powi(2));
        assert!(cf.post_fast.rho > 1.0 && cf.post_fast.by > CSHOCK_RIGHT.by);
        assert!(cf.s_slow > 0.0 && cf.s_slow < cf.s_fast);
        // Mac Low et al.'s case: upstream speed 5 in the shock frame (Mach 50, Alfvén Mach 5) to
        // the 2 digits Phantom's 4.45 was given with.
        assert!((u1.abs() - 5.0).abs() < 0.05, "{}", u1.abs());
        // The wall condition is a different, faster shock (it ignores the central slow shock).
        assert!(sw > cf.s_fast + 0.05);
    }

    #[test]
    fn profile_reaches_downstream_and_keeps_invariants() {
        let p = case7_profile(CSHOCK_CS2, 2e2);
        let n = p.x.len();
        let (x1, x99) = p.extent(0.01, 0.99);
        println!(
            "s_fast {:.6} s_slow {:.3e}; downstream ρ {:.5} v_x {:.5} v_y {:.5} B_y {:.5}; \
             profile x ∈ [{:.4e}, {:.4e}], B_y 1 % at x = {x99:.4e}, 99 % at {x1:.4e}",
            p.s_fast,
            p.s_slow,
            p.down.rho,
            p.down.vx,
            p.down.vy,
            p.down.by,
            p.x[0],
            p.x[n - 1]
        );
        // Ends: the downstream end is the fast-shock state to 1e-9 of the jump.
        assert!((p.by[0] - p.down.by).abs() < 1e-9 * (p.down.by - p.up.by));
        assert!((p.rho[0] - p.down.rho).abs() < 1e-8 * p.down.rho);
        // Invariants recomputed from the stored profile: m, Π, Q hold by construction (to
        // rounding; this guards the branch choice of u), and the steady induction equation in its
        // two-fluid form,
        // (v_i × B)_z = E with v_i = v + J×B/(γρ_iρ) and J_z = B_y' by central differences:
        // O(dx²) with dx = 200 (bound below).
        let inv = p.inv;
        let mut worst = [0.0f64; 4];
        for k in 1..n - 1 {
            let st = State {
                rho: p.rho[k],
                vx: p.vx[k],
                vy: p.vy[k],
                bx: p.up.bx,
                by: p.by[k],
            };
            let u = st.vx - inv.s;
            let r = [
                st.rho * u - inv.m,
                st.rho * u * u + inv.cs2 * st.rho + 0.5 * st.by * st.by - inv.pi,
                inv.m * st.vy - st.bx * st.by - inv.q,
            ];
            let jz = (p.by[k + 1] - p.by[k - 1]) / (p.x[k + 1] - p.x[k - 1]);
            let g = p.c_ad / st.rho; // 1/(γ ρ_i ρ)
            let vix = u - g * jz * st.by;
            let viy = st.vy + g * jz * st.bx;
            let ez = vix * st.by - viy * st.bx - inv.e;
            for (w, x) in worst.iter_mut().zip(r.iter().chain([ez].iter())) {
                *w = w.max(x.abs());
            }
        }
        println!(
            "worst invariant residuals (m, Π, Q, E two-fluid) = {worst:?}, E = {:e}",
            inv.e
        );
        for w in &worst[..3] {
            assert!(*w < 1e-12, "{worst:?}");
        }
        // The central difference's truncation dx² B_y‴/6 relative to B_y' is ~ dx²/(6ℓ²) ≈ 1e-6
        // for the profile's shortest scale ℓ ~ 1e5 (measured 1.6e-6 |E|); a wrong factor or sign
        // in η_A would be O(1).
        assert!(worst[3] < 1e-5 * inv.e.abs(), "{worst:?}");
    }

    #[test]
    fn rk4_step_convergence() {
        // B_y at common nodes (multiples of 4e3 from the same start, before the midpoint shift)
        // with RK4 steps dx = 4e3, 2e3, 1e3 (the shock is ~1e6 wide): the change must fall as
        // dx⁴ (ratio 16; asserted ≥ 10) and end far below the SPH errors (≥ 1e-3).
        let cf = colliding_flow(&CSHOCK_RIGHT, CSHOCK_CS2);
        let inv = Invariants::new(&CSHOCK_RIGHT, cf.s_fast, CSHOCK_CS2);
        let by0 = CSHOCK_RIGHT.by * (1.0 + 1e-8);
        let n = 2500; // 1e7 at dx = 4e3
        let run = |k: usize| {
            let dx = 4e3 / k as f64;
            let b = integrate(&inv, CSHOCK_C_AD, by0, dx, n * k, f64::INFINITY);
            (0..=n).map(|i| b[i * k]).collect::<Vec<f64>>()
        };
        let (b1, b2, b4) = (run(1), run(2), run(4));
        let maxd = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        };
        let (d1, d2) = (maxd(&b1, &b2), maxd(&b2, &b4));
        println!(
            "B_y max change dx 4e3→2e3 {d1:.3e}, 2e3→1e3 {d2:.3e} (ratio {:.1}); end B_y {:.8} \
             (downstream {:.8})",
            d1 / d2,
            b4[n],
            cf.post_fast.by
        );
        assert!(d1 / d2 > 10.0, "{d1:e} {d2:e}");
        // Measured 4.2e-5 → 2.8e-6 (ratio 14.8); the scene uses dx = 200, ~1e-9 by dx⁴.
        assert!(d2 < 1e-5, "{d2:e}");
        assert!((b4[n] - cf.post_fast.by).abs() < 1e-6);
    }
}
