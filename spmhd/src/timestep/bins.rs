//! Individual (block) timesteps: power-of-two bins below dt_max, as Phantom's `IND_TIMESTEPS`
//! (facts and sources in `shared/spec/collapse.md` §4.1–4.3).
//!
//! Bin n steps by dt_n = dt_max/2ⁿ. The deepest occupied bin n_max sets the substep dt_{n_max}; a
//! counter (Phantom's `istepfrac`) counts substeps within the current dt_max interval, and a particle
//! of bin n is *active* at the substeps where that counter is a multiple of 2^{n_max−n}: where its
//! own step ends. Particles move to shorter steps at once and to longer ones one bin at a time, only
//! where the longer bin is synchronised; a limiter keeps each active particle within one bin of its
//! neighbours' bins, and inactive neighbours of active particles are woken into shorter bins.
//!
//! The scheduler holds integers and times only. The integrator owns the kicks; with each particle's
//! mid-step time t_mid (the time its velocity is kicked to), one step of Phantom's leapfrog reads
//! (wired in `integrate::block`):
//! 1. every particle: v += (t_mid − t) a;
//! 2. [`BlockSteps::begin_step`] gives dt, drift x += dt v;
//! 3. predict and evaluate the forces of [`BlockSteps::active`];
//! 4. [`BlockSteps::assign`] their new bins;
//! 5. active: s = t − t_mid + ½ dt_bin, v += s a, t_mid += s;
//! 6. every particle: v += (t − t_mid) a;
//! 7. [`BlockSteps::end_step`] (wakes neighbours and resets their t_mid).

/// The deepest bin (Phantom's limit).
pub const MAX_BIN: u8 = 30;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BinError {
    #[error("timestep {dt:e} of particle {particle}: must be finite and > 0")]
    BadStep { particle: usize, dt: f64 },
    #[error(
        "timestep {dt:e} of particle {particle} is below dt_max/2^{MAX_BIN} = {floor:e}: \
         the block scheme cannot take it (raise the resolution limit or lower dt_max)"
    )]
    TooShort {
        particle: usize,
        dt: f64,
        floor: f64,
    },
    #[error("dt_max {0:e}: must be finite and > 0")]
    BadDtMax(f64),
}

/// The bin of a step dt: the smallest n with dt_max/2ⁿ ≤ dt, 0 when dt ≥ dt_max (collapse.md §4.1;
/// an exact power-of-two fraction of dt_max maps to its own bin). `None` past [`MAX_BIN`].
pub fn bin_for(dt: f64, dt_max: f64) -> Option<u8> {
    if dt >= dt_max {
        return Some(0);
    }
    // First guess from the logarithm, then exact corrections: dt_max/2ⁿ is exact in binary.
    let mut n = (dt_max / dt).log2().ceil().max(0.0) as i64;
    while n > 0 && dt_max / 2f64.powi((n - 1) as i32) <= dt {
        n -= 1;
    }
    while dt_max / 2f64.powi(n as i32) > dt {
        n += 1;
    }
    (n <= MAX_BIN as i64).then_some(n as u8)
}

/// The bins of every particle and the substep counter of the current dt_max interval.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockSteps {
    dt_max: f64,
    /// Start of the current dt_max interval.
    t0: f64,
    n_max: u8,
    /// Substeps done in the current interval, in units of dt_{n_max} (Phantom's `istepfrac`).
    frac: u64,
    bin: Vec<u8>,
    /// Each particle's bin when the current substep began (the limiter reads these).
    bin_old: Vec<u8>,
    /// Shortest step a neighbour asked for (0: none), applied in `end_step`.
    wake: Vec<u8>,
}

