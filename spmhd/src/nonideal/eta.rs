//! η per particle: the code-unit laws and the nicil driver (module docs of [`crate::nonideal`]).
use crate::config::nonideal::{EtaSource, NonIdeal, Units};
use crate::error::{invalid, Result, SpmhdError};
use crate::state::{NetworkState, Particles};
use crate::vec3::*;
use rayon::prelude::*;
use std::sync::Arc;

/// Gas temperature from the equation of state for nicil: T = μ m_p (P/ρ)_cgs / k_B.
///
/// The proton mass, as Phantom's EOS module (its temperature coefficient is m_p/k_B times the
/// velocity unit squared, `eos.f90`) and NICIL (which never uses m_H or the atomic mass unit,
/// nicil.md §1); collapse.md §2 writes "m_H" for the same factor. m_H = 1.00784 m_p would give
/// T 0.78 % higher.
pub fn temperature(p_over_rho_code: f64, units: &Units, mu: f64) -> f64 {
    mu * nicil::constants::M_P * p_over_rho_code * units.velocity().powi(2) / nicil::constants::K_B
}

/// Semi-constant and constant laws in code units: (η_O, η_H, η_A) at ρ and |B|.
#[inline]
pub fn eta_code_law(src: &EtaSource, rho: f64, bmag: f64) -> [f64; 3] {
    match *src {
        EtaSource::SemiConstant { c_or, c_he, c_ad } => [
            c_or.unwrap_or(0.0),
            c_he.map(|c| c * bmag).unwrap_or(0.0),
            c_ad.map(|c| c * bmag * bmag / rho).unwrap_or(0.0),
        ],
        EtaSource::Constant {
            eta_ohm,
            eta_hall,
            eta_ambi,
        } => [
            eta_ohm.unwrap_or(0.0),
            eta_hall.unwrap_or(0.0),
            eta_ambi.unwrap_or(0.0),
        ],
        EtaSource::Network { .. } => [0.0; 3],
    }
}

/// Particles per chunk of the network-η loop at most: the unit of parallel work and of one
/// [`nicil::Table::eta_batch`]. Chunks hold only the particles that need η, and a small set
/// (a partial block substep) is cut finer, down to [`ETA_CHUNK_MIN`], so that every thread gets
/// a share: with chunks of all particles, the few active ones of a deep bin sat in one or two
/// chunks and so on one thread.
const ETA_CHUNK: usize = 256;
/// Particles per chunk of the network-η loop at least.
const ETA_CHUNK_MIN: usize = 8;

