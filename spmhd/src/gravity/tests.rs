//! Tests of tree gravity against direct summation, analytic fields and the PM07 Lagrangian.
use super::*;
use crate::kernel::CubicM4;
use crate::neighbours::tree::Tree;
use crate::vec3;
use std::f64::consts::PI;

use super::problems::{sphere, uniform};

fn open() -> Domain {
    Domain {
        lo: [-1.0; 3],
        hi: [1.0; 3],
        periodic: [false; 3],
    }
}

fn errors(a: &[Vec3], aref: &[Vec3]) -> (f64, f64, f64) {
    super::problems::relative_errors(a, aref)
}

fn net(m: &[f64], a: &[Vec3]) -> (f64, f64) {
    let mut s = [0.0; 3];
    let mut mag = 0.0;
    for (m, a) in m.iter().zip(a) {
        vec3::axpy(&mut s, *m, *a);
        mag += m * vec3::norm2(*a).sqrt();
    }
    (vec3::norm2(s).sqrt(), mag)
}

fn tree_against_direct(condensed: bool) {
    let n = 12_000;
    let (x, m, h) = sphere(n, condensed, 17);
    let d = open();
    let all: Vec<usize> = (0..n).collect();
    let g0 = Gravity::new(GravityParams::default()).unwrap();
    let direct = g0.direct(&x, &m, &h, &d, None, &all).unwrap();
    let (dnet, dmag) = net(&m, &direct.accel);
    eprintln!(
        "condensed {condensed}: direct |Σ m a|/Σ m|a| = {:.2e} (pairwise antisymmetric: tol 1e-13)",
        dnet / dmag
    );
    assert!(dnet / dmag < 1e-13);
    let tree = Tree::build(&x, &m, &h, &d).unwrap();
    for theta in [0.3, 0.5, 0.7] {
        let g = Gravity::new(GravityParams {
            theta,
            ..Default::default()
        })
        .unwrap();
        let f = g.accelerations(&tree, None, &all).unwrap();
        let (rms, p99, max) = errors(&f.accel, &direct.accel);
        let (tnet, _) = net(&m, &f.accel);
        let epot_t = f.potential_energy(&m);
        let epot_d = direct.potential_energy(&m);
        let de = (epot_t / epot_d - 1.0).abs();
        // Bounds. Each accepted node's truncation (octupole and beyond) is ≤ ~θ³ of its monopole
        // force (criterion s < θ d), so the 99th percentile stays below θ³ wherever the far-field
        // forces do not cancel; the goal is RMS ≤ 1e-3 at θ = 0.5. The net force is the
        // sum of per-particle errors, which have no common sign: it is bounded by the mean error
        // Σ m|δa|/Σ m|a| ≤ rms; near the centre forces cancel, so this is the physical bound we assert.
        // E_pot: a sum of potentials whose errors are smaller than force errors by a further s/r;
        // bounded by θ³/10.
        eprintln!(
            "condensed {condensed} θ = {theta}: rms {rms:.2e}, p99 {p99:.2e}, max {max:.2e} \
             (tol p99 < θ³ = {:.3e}); |Σ m a|/Σ m|a| = {:.2e} (tol < rms); E_pot rel {de:.2e} \
             (tol {:.1e}); {:.0} nodes + {:.0} pairs per particle",
            theta.powi(3),
            tnet / dmag,
            theta.powi(3) / 10.0,
            f.node_interactions as f64 / n as f64,
            f.pair_interactions as f64 / n as f64
        );
        assert!(p99 < theta.powi(3));
        assert!(tnet / dmag < rms);
        assert!(de < theta.powi(3) / 10.0);
        if theta == 0.5 {
            assert!(
                rms <= 1e-3,
                "issue goal: rms ≤ 1e-3 at θ = 0.5, got {rms:.2e}"
            );
        }
    }
}

#[test]
fn tree_matches_direct_uniform_sphere() {
    tree_against_direct(false);
}

#[test]
fn tree_matches_direct_condensed_sphere() {
    tree_against_direct(true);
}

/// Simple-cubic lattice sphere of radius `r` with spacing `dx`, total mass 1; zero-mass probes.
fn lattice_sphere(nside: usize) -> (Vec<Vec3>, f64) {
    let dx = 2.0 / nside as f64;
    let mut x = Vec::new();
    for i in 0..nside {
        for j in 0..nside {
            for k in 0..nside {
                let p = [
                    -1.0 + (i as f64 + 0.5) * dx,
                    -1.0 + (j as f64 + 0.5) * dx,
                    -1.0 + (k as f64 + 0.5) * dx,
                ];
                if vec3::norm2(p) < 1.0 {
                    x.push(p);
                }
            }
        }
    }
    (x, dx)
}

#[test]
fn uniform_sphere_analytic_potential_and_force() {
    let (mut x, dx) = lattice_sphere(32);
    let ns = x.len();
    // The lattice sphere's mean density is that of a sphere of radius R_eff = dx (3N/4π)^{1/3}.
    let r_eff = dx * (3.0 * ns as f64 / (4.0 * PI)).cbrt();
    let m_tot = 1.0;
    let mut m = vec![m_tot / ns as f64; ns];
    let mut h = vec![1.2 * dx; ns];
    // Zero-mass probes outside, along a few directions.
    let probes: Vec<Vec3> = [1.3, 2.0, 3.5]
        .iter()
        .flat_map(|&r| {
            [
                [r, 0.0, 0.0],
                [0.0, -r, 0.0],
                [0.6 * r, 0.0, 0.8 * r],
                [0.0, 0.6 * r, -0.8 * r],
            ]
        })
        .collect();
    for p in &probes {
        x.push(*p);
        m.push(0.0);
        h.push(1.2 * dx);
    }
    let d = Domain {
        lo: [-4.0; 3],
        hi: [4.0; 3],
        periodic: [false; 3],
    };
    let all: Vec<usize> = (0..x.len()).collect();
    let g = Gravity::new(GravityParams {
        theta: 0.3,
        ..Default::default()
    })
    .unwrap();
    let f = g.solve(&x, &m, &h, &d, None, &all).unwrap();
    // Interior, farther than 2h + 2dx from the surface: the softening never reaches the edge, so
    // the continuum answer is exact there: φ = −M(3R² − r²)/(2R³), a = −M r/R³.
    let (mut wp, mut wa, mut count) = (0.0f64, 0.0f64, 0);
    for i in 0..ns {
        let r = vec3::norm2(x[i]).sqrt();
        if r > r_eff - 2.0 * h[i] - 2.0 * dx || r < 0.2 {
            continue;
        }
        let phi = -m_tot * (3.0 * r_eff * r_eff - r * r) / (2.0 * r_eff.powi(3));
        let ar = -m_tot * r / r_eff.powi(3);
        let a = f.accel[i];
        wp = wp.max((f.phi[i] / phi - 1.0).abs());
        wa = wa.max(vec3::norm2(vec3::sub(a, vec3::scale(x[i], ar / r))).sqrt() / ar.abs());
        count += 1;
    }
    // Tolerances. The lattice surface is ragged by ~dx: mass displaced by ±dx/2 over the surface
    // changes the interior potential by ~ (dx/2R)·(dx/R) relative (first order cancels on
    // average) and the force by the multipoles of the raggedness, which for a cubic lattice are
    // l = 4 and above and decay as (r/R)^3 inside; the tree adds θ³/10 at θ = 0.3. We allow 1 % on
    // the force and 0.5 % on the potential; the printed figures are well inside.
    eprintln!(
        "uniform sphere ({ns} lattice particles, R_eff {r_eff:.5}): interior ({count}) max |φ/φ_exact − 1| = {wp:.2e} (tol 5e-3), max |a − a_exact|/|a_exact| = {wa:.2e} (tol 1e-2)"
    );
    assert!(wp < 5e-3 && wa < 1e-2);
    // Exterior probes, −M/r and −M r̂/r²: the lattice sphere is not a sphere — its ragged
    // surface has multipoles (l = 4 first, cubic symmetry) decaying as (R/r)^5 in the force —
    // so the direct sum over the lattice is printed beside the tree; tol 5e-3 at r = 1.3 R,
    // 1e-3 beyond 2R (where (R/r)^5 < 3 %), and tree vs direct 1e-3 (θ = 0.3).
    let probe_idx: Vec<usize> = (ns..x.len()).collect();
    let dir = g.direct(&x, &m, &h, &d, None, &probe_idx).unwrap();
    let mut worst_td: f64 = 0.0;
    for (k, p) in probes.iter().enumerate() {
        let i = ns + k;
        let r = vec3::norm2(*p).sqrt();
        let ep = (f.phi[i] / (-m_tot / r) - 1.0).abs();
        let want = vec3::scale(*p, -m_tot / (r * r * r));
        let ea = vec3::norm2(vec3::sub(f.accel[i], want)).sqrt() / (m_tot / (r * r));
        let ead = vec3::norm2(vec3::sub(dir.accel[k], want)).sqrt() / (m_tot / (r * r));
        let etd = vec3::norm2(vec3::sub(f.accel[i], dir.accel[k])).sqrt() / (m_tot / (r * r));
        worst_td = worst_td.max(etd);
        eprintln!(
            "uniform sphere: probe r = {r}: |φ/(−M/r) − 1| = {ep:.2e}, |a − a_exact|/|a| = {ea:.2e} (direct sum {ead:.2e}; tree vs direct {etd:.1e})"
        );
        let tol = if r < 2.0 { 5e-3 } else { 1e-3 };
        assert!(ep < tol && ea < tol);
    }
    assert!(worst_td < 1e-3);
}