impl BlockSteps {
    /// Every particle starts in the bin of the shortest initial step and climbs one bin per
    /// synchronised step (collapse.md §4.1, "Start").
    pub fn new(dt: &[f64], dt_max: f64, t0: f64) -> Result<Self, BinError> {
        if !(dt_max > 0.0 && dt_max.is_finite()) {
            return Err(BinError::BadDtMax(dt_max));
        }
        let mut n0 = 0;
        for (a, &d) in dt.iter().enumerate() {
            n0 = n0.max(checked_bin(a, d, dt_max)?);
        }
        Ok(Self {
            dt_max,
            t0,
            n_max: n0,
            frac: 0,
            bin: vec![n0; dt.len()],
            bin_old: vec![n0; dt.len()],
            wake: vec![0; dt.len()],
        })
    }

    /// Rebuilds a scheduler from a dump (all fields as written by [`BlockSteps::parts`]).
    pub fn from_parts(dt_max: f64, t0: f64, frac: u64, bin: Vec<u8>) -> Result<Self, BinError> {
        if !(dt_max > 0.0 && dt_max.is_finite()) {
            return Err(BinError::BadDtMax(dt_max));
        }
        let n_max = bin.iter().copied().max().unwrap_or(0);
        Ok(Self {
            dt_max,
            t0,
            n_max,
            frac,
            bin_old: bin.clone(),
            wake: vec![0; bin.len()],
            bin,
        })
    }

    /// What a dump must hold to restart exactly: (dt_max, t0, substep counter, bins).
    pub fn parts(&self) -> (f64, f64, u64, &[u8]) {
        (self.dt_max, self.t0, self.frac, &self.bin)
    }

    pub fn dt_max(&self) -> f64 {
        self.dt_max
    }
    pub fn n_max(&self) -> u8 {
        self.n_max
    }
    pub fn bins(&self) -> &[u8] {
        &self.bin
    }
    /// The step of bin n, dt_max/2ⁿ.
    pub fn dt_of_bin(&self, n: u8) -> f64 {
        self.dt_max / 2f64.powi(n as i32)
    }
    /// Particle a's current step.
    pub fn step_of(&self, a: usize) -> f64 {
        self.dt_of_bin(self.bin[a])
    }
    /// The substep, dt_{n_max}.
    pub fn substep(&self) -> f64 {
        self.dt_of_bin(self.n_max)
    }
    /// The current time t0 + frac dt_{n_max}.
    pub fn time(&self) -> f64 {
        self.t0 + self.frac as f64 * self.substep()
    }
    /// Is bin n at a boundary of its steps now?
    pub fn synchronised(&self, n: u8) -> bool {
        n <= self.n_max && self.frac.is_multiple_of(1u64 << (self.n_max - n))
    }
    /// Is the whole dt_max interval complete (every particle synchronised)?
    pub fn interval_done(&self) -> bool {
        self.frac == 1u64 << self.n_max
    }
    /// The longest active bin n_now (all bins ≥ n_now are active).
    pub fn n_now(&self) -> u8 {
        if self.frac == 0 {
            return 0;
        }
        let tz = self.frac.trailing_zeros().min(self.n_max as u32) as u8;
        self.n_max - tz
    }
    pub fn is_active(&self, a: usize) -> bool {
        self.synchronised(self.bin[a])
    }
    /// The particles whose steps end now, in index order.
    pub fn active(&self, out: &mut Vec<usize>) {
        use rayon::prelude::*;
        out.clear();
        let n_now = self.n_now();
        if n_now == 0 {
            out.extend(0..self.bin.len());
            return;
        }
        // In parallel (rayon keeps the order); this runs at every substep over all particles.
        let bin = &self.bin;
        out.par_extend(
            (0..bin.len())
                .into_par_iter()
                .with_min_len(4096)
                .filter(|&a| bin[a] >= n_now),
        );
    }

    /// Advances by one substep and returns its length dt_{n_max}; afterwards [`Self::active`] lists the
    /// particles whose steps end at the new time.
    pub fn begin_step(&mut self) -> f64 {
        self.bin_old.copy_from_slice(&self.bin);
        self.frac += 1;
        self.substep()
    }

