//! Reference solutions for shock tubes: a 1D ideal-MHD finite-volume solver (B_x constant),
//! second order in space and time — minmod-limited linear reconstruction of the primitive
//! variables, HLL fluxes (Harten, Lax & van Leer 1983) with Davis wave-speed estimates from the
//! fast magnetosonic speed, Heun (RK2) time stepping — on a fine grid with zero-gradient ends.
//! Checked against the exact Riemann solution of a hydrodynamic tube (Toro 2009 §4.2–4.3) and
//! by self-convergence. Units: μ0 = 1 (magnetic pressure B²/2), as in the SPMHD code.
use crate::error::{invalid, Result};

/// A uniform state: ρ, P, v, B.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    pub rho: f64,
    pub p: f64,
    pub v: [f64; 3],
    pub b: [f64; 3],
}

/// Primitive variables on a grid (cell centres `x`).
#[derive(Clone, Debug)]
pub struct Profile {
    pub x: Vec<f64>,
    pub rho: Vec<f64>,
    pub p: Vec<f64>,
    pub v: Vec<[f64; 3]>,
    pub b: Vec<[f64; 3]>,
}

impl Profile {
    /// Linear interpolation of a field at x (clamped at the ends).
    pub fn at(&self, field: impl Fn(usize) -> f64, x: f64) -> f64 {
        let n = self.x.len();
        let dx = self.x[1] - self.x[0];
        let s = (x - self.x[0]) / dx;
        if s <= 0.0 {
            return field(0);
        }
        let i = (s.floor() as usize).min(n - 2);
        let w = (s - i as f64).min(1.0);
        field(i) * (1.0 - w) + field(i + 1) * w
    }
}

const NV: usize = 7; // ρ, ρv_x, ρv_y, ρv_z, B_y, B_z, E

fn prim_to_cons(w: &[f64; NV], bx: f64, gamma: f64) -> [f64; NV] {
    // w = (ρ, v_x, v_y, v_z, B_y, B_z, P)
    let (rho, vx, vy, vz, by, bz, p) = (w[0], w[1], w[2], w[3], w[4], w[5], w[6]);
    let e = p / (gamma - 1.0)
        + 0.5 * rho * (vx * vx + vy * vy + vz * vz)
        + 0.5 * (bx * bx + by * by + bz * bz);
    [rho, rho * vx, rho * vy, rho * vz, by, bz, e]
}

fn cons_to_prim(u: &[f64; NV], bx: f64, gamma: f64) -> [f64; NV] {
    let rho = u[0];
    let (vx, vy, vz) = (u[1] / rho, u[2] / rho, u[3] / rho);
    let (by, bz) = (u[4], u[5]);
    let p = (gamma - 1.0)
        * (u[6] - 0.5 * rho * (vx * vx + vy * vy + vz * vz) - 0.5 * (bx * bx + by * by + bz * bz));
    [rho, vx, vy, vz, by, bz, p]
}

fn flux(w: &[f64; NV], u: &[f64; NV], bx: f64) -> [f64; NV] {
    let (rho, vx, vy, vz, by, bz, p) = (w[0], w[1], w[2], w[3], w[4], w[5], w[6]);
    let pt = p + 0.5 * (bx * bx + by * by + bz * bz);
    let bv = bx * vx + by * vy + bz * vz;
    [
        rho * vx,
        rho * vx * vx + pt - bx * bx,
        rho * vx * vy - bx * by,
        rho * vx * vz - bx * bz,
        by * vx - bx * vy,
        bz * vx - bx * vz,
        (u[6] + pt) * vx - bx * bv,
    ]
}

/// Fast magnetosonic speed c_f² = ½[a² + b² + √((a² + b²)² − 4 a² b_x²)].
fn fast_speed(w: &[f64; NV], bx: f64, gamma: f64) -> f64 {
    let rho = w[0];
    let a2 = gamma * w[6].max(0.0) / rho;
    let b2 = (bx * bx + w[4] * w[4] + w[5] * w[5]) / rho;
    let bx2 = bx * bx / rho;
    let s = a2 + b2;
    (0.5 * (s + (s * s - 4.0 * a2 * bx2).max(0.0).sqrt())).sqrt()
}

fn minmod(a: f64, b: f64) -> f64 {
    if a * b <= 0.0 {
        0.0
    } else if a.abs() < b.abs() {
        a
    } else {
        b
    }
}