/// The softened pair is exactly Newtonian beyond R max(h_a, h_b), and continuous at the edge.
#[test]
fn softened_pair_is_newtonian_beyond_the_kernel() {
    let s = Softening::of::<CubicM4>();
    let (ha, hb, mb) = (0.3, 0.2, 0.7);
    // Beyond R max(h_a, h_b) the pair takes the Newtonian branch: equal to −m/r³ to rounding
    // (r² is squared then rooted: tol 4 ulp).
    for r in [0.6, 0.600001, 0.9, 3.0, 100.0] {
        let (f, p) = pair::<CubicM4>(&s, r * r, ha, hb, mb, None, None, false);
        assert!(
            (f / (-mb / (r * r * r)) - 1.0).abs() < 4.0 * f64::EPSILON,
            "r = {r}"
        );
        assert!((p / (-mb / r) - 1.0).abs() < 4.0 * f64::EPSILON, "r = {r}");
        // with grad-h terms too: ζ F vanishes outside the kernel
        let (f2, _) = pair::<CubicM4>(
            &s,
            r * r,
            ha,
            hb,
            mb,
            Some((0.4, 0.9)),
            Some((0.1, 1.1)),
            false,
        );
        assert_eq!(f2, f);
    }
    let r = 2.0 * ha * (1.0 - 1e-12);
    let (f, p) = pair::<CubicM4>(&s, r * r, ha, hb, mb, None, None, false);
    let jf = (f / (-mb / (r * r * r)) - 1.0).abs();
    let jp = (p / (-mb / r) - 1.0).abs();
    eprintln!(
        "softened pair at q_a = 2⁻: force jump {jf:.1e}, potential jump {jp:.1e} (tol 1e-10)"
    );
    assert!(jf < 1e-10 && jp < 1e-10);
    // Inside: the softened force is weaker than Newtonian and vanishes at r → 0.
    let (f, _) = pair::<CubicM4>(&s, 1e-8, ha, hb, mb, None, None, false);
    assert!(f.abs() * 1e-4 < mb / ha.powi(3) * 10.0);
}

/// Density loop by brute force: h_a with m (h_fact/h)³ = Σ_b m_b W(r_ab, h_a), Newton to 1e-14.
fn solve_h<K: SofteningKernel>(
    x: &[Vec3],
    m: &[f64],
    h: &mut [f64],
    hfact: f64,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = x.len();
    let mut rho = vec![0.0; n];
    let mut omega = vec![0.0; n];
    for a in 0..n {
        for _it in 0..200 {
            let ha = h[a];
            let (mut sum, mut dsum) = (0.0, 0.0);
            for b in 0..n {
                let q = vec3::norm2(vec3::sub(x[a], x[b])).sqrt() / ha;
                if q < K::RADIUS {
                    let (w, dw) = K::w_dw(q);
                    sum += m[b] * w;
                    dsum += m[b] * (3.0 * w + q * dw);
                }
            }
            let r = K::CNORM * sum / ha.powi(3);
            let drdh = -K::CNORM * dsum / ha.powi(4);
            let rh = m[a] * (hfact / ha).powi(3);
            let dhdrho = -ha / (3.0 * rh);
            let om = 1.0 - dhdrho * drdh;
            // Phantom's Newton step with |Ω| and the [0.8h, 1.2h] clamp (dens.F90:1425-1438).
            let hn = (ha - (rh - r) * dhdrho / om.abs().max(1e-3)).clamp(0.8 * ha, 1.2 * ha);
            h[a] = hn;
            rho[a] = rh;
            omega[a] = om;
            if ((hn - ha) / ha).abs() < 1e-14 {
                break;
            }
        }
    }
    let s = Softening::of::<K>();
    let zeta: Vec<f64> = (0..n)
        .map(|a| {
            let ps: f64 = (0..n)
                .map(|b| m[b] * s.psi(vec3::norm2(vec3::sub(x[a], x[b])).sqrt() / h[a]))
                .sum();
            super::zeta(h[a], rho[a], ps)
        })
        .collect();
    (rho, omega, zeta)
}

/// With h from the density loop, the PM07 force including the ζ/Ω terms is −∇E_pot/m of
/// E_pot = ½ Σ_a Σ_b m_a m_b φ(r_ab, h_a) (self included): checked by finite differences.
fn gradh_is_the_energy_gradient<K: SofteningKernel>() {
    let n = 300;
    let mut s = 99;
    let mut x = Vec::new();
    while x.len() < n {
        let p = [
            uniform(&mut s) - 0.5,
            uniform(&mut s) - 0.5,
            uniform(&mut s) - 0.5,
        ];
        // a concentrated blob: density rises to the centre, so h varies
        let r2 = vec3::norm2(p);
        if r2 < 0.25 && uniform(&mut s) < 0.3 / (0.3 + r2 * 8.0) {
            x.push(p);
        }
    }
    let m: Vec<f64> = (0..n)
        .map(|i| (1.0 + 0.5 * (i % 3) as f64) / n as f64)
        .collect();
    let hfact = K::HFACT;
    let mut h = vec![0.1; n];
    let (_, omega, zeta) = solve_h::<K>(&x, &m, &mut h, hfact);
    let d = open();
    let kind = match K::NAME {
        "cubic" => KernelKind::Cubic,
        "wendland_c4" => KernelKind::WendlandC4,
        _ => KernelKind::Quintic,
    };
    let g = Gravity::new(GravityParams {
        kernel: kind,
        ..Default::default()
    })
    .unwrap();
    let all: Vec<usize> = (0..n).collect();
    let gh = GradH {
        zeta: &zeta,
        omega: &omega,
    };
    let with = g.direct(&x, &m, &h, &d, Some(gh), &all).unwrap();
    let without = g.direct(&x, &m, &h, &d, None, &all).unwrap();
    // Tree with θ small must give the same softened near field as direct (only far nodes differ).
    let tree = g.solve(&x, &m, &h, &d, Some(gh), &all).unwrap();
    let energy = |x: &[Vec3], h: &mut Vec<f64>| -> f64 {
        solve_h::<K>(x, &m, h, hfact);
        let f = g.direct(x, &m, h, &d, None, &all).unwrap();
        f.potential_energy(&m)
    };
    let eps = 1e-5;
    let (mut worst_with, mut worst_without): (f64, f64) = (0.0, 0.0);
    for c in [0usize, 7, 50, 123, 299] {
        for ax in 0..3 {
            let mut xp = x.clone();
            xp[c][ax] += eps;
            let mut hp = h.clone();
            let ep = energy(&xp, &mut hp);
            let mut xm = x.clone();
            xm[c][ax] -= eps;
            let mut hm = h.clone();
            let em = energy(&xm, &mut hm);
            let force = -(ep - em) / (2.0 * eps);
            let scale = m[c] * vec3::norm2(with.accel[c]).sqrt();
            worst_with = worst_with.max((m[c] * with.accel[c][ax] - force).abs() / scale);
            worst_without = worst_without.max((m[c] * without.accel[c][ax] - force).abs() / scale);
        }
    }
    let (rms_tree, _, _) = errors(&tree.accel, &with.accel);
    eprintln!(
        "{}: |m a − (−∂E/∂x)|/|m a| with ζ/Ω terms {worst_with:.2e} (tol 1e-6), without {worst_without:.2e}; tree vs direct rms {rms_tree:.1e}",
        K::NAME
    );
    assert!(worst_with < 1e-6);
    assert!(
        worst_without > 100.0 * worst_with,
        "the ζ term must matter here"
    );
    assert!(rms_tree < 1e-3);
}

#[test]
fn gradh_force_is_energy_gradient_cubic() {
    gradh_is_the_energy_gradient::<CubicM4>();
}

#[test]
fn gradh_force_is_energy_gradient_wendland_c4() {
    gradh_is_the_energy_gradient::<crate::kernel::WendlandC4>();
}

#[test]
fn gradh_force_is_energy_gradient_quintic() {
    gradh_is_the_energy_gradient::<crate::kernel::Quintic>();
}

