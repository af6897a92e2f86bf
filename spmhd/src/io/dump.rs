//! Snapshot dumps that restart a run exactly.
//!
//! Binary, little-endian: magic `SPMHDDMP`, version u32, then time, the seven timestep limits (f64: Courant, force, cleaning, Ohmic, Hall, ambipolar, diffusion), step (u64),
//! the domain, presence flags, and every evolved per-particle array including the rates of the last force
//! evaluation (the KDK leapfrog's first kick uses them). Version 3 adds what non-ideal runs need to
//! continue bitwise: the per-particle η of the last evaluation, the nicil warm-start ionisation
//! state of each particle (network η), and for split (STS/RKL2) runs the last evaluation's neighbour
//! list and dt_diff, which the first split update of the continued run uses. Version 2 dumps (no
//! such sections) are still read; their η and ionisation restart from a re-evaluation / cold.
//! Version 4 adds, for block-timestep runs, the scheduler (dt_max, the interval start t0, the
//! substep counter, every particle's bin), each particle's mid-step time t_mid and own step, and
//! the dynamic-dt_max state: with the stored rates that is all the block leapfrog carries between
//! substeps, so a restart from a dump inside a dt_max interval continues bitwise.
//! Version 5 adds, for self-gravity runs, each particle's stored field, φ and ζ and E_pot: with
//! block timesteps an inactive particle's values are from its last active step and cannot be
//! re-derived, and with global steps the velocity iteration re-adds the stored field; and, with
//! block timesteps, the positions the gravity tree was built from (its substeps refit that tree):
//! both continue bitwise from them.
//! Version 6 adds the run record ([`RunRecord`]): the accumulated error samples and worst values,
//! particle-steps, CPU seconds so far and a collapse's threshold crossings, E_cons and L_z at the
//! start, so that the `error` and `result` lines of a restarted run cover the whole run.
//! Version 7 adds to a collapse's record the time, E_cons and L_z of the last synchronised state, so
//! that a run restarted from a dump inside a dt_max interval reports E_cons and L_z there (not at
//! the restart's own, partly predicted state) until its next interval end.
//! Written to `<path>.tmp`, synced, then renamed, so an interrupted write never leaves a truncated
//! dump under the final name.
use crate::error::{Result, SpmhdError};
use crate::neighbours::{Domain, NeighbourList};
use crate::state::{Cleaning, Magnetic, NetworkState, Particles, SelfGravity, SplitCache, Thermal};
use crate::timestep::bins::DynamicDtMax;
use crate::timestep::Timesteps;
use crate::vec3::Vec3;
use std::path::Path;

const MAGIC: &[u8; 8] = b"SPMHDDMP";
const VERSION: u32 = 7;
/// Oldest version this build reads.
const OLDEST: u32 = 2;
const HAS_ENERGY: u64 = 1;
const HAS_MHD: u64 = 2;
const HAS_CLEANING: u64 = 4;
const HAS_ETA: u64 = 8;
const HAS_NETWORK: u64 = 16;
const HAS_SPLIT: u64 = 32;
const HAS_BLOCK: u64 = 64;
const HAS_GRAVITY: u64 = 128;
const HAS_RECORD: u64 = 256;

/// The block-timestep state of a run (`integrate::block`): the scheduler's parts
/// (`BlockSteps::parts`), each particle's mid-step time and own step, the dynamic dt_max.
#[derive(Clone, Debug, PartialEq)]
pub struct BlockDump {
    pub dt_max: f64,
    pub t0: f64,
    pub frac: u64,
    pub bins: Vec<u8>,
    pub t_mid: Vec<f64>,
    pub dt_own: Vec<f64>,
    pub dynamic: Option<DynamicDtMax>,
}

/// What a run has accumulated since its start (not derivable from the state): the setup's error
/// samples (name, Σ d², count) and worst values, particle-steps, CPU seconds, and a collapse's
/// record.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunRecord {
    pub tracked: Vec<(String, f64, u64)>,
    pub worst: Vec<(String, f64)>,
    pub particle_steps: u64,
    pub cpu_s: f64,
    pub collapse: Option<CollapseRecord>,
}

/// The part of a collapse monitor that spans the run (`diagnostics::collapse::CollapseMonitor`).
#[derive(Clone, Debug, PartialEq)]
pub struct CollapseRecord {
    pub e_cons0: f64,
    pub lz0: f64,
    pub particle_steps: u64,
    pub thresholds: crate::diagnostics::thresholds::Thresholds,
    /// (t, E_cons, L_z) of the last synchronised state (version ≥ 7).
    pub synced: Option<(f64, f64, f64)>,
}

