//! The Newton step of the cosmic-ray network solved through its structure instead of a dense LU.
//!
//! With the unknowns ordered as in [`crate::cosmic_rays`] (grain charge states G, then the ten ions I),
//! the Jacobian is
//!
//! J = J₀ + u wᵀ,   J₀ = [[G₀, B₀], [C₀, L]],
//!
//! where wᵀx = n_e (w = +1 for ions and G⁺, −1 for G⁻) carries every dependence on the electron density
//! (recombination and electron capture), u is the per-row coefficient of n_e, and L, the ion–ion block
//! without it, is the diagonal (losses) plus the ion–neutral transfers. The transfers form a directed
//! acyclic graph (He⁺ → H⁺ → … → Mg⁺), so L is triangular in the order [`TOPOLOGICAL`]. Writing ν = wᵀΔ as
//! an extra unknown (a bordered system) and eliminating the ions by forward substitution leaves the
//! Schur complement in the 2na + 1 unknowns (Δ_G, ν) (Golub & Van Loan, Matrix Computations, 4th ed.,
//! §3.2.10 block LU and §4.1 Schur complement):
//!
//! The capture rates of ions on grains separate into an ion factor and a bin factor, k_ij = s_i c_j
//! (ion speed times cross-section and focusing, spec §6.3), so the ion–grain blocks are rank one:
//! B₀ = b sᵀ and C₀ = q cᵀ. With y_x = L⁻¹x for x = q, u_I, f_I (three triangular solves),
//! σ_x = sᵀy_x, τ_x = 1ᵀy_x and φ = cᵀΔ_G,
//!
//! [[G₀ − σ_q b cᵀ, u_G − σ_u b], [w_Gᵀ − τ_q cᵀ, −1 − τ_u]] (Δ_G, ν) = (f_G − σ_f b, −τ_f),
//! Δ_I = y_f − y_q φ − y_u ν,
//!
//! solved with the partial-pivoting LU of [`crate::solve`]: a 3 × 3 system for one grain size and 21 × 21
//! for MRN (na = 10), in place of the dense 12 × 12 and 30 × 30.
//!
//! Elimination without pivoting in L is safe where L is column diagonally dominant: each ion's loss rate
//! (the diagonal) is the sum of its transfers to other ions (the column's off-diagonals) plus its
//! recombination and grain capture. That holds at every physical state (n_e, grain densities ≥ 0); where a
//! Newton iterate breaks it (the margin is negative) [`NetworkJacobian::solve`] refuses, and the caller
//! takes the dense LU, so the iteration is the dense one wherever the structured step is not safe.
use crate::constants::ion;
use crate::cosmic_rays::NetworkPoint;
use crate::cosmic_rays::TRANSFERS;
use crate::solve::{lu_factor, lu_solve, StepFailed};

#[cfg(target_arch = "x86_64")]
mod padded;

/// The ions in an order in which every ion–neutral transfer goes from an earlier ion to a later one:
/// He⁺, H⁺, H3⁺, HCO⁺, O2⁺, C⁺, O⁺, S⁺, Si⁺, Mg⁺.
pub const TOPOLOGICAL: [usize; ion::N_CR] = [
    ion::HEP,
    ion::HP,
    ion::H3P,
    ion::HCOP,
    ion::O2P,
    ion::CP,
    ion::OP,
    ion::SP,
    ion::SIP,
    ion::MGP,
];

/// The forward substitution as a fixed schedule: for each ion in [`TOPOLOGICAL`] order, its incoming
/// transfers (product, reactant, transfer index), then (ion, ion, [`SCALE`]) to divide by its diagonal.
const SCHEDULE: [(usize, usize, usize); 29] = schedule();
/// Marks a scaling step of [`SCHEDULE`].
const SCALE: usize = usize::MAX;

const fn schedule() -> [(usize, usize, usize); 29] {
    let mut out = [(0usize, 0usize, 0usize); 29];
    let mut n = 0;
    let mut p = 0;
    while p < ion::N_CR {
        let k = TOPOLOGICAL[p];
        let mut m = 0;
        while m < 19 {
            if TRANSFERS[m].3 == k {
                out[n] = (k, TRANSFERS[m].1, m);
                n += 1;
            }
            m += 1;
        }
        out[n] = (k, k, SCALE);
        n += 1;
        p += 1;
    }
    assert!(n == 29, "every transfer's product is in TOPOLOGICAL");
    out
}

/// The structured Jacobian of one Newton step (the blocks of the module documentation) and the scratch
/// space of its solve. Filled by [`crate::cosmic_rays::NetworkModel::evaluate_structured`].
#[derive(Clone, Debug, Default)]
pub struct NetworkJacobian {
    /// Number of grain bins.
    pub(crate) na: usize,
    /// Diagonal of L, ∂f_i/∂x_i without the n_e term.
    pub(crate) ion_diag: [f64; ion::N_CR],
    /// Dominance margin of each ion column: recombination plus grain capture, −L_ii − Σ transfers out.
    pub(crate) margin: [f64; ion::N_CR],
    /// Coefficient of n_e in each row (length 2na + 10).
    pub(crate) u: Vec<f64>,
    /// B₀ = b sᵀ: grain-row factor b (length 2na), n_G0,j c_j for G⁺_j and −n_G−,j d_j for G⁻_j.
    pub(crate) b: Vec<f64>,
    /// C₀ = q cᵀ: ion-row factor q_i = s_i n_i.
    pub(crate) q: [f64; ion::N_CR],
    /// Grain-column factor c of C₀ (length 2na): c_j for G⁺_j, c_j − d_j for G⁻_j.
    pub(crate) c: Vec<f64>,
    /// G₀: grain rows × grain columns without the n_e term, row-major 2na × 2na.
    pub(crate) g0: Vec<f64>,
    y: [[f64; 3]; ion::N_CR],
    s: Vec<f64>,
    perm: Vec<usize>,
    tmp: Vec<f64>,
    z: Vec<f64>,
    scale: Vec<f64>,
    inv_diag: [f64; ion::N_CR],
    dx: Vec<f64>,
    r: Vec<f64>,
    yr: [[f64; 1]; ion::N_CR],
    /// MRN's Schur system S z = r in padded rows, r as its column 21 ([`padded`]).
    #[cfg(target_arch = "x86_64")]
    padded: padded::Padded,
}

