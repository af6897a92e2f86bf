//! Individual (block) timesteps: Phantom's leapfrog over power-of-two bins (`timestep::bins`,
//! collapse.md §4.1–4.3; Price et al. 2018 PASA 35 e031 §2.3.4). Between steps every evolved
//! variable y ∈ {v, u, B/ρ, ψ̃} holds its value predicted to the current time t,
//! y = y_mid + (t − t_mid) ẏ, with each particle's mid-step time t_mid and its rate ẏ from its last
//! force evaluation. One substep:
//! 1. every particle back to its mid-step value, y_mid = y + (t_mid − t) ẏ;
//! 2. the substep dt = dt_{n_max}; drift x += dt v_mid, h ← h (1 + dt ∇·v/3) (from dρ/dt = −ρ∇·v);
//! 3. predict every particle to t' = t + dt, y* = y_mid + (t' − t_mid) ẏ; an inactive particle's
//!    ρ follows its predicted h, ρ = m (h_fact/h)³; it keeps its Ω, ∇·B and J;
//! 4. evaluate the active set only (h–ρ iteration, gradients and force pairs), with the
//!    Cullen–Dehnen α of the active ones evolved over their step;
//! 5. their new bins from their own steps min(dt_C, dt_f, dt_ψ, dt_O, dt_H, dt_A) (the
//!    non-ideal limits enter the bins directly, as in Phantom) with the neighbour limiter;
//! 6. kick the active ones, y_mid += (t' − t_mid + ½ dt_new) ẏ_new, t_mid = t' + ½ dt_new;
//!    then y = y_mid + (t' − t_mid) ẏ for them (inactive ones already hold y* = that);
//! 7. close the substep (wake neighbours, update n_max, open the next interval).
//!
//! No velocity iteration (Phantom has none with individual steps). With `dtmax_dratio`, dt_max
//! changes at interval ends by Phantom's rule (`bins::DynamicDtMax`; it doubles only on the
//! doubled grid, so t_end and the dump times stay interval ends), never above the scene's dt_max.
//!
//! ## Split diffusion (`integrator` = "sts" | "rkl2") with bins
//! The Ohmic + ambipolar operator L is left out of the force loop and of the bins (which take
//! min(dt_C, dt_f, dt_ψ, dt_H): Hall stays explicit in them). Every particle is synchronised at
//! the ends of each dt_max interval Δ, and there the interval is Strang split,
//! D(Δ/2) B(Δ) D(Δ/2), with B(Δ) the block leapfrog over the interval and D(τ) = exp(τ L) for
//! B/ρ and u of all particles by AAG96 or RKL2 super-steps under the cap
//! ([`super::split::diffuse_cached`]), at fixed x with the neighbour list and
//! dt_diff = min(dt_O, dt_A) of the last evaluation of all particles:
//! * closing an interval (after step 7): D(Δ/2) of the full-step values y, the state that is
//!   sampled, dumped and ends a run;
//! * opening one (before step 1): D(Δ/2) with the new Δ (dynamic dt_max), then one evaluation
//!   of all particles, so that the first half kicks, every predicted y* and the saved y_mid of
//!   the interval start from rates of the diffused B and u (a kick with the rates of the
//!   undiffused state would leave an O(dt Δ ‖L‖) error per interval, first order). The bins set
//!   at the interval end are kept.
//!
//! Order 2 in Δ for the splitting (Strang, with RKL2 itself second order; AAG96 first order in
//! its super-step), whatever the bins, as the global leapfrog's K½ D(dt) drift K½: at a fixed
//! substep the difference between Δ and Δ/2 falls 3.75× and 3.86× per halving on the ambipolar
//! wave (`tests/block_sts.rs`); a first version with D(Δ) after the first half kicks (a Lie
//! split) had 6.5× the global RKL2 error there. Cost per
//! interval: one extra evaluation of all particles and two D(Δ/2), each k = ⌈Δ/(2 cap dt_diff)⌉
//! RKL2 super-steps of s stages ((s² + s − 2)/4 ≥ Δ/(2k dt_diff), so s ≈ 2√(Δ/(2k dt_diff))),
//! each stage one evaluation of L over all particles, in place of the Δ/dt_diff substeps of the
//! particles that dt_O, dt_A would put in deep bins. dt_diff is the minimum over all particles,
//! so one stiff particle sets the stage count of every sweep.
//! A dump (always at an interval start) holds the state after the closing D(Δ/2) with the split
//! cache, so a restart opens the next interval with the same values and list: it is bitwise.
use crate::config::{Physics, TimestepParams, Viscosity};
use crate::error::{invalid, Result};
use crate::evaluate::evaluate;
use crate::neighbours::Domain;
use crate::state::{ActiveSet, Particles};
use crate::timestep::bins::{BinError, BlockSteps, DynamicDtMax};
use crate::timestep::Timesteps;
use crate::vec3::*;
use rayon::prelude::*;

