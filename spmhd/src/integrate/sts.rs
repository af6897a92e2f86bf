//! Super-timestepping for the stiff diffusive terms (Ohmic and ambipolar): the Chebyshev scheme of
//! Alexiades, Amiez & Gremaud (1996, AAG96) with Phantom's choice of N and ν, and the second-order
//! Runge–Kutta–Legendre scheme RKL2 (Meyer, Balsara & Aslam 2014, MBA14). Hall is never super-stepped.
//!
//! Both act on any operator dy/dt = L(y) given as a [`Diffusion`]; the caller supplies the explicit
//! stability limit `dt_diff` (C_diff h²/η already includes the safety factor).
use thiserror::Error;

/// A stiff diffusive right-hand side dy/dt = L(y).
pub trait Diffusion {
    /// Writes L(y) into `dydt`.
    fn rate(&mut self, y: &[f64], dydt: &mut [f64]);
}

/// Errors of the step planners.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum StsError {
    /// dt or dt_diff is not a positive finite number.
    #[error(
        "super-timestep needs finite dt > 0 and dt_diff > 0 (dt = {dt:e}, dt_diff = {dt_diff:e})"
    )]
    BadStep { dt: f64, dt_diff: f64 },
    /// The step would need more than [`MAX_SUBSTEPS`] sub-steps.
    #[error("dt/dt_diff = {ratio:e} needs more than {MAX_SUBSTEPS} sub-steps")]
    TooManySubsteps { ratio: f64 },
}

/// Phantom's limits [utils_supertimestep.F90:39-46]: at most 12 Chebyshev sub-steps per mega-step,
/// ν ≥ 1e-4, first sub-step ≤ 20 dt_diff, 256 sub-steps in all.
pub const MAX_N: usize = 12;
pub const MIN_NU: f64 = 1e-4;
pub const MAX_FIRST_OVER_DIFF: f64 = 20.0;
pub const MAX_SUBSTEPS: usize = 256;

/// Sum of the AAG96 sub-steps over dt_d: N/(2√ν)·[(1+√ν)^{2N} − (1−√ν)^{2N}]/[(1+√ν)^{2N} + (1−√ν)^{2N}]
/// (AAG96 eq. 10), which runs from N² (ν → 0) down to N/2 (ν = 1).
pub fn aag_span(n: usize, nu: f64) -> f64 {
    let s = nu.sqrt();
    // Divide through by (1+√ν)^{2N}: r = ((1−√ν)/(1+√ν))^{2N} ∈ [0, 1).
    let r = ((1.0 - s) / (1.0 + s)).powi(2 * n as i32);
    n as f64 / (2.0 * s) * (1.0 - r) / (1.0 + r)
}

/// The j-th AAG96 sub-step (j = 1..N): τ_j = dt_d/[(ν − 1) cos(π(2j − 1)/(2N)) + 1 + ν] (AAG96 eq. 9).
pub fn aag_substep(j: usize, n: usize, nu: f64, dt_d: f64) -> f64 {
    let c = (std::f64::consts::PI * (2 * j - 1) as f64 / (2 * n) as f64).cos();
    dt_d / ((nu - 1.0) * c + 1.0 + nu)
}

/// ν ∈ [1e-10, 1) such that aag_span(N, ν) = target, by bisection in ln ν (the span decreases
/// monotonically with ν). Below ν ≈ 1e-10 the span is not resolved in double precision; Phantom rejects
/// ν < 1e-4 anyway.
pub fn aag_nu(n: usize, target: f64) -> Option<f64> {
    let nf = n as f64;
    let (mut lo, mut hi) = ((1e-10f64).ln(), 0.0f64);
    if !(target > 0.5 * nf && target < aag_span(n, lo.exp())) {
        return None;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if aag_span(n, mid.exp()) > target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-15 {
            break;
        }
    }
    Some((0.5 * (lo + hi)).exp())
}

/// How one step dt is split.
#[derive(Clone, Debug, PartialEq)]
pub enum StsPlan {
    /// dt is already stable: one explicit sub-step.
    Explicit,
    /// `mega` equal mega-steps, each made of the N Chebyshev sub-steps `tau` (AAG96).
    Chebyshev {
        mega: usize,
        nu: f64,
        dt_d: f64,
        tau: Vec<f64>,
    },
    /// Plain equal sub-steps (Phantom's fallback when Chebyshev steps would not save work).
    Equal { n: usize, tau: f64 },
}

