//! A scene's run: setup, first derivatives, steps with the chosen dt, and [`Simulation::run`], the
//! run loop with the scene's `[output]`: the step log (`io::log`) every `log_every` steps, dumps
//! every `dump_interval` and at the end (`io::dump`), restarts that continue both. The front end
//! (`nimhd run`) adds only the progress bar and prints the summary.
use crate::config::Timestepping;
use crate::diagnostics::collapse::{
    densest, monitors, process_cpu_seconds, CollapseMonitor, Monitors,
};
use crate::diagnostics::{energies, Energies};
use crate::error::{Result, SpmhdError};
use crate::evaluate::derivs;
use crate::integrate::{step, BlockIntegrator};
use crate::io::dump::{self, BlockDump, RunRecord, SnapshotRef};
use crate::io::log::{LogRow, StepLog};
use crate::neighbours::Domain;
use crate::scene::Scene;
use crate::state::Particles;
use crate::timestep::bins::{BlockSteps, MAX_BIN};
use crate::timestep::{Limit, Timesteps};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub struct Simulation {
    pub scene: Scene,
    pub particles: Particles,
    pub domain: Domain,
    pub time: f64,
    pub step: u64,
    /// The limits the last force evaluation set (before dt_max, dt_fixed, t_end).
    pub dt_next: Timesteps,
    /// Energies at t = 0 (for relative errors); from the dump's first record on restart it is
    /// recomputed from the setup.
    pub initial: Energies,
    /// Per-step sums of squared (analytic − numerical) samples and their count (`Setup::samples`);
    /// reported by [`Simulation::errors`] as `L2_<name>`. Carried by dumps (their run record).
    pub tracked: Vec<(String, f64, usize)>,
    /// Largest per-step values of `Setup::worst` (reported as `error <name>`); carried by dumps.
    pub worst: Vec<(String, f64)>,
    /// True if continued from a dump (the run loop then continues the log).
    pub restarted: bool,
    /// When the simulation was built (the summary's wall time includes the setup).
    pub created: Instant,
    /// The bin scheduler and mid-step times with `[run] timesteps = "block"` (None: global).
    pub block: Option<BlockIntegrator>,
    /// Threshold times, E_cons, L_z and particle-steps of a collapse setup (`Setup::t_ff`);
    /// carried by dumps, so a restarted run reports from the run's start.
    pub collapse: Option<CollapseMonitor>,
    /// Particles evaluated over all steps of the run (carried by dumps).
    pub particle_steps: u64,
    /// Process CPU seconds when the simulation was built, less the CPU seconds of the run before
    /// a restart (`result cpu_s` counts from here).
    pub cpu0: f64,
    /// Set when a step ends with ρ_max ≥ `[run] rho_max` (the run stops there).
    pub reached_rho_max: bool,
}

/// What [`Simulation::run`] leaves: the summary lines (also at the end of the log), the log and
/// the final dump.
#[derive(Clone, Debug)]
pub struct RunSummary {
    pub lines: Vec<String>,
    pub log: PathBuf,
    pub final_dump: PathBuf,
}

/// `dir/dump_<step>.bin`.
pub fn dump_path(dir: &Path, step: u64) -> PathBuf {
    dir.join(format!("dump_{step:07}.bin"))
}

/// `dir/phantom_<step>`: the Phantom-format copy of a dump (`[output] phantom = true`).
pub fn phantom_path(dir: &Path, step: u64) -> PathBuf {
    dir.join(format!("phantom_{step:07}"))
}

/// One step's record for the log.
#[derive(Clone, Copy, Debug)]
pub struct StepRecord {
    pub step: u64,
    pub time: f64,
    pub dt: f64,
    pub limit: Limit,
    pub energies: Energies,
    pub velocity_iterations: usize,
    /// Largest number of h–ρ Newton iterations any particle needed in this step.
    pub density_iterations: usize,
    /// Evaluations of the split Ohmic/ambipolar operator (STS, RKL2) in this step.
    pub diffusion_evaluations: usize,
    /// Particle evaluations in this step: all with global steps; with bins the active set, plus
    /// all N in a step that opened an interval with split diffusion (its re-evaluation).
    pub active: usize,
    /// Shallowest and deepest occupied bin after the step (0, 0 with global steps).
    pub bin_min: u8,
    pub bin_max: u8,
    /// ρ_max, |B| and η there, E_cons, L, momentum after the step.
    pub monitors: Monitors,
    /// Process CPU time when the step ended \[s\] (0 where unavailable).
    pub cpu_s: f64,
}

