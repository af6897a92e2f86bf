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

/// y_i ← (y_i + s_i ẏ_i) + r_i ẏ_i for u, B/ρ and ψ̃ of every particle but the boundary ones,
/// one parallel pass per array (v is shifted in the drift's pass); boundary particles are never
/// kicked.
fn shift_others_twice(
    p: &mut Particles,
    s: impl Fn(usize) -> f64 + Sync,
    r: impl Fn(usize) -> f64 + Sync,
) {
    let fixed = &p.fixed;
    let moves = |i: usize| fixed.is_empty() || !fixed[i];
    if let Some(t) = p.thermal.as_mut() {
        t.u.par_iter_mut()
            .zip(t.dudt.par_iter())
            .enumerate()
            .with_min_len(PAR_MIN)
            .for_each(|(i, (u, &d))| {
                if moves(i) {
                    *u += s(i) * d;
                    *u += r(i) * d;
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
                    axpy(b, r(i), d);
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
                        *q += r(i) * d;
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

/// Particle i's (v, u, B/ρ, ψ̃) shifted by s, y + s ẏ (boundary particles unchanged).
fn mid(p: &Particles, i: usize, s: f64) -> Saved {
    let mut y = save(p, i);
    if p.is_boundary(i) {
        return y;
    }
    axpy(&mut y.0, s, p.a[i]);
    if let Some(t) = p.thermal.as_ref() {
        y.1 += s * t.dudt[i];
    }
    if let Some(m) = p.mhd.as_ref() {
        axpy(&mut y.2, s, m.db_rho_dt[i]);
        if let Some(c) = m.cleaning.as_ref() {
            y.3 += s * c.dpsidt[i];
        }
    }
    y
}

/// The kick of step 6 for particle i from its saved mid-step values y: (y + s ẏ) + b ẏ
/// (boundary particles unchanged).
fn kick(p: &Particles, i: usize, mut y: Saved, s: f64, b: f64) -> Saved {
    if p.is_boundary(i) {
        return y;
    }
    for f in [s, b] {
        axpy(&mut y.0, f, p.a[i]);
        if let Some(t) = p.thermal.as_ref() {
            y.1 += f * t.dudt[i];
        }
        if let Some(m) = p.mhd.as_ref() {
            axpy(&mut y.2, f, m.db_rho_dt[i]);
            if let Some(c) = m.cleaning.as_ref() {
                y.3 += f * c.dpsidt[i];
            }
        }
    }
    y
}

/// [`restore`] of every particle i from `y[i].1`, one parallel pass per array.
fn store_all(p: &mut Particles, y: &[(f64, Saved)]) {
    p.v.par_iter_mut()
        .zip(y.par_iter())
        .with_min_len(PAR_MIN)
        .for_each(|(v, y)| *v = y.1 .0);
    if let Some(t) = p.thermal.as_mut() {
        t.u.par_iter_mut()
            .zip(y.par_iter())
            .with_min_len(PAR_MIN)
            .for_each(|(u, y)| *u = y.1 .1);
    }
    if let Some(m) = p.mhd.as_mut() {
        m.b_rho
            .par_iter_mut()
            .zip(y.par_iter())
            .with_min_len(PAR_MIN)
            .for_each(|(b, y)| *b = y.1 .2);
        if let Some(c) = m.cleaning.as_mut() {
            c.psi
                .par_iter_mut()
                .zip(y.par_iter())
                .with_min_len(PAR_MIN)
                .for_each(|(q, y)| *q = y.1 .3);
        }
    }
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
        use crate::evaluate::stage_times::{count_substep, lap};
        let start = std::time::Instant::now();
        let clock = start;
        let n = p.len();
        if p.dt_own.len() != n {
            p.dt_own = vec![f64::INFINITY; n];
        }
        // 0. split diffusion opening the interval, and the re-evaluation (module docs)
        let (mut diffusion_evaluations, reevaluated) =
            self.open_interval(p, domain, physics, ts)?;
        let interval = self.steps.dt_max();
        let t = self.steps.time();
        let dt = self.steps.begin_step();
        let t1 = self.steps.time();
        self.steps.active(&mut self.active);
        let all = self.active.len() == n;
        // The active ones' mid-step values y_mid = y + (t_mid − t) ẏ, restored before their kick.
        let tm = &self.t_mid;
        let pr = &*p;
        let saved: Vec<Saved> = self
            .active
            .par_iter()
            .with_min_len(256)
            .map(|&a| mid(pr, a, tm[a] - t))
            .collect();
        // 1.–3. in one pass per array: y_mid = y + (t_mid − t) ẏ, the drift with v_mid and
        // y* = y_mid + (t1 − t_mid) ẏ, each with the rounding of the separate passes.
        let hfact = physics.hfact();
        let (bins, n_now) = (self.steps.bins(), self.steps.n_now());
        let frozen: &[bool] = if p.boundary_frozen { &p.fixed } else { &[] };
        let fixed = &p.fixed;
        let moves = |i: usize| fixed.is_empty() || !fixed[i];
        p.x.par_iter_mut()
            .zip(p.h.par_iter_mut())
            .zip(p.v.par_iter_mut())
            .zip(p.rho.par_iter_mut())
            .enumerate()
            .with_min_len(PAR_MIN)
            .for_each(|(i, (((x, h), v), rho))| {
                if moves(i) {
                    axpy(v, tm[i] - t, p.a[i]);
                }
                axpy(x, dt, *v);
                *x = domain.wrap(*x);
                // As the global leapfrog (boundary particles included: their stored ρ is kept).
                *h *= (1.0 + dt * p.divv[i] / 3.0).clamp(0.8, 1.2);
                if moves(i) {
                    axpy(v, t1 - tm[i], p.a[i]);
                }
                // An inactive particle's ρ follows its predicted h.
                if !all && bins[i] < n_now && (frozen.is_empty() || !frozen[i]) {
                    *rho = p.m[i] * (hfact / *h).powi(3);
                }
            });
        shift_others_twice(p, |i| tm[i] - t, |i| t1 - tm[i]);
        let set = if all {
            ActiveSet::all(n)
        } else {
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
                let rho_max = p
                    .rho
                    .par_iter()
                    .with_min_len(PAR_MIN)
                    .copied()
                    .reduce(|| 0.0, f64::max);
                let f = d.decide(rho_max, t1, self.steps.dt_max());
                if f != 1.0 {
                    self.steps.rescale_dt_max(f);
                }
            }
        }
        // 6. kick the active ones to their new mid-steps and predict them back to t1: the new
        // values from each particle alone (in parallel), then stored
        let (tm, steps, pr) = (&self.t_mid, &self.steps, &*p);
        let kicked: Vec<(f64, Saved)> = self
            .active
            .par_iter()
            .zip(saved.par_iter())
            .with_min_len(256)
            .map(|(&a, sv)| {
                let s = t1 - tm[a] + 0.5 * steps.step_of(a);
                let t_mid = tm[a] + s;
                (t_mid, kick(pr, a, *sv, s, t1 - t_mid))
            })
            .collect();
        if all {
            self.t_mid
                .par_iter_mut()
                .zip(kicked.par_iter())
                .with_min_len(PAR_MIN)
                .for_each(|(t, k)| *t = k.0);
            store_all(p, &kicked);
        } else {
            for (&a, (t_mid, y)) in self.active.iter().zip(&kicked) {
                self.t_mid[a] = *t_mid;
                restore(p, a, y);
            }
        }
        // 7. close the substep
        self.steps.end_step(&mut self.t_mid);
        // B = ρ (B/ρ): an inactive particle's already holds that of its predicted B/ρ and ρ
        // (the evaluation's recovery, after which neither changed), so only the kicked ones.
        if all {
            crate::sph::density::recover_b(p);
        } else if let Some(m) = p.mhd.as_mut() {
            for &a in &self.active {
                m.b[a] = scale(m.b_rho[a], p.rho[a]);
            }
        }
        diffusion_evaluations += self.close_interval(p, domain, physics, interval)?;
        let (bin_min, bin_max) = self
            .steps
            .bins()
            .iter()
            .fold((u8::MAX, 0), |(lo, hi), &b| (lo.min(b), hi.max(b)));
        lap(9, clock);
        count_substep(self.active.len(), start);
        Ok(BlockStepInfo {
            dt,
            limits: info.dt,
            active: self.active.len(),
            bin_min: if n == 0 { 0 } else { bin_min },
            bin_max,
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