    /// New bins for the active particles from their steps `dt[i]` (for `active[i]`), collapse.md §4.1:
    /// down at once, up one bin where that bin is synchronised, then the neighbour limiter
    /// n_a ≥ max_b n_b,old − 1; every neighbour is marked to wake to n_now − 1 at the latest.
    /// The new bins read only `bin_old` and the marks are a maximum, so the active particles are
    /// done in parallel with the serial loop's result; on an error the first in `active`'s order
    /// is returned.
    pub fn assign<I: IntoIterator<Item = usize>>(
        &mut self,
        active: &[usize],
        dt: &[f64],
        neighbours: impl Fn(usize) -> I + Sync,
    ) -> Result<(), BinError> {
        use rayon::prelude::*;
        use std::sync::atomic::{AtomicU8, Ordering};
        let wake_to = self.n_now().saturating_sub(1);
        // SAFETY: AtomicU8 has the size, alignment and bit validity of u8, and `self.wake` is
        // borrowed exclusively for the lifetime of the view.
        let wake: &[AtomicU8] =
            unsafe { &*(self.wake.as_mut_slice() as *mut [u8] as *const [AtomicU8]) };
        let (bin, bin_old, dt_max) = (&self.bin, &self.bin_old, self.dt_max);
        let n_max = self.n_max;
        let frac = self.frac;
        let synchronised = |n: u8| n <= n_max && frac.is_multiple_of(1u64 << (n_max - n));
        let new: Vec<Result<u8, BinError>> = active
            .par_iter()
            .zip(dt)
            .with_min_len(64)
            .map(|(&a, &d)| {
                let want = checked_bin(a, d, dt_max)?;
                let old = bin[a];
                let mut n = if want > old {
                    want
                } else if want < old && synchronised(old - 1) {
                    old - 1
                } else {
                    old
                };
                if wake_to == 0 {
                    // n_now ≤ 1 (all active at n_now = 0): no mark is below 0, so none is
                    // raised; the limiter alone, without a second read per neighbour.
                    for b in neighbours(a) {
                        n = n.max(bin_old[b].saturating_sub(1));
                    }
                } else {
                    for b in neighbours(a) {
                        n = n.max(bin_old[b].saturating_sub(1));
                        if wake[b].load(Ordering::Relaxed) < wake_to {
                            wake[b].fetch_max(wake_to, Ordering::Relaxed);
                        }
                    }
                }
                Ok(n)
            })
            .collect();
        for (&a, n) in active.iter().zip(new) {
            self.bin[a] = n?;
        }
        Ok(())
    }

    /// Closes the substep: wakes marked inactive particles into bin min(n_wake, n_max) with their mid-step
    /// time reset to the middle of that bin's current step (collapse.md §4.1, "Waking"), updates n_max
    /// (deeper at once, shallower where the coarser substep grid meets the current time) and opens the
    /// next interval when this one is done. Returns the woken particles.
    pub fn end_step(&mut self, t_mid: &mut [f64]) -> Vec<usize> {
        use rayon::prelude::*;
        let t_rel = self.frac as f64 * self.substep();
        let n_now = self.n_now();
        let (n_max, t0, dt_max) = (self.n_max, self.t0, self.dt_max);
        // Each particle alone (in parallel): its wake mark, bin and t_mid; then the woken ones
        // in index order and the deepest bin.
        let deepest = self
            .bin
            .par_iter_mut()
            .zip(self.wake.par_iter_mut())
            .zip(t_mid.par_iter_mut())
            .with_min_len(4096)
            .map(|((bin, wake), tm)| {
                let w = std::mem::take(wake);
                if *bin < n_now && w > *bin {
                    let n = w.min(n_max);
                    *bin = n;
                    let dt_n = dt_max / 2f64.powi(n as i32);
                    *tm = t0 + ((t_rel / dt_n).floor() + 0.5) * dt_n;
                    // Flag for the collection below (bins are ≤ MAX_BIN < 128).
                    *wake = 0x80;
                }
                *bin
            })
            .max()
            .unwrap_or(0);
        let woken: Vec<usize> = self
            .wake
            .par_iter_mut()
            .enumerate()
            .with_min_len(4096)
            .filter_map(|(b, w)| (std::mem::take(w) == 0x80).then_some(b))
            .collect();
        if deepest > self.n_max {
            self.frac <<= deepest - self.n_max;
            self.n_max = deepest;
        }
        if self.interval_done() {
            self.t0 += self.dt_max;
            self.frac = 0;
            self.n_max = deepest;
        } else if deepest < self.n_max && self.frac.is_multiple_of(1u64 << (self.n_max - deepest)) {
            self.frac >>= self.n_max - deepest;
            self.n_max = deepest;
        }
        woken
    }

