//! Derivatives against analytic fields (spec §9.2, after Phantom's `test_derivs`): smooth periodic
//! fields on a cubic lattice in the unit periodic box, ρ = 1, cubic kernel. Each check prints its
//! error e = max_a |numerical − exact| / max_a |exact| at two resolutions (n = 16³, 32³) and its
//! convergence order log2(e16/e32); tolerances are stated per check (the SPH gradient errors are
//! O((kh)²), kh = 2π·1.2/n).
// Component and particle loops read like the equations (as in the crate).
#![allow(clippy::needless_range_loop)]
use spmhd::config::TimestepParams;
use spmhd::config::{Cleaning, Mhd, Physics, Resistivity, Viscosity};
use spmhd::evaluate::derivs;
use spmhd::kernel::{mean_q, CubicM4};
use spmhd::mhd::resistivity::tp13_alpha;
use spmhd::neighbours::Domain;
use spmhd::setups::lattice::{lattice, Lattice};
use spmhd::sph::eos::Eos;
use spmhd::state::Particles;
use spmhd::vec3::*;
use std::f64::consts::PI;

const K: f64 = 2.0 * PI;

/// F_i(x) = c_i + Σ_j A_ij sin(k x_j + φ_ij): smooth, periodic, with non-zero divergence and curl.
struct Field {
    c: Vec3,
    a: [[f64; 3]; 3],
    ph: [[f64; 3]; 3],
}

impl Field {
    fn value(&self, x: Vec3) -> Vec3 {
        let mut f = self.c;
        for i in 0..3 {
            for j in 0..3 {
                f[i] += self.a[i][j] * (K * x[j] + self.ph[i][j]).sin();
            }
        }
        f
    }
    /// ∂_j F_i
    fn grad(&self, x: Vec3) -> [[f64; 3]; 3] {
        let mut g = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                g[i][j] = self.a[i][j] * K * (K * x[j] + self.ph[i][j]).cos();
            }
        }
        g
    }
    fn div(&self, x: Vec3) -> f64 {
        let g = self.grad(x);
        g[0][0] + g[1][1] + g[2][2]
    }
    fn curl(&self, x: Vec3) -> Vec3 {
        let g = self.grad(x);
        [g[2][1] - g[1][2], g[0][2] - g[2][0], g[1][0] - g[0][1]]
    }
}

fn bfield() -> Field {
    Field {
        c: [0.2, 0.3, 0.5],
        a: [[0.1, 0.05, 0.02], [0.03, 0.1, 0.04], [0.06, 0.02, 0.1]],
        ph: [[0.1, 0.7, 1.3], [0.4, 0.2, 2.1], [1.1, 0.5, 0.3]],
    }
}

fn vfield() -> Field {
    Field {
        c: [0.0; 3],
        a: [[0.1, 0.2, 0.05], [0.15, 0.1, 0.07], [0.08, 0.12, 0.1]],
        ph: [[0.3, 1.7, 0.2], [2.4, 0.9, 1.5], [0.6, 1.2, 2.8]],
    }
}

fn physics(mhd: Option<Mhd>, eos: Eos) -> Physics {
    Physics {
        kernel: spmhd::kernel::KernelKind::Cubic,
        hfact: None,
        tol_h: 1e-5,
        eos,
        viscosity: Viscosity::None,
        conductivity: None,
        mhd,
        gravity: None,
        neighbours: Default::default(),
    }
}

fn ideal(resistivity: Resistivity, cleaning: Option<Cleaning>, borve: bool) -> Option<Mhd> {
    Some(Mhd {
        resistivity,
        cleaning,
        borve,
        ..Mhd::default()
    })
}