/// Periodic box by minimum image: a clump centred on the box corner is cut into eight pieces by
/// the wrap; the tree must reassemble it as the minimum-image direct sum does. With no particle
/// pair farther apart than L/2 per axis, node-level and pair-level images coincide, so the tree
/// must be as accurate as in isolation: tol rms 1e-3 at θ = 0.5 (the isolated condensed sphere
/// measures ~5e-4). A uniform background is reported, not asserted: there the minimum-image force
/// (no Ewald sum) is a residual of large cancelling terms cut at L/2, and a node accepted whole
/// while it straddles the L/2 cut is not split by it as the pair sum is, an error of O(1) of that
/// residual — as in Phantom.
#[test]
fn periodic_tree_matches_minimum_image_direct() {
    let n = 8000;
    let mut s = 4;
    let d = Domain::periodic_box([0.0; 3], [1.0; 3]);
    let clump = |s: &mut u64| {
        let mut p = [0.0; 3];
        for k in 0..3 {
            // |p_k| < 0.195: every pair is closer than L/2 per axis.
            p[k] = 0.13 * (uniform(s) + uniform(s) + uniform(s) - 1.5);
        }
        d.wrap(p)
    };
    let x: Vec<Vec3> = (0..n).map(|_| clump(&mut s)).collect();
    let m = vec![1.0 / n as f64; n];
    let h: Vec<f64> = x
        .iter()
        .map(|p| {
            let r2 = vec3::norm2(d.nearest(*p));
            0.01 + 0.1 * r2.sqrt()
        })
        .collect();
    let all: Vec<usize> = (0..n).collect();
    let g = Gravity::new(GravityParams::default()).unwrap();
    let direct = g.direct(&x, &m, &h, &d, None, &all).unwrap();
    let tree = g.solve(&x, &m, &h, &d, None, &all).unwrap();
    let (dnet, dmag) = net(&m, &direct.accel);
    let (rms, p99, _) = errors(&tree.accel, &direct.accel);
    // Minimum-image pair forces are antisymmetric, so the direct net force vanishes (tol 1e-13).
    eprintln!(
        "periodic corner clump: direct |Σ m a|/Σ m|a| = {:.1e} (tol 1e-13); tree vs direct rms {rms:.2e} (tol 1e-3), p99 {p99:.2e}",
        dnet / dmag
    );
    assert!(dnet / dmag < 1e-13);
    assert!(rms < 1e-3);
    // The same clump shifted to the box centre in an open domain gives the same forces.
    let xc: Vec<Vec3> = x
        .iter()
        .map(|p| vec3::add(d.nearest(*p), [0.5; 3]))
        .collect();
    let iso = g.direct(&xc, &m, &h, &open(), None, &all).unwrap();
    let (e_iso, _, _) = errors(&direct.accel, &iso.accel);
    eprintln!("periodic direct vs the same clump isolated: rms {e_iso:.1e} (tol 1e-12)");
    assert!(e_iso < 1e-12);
    // Report only: a uniform background (see the doc comment).
    let xb: Vec<Vec3> = (0..n)
        .map(|i| {
            if i % 2 == 0 {
                [uniform(&mut s), uniform(&mut s), uniform(&mut s)]
            } else {
                x[i]
            }
        })
        .collect();
    let hb: Vec<f64> = (0..n)
        .map(|i| if i % 2 == 0 { 0.06 } else { h[i] })
        .collect();
    let db = g.direct(&xb, &m, &hb, &d, None, &all).unwrap();
    let tb = g.solve(&xb, &m, &hb, &d, None, &all).unwrap();
    let (rb, _, _) = errors(&tb.accel, &db.accel);
    eprintln!("periodic clump + uniform background: tree vs minimum-image direct rms {rb:.2e} (reported, not asserted)");
}

/// An active subset gets exactly the accelerations it has in the full evaluation.
#[test]
fn active_subset_is_exact() {
    let (x, m, h) = sphere(5000, true, 3);
    let d = open();
    let g = Gravity::new(GravityParams::default()).unwrap();
    let tree = Tree::build(&x, &m, &h, &d).unwrap();
    let all: Vec<usize> = (0..x.len()).collect();
    let full = g.accelerations(&tree, None, &all).unwrap();
    let sub: Vec<usize> = (0..x.len()).rev().step_by(7).collect();
    let part = g.accelerations(&tree, None, &sub).unwrap();
    for (k, &a) in sub.iter().enumerate() {
        assert_eq!(part.accel[k], full.accel[a]);
        assert_eq!(part.phi[k], full.phi[a]);
    }
    assert!(g.accelerations(&tree, None, &[3, 3]).is_err());
}

/// Refit after a drift keeps the force accurate (boxes and moments recomputed).
#[test]
fn refit_keeps_forces_accurate() {
    let (mut x, m, h) = sphere(8000, false, 8);
    let d = open();
    let g = Gravity::new(GravityParams::default()).unwrap();
    let mut tree = Tree::build(&x, &m, &h, &d).unwrap();
    let mut s = 1;
    for p in x.iter_mut() {
        for k in 0..3 {
            p[k] += 0.02 * (uniform(&mut s) - 0.5);
        }
    }
    tree.refit(&x, &m, &h).unwrap();
    let all: Vec<usize> = (0..x.len()).collect();
    let refit = g.accelerations(&tree, None, &all).unwrap();
    let rebuilt = g.solve(&x, &m, &h, &d, None, &all).unwrap();
    let direct = g.direct(&x, &m, &h, &d, None, &all).unwrap();
    let (e1, _, _) = errors(&refit.accel, &direct.accel);
    let (e2, _, _) = errors(&rebuilt.accel, &direct.accel);
    eprintln!("after a drift of 0.02 (~1/3 of h): rms error refit {e1:.2e}, rebuild {e2:.2e} (tol 1e-3 both)");
    assert!(e1 < 1e-3 && e2 < 1e-3);
}

#[test]
fn bad_parameters_are_named() {
    let e = Gravity::new(GravityParams {
        theta: 1.5,
        ..Default::default()
    })
    .unwrap_err();
    assert!(e.to_string().contains("theta"), "{e}");
    let g = Gravity::new(GravityParams::default()).unwrap();
    let x = [[0.0; 3], [0.5, 0.0, 0.0]];
    let e = g
        .solve(
            &x,
            &[1.0, 1.0],
            &[0.1, 0.1],
            &open(),
            Some(GradH {
                zeta: &[0.0, 0.0],
                omega: &[1.0, -1.0],
            }),
            &[0, 1],
        )
        .unwrap_err();
    assert!(
        e.to_string().contains("particle 1") && e.to_string().contains("omega"),
        "{e}"
    );
    let t = force_timestep(0.04, [3.0, 0.0, 4.0], C_FORCE);
    assert!((t - 0.25 * (0.04f64 / 5.0).sqrt()).abs() < 1e-16);
    assert_eq!(force_timestep(0.1, [0.0; 3], C_FORCE), f64::INFINITY);
}

/// The group expansion (walk::Local) against the exact monopole + quadrupole field it expands:
/// a cluster of 50 point masses (radius 0.1) seen from a centre at distance 1, evaluated at
/// offsets δ = 0.1 and 0.05. The monopole is expanded to second order in δ and the quadrupole to
/// first, so the error falls as δ³ (monopole) and δ² (quadrupole, smaller by (s/r)²); the measured
/// order between the two offsets must be ≥ 2.5, and the error at δ = 0.1 below the remainder of the
/// point-mass series along the axis, Σ_{n≥3} (n+1) εⁿ ≤ 4ε³/(1 − ε)² = 4.9e-3 (ε = δ/r) of
/// |a|. The potential is expanded one order further (tol 1e-4 relative, order ≥ 2.5 as well: its
/// quadrupole part stops at δ³).
#[test]
fn group_expansion_converges_at_third_order() {
    let mut s = 21;
    let n = 50;
    let xs: Vec<Vec3> = (0..n)
        .map(|_| {
            [
                0.1 * (2.0 * uniform(&mut s) - 1.0),
                0.1 * (2.0 * uniform(&mut s) - 1.0),
                0.1 * (2.0 * uniform(&mut s) - 1.0),
            ]
        })
        .collect();
    let ms: Vec<f64> = (0..n).map(|_| 0.5 + uniform(&mut s)).collect();
    let d = open();
    let tree = Tree::build(&xs, &ms, &vec![0.01; n], &d).unwrap();
    let root = tree.nodes[0];
    // Exact M2P of the node's monopole + quadrupole at a point.
    let m2p = |p: Vec3| -> (Vec3, f64) {
        let dd = vec3::sub(p, root.com);
        let r2 = vec3::norm2(dd);
        let r = r2.sqrt();
        let q = root.quad;
        let qd = [
            q[0] * dd[0] + q[1] * dd[1] + q[2] * dd[2],
            q[1] * dd[0] + q[3] * dd[1] + q[4] * dd[2],
            q[2] * dd[0] + q[4] * dd[1] + q[5] * dd[2],
        ];
        let p = vec3::dot(dd, qd);
        let r5 = r.powi(5);
        let mut a = vec3::scale(dd, -root.mass / (r * r2) - 2.5 * p / (r5 * r2));
        vec3::axpy(&mut a, 1.0 / r5, qd);
        (a, -root.mass / r - 0.5 * p / r5)
    };
    let c = vec3::add(root.com, [0.6, -0.48, 0.64]); // |c − x_S| = 1
    let mut local = walk::Local::default();
    local.add(vec3::sub(c, root.com), root.mass, &root.quad);
    let (a0, _) = m2p(c);
    let mut worst = [0.0f64; 2];
    let mut worst_phi = [0.0f64; 2];
    for (i, eps) in [0.1, 0.05].into_iter().enumerate() {
        for k in 0..20 {
            let ct = 2.0 * uniform(&mut s) - 1.0;
            let st = (1.0 - ct * ct).sqrt();
            let ph = 2.0 * PI * k as f64 / 20.0;
            let dl = [eps * st * ph.cos(), eps * st * ph.sin(), eps * ct];
            let (ae, pe) = m2p(vec3::add(c, dl));
            let (al, pl) = local.eval(dl);
            let e = (vec3::norm2(vec3::sub(al, ae)) / vec3::norm2(a0)).sqrt();
            worst[i] = worst[i].max(e);
            worst_phi[i] = worst_phi[i].max((pl - pe).abs() / pe.abs());
        }
    }
    let order = (worst[0] / worst[1]).log2();
    let order_phi = (worst_phi[0] / worst_phi[1]).log2();
    eprintln!(
        "group expansion: max |δa|/|a| = {:.2e} (δ = 0.1, tol 4.9e-3), {:.2e} (δ = 0.05); order {order:.2} \
         (tol ≥ 2.5); potential {:.2e} (tol 1e-4), {:.2e}, order {order_phi:.2} (tol ≥ 2.5)",
        worst[0], worst[1], worst_phi[0], worst_phi[1]
    );
    assert!(worst[0] < 4.0 * 0.1f64.powi(3) / 0.81 && order >= 2.5);
    assert!(worst_phi[0] < 1e-4 && order_phi >= 2.5);
}

