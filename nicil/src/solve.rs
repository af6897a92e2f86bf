//! Newton–Raphson solve of the cosmic-ray network with NICIL's acceptance rules and fallback guesses
//! (spec §6.5), a tight polishing step, and an LU factorisation with partial pivoting.
use crate::constants::{ion, neutral, EPS, ION_PARENT};
use crate::cosmic_rays::{NetworkModel, NetworkPoint};
use crate::structured::NetworkJacobian;

/// A factorisation or Newton step failed: zero or non-finite pivot, non-finite value, or a runaway component.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepFailed;

/// Scratch space for one solve, reused between calls on the same thread (no allocation per point).
#[derive(Default)]
pub struct Workspace {
    /// The coefficients of the point being solved.
    pub point: NetworkPoint,
    f: Vec<f64>,
    jac: Vec<f64>,
    perm: Vec<usize>,
    trial: Vec<f64>,
    saved: Vec<f64>,
    structured: NetworkJacobian,
    /// Grain number density per bin of the point being solved [cm⁻³].
    pub grain_total: Vec<f64>,
}

impl Workspace {
    fn ensure(&mut self, n: usize) {
        if self.f.len() == n {
            return;
        }
        self.f.resize(n, 0.0);
        self.jac.resize(n * n, 0.0);
        self.perm.resize(n, 0);
        self.trial.resize(n, 0.0);
        self.saved.resize(n, 0.0);
        self.structured.ensure((n - ion::N_CR) / 2);
    }
}

/// Solver controls (NICIL's `NRtol`, `NRctrmax`, `MPtol`).
#[derive(Clone, Copy, Debug)]
pub struct NewtonControls {
    /// Relative change at which every component has converged (`NRtol`).
    pub tol: f64,
    /// Newton iterations per guess (`NRctrmax`).
    pub max_iter: usize,
    /// Relative size below which a negative component is round-off (`MPtol`).
    pub mp_tol: f64,
    /// Polish to a relative step of 1e-13 after convergence at `tol`.
    pub polish: bool,
    /// Solve as the port did before the built-in first guess and the physical growth guard (NICIL's
    /// guard 10 (n_H2 + 2n_H + n_He), fallback walk from guess 0): kept to measure old against new in
    /// one benchmark run.
    pub legacy: bool,
    /// Take every Newton step with the dense LU of the whole Jacobian, as the port did before the
    /// structured solve ([`crate::structured`]): kept to measure old against new in one run.
    pub dense: bool,
}

/// Which guess the network converged from, NICIL's `itry`: −1 the incoming state, g ≥ 0 fallback g,
/// [`GAVE_UP`] none.
pub type Itry = i32;
/// `itry` when every guess failed.
pub const GAVE_UP: Itry = 262;
/// A first guess: fills x and returns true, or returns false where it has none.
pub type Guess<'a> = &'a dyn Fn(&mut [f64]) -> bool;

/// `itry` when the network converged from the built-in first guess (the interpolated solution table).
pub const TABLE_GUESS: Itry = -2;

/// Result of [`solve_network`].
#[derive(Clone, Copy, Debug)]
pub struct NetworkSolution {
    /// The guess it converged from.
    pub itry: Itry,
    /// Newton iterations over all guesses.
    pub iterations: usize,
    /// Electron density of the accepted state (ε if NICIL's round-off rule replaced a tiny negative).
    pub n_e: f64,
}

/// In-place LU factorisation P A = L U with partial pivoting (Golub & Van Loan, Alg. 3.4.1), row-major
/// n × n in `a[..n*n]`. Fails if a pivot is zero or not finite.
///
/// One implementation (`lu_factor_n`) serves every size; the single-grain (12 unknowns) and MRN
/// (na = 10, 30 unknowns) networks, and their structured Schur systems (3 and 21), call it with a
/// literal size so the compiler can unroll it.
pub fn lu_factor(a: &mut [f64], n: usize, perm: &mut [usize]) -> Result<(), StepFailed> {
    match n {
        3 => lu_factor_fixed::<3>(a, perm),
        12 => lu_factor_n(a, 12, perm),
        21 => lu_factor_wide(a, 21, perm),
        30 => lu_factor_wide(a, 30, perm),
        _ => lu_factor_n(a, n, perm),
    }
}