    /// Changes dt_max to dt_max/f (f a power of two) at the end of an interval, shifting every bin by
    /// log₂ f so that physical steps are kept, except bin-0 particles when dt_max shrinks
    /// (collapse.md §4.3). Call between `assign` and the kick of the interval's last substep.
    /// Returns the particles whose step changed.
    pub fn rescale_dt_max(&mut self, f: f64) -> Vec<usize> {
        let shift = f.log2().round() as i32;
        let mut changed = Vec::new();
        if shift == 0 || !self.interval_done() {
            return changed;
        }
        for (a, n) in self.bin.iter_mut().enumerate() {
            let new = (*n as i32 - shift).clamp(0, MAX_BIN as i32) as u8;
            if new as i32 != *n as i32 - shift {
                changed.push(a);
            }
            *n = new;
        }
        let t = self.time();
        self.dt_max /= 2f64.powi(shift);
        self.t0 = t - self.dt_max;
        self.n_max = self.bin.iter().copied().max().unwrap_or(0);
        self.frac = 1u64 << self.n_max;
        changed
    }
}

fn checked_bin(particle: usize, dt: f64, dt_max: f64) -> Result<u8, BinError> {
    if dt.is_nan() || dt <= 0.0 {
        return Err(BinError::BadStep { particle, dt });
    }
    bin_for(dt, dt_max).ok_or(BinError::TooShort {
        particle,
        dt,
        floor: dt_max / 2f64.powi(MAX_BIN as i32),
    })
}

/// Phantom's dynamic dt_max (`dtmax_dratio`, collapse.md §4.3), decided once per dt_max interval
/// from the growth of ρ_max.
///
/// One deviation from Phantom: dt_max doubles only where t lies on the doubled grid, also when
/// ρ_max fell by ≥ dratio² (p > 1), which Phantom doubles at once. Off the grid the interval ends
/// would leave the multiples of the starting dt_max, so t_end and the dump times (validated to be
/// such multiples) would no longer be interval ends and a run could stop past t_end. The cost is at
/// most one more interval at the shorter dt_max.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynamicDtMax {
    /// Density ratio per bin change (Phantom's `dtmax_dratio`, 1.258 in the collapse).
    pub dratio: f64,
    /// Upper limit of dt_max.
    pub dt_max_max: f64,
    /// Lower limit of dt_max (0: none).
    pub dt_max_min: f64,
    /// ρ_max at the previous decision.
    pub rho_old: f64,
}

