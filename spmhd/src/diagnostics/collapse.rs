//! What a collapse run watches (issue 13; spec `collapse.md` §6): per step ρ_max with |B| and η of
//! the densest particle, the conserved energy E_cons, the angular momentum and the momentum
//! ([`Monitors`], the step log's columns), and over the run the threshold-crossing times, the
//! change of E_cons and L_z and the particle-step count ([`CollapseMonitor`], the `result` lines).
use super::thresholds::Thresholds;
use super::{energies, Energies};
use crate::error::Result;
use crate::setups::sphere_in_box::CodeUnits;
use crate::sph::barotropic::barotropic_energy;
use crate::sph::eos::Eos;
use crate::state::Particles;
use crate::vec3::{cross, norm2, Vec3};

/// One state's global quantities (code units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Monitors {
    /// The largest ρ over the particles (the stored summation density; with block steps the
    /// densest particle sits in the deepest bin and is active every substep).
    pub rho_max: f64,
    /// Its index, |B| and (η_O, η_H, η_A) there (zeros without MHD / non-ideal terms).
    pub i_rho_max: usize,
    pub b_at_rho_max: f64,
    pub eta_at_rho_max: [f64; 3],
    /// E_cons = E_kin + E_mag + E_pot + Σ m u + Σ m u_b(ρ): with Phantom's barotropic EOS the last
    /// term is its energy (spec §6.2), which makes E_cons conserved without dissipation; with an
    /// adiabatic EOS Σ m u is E_therm; isothermal laws add nothing (E_cons is then not conserved).
    pub e_cons: f64,
    /// Σ m r × v about the origin (Phantom's `angtot` is its norm).
    pub l: Vec3,
    /// |Σ m v|.
    pub momentum: f64,
}

/// The densest particle's part of [`Monitors`] (ρ_max, its index, |B| and η there; the sums
/// E_cons, L and |Σ m v| left zero): one parallel maximum, what the stop condition and the
/// threshold record need after every substep.
pub fn densest(p: &Particles) -> Monitors {
    use rayon::prelude::*;
    let mut m = Monitors::default();
    // The first particle of the largest ρ > 0 (NaN never wins), as a serial `r > max` scan.
    if let Some((r, i)) = p
        .rho
        .par_iter()
        .enumerate()
        .with_min_len(4096)
        .filter(|&(_, &r)| r > 0.0)
        .map(|(i, &r)| (r, i))
        .reduce_with(|a, b| {
            if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
                b
            } else {
                a
            }
        })
    {
        m.rho_max = r;
        m.i_rho_max = i;
    }
    if let Some(mhd) = p.mhd.as_ref() {
        m.b_at_rho_max = norm2(mhd.b[m.i_rho_max]).sqrt();
        if let Some(eta) = mhd.eta.get(m.i_rho_max) {
            m.eta_at_rho_max = *eta;
        }
    }
    m
}

/// [`Monitors`] of `p` with its energies `e`; the error names a particle whose density the
/// barotropic EOS refuses.
pub fn monitors(p: &Particles, e: &Energies, eos: &Eos) -> Result<Monitors> {
    let mut m = densest(p);
    let baro = match eos {
        Eos::PhantomBarotropic(b) => Some(b.build()?),
        _ => None,
    };
    // [m r × v, m v, m u_b(ρ) (NaN where the EOS refuses ρ)], summed in particle order.
    let (mut mom, mut ub) = ([0.0; 3], 0.0);
    super::fold_terms(
        p.len(),
        |i| {
            let (mi, c, v) = (p.m[i], cross(p.x[i], p.v[i]), p.v[i]);
            let ub = baro
                .as_ref()
                .map_or(0.0, |b| b.u_b(p.rho[i]).map_or(f64::NAN, |u| mi * u));
            [
                mi * c[0],
                mi * c[1],
                mi * c[2],
                mi * v[0],
                mi * v[1],
                mi * v[2],
                ub,
            ]
        },
        |[l0, l1, l2, p0, p1, p2, u]| {
            m.l[0] += l0;
            m.l[1] += l1;
            m.l[2] += l2;
            mom[0] += p0;
            mom[1] += p1;
            mom[2] += p2;
            ub += u;
        },
    );
    m.momentum = norm2(mom).sqrt();
    if let Some(b) = baro.as_ref().filter(|_| ub.is_nan()) {
        // The serial sum names the first particle with a bad density.
        ub = barotropic_energy(b, &p.m, &p.rho)?;
    }
    m.e_cons = e.kinetic + e.magnetic + e.potential + e.thermal + ub;
    Ok(m)
}

/// [`monitors`] with the energies computed here.
pub fn monitors_of(p: &Particles, eos: &Eos) -> Result<Monitors> {
    monitors(p, &energies(p), eos)
}