/// [`lu_factor_n`] compiled a second time for AVX (4-wide row updates instead of SSE2's 2-wide) and
/// taken where the CPU has it: the same additions and multiplications in the same order (no FMA
/// contraction), so the same bits (`lu_is_bit_identical_to_the_reference_at_every_size`).
#[inline(always)]
fn lu_factor_wide(a: &mut [f64], n: usize, perm: &mut [usize]) -> Result<(), StepFailed> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        #[target_feature(enable = "avx")]
        fn avx(a: &mut [f64], n: usize, perm: &mut [usize]) -> Result<(), StepFailed> {
            match n {
                21 => lu_factor_n(a, 21, perm),
                30 => lu_factor_n(a, 30, perm),
                _ => lu_factor_n(a, n, perm),
            }
        }
        // SAFETY: `avx` needs only the AVX instructions, and the CPU was just checked to have them.
        return unsafe { avx(a, n, perm) };
    }
    lu_factor_n(a, n, perm)
}

/// Solves L U x = P b in place (b is overwritten by x) with the factors of [`lu_factor`]; `tmp` has
/// length n.
#[inline]
pub fn lu_solve(a: &[f64], n: usize, perm: &[usize], b: &mut [f64], tmp: &mut [f64]) {
    match n {
        3 => lu_solve_fixed::<3>(a, perm, b),
        12 => lu_solve_n(a, 12, perm, b, tmp),
        21 => lu_solve_n(a, 21, perm, b, tmp),
        30 => lu_solve_n(a, 30, perm, b, tmp),
        _ => lu_solve_n(a, n, perm, b, tmp),
    }
}

#[inline(always)]
fn lu_factor_n(a: &mut [f64], n: usize, perm: &mut [usize]) -> Result<(), StepFailed> {
    let a = &mut a[..n * n];
    let perm = &mut perm[..n];
    for (i, p) in perm.iter_mut().enumerate() {
        *p = i;
    }
    for k in 0..n {
        let (mut piv, mut big) = (k, 0.0f64);
        for (r, row) in a.chunks_exact(n).enumerate().skip(k) {
            if row[k].abs() > big {
                big = row[k].abs();
                piv = r;
            }
        }
        if big == 0.0 || !big.is_finite() {
            return Err(StepFailed);
        }
        if piv != k {
            let (top, bottom) = a.split_at_mut(piv * n);
            top[k * n..k * n + n].swap_with_slice(&mut bottom[..n]);
            perm.swap(k, piv);
        }
        let (top, bottom) = a.split_at_mut((k + 1) * n);
        let urow = &top[k * n..k * n + n];
        let inv = 1.0 / urow[k];
        for row in bottom.chunks_exact_mut(n) {
            let l = row[k] * inv;
            row[k] = l;
            if l != 0.0 {
                for (x, u) in row[k + 1..].iter_mut().zip(&urow[k + 1..]) {
                    *x -= l * u;
                }
            }
        }
    }
    Ok(())
}

/// [`lu_factor_n`] on rows as fixed-size arrays, for the smallest systems (the one-size Schur
/// complement, 3 × 3): fully unrolled, the same operations in the same order, so the same bits.
#[inline(always)]
fn lu_factor_fixed<const N: usize>(a: &mut [f64], perm: &mut [usize]) -> Result<(), StepFailed> {
    let (rows, _) = a[..N * N].as_chunks_mut::<N>();
    let perm = &mut perm[..N];
    for (i, p) in perm.iter_mut().enumerate() {
        *p = i;
    }
    for k in 0..N {
        let (mut piv, mut big) = (k, 0.0f64);
        for (r, row) in rows.iter().enumerate().skip(k) {
            if row[k].abs() > big {
                big = row[k].abs();
                piv = r;
            }
        }
        if big == 0.0 || !big.is_finite() {
            return Err(StepFailed);
        }
        if piv != k {
            rows.swap(k, piv);
            perm.swap(k, piv);
        }
        let urow = rows[k];
        let inv = 1.0 / urow[k];
        for row in rows[k + 1..].iter_mut() {
            let l = row[k] * inv;
            row[k] = l;
            if l != 0.0 {
                for c in k + 1..N {
                    row[c] -= l * urow[c];
                }
            }
        }
    }
    Ok(())
}