impl StepRecord {
    /// The log's row for this step.
    pub fn log_row(&self) -> LogRow {
        let e = &self.energies;
        LogRow {
            step: self.step,
            t: self.time,
            dt: self.dt,
            dt_limit: self.limit.name().to_string(),
            ekin: e.kinetic,
            etherm: e.thermal,
            emag: e.magnetic,
            epot: e.potential,
            etot: e.total,
            divb_mean: e.divb_mean,
            divb_max: e.divb_max,
            velocity_iterations: self.velocity_iterations,
            diffusion_evaluations: self.diffusion_evaluations,
            active: self.active,
            bin_min: self.bin_min,
            bin_max: self.bin_max,
            rho_max: self.monitors.rho_max,
            b_at_rho_max: self.monitors.b_at_rho_max,
            eta_o_at_rho_max: self.monitors.eta_at_rho_max[0],
            eta_h_at_rho_max: self.monitors.eta_at_rho_max[1],
            eta_a_at_rho_max: self.monitors.eta_at_rho_max[2],
            econs: self.monitors.e_cons,
            lx: self.monitors.l[0],
            ly: self.monitors.l[1],
            lz: self.monitors.l[2],
            momentum: self.monitors.momentum,
            cpu_s: self.cpu_s,
        }
    }
}

/// The collapse monitor of a scene whose setup is a collapse (`Setup::t_ff` and units).
fn collapse_monitor(scene: &Scene, p: &Particles, t: f64) -> Result<Option<CollapseMonitor>> {
    let (Some(t_ff), Some(units)) = (scene.setup.t_ff(), scene.setup.units()) else {
        return Ok(None);
    };
    let m = monitors(p, &energies(p), &scene.physics.eos)?;
    Ok(Some(CollapseMonitor::new(t_ff, units, t, &m)))
}

impl Simulation {
    /// Build the setup and evaluate the first derivatives.
    pub fn new(mut scene: Scene) -> Result<Self> {
        let cpu0 = process_cpu_seconds().unwrap_or(0.0);
        scene.setup.resolve(&mut scene.physics)?;
        scene.validate()?;
        let (mut particles, domain) = scene.setup.build(&scene.physics)?;
        let blocks = scene.run.timesteps == Timestepping::Block;
        if blocks {
            particles.dt_own = vec![f64::INFINITY; particles.len()];
        }
        let info = derivs(&mut particles, &domain, &scene.physics, &scene.run.timestep)?;
        let dt_next = info.dt;
        let initial = energies(&particles);
        let block = match (blocks, scene.run.dt_max) {
            (true, Some(dt_max)) => Some(BlockIntegrator::new(
                &particles,
                dt_max,
                0.0,
                scene.run.dtmax_dratio,
            )?),
            _ => None,
        };
        let collapse = collapse_monitor(&scene, &particles, 0.0)?;
        Ok(Simulation {
            scene,
            particles,
            domain,
            time: 0.0,
            step: 0,
            dt_next,
            initial,
            tracked: Vec::new(),
            worst: Vec::new(),
            restarted: false,
            created: Instant::now(),
            block,
            collapse,
            particle_steps: 0,
            cpu0,
            reached_rho_max: false,
        })
    }