impl StsPlan {
    /// Right-hand-side evaluations the plan costs.
    pub fn evaluations(&self) -> usize {
        match self {
            StsPlan::Explicit => 1,
            StsPlan::Chebyshev { mega, tau, .. } => mega * tau.len(),
            StsPlan::Equal { n, .. } => *n,
        }
    }
}

/// Phantom's choice of N and ν [utils_supertimestep.F90:371-460]: for safety factors c = 0.90, 0.85, …,
/// 0.05 try N = ⌊√(dt_m/(c dt_diff))⌋ + 1 and dt_d = dt_m/(c N²) (so dt_d < dt_diff, AAG96's stability
/// condition, by construction) with ν from aag_span(N, ν) = c N²; reject N > 12, ν < 1e-4 or τ_1 > 20 dt_diff;
/// if no c works, split dt into more mega-steps dt_m = dt/M. Fall back to ⌊dt/dt_diff⌋ + 1 equal steps when
/// that is no dearer.
pub fn plan(dt: f64, dt_diff: f64) -> Result<StsPlan, StsError> {
    if !(dt.is_finite() && dt > 0.0 && dt_diff.is_finite() && dt_diff > 0.0) {
        return Err(StsError::BadStep { dt, dt_diff });
    }
    if dt <= dt_diff {
        return Ok(StsPlan::Explicit);
    }
    let n_real = (dt / dt_diff).floor() as usize + 1;
    for mega in 1..=MAX_SUBSTEPS {
        let dt_m = dt / mega as f64;
        for k in 0..18 {
            let c = 0.90 - 0.05 * k as f64;
            let n = (dt_m / (c * dt_diff)).sqrt().floor() as usize + 1;
            if n > MAX_N {
                continue;
            }
            if n * mega >= n_real {
                return equal(n_real, dt);
            }
            let dt_d = dt_m / (c * (n * n) as f64);
            let Some(nu) = aag_nu(n, c * (n * n) as f64) else {
                continue;
            };
            if nu < MIN_NU {
                continue;
            }
            let tau: Vec<f64> = (1..=n).map(|j| aag_substep(j, n, nu, dt_d)).collect();
            if tau[0] > MAX_FIRST_OVER_DIFF * dt_diff {
                continue;
            }
            // Rescale the rounding residual so the sub-steps sum to dt_m exactly.
            let sum: f64 = tau.iter().sum();
            let tau = tau.iter().map(|t| t * dt_m / sum).collect();
            return Ok(StsPlan::Chebyshev {
                mega,
                nu,
                dt_d,
                tau,
            });
        }
        if mega * MAX_N >= n_real {
            return equal(n_real, dt);
        }
    }
    Err(StsError::TooManySubsteps {
        ratio: dt / dt_diff,
    })
}

fn equal(n: usize, dt: f64) -> Result<StsPlan, StsError> {
    if n > MAX_SUBSTEPS {
        return Err(StsError::TooManySubsteps { ratio: dt });
    }
    Ok(StsPlan::Equal {
        n,
        tau: dt / n as f64,
    })
}

/// Scratch vectors for the steppers (reuse between steps to avoid allocation).
#[derive(Default, Clone, Debug)]
pub struct Scratch {
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    d: Vec<f64>,
}

impl Scratch {
    fn ensure(&mut self, n: usize) {
        for v in [&mut self.a, &mut self.b, &mut self.c, &mut self.d] {
            v.resize(n, 0.0);
        }
    }
}

fn euler(op: &mut impl Diffusion, y: &mut [f64], tau: f64, k: &mut [f64]) {
    op.rate(y, k);
    for (yi, ki) in y.iter_mut().zip(k.iter()) {
        *yi += tau * ki;
    }
}

/// Advances y by dt with the plan; returns the number of evaluations of L.
pub fn sts_step(
    op: &mut impl Diffusion,
    y: &mut [f64],
    dt: f64,
    dt_diff: f64,
    s: &mut Scratch,
) -> Result<usize, StsError> {
    s.ensure(y.len());
    let p = plan(dt, dt_diff)?;
    match &p {
        StsPlan::Explicit => euler(op, y, dt, &mut s.a),
        StsPlan::Chebyshev { mega, tau, .. } => {
            for _ in 0..*mega {
                for &t in tau {
                    euler(op, y, t, &mut s.a);
                }
            }
        }
        StsPlan::Equal { n, tau } => {
            for _ in 0..*n {
                euler(op, y, *tau, &mut s.a);
            }
        }
    }
    Ok(p.evaluations())
}