/// Everything a dump holds.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    pub time: f64,
    pub dt_next: Timesteps,
    pub step: u64,
    pub domain: Domain,
    pub particles: Particles,
    /// Block timesteps only.
    pub block: Option<BlockDump>,
    pub record: Option<RunRecord>,
}

struct W(Vec<u8>);
impl W {
    fn f(&mut self, x: f64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn u(&mut self, x: u64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    fn s(&mut self, v: &[f64]) {
        self.u(v.len() as u64);
        for &x in v {
            self.f(x);
        }
    }
    fn str(&mut self, s: &str) {
        self.u(s.len() as u64);
        self.0.extend_from_slice(s.as_bytes());
    }
    fn v(&mut self, v: &[Vec3]) {
        self.u(v.len() as u64);
        for x in v {
            for &c in x {
                self.f(c);
            }
        }
    }
}

struct R<'a> {
    b: &'a [u8],
    at: usize,
    path: &'a str,
}
impl R<'_> {
    fn err(&self, why: &str) -> SpmhdError {
        SpmhdError::Dump {
            path: self.path.into(),
            why: format!("{why} at byte {}", self.at),
        }
    }
    fn take(&mut self, n: usize) -> Result<&[u8]> {
        if self.at + n > self.b.len() {
            return Err(self.err("truncated"));
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn f(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn u(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    fn len(&mut self) -> Result<usize> {
        let n = self.u()? as usize;
        if n > (self.b.len() - self.at) / 8 {
            return Err(self.err("array length larger than the file"));
        }
        Ok(n)
    }
    fn s(&mut self) -> Result<Vec<f64>> {
        let n = self.len()?;
        (0..n).map(|_| self.f()).collect()
    }
    fn str(&mut self) -> Result<String> {
        let n = self.u()? as usize;
        let bytes = self.take(n)?.to_vec();
        String::from_utf8(bytes).map_err(|_| self.err("a name in the run record is not UTF-8"))
    }
    fn v(&mut self) -> Result<Vec<Vec3>> {
        let n = self.len()?;
        (0..n)
            .map(|_| Ok([self.f()?, self.f()?, self.f()?]))
            .collect()
    }
}

/// A borrowed view of a simulation's state for [`write`](fn@write) (no copy of the particles).
#[derive(Clone, Copy, Debug)]
pub struct SnapshotRef<'a> {
    pub time: f64,
    pub dt_next: Timesteps,
    pub step: u64,
    pub domain: &'a Domain,
    pub particles: &'a Particles,
    pub block: Option<&'a BlockDump>,
    pub record: Option<&'a RunRecord>,
}

impl Snapshot {
    /// The view [`write`](fn@write) takes.
    pub fn view(&self) -> SnapshotRef<'_> {
        SnapshotRef {
            time: self.time,
            dt_next: self.dt_next,
            step: self.step,
            domain: &self.domain,
            particles: &self.particles,
            block: self.block.as_ref(),
            record: self.record.as_ref(),
        }
    }
}

pub fn write(path: &Path, snap: &SnapshotRef) -> Result<()> {
    let p = &snap.particles;
    let mut w = W(Vec::with_capacity(p.len() * 300));
    w.0.extend_from_slice(MAGIC);
    w.0.extend_from_slice(&VERSION.to_le_bytes());
    w.f(snap.time);
    w.f(snap.dt_next.courant);
    w.f(snap.dt_next.force);
    w.f(snap.dt_next.cleaning);
    w.f(snap.dt_next.ohmic);
    w.f(snap.dt_next.hall);
    w.f(snap.dt_next.ambipolar);
    w.f(snap.dt_next.diffusion);
    w.u(snap.step);
    for d in 0..3 {
        w.f(snap.domain.lo[d]);
        w.f(snap.domain.hi[d]);
        w.u(snap.domain.periodic[d] as u64);
    }
    let mhd = p.mhd.as_ref();
    let bit = |on: bool, b: u64| if on { b } else { 0 };
    let flags = bit(p.thermal.is_some(), HAS_ENERGY)
        | bit(mhd.is_some(), HAS_MHD)
        | bit(mhd.is_some_and(|m| m.cleaning.is_some()), HAS_CLEANING)
        | bit(mhd.is_some_and(|m| !m.eta.is_empty()), HAS_ETA)
        | bit(mhd.is_some_and(|m| m.network.is_some()), HAS_NETWORK)
        | bit(mhd.is_some_and(|m| m.split.is_some()), HAS_SPLIT)
        | bit(snap.block.is_some(), HAS_BLOCK)
        | bit(p.gravity.is_some(), HAS_GRAVITY)
        | bit(snap.record.is_some(), HAS_RECORD);
    w.u(flags);
    for v in [&p.x, &p.v, &p.a, &p.curlv] {
        w.v(v);
    }
    for s in [
        &p.m,
        &p.h,
        &p.rho,
        &p.omega,
        &p.divv,
        &p.pressure,
        &p.cs,
        &p.alpha,
        &p.ddivvdt,
        &p.alpha_loc,
    ] {
        w.s(s);
    }
    let fixed: Vec<f64> = p.fixed.iter().map(|&f| f as u8 as f64).collect();
    w.s(&fixed);
    if let Some(t) = &p.thermal {
        w.s(&t.u);
        w.s(&t.dudt);
    }
    if let Some(m) = &p.mhd {
        for v in [&m.b_rho, &m.db_rho_dt, &m.b, &m.curlb] {
            w.v(v);
        }
        w.s(&m.divb);
        w.s(&m.gradb);
        if let Some(c) = &m.cleaning {
            w.s(&c.psi);
            w.s(&c.dpsidt);
        }
        if !m.eta.is_empty() {
            w.v(&m.eta);
        }
        if let Some(net) = &m.network {
            w.u(net.states.len() as u64);
            for st in &net.states {
                w.s(&st.network);
                w.f(st.n_e_thermal);
                let (gave, (r, t)) = match st.gave_up_at {
                    Some(rt) => (1, rt),
                    None => (0, (0.0, 0.0)),
                };
                w.u(gave);
                w.f(r);
                w.f(t);
            }
        }
        if let Some(sp) = &m.split {
            w.f(sp.dt_diff);
            w.u(sp.list.start.len() as u64);
            for &k in &sp.list.start {
                w.u(k as u64);
            }
            w.u(sp.list.j.len() as u64);
            for &j in &sp.list.j {
                w.0.extend_from_slice(&j.to_le_bytes());
            }
        }
    }
    if let Some(g) = &p.gravity {
        w.v(&g.accel);
        w.s(&g.phi);
        w.s(&g.zeta);
        w.f(g.e_pot);
        w.v(&g.built_at);
    }
    if let Some(b) = snap.block {
        w.f(b.dt_max);
        w.f(b.t0);
        w.u(b.frac);
        let bins: Vec<f64> = b.bins.iter().map(|&n| n as f64).collect();
        w.s(&bins);
        w.s(&b.t_mid);
        w.s(&b.dt_own);
        match &b.dynamic {
            Some(d) => {
                w.u(1);
                for x in [d.dratio, d.dt_max_max, d.dt_max_min, d.rho_old] {
                    w.f(x);
                }
            }
            None => w.u(0),
        }
    }
    if let Some(rec) = snap.record {
        write_record(&mut w, rec);
    }
    super::write_atomically(path, &w.0)
}

fn write_record(w: &mut W, rec: &RunRecord) {
    w.u(rec.tracked.len() as u64);
    for (name, s2, n) in &rec.tracked {
        w.str(name);
        w.f(*s2);
        w.u(*n);
    }
    w.u(rec.worst.len() as u64);
    for (name, v) in &rec.worst {
        w.str(name);
        w.f(*v);
    }
    w.u(rec.particle_steps);
    w.f(rec.cpu_s);
    match &rec.collapse {
        None => w.u(0),
        Some(c) => {
            w.u(1);
            w.f(c.e_cons0);
            w.f(c.lz0);
            w.u(c.particle_steps);
            let th = &c.thresholds;
            w.u(th.exponents.len() as u64);
            for k in 0..th.exponents.len() {
                w.f(th.exponents[k] as f64);
                for x in [th.t[k], th.b[k]] {
                    w.u(x.is_some() as u64);
                    w.f(x.unwrap_or(0.0));
                }
            }
            w.u(th.last.is_some() as u64);
            let (a, b, l) = th.last.unwrap_or_default();
            for x in [a, b, l] {
                w.f(x);
            }
            w.u(c.synced.is_some() as u64);
            let (t, e, lz) = c.synced.unwrap_or_default();
            for x in [t, e, lz] {
                w.f(x);
            }
        }
    }
}

fn read_record(r: &mut R, ver: u32) -> Result<RunRecord> {
    let n = r.len()?;
    let mut tracked = Vec::with_capacity(n);
    for _ in 0..n {
        tracked.push((r.str()?, r.f()?, r.u()?));
    }
    let n = r.len()?;
    let mut worst = Vec::with_capacity(n);
    for _ in 0..n {
        worst.push((r.str()?, r.f()?));
    }
    let particle_steps = r.u()?;
    let cpu_s = r.f()?;
    let collapse = match r.u()? {
        0 => None,
        _ => {
            let (e_cons0, lz0, steps) = (r.f()?, r.f()?, r.u()?);
            let n = r.len()?;
            let mut th = crate::diagnostics::thresholds::Thresholds::new(std::iter::empty());
            for _ in 0..n {
                th.exponents.push(r.f()? as i32);
                let mut opt = || -> Result<Option<f64>> {
                    let on = r.u()? != 0;
                    let x = r.f()?;
                    Ok(on.then_some(x))
                };
                let (t, b) = (opt()?, opt()?);
                th.t.push(t);
                th.b.push(b);
            }
            let on = r.u()? != 0;
            let last = (r.f()?, r.f()?, r.f()?);
            th.last = on.then_some(last);
            let synced = if ver >= 7 {
                let on = r.u()? != 0;
                let s = (r.f()?, r.f()?, r.f()?);
                on.then_some(s)
            } else {
                None
            };
            Some(CollapseRecord {
                e_cons0,
                lz0,
                particle_steps: steps,
                thresholds: th,
                synced,
            })
        }
    };
    Ok(RunRecord {
        tracked,
        worst,
        particle_steps,
        cpu_s,
        collapse,
    })
}

pub fn read(path: &Path) -> Result<Snapshot> {
    let (bytes, name) = super::read_all(path)?;
    let mut r = R {
        b: &bytes,
        at: 0,
        path: &name,
    };
    if r.take(8)? != MAGIC {
        return Err(r.err("not an spmhd dump (bad magic)"));
    }
    let ver = u32::from_le_bytes(r.take(4)?.try_into().unwrap());
    if !(OLDEST..=VERSION).contains(&ver) {
        return Err(r.err(&format!(
            "version {ver}, this build reads versions {OLDEST} to {VERSION}"
        )));
    }
    let time = r.f()?;
    let dt_next = Timesteps {
        courant: r.f()?,
        force: r.f()?,
        cleaning: r.f()?,
        ohmic: r.f()?,
        hall: r.f()?,
        ambipolar: r.f()?,
        diffusion: r.f()?,
    };
    let step = r.u()?;
    let mut domain = Domain {
        lo: [0.0; 3],
        hi: [0.0; 3],
        periodic: [false; 3],
    };
    for d in 0..3 {
        domain.lo[d] = r.f()?;
        domain.hi[d] = r.f()?;
        domain.periodic[d] = r.u()? != 0;
    }
    let flags = r.u()?;
    let mut p = Particles {
        x: r.v()?,
        v: r.v()?,
        a: r.v()?,
        curlv: r.v()?,
        ..Default::default()
    };
    p.m = r.s()?;
    p.h = r.s()?;
    p.rho = r.s()?;
    p.omega = r.s()?;
    p.divv = r.s()?;
    p.pressure = r.s()?;
    p.cs = r.s()?;
    p.alpha = r.s()?;
    p.ddivvdt = r.s()?;
    p.alpha_loc = r.s()?;
    p.fixed = r.s()?.into_iter().map(|f| f != 0.0).collect();
    // Dumps are written by a running simulation, after the first derivs call.
    p.boundary_frozen = true;
    if flags
        & !(HAS_ENERGY
            | HAS_MHD
            | HAS_CLEANING
            | HAS_ETA
            | HAS_NETWORK
            | HAS_SPLIT
            | HAS_BLOCK
            | HAS_GRAVITY
            | HAS_RECORD)
        != 0
        || (ver < 3 && flags > HAS_ENERGY | HAS_MHD | HAS_CLEANING)
        || (ver < 4 && flags & HAS_BLOCK != 0)
        || (ver < 5 && flags & HAS_GRAVITY != 0)
        || (ver < 6 && flags & HAS_RECORD != 0)
    {
        return Err(r.err(&format!("unknown section flags {flags:#x}")));
    }
    if flags & HAS_ENERGY != 0 {
        p.thermal = Some(Thermal {
            u: r.s()?,
            dudt: r.s()?,
        });
    }
    if flags & HAS_MHD != 0 {
        let mut m = Magnetic {
            b_rho: r.v()?,
            db_rho_dt: r.v()?,
            b: r.v()?,
            curlb: r.v()?,
            divb: r.s()?,
            gradb: r.s()?,
            cleaning: None,
            eta: Vec::new(),
            network: None,
            split: None,
        };
        if flags & HAS_CLEANING != 0 {
            m.cleaning = Some(Cleaning {
                psi: r.s()?,
                dpsidt: r.s()?,
            });
        }
        if flags & HAS_ETA != 0 {
            m.eta = r.v()?;
        }
        if flags & HAS_NETWORK != 0 {
            let n = r.len()?;
            let mut states = Vec::with_capacity(n);
            for _ in 0..n {
                let network = r.s()?;
                let n_e_thermal = r.f()?;
                let gave = r.u()?;
                let rt = (r.f()?, r.f()?);
                states.push(nicil::Ionisation {
                    network,
                    n_e_thermal,
                    gave_up_at: (gave != 0).then_some(rt),
                });
            }
            m.network = Some(NetworkState {
                nicil: None,
                states,
            });
        }
        if flags & HAS_SPLIT != 0 {
            let dt_diff = r.f()?;
            let n = r.len()?;
            let start = (0..n)
                .map(|_| r.u().map(|k| k as usize))
                .collect::<Result<Vec<usize>>>()?;
            let nj = r.u()? as usize;
            if nj > (r.b.len() - r.at) / 4 {
                return Err(r.err("neighbour list longer than the file"));
            }
            let j: Vec<u32> = r
                .take(4 * nj)?
                .chunks_exact(4)
                .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
                .collect();
            if start.first() != Some(&0)
                || start.windows(2).any(|w| w[0] > w[1])
                || start.last() != Some(&nj)
            {
                return Err(r.err("neighbour list offsets inconsistent"));
            }
            m.split = Some(SplitCache {
                list: std::sync::Arc::new(NeighbourList { start, j }),
                dt_diff,
            });
        }
        p.mhd = Some(m);
    }
    if flags & HAS_GRAVITY != 0 {
        p.gravity = Some(SelfGravity {
            accel: r.v()?,
            phi: r.s()?,
            zeta: r.s()?,
            e_pot: r.f()?,
            built_at: r.v()?,
            tree: Default::default(),
        });
    }
    let mut block = None;
    if flags & HAS_BLOCK != 0 {
        let (dt_max, t0, frac) = (r.f()?, r.f()?, r.u()?);
        let bins = r.s()?.into_iter().map(|n| n as u8).collect::<Vec<u8>>();
        let t_mid = r.s()?;
        let dt_own = r.s()?;
        let dynamic = match r.u()? {
            0 => None,
            _ => Some(DynamicDtMax {
                dratio: r.f()?,
                dt_max_max: r.f()?,
                dt_max_min: r.f()?,
                rho_old: r.f()?,
            }),
        };
        let n = p.x.len();
        if bins.len() != n || t_mid.len() != n || dt_own.len() != n {
            return Err(r.err("block-timestep section does not match the particle count"));
        }
        block = Some(BlockDump {
            dt_max,
            t0,
            frac,
            bins,
            t_mid,
            dt_own,
            dynamic,
        });
    }
    let record = if flags & HAS_RECORD != 0 {
        Some(read_record(&mut r, ver)?)
    } else {
        None
    };
    if r.at != bytes.len() {
        return Err(r.err("trailing bytes"));
    }
    let n = p.x.len();
    if p.v.len() != n || p.m.len() != n || p.h.len() != n {
        return Err(r.err("array lengths disagree"));
    }
    if let Some(m) = &p.mhd {
        let bad_eta = !m.eta.is_empty() && m.eta.len() != n;
        let bad_net = m.network.as_ref().is_some_and(|net| net.states.len() != n);
        let bad_list = m.split.as_ref().is_some_and(|sp| {
            sp.list.start.len() != n + 1 || sp.list.j.iter().any(|&j| j as usize >= n)
        });
        if bad_eta || bad_net || bad_list {
            return Err(r.err("non-ideal sections do not match the particle count"));
        }
    }
    if let Some(g) = &p.gravity {
        let bad_built = !g.built_at.is_empty() && g.built_at.len() != n;
        if g.accel.len() != n || g.phi.len() != n || g.zeta.len() != n || bad_built {
            return Err(r.err("self-gravity section does not match the particle count"));
        }
    }
    Ok(Snapshot {
        time,
        dt_next,
        step,
        domain,
        particles: p,
        block,
        record,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Mhd, Physics};

    #[test]
    fn round_trip_and_damaged_files() {
        let ph = Physics {
            kernel: crate::kernel::KernelKind::Cubic,
            hfact: None,
            tol_h: 1e-4,
            eos: crate::sph::eos::Eos::Adiabatic { gamma: 1.4 },
            viscosity: crate::config::Viscosity::default(),
            conductivity: None,
            mhd: Some(Mhd::default()),
            gravity: None,
            neighbours: Default::default(),
        };
        let mut p = Particles::new(5, &ph);
        for i in 0..5 {
            p.x[i] = [i as f64 * 0.1, 0.2, -0.3];
            p.v[i] = [1.0 / (i as f64 + 1.0), 0.0, f64::MIN_POSITIVE];
            p.m[i] = 0.2;
            p.h[i] = 0.05 + i as f64 * 1e-17;
        }
        p.fixed = vec![true, false, false, true, false];
        p.boundary_frozen = true;
        let m = p.mhd.as_mut().unwrap();
        m.eta = (0..5).map(|i| [1e-3 * i as f64, -2.5, 7.0]).collect();
        m.network = Some(NetworkState {
            nicil: None,
            states: (0..5)
                .map(|i| nicil::Ionisation {
                    network: vec![1e-7 * i as f64; 12],
                    n_e_thermal: 3.0,
                    gave_up_at: (i == 2).then_some((1e-12, 30.0)),
                })
                .collect(),
        });
        p.gravity = Some(SelfGravity {
            accel: (0..5).map(|i| [-(i as f64), 1e-300, 3.5]).collect(),
            phi: (0..5).map(|i| -1.0 / (i as f64 + 0.3)).collect(),
            zeta: (0..5).map(|i| 1e-5 * i as f64).collect(),
            e_pot: -0.73,
            built_at: (0..5).map(|i| [0.1 * i as f64, -0.2, 1e-9]).collect(),
            tree: Default::default(),
        });
        let snap = Snapshot {
            time: 0.125,
            dt_next: Timesteps {
                courant: 1e-3,
                force: f64::INFINITY,
                cleaning: 2e-3,
                ohmic: 4e-3,
                hall: f64::INFINITY,
                ambipolar: 5e-3,
                diffusion: 4e-3,
            },
            step: 7,
            domain: Domain::periodic_box([0.0; 3], [1.0; 3]),
            particles: p,
            block: None,
            record: Some(RunRecord {
                tracked: vec![("rho".into(), 2.5e-7, 11)],
                worst: vec![("E_tot_rel".into(), 3e-4), ("Lz_rel".into(), 0.0)],
                particle_steps: 123_456,
                cpu_s: 17.25,
                collapse: Some(CollapseRecord {
                    e_cons0: -0.113,
                    lz0: 2.5e-3,
                    particle_steps: 99,
                    thresholds: {
                        let mut th =
                            crate::diagnostics::thresholds::Thresholds::new((11..=17).rev());
                        th.record(0.1, 2e-18, 1e-5);
                        th.record(0.3, 3e-17, 2e-5);
                        th
                    },
                    synced: Some((0.25, -0.112, 2.51e-3)),
                }),
            }),
        };
        let dir = std::env::temp_dir().join(format!("spmhd-dump-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("d.bin");
        write(&path, &snap.view()).unwrap();
        assert!(
            !path.with_extension("tmp").exists(),
            "temporary file left behind"
        );
        let back = read(&path).unwrap();
        assert_eq!(back, snap, "round trip is not exact");
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 5]).unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(
            e.contains("d.bin") && (e.contains("truncated") || e.contains("larger than the file")),
            "{e}"
        );
        let mut bad = bytes.clone();
        bad[0] = b'X';
        std::fs::write(&path, &bad).unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("bad magic"), "{e}");
        eprintln!(
            "dump: exact round trip of {} bytes; truncated and bad-magic files rejected",
            bytes.len()
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