fn rhs(u: &[[f64; NV]], bx: f64, gamma: f64, dx: f64, out: &mut [[f64; NV]]) -> f64 {
    let n = u.len();
    let w: Vec<[f64; NV]> = u.iter().map(|c| cons_to_prim(c, bx, gamma)).collect();
    // limited slopes (zero-gradient ends)
    let mut sl = vec![[0.0; NV]; n];
    for i in 1..n - 1 {
        for k in 0..NV {
            sl[i][k] = minmod(w[i][k] - w[i - 1][k], w[i + 1][k] - w[i][k]);
        }
    }
    let mut smax: f64 = 0.0;
    let mut f = vec![[0.0; NV]; n + 1];
    for i in 0..=n {
        let (l, r) = (i.saturating_sub(1), i.min(n - 1));
        let mut wl = w[l];
        let mut wr = w[r];
        if i > 0 && i < n {
            for k in 0..NV {
                wl[k] += 0.5 * sl[l][k];
                wr[k] -= 0.5 * sl[r][k];
            }
        }
        let ul = prim_to_cons(&wl, bx, gamma);
        let ur = prim_to_cons(&wr, bx, gamma);
        let (cl, cr) = (fast_speed(&wl, bx, gamma), fast_speed(&wr, bx, gamma));
        let sl_ = (wl[1] - cl).min(wr[1] - cr);
        let sr = (wl[1] + cl).max(wr[1] + cr);
        smax = smax.max(sl_.abs()).max(sr.abs());
        let fl = flux(&wl, &ul, bx);
        let fr = flux(&wr, &ur, bx);
        for k in 0..NV {
            f[i][k] = if sl_ >= 0.0 {
                fl[k]
            } else if sr <= 0.0 {
                fr[k]
            } else {
                (sr * fl[k] - sl_ * fr[k] + sl_ * sr * (ur[k] - ul[k])) / (sr - sl_)
            };
        }
    }
    for i in 0..n {
        for k in 0..NV {
            out[i][k] = -(f[i + 1][k] - f[i][k]) / dx;
        }
    }
    smax
}