fn setup(
    n: usize,
    ph: &Physics,
    b: Option<&Field>,
    v: Option<&Field>,
    psi: Option<&Field>,
) -> (Particles, Domain) {
    let dom = Domain::periodic_box([0.0; 3], [1.0; 3]);
    let x = lattice(Lattice::Cubic, &dom, n).unwrap();
    let np = x.len();
    let mut p = Particles::new(np, ph);
    let dx = 1.0 / n as f64;
    for i in 0..np {
        p.x[i] = x[i];
        p.m[i] = 1.0 / np as f64;
        p.h[i] = ph.hfact() * dx;
        if let Some(v) = v {
            p.v[i] = v.value(x[i]);
        }
    }
    if let Some(b) = b {
        p.set_b(ph.hfact(), |x| b.value(x));
    }
    if let (Some(psi), Some(m)) = (psi, p.mhd.as_mut()) {
        if let Some(c) = m.cleaning.as_mut() {
            for i in 0..np {
                c.psi[i] = psi.value(x[i])[0];
            }
        }
    }
    derivs(&mut p, &dom, ph, &TimestepParams::default()).unwrap();
    (p, dom)
}

/// e = max |num − exact| / max |exact| over particles and components.
fn rel_err(num: &[Vec3], exact: &[Vec3]) -> f64 {
    let mut e: f64 = 0.0;
    let mut s: f64 = 0.0;
    for (a, b) in num.iter().zip(exact) {
        for d in 0..3 {
            e = e.max((a[d] - b[d]).abs());
            s = s.max(b[d].abs());
        }
    }
    e / s
}

/// Run `check` at n = 16 and 32, print, and assert e32 ≤ tol and order ≥ min_order.
fn converge(name: &str, tol: f64, min_order: f64, check: impl Fn(usize) -> f64) {
    let e16 = check(16);
    let e32 = check(32);
    let order = (e16 / e32).log2();
    eprintln!("{name}: e(16³) = {e16:.3e}, e(32³) = {e32:.3e} (tol {tol:.1e}), order {order:.2} (min {min_order})");
    assert!(e32 <= tol, "{name}: error {e32:e} > {tol:e}");
    assert!(order >= min_order, "{name}: order {order}");
}

#[test]
fn smoothing_length_on_a_lattice() {
    let ph = physics(None, Eos::Isothermal { cs: 1.0 });
    let (p, _) = setup(24, &ph, None, None, None);
    let h0 = 1.2 / 24.0;
    let e = p.h.iter().map(|h| (h / h0 - 1.0).abs()).fold(0.0, f64::max);
    let eo = p
        .omega
        .iter()
        .map(|o| (o - p.omega[0]).abs())
        .fold(0.0, f64::max);
    eprintln!("h on a 24³ cubic lattice: max |h/(h_fact dx) − 1| = {e:.3e} (tol 3e-4, Phantom's); Ω = {} (spread {eo:.1e})", p.omega[0]);
    assert!(e < 3e-4);
    assert!(eo < 1e-10);
}

#[test]
fn div_and_curl_of_b_and_v() {
    let ph = physics(
        ideal(Resistivity::None, None, true),
        Eos::Isothermal { cs: 1.0 },
    );
    let (b, v) = (bfield(), vfield());
    let run = |n| setup(n, &ph, Some(&b), Some(&v), None).0;
    let p16 = run(16);
    let p32 = run(32);
    let get = |p: &Particles, what: usize| -> f64 {
        let m = p.mhd.as_ref().unwrap();
        match what {
            0 => rel_err(
                &m.divb.iter().map(|d| [*d, 0.0, 0.0]).collect::<Vec<_>>(),
                &p.x.iter()
                    .map(|x| [b.div(*x), 0.0, 0.0])
                    .collect::<Vec<_>>(),
            ),
            1 => rel_err(
                &m.curlb,
                &p.x.iter().map(|x| b.curl(*x)).collect::<Vec<_>>(),
            ),
            2 => rel_err(
                &p.divv.iter().map(|d| [*d, 0.0, 0.0]).collect::<Vec<_>>(),
                &p.x.iter()
                    .map(|x| [v.div(*x), 0.0, 0.0])
                    .collect::<Vec<_>>(),
            ),
            _ => rel_err(
                &p.curlv,
                &p.x.iter().map(|x| v.curl(*x)).collect::<Vec<_>>(),
            ),
        }
    };
    for (k, name, tol) in [
        (0, "difference div B", 3e-2),
        (1, "J = curl B", 3e-2),
        (2, "div v", 3e-2),
        (3, "curl v", 3e-2),
    ] {
        let (e16, e32) = (get(&p16, k), get(&p32, k));
        let order = (e16 / e32).log2();
        eprintln!("{name}: e(16³) = {e16:.3e}, e(32³) = {e32:.3e} (tol {tol:.0e}), order {order:.2} (min 1.8)");
        assert!(e32 < tol && order > 1.8, "{name}");
    }
}