impl NetworkJacobian {
    /// Sizes the blocks for `na` grain bins (no allocation once sized).
    pub(crate) fn ensure(&mut self, na: usize) {
        if self.na == na && self.u.len() == 2 * na + ion::N_CR {
            return;
        }
        let g = 2 * na;
        let m = g + 1;
        self.na = na;
        self.u.resize(g + ion::N_CR, 0.0);
        self.b.resize(g, 0.0);
        self.c.resize(g, 0.0);
        self.g0.resize(g * g, 0.0);
        self.s.resize(m * m, 0.0);
        self.perm.resize(m, 0);
        self.tmp.resize(m, 0.0);
        self.z.resize(m, 0.0);
        self.scale.resize(m, 1.0);
        self.dx.resize(g + ion::N_CR, 0.0);
        self.r.resize(g + ion::N_CR, 0.0);
    }

    /// Overwrites f (length 2na + 10) with J⁻¹f, reading L's transfers and B₀'s ion factor s from `p`
    /// (the point the blocks were assembled for, not copied into them). Fails (and leaves f unchanged) if an ion column is not
    /// diagonally dominant, or if the Schur complement is singular or not finite; the caller then takes
    /// the dense LU.
    ///
    /// With `refine`, one step of fixed-precision iterative refinement with the same factors follows: the
    /// Schur complement cancels where grain charging balances ion capture, and refinement restores a
    /// componentwise backward error at the rounding level (Skeel 1980, Math. Comp. 35:817; Higham,
    /// Accuracy and Stability of Numerical Algorithms, 2nd ed., §12.2) for one extra residual and
    /// triangular solve.
    ///
    /// `refine` = false skips the refinement: the Newton iteration does, as its fixed point does not
    /// depend on the step's accuracy (f → 0 there, and with it the step and its error), and a step
    /// whose componentwise backward error is ω is the exact step of a Jacobian within ω|J|, which
    /// changes the convergence rate by O(ω) only (Dembo, Eisenstat & Steihaug 1982, SIAM J. Numer.
    /// Anal. 19:400); `structured_step_equals_the_dense_lu` measures ω both ways.
    pub fn solve(
        &mut self,
        p: &NetworkPoint,
        f: &mut [f64],
        refine: bool,
    ) -> Result<(), StepFailed> {
        let (transfer, speed) = (&p.transfer, &p.ion_speed);
        match self.na {
            1 => self.solve_n::<false>(transfer, speed, f, 1, refine),
            10 => self.solve_wide(transfer, speed, f, refine),
            na => self.solve_n::<false>(transfer, speed, f, na, refine),
        }
    }

