//! Self-gravitating isolated spheres as scene problems (ICs in [`super::collapse_ics`]), both in
//! an open box (no periodic axis: isolated gravity), both needing `[physics.gravity]`:
//!
//! * `freefall` — the uniform sphere (M, R from the table; G from `[physics.gravity]`) started at
//!   rest. "Pressure-free" is the scene's choice of EOS: `examples/scenes/freefall.toml` uses an
//!   isothermal c_s = 1e-3 (thermal/gravitational energy ~ 1e-6) and no artificial viscosity.
//!   Errors against `reference::freefall` at the current time: `rho_c_rel` = |ρ_c/ρ(t) − 1| with
//!   ρ_c the mean SPH density of the innermost [`central_count`] particles about the centre of
//!   mass (a mean over ≥ 32 particles, so no single particle's lattice noise decides it), and
//!   `r_shell_rel`, the worst over ten shells of equal initial mass of |Σr_i(t)/Σr_i(0) − r(t)/r₀|
//!   / (r(t)/r₀) (Lagrangian: each particle keeps its index, its r_i(0) from the rebuilt ICs).
//! * `evrard` — Evrard (1988): ρ = M/(2πR² r), u = 0.05 GM/R, adiabatic (the scene's γ = 5/3).
//!   `E_tot_rel` = max over the steps of |E(t) − E(0)|/|E(0)| with E = E_kin + E_th + E_pot
//!   (through the bounce), tracked by [`super::Problem::worst`].
use super::collapse_ics::{evrard, uniform_sphere, EvrardParams, UniformSphereParams};
use super::sphere_in_box::IcParticles;
use super::Problem;
use crate::config::Physics;
use crate::diagnostics::{energies, Energies};
use crate::error::{invalid, Result};
use crate::neighbours::Domain;
use crate::reference::freefall;
use crate::state::Particles;
use crate::vec3::{norm2, sub};
use serde::{Deserialize, Serialize};

/// Particles averaged for the central density: max(32, N/100).
pub fn central_count(n: usize) -> usize {
    (n / 100).max(32).min(n)
}

/// An open box around a sphere of radius R (the box only sizes the neighbour grid).
fn open_domain(radius: f64) -> Domain {
    Domain {
        lo: [-radius; 3],
        hi: [radius; 3],
        periodic: [false; 3],
    }
}

fn require_gravity(physics: &Physics, setup: &str) -> Result<f64> {
    match &physics.gravity {
        Some(g) => Ok(g.g),
        None => Err(invalid(
            "physics.gravity",
            "absent",
            &format!("the {setup} setup is a self-gravitating sphere"),
        )),
    }
}

/// IcParticles → Particles with the scene's storage; u where the EOS evolves it.
pub(crate) fn to_particles(ic: &IcParticles, physics: &Physics) -> Particles {
    let n = ic.len();
    let mut p = Particles::new(n, physics);
    p.x.clone_from(&ic.pos);
    p.v.clone_from(&ic.vel);
    p.m.clone_from(&ic.mass);
    p.h.clone_from(&ic.h);
    if let (Some(t), Some(u)) = (p.thermal.as_mut(), ic.u.as_ref()) {
        t.u.clone_from(u);
    }
    p
}

fn centre_of_mass(p: &Particles) -> [f64; 3] {
    let mut c = [0.0; 3];
    let mut mt = 0.0;
    for (x, m) in p.x.iter().zip(&p.m) {
        for d in 0..3 {
            c[d] += m * x[d];
        }
        mt += m;
    }
    c.map(|v| v / mt)
}

/// Mean ρ of the innermost [`central_count`] particles about the centre of mass.
pub fn central_density(p: &Particles) -> f64 {
    let c = centre_of_mass(p);
    let mut r: Vec<(f64, f64)> =
        p.x.iter()
            .zip(&p.rho)
            .map(|(x, &rho)| (norm2(sub(*x, c)), rho))
            .collect();
    r.sort_by(|a, b| a.0.total_cmp(&b.0));
    let k = central_count(p.len());
    r[..k].iter().map(|v| v.1).sum::<f64>() / k as f64
}

/// The pressure-free collapse of a uniform sphere (module docs).
// No deny_unknown_fields here (serde does not combine it with flatten): the flattened
// parameter struct rejects unknown keys itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Freefall {
    #[serde(flatten)]
    pub sphere: UniformSphereParams,
}