#[test]
fn ideal_induction_term() {
    // v = 0 resistivity off, no cleaning: d(B/ρ)/dt = (B·∇)v / ρ at uniform ρ = 1.
    let ph = physics(
        ideal(Resistivity::None, None, true),
        Eos::Isothermal { cs: 1.0 },
    );
    let (b, v) = (bfield(), vfield());
    converge("d(B/rho)/dt ideal", 3e-2, 1.8, |n| {
        let (p, _) = setup(n, &ph, Some(&b), Some(&v), None);
        let exact: Vec<Vec3> =
            p.x.iter()
                .map(|x| {
                    let g = v.grad(*x);
                    let bb = b.value(*x);
                    let mut e = [0.0; 3];
                    for i in 0..3 {
                        for j in 0..3 {
                            e[i] += bb[j] * g[i][j];
                        }
                    }
                    e
                })
                .collect();
        rel_err(&p.mhd.as_ref().unwrap().db_rho_dt, &exact)
    });
}

fn lorentz(b: &Field, x: Vec3) -> (Vec3, Vec3) {
    // (J × B) = (B·∇)B − ∇(B²/2), and B (∇·B)
    let bb = b.value(x);
    let j = b.curl(x);
    (cross(j, bb), scale(bb, b.div(x)))
}

#[test]
fn mhd_force_with_and_without_borve() {
    // P = 0 (u = 0): dv/dt = [(B·∇)B − ∇(B²/2) + B(∇·B)]/ρ − f B (∇·B)_sym/ρ, f = 1 for β = 0.
    let eos = Eos::Adiabatic { gamma: 5.0 / 3.0 };
    let b = bfield();
    for borve in [true, false] {
        let ph = physics(ideal(Resistivity::None, None, borve), eos.clone());
        converge(&format!("MHD force (Borve {borve})"), 3e-2, 1.8, |n| {
            let (p, _) = setup(n, &ph, Some(&b), None, None);
            let exact: Vec<Vec3> =
                p.x.iter()
                    .map(|x| {
                        let (jxb, bdivb) = lorentz(&b, *x);
                        if borve {
                            jxb
                        } else {
                            add(jxb, bdivb)
                        }
                    })
                    .collect();
            rel_err(&p.a, &exact)
        });
    }
    // The Børve term alone is −B (∇·B)_sym/ρ: recover the symmetric ∇·B from the difference.
    converge("symmetric div B (from the Borve term)", 3e-2, 1.8, |n| {
        let ph1 = physics(ideal(Resistivity::None, None, true), eos.clone());
        let ph0 = physics(ideal(Resistivity::None, None, false), eos.clone());
        let (p1, _) = setup(n, &ph1, Some(&b), None, None);
        let (p0, _) = setup(n, &ph0, Some(&b), None, None);
        let m = p1.mhd.as_ref().unwrap();
        let num: Vec<Vec3> = (0..p1.len())
            .map(|i| {
                let bb = m.b[i];
                [
                    -dot(sub(p1.a[i], p0.a[i]), bb) * p1.rho[i] / norm2(bb),
                    0.0,
                    0.0,
                ]
            })
            .collect();
        let exact: Vec<Vec3> = p1.x.iter().map(|x| [b.div(*x), 0.0, 0.0]).collect();
        rel_err(&num, &exact)
    });
}