/// [`lu_solve_n`] for [`lu_factor_fixed`]'s factors, the same operations in the same order.
#[inline(always)]
fn lu_solve_fixed<const N: usize>(a: &[f64], perm: &[usize], b: &mut [f64]) {
    let (rows, _) = a[..N * N].as_chunks::<N>();
    let mut y = [0.0f64; N];
    for (i, row) in rows.iter().enumerate() {
        let mut s = b[perm[i]];
        for k in 0..i {
            s -= row[k] * y[k];
        }
        y[i] = s;
    }
    for (i, row) in rows.iter().enumerate().rev() {
        let mut s = y[i];
        for k in i + 1..N {
            s -= row[k] * y[k];
        }
        y[i] = s / row[i];
    }
    b[..N].copy_from_slice(&y);
}

#[inline(always)]
fn lu_solve_n(a: &[f64], n: usize, perm: &[usize], b: &mut [f64], tmp: &mut [f64]) {
    let (a, b, y) = (&a[..n * n], &mut b[..n], &mut tmp[..n]);
    // Forward substitution L y = P b (unit diagonal), then back substitution U x = y, both
    // accumulated left to right from the right-hand side.
    for (i, row) in a.chunks_exact(n).enumerate() {
        let mut s = b[perm[i]];
        for (l, v) in row[..i].iter().zip(&y[..i]) {
            s -= l * v;
        }
        y[i] = s;
    }
    for (i, row) in a.chunks_exact(n).enumerate().rev() {
        let mut s = y[i];
        for (u, v) in row[i + 1..].iter().zip(&y[i + 1..]) {
            s -= u * v;
        }
        y[i] = s / row[i];
    }
    b.copy_from_slice(y);
}

/// One Newton iteration x ← x − J⁻¹f with NICIL's floors. Returns (all components converged at `tol`,
/// largest relative change), or `Err` on a singular Jacobian, a non-finite value or |x| > 10N.
fn newton_step(
    model: &NetworkModel,
    ws: &mut Workspace,
    x: &mut [f64],
    tol: f64,
    dense: bool,
) -> Result<(bool, f64), StepFailed> {
    let n = model.len();
    let Workspace {
        point,
        f,
        jac,
        perm,
        trial,
        structured,
        ..
    } = ws;
    // The structured step where it is safe; the dense LU where it refuses (see `structured`).
    let done = !dense && {
        model.evaluate_structured(point, x, f, structured);
        structured.solve(point, f, false).is_ok()
    };
    if !done {
        model.evaluate(point, x, f, jac);
        lu_factor(jac, n, perm)?;
        lu_solve(jac, n, perm, f, trial);
    }
    let floor = point.floor;
    let bound = point.bound;
    let mut converged = true;
    // The largest relative change max d/|old| kept as the fraction (num, den) and divided once at the
    // end: d/|old| > num/den ⇔ d·den > num·|old| for den, |old| > 0 (the products stay far inside the
    // range: every component is below `bound`).
    let (mut num, mut den) = (0.0f64, 1.0f64);
    // A non-finite or runaway component fails the step after the loop (no branch out of it); x is
    // then discarded by the caller (the next guess overwrites it, polishing restores its copy).
    let mut runaway = false;
    let (x, f) = (&mut x[..n], &f[..n]);
    for i in 0..n {
        let old = x[i];
        let mut new = old - f[i];
        runaway |= !new.is_finite() | (new.abs() > bound);
        if new != 0.0 && new.abs() < floor {
            new = 0.0;
        } else {
            let d = (old - new).abs();
            let o = old.abs();
            if d > tol * o {
                converged = false;
            }
            if old != 0.0 {
                if d * den > num * o {
                    (num, den) = (d, o);
                }
            } else if d != 0.0 {
                (num, den) = (f64::INFINITY, 1.0);
            }
        }
        x[i] = new;
    }
    if runaway {
        return Err(StepFailed);
    }
    Ok((converged, num / den))
}