    /// [`NetworkJacobian::solve_n`] for MRN (na = 10) compiled a second time for AVX where the CPU
    /// has it: the 21-wide Schur update and equilibration in 4-wide vectors instead of SSE2's 2-wide,
    /// the same operations in the same order (no FMA contraction, no reassociated sums), so the same
    /// bits.
    #[inline(always)]
    fn solve_wide(
        &mut self,
        transfer: &[f64; 19],
        speed: &[f64; ion::N_CR],
        f: &mut [f64],
        refine: bool,
    ) -> Result<(), StepFailed> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            #[target_feature(enable = "avx")]
            fn avx(
                this: &mut NetworkJacobian,
                transfer: &[f64; 19],
                speed: &[f64; ion::N_CR],
                f: &mut [f64],
                refine: bool,
            ) -> Result<(), StepFailed> {
                this.solve_n::<true>(transfer, speed, f, 10, refine)
            }
            // SAFETY: `avx` needs only the AVX instructions, and the CPU was just checked to have them.
            return unsafe { avx(self, transfer, speed, f, refine) };
        }
        self.solve_n::<false>(transfer, speed, f, 10, refine)
    }

    /// `PADDED` (MRN only, na = 10): the Schur system built, equilibrated and factorised in
    /// [`Padded`] rows with its right-hand side as an extra column ([`padded_schur`], [`padded_lu`]);
    /// the same operations in the same order as the compact path, so the same bits.
    #[inline(always)]
    fn solve_n<const PADDED: bool>(
        &mut self,
        transfer: &[f64; 19],
        speed: &[f64; ion::N_CR],
        f: &mut [f64],
        na: usize,
        refine: bool,
    ) -> Result<(), StepFailed> {
        let g = 2 * na;
        let n = g + ion::N_CR;
        let m = g + 1;
        let f = &mut f[..n];
        // Non-short-circuit `&`: one branch for the ten columns.
        // −∞ < d < 0 is "negative and finite" (NaN fails both).
        let mut dominant = true;
        for i in 0..ion::N_CR {
            let d = self.ion_diag[i];
            dominant &= (self.margin[i] >= 0.0) & (d < 0.0) & (d > f64::NEG_INFINITY);
            self.inv_diag[i] = 1.0 / d;
        }
        if !dominant {
            return Err(StepFailed);
        }
        let (b, c, u) = (&self.b[..g], &self.c[..g], &self.u[..n]);
        // Y = L⁻¹ [q | u_I | f_I], one row per ion.
        let y = &mut self.y;
        for (i, row) in y.iter_mut().enumerate() {
            *row = [self.q[i], u[g + i], f[g + i]];
        }
        forward(y, transfer, &self.inv_diag);
        let (mut sigma, mut tau) = ([0.0; 3], [0.0; 3]);
        for (row, s) in y.iter().zip(speed) {
            for k in 0..3 {
                sigma[k] += s * row[k];
                tau[k] += row[k];
            }
        }
        #[cfg(target_arch = "x86_64")]
        let padded_done = PADDED && {
            // Only from `solve_wide`'s AVX function, for na = 10.
            use padded::{SchurInputs, M};
            let z: &mut [f64; M] = (&mut self.z[..M]).try_into().expect("m = 21");
            let scale: &mut [f64; M] = (&mut self.scale[..M]).try_into().expect("m = 21");
            let perm: &mut [usize; M] = (&mut self.perm[..M]).try_into().expect("m = 21");
            let inputs = SchurInputs {
                g0: self.g0[..400].try_into().expect("20 × 20"),
                b: b.try_into().expect("g = 20"),
                c: c.try_into().expect("g = 20"),
                u: u[..g].try_into().expect("g = 20"),
                f: f[..g].try_into().expect("g = 20"),
                sigma,
                tau,
            };
            // SAFETY: PADDED is set only by the AVX function of `solve_wide`, on a CPU with AVX.
            unsafe {
                padded::schur(&mut self.padded, &inputs, scale);
                padded::lu(&mut self.padded, perm)?;
            }
            for (zi, row) in z.iter_mut().zip(&self.padded.0) {
                *zi = row[M];
            }
            padded::back(&self.padded, z);
            true
        };
        #[cfg(not(target_arch = "x86_64"))]
        let padded_done = false;
        if !padded_done {
            // The Schur system S z = r: S compact m × m, r straight into z.
            let s = &mut self.s[..m * m];
            let z = &mut self.z[..m];
            for (r, row) in s.chunks_exact_mut(m).take(g).enumerate() {
                let bq = b[r] * sigma[0];
                for ((t, &a), &cc) in row[..g].iter_mut().zip(&self.g0[r * g..(r + 1) * g]).zip(c) {
                    *t = a - bq * cc;
                }
                row[g] = u[r] - b[r] * sigma[1];
                z[r] = f[r] - b[r] * sigma[2];
            }
            {
                let row = &mut s[g * m..];
                for (h, (t, &cc)) in row[..g].iter_mut().zip(c).enumerate() {
                    let w = if h % 2 == 0 { 1.0 } else { -1.0 };
                    *t = w - tau[0] * cc;
                }
                row[g] = -1.0 - tau[1];
                z[g] = -tau[2];
            }
            // Equilibrate the rows (the ν row is O(1), the grain rows carry rate × density units), so that
            // partial pivoting compares relative sizes; then factorise S in place.
            for ((row, sc), zr) in s.chunks_exact_mut(m).zip(&mut self.scale).zip(z.iter_mut()) {
                let big = row.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                *sc = if big > 0.0 && big.is_finite() {
                    1.0 / big
                } else {
                    1.0
                };
                for v in row.iter_mut() {
                    *v *= *sc;
                }
                *zr *= *sc;
            }
            let sq = s;
            let perm = &mut self.perm[..m];
            match m {
                3 => lu_factor(sq, 3, perm)?,
                21 => lu_factor(sq, 21, perm)?,
                _ => lu_factor(sq, m, perm)?,
            }
            let tmp = &mut self.tmp[..m];
            lu_solve(sq, m, perm, z, tmp);
        }
        let z = &mut self.z[..m];
        let dx = &mut self.dx[..n];
        back(y, c, g, z, |k| y[k][2], dx)?;
        if !refine {
            if !dx.iter().all(|v| v.is_finite()) {
                return Err(StepFailed);
            }
            f[..n].copy_from_slice(dx);
            return Ok(());
        }
        // Refinement: r = f − J Δ, then Δ += J⁻¹ r with the factors above.
        let r = &mut self.r[..n];
        let blocks = Blocks {
            u,
            b,
            speed,
            q: &self.q,
            c,
            g0: &self.g0,
            ion_diag: &self.ion_diag,
            transfer,
        };
        residual_of(blocks, f, na, dx, r);
        let yr = &mut self.yr;
        for (v, &ri) in yr.iter_mut().zip(&r[g..]) {
            *v = [ri];
        }
        forward(yr, transfer, &self.inv_diag);
        let sy: f64 = speed.iter().zip(yr.iter()).map(|(s, v)| s * v[0]).sum();
        let ty: f64 = yr.iter().map(|v| v[0]).sum();
        for (q, zq) in z.iter_mut().enumerate() {
            let v = if q < g { r[q] - b[q] * sy } else { -ty };
            *zq = v * self.scale[q];
        }
        #[cfg(target_arch = "x86_64")]
        if padded_done {
            let perm: &[usize; padded::M] = self.perm[..m].try_into().expect("m = 21");
            padded::solve(&self.padded, perm, z.try_into().expect("m = 21"));
        } else {
            lu_solve(&self.s[..m * m], m, &self.perm[..m], z, &mut self.tmp[..m]);
        }
        #[cfg(not(target_arch = "x86_64"))]
        lu_solve(&self.s[..m * m], m, &self.perm[..m], z, &mut self.tmp[..m]);
        let corr = &mut self.r[..n];
        back(&self.y, c, g, z, |k| yr[k][0], corr)?;
        for (d, c) in dx.iter_mut().zip(corr.iter()) {
            *d += c;
        }
        if !dx.iter().all(|v| v.is_finite()) {
            return Err(StepFailed);
        }
        f[..n].copy_from_slice(dx);
        Ok(())
    }
}

