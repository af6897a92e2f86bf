//! Isolated spheres for the collapse tests (spec `collapse.md` §8): a uniform sphere (the
//! pressure-free collapse, `reference::freefall`; with Ω > 0 the rotating isolated variant) and the
//! Evrard (1988) sphere ρ = M/(2πR² r), M = R = G = 1, u = 0.05 GM/R, γ = 5/3.
//!
//! Both start from Phantom's close-packed lattice sphere (`sphere_in_box::lattice_sphere`: the
//! smallest lattice with at least the requested count), equal masses m = M/N, then a
//! centre-of-mass reset. The Evrard profile comes from **radial stretching in mass coordinate**:
//! a point at r₀ on the uniform sphere (enclosed mass fraction (r₀/R)³) moves along its radius to
//! the r with the same fraction of the Evrard mass, M(r)/M = (r/R)², i.e.
//! r = R (r₀/R)^{3/2}. The map is exact for the enclosed mass, so the stretched set inherits
//! the lattice's (sub-Poisson) counting noise. The rotation v = Ω ẑ × r is applied after the
//! reset, to every particle.
use crate::error::{invalid, Result};
use crate::setups::sphere_in_box::{lattice_sphere, IcParticles};
use crate::vec3::{norm2, scale};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

fn np_default() -> usize {
    10_000
}
fn one() -> f64 {
    1.0
}
fn hfact() -> f64 {
    1.2
}
fn evrard_u() -> f64 {
    0.05
}
fn evrard_gamma() -> f64 {
    5.0 / 3.0
}

/// A uniform isolated sphere: `np` requested particles (the lattice gives the smallest count
/// ≥ np), mass, radius, solid-body Ω about +z, optional uniform u (None: no thermal energy,
/// the pressure-free case).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UniformSphereParams {
    #[serde(default = "np_default")]
    pub np: usize,
    #[serde(default = "one")]
    pub mass: f64,
    #[serde(default = "one")]
    pub radius: f64,
    #[serde(default)]
    pub omega: f64,
    #[serde(default)]
    pub u: Option<f64>,
    #[serde(default = "hfact")]
    pub hfact: f64,
}

impl Default for UniformSphereParams {
    fn default() -> Self {
        toml::from_str("").expect("all fields have defaults")
    }
}

/// The Evrard (1988) sphere: ρ = M/(2πR² r) for r < R, u = `u`·GM/R (0.05), γ = 5/3 (recorded
/// for the scene, not used here), G = 1, optional Ω (rotating variant).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvrardParams {
    #[serde(default = "np_default")]
    pub np: usize,
    #[serde(default = "one")]
    pub mass: f64,
    #[serde(default = "one")]
    pub radius: f64,
    /// u in units of GM/R.
    #[serde(default = "evrard_u")]
    pub u: f64,
    #[serde(default = "evrard_gamma")]
    pub gamma: f64,
    #[serde(default)]
    pub omega: f64,
    #[serde(default = "hfact")]
    pub hfact: f64,
}

impl Default for EvrardParams {
    fn default() -> Self {
        toml::from_str("").expect("all fields have defaults")
    }
}

/// What the tests and scenes compare against (G = 1).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IsolatedSphereDerived {
    pub n: usize,
    /// m = M/N.
    pub particle_mass: f64,
    /// Mean density M/(4πR³/3).
    pub rho_mean: f64,
    /// t_ff of the mean density, √(3π/(32 ρ̄)) (for the uniform sphere, its exact collapse time).
    pub t_ff: f64,
    /// Analytic E_pot: −(3/5)M²/R uniform, −(2/3)M²/R Evrard.
    pub e_pot: f64,
    /// Σ m u (0 without u).
    pub e_therm: f64,
    /// Analytic rotational energy ½ I Ω² and L_z = I Ω, I = (2/5)MR² uniform, (1/3)MR² Evrard.
    pub e_rot: f64,
    pub l_z: f64,
    /// Lattice spacing δ_n of the underlying uniform sphere.
    pub lattice_spacing: f64,
    /// Position shift of the centre-of-mass reset.
    pub com_shift: [f64; 3],
}

fn check_sphere(np: usize, mass: f64, radius: f64, omega: f64, hfact: f64) -> Result<()> {
    if np == 0 {
        return Err(invalid("np", np, "must be ≥ 1"));
    }
    for (k, v) in [("mass", mass), ("radius", radius), ("hfact", hfact)] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(invalid(k, v, "must be > 0 and finite"));
        }
    }
    if !omega.is_finite() {
        return Err(invalid("omega", omega, "must be finite"));
    }
    Ok(())
}