/// The stackless walk's array: each node's skip pointer is the first node after its subtree
/// (k + the subtree's node count, from the tree's own pre-order counting), kinds match the tree,
/// and the leaf-padded particle array holds every leaf's particles in order, padded with massless
/// entries to a multiple of 4 (exact integer checks).
#[test]
fn walk_array_skips_subtrees_and_pads_leaves() {
    use crate::neighbours::tree::node_count;
    for n in [1usize, 9, 10, 11, 1000, 4097] {
        let (x, m, h) = sphere(n, true, 3);
        let tree = Tree::build(&x, &m, &h, &open()).unwrap();
        let w = walk::walk_nodes(&tree);
        let (parts, at) = walk::leaf_parts(&tree);
        assert_eq!(w.len(), tree.nodes.len());
        let mut next = 0usize;
        for (k, nd) in tree.nodes.iter().enumerate() {
            assert_eq!(
                w[k].skip as usize,
                k + node_count(nd.len()),
                "n {n}, node {k}"
            );
            let kind = if nd.is_empty() {
                walk::EMPTY
            } else if nd.is_leaf() {
                walk::LEAF
            } else {
                walk::INTERNAL
            };
            assert_eq!(w[k].kind, kind);
            if nd.is_leaf() {
                let a = at[k] as usize;
                assert_eq!(a, next);
                for (i, j) in (nd.start..nd.end).enumerate() {
                    assert_eq!(parts.k[a + i], j);
                    assert_eq!(parts.m[a + i], tree.m[j as usize]);
                }
                next = a + nd.len().next_multiple_of(4);
                for i in a + nd.len()..next {
                    assert_eq!((parts.k[i], parts.m[i]), (u32::MAX, 0.0));
                }
            }
        }
        assert_eq!(w[0].skip as usize, tree.nodes.len());
        assert_eq!(parts.m.len(), next);
        eprintln!(
            "n {n}: {} nodes, skip pointers and {next} padded leaf entries exact",
            w.len()
        );
    }
}

/// The portable loops (the fallback without AVX2/FMA) and the f64 AVX2 kernels compute the same
/// sums in the same lane order; they differ only by the rounding of fused multiply-adds, so the
/// fields agree to a few ulps of the largest term: tol 1e-12 relative per particle, open and
/// periodic, with the same interaction counts.
#[test]
fn portable_and_avx2_walks_agree() {
    let (x, m, h) = sphere(6000, true, 5);
    let g = Gravity::new(GravityParams::default()).unwrap();
    let all: Vec<usize> = (0..x.len()).collect();
    let per = Domain::periodic_box([-1.1; 3], [1.1; 3]);
    for d in [open(), per] {
        let tree = Tree::build(&x, &m, &h, &d).unwrap();
        let run = |k| {
            walk::walk_with::<CubicM4>(&tree, g.softening(), 0.5, g.tuning(), None, &all, k)
                .unwrap()
        };
        let (a, b) = (run(walk::Kernels::Avx2), run(walk::Kernels::Portable));
        let worst = worst_difference(&a, &b);
        eprintln!(
            "periodic {:?}: AVX2 vs portable walk, worst relative difference {worst:.2e} (tol 1e-12)",
            d.periodic
        );
        assert!(worst < 1e-12);
        assert_eq!(a.pair_interactions, b.pair_interactions);
        assert_eq!(a.softened_pairs, b.softened_pairs);
        assert_eq!(a.node_interactions, b.node_interactions);
    }
}

/// [`worst_difference`] with each |a_k| of `b` floored at `frac` × the median |a| of `b`: in a
/// uniform periodic box a few particles' |a| is a residual of cancelling terms (2 % of the
/// median), so their relative rounding difference is set by the terms, not by |a_k|.
fn worst_difference_floored(a: &GravityField, b: &GravityField, frac: f64) -> f64 {
    let mut mags: Vec<f64> = b.accel.iter().map(|x| vec3::norm2(*x).sqrt()).collect();
    mags.sort_by(f64::total_cmp);
    let floor = frac * mags[mags.len() / 2];
    let mut worst: f64 = 0.0;
    for k in 0..a.phi.len() {
        let da = vec3::norm2(vec3::sub(a.accel[k], b.accel[k])).sqrt();
        let e = da / vec3::norm2(b.accel[k]).sqrt().max(floor);
        worst = worst
            .max(e)
            .max((a.phi[k] - b.phi[k]).abs() / b.phi[k].abs());
    }
    worst
}

/// Worst per-particle relative difference of the fields and of the potentials of two walks.
fn worst_difference(a: &GravityField, b: &GravityField) -> f64 {
    let mut worst: f64 = 0.0;
    for k in 0..a.phi.len() {
        let e = (vec3::norm2(vec3::sub(a.accel[k], b.accel[k])) / vec3::norm2(b.accel[k])).sqrt();
        worst = worst
            .max(e)
            .max((a.phi[k] - b.phi[k]).abs() / b.phi[k].abs());
    }
    worst
}

/// The mixed-precision kernels (f32 Newtonian pairs and M2P, module `walk::pairs`) against the
/// f64 portable walk, uniform and condensed spheres (open box; periodic boxes in
/// `mixed_precision_periodic_walk_keeps_accuracy`):
/// * per particle, the difference is rounding: 2⁻²⁴ of the offsets from the group centre and
///   ≈ 2e-7 of 1/r per term, summed over terms that cancel in the net force; tol 1e-5 relative
///   (a, φ), i.e. ≤ 1 % of the tree's own RMS error 7e-4;
/// * against direct summation, the RMS, 99th percentile and maximum relative force errors change
///   by ≤ 1e-5 absolute (the task's bound), |Σ m a|/Σ m|a| stays below the RMS error (the bound of
///   `tree_against_direct`), and E_pot by ≤ 1e-6 relative;
/// * the softened pairs are decided in f64 (same count); the accept/reject decisions of the
///   per-particle leaf test are taken in f32, so a leaf at its opening distance to 1e-7 may flip:
///   the node and pair counts agree to 1e-4 relative.
#[test]
fn mixed_precision_walk_keeps_accuracy() {
    let n = 12_000;
    let d = open();
    let all: Vec<usize> = (0..n).collect();
    let g = Gravity::new(GravityParams::default()).unwrap();
    for condensed in [false, true] {
        let (x, m, h) = sphere(n, condensed, 29);
        let direct = g.direct(&x, &m, &h, &d, None, &all).unwrap();
        let tree = Tree::build(&x, &m, &h, &d).unwrap();
        let run = |k| {
            walk::walk_with::<CubicM4>(&tree, g.softening(), 0.5, g.tuning(), None, &all, k)
                .unwrap()
        };
        let (a, b) = (run(walk::Kernels::Mixed), run(walk::Kernels::Portable));
        let worst = worst_difference(&a, &b);
        let (ra, pa, ma) = errors(&a.accel, &direct.accel);
        let (rb, pb, mb) = errors(&b.accel, &direct.accel);
        let (neta, maga) = net(&m, &a.accel);
        let de = (a.potential_energy(&m) / b.potential_energy(&m) - 1.0).abs();
        let rel = |p: u64, q: u64| (p as f64 - q as f64).abs() / q as f64;
        eprintln!(
            "condensed {condensed}: mixed vs f64 walk, worst relative difference {worst:.2e} (tol \
             1e-5); against direct: rms {ra:.6e} vs {rb:.6e}, p99 {pa:.6e} vs {pb:.6e}, max \
             {ma:.6e} vs {mb:.6e} (tol 1e-5 absolute each); |Σ m a|/Σ m|a| {:.2e} (tol < rms); \
             E_pot rel {de:.2e} (tol 1e-6); counts nodes {} vs {}, pairs {} vs {}, softened {} vs {}",
            neta / maga,
            a.node_interactions,
            b.node_interactions,
            a.pair_interactions,
            b.pair_interactions,
            a.softened_pairs,
            b.softened_pairs,
        );
        assert!(worst < 1e-5);
        assert!((ra - rb).abs() <= 1e-5 && (pa - pb).abs() <= 1e-5 && (ma - mb).abs() <= 1e-5);
        assert!(neta / maga < ra);
        assert!(de < 1e-6);
        assert_eq!(a.softened_pairs, b.softened_pairs);
        assert!(rel(a.node_interactions, b.node_interactions) < 1e-4);
        assert!(rel(a.pair_interactions, b.pair_interactions) < 1e-4);
    }
}