/// NICIL's acceptance test [V2:1539-1563]: neutral grains ≥ 0, n_e > 0 (a tiny negative is round-off and
/// becomes ε), and tiny negative components zeroed. Returns the accepted n_e.
fn accept(model: &NetworkModel, p: &NetworkPoint, x: &mut [f64], mp_tol: f64) -> Option<f64> {
    let na = model.na;
    for j in 0..na {
        if p.grain_total[j] - x[2 * j] - x[2 * j + 1] < 0.0 {
            return None;
        }
    }
    // One pass for the largest magnitude and whether any component is negative: the usual accepted
    // state has none, and then the round-off rule for negatives has nothing to do.
    let (mut xmax, mut negative) = (0.0f64, false);
    for &v in x.iter() {
        xmax = xmax.max(v.abs());
        negative |= v < 0.0;
    }
    let mut ne = model.electrons(x);
    if ne < 0.0 {
        if ne.abs() < mp_tol * xmax {
            ne = EPS;
        } else {
            return None;
        }
    }
    if !negative {
        return Some(ne);
    }
    for v in x.iter_mut() {
        if *v < 0.0 {
            if v.abs() < mp_tol * xmax {
                *v = 0.0;
            } else {
                return None;
            }
        }
    }
    Some(ne)
}

/// Newton iterations from the current x; the accepted n_e if it converged and passed [`accept`].
fn iterate(
    model: &NetworkModel,
    ws: &mut Workspace,
    x: &mut [f64],
    c: NewtonControls,
    used: &mut usize,
) -> Option<f64> {
    let mut previous = f64::INFINITY;
    for _ in 0..c.max_iter {
        *used += 1;
        match newton_step(model, ws, x, c.tol, c.dense) {
            Err(StepFailed) => return None,
            Ok((false, change)) => previous = change,
            Ok((true, change)) => {
                let ne = accept(model, &ws.point, x, c.mp_tol)?;
                return Some(polish(model, ws, x, c, change, previous, ne, used));
            }
        }
    }
    None
}

/// Largest predicted next relative step at which polishing is skipped: the rounding level, far below
/// polishing's own 1e-13.
const PREDICTED_NEGLIGIBLE: f64 = 1e-16;

/// The relative step Newton would take next, from its last two steps d (this one) and d_prev: in the
/// quadratic regime d_next ≈ K d² with K ≈ d/d_prev² (Deuflhard, Newton Methods for Nonlinear Problems,
/// 2004, §2.1: the contraction Θ = d/d_prev falls with the step), so d_next ≈ d³/d_prev². Where the
/// convergence is only linear (Θ not small) this is large and polishing goes ahead.
fn predicted_next_step(change: f64, previous: f64) -> f64 {
    if previous.is_finite() && previous > 0.0 && change < previous {
        change * (change / previous) * (change / previous)
    } else {
        f64::INFINITY
    }
}

/// After convergence at NRtol, continue Newton while the relative change exceeds 1e-13 (at most three
/// steps), keeping the last accepted state if a step fails. Newton converges quadratically, so this costs
/// at most one step from a cold start and none from a converged warm start, and it removes the
/// 1e-8-level error that NICIL's default tolerance leaves (the tables' `_tight` twins are solved to
/// 1e-14). No step is taken where the last two steps predict the next one below the rounding level
/// ([`predicted_next_step`] ≤ 1e-16): e.g. 6e-2, 2e-4, 1e-9 predict 3e-20, and the step taken there
/// measured 2e-16, round-off.
#[allow(clippy::too_many_arguments)]
fn polish(
    model: &NetworkModel,
    ws: &mut Workspace,
    x: &mut [f64],
    c: NewtonControls,
    mut change: f64,
    previous: f64,
    mut ne: f64,
    used: &mut usize,
) -> f64 {
    let n = model.len();
    if predicted_next_step(change, previous) <= PREDICTED_NEGLIGIBLE {
        return ne;
    }
    let mut saved = std::mem::take(&mut ws.saved);
    for _ in 0..if c.polish { 3 } else { 0 } {
        if change <= 1e-13 {
            break;
        }
        saved[..n].copy_from_slice(&x[..n]);
        *used += 1;
        let ok = newton_step(model, ws, x, 1e-13, c.dense)
            .ok()
            .and_then(|(_, ch)| {
                change = ch;
                accept(model, &ws.point, x, c.mp_tol)
            });
        match ok {
            Some(e) => ne = e,
            None => {
                x[..n].copy_from_slice(&saved[..n]);
                break;
            }
        }
    }
    ws.saved = saved;
    ne
}