/// Solve the Riemann problem (left | right at x0) on [xmin, xmax] with `n` cells up to time t.
/// B_x must be the same on both sides.
#[allow(clippy::too_many_arguments)]
pub fn solve(
    left: State,
    right: State,
    x0: f64,
    xmin: f64,
    xmax: f64,
    n: usize,
    gamma: f64,
    t: f64,
) -> Result<Profile> {
    if (left.b[0] - right.b[0]).abs() > 0.0 {
        return Err(invalid(
            "shock tube B_x",
            format!("{} | {}", left.b[0], right.b[0]),
            "must be equal",
        ));
    }
    if n < 16 {
        return Err(invalid("reference cells", n, "must be ≥ 16"));
    }
    let bx = left.b[0];
    let dx = (xmax - xmin) / n as f64;
    let x: Vec<f64> = (0..n).map(|i| xmin + (i as f64 + 0.5) * dx).collect();
    let mut u: Vec<[f64; NV]> = x
        .iter()
        .map(|&xi| {
            let s = if xi < x0 { left } else { right };
            prim_to_cons(
                &[s.rho, s.v[0], s.v[1], s.v[2], s.b[1], s.b[2], s.p],
                bx,
                gamma,
            )
        })
        .collect();
    let mut k1 = vec![[0.0; NV]; n];
    let mut k2 = vec![[0.0; NV]; n];
    let mut time = 0.0;
    let cfl = 0.4;
    while time < t {
        let smax = rhs(&u, bx, gamma, dx, &mut k1);
        let mut dt = cfl * dx / smax;
        if time + dt > t {
            dt = t - time;
        }
        let u1: Vec<[f64; NV]> = u
            .iter()
            .zip(&k1)
            .map(|(a, d)| {
                let mut o = *a;
                for k in 0..NV {
                    o[k] += dt * d[k];
                }
                o
            })
            .collect();
        rhs(&u1, bx, gamma, dx, &mut k2);
        for i in 0..n {
            for k in 0..NV {
                u[i][k] += 0.5 * dt * (k1[i][k] + k2[i][k]);
            }
        }
        time += dt;
    }
    let w: Vec<[f64; NV]> = u.iter().map(|c| cons_to_prim(c, bx, gamma)).collect();
    Ok(Profile {
        x,
        rho: w.iter().map(|w| w[0]).collect(),
        p: w.iter().map(|w| w[6]).collect(),
        v: w.iter().map(|w| [w[1], w[2], w[3]]).collect(),
        b: w.iter().map(|w| [bx, w[4], w[5]]).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact solution of the hydrodynamic Riemann problem (Toro 2009 §4.2–4.3): density at ξ = x/t.
    fn exact_hydro(l: (f64, f64, f64), r: (f64, f64, f64), g: f64, xi: f64) -> f64 {
        let (dl, ul, pl) = l;
        let (dr, ur, pr) = r;
        let (cl, cr) = ((g * pl / dl).sqrt(), (g * pr / dr).sqrt());
        let fk = |p: f64, d: f64, pk: f64, ck: f64| -> (f64, f64) {
            if p > pk {
                let a = 2.0 / ((g + 1.0) * d);
                let b = (g - 1.0) / (g + 1.0) * pk;
                let q = (a / (p + b)).sqrt();
                ((p - pk) * q, q * (1.0 - 0.5 * (p - pk) / (p + b)))
            } else {
                let e = (g - 1.0) / (2.0 * g);
                (
                    2.0 * ck / (g - 1.0) * ((p / pk).powf(e) - 1.0),
                    (p / pk).powf(-(g + 1.0) / (2.0 * g)) / (d * ck),
                )
            }
        };
        let mut p = 0.5 * (pl + pr);
        for _ in 0..100 {
            let (f1, d1) = fk(p, dl, pl, cl);
            let (f2, d2) = fk(p, dr, pr, cr);
            let dp = (f1 + f2 + ur - ul) / (d1 + d2);
            p = (p - dp).max(1e-12);
            if dp.abs() < 1e-14 * p {
                break;
            }
        }
        let u = 0.5 * (ul + ur) + 0.5 * (fk(p, dr, pr, cr).0 - fk(p, dl, pl, cl).0);
        let gm = (g - 1.0) / (g + 1.0);
        if xi < u {
            if p > pl {
                let s = ul - cl * ((g + 1.0) / (2.0 * g) * p / pl + (g - 1.0) / (2.0 * g)).sqrt();
                if xi < s {
                    dl
                } else {
                    dl * (p / pl + gm) / (gm * p / pl + 1.0)
                }
            } else {
                let cs = cl * (p / pl).powf((g - 1.0) / (2.0 * g));
                if xi < ul - cl {
                    dl
                } else if xi > u - cs {
                    dl * (p / pl).powf(1.0 / g)
                } else {
                    dl * (2.0 / (g + 1.0) + gm / cl * (ul - xi)).powf(2.0 / (g - 1.0))
                }
            }
        } else if p > pr {
            let s = ur + cr * ((g + 1.0) / (2.0 * g) * p / pr + (g - 1.0) / (2.0 * g)).sqrt();
            if xi > s {
                dr
            } else {
                dr * (p / pr + gm) / (gm * p / pr + 1.0)
            }
        } else {
            let cs = cr * (p / pr).powf((g - 1.0) / (2.0 * g));
            if xi > ur + cr {
                dr
            } else if xi < u + cs {
                dr * (p / pr).powf(1.0 / g)
            } else {
                dr * (2.0 / (g + 1.0) - gm / cr * (ur - xi)).powf(2.0 / (g - 1.0))
            }
        }
    }

    #[test]
    fn reference_solver_matches_the_exact_sod_tube() {
        // Sod (1978) with B = 0, γ = 1.4, t = 0.2: L1(ρ) against the exact solution at 1 000 and
        // 4 000 cells; tolerance 1e-3 at 4 000 (measured 4.0e-4 when written), order ≥ 0.6
        // (discontinuities limit the order to ~1 for contacts).
        let l = State {
            rho: 1.0,
            p: 1.0,
            v: [0.0; 3],
            b: [0.0; 3],
        };
        let r = State {
            rho: 0.125,
            p: 0.1,
            v: [0.0; 3],
            b: [0.0; 3],
        };
        let l1 = |n: usize| {
            let prof = solve(l, r, 0.0, -0.5, 0.5, n, 1.4, 0.2).unwrap();
            prof.x
                .iter()
                .zip(&prof.rho)
                .map(|(&x, &d)| {
                    (d - exact_hydro((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), 1.4, x / 0.2)).abs()
                })
                .sum::<f64>()
                / n as f64
        };
        let (e1, e2) = (l1(1000), l1(4000));
        let order = (e1 / e2).log(4.0);
        eprintln!("reference solver, Sod: L1(rho) = {e1:.3e} (1000 cells), {e2:.3e} (4000), order {order:.2}");
        assert!(e2 < 1e-3 && order > 0.6);
    }

    #[test]
    fn reference_solver_brio_wu_self_convergence_and_conservation() {
        let (l, r) = crate::setups::shock_tube::brio_wu_states();
        // The shock-tube errors use 2 000 cells; their difference from 4 000 cells bounds the
        // reference's own error (tolerance 2e-3, measured 9.4e-4 when written).
        let a = solve(l, r, 0.0, -0.5, 0.5, 2000, 2.0, 0.1).unwrap();
        let b = solve(l, r, 0.0, -0.5, 0.5, 4000, 2.0, 0.1).unwrap();
        let d: f64 =
            a.x.iter()
                .zip(&a.rho)
                .map(|(&x, &rho)| (rho - b.at(|i| b.rho[i], x)).abs())
                .sum::<f64>()
                / 2000.0;
        let mass_a: f64 = a.rho.iter().sum::<f64>() / 2000.0;
        let mass0 = 0.5 * (1.0 + 0.125);
        eprintln!("reference Brio–Wu: L1(rho, 2000 vs 4000 cells) = {d:.3e} (tol 2e-3); mass {mass_a:.15} (exact {mass0}, tol 1e-12)");
        assert!(d < 2e-3);
        assert!((mass_a - mass0).abs() < 1e-12);
    }
}