#[test]
fn price2018_resistivity_vanishes_without_motion() {
    // v = 0: v_sig = |v_ab × r̂| = 0, so d(B/ρ)/dt and the heating are exactly zero (tol 0).
    let ph = physics(
        ideal(Resistivity::Price2018 { alpha_b: 1.0 }, None, true),
        Eos::Adiabatic { gamma: 5.0 / 3.0 },
    );
    let (p, _) = setup(16, &ph, Some(&bfield()), None, None);
    let m = p.mhd.as_ref().unwrap();
    let maxdb = m
        .db_rho_dt
        .iter()
        .map(|d| norm2(*d))
        .fold(0.0, f64::max)
        .sqrt();
    let maxdu = p
        .thermal
        .as_ref()
        .unwrap()
        .dudt
        .iter()
        .map(|d| d.abs())
        .fold(0.0, f64::max);
    eprintln!("Price 2018 resistivity at v = 0: max |d(B/rho)/dt| = {maxdb:e}, max |du/dt| = {maxdu:e} (tol 0)");
    assert_eq!(maxdb, 0.0);
    assert_eq!(maxdu, 0.0);
}

#[test]
fn resistive_heating_balances_magnetic_energy_loss() {
    // Resistive part = (with variant) − (without): Σ m [Δdu + ρ (B/ρ)·Δd(B/ρ)] = 0, measured
    // relative to Σ m |Δdu|; tolerance 1e-10 (round-off).
    let eos = Eos::Adiabatic { gamma: 5.0 / 3.0 };
    let (b, v) = (bfield(), vfield());
    let ph0 = physics(ideal(Resistivity::None, None, true), eos.clone());
    let (p0, _) = setup(16, &ph0, Some(&b), Some(&v), None);
    for res in [
        Resistivity::Price2018 { alpha_b: 1.0 },
        Resistivity::TriccoPrice2013 { alpha_max: 1.0 },
        Resistivity::TriccoPrice2013Averaged { alpha_max: 1.0 },
    ] {
        let ph = physics(ideal(res.clone(), None, true), eos.clone());
        let (p, _) = setup(16, &ph, Some(&b), Some(&v), None);
        let (m, m0) = (p.mhd.as_ref().unwrap(), p0.mhd.as_ref().unwrap());
        let (t, t0) = (p.thermal.as_ref().unwrap(), p0.thermal.as_ref().unwrap());
        let mut bal = 0.0;
        let mut scale_ = 0.0;
        for i in 0..p.len() {
            let ddu = t.dudt[i] - t0.dudt[i];
            let ddb = sub(m.db_rho_dt[i], m0.db_rho_dt[i]);
            bal += p.m[i] * (ddu + p.rho[i] * dot(m.b_rho[i], ddb));
            scale_ += p.m[i] * ddu.abs();
        }
        eprintln!(
            "{res:?}: energy balance {:.3e} of heating {scale_:.3e} (tol 1e-10 relative)",
            bal / scale_
        );
        assert!(scale_ > 0.0 && (bal / scale_).abs() < 1e-10);
    }
}