/// The scheduler and the per-particle times the block leapfrog needs between steps.
#[derive(Clone, Debug, PartialEq)]
pub struct BlockIntegrator {
    pub steps: BlockSteps,
    /// Each particle's mid-step time (the time its y_mid refers to).
    pub t_mid: Vec<f64>,
    pub dynamic: Option<DynamicDtMax>,
    active: Vec<usize>,
}

/// What one substep did.
#[derive(Clone, Copy, Debug)]
pub struct BlockStepInfo {
    /// The substep dt_{n_max}.
    pub dt: f64,
    /// The smallest limits over the active particles.
    pub limits: Timesteps,
    /// Active particles in this substep.
    pub active: usize,
    /// Shallowest and deepest occupied bin after the substep.
    pub bin_min: u8,
    pub bin_max: u8,
    pub density_iterations: usize,
    /// Evaluations of the split diffusion operator (nonzero only at interval ends with STS/RKL2).
    pub diffusion_evaluations: usize,
    /// Particles of the extra evaluation that opened an interval after its diffusion (0 or N).
    pub reevaluated: usize,
}

fn bin_err(e: BinError) -> crate::SpmhdError {
    invalid("block timesteps", "", &e.to_string())
}

/// y_i += s_i ẏ_i for the given particles, except boundary particles (never kicked).
fn shift(p: &mut Particles, idx: impl Iterator<Item = usize>, s: impl Fn(usize) -> f64) {
    for i in idx {
        if p.is_boundary(i) {
            continue;
        }
        let si = s(i);
        let a = p.a[i];
        axpy(&mut p.v[i], si, a);
        if let Some(t) = p.thermal.as_mut() {
            t.u[i] += si * t.dudt[i];
        }
        if let Some(m) = p.mhd.as_mut() {
            let d = m.db_rho_dt[i];
            axpy(&mut m.b_rho[i], si, d);
            if let Some(c) = m.cleaning.as_mut() {
                c.psi[i] += si * c.dpsidt[i];
            }
        }
    }
}

/// [`shift`] over every particle, y_i += s_i ẏ_i, one parallel pass per evolved array (each
/// element is updated alone, so the result is that of the serial loop bit for bit).
fn shift_all(p: &mut Particles, s: impl Fn(usize) -> f64 + Sync) {
    let fixed = &p.fixed;
    let moves = |i: usize| fixed.is_empty() || !fixed[i];
    p.v.par_iter_mut()
        .zip(p.a.par_iter())
        .enumerate()
        .with_min_len(PAR_MIN)
        .for_each(|(i, (v, &a))| {
            if moves(i) {
                axpy(v, s(i), a);
            }
        });
    if let Some(t) = p.thermal.as_mut() {
        t.u.par_iter_mut()
            .zip(t.dudt.par_iter())
            .enumerate()
            .with_min_len(PAR_MIN)
            .for_each(|(i, (u, &d))| {
                if moves(i) {
                    *u += s(i) * d;
                }
            });
    }
    if let Some(m) = p.mhd.as_mut() {
        m.b_rho
            .par_iter_mut()
            .zip(m.db_rho_dt.par_iter())
            .enumerate()
            .with_min_len(PAR_MIN)
            .for_each(|(i, (b, &d))| {
                if moves(i) {
                    axpy(b, s(i), d);
                }
            });
        if let Some(c) = m.cleaning.as_mut() {
            c.psi
                .par_iter_mut()
                .zip(c.dpsidt.par_iter())
                .enumerate()
                .with_min_len(PAR_MIN)
                .for_each(|(i, (q, &d))| {
                    if moves(i) {
                        *q += s(i) * d;
                    }
                });
        }
    }
}

/// Smallest slice of particles per rayon task in the O(N) passes of a substep.
const PAR_MIN: usize = 4096;

type Saved = (Vec3, f64, Vec3, f64);

fn save(p: &Particles, i: usize) -> Saved {
    (
        p.v[i],
        p.thermal.as_ref().map_or(0.0, |t| t.u[i]),
        p.mhd.as_ref().map_or([0.0; 3], |m| m.b_rho[i]),
        p.mhd
            .as_ref()
            .and_then(|m| m.cleaning.as_ref())
            .map_or(0.0, |c| c.psi[i]),
    )
}