/// Stages RKL2 needs for a stable step dt: the smallest s ≥ 2 with (s² + s − 2)/4 · dt_diff ≥ dt
/// (MBA14 eq. 18, with dt_diff the forward-Euler limit including its safety factor).
pub fn rkl2_stages(dt: f64, dt_diff: f64) -> Result<usize, StsError> {
    if !(dt.is_finite() && dt > 0.0 && dt_diff.is_finite() && dt_diff > 0.0) {
        return Err(StsError::BadStep { dt, dt_diff });
    }
    let ratio = dt / dt_diff;
    // s² + s − 2 − 4 ratio ≥ 0.
    let s = ((-1.0 + (9.0 + 16.0 * ratio).sqrt()) / 2.0).ceil() as usize;
    let s = s.max(2);
    if s > MAX_SUBSTEPS {
        return Err(StsError::TooManySubsteps { ratio });
    }
    Ok(s)
}

/// One RKL2 step of s stages (MBA14 eqs. 16–17): second order, stable for dt ≤ dt_diff (s²+s−2)/4.
/// Returns the number of evaluations of L (s).
pub fn rkl2_step(
    op: &mut impl Diffusion,
    y: &mut [f64],
    dt: f64,
    s: usize,
    scr: &mut Scratch,
) -> usize {
    let n = y.len();
    scr.ensure(n);
    let b = |j: usize| {
        if j < 3 {
            1.0 / 3.0
        } else {
            (j * j + j - 2) as f64 / (2.0 * (j * (j + 1)) as f64)
        }
    };
    let sf = s as f64;
    let w1 = 4.0 / (sf * sf + sf - 2.0);
    let Scratch {
        a: y0,
        b: m0,
        c: yjm1,
        d: yjm2,
    } = scr;
    y0.copy_from_slice(y);
    op.rate(y0, m0);
    // Y1 = Y0 + μ̃1 dt M(Y0), μ̃1 = b1 w1.
    let mu1 = b(1) * w1;
    for i in 0..n {
        yjm2[i] = y0[i];
        yjm1[i] = y0[i] + mu1 * dt * m0[i];
    }
    for j in 2..=s {
        let jf = j as f64;
        let mu = (2.0 * jf - 1.0) / jf * b(j) / b(j - 1);
        let nu = -(jf - 1.0) / jf * b(j) / b(j - 2);
        let mut_ = mu * w1;
        let gam = -(1.0 - b(j - 1)) * mut_;
        op.rate(yjm1, y);
        for i in 0..n {
            let yj = mu * yjm1[i]
                + nu * yjm2[i]
                + (1.0 - mu - nu) * y0[i]
                + mut_ * dt * y[i]
                + gam * dt * m0[i];
            yjm2[i] = yjm1[i];
            yjm1[i] = yj;
        }
    }
    y.copy_from_slice(yjm1);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Periodic 1D diffusion dy/dt = η ∂²y/∂x² with the 3-point Laplacian on n cells.
    struct Rod {
        eta: f64,
        dx: f64,
        evaluations: usize,
    }

    impl Diffusion for Rod {
        fn rate(&mut self, y: &[f64], d: &mut [f64]) {
            self.evaluations += 1;
            let n = y.len();
            let c = self.eta / (self.dx * self.dx);
            for i in 0..n {
                d[i] = c * (y[(i + n - 1) % n] - 2.0 * y[i] + y[(i + 1) % n]);
            }
        }
    }

    /// One decaying mode, dy/dt = −λ y.
    struct Mode(f64);
    impl Diffusion for Mode {
        fn rate(&mut self, y: &[f64], d: &mut [f64]) {
            d[0] = -self.0 * y[0];
        }
    }

    /// A sine mode of the discrete Laplacian decays exactly as exp(−λt), λ = 4η/dx² sin²(k dx/2), so the
    /// error measured is the time integrator's alone.
    fn decay_error(method: &str, ratio: f64) -> (f64, usize) {
        let n = 64;
        let dx = 1.0 / n as f64;
        let eta = 1.0;
        let dt_diff = 0.5 * dx * dx / eta; // forward-Euler limit for the 3-point Laplacian
        let k = 2.0 * std::f64::consts::PI;
        let lambda = 4.0 * eta / (dx * dx) * (0.5 * k * dx).sin().powi(2);
        let t_end = 0.02;
        let dt = ratio * dt_diff;
        let steps = (t_end / dt).ceil() as usize;
        let dt = t_end / steps as f64;
        let mut y: Vec<f64> = (0..n).map(|i| (k * (i as f64 + 0.5) * dx).sin()).collect();
        let mut op = Rod {
            eta,
            dx,
            evaluations: 0,
        };
        let mut scr = Scratch::default();
        scr.ensure(n);
        for _ in 0..steps {
            match method {
                "explicit" => {
                    let m = (dt / dt_diff).ceil() as usize;
                    for _ in 0..m {
                        euler(&mut op, &mut y, dt / m as f64, &mut scr.a);
                    }
                }
                "sts" => {
                    sts_step(&mut op, &mut y, dt, dt_diff, &mut scr).unwrap();
                }
                "rkl2" => {
                    let s = rkl2_stages(dt, dt_diff).unwrap();
                    rkl2_step(&mut op, &mut y, dt, s, &mut scr);
                }
                _ => unreachable!(),
            }
        }
        let amp = (-lambda * t_end).exp();
        let err = (0..n)
            .map(|i| (y[i] - amp * (k * (i as f64 + 0.5) * dx).sin()).abs())
            .fold(0.0, f64::max)
            / amp;
        (err, op.evaluations)
    }

    #[test]
    fn chebyshev_substeps_sum_to_the_step_and_respect_stability() {
        for &ratio in &[1.5, 3.0, 10.0, 30.0, 100.0, 1000.0] {
            let p = plan(ratio, 1.0).unwrap();
            match &p {
                StsPlan::Chebyshev {
                    mega,
                    tau,
                    dt_d,
                    nu,
                } => {
                    let total: f64 = tau.iter().sum::<f64>() * *mega as f64;
                    assert!((total - ratio).abs() < 1e-12 * ratio, "{ratio}: {total}");
                    assert!(*dt_d < 1.0 && *nu >= MIN_NU && *nu < 1.0);
                    let span = aag_span(tau.len(), *nu) * dt_d * *mega as f64;
                    assert!(
                        (span - ratio).abs() < 1e-9 * ratio,
                        "AAG96 eq. 10: {span} vs {ratio}"
                    );
                    // Amplification of every mode with λ dt_d ≤ 2 (stable for dt_d): |Π(1 − λτ_j)| ≤ 1.
                    for i in 0..=200 {
                        let x = 2.0 / dt_d * i as f64 / 200.0;
                        let g: f64 = tau.iter().map(|t| 1.0 - x * t).product();
                        assert!(
                            g.abs() <= 1.0 + 1e-9,
                            "ratio {ratio}, λ = {x}: |G| = {}",
                            g.abs()
                        );
                    }
                }
                StsPlan::Equal { n, .. } => assert!(*n >= ratio as usize),
                StsPlan::Explicit => panic!("{ratio} > 1 cannot be explicit"),
            }
            eprintln!(
                "dt/dt_diff = {ratio}: {} evaluations ({p:?})",
                p.evaluations()
            );
        }
        assert_eq!(plan(0.5, 1.0).unwrap(), StsPlan::Explicit);
        assert!(plan(-1.0, 1.0).is_err() && plan(1.0, f64::NAN).is_err());
    }

    #[test]
    fn rkl2_is_stable_up_to_its_limit_and_second_order() {
        // Amplification of one mode: |R(λ dt)| ≤ 1 for λ dt ≤ 2 (s²+s−2)/4 · … with dt_diff = 1/λ_max·2.
        for s in [2usize, 3, 5, 10, 20] {
            let dt = (s * s + s - 2) as f64 / 4.0; // dt_diff = 1, so λ ≤ 2 is the explicit range
            for i in 0..=100 {
                let lam = 2.0 * i as f64 / 100.0;
                let mut y = [1.0];
                rkl2_step(&mut Mode(lam), &mut y, dt, s, &mut Scratch::default());
                assert!(
                    y[0].abs() <= 1.0 + 1e-12,
                    "s = {s}, λ = {lam}: R = {}",
                    y[0]
                );
            }
        }
        let (e1, _) = decay_error("rkl2", 4.0);
        let (e2, _) = decay_error("rkl2", 2.0);
        eprintln!("RKL2 decay error at dt/dt_diff = 4: {e1:.3e}, 2: {e2:.3e} (ratio {:.2}, 2nd order → ~4)", e1 / e2);
        assert!(e1 / e2 > 3.0);
    }

    /// Error against cost on the decaying sine mode. AAG96 is first order in its super-step, so its error
    /// grows with dt/dt_diff (bounded here by that ratio times the explicit error); RKL2 is second order
    /// and stays below explicit Euler's error up to dt/dt_diff = 30. Both cost fewer evaluations.
    #[test]
    fn sts_and_rkl2_cost_less_than_explicit() {
        let (ee, ne) = decay_error("explicit", 1.0);
        for ratio in [10.0, 30.0, 100.0] {
            let (es, ns) = decay_error("sts", ratio);
            let (er, nr) = decay_error("rkl2", ratio);
            eprintln!(
                "dt/dt_diff = {ratio}: explicit err {ee:.2e} ({ne} evals), STS {es:.2e} ({ns}), RKL2 {er:.2e} ({nr})"
            );
            assert!(ns < ne && nr < ne);
            assert!(es < ratio * ee);
            if ratio <= 30.0 {
                assert!(er < ee);
            }
        }
    }

    /// Why AAG96 cannot match a second-order explicit step: for one mode dy/dt = −λy its super-step
    /// multiplies by G = Π_j (1 − λτ_j) = 1 − λΔT + λ²(ΔT² − Σ_j τ_j²)/2 + O(λ³), so
    /// G − e^{−λΔT} = −λ² Σ_j τ_j²/2 + O(λ³): first order for any N and ν, with Σ τ_j² ≥ ΔT²/N. RKL2's
    /// stages are a recursion, not a product of Euler factors, and its error is O(λ³).
    #[test]
    fn aag96_error_is_half_lambda_squared_sum_of_squared_substeps() {
        for ratio in [3.0, 10.0, 30.0, 100.0] {
            let StsPlan::Chebyshev { mega, tau, .. } = plan(ratio, 1.0).unwrap() else {
                panic!("{ratio}: expected a Chebyshev plan");
            };
            let dt_m = ratio / mega as f64;
            let sum2: f64 = tau.iter().map(|t| t * t).sum();
            assert!(sum2 >= dt_m * dt_m / tau.len() as f64);
            for lam in [1e-4, 1e-3] {
                let g: f64 = tau.iter().map(|t| 1.0 - lam * t).product();
                let err = g - (-lam * dt_m).exp();
                let predicted = -0.5 * lam * lam * sum2;
                // The O(λ³) remainder is ~λΔT relative to the leading term.
                assert!(
                    (err / predicted - 1.0).abs() < 2.0 * lam * dt_m + 1e-6,
                    "ratio {ratio}, λ {lam}: {err:e} vs {predicted:e}"
                );
                let mut y = [1.0];
                let s = rkl2_stages(dt_m, 1.0).unwrap();
                rkl2_step(&mut Mode(lam), &mut y, dt_m, s, &mut Scratch::default());
                let err2 = (y[0] - (-lam * dt_m).exp()).abs();
                assert!(
                    err2 < (lam * dt_m).powi(3),
                    "RKL2 ratio {ratio}, λ {lam}: {err2:e} not O(λ³) (AAG96 {predicted:e})"
                );
            }
            eprintln!(
                "dt/dt_diff = {ratio}: N = {}, mega = {mega}, Σ τ² / (ΔT²/N) = {:.2}",
                tau.len(),
                sum2 / (dt_m * dt_m / tau.len() as f64)
            );
        }
    }

    #[test]
    fn explicit_stepping_at_the_super_step_blows_up() {
        let n = 64;
        let dx = 1.0 / n as f64;
        let dt_diff = 0.5 * dx * dx;
        // Round-off-level noise in the shortest mode grows by |1 − 4| per step at dt = 2 dt_diff·… here 30×.
        let mut y: Vec<f64> = (0..n)
            .map(|i| if i % 2 == 0 { 1e-12 } else { -1e-12 })
            .collect();
        let mut op = Rod {
            eta: 1.0,
            dx,
            evaluations: 0,
        };
        let mut k = vec![0.0; n];
        for _ in 0..10 {
            euler(&mut op, &mut y, 30.0 * dt_diff, &mut k);
        }
        let big = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut z: Vec<f64> = (0..n)
            .map(|i| if i % 2 == 0 { 1e-12 } else { -1e-12 })
            .collect();
        let mut scr = Scratch::default();
        for _ in 0..10 {
            sts_step(&mut op, &mut z, 30.0 * dt_diff, dt_diff, &mut scr).unwrap();
        }
        let small = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        eprintln!("after 10 steps at 30 dt_diff: explicit {big:.2e}, STS {small:.2e}");
        assert!(big > 1.0 && small <= 1e-12);
    }
}