#[test]
fn tricco_price_resistivity_is_a_diffusion_with_the_predicted_coefficient() {
    // B = A(0, sin kx, cos kx): |B| = A and |∇B| = A k everywhere, so α = h k, v_sig = √(c_s² + A²)
    // are uniform and both Tricco–Price variants reduce to dB/dt = η ∇²B = −η k² B with
    // η = (2/3)⟨q⟩ α v_sig h (see resistivity.rs). Ratio numerical/predicted per particle.
    let amp = 0.1;
    let field = Field {
        c: [0.0; 3],
        a: [[0.0; 3], [amp, 0.0, 0.0], [amp, 0.0, 0.0]],
        ph: [[0.0; 3], [0.0; 3], [PI / 2.0, 0.0, 0.0]],
    };
    let mq = mean_q::<CubicM4>();
    for res in [
        Resistivity::TriccoPrice2013 { alpha_max: 1.0 },
        Resistivity::TriccoPrice2013Averaged { alpha_max: 1.0 },
    ] {
        let ph = physics(ideal(res.clone(), None, false), Eos::Isothermal { cs: 1.0 });
        let worst = |n: usize| {
            let (p, _) = setup(n, &ph, Some(&field), None, None);
            let m = p.mhd.as_ref().unwrap();
            let mut w: f64 = 0.0;
            for i in 0..p.len() {
                let b2 = norm2(m.b[i]);
                let alpha = tp13_alpha(p.h[i], m.gradb[i], b2, 1.0);
                let vs = (p.cs[i] * p.cs[i] + b2 / p.rho[i]).sqrt();
                let eta = 2.0 / 3.0 * mq * alpha * vs * p.h[i];
                let pred = -eta * K * K * b2 / p.rho[i];
                let num = dot(m.db_rho_dt[i], m.b[i]);
                w = w.max((num / pred - 1.0).abs());
            }
            w
        };
        let (e16, e32) = (worst(16), worst(32));
        eprintln!("{res:?}: max |dB/dt / (−η k² B) − 1| = {e16:.3e} (16³), {e32:.3e} (32³), tol 2e-2 at 32³; <q> = {mq:.6}");
        assert!(e32 < 2e-2 && e32 < e16);
    }
}

#[test]
fn cleaning_gradient_and_psi_evolution() {
    // (1) Uniform B, v = 0, ψ̃ analytic: d(B/ρ)/dt = −c_h ∇ψ̃/ρ (c_h uniform), Price resistivity
    // vanishes at v = 0; dψ̃/dt = −ψ̃ σ c_h/h (∇·B = 0 exactly here).
    let cs = 1.0;
    let unif = Field {
        c: [0.2, 0.3, 0.5],
        a: [[0.0; 3]; 3],
        ph: [[0.0; 3]; 3],
    };
    let psi = Field {
        c: [0.05, 0.0, 0.0],
        a: [[0.1, 0.07, 0.04], [0.0; 3], [0.0; 3]],
        ph: [[0.3, 1.1, 2.0], [0.0; 3], [0.0; 3]],
    };
    let sigma = 0.8;
    let cl = Some(Cleaning {
        overcleanfac: 1.0,
        psidecayfac: sigma,
    });
    let ph = physics(
        ideal(Resistivity::Price2018 { alpha_b: 1.0 }, cl.clone(), true),
        Eos::Isothermal { cs },
    );
    // c_h from the particles' B = ρ (B/ρ): ρ after the h iteration differs from 1 by ~1e-3.
    let ch_of =
        |p: &Particles, i: usize| (cs * cs + norm2(p.mhd.as_ref().unwrap().b[i]) / p.rho[i]).sqrt();
    converge("cleaning grad psi", 3e-2, 1.8, |n| {
        let (p, _) = setup(n, &ph, Some(&unif), None, Some(&psi));
        let exact: Vec<Vec3> = (0..p.len())
            .map(|i| scale(psi.grad(p.x[i])[0], -ch_of(&p, i) / p.rho[i]))
            .collect();
        rel_err(&p.mhd.as_ref().unwrap().db_rho_dt, &exact)
    });
    let (p, _) = setup(16, &ph, Some(&unif), None, Some(&psi));
    let c = p.mhd.as_ref().unwrap().cleaning.as_ref().unwrap();
    let e = (0..p.len())
        .map(|i| (c.dpsidt[i] + c.psi[i] * sigma * ch_of(&p, i) / p.h[i]).abs())
        .fold(0.0, f64::max);
    eprintln!("dpsi/dt decay term: max error {e:.2e} (tol 1e-12; div B = 0 to round-off)");
    assert!(e < 1e-12);
    // (2) ψ̃ = 0, B with ∇·B ≠ 0: dψ̃/dt = −c_h(x) (∇·B)(x).
    let b = bfield();
    converge("dpsi/dt = -c_h div B", 3e-2, 1.8, |n| {
        let (p, _) = setup(n, &ph, Some(&b), None, None);
        let c = p.mhd.as_ref().unwrap().cleaning.as_ref().unwrap();
        let num: Vec<Vec3> = c.dpsidt.iter().map(|d| [*d, 0.0, 0.0]).collect();
        let exact: Vec<Vec3> =
            p.x.iter()
                .map(|x| [-(cs * cs + norm2(b.value(*x))).sqrt() * b.div(*x), 0.0, 0.0])
                .collect();
        rel_err(&num, &exact)
    });
}