/// Fills x with NICIL's fallback guess g = 0..=261 [V2:1566-1620].
fn fallback_guess(
    model: &NetworkModel,
    p: &NetworkPoint,
    neutrals: &[f64; neutral::COUNT],
    g: usize,
    x: &mut [f64],
) {
    let na = model.na;
    let off = 2 * na;
    let big_n = p.scale;
    let parents = |x: &mut [f64], factor: f64| {
        for i in 0..ion::N_CR {
            x[off + i] = ION_PARENT[i].map_or(0.0, |k| factor * neutrals[k]);
        }
    };
    let grains = |x: &mut [f64], factor: f64| {
        for j in 0..na {
            x[2 * j] = factor * p.grain_total[j];
            x[2 * j + 1] = factor * p.grain_total[j];
        }
    };
    match g {
        0 => {
            x.fill(1e-12 * big_n);
            // As NICIL: H⁺ and He⁺ both start at the He density.
            x[off + ion::HP] = neutrals[neutral::HE];
            x[off + ion::HEP] = neutrals[neutral::HE];
        }
        1..=256 => {
            let i2 = (g - 1) / 16 + 1;
            let i1 = (g - 1) % 16 + 1;
            parents(x, 10f64.powi(-(i1 as i32)));
            grains(x, 10f64.powi(-(i2 as i32)));
        }
        257 => x.fill(big_n),
        258 => x.fill(1e-12 * big_n),
        259 => x.fill(1e-32 * big_n),
        260 => {
            parents(x, 1.0);
            grains(x, 1.0);
        }
        _ => {
            parents(x, 10.0);
            grains(x, 10.0);
        }
    }
}