impl Freefall {
    fn ics(&self) -> Result<IcParticles> {
        Ok(uniform_sphere(&self.sphere)?.0)
    }
    /// The analytic collapse (ρ₀ = 3M/4πR³).
    pub fn reference(&self, g: f64) -> Result<freefall::UniformCollapse> {
        let s = &self.sphere;
        freefall::UniformCollapse::new(
            s.mass / (4.0 / 3.0 * std::f64::consts::PI * s.radius.powi(3)),
            g,
        )
    }
    /// Worst relative error of the ten equal-mass Lagrangian shells (module docs).
    pub fn shell_error(&self, p: &Particles, t: f64, g: f64) -> Result<f64> {
        Ok(self.shell_errors(p, t, g)?.into_iter().fold(0.0, f64::max))
    }
    /// Relative error of each of the ten equal-mass Lagrangian shells' Σr_i(t)/Σr_i(0) against
    /// the analytic r(t)/r₀, innermost first.
    pub fn shell_errors(&self, p: &Particles, t: f64, g: f64) -> Result<Vec<f64>> {
        let ic = self.ics()?;
        let want = self.reference(g)?.shell_radius(1.0, t)?;
        let c = centre_of_mass(p);
        let mut r0: Vec<(f64, usize)> = ic
            .pos
            .iter()
            .enumerate()
            .map(|(i, x)| (norm2(*x).sqrt(), i))
            .collect();
        r0.sort_by(|a, b| a.0.total_cmp(&b.0));
        let n = r0.len();
        let mut errs = Vec::with_capacity(10);
        for s in 0..10 {
            let band = &r0[s * n / 10..(s + 1) * n / 10];
            // Σ r_i(t)/Σ r_i(0): a particle near the centre (r_i(0) → 0) cannot dominate.
            let now: f64 = band
                .iter()
                .map(|&(_, i)| norm2(sub(p.x[i], c)).sqrt())
                .sum();
            let then: f64 = band.iter().map(|&(r, _)| r).sum();
            let mean = now / then;
            errs.push((mean / want - 1.0).abs());
        }
        Ok(errs)
    }
}

impl Problem for Freefall {
    fn validate(&self) -> Result<()> {
        uniform_sphere(&UniformSphereParams {
            np: 1,
            ..self.sphere.clone()
        })
        .map(|_| ())
    }
    fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        require_gravity(physics, "freefall")?;
        Ok((
            to_particles(&self.ics()?, physics),
            open_domain(self.sphere.radius),
        ))
    }
    fn errors(&self, p: &Particles, t: f64, _: &Energies, ph: &Physics) -> Vec<(String, f64)> {
        let g = ph.gravity.as_ref().map_or(1.0, |g| g.g);
        let Ok(refc) = self.reference(g) else {
            return Vec::new();
        };
        let mut e = Vec::new();
        if let Ok(rho) = refc.central_density(t) {
            e.push((
                "rho_c_rel".to_string(),
                (central_density(p) / rho - 1.0).abs(),
            ));
        }
        if let Ok(s) = self.shell_error(p, t, g) {
            e.push(("r_shell_rel".to_string(), s));
        }
        e.push(("t_over_tff".to_string(), t / refc.t_ff));
        e
    }
}

/// The Evrard (1988) adiabatic collapse (module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evrard {
    #[serde(flatten)]
    pub sphere: EvrardParams,
}

/// |E(t) − E(0)|/|E(0)| with E = E_kin + E_th + E_mag + E_pot.
pub fn energy_error(p: &Particles, initial: &Energies) -> f64 {
    (energies(p).total - initial.total).abs() / initial.total.abs()
}

impl Problem for Evrard {
    fn validate(&self) -> Result<()> {
        evrard(&EvrardParams {
            np: 1,
            ..self.sphere.clone()
        })
        .map(|_| ())
    }
    fn build(&self, physics: &Physics) -> Result<(Particles, Domain)> {
        require_gravity(physics, "evrard")?;
        if !physics.eos.has_energy() {
            return Err(invalid(
                "physics.eos",
                "no energy equation",
                "the Evrard collapse is adiabatic (eos type = \"adiabatic\")",
            ));
        }
        Ok((
            to_particles(&evrard(&self.sphere)?.0, physics),
            open_domain(self.sphere.radius),
        ))
    }
    fn worst(&self, p: &Particles, initial: &Energies) -> Vec<(&'static str, f64)> {
        vec![("E_tot_rel", energy_error(p, initial))]
    }
    fn errors(&self, p: &Particles, _: f64, initial: &Energies, _: &Physics) -> Vec<(String, f64)> {
        vec![("E_tot_rel_end".to_string(), energy_error(p, initial))]
    }
}