impl DynamicDtMax {
    /// The factor f (dt_max ← dt_max/f: 1/2 doubles, 2 or 4 shrink, 1 keeps) for the new ρ_max at time t.
    pub fn decide(&mut self, rho_new: f64, t: f64, dt_max: f64) -> f64 {
        let r = (rho_new / self.rho_old).log10() / self.dratio.log10();
        self.rho_old = rho_new;
        let mut p = -(r.trunc() as i64);
        if r.abs() < 0.5 {
            p = 1;
        }
        p = p.min(5);
        if p >= 1 {
            let on_grid = {
                let fr = (t / (2.0 * dt_max)).fract();
                !(fr > 0.25 && fr < 0.75)
            };
            if 2.0 * dt_max <= self.dt_max_max * (1.0 + 1e-12) && on_grid {
                return 0.5;
            }
        } else if p <= -1 {
            let f = 2f64.powi(p.unsigned_abs().min(2) as i32);
            if dt_max / f >= self.dt_max_min {
                return f;
            }
        }
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The parallel active list is the serial filter, in index order.
    #[test]
    fn active_list_is_the_ordered_filter() {
        let mut seed = 3u64;
        let bins: Vec<u8> = (0..20_000)
            .map(|_| (crate::gravity::problems::uniform(&mut seed) * 6.0) as u8)
            .collect();
        for frac in [0, 1, 2, 4, 6, 8, 32] {
            let s = BlockSteps::from_parts(1.0, 0.0, frac, bins.clone()).unwrap();
            let mut got = vec![7];
            s.active(&mut got);
            let want: Vec<usize> = (0..bins.len()).filter(|&a| s.is_active(a)).collect();
            assert_eq!(got, want, "frac {frac}");
        }
    }

    #[test]
    fn bins_of_steps() {
        assert_eq!(bin_for(2.0, 1.0), Some(0));
        assert_eq!(bin_for(1.0, 1.0), Some(0));
        assert_eq!(bin_for(0.5, 1.0), Some(1));
        assert_eq!(bin_for(0.4999999, 1.0), Some(2));
        assert_eq!(bin_for(0.26, 1.0), Some(2));
        for n in 0..=MAX_BIN {
            let d = 2f64.powi(-(n as i32));
            assert_eq!(bin_for(d, 1.0), Some(n), "dt_max/2^{n}");
            assert!(1.0 / 2f64.powi(bin_for(d * 1.3, 1.0).unwrap() as i32) <= d * 1.3);
        }
        assert_eq!(bin_for(1e-10, 1.0), None);
        assert!(matches!(
            BlockSteps::new(&[0.1, f64::NAN], 1.0, 0.0),
            Err(BinError::BadStep { particle: 1, .. })
        ));
        assert!(matches!(
            BlockSteps::new(&[0.1, 0.0], 1.0, 0.0),
            Err(BinError::BadStep { particle: 1, .. })
        ));
    }

    /// One step of the block leapfrog of the module docs for non-interacting oscillators a = −ω²x.
    struct Osc {
        x: Vec<f64>,
        v: Vec<f64>,
        acc: Vec<f64>,
        t_mid: Vec<f64>,
        w2: Vec<f64>,
        bs: BlockSteps,
        active: Vec<usize>,
        evaluations: usize,
        woken: usize,
    }

    impl Osc {
        fn new(w: &[f64], dt: impl Fn(usize, f64) -> f64, dt_max: f64) -> Self {
            let n = w.len();
            let x = vec![1.0; n];
            let w2: Vec<f64> = w.iter().map(|w| w * w).collect();
            let acc: Vec<f64> = (0..n).map(|a| -w2[a] * x[a]).collect();
            let dts: Vec<f64> = (0..n).map(|a| dt(a, 0.0)).collect();
            let bs = BlockSteps::new(&dts, dt_max, 0.0).unwrap();
            let t_mid = (0..n).map(|a| 0.5 * bs.step_of(a)).collect();
            Self {
                x,
                v: vec![0.0; n],
                acc,
                t_mid,
                w2,
                bs,
                active: Vec::new(),
                evaluations: 0,
                woken: 0,
            }
        }
        fn step(
            &mut self,
            dt_of: &impl Fn(usize, f64) -> f64,
            nb: &(impl Fn(usize) -> Vec<usize> + Sync),
        ) {
            let t = self.bs.time();
            let n = self.x.len();
            for a in 0..n {
                self.v[a] += (self.t_mid[a] - t) * self.acc[a];
            }
            let dt = self.bs.begin_step();
            for a in 0..n {
                self.x[a] += dt * self.v[a];
            }
            let t = self.bs.time();
            self.bs.active(&mut self.active);
            let act = self.active.clone();
            let mut dts = Vec::new();
            for &a in &act {
                self.acc[a] = -self.w2[a] * self.x[a];
                dts.push(dt_of(a, t));
            }
            self.evaluations += act.len();
            self.bs.assign(&act, &dts, nb).unwrap();
            for &a in &act {
                let s = t - self.t_mid[a] + 0.5 * self.bs.step_of(a);
                self.v[a] += s * self.acc[a];
                self.t_mid[a] += s;
            }
            for a in 0..n {
                self.v[a] += (t - self.t_mid[a]) * self.acc[a];
            }
            self.woken += self.bs.end_step(&mut self.t_mid).len();
        }
    }

    /// Global KDK leapfrog of one oscillator with a fixed step.
    fn leapfrog(w: f64, dt: f64, steps: usize) -> (f64, f64) {
        let (mut x, mut v) = (1.0, 0.0);
        for _ in 0..steps {
            v -= 0.5 * dt * w * w * x;
            x += dt * v;
            v -= 0.5 * dt * w * w * x;
        }
        (x, v)
    }

    /// With fixed bins, each independent particle follows its own global leapfrog with its own step:
    /// bins 0, 2 and 5 over 3 intervals agree with 3, 12 and 96 global steps to rounding (1e-13).
    #[test]
    fn fixed_bins_match_each_particles_own_leapfrog() {
        let steps = [1.0, 0.25, 1.0 / 32.0];
        let w = [0.3, 1.1, 4.0];
        let dt = |a: usize, _t: f64| steps[a];
        let mut o = Osc::new(&w, dt, 1.0);
        // Start: all in bin 5; they climb one bin per synchronised step to their own.
        while o.bs.time() < 3.0 - 1e-12 {
            o.step(&dt, &|_| vec![]);
        }
        let o2 = {
            // The same run, started in the particles' own bins (no climb), to compare bitwise-ish.
            let mut o = Osc::new(&w, dt, 1.0);
            o.bs = BlockSteps::from_parts(1.0, 0.0, 0, vec![0, 2, 5]).unwrap();
            o.t_mid = (0..3).map(|a| 0.5 * steps[a]).collect();
            while o.bs.time() < 3.0 - 1e-12 {
                o.step(&dt, &|_| vec![]);
            }
            o
        };
        assert_eq!(o2.bs.bins(), &[0, 2, 5]);
        for a in 0..3 {
            let (x, v) = leapfrog(w[a], steps[a], (3.0 / steps[a]).round() as usize);
            let e = (o2.x[a] - x).abs().max((o2.v[a] - v).abs());
            println!("particle {a}: |block − own leapfrog| = {e:.2e} (tolerance 1e-13)");
            assert!(e < 1e-13, "particle {a}: {e:e}");
        }
        assert_eq!(o.bs.bins(), &[0, 2, 5]);
        assert!((o.bs.time() - 3.0).abs() < 1e-14);
    }

    /// Second order: an oscillator with ω dt_max fixed in bins and a neighbour at a 4× shorter step
    /// converges as dt²: the error ratio on halving both steps is 4 ± 0.2.
    #[test]
    fn block_leapfrog_is_second_order() {
        let err = |dt_max: f64| {
            let w = [1.0, 2.0];
            let dt = move |a: usize, _t: f64| if a == 0 { dt_max } else { dt_max / 4.0 };
            let mut o = Osc::new(&w, dt, dt_max);
            let t_end = 2.0;
            while o.bs.time() < t_end - 1e-12 {
                o.step(&dt, &|_| vec![]);
            }
            let t = o.bs.time();
            (0..2)
                .map(|a| (o.x[a] - (w[a] * t).cos()).abs())
                .fold(0.0, f64::max)
        };
        let (e1, e2) = (err(0.1), err(0.05));
        println!(
            "block leapfrog errors {e1:.3e} → {e2:.3e}, ratio {:.3} (expect 4 ± 0.2)",
            e1 / e2
        );
        assert!((e1 / e2 - 4.0).abs() < 0.2);
    }

    /// A chain of oscillators whose steps vary in time (a core of short steps moving along it): at every
    /// substep the limiter holds (n_a ≥ n_b,old − 1 for neighbours), moves to longer steps are one bin
    /// and onto a synchronised bin, and n_max is the deepest bin; the worst energy error converges as
    /// dt² (ratio 4 ± 0.6 on halving every step) with a fraction of the global scheme's particle-steps.
    #[test]
    fn schedule_invariants_on_a_chain() {
        let run = |scale: f64| {
            let n = 64;
            let w: Vec<f64> = (0..n).map(|a| 0.5 + a as f64 / n as f64).collect();
            let dt = move |a: usize, t: f64| {
                let c = (8.0 + 6.0 * t) % 64.0;
                let d = (a as f64 - c).abs();
                scale * (0.5f64).powf((6.0 - d).max(0.0)) + 1e-4
            };
            let nb = |a: usize| -> Vec<usize> {
                [a.wrapping_sub(1), a + 1]
                    .into_iter()
                    .filter(|&b| b < 64)
                    .collect()
            };
            let mut o = Osc::new(&w, dt, 1.0);
            let mut steps_global = 0usize;
            while o.bs.time() < 4.0 - 1e-12 {
                let before = o.bs.bins().to_vec();
                let t_rel_next = o.bs.time() - o.bs.parts().1 + o.bs.substep();
                o.step(&dt, &nb);
                steps_global += n;
                let bs = &o.bs;
                assert_eq!(bs.n_max(), *bs.bins().iter().max().unwrap());
                for a in 0..n {
                    let (old, new) = (before[a], bs.bins()[a]);
                    if new < old && o.active.contains(&a) {
                        assert_eq!(new, old - 1, "particle {a} moved up by more than one bin");
                        let k = t_rel_next / bs.dt_of_bin(new);
                        assert!(
                            (k - k.round()).abs() < 1e-9,
                            "{a} moved onto an unsynchronised bin"
                        );
                    }
                }
                for &a in &o.active {
                    for b in nb(a) {
                        assert!(bs.bins()[a] + 1 >= before[b], "limiter: {a} vs {b}");
                    }
                }
            }
            let mut worst: f64 = 0.0;
            for a in 0..n {
                let e = 0.5 * o.v[a] * o.v[a] + 0.5 * o.w2[a] * o.x[a] * o.x[a];
                worst = worst.max((e / (0.5 * o.w2[a]) - 1.0).abs());
            }
            println!(
                "chain, step scale {scale}: {} particle-steps against {steps_global} global, \
                 worst energy error {worst:.3e}, {} woken",
                o.evaluations, o.woken
            );
            assert!(o.evaluations * 4 < steps_global);
            assert!(o.woken > 0, "the moving core must wake particles");
            worst
        };
        let (e1, e2) = (run(0.2), run(0.1));
        println!("energy error ratio {:.3} (expect 4 ± 0.6)", e1 / e2);
        assert!((e1 / e2 - 4.0).abs() < 0.6);
    }

    /// n_max deepens mid-interval (the counter scales by 2^Δ, time unchanged) and shrinks only
    /// where the coarser grid meets the current time.
    #[test]
    fn deepening_keeps_time() {
        let mut bs = BlockSteps::from_parts(1.0, 0.0, 0, vec![1, 1]).unwrap();
        let mut t_mid = vec![0.25, 0.25];
        let dt = bs.begin_step();
        assert_eq!(dt, 0.5);
        let mut act = Vec::new();
        bs.active(&mut act);
        assert_eq!(act, vec![0, 1]);
        bs.assign(&act, &[0.5, 0.1], |_| Vec::new()).unwrap();
        bs.end_step(&mut t_mid);
        assert_eq!(bs.bins(), &[1, 4]);
        assert_eq!(bs.n_max(), 4);
        assert_eq!(bs.time(), 0.5);
        // Particle 1 climbs back one bin per synchronised step; n_max follows, and the substeps
        // land exactly on the end of the interval.
        while bs.time() < 1.0 {
            bs.begin_step();
            bs.active(&mut act);
            let dts: Vec<f64> = act.iter().map(|_| 0.5).collect();
            bs.assign(&act, &dts, |_| Vec::new()).unwrap();
            bs.end_step(&mut t_mid);
        }
        assert_eq!(bs.time(), 1.0);
        assert_eq!(bs.bins(), &[1, 1]);
        assert_eq!(bs.n_max(), 1);
    }

    /// The dynamic dt_max rule of collapse.md §4.3 (dratio 1.258).
    #[test]
    fn dynamic_dt_max_rule() {
        let mut d = DynamicDtMax {
            dratio: 1.258,
            dt_max_max: 1.0,
            dt_max_min: 0.0,
            rho_old: 1.0,
        };
        let mut f = |grow: f64, t: f64, dt_max: f64| {
            let r = d.rho_old * grow;
            d.decide(r, t, dt_max)
        };
        assert_eq!(f(1.10, 0.0, 0.25), 0.5, "growth < 1.122: double");
        assert_eq!(
            f(1.10, 0.25, 0.25),
            1.0,
            "p = 1 off the doubled grid: refused"
        );
        assert_eq!(f(1.10, 0.0, 1.0), 1.0, "2 dt_max above dt_max_max: refused");
        assert_eq!(f(1.20, 0.0, 0.25), 1.0, "1.122 … 1.258: keep");
        assert_eq!(f(1.30, 0.0, 0.25), 2.0, "1.258 … 1.582: halve");
        assert_eq!(f(1.70, 0.0, 0.25), 4.0, "≥ 1.582: quarter");
        assert_eq!(f(3.00, 0.0, 0.25), 4.0, "at most two bins");
        assert_eq!(
            f(1.0 / 1.3, 0.0, 0.25),
            0.5,
            "fall by 1.258 … 1.582: p = 1, double on the grid"
        );
        assert_eq!(
            f(1.0 / 1.3, 0.25, 0.25),
            1.0,
            "p = 1 off the doubled grid: refused"
        );
        assert_eq!(
            f(1.0 / 1.7, 0.25, 0.25),
            1.0,
            "p = 2 off the doubled grid: refused too (deviation from Phantom, see the type's docs)"
        );
        assert_eq!(
            f(1.0 / 1.7, 0.5, 0.25),
            0.5,
            "p = 2 on the doubled grid: double"
        );
    }

    #[test]
    fn rescale_keeps_physical_steps() {
        let mut bs = BlockSteps::from_parts(1.0, 0.0, 0, vec![0, 1, 3]).unwrap();
        let mut t_mid = vec![0.5, 0.25, 0.0625];
        let mut act = Vec::new();
        loop {
            bs.begin_step();
            if bs.interval_done() {
                break;
            }
            bs.active(&mut act);
            let dts: Vec<f64> = act.iter().map(|&a| bs.step_of(a)).collect();
            bs.assign(&act, &dts, |_| Vec::new()).unwrap();
            bs.end_step(&mut t_mid);
        }
        let before: Vec<f64> = (0..3).map(|a| bs.step_of(a)).collect();
        let changed = bs.rescale_dt_max(2.0);
        assert_eq!(changed, vec![0]);
        assert_eq!(bs.dt_max(), 0.5);
        assert_eq!(bs.step_of(0), 0.5);
        assert_eq!((bs.step_of(1), bs.step_of(2)), (before[1], before[2]));
        assert!(bs.interval_done());
        assert_eq!(bs.time(), 1.0);
    }
}