/// Solves the network from the incoming state x (if not all zero), then from `guess` (the built-in
/// first guess, if any), then from each fallback guess. On total failure x is zeroed and `itry` =
/// [`GAVE_UP`].
pub fn solve_network(
    model: &NetworkModel,
    ws: &mut Workspace,
    neutrals: &[f64; neutral::COUNT],
    x: &mut [f64],
    guess: Option<Guess>,
    c: NewtonControls,
) -> NetworkSolution {
    let n = model.len();
    ws.ensure(n);
    let mut used = 0;
    if x.iter().any(|&v| v != 0.0) && x.iter().all(|v| v.is_finite()) {
        if let Some(ne) = iterate(model, ws, x, c, &mut used) {
            return NetworkSolution {
                itry: -1,
                iterations: used,
                n_e: ne,
            };
        }
    }
    if guess.is_some_and(|g| g(x)) {
        if let Some(ne) = iterate(model, ws, x, c, &mut used) {
            return NetworkSolution {
                itry: TABLE_GUESS,
                iterations: used,
                n_e: ne,
            };
        }
    }
    for g in 0..GAVE_UP as usize {
        fallback_guess(model, &ws.point, neutrals, g, x);
        if let Some(ne) = iterate(model, ws, x, c, &mut used) {
            return NetworkSolution {
                itry: g as Itry,
                iterations: used,
                n_e: ne,
            };
        }
    }
    x.fill(0.0);
    NetworkSolution {
        itry: GAVE_UP,
        iterations: used,
        n_e: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lu_solves_a_system_that_needs_pivoting() {
        let n = 3;
        let a0 = [0.0, 2.0, 1.0, 1.0, 1.0, 1.0, 4.0, -1.0, 3.0];
        let x_true = [1.0, -2.0, 0.5];
        let mut b: Vec<f64> = (0..n)
            .map(|r| (0..n).map(|c| a0[r * n + c] * x_true[c]).sum())
            .collect();
        let mut a = a0.to_vec();
        let mut perm = vec![0; n];
        lu_factor(&mut a, n, &mut perm).unwrap();
        let mut tmp = vec![0.0; n];
        lu_solve(&a, n, &perm, &mut b, &mut tmp);
        for i in 0..n {
            assert!((b[i] - x_true[i]).abs() < 1e-14, "{b:?}");
        }
        // The fixed-size (12) and general paths agree on a pivoting-heavy random system.
        for n in [10usize, 12, 13, 30, 52] {
            let mut seed = 12345u64;
            let mut rnd = || {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            // Tiny diagonal: elimination without row exchanges would be unstable.
            let a0: Vec<f64> = (0..n * n)
                .map(|k| {
                    if k % (n + 1) == 0 {
                        1e-12 * rnd()
                    } else {
                        rnd()
                    }
                })
                .collect();
            let xt: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
            let mut b: Vec<f64> = (0..n)
                .map(|r| (0..n).map(|c| a0[r * n + c] * xt[c]).sum())
                .collect();
            let mut a = a0.clone();
            let mut perm = vec![0; n];
            let mut tmp = vec![0.0; n];
            lu_factor(&mut a, n, &mut perm).unwrap();
            lu_solve(&a, n, &perm, &mut b, &mut tmp);
            for i in 0..n {
                assert!((b[i] - xt[i]).abs() < 1e-9 * xt[i], "n = {n}: {b:?}");
            }
        }
        let mut singular = vec![1.0, 2.0, 2.0, 4.0];
        let mut perm = vec![0; 2];
        assert!(lu_factor(&mut singular, 2, &mut perm).is_err());
    }

    /// Textbook Doolittle LU with partial pivoting on nested rows, in the operation order of the
    /// former const-generic copy (the one every network size 10..=50 used): the single slice-based
    /// implementation must reproduce it bit for bit at every size, not just agree to round-off.
    // Index loops on purpose: written independently of the iterator form under test.
    #[allow(clippy::needless_range_loop)]
    fn reference_solve(a0: &[f64], n: usize, b0: &[f64]) -> Option<Vec<f64>> {
        let mut m: Vec<Vec<f64>> = a0.chunks(n).map(|r| r.to_vec()).collect();
        let mut perm: Vec<usize> = (0..n).collect();
        for k in 0..n {
            let mut piv = k;
            let mut big = 0.0f64;
            for r in k..n {
                if m[r][k].abs() > big {
                    big = m[r][k].abs();
                    piv = r;
                }
            }
            if big == 0.0 || !big.is_finite() {
                return None;
            }
            m.swap(k, piv);
            perm.swap(k, piv);
            let inv = 1.0 / m[k][k];
            for r in k + 1..n {
                let l = m[r][k] * inv;
                m[r][k] = l;
                if l != 0.0 {
                    for c in k + 1..n {
                        m[r][c] -= l * m[k][c];
                    }
                }
            }
        }
        let mut y = vec![0.0; n];
        for i in 0..n {
            let mut s = b0[perm[i]];
            for k in 0..i {
                s -= m[i][k] * y[k];
            }
            y[i] = s;
        }
        for i in (0..n).rev() {
            let mut s = y[i];
            for k in i + 1..n {
                s -= m[i][k] * y[k];
            }
            y[i] = s / m[i][i];
        }
        Some(y)
    }

    #[test]
    fn lu_is_bit_identical_to_the_reference_at_every_size() {
        let mut seed = 987654321u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        // Sizes: the two literal-size paths (12, 30), other network sizes and non-network sizes.
        for n in [1usize, 3, 10, 12, 13, 14, 21, 22, 30, 31, 50, 52] {
            for trial in 0..20 {
                // Entries spanning 30 decades, as the network Jacobian's do, with some exact zeros.
                let a0: Vec<f64> = (0..n * n)
                    .map(|_| {
                        let v = rnd();
                        if v.abs() < 0.05 {
                            0.0
                        } else {
                            v * 10f64.powf(30.0 * rnd())
                        }
                    })
                    .collect();
                let b0: Vec<f64> = (0..n).map(|_| rnd()).collect();
                let (mut a, mut perm, mut b, mut tmp) =
                    (a0.clone(), vec![0; n], b0.clone(), vec![0.0; n]);
                let got = lu_factor(&mut a, n, &mut perm).map(|()| {
                    lu_solve(&a, n, &perm, &mut b, &mut tmp);
                    b
                });
                let want = reference_solve(&a0, n, &b0);
                match (got, want) {
                    (Ok(g), Some(w)) => {
                        for i in 0..n {
                            assert_eq!(
                                g[i].to_bits(),
                                w[i].to_bits(),
                                "n = {n}, trial {trial}, x[{i}]: {} vs {}",
                                g[i],
                                w[i]
                            );
                        }
                    }
                    (Err(_), None) => {}
                    (g, w) => panic!("n = {n}, trial {trial}: {g:?} vs {w:?}"),
                }
            }
        }
    }
}