fn restore(p: &mut Particles, i: usize, s: &Saved) {
    p.v[i] = s.0;
    if let Some(t) = p.thermal.as_mut() {
        t.u[i] = s.1;
    }
    if let Some(m) = p.mhd.as_mut() {
        m.b_rho[i] = s.2;
        if let Some(c) = m.cleaning.as_mut() {
            c.psi[i] = s.3;
        }
    }
}

impl BlockIntegrator {
    /// Start at time t0 from particles holding the rates and own steps of an evaluation of all
    /// (`Particles::dt_own` filled): every particle in the bin of the shortest step, t_mid in the
    /// middle of that step.
    pub fn new(p: &Particles, dt_max: f64, t0: f64, dratio: Option<f64>) -> Result<Self> {
        if p.dt_own.len() != p.len() {
            return Err(invalid(
                "block timesteps",
                p.dt_own.len(),
                "per-particle steps missing: evaluate all particles with Particles::dt_own allocated first",
            ));
        }
        let steps = BlockSteps::new(&p.dt_own, dt_max, t0).map_err(bin_err)?;
        let t_mid = (0..p.len()).map(|a| t0 + 0.5 * steps.step_of(a)).collect();
        let dynamic = dratio.map(|dratio| DynamicDtMax {
            dratio,
            dt_max_max: dt_max,
            dt_max_min: 0.0,
            rho_old: p.rho.iter().copied().fold(0.0, f64::max),
        });
        Ok(Self {
            steps,
            t_mid,
            dynamic,
            active: Vec::new(),
        })
    }

    /// Rebuild from a dump's parts (see [`BlockSteps::parts`]).
    pub fn from_parts(
        steps: BlockSteps,
        t_mid: Vec<f64>,
        dynamic: Option<DynamicDtMax>,
    ) -> Result<Self> {
        if t_mid.len() != steps.bins().len() {
            return Err(invalid(
                "block timesteps",
                t_mid.len(),
                "t_mid and bins must have one entry per particle",
            ));
        }
        Ok(Self {
            steps,
            t_mid,
            dynamic,
            active: Vec::new(),
        })
    }

    pub fn time(&self) -> f64 {
        self.steps.time()
    }

    /// At the start of a dt_max interval (every particle synchronised): dumps and the end of a
    /// run fall here.
    pub fn at_interval_start(&self) -> bool {
        self.steps.parts().2 == 0
    }