/// The blocks of J borrowed apart from the scratch space.
struct Blocks<'a> {
    u: &'a [f64],
    b: &'a [f64],
    speed: &'a [f64; ion::N_CR],
    q: &'a [f64; ion::N_CR],
    c: &'a [f64],
    g0: &'a [f64],
    ion_diag: &'a [f64; ion::N_CR],
    transfer: &'a [f64; 19],
}

/// r = f − (J₀ + u wᵀ) Δ with B₀ = b sᵀ, C₀ = q cᵀ.
#[inline(always)]
fn residual_of(this: Blocks, f: &[f64], na: usize, dx: &[f64], r: &mut [f64]) {
    let g = 2 * na;
    let (dg, di) = dx[..g + ion::N_CR].split_at(g);
    let nu: f64 = dg.chunks_exact(2).map(|p| p[0] - p[1]).sum::<f64>() + di.iter().sum::<f64>();
    let s_di: f64 = this.speed.iter().zip(di).map(|(s, v)| s * v).sum();
    let c_dg: f64 = this.c.iter().zip(dg).map(|(c, v)| c * v).sum();
    for q in 0..g {
        let mut v = f[q] - this.u[q] * nu - this.b[q] * s_di;
        for (a, b) in this.g0[q * g..(q + 1) * g].iter().zip(dg) {
            v -= a * b;
        }
        r[q] = v;
    }
    for i in 0..ion::N_CR {
        r[g + i] = f[g + i] - this.u[g + i] * nu - this.ion_diag[i] * di[i] - this.q[i] * c_dg;
    }
    for (m, &(_, from, _, to)) in TRANSFERS.iter().enumerate() {
        r[g + to] -= this.transfer[m] * di[from];
    }
}

/// Y ← L⁻¹ Y for the ion rows of Y (`ncol` columns, row-major): forward substitution along
/// [`SCHEDULE`], each ion's incoming transfers subtracted before it is divided by its diagonal. The
/// 29 steps are written out with their (ion, reactant, transfer) as constants: straight-line code, the
/// same operations in the same order as a loop over the schedule.
#[inline(always)]
fn forward<const C: usize>(
    y: &mut [[f64; C]; ion::N_CR],
    transfer: &[f64; 19],
    inv_diag: &[f64; ion::N_CR],
) {
    macro_rules! steps {
        ($($s:literal)*) => { $( forward_step::<C, $s>(y, transfer, inv_diag); )* };
    }
    steps!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28);
}

/// Step S of [`SCHEDULE`] in [`forward`].
#[inline(always)]
fn forward_step<const C: usize, const S: usize>(
    y: &mut [[f64; C]; ion::N_CR],
    transfer: &[f64; 19],
    inv_diag: &[f64; ion::N_CR],
) {
    let (k, from, m) = const { SCHEDULE[S] };
    if m == SCALE {
        let inv = inv_diag[k];
        for v in y[k].iter_mut() {
            *v *= inv;
        }
    } else {
        let coef = transfer[m];
        let src = y[from];
        for (v, s) in y[k].iter_mut().zip(src) {
            *v -= coef * s;
        }
    }
}