    /// Continue from a dump written by [`Simulation::write_dump`] of the same scene.
    pub fn from_dump(mut scene: Scene, path: &Path) -> Result<Self> {
        let created = Instant::now();
        let cpu0 = process_cpu_seconds().unwrap_or(0.0);
        scene.setup.resolve(&mut scene.physics)?;
        scene.validate()?;
        let mut snap = dump::read(path)?;
        snap.particles.ensure_nonideal(&scene.physics);
        // Self-gravity's field, φ and ζ are in a version-5 dump and the split diffusion's last
        // neighbour list in a version-3 one; an older dump lacks them: re-evaluate at the dumped
        // state (such a restart is not bitwise).
        let gravity_missing = scene.physics.gravity.is_some() && snap.particles.gravity.is_none();
        let split_missing = scene
            .physics
            .mhd
            .as_ref()
            .and_then(|m| m.nonideal.as_ref())
            .is_some_and(|ni| ni.split())
            && snap
                .particles
                .mhd
                .as_ref()
                .is_some_and(|m| m.split.is_none());
        if gravity_missing {
            snap.particles.ensure_gravity(&scene.physics);
        }
        if gravity_missing || split_missing {
            derivs(
                &mut snap.particles,
                &snap.domain,
                &scene.physics,
                &scene.run.timestep,
            )?;
        }
        let p = &snap.particles;
        let name = path.display().to_string();
        let want = (
            scene.physics.eos.has_energy(),
            scene.physics.mhd.is_some(),
            scene
                .physics
                .mhd
                .as_ref()
                .is_some_and(|m| m.cleaning.is_some()),
        );
        let have = (
            p.thermal.is_some(),
            p.mhd.is_some(),
            p.mhd.as_ref().is_some_and(|m| m.cleaning.is_some()),
        );
        if scene.physics.gravity.is_none() && p.gravity.is_some() {
            return Err(SpmhdError::Dump {
                path: name,
                why: "holds a self-gravity section but the scene has no [physics.gravity]".into(),
            });
        }
        if want != have {
            return Err(SpmhdError::Dump {
                path: name,
                why: format!(
                    "holds (energy, mhd, cleaning) = {have:?} but the scene needs {want:?}"
                ),
            });
        }
        let block = match (
            scene.run.timesteps == Timestepping::Block,
            snap.block.take(),
        ) {
            (false, None) => None,
            (true, Some(b)) => {
                if let Some(&n) = b.bins.iter().find(|&&n| n > MAX_BIN) {
                    return Err(SpmhdError::Dump {
                        path: name,
                        why: format!("timestep bin {n} beyond {MAX_BIN}"),
                    });
                }
                let steps =
                    BlockSteps::from_parts(b.dt_max, b.t0, b.frac, b.bins).map_err(|e| {
                        SpmhdError::Dump {
                            path: name.clone(),
                            why: e.to_string(),
                        }
                    })?;
                snap.particles.dt_own = b.dt_own;
                Some(BlockIntegrator::from_parts(steps, b.t_mid, b.dynamic)?)
            }
            (want, _) => {
                return Err(SpmhdError::Dump {
                    path: name,
                    why: format!(
                        "the scene's run.timesteps is {} but the dump {} block-timestep state",
                        if want { "\"block\"" } else { "\"global\"" },
                        if want { "holds no" } else { "holds a" }
                    ),
                })
            }
        };
        let (p0, _) = scene.setup.build(&scene.physics)?;
        let mut p0 = p0;
        let _ = derivs(&mut p0, &snap.domain, &scene.physics, &scene.run.timestep)?;
        let initial = energies(&p0);
        let mut collapse = collapse_monitor(&scene, &snap.particles, snap.time)?;
        let record = snap.record.take().unwrap_or_default();
        if let (Some(c), Some(r)) = (collapse.as_mut(), &record.collapse) {
            c.restore(r);
        }
        let tracked = record
            .tracked
            .into_iter()
            .map(|(name, s2, n)| (name, s2, n as usize))
            .collect();
        Ok(Simulation {
            scene,
            particles: snap.particles,
            domain: snap.domain,
            time: snap.time,
            step: snap.step,
            dt_next: snap.dt_next,
            initial,
            tracked,
            worst: record.worst,
            restarted: true,
            created,
            block,
            collapse,
            particle_steps: record.particle_steps,
            cpu0: cpu0 - record.cpu_s,
            reached_rho_max: false,
        })
    }