/// Exponents N of the `t_rho_max_1e-N` lines (17 … 11) and of the `B_at_rho_max_1e-N` lines.
pub const T_EXPONENTS: std::ops::RangeInclusive<i32> = 11..=17;
pub const B_EXPONENTS: std::ops::RangeInclusive<i32> = 11..=14;

/// The run-long record of a collapse: threshold crossings in t/t_ff (ρ in g cm⁻³, |B| in gauss),
/// E_cons and L_z at the start, particle-steps.
#[derive(Clone, Debug)]
pub struct CollapseMonitor {
    pub t_ff: f64,
    pub units: CodeUnits,
    pub thresholds: Thresholds,
    pub e_cons0: f64,
    pub lz0: f64,
    pub particle_steps: u64,
    /// The latest state's monitors.
    pub last: Monitors,
    /// Time and monitors of the latest synchronised state (every step with global timesteps; a
    /// dt_max interval end with block timesteps, where no particle holds a prediction and every
    /// stored φ is current): E_cons and L_z are taken there.
    pub synced: (f64, Monitors),
}

impl CollapseMonitor {
    /// Starts at state `m0` (time `t0`, code units).
    pub fn new(t_ff: f64, units: CodeUnits, t0: f64, m0: &Monitors) -> Self {
        let mut c = CollapseMonitor {
            t_ff,
            units,
            thresholds: Thresholds::new(T_EXPONENTS.rev()),
            e_cons0: m0.e_cons,
            lz0: m0.l[2],
            particle_steps: 0,
            last: *m0,
            synced: (t0, *m0),
        };
        c.record(t0, m0, 0, true);
        c
    }

    /// One step that evaluated `active` particles and ended at time t with monitors m
    /// (`synchronised`: every particle at t, see [`CollapseMonitor::synced`]).
    pub fn record(&mut self, t: f64, m: &Monitors, active: usize, synchronised: bool) {
        if synchronised {
            self.synced = (t, *m);
        }
        self.thresholds.record(
            t / self.t_ff,
            m.rho_max * self.units.density(),
            m.b_at_rho_max * self.units.umagfd,
        );
        self.particle_steps += active as u64;
        self.last = *m;
    }

    /// The run-long part for a dump's run record.
    pub fn run_record(&self) -> crate::io::dump::CollapseRecord {
        crate::io::dump::CollapseRecord {
            e_cons0: self.e_cons0,
            lz0: self.lz0,
            particle_steps: self.particle_steps,
            thresholds: self.thresholds.clone(),
            synced: Some((self.synced.0, self.synced.1.e_cons, self.synced.1.l[2])),
        }
    }

    /// Continue the record of a run restarted from a dump: its start values, crossings and
    /// particle-steps replace those of the restart state.
    pub fn restore(&mut self, r: &crate::io::dump::CollapseRecord) {
        self.e_cons0 = r.e_cons0;
        self.lz0 = r.lz0;
        self.particle_steps = r.particle_steps;
        self.thresholds = r.thresholds.clone();
        // A dump inside a dt_max interval: E_cons and L_z stay those of its last interval end
        // (older dumps do not hold them: the restart state's are kept).
        if let Some((t, e, lz)) = r.synced {
            self.synced.0 = t;
            self.synced.1.e_cons = e;
            self.synced.1.l[2] = lz;
        }
    }

    /// ρ_max in g cm⁻³ of the latest state.
    pub fn rho_max_cgs(&self) -> f64 {
        self.last.rho_max * self.units.density()
    }

    /// The `result …` lines (issue 13); a threshold not reached prints `not reached`, a CPU time
    /// the platform does not give `unavailable`.
    pub fn result_lines(&self, cpu_s: Option<f64>) -> Vec<String> {
        let th = &self.thresholds;
        let at = |n: i32| th.exponents.iter().position(|&k| k == n);
        let mut out = Vec::new();
        for n in T_EXPONENTS.rev() {
            out.push(match at(n).and_then(|k| th.t[k]) {
                Some(t) => format!("result t_rho_max_1e-{n} = {t:.6}"),
                None => format!("result t_rho_max_1e-{n} = not reached"),
            });
        }
        for n in B_EXPONENTS.rev() {
            out.push(match at(n).and_then(|k| th.b[k]) {
                Some(b) => format!("result B_at_rho_max_1e-{n} = {b:.6e}"),
                None => format!("result B_at_rho_max_1e-{n} = not reached"),
            });
        }
        let (t_sync, s) = &self.synced;
        let lz_rel = if self.lz0 != 0.0 {
            (s.l[2] - self.lz0) / self.lz0
        } else {
            s.l[2]
        };
        out.push(format!(
            "result E_cons_change = {:.6e}",
            s.e_cons - self.e_cons0
        ));
        out.push(format!("result Lz_change_rel = {lz_rel:.6e}"));
        out.push(format!(
            "result E_cons_Lz_at_t_over_tff = {:.6}",
            t_sync / self.t_ff
        ));
        out.push(format!("result particle_steps = {}", self.particle_steps));
        out.push(match cpu_s {
            Some(c) => format!("result cpu_s = {c:.3}"),
            None => "result cpu_s = unavailable".to_string(),
        });
        out
    }
}