/// Δ_I = y_rhs − y_q φ − y_u ν with φ = cᵀΔ_G, and Δ_G from z, into `out`; fails on a non-finite
/// component. `y` holds the columns (y_q, y_u, ·) of each ion.
#[inline(always)]
fn back(
    y: &[[f64; 3]; ion::N_CR],
    c: &[f64],
    g: usize,
    z: &[f64],
    rhs: impl Fn(usize) -> f64,
    out: &mut [f64],
) -> Result<(), StepFailed> {
    if !z.iter().all(|v| v.is_finite()) {
        return Err(StepFailed);
    }
    out[..g].copy_from_slice(&z[..g]);
    let phi: f64 = c[..g].iter().zip(z).map(|(a, b)| a * b).sum();
    let nu = z[g];
    for (k, yrow) in y.iter().enumerate() {
        out[g + k] = rhs(k) - yrow[0] * phi - yrow[1] * nu;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cosmic_rays::NetworkModel;
    use crate::grains::GrainBins;
    use crate::{Config, Nicil};

    struct Rng(u64);
    impl Rng {
        fn unit(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        /// Log-uniform in [lo, hi].
        fn log(&mut self, lo: f64, hi: f64) -> f64 {
            (lo.ln() + self.unit() * (hi / lo).ln()).exp()
        }
    }

    fn model(na: usize) -> NetworkModel {
        let g = GrainBins::from_config(&Config {
            na: na.max(1),
            ..Config::default()
        })
        .unwrap();
        NetworkModel::new((na > 0).then_some(&g), 1.0, 0.6)
    }

    /// J₀ + u wᵀ as a dense row-major matrix.
    fn expand(jac: &NetworkJacobian, p: &NetworkPoint, n: usize) -> Vec<f64> {
        let g = 2 * jac.na;
        let mut d = vec![0.0; n * n];
        for r in 0..g {
            d[r * n..r * n + g].copy_from_slice(&jac.g0[r * g..(r + 1) * g]);
            for i in 0..10 {
                d[r * n + g + i] = jac.b[r] * p.ion_speed[i];
            }
        }
        for i in 0..10 {
            let r = g + i;
            for h in 0..g {
                d[r * n + h] = jac.q[i] * jac.c[h];
            }
            d[r * n + r] += jac.ion_diag[i];
        }
        for (m, &(_, from, _, to)) in TRANSFERS.iter().enumerate() {
            d[(g + to) * n + g + from] += p.transfer[m];
        }
        for r in 0..n {
            for c in 0..n {
                let w = if c >= g || c % 2 == 0 { 1.0 } else { -1.0 };
                d[r * n + c] += jac.u[r] * w;
            }
        }
        d
    }

    /// A random point of the network's shape: every rate log-uniform over many decades, the linear
    /// losses the sums of the transfers (as `prepare` makes them), grain densities, and a physical state
    /// (ions, charged grains ≥ 0, neutral grains > 0) so that the system is well posed.
    fn random_system(na: usize, rng: &mut Rng) -> (NetworkPoint, Vec<f64>) {
        let mut p = NetworkPoint::default();
        for v in p.source.iter_mut() {
            *v = rng.log(1e-30, 1e-10);
        }
        for v in p.transfer.iter_mut() {
            *v = rng.log(1e-12, 1e2);
        }
        p.linear_loss = [0.0; 10];
        for (m, &(_, from, _, _)) in TRANSFERS.iter().enumerate() {
            p.linear_loss[from] += p.transfer[m];
        }
        for v in p.recombination.iter_mut() {
            *v = rng.log(1e-13, 1e-6);
        }
        p.grain_total = (0..na).map(|_| rng.log(1e-12, 1e-2)).collect();
        // Capture rates separate into ion and bin factors, k_ij = s_i c_j, as `prepare` makes them.
        for v in p.ion_speed.iter_mut() {
            *v = rng.log(1e-2, 1e2);
        }
        p.capture_g0 = (0..na).map(|_| rng.log(1e-8, 1e-3)).collect();
        p.capture_gneg = (0..na).map(|_| rng.log(1e-8, 1e-2)).collect();
        p.derive_ion_capture();
        p.k_e_g0 = (0..na).map(|_| rng.log(1e-6, 1e-1)).collect();
        p.k_e_gpos = (0..na).map(|_| rng.log(1e-6, 1e0)).collect();
        p.k_gg = vec![0.0; na * na];
        p.k_ct = vec![0.0; na * na];
        for j in 0..na {
            for l in j..na {
                let k = rng.log(1e-10, 1e-4);
                p.k_gg[j * na + l] = k;
                p.k_gg[l * na + j] = k;
                if j != l {
                    p.k_ct[j * na + l] = rng.log(1e-10, 1e-4);
                    p.k_ct[l * na + j] = rng.log(1e-10, 1e-4);
                }
            }
        }
        let mut x = vec![0.0; 2 * na + 10];
        for j in 0..na {
            // Charged fractions of the bin up to 0.45 each, so G0 stays positive.
            x[2 * j] = 0.45 * rng.unit() * p.grain_total[j];
            x[2 * j + 1] = 0.45 * rng.unit() * p.grain_total[j];
        }
        for v in x[2 * na..].iter_mut() {
            *v = rng.log(1e-14, 1e2);
        }
        (p, x)
    }

    /// Oettli–Prager componentwise backward error of v: max_r |f − Jv|_r / (|J||v| + |f|)_r, over the
    /// rows not in `skip`.
    fn backward_error(jac: &[f64], n: usize, f: &[f64], v: &[f64], skip: &[usize]) -> f64 {
        (0..n)
            .filter(|r| !skip.contains(r))
            .map(|r| {
                let row = &jac[r * n..(r + 1) * n];
                let res: f64 = f[r] - row.iter().zip(v).map(|(a, b)| a * b).sum::<f64>();
                let scale: f64 =
                    row.iter().zip(v).map(|(a, b)| (a * b).abs()).sum::<f64>() + f[r].abs();
                if scale > 0.0 {
                    res.abs() / scale
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max)
    }

    /// Compares the structured step with the dense LU at one system; returns (worst difference over
    /// its bound, structured backward error, unrefined dense backward error).
    ///
    /// The dense LU with partial pivoting is normwise backward stable only, and the network's Jacobian
    /// spans tens of decades, so on its own it can miss small components by O(1) (the unrefined dense
    /// backward error printed). Two steps of fixed-precision iterative refinement make it componentwise
    /// backward stable (Skeel 1980, Math. Comp. 35:817; Higham, Accuracy and Stability of Numerical
    /// Algorithms, 2nd ed., §12.2). Two solutions with componentwise (Oettli–Prager) backward errors
    /// ω_s, ω_d then differ by at most (ω_s + ω_d) |J⁻¹|(|J||Δ| + |f|) to first order (Higham eq. 7.11);
    /// the bound used is twice that (first order, and |J⁻¹| itself computed), with ω_s + ω_d no less
    /// than nε. The rows of an empty grain bin (evaporated: no grains, no charge states) are skipped
    /// here: there J⁻¹ has no path from any nonzero term, so the bound is 0, and the structured step
    /// has ε-level noise in them instead of exact zeros; the callers check that noise separately.
    fn compare(jac: &[f64], n: usize, f: &[f64], got: &[f64], skip: &[usize]) -> (f64, f64, f64) {
        let (mut a, mut perm, mut tmp) = (jac.to_vec(), vec![0; n], vec![0.0; n]);
        lu_factor(&mut a, n, &mut perm).unwrap();
        let mut want = f.to_vec();
        lu_solve(&a, n, &perm, &mut want, &mut tmp);
        let raw = backward_error(jac, n, f, &want, skip);
        for _ in 0..2 {
            let mut r: Vec<f64> = (0..n)
                .map(|q| f[q] - (0..n).map(|c| jac[q * n + c] * want[c]).sum::<f64>())
                .collect();
            lu_solve(&a, n, &perm, &mut r, &mut tmp);
            for (w, d) in want.iter_mut().zip(&r) {
                *w += d;
            }
        }
        let mut inv = vec![0.0; n * n];
        for c in 0..n {
            let mut e: Vec<f64> = (0..n).map(|r| (r == c) as u8 as f64).collect();
            lu_solve(&a, n, &perm, &mut e, &mut tmp);
            for r in 0..n {
                inv[r * n + c] = e[r].abs();
            }
        }
        let jd: Vec<f64> = (0..n)
            .map(|r| {
                (0..n)
                    .map(|c| (jac[r * n + c] * want[c]).abs())
                    .sum::<f64>()
                    + f[r].abs()
            })
            .collect();
        let be_s = backward_error(jac, n, f, got, skip);
        let be_d = backward_error(jac, n, f, &want, skip);
        let omega = (be_s + be_d).max(n as f64 * f64::EPSILON);
        let mut worst: f64 = 0.0;
        for r in (0..n).filter(|r| !skip.contains(r)) {
            let bound = 2.0 * omega * (0..n).map(|c| inv[r * n + c] * jd[c]).sum::<f64>();
            let diff = (got[r] - want[r]).abs();
            if diff > 0.0 {
                worst = worst.max(diff / bound);
            }
        }
        (worst, be_s, raw)
    }

    #[test]
    fn topological_order_puts_every_reactant_before_its_product() {
        let pos = |k: usize| TOPOLOGICAL.iter().position(|&i| i == k).unwrap();
        let mut seen = [false; 10];
        for &k in &TOPOLOGICAL {
            seen[k] = true;
        }
        assert!(seen.iter().all(|&s| s), "a permutation of the ten ions");
        for &(_, from, _, to) in &TRANSFERS {
            assert!(pos(from) < pos(to), "transfer {from} → {to}");
        }
        // The schedule: every transfer once, each ion scaled once and after all its incoming transfers,
        // every reactant scaled (final) before it is used.
        let mut done = [false; 10];
        let mut used = [false; 19];
        for &(k, from, m) in &SCHEDULE {
            if m == SCALE {
                assert!(!done[k]);
                done[k] = true;
            } else {
                assert!(done[from] && !done[k] && !used[m]);
                assert_eq!((TRANSFERS[m].1, TRANSFERS[m].3), (from, k));
                used[m] = true;
            }
        }
        assert!(done.iter().all(|&d| d) && used.iter().all(|&u| u));
    }

    /// The block form's residual is the dense evaluation's to rounding, and J₀ + u wᵀ is its Jacobian
    /// to rounding: entries are sums of at most ~2na + 10 terms of one sign pattern, so they may differ
    /// by a few ulps of the largest term of the row; 1e-13 of the row's largest entry allows for that
    /// and would catch any misplaced or missing term (those are O(1) of an entry).
    #[test]
    fn structured_jacobian_expands_to_the_dense_one() {
        let mut rng = Rng(2024);
        for na in [0usize, 1, 3, 10] {
            let m = model(na);
            let n = m.len();
            let (mut worst, mut worst_f) = (0.0f64, 0.0f64);
            for _ in 0..50 {
                let (p, x) = random_system(na, &mut rng);
                let (mut f, mut jac) = (vec![0.0; n], vec![0.0; n * n]);
                let ne = m.evaluate(&p, &x, &mut f, &mut jac);
                let mut sj = NetworkJacobian::default();
                sj.ensure(na);
                let mut fs = vec![0.0; n];
                let ne_s = m.evaluate_structured(&p, &x, &mut fs, &mut sj);
                assert_eq!(ne.to_bits(), ne_s.to_bits());
                // The residual groups the capture terms (s_i Σ_j c_j n_j rather than Σ_j k_ij n_j): equal
                // to a few roundings of the row's largest term |J_rm x_m| (or |f_r|).
                for r in 0..n {
                    let scale = (0..n)
                        .map(|c| (jac[r * n + c] * x[c]).abs())
                        .fold(f[r].abs(), f64::max);
                    let e = (f[r] - fs[r]).abs() / scale;
                    worst_f = worst_f.max(e);
                }
                let d = expand(&sj, &p, n);
                for r in 0..n {
                    let scale = (0..n).map(|c| jac[r * n + c].abs()).fold(0.0, f64::max);
                    for c in 0..n {
                        let e = (d[r * n + c] - jac[r * n + c]).abs() / scale;
                        worst = worst.max(e);
                    }
                }
            }
            eprintln!(
                "na = {na}: worst |J_structured − J_dense| / row max = {worst:.1e}, residual {worst_f:.1e} \
                 of the row's largest term (tolerances 1e-13)"
            );
            assert!(worst < 1e-13 && worst_f < 1e-13);
        }
    }

    /// The structured step against the (refined) dense LU on random well-posed systems of the network's
    /// shape, to the conditioning bound of [`compare`]; the structured step's own componentwise
    /// backward error (against the block-form J it solves) must also be at the rounding level with
    /// refinement: ≤ 20nε, against O(1) for a wrong step (each component passes through fewer than 5n
    /// roundings: forward substitution, the rank-one factors' sums sᵀy, 1ᵀy and cᵀΔ_G, the Schur
    /// update, the m × m LU, back substitution and the refinement residual; the measured figure is
    /// printed). Without refinement
    /// (the Newton iteration's choice) it must stay ≤ 1e-5: an inexact step adds a linear term ω·e to
    /// Newton's quadratic error recursion, and from NICIL's NRtol = 1e-8 the polishing step reaches its
    /// 1e-13 in one step only if ω·1e-8 ≤ 1e-13 (see [`NetworkJacobian::solve`]).
    #[test]
    fn structured_step_equals_the_dense_lu() {
        let mut rng = Rng(77);
        for na in [0usize, 1, 2, 10] {
            let m = model(na);
            let n = m.len();
            let (mut worst, mut be_s, mut be_d) = ([0.0f64; 2], [0.0f64; 2], 0.0f64);
            let mut be_vs_dense = [0.0f64; 2];
            for _ in 0..200 {
                let (p, x) = random_system(na, &mut rng);
                let (mut f, mut jac) = (vec![0.0; n], vec![0.0; n * n]);
                m.evaluate(&p, &x, &mut f, &mut jac);
                for (k, refine) in [true, false].into_iter().enumerate() {
                    let mut sj = NetworkJacobian::default();
                    sj.ensure(na);
                    let mut got = vec![0.0; n];
                    m.evaluate_structured(&p, &x, &mut got, &mut sj);
                    let (fs, js) = (got.clone(), expand(&sj, &p, n));
                    sj.solve(&p, &mut got, refine)
                        .expect("a physical state is dominant");
                    let (w, bs, bd) = compare(&jac, n, &f, &got, &[]);
                    worst[k] = worst[k].max(w);
                    // The stability of the solve is judged against the system it solves, J₀ + u wᵀ in
                    // the block form; against the dense J the entries' own rounding (a few ulps, mixed
                    // signs in the grain–grain terms) adds to it, and enters `compare`'s bound instead.
                    be_s[k] = be_s[k].max(backward_error(&js, n, &fs, &got, &[]));
                    be_vs_dense[k] = be_vs_dense[k].max(bs);
                    be_d = be_d.max(bd);
                }
            }
            eprintln!(
                "na = {na}: 200 systems, worst |structured − refined dense| / bound = {:.2e} refined, \
                 {:.2e} unrefined (≤ 1); backward error structured {:.1e} refined (≤ 20nε = {:.1e}), \
                 {:.1e} unrefined (≤ 1e-5), against the dense J {:.1e} / {:.1e}, dense unrefined {be_d:.1e}",
                worst[0],
                worst[1],
                be_s[0],
                20.0 * n as f64 * f64::EPSILON,
                be_s[1],
                be_vs_dense[0],
                be_vs_dense[1]
            );
            assert!(worst[0] <= 1.0 && worst[1] <= 1.0);
            assert!(be_s[0] <= 20.0 * n as f64 * f64::EPSILON);
            assert!(be_s[1] <= 1e-5);
        }
    }

    /// The same comparison on the real network at perturbed converged states (one grain size and MRN,
    /// across the phase grid), with the unrefined solve the Newton iteration uses; the structured solve
    /// must be taken, not refused.
    #[test]
    fn structured_step_at_real_network_states() {
        for na in [1usize, 10] {
            let nicil = Nicil::new(Config {
                na,
                ..Config::default()
            })
            .unwrap();
            let m = nicil.network_model();
            let n = m.len();
            let (mut worst, mut be_s, mut be_d, mut noise) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
            let mut points = 0;
            for lr in [-19.0, -15.0, -11.0, -7.0, -3.0] {
                for lt in [1.0, 2.0, 3.0, 3.5, 4.25] {
                    let (rho, t) = (10f64.powf(lr), 10f64.powf(lt));
                    let mut s = nicil.new_state();
                    if !nicil.update(rho, t, 1e-3, &mut s).unwrap().converged {
                        continue;
                    }
                    let p = nicil.network_point(rho, t).unwrap();
                    // Perturb the solution by 1 % so that f is not round-off.
                    let x: Vec<f64> = s
                        .network
                        .iter()
                        .enumerate()
                        .map(|(k, v)| v * (1.0 + 0.01 * ((k % 3) as f64 - 1.0)))
                        .collect();
                    let (mut f, mut jac) = (vec![0.0; n], vec![0.0; n * n]);
                    m.evaluate(&p, &x, &mut f, &mut jac);
                    let mut sj = NetworkJacobian::default();
                    sj.ensure(na);
                    let mut got = vec![0.0; n];
                    m.evaluate_structured(&p, &x, &mut got, &mut sj);
                    // Without refinement, as the Newton iteration solves.
                    sj.solve(&p, &mut got, false)
                        .expect("dominant at a physical state");
                    let empty: Vec<usize> = (0..2 * na)
                        .filter(|&r| p.grain_total[r / 2] == 0.0)
                        .collect();
                    // An empty bin's step components: noise below the rounding of the state.
                    let xmax = x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                    for &r in &empty {
                        noise = noise.max(got[r].abs() / xmax);
                    }
                    let (w, bs, bd) = compare(&jac, n, &f, &got, &empty);
                    worst = worst.max(w);
                    be_s = be_s.max(bs);
                    be_d = be_d.max(bd);
                    points += 1;
                }
            }
            eprintln!(
                "na = {na}: {points} states, worst |structured − refined dense| / bound = {worst:.2e}; \
                 backward error structured (unrefined) {be_s:.1e} (≤ 1e-5), dense unrefined {be_d:.1e}; \
                 empty bins' step / largest unknown {noise:.1e} (≤ ε)"
            );
            assert!(points >= 20);
            assert!(worst <= 1.0);
            assert!(be_s <= 1e-5);
            assert!(noise <= f64::EPSILON);
        }
    }

    /// The structured assembly assigns every entry of G₀ before accumulating into it, so G₀ needs no
    /// clearing: filled with NaN beforehand, no NaN is left, and G₀ and f are bit for bit those of an
    /// assembly into a cleared G₀.
    #[test]
    fn structured_g0_needs_no_clearing() {
        let mut rng = Rng(99);
        for na in [1usize, 2, 3, 10] {
            let m = model(na);
            let n = m.len();
            for _ in 0..20 {
                let (p, x) = random_system(na, &mut rng);
                let mut assembled = [vec![], vec![]];
                for (k, init) in [f64::NAN, 0.0].into_iter().enumerate() {
                    let mut sj = NetworkJacobian::default();
                    sj.ensure(na);
                    sj.g0.fill(init);
                    let mut f = vec![init; n];
                    m.evaluate_structured(&p, &x, &mut f, &mut sj);
                    assert!(sj.g0.iter().chain(&f).all(|v| !v.is_nan()), "na = {na}");
                    assembled[k] = sj.g0.iter().chain(&f).map(|v| v.to_bits()).collect();
                }
                assert_eq!(assembled[0], assembled[1], "na = {na}");
            }
        }
    }

    /// MRN's AVX grain–grain assembly (`cosmic_rays::mrn_pairs`) against the pair loop compiled
    /// without it, bit for bit in f and every block, on random systems (and empty bins).
    #[test]
    fn mrn_pair_terms_are_bit_identical_to_the_pair_loop() {
        if !cfg!(target_arch = "x86_64") || !std::arch::is_x86_feature_detected!("avx") {
            eprintln!("no AVX: the MRN pair kernel is not taken");
            return;
        }
        let m = model(10);
        let n = m.len();
        let mut rng = Rng(31337);
        for trial in 0..300 {
            let (mut p, mut x) = random_system(10, &mut rng);
            if trial % 5 == 0 {
                let j = trial % 10;
                p.grain_total[j] = 0.0;
                (x[2 * j], x[2 * j + 1]) = (0.0, 0.0);
            }
            let mut got = [vec![], vec![]];
            for (k, fast) in [true, false].into_iter().enumerate() {
                let mut sj = NetworkJacobian::default();
                sj.ensure(10);
                let mut f = vec![0.0; n];
                if fast {
                    m.evaluate_structured(&p, &x, &mut f, &mut sj);
                } else {
                    m.evaluate_structured_n::<false>(&p, &x, &mut f, &mut sj, 10);
                }
                got[k] = f
                    .iter()
                    .chain(&sj.g0)
                    .chain(&sj.u)
                    .chain(&sj.b)
                    .chain(&sj.c)
                    .chain(&sj.ion_diag)
                    .chain(&sj.q)
                    .map(|v| v.to_bits())
                    .collect();
            }
            assert_eq!(got[0], got[1], "trial {trial}");
        }
    }

    /// MRN's padded AVX solve ([`padded`]) against the compact path compiled without AVX, bit for bit,
    /// with and without refinement, on random systems of the network's shape (rates over many
    /// decades, exact zeros in empty bins).
    #[test]
    fn padded_mrn_solve_is_bit_identical_to_the_compact_one() {
        if !cfg!(target_arch = "x86_64") || !std::arch::is_x86_feature_detected!("avx") {
            eprintln!("no AVX: the padded path is not taken");
            return;
        }
        let m = model(10);
        let n = m.len();
        let mut rng = Rng(4242);
        let mut compared = 0;
        for trial in 0..300 {
            let (mut p, mut x) = random_system(10, &mut rng);
            if trial % 7 == 0 {
                // An evaporated bin: no grains, no charge states (exact zeros in G₀, zero multipliers).
                p.grain_total[3] = 0.0;
                (x[6], x[7]) = (0.0, 0.0);
            }
            for refine in [false, true] {
                let mut sj = NetworkJacobian::default();
                sj.ensure(10);
                let mut f = vec![0.0; n];
                m.evaluate_structured(&p, &x, &mut f, &mut sj);
                let (mut a, mut b) = (f.clone(), f.clone());
                let mut sj2 = sj.clone();
                let ra = sj.solve(&p, &mut a, refine);
                let rb = sj2.solve_n::<false>(&p.transfer, &p.ion_speed, &mut b, 10, refine);
                assert_eq!(ra.is_ok(), rb.is_ok(), "trial {trial}");
                for i in 0..n {
                    assert_eq!(
                        a[i].to_bits(),
                        b[i].to_bits(),
                        "trial {trial}, {i}: {} vs {}",
                        a[i],
                        b[i]
                    );
                }
                compared += ra.is_ok() as usize;
            }
        }
        eprintln!("{compared} MRN solves compared, all bit-identical");
        assert!(compared > 500);
    }

    /// A state that breaks the ions' diagonal dominance (negative n_e) is refused, f untouched.
    #[test]
    fn non_dominant_state_is_refused() {
        let m = model(1);
        let mut rng = Rng(5);
        let (p, mut x) = random_system(1, &mut rng);
        for v in x[2..].iter_mut() {
            *v = -*v;
        }
        let n = m.len();
        let mut sj = NetworkJacobian::default();
        sj.ensure(1);
        let mut f = vec![0.0; n];
        let ne = m.evaluate_structured(&p, &x, &mut f, &mut sj);
        assert!(ne < 0.0);
        let before = f.clone();
        assert!(sj.solve(&p, &mut f, true).is_err());
        assert_eq!(f, before);
    }
}