    pub fn write_dump(&self, path: &Path) -> Result<()> {
        let block = self.block.as_ref().map(|b| {
            let (dt_max, t0, frac, bins) = b.steps.parts();
            BlockDump {
                dt_max,
                t0,
                frac,
                bins: bins.to_vec(),
                t_mid: b.t_mid.clone(),
                dt_own: self.particles.dt_own.clone(),
                dynamic: b.dynamic,
            }
        });
        let record = RunRecord {
            tracked: self
                .tracked
                .iter()
                .map(|(name, s2, n)| (name.clone(), *s2, *n as u64))
                .collect(),
            worst: self.worst.clone(),
            particle_steps: self.particle_steps,
            cpu_s: process_cpu_seconds().map_or(0.0, |t| t - self.cpu0),
            collapse: self.collapse.as_ref().map(CollapseMonitor::run_record),
        };
        dump::write(
            path,
            &SnapshotRef {
                time: self.time,
                dt_next: self.dt_next,
                step: self.step,
                domain: &self.domain,
                particles: &self.particles,
                block: block.as_ref(),
                record: Some(&record),
            },
        )
    }

    /// Also written in Phantom's format (`io::phantom_state`) beside a restart dump.
    pub fn write_phantom_dump(&self, path: &Path) -> Result<()> {
        let units = self.scene.setup.units().ok_or_else(|| {
            crate::error::invalid("output.phantom", true, "the setup defines no code units")
        })?;
        let dtmax = match &self.block {
            Some(b) => b.steps.parts().0,
            None => self.scene.run.dt_max.unwrap_or(0.0),
        };
        // ρ0 from t_ff = √(3π/(32 ρ0)) (G = 1), Phantom's `rhozero` for this set-up.
        let rhozero = self.scene.setup.t_ff().map_or(0.0, |t| {
            3.0 * crate::setups::sphere_in_box::PHANTOM_PI / (32.0 * t * t)
        });
        let d = crate::io::phantom_state::phantom_dump(
            &self.particles,
            &self.domain,
            &self.scene.physics,
            &crate::io::phantom_state::DumpInfo {
                time: self.time,
                dtmax,
                rhozero,
                bext: self.scene.setup.bext(),
                units,
            },
        )?;
        d.write(path)
    }

    pub fn finished(&self) -> bool {
        if self.reached_rho_max {
            return true;
        }
        let r = &self.scene.run;
        let synced = self.block.as_ref().is_none_or(|b| b.at_interval_start());
        (self.time >= r.t_end * (1.0 - 1e-12) && synced)
            || r.max_steps.is_some_and(|m| self.step >= m)
    }

    /// True where every particle is synchronised (always with global steps): dumps go here.
    pub fn synchronised(&self) -> bool {
        self.block.as_ref().is_none_or(|b| b.at_interval_start())
    }

    /// One substep of the block leapfrog (`integrate::block`).
    fn advance_block(&mut self) -> Result<(f64, Limit, crate::integrate::BlockStepInfo)> {
        let b = self.block.as_mut().expect("block integrator");
        let info = b.step(
            &mut self.particles,
            &self.domain,
            &self.scene.physics,
            &self.scene.run.timestep,
        )?;
        self.time = b.time();
        // The limit that set the smallest own step of the substep; dt_max only where no limit is
        // below the interval (the deepest bin's step is the limit rounded down to a power of two,
        // so capping at it named dt_max for every substep).
        let (_, limit) = info.limits.choose(b.steps.dt_max());
        Ok((info.dt, limit, info))
    }

    /// Advance one step; `stop_at` caps the step so a dump time is hit exactly.
    pub fn advance(&mut self, stop_at: Option<f64>) -> Result<StepRecord> {
        self.advance_recorded(stop_at, None)
    }