/// CPU time of this process (user + system, all threads) \[s\]; None where not available.
pub fn process_cpu_seconds() -> Option<f64> {
    #[cfg(unix)]
    {
        let mut ru = std::mem::MaybeUninit::<libc::rusage>::zeroed();
        // SAFETY: getrusage writes a full rusage into the pointer it is given.
        let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, ru.as_mut_ptr()) };
        if rc != 0 {
            return None;
        }
        // SAFETY: rc == 0, so the struct was filled.
        let ru = unsafe { ru.assume_init() };
        let s = |t: libc::timeval| t.tv_sec as f64 + 1e-6 * t.tv_usec as f64;
        Some(s(ru.ru_utime) + s(ru.ru_stime))
    }
    #[cfg(not(unix))]
    {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gravity::problems::uniform;
    use crate::scene::Scene;
    use crate::simulation::Simulation;

    /// The parallel terms with in-order sums give the serial loops' sums bit for bit.
    #[test]
    fn sums_are_the_serial_loops_bit_for_bit() {
        let text = include_str!("../../../examples/scenes/collapse_ideal_8k.toml");
        let sim = Simulation::new(Scene::from_toml(text).unwrap()).unwrap();
        let mut p = sim.particles.clone();
        assert!(
            p.len() > 2 * 4096,
            "both halves of the parallel split are exercised"
        );
        let mut s = 11;
        let n = p.len();
        let mhd = p.mhd.as_mut().unwrap();
        for i in 0..n {
            for d in 0..3 {
                p.v[i][d] = uniform(&mut s) - 0.5;
                mhd.b[i][d] = (uniform(&mut s) - 0.5) * if i % 7 == 0 { 1e-9 } else { 1.0 };
            }
            mhd.divb[i] = uniform(&mut s) - 0.5;
            p.rho[i] *= 1.0 + 1e3 * uniform(&mut s);
        }
        let e = energies(&p);
        let (mut kin, mut mag, mut dmean, mut dmax, mut cnt) = (0.0, 0.0, 0.0, 0.0f64, 0usize);
        let mhd = p.mhd.as_ref().unwrap();
        let bmax2 = mhd.b.iter().map(|b| norm2(*b)).fold(0.0, f64::max);
        for i in 0..p.len() {
            kin += 0.5 * p.m[i] * norm2(p.v[i]);
            let b2 = norm2(mhd.b[i]);
            mag += 0.5 * p.m[i] * b2 / p.rho[i];
            if b2 > 1e-12 * bmax2 && b2 > 0.0 {
                let d = p.h[i] * mhd.divb[i].abs() / b2.sqrt();
                dmean += d;
                dmax = dmax.max(d);
                cnt += 1;
            }
        }
        assert!(cnt < p.len());
        assert_eq!(e.kinetic.to_bits(), kin.to_bits());
        assert_eq!(e.magnetic.to_bits(), mag.to_bits());
        assert_eq!(e.divb_mean.to_bits(), (dmean / cnt as f64).to_bits());
        assert_eq!(e.divb_max.to_bits(), dmax.to_bits());

        let eos = &sim.scene.physics.eos;
        let m = monitors(&p, &e, eos).unwrap();
        let (mut rmax, mut imax) = (0.0, 0);
        let (mut l, mut mom) = ([0.0; 3], [0.0; 3]);
        for i in 0..p.len() {
            if p.rho[i] > rmax {
                (rmax, imax) = (p.rho[i], i);
            }
            let c = cross(p.x[i], p.v[i]);
            for d in 0..3 {
                l[d] += p.m[i] * c[d];
                mom[d] += p.m[i] * p.v[i][d];
            }
        }
        let Eos::PhantomBarotropic(b) = eos else {
            panic!("the 8k collapse is barotropic")
        };
        let ub = barotropic_energy(&b.build().unwrap(), &p.m, &p.rho).unwrap();
        assert_eq!((m.rho_max, m.i_rho_max), (rmax, imax));
        assert_eq!(m.l.map(f64::to_bits), l.map(f64::to_bits));
        assert_eq!(m.momentum.to_bits(), norm2(mom).sqrt().to_bits());
        let e_cons = e.kinetic + e.magnetic + e.potential + e.thermal + ub;
        assert_eq!(m.e_cons.to_bits(), e_cons.to_bits());

        // A refused density is named as by the serial sum.
        p.rho[5000] = -1.0;
        p.rho[6000] = f64::NAN;
        let err = monitors(&p, &energies(&p), eos).unwrap_err().to_string();
        assert!(err.contains("5000"), "{err}");
    }
}