/// The mixed-precision kernels in a periodic box (module `walk::pairs`: every offset from the
/// group centre at its f64 minimum image, then one f32 wrap per pair) against the f64 portable
/// periodic walk, in the unit box: a uniform random box, a condensed clump about the corner
/// (every axis of it cut by the wrap, all pairs closer than L/2) and that clump over a uniform
/// background, so that nodes, leaves and pairs are imaged across the wrap. Tolerances as for the
/// open box (`mixed_precision_walk_keeps_accuracy`): 1e-5 relative per particle (a, φ) against the
/// f64 walk (|a| floored at 0.1 × the median: `worst_difference_floored`; the uniform box's
/// weakest field, 2.4 % of the median, differs by 1.6e-5 of itself on the AVX-512 kernels and
/// 7.3e-6 on the AVX2 ones, 4e-7 and 2e-7 of the median; RMS 2.8e-7 and 3.0e-7 of it), the
/// same softened pairs, node and pair counts within 1e-4, E_pot within 1e-6.
/// Against minimum-image direct summation each relative error e moves by ≤ 1e-5 (1 + e) (implied
/// per particle by the first bound: ||a − r| − |b − r|| ≤ |a − b|), checked on the RMS, p99 and
/// max. (The two walks may take different images of a pair with |d| within ~1e-7 L of L/2, where
/// the minimum-image force itself jumps; none does here.)
#[test]
fn mixed_precision_periodic_walk_keeps_accuracy() {
    let n = 8000;
    let d = Domain::periodic_box([0.0; 3], [1.0; 3]);
    let all: Vec<usize> = (0..n).collect();
    let g = Gravity::new(GravityParams::default()).unwrap();
    let m = vec![1.0 / n as f64; n];
    let mut s = 43u64;
    let box_point = |s: &mut u64| [uniform(s), uniform(s), uniform(s)];
    // |p_k| < 0.195 about the corner, wrapped into the box; h grows with the distance from it.
    let clump_point = |s: &mut u64| {
        let p: Vec3 = std::array::from_fn(|_| 0.13 * (uniform(s) + uniform(s) + uniform(s) - 1.5));
        let x = d.wrap(p);
        (x, 0.01 + 0.1 * vec3::norm2(p).sqrt())
    };
    // h = 1.2 (V/N)^{1/3} for the uniform parts (N = n, or n/2 as background).
    let h_uni = 1.2 / (n as f64).cbrt();
    let h_bg = 1.2 * (2.0 / n as f64).cbrt();
    let uni: Vec<(Vec3, f64)> = (0..n).map(|_| (box_point(&mut s), h_uni)).collect();
    let clump: Vec<(Vec3, f64)> = (0..n).map(|_| clump_point(&mut s)).collect();
    let clump_bg: Vec<(Vec3, f64)> = (0..n)
        .map(|i| {
            if i % 2 == 0 {
                (box_point(&mut s), h_bg)
            } else {
                clump_point(&mut s)
            }
        })
        .collect();
    for (name, set) in [
        ("uniform box", uni),
        ("corner clump", clump),
        ("corner clump + background", clump_bg),
    ] {
        let x: Vec<Vec3> = set.iter().map(|p| p.0).collect();
        let h: Vec<f64> = set.iter().map(|p| p.1).collect();
        let direct = g.direct(&x, &m, &h, &d, None, &all).unwrap();
        let tree = Tree::build(&x, &m, &h, &d).unwrap();
        let run = |k| {
            walk::walk_with::<CubicM4>(&tree, g.softening(), 0.5, g.tuning(), None, &all, k)
                .unwrap()
        };
        let (a, b) = (run(walk::Kernels::Mixed), run(walk::Kernels::Portable));
        let plain = worst_difference(&a, &b);
        let worst = worst_difference_floored(&a, &b, 0.1);
        let (ra, pa, ma) = errors(&a.accel, &direct.accel);
        let (rb, pb, mb) = errors(&b.accel, &direct.accel);
        let de = (a.potential_energy(&m) / b.potential_energy(&m) - 1.0).abs();
        let rel = |p: u64, q: u64| (p as f64 - q as f64).abs() / q as f64;
        eprintln!(
            "periodic {name}: mixed vs f64 walk, worst relative difference {worst:.2e} (tol \
             1e-5; |a| floored at 0.1 median, {plain:.2e} unfloored); against minimum-image \
             direct: rms {ra:.6e} vs {rb:.6e}, p99 {pa:.6e} vs {pb:.6e}, max {ma:.6e} vs \
             {mb:.6e} (tol 1e-5 (1 + e) each); E_pot rel {de:.2e} (tol 1e-6); counts nodes {} \
             vs {}, pairs {} vs {}, softened {} vs {}",
            a.node_interactions,
            b.node_interactions,
            a.pair_interactions,
            b.pair_interactions,
            a.softened_pairs,
            b.softened_pairs,
        );
        assert!(worst < 1e-5);
        let close = |ea: f64, eb: f64| (ea - eb).abs() <= 1e-5 * (1.0 + eb);
        assert!(close(ra, rb) && close(pa, pb) && close(ma, mb));
        assert!(de < 1e-6);
        assert_eq!(a.softened_pairs, b.softened_pairs);
        assert!(rel(a.node_interactions, b.node_interactions) < 1e-4);
        assert!(rel(a.pair_interactions, b.pair_interactions) < 1e-4);
    }
}

/// The per-particle test of the leaves the group criterion rejects (μ, module `walk`): those
/// leaves become one M2P each at the particles that see them under s < μθ r, so the direct pairs
/// must drop, and the force must stay within the θ = 0.5 bounds of `tree_against_direct` (issue
/// goal RMS ≤ 1e-3, p99 < θ³: the physical bounds). Each such leaf's truncation is ≤ (μθ)³ of
/// its own monopole force, the order of the group-accepted nodes'; the RMS grows by the many
/// leaves near that limit: 1.29× here (N = 12 000), 1.03× at N = 10⁵ (BENCHMARKS.md). The bound
/// rms(μ) ≤ 1.5 rms(μ = 0) is a regression lock on that measurement, not a physical bound.
#[test]
fn per_particle_leaf_test_keeps_accuracy() {
    let n = 12_000;
    let (x, m, h) = sphere(n, false, 23);
    let d = open();
    let all: Vec<usize> = (0..n).collect();
    let g = Gravity::new(GravityParams::default()).unwrap();
    let direct = g.direct(&x, &m, &h, &d, None, &all).unwrap();
    let tree = Tree::build(&x, &m, &h, &d).unwrap();
    let run = |leaf_ratio: f64| {
        let gt = g
            .clone()
            .with_tuning(WalkTuning {
                leaf_ratio,
                ..DEFAULT_TUNING
            })
            .unwrap();
        let f = gt.accelerations(&tree, None, &all).unwrap();
        let (rms, p99, _) = errors(&f.accel, &direct.accel);
        (rms, p99, f.node_interactions, f.pair_interactions)
    };
    let (rms0, p990, nodes0, pairs0) = run(0.0);
    let (rms1, p991, nodes1, pairs1) = run(DEFAULT_TUNING.leaf_ratio);
    eprintln!(
        "μ = 0: rms {rms0:.3e}, p99 {p990:.3e}, {:.0} M2P + {:.0} pairs per particle; μ = {}: rms \
         {rms1:.3e}, p99 {p991:.3e}, {:.0} M2P + {:.0} pairs per particle (tol: pairs < ½, rms ≤ \
         1e-3 and ≤ 1.5 × {rms0:.3e}, p99 < 0.125)",
        nodes0 as f64 / n as f64,
        pairs0 as f64 / n as f64,
        DEFAULT_TUNING.leaf_ratio,
        nodes1 as f64 / n as f64,
        pairs1 as f64 / n as f64,
    );
    const { assert!(DEFAULT_TUNING.leaf_ratio > 0.0) };
    assert!(2 * pairs1 < pairs0 && nodes1 > nodes0);
    assert!(rms1 <= 1e-3 && rms1 <= 1.5 * rms0);
    assert!(p991 < 0.5f64.powi(3));
}