fn rotate(p: &mut IcParticles, omega: f64) {
    for (x, v) in p.pos.iter().zip(p.vel.iter_mut()) {
        *v = [-omega * x[1], omega * x[0], 0.0];
    }
}

/// The uniform sphere (module docs); h = h_fact δ_n, Phantom's lattice guess.
pub fn uniform_sphere(p: &UniformSphereParams) -> Result<(IcParticles, IsolatedSphereDerived)> {
    check_sphere(p.np, p.mass, p.radius, p.omega, p.hfact)?;
    if let Some(u) = p.u {
        if !(u >= 0.0 && u.is_finite()) {
            return Err(invalid("u", u, "must be ≥ 0 and finite"));
        }
    }
    let s = lattice_sphere(p.np, p.radius)?;
    let n = s.points.len();
    let m = p.mass / n as f64;
    let mut parts = IcParticles {
        pos: s.points,
        vel: vec![[0.0; 3]; n],
        mass: vec![m; n],
        h: vec![p.hfact * s.delta_lattice; n],
        b: None,
        u: p.u.map(|u| vec![u; n]),
    };
    let com_shift = parts.reset_centre_of_mass();
    rotate(&mut parts, p.omega);
    let rho_mean = p.mass / (4.0 / 3.0 * PI * p.radius.powi(3));
    let inertia = 0.4 * p.mass * p.radius * p.radius;
    let derived = IsolatedSphereDerived {
        n,
        particle_mass: m,
        rho_mean,
        t_ff: (3.0 * PI / (32.0 * rho_mean)).sqrt(),
        e_pot: -0.6 * p.mass * p.mass / p.radius,
        e_therm: p.u.unwrap_or(0.0) * p.mass,
        e_rot: 0.5 * inertia * p.omega * p.omega,
        l_z: inertia * p.omega,
        lattice_spacing: s.delta_lattice,
        com_shift,
    };
    Ok((parts, derived))
}

/// A power-law sphere ρ = (3 − p) M/(4π R^{3−p} r^p) for r < R (p < 3; p = 1 Evrard, p = 2 the
/// singular isothermal-like profile of issue 11's tree test), isolated, at rest or rotating.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PowerLawSphereParams {
    #[serde(default = "np_default")]
    pub np: usize,
    #[serde(default = "one")]
    pub mass: f64,
    #[serde(default = "one")]
    pub radius: f64,
    /// p in ρ ∝ r^{−p}.
    pub exponent: f64,
    #[serde(default)]
    pub omega: f64,
    #[serde(default = "hfact")]
    pub hfact: f64,
}

/// The power-law sphere by the mass-coordinate stretch: M(r)/M = (r/R)^{3−p} equated with the
/// lattice's (r₀/R)³ gives r = R (r₀/R)^{3/(3−p)} (module docs). The h guess scales the lattice's
/// h_fact δ_n by (ρ_lattice/ρ(r))^{1/3} = ((3/(3−p)) (r/R)^p)^{1/3}, floored at a tenth of it for
/// the innermost points (the density iteration converges it). No u.
/// Analytic: E_pot = −(3 − p)/(5 − 2p) M²/R (p < 5/2), I = (2/3)(3 − p)/(5 − p) M R².
pub fn power_law_sphere(p: &PowerLawSphereParams) -> Result<(IcParticles, IsolatedSphereDerived)> {
    check_sphere(p.np, p.mass, p.radius, p.omega, p.hfact)?;
    let q = p.exponent;
    if !(q < 3.0 && q.is_finite()) {
        return Err(invalid(
            "exponent",
            q,
            "ρ ∝ r^{-p} needs p < 3 (finite mass)",
        ));
    }
    let big_r = p.radius;
    let s = lattice_sphere(p.np, big_r)?;
    let n = s.points.len();
    let m = p.mass / n as f64;
    let h0 = p.hfact * s.delta_lattice;
    let stretch = 3.0 / (3.0 - q);
    let mut pos = Vec::with_capacity(n);
    let mut h = Vec::with_capacity(n);
    for x in &s.points {
        let r0 = norm2(*x).sqrt();
        if r0 == 0.0 {
            pos.push(*x);
            h.push(0.1 * h0);
            continue;
        }
        let r = big_r * (r0 / big_r).powf(stretch);
        pos.push(scale(*x, r / r0));
        h.push(h0 * (stretch * (r / big_r).powf(q)).cbrt().max(0.1));
    }
    let mut parts = IcParticles {
        pos,
        vel: vec![[0.0; 3]; n],
        mass: vec![m; n],
        h,
        b: None,
        u: None,
    };
    let com_shift = parts.reset_centre_of_mass();
    rotate(&mut parts, p.omega);
    let rho_mean = p.mass / (4.0 / 3.0 * PI * big_r.powi(3));
    let inertia = 2.0 / 3.0 * (3.0 - q) / (5.0 - q) * p.mass * big_r * big_r;
    let derived = IsolatedSphereDerived {
        n,
        particle_mass: m,
        rho_mean,
        t_ff: (3.0 * PI / (32.0 * rho_mean)).sqrt(),
        e_pot: if q < 2.5 {
            -(3.0 - q) / (5.0 - 2.0 * q) * p.mass * p.mass / big_r
        } else {
            f64::NEG_INFINITY
        },
        e_therm: 0.0,
        e_rot: 0.5 * inertia * p.omega * p.omega,
        l_z: inertia * p.omega,
        lattice_spacing: s.delta_lattice,
        com_shift,
    };
    Ok((parts, derived))
}