    /// [`Self::advance`]; with `log_every`, a block substep's record holds the sums of
    /// [`Monitors`] (E_cons, L, |Σ m v|) only where they are read — a step the log writes
    /// (`step % log_every == 0` or the last), a synchronised one (the collapse record's E_cons
    /// and L_z) — and NaN elsewhere (the run loop's other substeps, whose rows are not written).
    fn advance_recorded(
        &mut self,
        stop_at: Option<f64>,
        log_every: Option<u64>,
    ) -> Result<StepRecord> {
        if self.block.is_some() {
            let (dt, limit, info) = self.advance_block()?;
            self.step += 1;
            self.dt_next = info.limits;
            return self.record(
                dt,
                limit,
                (0, info.density_iterations, info.diffusion_evaluations),
                (info.active + info.reevaluated, info.bin_min, info.bin_max),
                log_every,
            );
        }
        let r = &self.scene.run;
        let (mut dt, mut limit) = self.dt_next.choose(r.dt_max.unwrap_or(f64::INFINITY));
        if let Some(f) = r.dt_fixed {
            let (computed, _) = self.dt_next.choose(f64::INFINITY);
            if computed < f * (1.0 - 1e-12) {
                return Err(SpmhdError::BadTimestep {
                    dt: computed,
                    time: self.time,
                    limit: "computed step below dt_fixed",
                });
            }
            dt = f;
            limit = Limit::Fixed;
        }
        let end = stop_at.unwrap_or(r.t_end).min(r.t_end);
        if self.time + dt > end {
            dt = end - self.time;
        }
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(SpmhdError::BadTimestep {
                dt,
                time: self.time,
                limit: limit.name(),
            });
        }
        let info = step(
            &mut self.particles,
            &self.domain,
            &self.scene.physics,
            &r.timestep,
            dt,
            r.tol_v,
        )?;
        self.time += dt;
        self.step += 1;
        self.dt_next = info.dt;
        let n = self.particles.len();
        self.record(
            dt,
            limit,
            (
                info.velocity_iterations,
                info.density_iterations,
                info.diffusion_evaluations,
            ),
            (n, 0, 0),
            None,
        )
    }

    /// Accumulate the setup's sampled and worst-case errors at the current state.
    fn sample(&mut self) {
        for (name, d) in self
            .scene
            .setup
            .samples(&self.particles, self.time, &self.scene.physics)
        {
            match self.tracked.iter_mut().find(|t| t.0 == name) {
                Some(t) => {
                    t.1 += d * d;
                    t.2 += 1;
                }
                None => self.tracked.push((name.to_string(), d * d, 1)),
            }
        }
        for (name, v) in self.scene.setup.worst(&self.particles, &self.initial) {
            match self.worst.iter_mut().find(|w| w.0 == name) {
                Some(w) => w.1 = w.1.max(v),
                None => self.worst.push((name.to_string(), v)),
            }
        }
    }

    /// Samples, ∇·B checks and the step's record after a step.
    fn record(
        &mut self,
        dt: f64,
        limit: Limit,
        (velocity_iterations, density_iterations, diffusion_evaluations): (usize, usize, usize),
        (active, bin_min, bin_max): (usize, u8, u8),
        log_every: Option<u64>,
    ) -> Result<StepRecord> {
        let clock = Instant::now();
        let e = energies(&self.particles);
        let synced = self.synchronised();
        let mut mon = densest(&self.particles);
        if let (Some(c), Some(stop)) = (self.collapse.as_ref(), self.scene.run.rho_max) {
            self.reached_rho_max |= mon.rho_max * c.units.density() >= stop;
        }
        let full =
            synced || log_every.is_none_or(|k| self.step.is_multiple_of(k)) || self.finished();
        if full {
            mon = monitors(&self.particles, &e, &self.scene.physics.eos)?;
        } else {
            (mon.e_cons, mon.l, mon.momentum) = (f64::NAN, [f64::NAN; 3], f64::NAN);
        }
        self.particle_steps += active as u64;
        if let Some(c) = self.collapse.as_mut() {
            // ρ_max and |B| of the densest particle (always in the deepest, active bin) every
            // step; E_cons and L are those of the last step (synchronised only at interval ends).
            c.record(self.time, &mon, active, synced);
        }
        // With block timesteps, only a synchronised state is a state of the system: between
        // interval ends the inactive particles hold predictions and their stored φ is from their
        // last active step (`gravity::stage`), so errors are sampled at interval ends only.
        if self.synchronised() {
            self.sample();
        }
        if let Some(m) = &self.scene.physics.mhd {
            if e.divb_mean > m.divb_stop_mean {
                return Err(SpmhdError::DivergenceError {
                    which: "mean",
                    value: e.divb_mean,
                    threshold: m.divb_stop_mean,
                });
            }
            if e.divb_max > m.divb_stop_max {
                return Err(SpmhdError::DivergenceError {
                    which: "max",
                    value: e.divb_max,
                    threshold: m.divb_stop_max,
                });
            }
        }
        if self.block.is_some() {
            crate::evaluate::stage_times::count_diagnostics(active, clock);
        }
        Ok(StepRecord {
            step: self.step,
            time: self.time,
            dt,
            limit,
            energies: e,
            velocity_iterations,
            density_iterations,
            diffusion_evaluations,
            active,
            bin_min,
            bin_max,
            monitors: mon,
            cpu_s: process_cpu_seconds().unwrap_or(0.0),
        })
    }

    /// Run to t_end (or max_steps) with the scene's `[output]`: the log `dir/log.csv` (a row
    /// every `log_every` steps; continued after a restart), a dump at every multiple of
    /// `dump_interval` (the step is shortened to hit it) and a final dump; the summary (errors,
    /// steps, particles, wall time since [`Simulation::created`]) closes the log. `on_step` sees
    /// each step (a progress bar).
    pub fn run(&mut self, mut on_step: impl FnMut(&Simulation, &StepRecord)) -> Result<RunSummary> {
        let out = self.scene.output.clone();
        let dir = PathBuf::from(&out.dir);
        let io_err = |p: &Path, e: std::io::Error| SpmhdError::Io {
            path: p.display().to_string(),
            source: e,
        };
        std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
        let log_path = dir.join("log.csv");
        let mut log = if self.restarted {
            StepLog::resume(&log_path, self.step, self.time)?
        } else {
            StepLog::create(&log_path)?
        };
        let next_dump = |t: f64| {
            out.dump_interval
                .map(|d| ((t / d + 1e-9).floor() + 1.0) * d)
        };
        let mut dump_at = next_dump(self.time);
        if out.phantom && !self.restarted {
            self.write_phantom_dump(&phantom_path(&dir, self.step))?;
        }
        while !self.finished() {
            let rec = self.advance_recorded(dump_at, Some(out.log_every))?;
            if rec.step % out.log_every == 0 || self.finished() {
                log.row(&rec.log_row())?;
            }
            if let Some(td) = dump_at {
                if self.time >= td * (1.0 - 1e-12) && self.synchronised() {
                    self.write_dump(&dump_path(&dir, self.step))?;
                    if out.phantom {
                        self.write_phantom_dump(&phantom_path(&dir, self.step))?;
                    }
                    dump_at = next_dump(self.time);
                }
            }
            on_step(self, &rec);
        }
        let final_dump = dump_path(&dir, self.step);
        self.write_dump(&final_dump)?;
        if out.phantom {
            self.write_phantom_dump(&phantom_path(&dir, self.step))?;
        }
        let wall = self.created.elapsed().as_secs_f64();
        let mut lines: Vec<String> = self
            .errors()
            .into_iter()
            .map(|(q, v)| format!("error {q} = {v:.6e}"))
            .collect();
        if let Some(c) = &self.collapse {
            let cpu = process_cpu_seconds().map(|t| t - self.cpu0);
            lines.extend(c.result_lines(cpu));
        }
        lines.push(format!("steps = {}", self.step));
        lines.push(format!("particles = {}", self.particles.len()));
        lines.push(format!("wall time = {wall:.3} s"));
        for l in &lines {
            log.comment(l)?;
        }
        log.flush()?;
        Ok(RunSummary {
            lines,
            log: log_path,
            final_dump,
        })
    }

    /// Errors against the setup's known solution at the current time.
    pub fn errors(&self) -> Vec<(String, f64)> {
        let mut e = self.scene.setup.errors(
            &self.particles,
            self.time,
            &self.initial,
            &self.scene.physics,
        );
        for (name, s, n) in &self.tracked {
            e.push((format!("L2_{name}"), (s / *n as f64).sqrt()));
        }
        for (name, v) in &self.worst {
            e.push((name.to_string(), *v));
        }
        e
    }
}