    /// One substep (module docs). The particles hold their predicted values at [`Self::time`].
    pub fn step(
        &mut self,
        p: &mut Particles,
        domain: &Domain,
        physics: &Physics,
        ts: &TimestepParams,
    ) -> Result<BlockStepInfo> {
        use crate::evaluate::stage_times::lap;
        let clock = std::time::Instant::now();
        let n = p.len();
        if p.dt_own.len() != n {
            p.dt_own = vec![f64::INFINITY; n];
        }
        // 0. split diffusion opening the interval, and the re-evaluation (module docs)
        let (mut diffusion_evaluations, reevaluated) =
            self.open_interval(p, domain, physics, ts)?;
        let interval = self.steps.dt_max();
        let t = self.steps.time();
        // 1. back to the mid-step values
        let tm = &self.t_mid;
        shift_all(p, |i| tm[i] - t);
        // 2. drift with v_mid
        let dt = self.steps.begin_step();
        p.x.par_iter_mut()
            .zip(p.h.par_iter_mut())
            .zip(p.v.par_iter().zip(p.divv.par_iter()))
            .with_min_len(PAR_MIN)
            .for_each(|((x, h), (&v, &divv))| {
                axpy(x, dt, v);
                *x = domain.wrap(*x);
                // As the global leapfrog (boundary particles included: their stored ρ is kept).
                *h *= (1.0 + dt * divv / 3.0).clamp(0.8, 1.2);
            });
        let t1 = self.steps.time();
        self.steps.active(&mut self.active);
        let saved: Vec<Saved> = self.active.iter().map(|&a| save(p, a)).collect();
        // 3. predict everyone to t1
        let tm = &self.t_mid;
        shift_all(p, |i| t1 - tm[i]);
        let all = self.active.len() == n;
        let hfact = physics.hfact();
        let set = if all {
            ActiveSet::all(n)
        } else {
            let mut is_active = vec![false; n];
            for &a in &self.active {
                is_active[a] = true;
            }
            let frozen: &[bool] = if p.boundary_frozen { &p.fixed } else { &[] };
            p.rho
                .par_iter_mut()
                .zip(p.m.par_iter().zip(p.h.par_iter()))
                .enumerate()
                .with_min_len(PAR_MIN)
                .for_each(|(i, (rho, (&m, &h)))| {
                    if !is_active[i] && (frozen.is_empty() || !frozen[i]) {
                        *rho = m * (hfact / h).powi(3);
                    }
                });
            ActiveSet::some(n, self.active.iter().map(|&a| a as u32).collect())?
        };
        // 4. Cullen–Dehnen α over each active particle's own step (as the leapfrog's
        // `evolve_alpha` over its one step), then the evaluation of the active set.
        if matches!(physics.viscosity, Viscosity::CullenDehnen { .. }) && !p.alpha.is_empty() {
            for &a in &self.active {
                let al = p.alpha_loc[a];
                let step = self.steps.step_of(a);
                let x = step * 0.1 * p.cs[a] / p.h[a];
                let alpha = &mut p.alpha[a];
                if *alpha < al {
                    *alpha = al;
                } else if p.cs[a] > 0.0 {
                    *alpha = (*alpha + al * x) / (1.0 + x);
                }
            }
        }
        lap(8, clock);
        let info = evaluate(p, &set, domain, physics, ts)?;
        let clock = std::time::Instant::now();
        // 5. new bins of the active particles
        let own: Vec<f64> = self.active.iter().map(|&a| p.dt_own[a]).collect();
        let list = &info.list;
        self.steps
            .assign(&self.active, &own, |a| {
                list.of(a).iter().map(|&j| j as usize)
            })
            .map_err(bin_err)?;
        if self.steps.interval_done() {
            if let Some(d) = self.dynamic.as_mut() {
                let rho_max = p.rho.iter().copied().fold(0.0, f64::max);
                let f = d.decide(rho_max, t1, self.steps.dt_max());
                if f != 1.0 {
                    self.steps.rescale_dt_max(f);
                }
            }
        }
        // 6. kick the active ones to their new mid-steps and predict them back to t1
        for (k, &a) in self.active.iter().enumerate() {
            restore(p, a, &saved[k]);
            let s = t1 - self.t_mid[a] + 0.5 * self.steps.step_of(a);
            self.t_mid[a] += s;
            let back = t1 - self.t_mid[a];
            shift(p, std::iter::once(a), |_| s);
            shift(p, std::iter::once(a), |_| back);
        }
        // 7. close the substep
        self.steps.end_step(&mut self.t_mid);
        crate::sph::density::recover_b(p);
        diffusion_evaluations += self.close_interval(p, domain, physics, interval)?;
        let bins = self.steps.bins();
        lap(9, clock);
        Ok(BlockStepInfo {
            dt,
            limits: info.dt,
            active: self.active.len(),
            bin_min: bins.iter().copied().min().unwrap_or(0),
            bin_max: bins.iter().copied().max().unwrap_or(0),
            density_iterations: info.density.max_iterations,
            diffusion_evaluations,
            reevaluated,
        })
    }

    /// At an interval start with split diffusion: D(dt_max/2) and an evaluation of all particles
    /// (module docs). Returns the evaluations of L and the particles evaluated (0, 0 elsewhere).
    fn open_interval(
        &self,
        p: &mut Particles,
        domain: &Domain,
        physics: &Physics,
        ts: &TimestepParams,
    ) -> Result<(usize, usize)> {
        if !self.at_interval_start() {
            return Ok((0, 0));
        }
        let evals = super::split::diffuse_cached(p, domain, physics, 0.5 * self.steps.dt_max())?;
        if evals == 0 {
            return Ok((0, 0)); // nothing split, or η = 0 everywhere: the rates stand
        }
        // x has not moved since the interval's last substep evaluated every particle: the
        // stored gravity field stands.
        crate::evaluate::derivs_same_positions(p, domain, physics, ts)?;
        Ok((evals, p.len()))
    }

    /// After the substep that closed an interval of length `interval`: D(interval/2).
    fn close_interval(
        &self,
        p: &mut Particles,
        domain: &Domain,
        physics: &Physics,
        interval: f64,
    ) -> Result<usize> {
        if !self.at_interval_start() {
            return Ok(0);
        }
        super::split::diffuse_cached(p, domain, physics, 0.5 * interval)
    }
}
