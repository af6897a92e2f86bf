//! A run's state as a Phantom full dump ([`super::phantom::GasDump`], spec `collapse.md` §5.4):
//! block 1 `iorig`, `x y z vx vy vz pressure` (f64), `h alpha divv poten` (f32); block 4 `Bx By Bz
//! psi` (f64, ψ/c_h as evolved), with non-ideal terms `eta_{OR} eta_{HE} eta_{AD} ne/n` (code
//! units), then `divB curlBx curlBy curlBz` (f32); header with Phantom's tags: units (udist,
//! umass, utime, umagfd), hfact, massoftype, time, dtmax, polyk/polyk2 (RK2 = 1.5 K), ieos 8 for
//! the barotropic law, the box bounds and Bextz. Restarts use the exact dumps of [`super::dump`];
//! this file is for the field's readers (sarracen, splash).
//!
//! `ne/n` is n_e/n_gas of nicil at the particle's stored (ρ, T, B) and warm-start state
//! (`Nicil::coefficients`, NICIL's `icall = 2`), with n_gas = ρ/(μ_cold m_p); 0 without the network.
use super::phantom::{
    GasDump, GasSlices, MhdSlices, NonIdealSlices, PhantomDump, RunValues, Units,
};
use crate::config::nonideal::EtaSource;
use crate::config::{Physics, Viscosity};
use crate::error::{invalid, Result};
use crate::neighbours::Domain;
use crate::nonideal::eta::temperature;
use crate::setups::sphere_in_box::CodeUnits;
use crate::sph::eos::Eos;
use crate::state::Particles;
use crate::vec3::norm2;
use rayon::prelude::*;

/// Header values beyond what the particles and physics give.
#[derive(Clone, Copy, Debug)]
pub struct DumpInfo {
    pub time: f64,
    /// The current longest step (Phantom's dtmax); 0 if none.
    pub dtmax: f64,
    /// Phantom's `rhozero` (the cloud's ρ0; 0 if none).
    pub rhozero: f64,
    /// Header `Bextx, Bexty, Bextz`.
    pub bext: [f64; 3],
    pub units: CodeUnits,
}

/// n_e/n_gas per particle from the stored network state (module docs); None without the network.
fn electron_fraction(p: &Particles, physics: &Physics) -> Result<Option<Vec<f64>>> {
    let Some(ni) = physics.mhd.as_ref().and_then(|m| m.nonideal.as_ref()) else {
        return Ok(None);
    };
    let EtaSource::Network { mu, .. } = &ni.eta else {
        return Ok(None);
    };
    let Some(m) = p.mhd.as_ref() else {
        return Ok(None);
    };
    let Some(net) = m.network.as_ref() else {
        return Ok(None);
    };
    let (Some(obj), true) = (net.nicil.as_ref(), net.states.len() == p.len()) else {
        return Ok(None);
    };
    let mu = mu.unwrap_or_else(nicil::constants::mu_cold);
    let u = ni.units;
    let (ud, ub) = (u.density(), u.b());
    let res: Vec<std::result::Result<f64, String>> = (0..p.len())
        .into_par_iter()
        .map(|i| {
            let rc = p.rho[i] * ud;
            let t = temperature(p.pressure[i] / p.rho[i], &u, mu);
            let bg = norm2(m.b[i]).sqrt() * ub;
            let mut st = net.states[i].clone();
            obj.coefficients(rc, t, bg, &mut st)
                .map(|o| if o.n_gas > 0.0 { o.n_e / o.n_gas } else { 0.0 })
                .map_err(|e| format!("particle {i} (rho = {rc:e} g/cm3, T = {t:e} K): {e}"))
        })
        .collect();
    res.into_iter()
        .collect::<std::result::Result<Vec<f64>, String>>()
        .map(Some)
        .map_err(|e| invalid("ne/n", "nicil", &e))
}