#[test]
fn viscosity_and_conductivity_conserve_energy_and_conduct_downhill() {
    // Dissipative parts = (with) − (without): Σ m (v·Δa + Δdu) = 0 for viscosity (constant α = 1)
    // and Σ m Δdu = 0 for conductivity, relative to Σ m |Δdu|, tolerance 1e-10 (round-off).
    // Conductivity must cool where u is hottest (negative Δdu at the particle with max u).
    let eos = Eos::Adiabatic { gamma: 5.0 / 3.0 };
    let v = vfield();
    let ufield = Field {
        c: [1.0, 0.0, 0.0],
        a: [[0.3, 0.2, 0.1], [0.0; 3], [0.0; 3]],
        ph: [[0.2, 0.9, 1.4], [0.0; 3], [0.0; 3]],
    };
    let run = |visc: Viscosity, cond: Option<f64>| {
        let mut ph = physics(None, eos.clone());
        ph.viscosity = visc;
        ph.conductivity = cond;
        let dom = Domain::periodic_box([0.0; 3], [1.0; 3]);
        let x = lattice(Lattice::Cubic, &dom, 16).unwrap();
        let mut p = Particles::new(x.len(), &ph);
        for i in 0..x.len() {
            p.x[i] = x[i];
            p.m[i] = 1.0 / x.len() as f64;
            p.h[i] = 1.2 / 16.0;
            p.v[i] = v.value(x[i]);
            p.thermal.as_mut().unwrap().u[i] = ufield.value(x[i])[0];
        }
        derivs(&mut p, &dom, &ph, &TimestepParams::default()).unwrap();
        p
    };
    let p0 = run(Viscosity::None, None);
    let pv = run(
        Viscosity::Constant {
            alpha: 1.0,
            beta: 2.0,
        },
        None,
    );
    let pc = run(Viscosity::None, Some(1.0));
    let (t0, tv, tc) = (
        p0.thermal.as_ref().unwrap(),
        pv.thermal.as_ref().unwrap(),
        pc.thermal.as_ref().unwrap(),
    );
    let (mut ev, mut sv, mut ec, mut sc) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..p0.len() {
        let du = tv.dudt[i] - t0.dudt[i];
        ev += p0.m[i] * (dot(p0.v[i], sub(pv.a[i], p0.a[i])) + du);
        sv += p0.m[i] * du.abs();
        let duc = tc.dudt[i] - t0.dudt[i];
        ec += p0.m[i] * duc;
        sc += p0.m[i] * duc.abs();
    }
    eprintln!("viscosity: energy balance {:.2e} of heating {sv:.3e}; conductivity: {:.2e} of {sc:.3e} (tol 1e-10)", ev / sv, ec / sc);
    assert!(sv > 0.0 && (ev / sv).abs() < 1e-10);
    assert!(sc > 0.0 && (ec / sc).abs() < 1e-10);
    let hot = (0..p0.len())
        .max_by(|&a, &b| t0.u[a].total_cmp(&t0.u[b]))
        .unwrap();
    assert!(
        tc.dudt[hot] - t0.dudt[hot] < 0.0,
        "conductivity heats the hottest particle"
    );
}