/// Compute η (code units) for every particle into `p.mhd.eta`, once per derivative evaluation after
/// the density pass and the equation of state (ρ, B, P are current). Network mode solves the
/// ionisation with each particle's warm start (or, with a `table`, interpolates inside it); an error
/// names the particle and its ρ, T, B.
///
/// The exact solve writes into one [`nicil::Output`] per chunk of particles (`update_into`: the same
/// solve as `update`, without a 384-byte result built and moved per particle).
///
/// With `needed` (block timesteps), only the particles marked there get a new η: the active ones
/// and every particle in an active one's force list, which is all the force loop reads. Phantom
/// evaluates η for all particles every substep (collapse.md §4.2 step 4); the others' η is never
/// read before they are active or neighbours of an active particle again, where it is renewed.
pub fn update_eta(p: &mut Particles, ni: &NonIdeal, needed: Option<&[bool]>) -> Result<()> {
    let skip = |i: usize| needed.is_some_and(|nd| !nd[i]);
    let n = p.len();
    let rho = &p.rho;
    let pressure = &p.pressure;
    let Some(m) = p.mhd.as_mut() else {
        return Ok(());
    };
    let b = &m.b;
    match &ni.eta {
        EtaSource::Network {
            nicil: cfg,
            mu,
            table,
        } => {
            let net = m.network.get_or_insert_with(NetworkState::default);
            if net.nicil.is_none() {
                let obj = nicil::Nicil::new((**cfg).clone()).map_err(|e| {
                    invalid("physics.mhd.nonideal.eta.nicil", "table", &e.to_string())
                })?;
                net.nicil = Some(Arc::new(obj));
            }
            let obj = net.nicil.clone().unwrap();
            if net.states.len() != n {
                net.states = (0..n).map(|_| obj.new_state()).collect();
            }
            let table = table.as_ref().map(|t| t.get(&obj)).transpose()?;
            let mu = mu.unwrap_or_else(nicil::constants::mu_cold);
            let u = ni.units;
            let (ud, ub, ue) = (u.density(), u.b(), u.eta());
            let named = |i: usize, (rc, t, bg): (f64, f64, f64), e: nicil::NicilError| {
                invalid(
                    &format!("particle {i} (rho = {rc:e} g/cm3, T = {t:e} K, B = {bg:e} G)"),
                    "nicil",
                    &e.to_string(),
                )
            };
            let inputs = |i: usize| {
                let t = temperature(pressure[i] / rho[i], &u, mu);
                (rho[i] * ud, t, norm2(b[i]).sqrt() * ub)
            };
            let code = |e: nicil::Eta| Some([e.ohm / ue, e.hall / ue, e.ambi / ue]);
            // The particles that need η, in index order, with their warm states.
            let mut work: Vec<(usize, &mut nicil::Ionisation)> = net
                .states
                .iter_mut()
                .enumerate()
                .filter(|(i, _)| !skip(*i))
                .collect();
            let chunk =
                (work.len() / (8 * rayon::current_num_threads())).clamp(ETA_CHUNK_MIN, ETA_CHUNK);
            // Chunks of particles: the table's ones in one `eta_batch` (bit-identical to `eta` per
            // point, several points in flight), the others solved exactly, warm.
            type Res = std::result::Result<Option<[f64; 3]>, SpmhdError>;
            let res: Vec<(usize, Res)> = work
                .par_chunks_mut(chunk)
                // One chunk per task (`force::FORCE_TASK` says why).
                .with_max_len(1)
                .flat_map_iter(|part| {
                    let mut res: Vec<(usize, Res)> =
                        part.iter().map(|(i, _)| (*i, Ok(None))).collect();
                    let mut batch = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
                    // One nicil result per chunk, filled in place by the exact solve.
                    let mut out = nicil::Output::default();
                    for (k, (i, st)) in part.iter_mut().enumerate() {
                        let i = *i;
                        let x = inputs(i);
                        match table {
                            // Table mode inside the table; the exact solve, warm, outside it.
                            Some(tb) if tb.covers(x.0, x.1) => {
                                batch.0.push(k);
                                batch.1.push(x.0);
                                batch.2.push(x.1);
                                batch.3.push(x.2);
                            }
                            _ => {
                                res[k].1 = obj
                                    .update_into(x.0, x.1, x.2, st, &mut out)
                                    .map(|()| code(out.eta))
                                    .map_err(|e| named(i, x, e))
                            }
                        }
                    }
                    if let (Some(tb), false) = (table, batch.0.is_empty()) {
                        let (ks, r, t, bg) = &batch;
                        let mut out = vec![nicil::Eta::default(); ks.len()];
                        let ok = tb.eta_batch(r, t, bg, &mut out).is_ok();
                        for (n, &k) in ks.iter().enumerate() {
                            // After a failure, each point on its own (the same η, and every error).
                            let e = if ok {
                                Ok(out[n])
                            } else {
                                tb.eta(r[n], t[n], bg[n])
                            };
                            let i = res[k].0;
                            res[k].1 = e.map(code).map_err(|e| named(i, inputs(i), e));
                        }
                    }
                    res
                })
                .collect();
            for (i, r) in res {
                if let Some(e) = r? {
                    m.eta[i] = e;
                }
            }
        }
        src => {
            m.eta
                .par_iter_mut()
                .enumerate()
                .filter(|(i, _)| !skip(*i))
                .for_each(|(i, e)| *e = eta_code_law(src, rho[i], norm2(b[i]).sqrt()));
        }
    }
    Ok(())
}