/// The Phantom dump of state `p` (module docs). Particles must share one mass (Phantom stores
/// one per type); the error names the first that differs.
pub fn phantom_dump(
    p: &Particles,
    domain: &Domain,
    physics: &Physics,
    info: &DumpInfo,
) -> Result<PhantomDump> {
    let (polyk, polyk2, ieos) = match &physics.eos {
        Eos::PhantomBarotropic(b) => {
            let e = b.build()?;
            (e.polyk(), e.polyk2(), 8)
        }
        Eos::Isothermal { cs } => (cs * cs, 0.0, 1),
        Eos::Barotropic { cs0, .. } => (cs0 * cs0, 0.0, 8),
        Eos::Adiabatic { .. } => (0.0, 0.0, 2),
    };
    let gamma = match physics.eos {
        Eos::Adiabatic { gamma } => gamma,
        _ => 1.0,
    };
    let alpha_max = match physics.viscosity {
        Viscosity::CullenDehnen { alpha_max, .. } => alpha_max,
        Viscosity::Constant { alpha, .. } => alpha,
        Viscosity::None => 0.0,
    };
    let alphab = match physics.mhd.as_ref().map(|m| &m.resistivity) {
        Some(crate::config::Resistivity::Price2018 { alpha_b }) => *alpha_b,
        Some(crate::config::Resistivity::TriccoPrice2013 { alpha_max })
        | Some(crate::config::Resistivity::TriccoPrice2013Averaged { alpha_max }) => *alpha_max,
        _ => 0.0,
    };
    let cu = info.units;
    let run = RunValues {
        time: info.time,
        dtmax: info.dtmax,
        gamma,
        polyk,
        polyk2,
        rhozero: info.rhozero,
        hfact: physics.hfact(),
        tolh: physics.tol_h,
        alpha: alpha_max,
        alphau: physics.conductivity.unwrap_or(0.0),
        alphab,
        ieos,
        bounds: [
            domain.lo[0],
            domain.hi[0],
            domain.lo[1],
            domain.hi[1],
            domain.lo[2],
            domain.hi[2],
        ],
        bext: info.bext,
        units: Units {
            udist: cu.udist,
            umass: cu.umass,
            utime: cu.utime,
        },
        version: format!("spmhd-{}", env!("CARGO_PKG_VERSION")),
        ..RunValues::default()
    };
    let ne = electron_fraction(p, physics)?;
    let zeros = vec![0.0; p.len()];
    let poten: Vec<f64> = match p.gravity.as_ref() {
        Some(g) => p.m.iter().zip(&g.phi).map(|(m, f)| 0.5 * m * f).collect(),
        None => Vec::new(),
    };
    let extra: Vec<(&str, &[f64])> = Vec::new();
    let mhd = p.mhd.as_ref().map(|m| MhdSlices {
        b: &m.b,
        psi: m.cleaning.as_ref().map(|c| &c.psi[..]),
        divb: &m.divb,
        curlb: &m.curlb,
        nonideal: (m.eta.len() == p.len()).then(|| NonIdealSlices {
            eta: &m.eta,
            ne_over_n: ne.as_deref().unwrap_or(&zeros),
        }),
    });
    let mut d = GasDump::build(
        &run,
        &GasSlices {
            x: &p.x,
            v: &p.v,
            h: &p.h,
            mass: &p.m,
            itype: None,
            pressure: Some(&p.pressure),
            alpha: (p.alpha.len() == p.len()).then_some(&p.alpha[..]),
            divv: Some(&p.divv),
            mhd,
            sinks: None,
            extra: &extra,
        },
    )?;
    if !poten.is_empty() {
        // Phantom's per-particle potential energy (`poten`, real*4), after divv as Phantom writes it.
        d.blocks[0].push(
            "poten",
            super::phantom::Values::Real4(poten.iter().map(|&x| x as f32).collect()),
        )?;
    }
    Ok(d)
}