/// The vector softened pairs (`softening::avx2::pairs`, every piece evaluated and blended) against
/// the scalar [`pair_inv`] pair by pair, for the three kernels, with and without the ζ terms: q_a
/// and q_b over [0, 1.3 R] (both pieces of each side, the Newtonian side beyond R and the r = 0
/// self term), h_b/h_a over [0.3, 3]. The two evaluate the same polynomials (φ̃, φ̃′ from the same
/// coefficients; w′ from the expanded kernel pieces instead of `Kernel::dw`, 2e-13 of w(0) apart:
/// `softening` tests) in a different order: tol 1e-12 relative to the sum of the pair magnitudes.
#[cfg(target_arch = "x86_64")]
#[test]
fn vector_softened_pairs_match_scalar() {
    use crate::kernel::{Quintic, WendlandC4};
    if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
        eprintln!("no AVX2/FMA: the vector softened pairs are not used on this CPU");
        return;
    }
    fn check<K: softening::SofteningKernel>() {
        let s = Softening::of::<K>();
        let mut rng = 0x2545F4914F6CDD1Du64;
        let mut u = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut worst: f64 = 0.0;
        for gradh in [false, true] {
            for _ in 0..200 {
                let ha = 0.05 + u();
                let (za, oa) = (u() - 0.5, 0.5 + u());
                let mut sp = softening::SoftPairs::default();
                let (mut fa, mut pa, mut mag) = ([0.0; 3], 0.0, 0.0);
                for k in 0..13 {
                    let hb = ha * (0.3 + 2.7 * u());
                    let r = if k == 0 {
                        0.0
                    } else {
                        1.3 * K::RADIUS * ha.max(hb) * u()
                    };
                    let dir = [u() - 0.5, u() - 0.5, u() - 0.5];
                    let d = vec3::scale(dir, r / vec3::norm2(dir).sqrt());
                    let r2 = vec3::norm2(d);
                    let mb = 0.1 + u();
                    let (zb, ob) = (u() - 0.5, 0.5 + u());
                    let g = |z, o| if gradh { Some((z, o)) } else { None };
                    let (f, p) = pair_inv::<K>(
                        &s,
                        r2,
                        [ha, 1.0 / ha],
                        [hb, 1.0 / hb],
                        mb,
                        g(za, oa),
                        g(zb, ob),
                        false,
                    );
                    vec3::axpy(&mut fa, f, d);
                    pa += p;
                    mag += (f * r).abs() + p.abs();
                    sp.push(d, r2, mb, hb, 1.0 / hb, if gradh { zb } else { 0.0 }, ob);
                }
                sp.pad();
                let (a, p) = unsafe {
                    if gradh {
                        softening::avx2::pairs::<true>(&s, &sp, [ha, 1.0 / ha], [za, oa])
                    } else {
                        softening::avx2::pairs::<false>(&s, &sp, [ha, 1.0 / ha], [0.0, 1.0])
                    }
                };
                let e = (vec3::norm2(vec3::sub(a, fa)).sqrt() + (p - pa).abs()) / mag;
                worst = worst.max(e);
            }
        }
        eprintln!(
            "{} (pieces, coefficients {:?}): vector vs scalar softened pairs, worst difference \
             {worst:.2e} of the pair sum (tol 1e-12)",
            K::NAME,
            s.shape()
        );
        assert!(worst < 1e-12);
    }
    check::<CubicM4>();
    check::<WendlandC4>();
    check::<Quintic>();
}

/// The gathered softened pairs (`softening::avx2::gathered`, the mixed walk's) give the staged
/// pairs' sums (`softening::avx2::pairs` on the separations the walk staged before: partner and
/// target at their images nearest the group's centre, then the per-axis minimum image of
/// x_a − x_b, r² = |d|² with or without FMA) bit for bit, open and periodic (pairs across the wrap),
/// with and without the ζ terms, for the three kernels; and count the pairs within
/// R max(h_a, h_b).
#[cfg(target_arch = "x86_64")]
#[test]
fn gathered_softened_pairs_are_the_staged_ones_bit_for_bit() {
    use crate::kernel::{Quintic, WendlandC4};
    if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
        eprintln!("no AVX2/FMA: the vector softened pairs are not used on this CPU");
        return;
    }
    fn wrap(d: f64, l: f64) -> f64 {
        if l > 0.0 && d > 0.5 * l {
            d - l
        } else if l > 0.0 && d < -0.5 * l {
            d + l
        } else {
            d
        }
    }
    fn check<K: softening::SofteningKernel>() {
        let s = Softening::of::<K>();
        let rk = K::RADIUS;
        let mut rng = 0x9E3779B97F4A7C15u64;
        let mut u = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut cases = 0;
        for (periodic, fma) in [(false, false), (true, false), (false, true), (true, true)] {
            // Box [0, 1) on x and z when periodic (y open), the group at the x wrap; r² with
            // FMA as the f64 close kernel takes it, or without as the mixed walk does.
            let l = if periodic { [1.0, 0.0, 1.0] } else { [0.0; 3] };
            for gradh in [false, true] {
                for _ in 0..100 {
                    let ha = 0.01 + 0.05 * u();
                    let n = 5 + (u() * 40.0) as usize;
                    let mut all = softening::SoftClose::default();
                    let gc = [0.02, 0.5, 0.97];
                    for _ in 0..n {
                        let hb = ha * (0.3 + 2.7 * u());
                        // Half of them across the x wrap when periodic (|x_b − c| > L/2).
                        let across = if periodic && u() < 0.5 { 0.94 } else { 0.0 };
                        let x = [
                            gc[0] + across + 0.2 * (u() - 0.5),
                            gc[1] + 0.2 * (u() - 0.5),
                            gc[2] + 0.2 * (u() - 0.5),
                        ];
                        let (zb, ob) = (u() - 0.5, 0.5 + u());
                        all.push(x, 0.1 + u(), hb, 1.0 / hb, zb, ob);
                    }
                    all.close_list();
                    // The group's close list: a subset of the particles in shuffled order.
                    let mut ck: Vec<u32> = (0..n as u32).filter(|_| u() < 0.8).collect();
                    for i in (1..ck.len()).rev() {
                        ck.swap(i, (u() * (i + 1) as f64) as usize % (i + 1));
                    }
                    if ck.is_empty() {
                        continue;
                    }
                    ck.push(all.dummy());
                    let img = |k: usize| {
                        let x = [all.rec[k].0[0], all.rec[k].0[1], all.rec[k].0[2]];
                        [
                            gc[0] + wrap(x[0] - gc[0], l[0]),
                            gc[1] + wrap(x[1] - gc[1], l[1]),
                            gc[2] + wrap(x[2] - gc[2], l[2]),
                        ]
                    };
                    // The target is one of the close particles (its self pair has d = 0).
                    let a = ck[(u() * (ck.len() - 1) as f64) as usize] as usize;
                    let xa = img(a);
                    let (za, oa) = (all.rec[a].0[6], all.rec[a].0[7]);
                    let mut idx: Vec<u32> =
                        (0..ck.len() as u32 - 1).filter(|_| u() < 0.7).collect();
                    let mut sp = softening::SoftPairs::default();
                    let mut within = 0;
                    for &j in &idx {
                        let k = ck[j as usize] as usize;
                        let xb = img(k);
                        let d = [
                            wrap(xa[0] - xb[0], l[0]),
                            wrap(xa[1] - xb[1], l[1]),
                            wrap(xa[2] - xb[2], l[2]),
                        ];
                        let r2 = if fma {
                            d[0].mul_add(d[0], d[1].mul_add(d[1], d[2] * d[2]))
                        } else {
                            vec3::norm2(d)
                        };
                        let hm = ha.max(all.rec[k].0[4]);
                        within += (r2 < rk * rk * hm * hm) as usize;
                        let zb = if gradh { all.rec[k].0[6] } else { 0.0 };
                        let f = all.rec[k].0;
                        sp.push(d, r2, f[3], f[4], f[5], zb, f[7]);
                    }
                    sp.pad();
                    while !idx.len().is_multiple_of(4) {
                        idx.push(ck.len() as u32 - 1);
                    }
                    let h = [ha, 1.0 / ha];
                    let g = if gradh { [za, oa] } else { [0.0, 1.0] };
                    let (c, i) = (&all, &idx[..]);
                    let (staged, gathered) = unsafe {
                        use softening::avx2::gathered as ga;
                        let st = if gradh {
                            softening::avx2::pairs::<true>(&s, &sp, h, g)
                        } else {
                            softening::avx2::pairs::<false>(&s, &sp, h, g)
                        };
                        let gt = match (gradh, periodic, fma) {
                            (true, true, false) => {
                                ga::<true, true, false>(&s, c, &ck, i, gc, xa, l, h, g)
                            }
                            (true, false, false) => {
                                ga::<true, false, false>(&s, c, &ck, i, gc, xa, l, h, g)
                            }
                            (false, true, false) => {
                                ga::<false, true, false>(&s, c, &ck, i, gc, xa, l, h, g)
                            }
                            (false, false, false) => {
                                ga::<false, false, false>(&s, c, &ck, i, gc, xa, l, h, g)
                            }
                            (true, true, true) => {
                                ga::<true, true, true>(&s, c, &ck, i, gc, xa, l, h, g)
                            }
                            (true, false, true) => {
                                ga::<true, false, true>(&s, c, &ck, i, gc, xa, l, h, g)
                            }
                            (false, true, true) => {
                                ga::<false, true, true>(&s, c, &ck, i, gc, xa, l, h, g)
                            }
                            (false, false, true) => {
                                ga::<false, false, true>(&s, c, &ck, i, gc, xa, l, h, g)
                            }
                        };
                        (st, gt)
                    };
                    let what = format!("{} periodic {periodic} gradh {gradh} fma {fma}", K::NAME);
                    assert_eq!(staged.0, gathered.0, "{what}: a");
                    assert_eq!(staged.1.to_bits(), gathered.1.to_bits(), "{what}: φ");
                    assert_eq!(within, gathered.2, "{what}: pairs within reach");
                    cases += 1;
                }
            }
        }
        eprintln!(
            "{}: gathered = staged softened pairs bit for bit in {cases} cases",
            K::NAME
        );
        assert!(cases > 600);
    }
    check::<CubicM4>();
    check::<WendlandC4>();
    check::<Quintic>();
}