/// The Evrard sphere: [`power_law_sphere`] with p = 1 (r = R (r₀/R)^{3/2}), u = `u`·GM/R.
pub fn evrard(p: &EvrardParams) -> Result<(IcParticles, IsolatedSphereDerived)> {
    if !(p.u >= 0.0 && p.u.is_finite()) {
        return Err(invalid("u", p.u, "must be ≥ 0 and finite (units of GM/R)"));
    }
    if !(p.gamma > 1.0 && p.gamma.is_finite()) {
        return Err(invalid("gamma", p.gamma, "must be > 1"));
    }
    let (mut parts, mut derived) = power_law_sphere(&PowerLawSphereParams {
        np: p.np,
        mass: p.mass,
        radius: p.radius,
        exponent: 1.0,
        omega: p.omega,
        hfact: p.hfact,
    })?;
    let u = p.u * p.mass / p.radius;
    parts.u = Some(vec![u; parts.len()]);
    derived.e_therm = u * p.mass;
    Ok((parts, derived))
}

/// Evrard density ρ(r) = M/(2πR² r) inside R, 0 outside.
pub fn evrard_density(mass: f64, radius: f64, r: f64) -> f64 {
    if r < radius {
        mass / (2.0 * PI * radius * radius * r)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vec3::sub;

    /// Exact pairwise Σ_{a<b} −m_a m_b/|r_ab| (point masses, G = 1).
    fn direct_potential(p: &IcParticles) -> f64 {
        let n = p.len();
        let mut e = 0.0;
        for a in 0..n {
            let mut s = 0.0;
            for b in a + 1..n {
                s += p.mass[b] / norm2(sub(p.pos[a], p.pos[b])).sqrt();
            }
            e -= p.mass[a] * s;
        }
        e
    }

    #[test]
    fn uniform_sphere_mass_density_and_potential() {
        let (p, d) = uniform_sphere(&UniformSphereParams::default()).unwrap();
        println!(
            "uniform: N = {}, δ = {:.5}, COM shift {:?}",
            d.n, d.lattice_spacing, d.com_shift
        );
        assert!(d.n >= 10_000);
        assert!((p.total_mass() - 1.0).abs() < d.n as f64 * f64::EPSILON);
        assert!(p.u.is_none() && p.b.is_none());
        assert!(norm2(p.momentum()) == 0.0);
        // Point masses on a lattice against the continuum −(3/5)M²/R: the lattice sum misses
        // each particle's own cell, the Madelung-type offset +0.896 N m²/a_WS of a close-packed
        // lattice (a_WS = R N^{−1/3} the Wigner–Seitz radius), i.e. +1.49 N^{−2/3} relative;
        // the surface adds less than that again. Bound: 2 × 1.49 N^{−2/3}, and the sign.
        let e = direct_potential(&p);
        let rel = e / d.e_pot - 1.0;
        let madelung = 0.896 / 0.6 * (d.n as f64).powf(-2.0 / 3.0);
        println!(
            "E_pot lattice {e:.6} vs −3/5 = {:.6}: rel {rel:.3e} (Madelung estimate −{madelung:.3e})",
            d.e_pot
        );
        assert!(rel < 0.0 && rel.abs() < 2.0 * madelung);
    }

    #[test]
    fn rotating_uniform_sphere_angular_momentum() {
        let omega = 0.3;
        let (p, d) = uniform_sphere(&UniformSphereParams {
            omega,
            ..Default::default()
        })
        .unwrap();
        let l = p.angular_momentum();
        // L_z = (2/5) M R² Ω. The lattice sphere's edge is ragged on the scale δ: particles sit
        // anywhere within δ/2 of R, and I ∝ ∫ r⁴ dr puts weight 5 δr/R on a shell δr thick, so
        // 5(δ/2)/R bounds the discrepancy (physical bound; the measured one is far below it).
        // Treating the edge sites, N_surf ≈ 4π(R/δ)², as independent ±δ/2 displacements gives
        // the statistical estimate 2.5(δ/R)/√N_surf; asserted at 3σ.
        let bound = 2.5 * d.lattice_spacing;
        let n_surf = 4.0 * PI / d.lattice_spacing.powi(2);
        let sigma = bound / n_surf.sqrt();
        let err = l[2] / d.l_z - 1.0;
        println!(
            "L = {l:?}, L_z/((2/5)MR²Ω) − 1 = {err:.2e} (worst case {bound:.2e}, 3σ {:.2e})",
            3.0 * sigma
        );
        assert!(err.abs() < bound && err.abs() < 3.0 * sigma);
        // L_x, L_y = −Ω Σ m x z, −Ω Σ m y z: products of inertia, zero in the continuum and
        // edge noise on the lattice, bounded the same way relative to L_z.
        let lxy = l[0].hypot(l[1]) / l[2];
        println!("|L_xy|/L_z = {lxy:.2e}");
        assert!(lxy < 3.0 * sigma);
        // After the COM reset the rotation adds no net momentum beyond round-off:
        // Σ m (−Ω y, Ω x) = Ω M (−y_c, x_c) = 0.
        let mom = norm2(p.momentum()).sqrt();
        println!("|Σ m v| = {mom:.2e}");
        assert!(mom < 1e-14 * omega);
    }

    /// Binned density of a power-law sphere (M = R = 1) against ρ = (3 − p)/(4π r^p): equal-mass
    /// shells r_k = (k/K)^{1/(3−p)}, each expecting N/K particles; the measured density is compared
    /// with the exact shell average M_shell/V_shell. A lattice's count in a shell fluctuates less
    /// than Poisson, so 3/√(N/K) bounds the relative error.
    fn binned_profile_check(p: &IcParticles, d: &IsolatedSphereDerived, q: f64) {
        let k_bins = 10;
        let mut counts = vec![0usize; k_bins];
        for x in &p.pos {
            let k = (norm2(*x).sqrt().powf(3.0 - q) * k_bins as f64) as usize;
            if k < k_bins {
                counts[k] += 1;
            }
        }
        let expect = d.n as f64 / k_bins as f64;
        let bound = 3.0 / expect.sqrt();
        let edge = |k: usize| (k as f64 / k_bins as f64).powf(1.0 / (3.0 - q));
        for (k, c) in counts.iter().enumerate() {
            let (r1, r2) = (edge(k), edge(k + 1));
            let vol = 4.0 / 3.0 * PI * (r2.powi(3) - r1.powi(3));
            let rho_bin = *c as f64 * d.particle_mass / vol;
            let rho_exact = (r2.powf(3.0 - q) - r1.powf(3.0 - q)) / vol;
            let err = rho_bin / rho_exact - 1.0;
            let mid = 0.5 * (r1 + r2);
            println!(
                "p = {q}: shell {r1:.3}..{r2:.3}: ρ = {rho_bin:.5} vs {rho_exact:.5} \
                 ((3−p)/(4πr^p) at mid {:.5}), rel {err:+.2e} (bound {bound:.2e})",
                (3.0 - q) / (4.0 * PI * mid.powf(q))
            );
            assert!(err.abs() < bound, "shell {k}");
        }
    }

    #[test]
    fn power_law_r2_profile_and_inertia() {
        // ρ ∝ r^{-2} (issue 11's centrally condensed tree test set), rotating.
        let (p, d) = power_law_sphere(&PowerLawSphereParams {
            np: 10_000,
            mass: 1.0,
            radius: 1.0,
            exponent: 2.0,
            omega: 0.2,
            hfact: 1.2,
        })
        .unwrap();
        binned_profile_check(&p, &d, 2.0);
        // I = (2/9) M R² for p = 2. Edge raggedness: δ/2 in r₀ becomes (3/(3−p))δ/2 = 1.5δ in r
        // at the edge, and I ∝ ∫ r² dm, dm ∝ r^{2−p} dr, weights a shell dr by (5 − p) dr/R:
        // worst case 3·1.5δ/R = 4.5δ/R; 3σ over √N_surf asserted as for the uniform sphere.
        let lz = p.angular_momentum()[2];
        let err = lz / d.l_z - 1.0;
        let sigma = 4.5 * d.lattice_spacing / (4.0 * PI / d.lattice_spacing.powi(2)).sqrt();
        println!(
            "p = 2: L_z/(I Ω) − 1 = {err:.2e} (3σ {:.2e}), E_pot analytic {}",
            3.0 * sigma,
            d.e_pot
        );
        assert!(err.abs() < 3.0 * sigma);
        assert_eq!(d.e_pot, -1.0);
        assert!(power_law_sphere(&PowerLawSphereParams {
            exponent: 3.0,
            ..toml::from_str("exponent = 1.0").unwrap()
        })
        .is_err());
    }

    #[test]
    fn evrard_density_profile_and_energies() {
        let (p, d) = evrard(&EvrardParams::default()).unwrap();
        let n = d.n;
        assert!((p.total_mass() - 1.0).abs() < n as f64 * f64::EPSILON);
        assert!(p.u.as_ref().unwrap().iter().all(|u| *u == 0.05));
        assert!((d.e_therm - 0.05).abs() < 1e-15);
        let r: Vec<f64> = p.pos.iter().map(|x| norm2(*x).sqrt()).collect();
        let rmax = r.iter().cloned().fold(0.0, f64::max);
        println!(
            "Evrard: N = {n}, r_max = {rmax:.4}, COM shift {:?}",
            d.com_shift
        );
        // Radii never exceed R by more than the COM shift.
        assert!(rmax <= 1.0 + norm2(d.com_shift).sqrt() + 1e-12);
        binned_profile_check(&p, &d, 1.0);
        // Point-mass potential against −(2/3)GM²/R: the Madelung offset 0.896 m²/a per particle
        // with the local a = (3m/(4πρ))^{1/3} sums to 0.896 M² N^{−2/3}/R × ⟨ρ^{1/3}⟩/ρ̄^{1/3},
        // and ⟨ρ^{1/3}⟩ over dm = 2r dr is 1.2(2π)^{−1/3}, so the ratio is 1.2(2/3)^{1/3} = 1.048:
        // relative offset 1.048·0.896/(2/3)·N^{−2/3}. The stretch makes the lattice anisotropic
        // (radial/tangential spacing 1.5), which changes the constant by O(1): bound 2×, and
        // the sign.
        let e = direct_potential(&p);
        let rel = e / d.e_pot - 1.0;
        let madelung =
            1.2 * (2.0f64 / 3.0).cbrt() * 0.896 / (2.0 / 3.0) * (n as f64).powf(-2.0 / 3.0);
        println!("E_pot {e:.6} vs −2/3: rel {rel:.3e} (estimate −{madelung:.3e})");
        assert!(rel < 0.0 && rel.abs() < 2.0 * madelung);
    }

    #[test]
    fn rotating_evrard_angular_momentum() {
        let (p, d) = evrard(&EvrardParams {
            omega: 0.5,
            np: 5_000,
            ..Default::default()
        })
        .unwrap();
        let l = p.angular_momentum();
        // L_z = (1/3) M R² Ω for ρ ∝ 1/r (I = (2/3)∫ r² dm, dm = 2Mr dr/R²). The stretch maps the
        // ragged lattice edge (δ/2) to 1.5δ/2 in r, and r² dm ∝ r³ dr weights a shell dr by
        // 4 dr/R: worst case 3δ/R.
        // Statistical estimate as for the uniform sphere: that over √N_surf, 3σ asserted.
        let bound = 3.0 * d.lattice_spacing;
        let sigma = bound / (4.0 * PI / d.lattice_spacing.powi(2)).sqrt();
        let err = l[2] / d.l_z - 1.0;
        println!(
            "L_z = {:.6} vs (1/3)MR²Ω = {:.6}, rel {err:.2e} (worst case {bound:.2e}, 3σ {:.2e})",
            l[2],
            d.l_z,
            3.0 * sigma
        );
        assert!(err.abs() < bound && err.abs() < 3.0 * sigma);
        assert!(uniform_sphere(&UniformSphereParams {
            np: 0,
            ..Default::default()
        })
        .is_err());
        assert!(evrard(&EvrardParams {
            gamma: 1.0,
            ..Default::default()
        })
        .is_err());
        let q: EvrardParams = toml::from_str("np = 2000\nomega = 0.1").unwrap();
        assert_eq!((q.np, q.u, q.omega), (2000, 0.05, 0.1));
    }
}