#[test]
fn courant_step_of_a_static_lattice() {
    // v = 0, uniform B and c_s: v_sig = v_w = √(c_s² + B²/ρ) for every pair, so
    // dt_C = 0.3 h/v_w exactly (tolerance 1e-12 relative); no force, so dt_f = ∞.
    let cs = 0.7;
    let unif = Field {
        c: [0.3, 0.4, 0.0],
        a: [[0.0; 3]; 3],
        ph: [[0.0; 3]; 3],
    };
    let ph = physics(
        ideal(Resistivity::Price2018 { alpha_b: 1.0 }, None, true),
        Eos::Isothermal { cs },
    );
    let dom = Domain::periodic_box([0.0; 3], [1.0; 3]);
    let x = lattice(Lattice::Cubic, &dom, 12).unwrap();
    let mut p = Particles::new(x.len(), &ph);
    for i in 0..x.len() {
        p.x[i] = x[i];
        p.m[i] = 1.0 / x.len() as f64;
        p.h[i] = 1.2 / 12.0;
    }
    p.set_b(ph.hfact(), |x| unif.value(x));
    let info = derivs(&mut p, &dom, &ph, &TimestepParams::default()).unwrap();
    let b2 = norm2(p.mhd.as_ref().unwrap().b[0]);
    let expect = (0..p.len())
        .map(|i| 0.3 * p.h[i] / (cs * cs + b2 / p.rho[i]).sqrt())
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "static lattice: dt_C = {:.15e}, expected {expect:.15e}; dt_f = {}",
        info.dt.courant, info.dt.force
    );
    assert!((info.dt.courant / expect - 1.0).abs() < 1e-12);
    // Round-off forces on a perfect lattice are ≤ 1e-12 of B²/(ρ h); dt_f is then huge.
    let amax = p.a.iter().map(|a| norm2(*a).sqrt()).fold(0.0, f64::max);
    eprintln!(
        "static lattice: max |a| = {amax:.2e} (tol 1e-12 × B²/(ρh) = {:.2e})",
        1e-12 * b2 / p.h[0]
    );
    assert!(amax < 1e-12 * b2 / p.h[0]);
}

#[test]
fn cullen_dehnen_source_d_divv_dt() {
    // d(∇·v)/dt = ∇·a − Σ_ij ∂_i v^j ∂_j v^i (Cullen & Dehnen 2010 eq. 10) from the stored
    // accelerations (set to an analytic field before the density loop) and the velocity field.
    let (v, a) = (vfield(), bfield());
    let mut ph = physics(None, Eos::Isothermal { cs: 1.0 });
    ph.viscosity = Viscosity::default();
    converge("d(div v)/dt (Cullen-Dehnen source)", 3e-2, 1.8, |n| {
        let dom = Domain::periodic_box([0.0; 3], [1.0; 3]);
        let x = lattice(Lattice::Cubic, &dom, n).unwrap();
        let mut p = Particles::new(x.len(), &ph);
        for i in 0..x.len() {
            p.x[i] = x[i];
            p.m[i] = 1.0 / x.len() as f64;
            p.h[i] = 1.2 / n as f64;
            p.v[i] = v.value(x[i]);
            p.a[i] = a.value(x[i]);
        }
        derivs(&mut p, &dom, &ph, &TimestepParams::default()).unwrap();
        let num: Vec<Vec3> = p.ddivvdt.iter().map(|d| [*d, 0.0, 0.0]).collect();
        let exact: Vec<Vec3> = x
            .iter()
            .map(|&xi| {
                let g = v.grad(xi);
                let mut tr = 0.0;
                for i in 0..3 {
                    for j in 0..3 {
                        tr += g[i][j] * g[j][i];
                    }
                }
                [a.div(xi) - tr, 0.0, 0.0]
            })
            .collect();
        rel_err(&num, &exact)
    });
}