/// The f32 kernels of `gravity::pairs` one by one, the AVX2 copies and the AVX-512 ones
/// (`pairs::avx512`), against an f64 evaluation of the same formulae on the same f32 inputs.
#[cfg(target_arch = "x86_64")]
mod kernels32 {
    use super::super::pairs::{self, avx512, Nodes32, Parts32, Wrap32};
    use super::uniform;
    use crate::vec3::Vec3;

    /// Which copy of the kernels a sum runs on.
    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Path {
        Avx2,
        Avx512,
    }

    fn paths() -> Vec<Path> {
        let mut p = Vec::new();
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            p.push(Path::Avx2);
            if avx512::detected() {
                p.push(Path::Avx512);
            }
        }
        p
    }

    /// The four kernels of `path` with periodicity `P`: M2P into `acc[0]`, Newtonian into
    /// `acc[1]`, the close list into `acc[2]` (within-reach indices into `ins`) and the leaf test
    /// into `acc[3]` (rejected leaves into `rj`).
    ///
    /// # Safety
    /// AVX2 + FMA, and AVX-512 for [`Path::Avx512`]; the lists padded to 8 with every field at
    /// their length.
    #[allow(clippy::type_complexity)]
    unsafe fn run<const P: bool>(
        path: Path,
        (f, p, c, open2): (&Nodes32, &Parts32, &Parts32, &[f32]),
        t32: [f32; 3],
        ha: f32,
        rk: f32,
        w: &Wrap32,
        (ins, rj, acc): (&mut Vec<u32>, &mut Vec<u32>, &mut [pairs::Acc; 4]),
    ) {
        match path {
            Path::Avx2 => {
                pairs::m2p_avx2::<P>(f, t32, w, &mut acc[0]);
                pairs::newton_avx2::<P>(p, t32, w, &mut acc[1]);
                pairs::close_avx2::<P>(c, t32, ha, rk, w, ins, &mut acc[2]);
                pairs::candidates_avx2::<P>(f, open2, t32, w, rj, &mut acc[3]);
            }
            Path::Avx512 => {
                avx512::m2p::<P>(f, t32, w, &mut acc[0]);
                avx512::newton::<P>(p, t32, w, &mut acc[1]);
                avx512::close::<P>(c, t32, ha, rk, w, ins, &mut acc[2]);
                avx512::candidates::<P>(f, open2, t32, w, rj, &mut acc[3]);
            }
        }
    }

    /// The images of the unit-cube box in group units: side `l` on every axis, or open.
    fn images(l: Option<f32>) -> Wrap32 {
        match l {
            Some(l) => Wrap32::new([l as f64; 3], 1.0),
            None => Wrap32::default(),
        }
    }

    /// Minimum image of one f64 separation component, as the f32 kernels' d − L rint(d/L).
    fn img(d: f64, w: &Wrap32, k: usize) -> f64 {
        if w.l[k] > 0.0 {
            let l = w.l[k] as f64;
            d - l * (d / l).round_ties_even()
        } else {
            d
        }
    }

    /// f64 reference of one Newtonian term and one M2P term (formulae of `pairs::m2p8`), with
    /// the sum of the components' magnitudes for the tolerance.
    fn m2p_ref(d: [f64; 3], m: f64, q: &[f64; 6]) -> [f64; 4] {
        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let ri = 1.0 / r2.sqrt();
        let (ri2, ri3) = (ri * ri, ri * ri * ri);
        let ri5 = ri3 * ri2;
        let qd = [
            q[0] * d[0] + q[1] * d[1] + q[2] * d[2],
            q[1] * d[0] + q[3] * d[1] + q[4] * d[2],
            q[2] * d[0] + q[4] * d[1] + q[5] * d[2],
        ];
        let u = (d[0] * qd[0] + d[1] * qd[1] + d[2] * qd[2]) * ri2 * ri2;
        let tt = (m + 2.5 * u) * ri3;
        [
            qd[0] * ri5 - tt * d[0],
            qd[1] * ri5 - tt * d[1],
            qd[2] * ri5 - tt * d[2],
            -(m + 0.5 * u) * ri,
        ]
    }

    /// Relative difference of a kernel's (a, φ) from the reference, per component against the
    /// sum of the terms' magnitudes |t|.
    fn rel(got: [f64; 4], want: [f64; 4], mag: [f64; 4]) -> f64 {
        (0..4)
            .map(|k| (got[k] - want[k]).abs() / mag[k].max(1e-300))
            .fold(0.0, f64::max)
    }

    fn point(s: &mut u64, r: f64) -> Vec3 {
        std::array::from_fn(|_| r * (2.0 * uniform(s) - 1.0))
    }

    /// Lists of n = 8, 16, 24, …, 264 entries (full 16-lane chunks, the 8-entry tail, more than
    /// one f32 block), in an open box and a periodic one of side 6 group units, at random
    /// targets: M2P, Newtonian sums, the close list and the leaf test of each path against the
    /// f64 reference. The f32 rounding (module docs of `pairs`: ≈ 2e-7 per term from 1/r, 6e-8
    /// from each offset, f32 partial sums of ≤ 128 terms) bounds the difference by ≈ 1e-6 of
    /// Σ|term|: tol 4e-6. The masks (within reach, leaf rejected) are taken on the f32 r² of
    /// the kernels (same operations, same rounding on both paths), so their index lists must
    /// equal the reference's exactly.
    #[test]
    fn f32_kernels_match_f64_on_both_paths() {
        let paths = paths();
        if paths.is_empty() {
            eprintln!("no AVX2 + FMA: kernels not run");
            return;
        }
        let mut s = 0x5eed_u64;
        let (mut worst, mut cases) = ([0.0f64; 2], 0usize);
        for l in [None, Some(6.0f32)] {
            let w = images(l);
            let per = l.is_some();
            for n in (8..=264).step_by(8) {
                for _ in 0..6 {
                    // Nodes and particles in a cube of half-side 3 about the centre, the
                    // target in the inner unit cube; the first entries are real, the last up
                    // to 7 the lists' massless padding.
                    let real = n - (uniform(&mut s) * 8.0) as usize % 8;
                    let mut f = Nodes32::default();
                    let mut p = Parts32::default();
                    let mut c = Parts32::default();
                    let mut open2 = Vec::new();
                    for _ in 0..real {
                        let q: [f64; 6] = std::array::from_fn(|_| 0.05 * (uniform(&mut s) - 0.5));
                        let m = 0.01 + uniform(&mut s);
                        f.push(point(&mut s, 3.0), m, &q, 1.0, 1.0);
                        p.push::<false>(point(&mut s, 3.0), m, 0.0, 1.0, 1.0);
                        let h = 0.05 + 0.3 * uniform(&mut s);
                        c.push::<true>(point(&mut s, 3.0), m, h, 1.0, 1.0);
                        open2.push((2.0 * uniform(&mut s)) as f32);
                    }
                    f.pad();
                    p.pad::<false>();
                    c.pad::<true>();
                    open2.resize(n, 0.0);
                    assert!(f.len() == n && p.len() == n && c.len() == n);
                    let t32 = point(&mut s, 1.0).map(|v| v as f32);
                    let (ha, rk) = (0.05 + 0.3 * uniform(&mut s) as f32, 2.0f32);
                    // The f64 reference on the f32 inputs.
                    let dist = |x: &[f32], y: &[f32], z: &[f32], j: usize| -> [f64; 3] {
                        let d = [
                            t32[0] as f64 - x[j] as f64,
                            t32[1] as f64 - y[j] as f64,
                            t32[2] as f64 - z[j] as f64,
                        ];
                        std::array::from_fn(|k| img(d[k], &w, k))
                    };
                    let mut want = [[0.0f64; 4]; 4];
                    let mut mag = [[0.0f64; 4]; 4];
                    let (mut inside, mut rej) = (Vec::new(), Vec::new());
                    let mut add = |which: usize, t: [f64; 4]| {
                        for k in 0..4 {
                            want[which][k] += t[k];
                            mag[which][k] += t[k].abs();
                        }
                    };
                    // The kernels' f32 r² (FMA order of `pairs::norm2`, the f32 wrap), which
                    // decides the masks on both paths.
                    let r2_32 = |x: &[f32], y: &[f32], z: &[f32], j: usize| -> f32 {
                        let d: [f32; 3] = std::array::from_fn(|k| {
                            let d = t32[k] - [x, y, z][k][j];
                            if per {
                                let n = (d * w.il[k]).round_ties_even();
                                (-n).mul_add(w.l[k], d)
                            } else {
                                d
                            }
                        });
                        let r2 = d[0].mul_add(d[0], d[1].mul_add(d[1], d[2] * d[2]));
                        if per {
                            r2.max(pairs::R2_MIN)
                        } else {
                            r2
                        }
                    };
                    let rk2 = rk * rk * (1.0 + 1e-4);
                    for j in 0..n {
                        let q: [f64; 6] = std::array::from_fn(|k| f.q[k][j] as f64);
                        let d = dist(&f.x, &f.y, &f.z, j);
                        add(0, m2p_ref(d, f.m[j] as f64, &q));
                        let d = dist(&p.x, &p.y, &p.z, j);
                        add(1, m2p_ref(d, p.m[j] as f64, &[0.0; 6]));
                        let d = dist(&c.x, &c.y, &c.z, j);
                        let hm = ha.max(c.h[j]);
                        if r2_32(&c.x, &c.y, &c.z, j) < rk2 * (hm * hm) {
                            if j < real || !per {
                                inside.push(j as u32);
                            }
                        } else {
                            add(2, m2p_ref(d, c.m[j] as f64, &[0.0; 6]));
                        }
                        let d = dist(&f.x, &f.y, &f.z, j);
                        if r2_32(&f.x, &f.y, &f.z, j) <= open2[j] {
                            rej.push(j as u32);
                        } else {
                            add(3, m2p_ref(d, f.m[j] as f64, &q));
                        }
                    }
                    for (pi, &path) in paths.iter().enumerate() {
                        // SAFETY: AVX2 + FMA (and AVX-512 for that path) detected above; the
                        // lists are padded to 8 with every field at their length.
                        let got = unsafe {
                            let mut acc = [pairs::zero(); 4];
                            let (mut ins, mut rj) = (Vec::new(), Vec::new());
                            let lists = (&f, &p, &c, &open2[..]);
                            let outs = (&mut ins, &mut rj, &mut acc);
                            if per {
                                run::<true>(path, lists, t32, ha, rk, &w, outs);
                            } else {
                                run::<false>(path, lists, t32, ha, rk, &w, outs);
                            }
                            if per {
                                ins.retain(|&j| (j as usize) < real);
                            }
                            assert_eq!(ins, inside, "{path:?} n {n}: within reach");
                            assert_eq!(rj, rej, "{path:?} n {n}: rejected leaves");
                            acc.map(|a| pairs::total(&a))
                        };
                        for k in 0..4 {
                            let e = rel(got[k], want[k], mag[k]);
                            worst[pi] = worst[pi].max(e);
                            assert!(
                                e < 4e-6,
                                "{path:?} n {n} periodic {per} kernel {k}: {e:.2e}"
                            );
                        }
                        cases += 1;
                    }
                }
            }
        }
        eprintln!(
            "f32 kernels against f64 on {cases} lists: worst |Δ|/Σ|term| AVX2 {:.2e}, AVX-512 \
             {:.2e} (tol 4e-6; paths {paths:?})",
            worst[0], worst[1]
        );
    }
}

/// Branch `gwalk4`: the AVX-512 close-list push and the periodic group size limit.
mod gwalk4 {
    use super::super::groups::{active_prefix, select, GroupRule, PARTIAL_RULE};
    use super::uniform;
    use crate::neighbours::tree::Tree;
    use crate::neighbours::Domain;
    use crate::vec3::Vec3;

    /// `pairs::avx512::push_leaf` appends exactly what `Parts32::push::<true>` does for each
    /// particle at its per-axis minimum image from c: every field bit for bit, on leaves of 1 to
    /// 10 particles (the 8-lane body and every tail), open and periodic axes, offsets past ±L/2
    /// both ways, appended to lists of every length mod 8.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn leaf_push_is_the_scalar_push_bit_for_bit() {
        use super::super::pairs::{avx512, Parts32};
        if !avx512::detected() {
            eprintln!("no AVX-512 on this CPU: nothing to compare");
            return;
        }
        let wrap = |d: f64, l: f64, p: bool| {
            if p {
                super::super::walk::wrap1::<true>(d, l)
            } else {
                d
            }
        };
        let mut s = 11u64;
        let mut cases = 0;
        for case in 0..600 {
            let periodic = case % 2 == 1;
            // Axis 1 open even in the periodic cases (l = 0 there).
            let l: Vec3 = if periodic { [1.0, 0.0, 0.7] } else { [0.0; 3] };
            let c: Vec3 = [uniform(&mut s), uniform(&mut s), uniform(&mut s)];
            let il = 1.0 / (0.01 + 0.3 * uniform(&mut s));
            let im = 1.0 / (1.0 + uniform(&mut s));
            let pre = case % 8;
            let len = 1 + (case / 8) % 10;
            let pts: Vec<Vec3> = (0..pre + len)
                .map(|_| {
                    [
                        uniform(&mut s),
                        2.0 * uniform(&mut s) - 1.0,
                        0.7 * uniform(&mut s),
                    ]
                })
                .collect();
            let m: Vec<f64> = (0..pre + len).map(|_| uniform(&mut s)).collect();
            let h: Vec<f64> = (0..pre + len).map(|_| 0.05 * uniform(&mut s)).collect();
            let (mut a, mut b) = (Parts32::default(), Parts32::default());
            for j in 0..pre + len {
                let d = [
                    wrap(pts[j][0] - c[0], l[0], periodic),
                    wrap(pts[j][1] - c[1], l[1], periodic),
                    wrap(pts[j][2] - c[2], l[2], periodic),
                ];
                a.push::<true>(d, m[j], h[j], il, im);
                if j < pre {
                    b.push::<true>(d, m[j], h[j], il, im);
                }
            }
            let r = pre..pre + len;
            type Push = unsafe fn(&mut Parts32, &[Vec3], &[f64], &[f64], Vec3, Vec3, f64, f64);
            let push: Push = if periodic {
                avx512::push_leaf::<true>
            } else {
                avx512::push_leaf::<false>
            };
            // SAFETY: AVX-512 F and DQ detected above; three slices of one range.
            unsafe { push(&mut b, &pts[r.clone()], &m[r.clone()], &h[r], c, l, il, im) };
            assert_eq!(a.len(), b.len());
            a.pad::<true>();
            b.pad::<true>();
            for (u, v) in [
                (&a.x, &b.x),
                (&a.y, &b.y),
                (&a.z, &b.z),
                (&a.m, &b.m),
                (&a.h, &b.h),
            ] {
                assert_eq!(u.len(), v.len());
                for (p, q) in u.iter().zip(v.iter()) {
                    assert_eq!(p.to_bits(), q.to_bits(), "case {case}");
                }
            }
            cases += 1;
        }
        eprintln!("{cases} leaf pushes equal the scalar pushes bit for bit");
    }

    /// A periodic sphere-in-box (a dense clump and a sparse background, as the collapse's):
    /// the groups with a size limit are leaves or no larger than it, and they cover exactly the
    /// active particles the unlimited groups cover, each once; some unlimited group is larger
    /// than the limit (the case is exercised), for the node rule with all particles active and
    /// the partial rule with every 5th.
    #[test]
    fn size_limited_groups_cover_the_same_particles() {
        let d = Domain::periodic_box([0.0; 3], [1.0; 3]);
        let mut s = 5u64;
        let (nc, nb) = (3000, 300);
        let mut x = Vec::new();
        for _ in 0..nc {
            let mut p = [0.0; 3];
            for k in 0..3 {
                p[k] = 0.5 + 0.08 * (uniform(&mut s) + uniform(&mut s) + uniform(&mut s) - 1.5);
            }
            x.push(p);
        }
        for _ in 0..nb {
            x.push([uniform(&mut s), uniform(&mut s), uniform(&mut s)]);
        }
        let n = x.len();
        let m = vec![1.0 / n as f64; n];
        let h: Vec<f64> = (0..n).map(|i| if i < nc { 0.01 } else { 0.15 }).collect();
        let tree = Tree::build(&x, &m, &h, &d).unwrap();
        let quarter = 0.25;
        for (rule, every) in [(GroupRule::Nodes, 1), (PARTIAL_RULE, 5)] {
            let mut slot = vec![u32::MAX; n];
            for (k, &i) in tree.order.iter().enumerate() {
                if (i as usize).is_multiple_of(every) {
                    slot[k] = i;
                }
            }
            let count = active_prefix(&slot);
            let free = select(&tree, &count, 32, rule, f64::INFINITY);
            let cut = select(&tree, &count, 32, rule, quarter);
            assert!(free.iter().any(|&k| tree.nodes[k as usize].size > quarter));
            assert!(cut.len() > free.len());
            let cover = |g: &[u32]| {
                let mut seen = vec![0u8; n];
                let mut end = 0;
                for &k in g {
                    let nd = &tree.nodes[k as usize];
                    assert!(nd.start >= end, "groups in tree order, disjoint");
                    end = nd.end;
                    assert!(count[nd.end as usize] > count[nd.start as usize]);
                    for p in nd.start..nd.end {
                        seen[p as usize] += 1;
                    }
                }
                (0..n)
                    .filter(|&p| slot[p] != u32::MAX)
                    .map(|p| seen[p])
                    .collect::<Vec<_>>()
            };
            assert!(cover(&free).iter().all(|&c| c == 1));
            assert!(cover(&cut).iter().all(|&c| c == 1));
            for &k in &cut {
                let nd = &tree.nodes[k as usize];
                assert!(nd.is_leaf() || nd.size <= quarter);
            }
            eprintln!(
                "{rule:?}: {} groups, {} with the size limit L/4",
                free.len(),
                cut.len()
            );
        }
    }
}
