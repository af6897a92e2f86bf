//! Tables over (log ρ, log T): the built-in first guess of the solver ([`TableData`]) and table
//! mode ([`Table`]).
//!
//! Everything but B is a function of (ρ, T): the network unknowns (grain charge states and ions,
//! NICIL's `nden`), the thermal ionisation, ζ where it varies (`zeta_of_rho`), and the collision
//! frequencies. [`TableData`] holds ln x of the network unknowns on a regular grid, bilinearly
//! interpolated: the solver's first guess, which Newton then polishes. [`Table`] holds, per charged
//! carrier, ln σ_j and ln(σ_j/h_j) = ln(β_j/B), so that a call is an interpolation and the sums of the
//! Hall-parameter terms at this B (Wardle & Ng 1999; Wurster 2016, eqs. 17–27), with no solve.
//!
//! The nodes of both are solved by continuation: at each ρ node the T nodes are solved in ascending
//! order, each warm-started from the one below.
use crate::constants::ion;
use crate::error::NicilError;
use crate::solve::Workspace;
use crate::{Config, ConfigError, Eta, Ionisation, Mode, Nicil, Output, StateView};
use kernel::{ln_approx, Cell, Group, LANES};

mod batch;
mod kernel;

pub use batch::BatchError;

/// ln of a density taken as zero: nodes where an unknown is exactly 0 store this.
const LN_ZERO: f64 = -700.0;

/// Temperatures [K] where NICIL's grain evaporation factor jumps (from 0.1640 to 0.1625, 0.0827 to
/// 0.0815, 0.0045 to 0.005 and 0.002 to 0; [`crate::grains::evaporation_factor`]): the species jump
/// with it, so a cell that straddles one takes the node on the point's own side.
const EVAPORATION_JUMPS: [f64; 4] = [1009.0, 1274.0, 1305.0, 1700.0];

/// A regular grid in (log₁₀ ρ \[g cm⁻³\], log₁₀ T \[K\]): `n_rho` × `n_t` nodes from the lower corner.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub struct Grid {
    /// log₁₀ ρ of the first node.
    pub log_rho0: f64,
    /// Node spacing in log₁₀ ρ.
    pub d_log_rho: f64,
    /// Number of ρ nodes (≥ 2).
    pub n_rho: usize,
    /// log₁₀ T of the first node.
    pub log_t0: f64,
    /// Node spacing in log₁₀ T.
    pub d_log_t: f64,
    /// Number of T nodes (≥ 2).
    pub n_t: usize,
}

impl Grid {
    /// Nodes covering [log_rho_lo, log_rho_hi] × [log_t_lo, log_t_hi] at the given spacings (the upper
    /// ends rounded up to a whole number of steps).
    pub fn covering(
        log_rho: (f64, f64),
        d_log_rho: f64,
        log_t: (f64, f64),
        d_log_t: f64,
    ) -> Result<Grid, ConfigError> {
        let count = |lo: f64, hi: f64, d: f64, key: &'static str| {
            if !(d > 0.0 && d.is_finite() && hi > lo && lo.is_finite() && hi.is_finite()) {
                return Err(ConfigError::Invalid {
                    key,
                    value: format!("{lo}..{hi} step {d}"),
                    reason: "needs a finite range lo < hi and a step > 0",
                    line: None,
                });
            }
            Ok(((hi - lo) / d - 1e-9).ceil() as usize + 1)
        };
        Ok(Grid {
            log_rho0: log_rho.0,
            d_log_rho,
            n_rho: count(log_rho.0, log_rho.1, d_log_rho, "table log_rho")?,
            log_t0: log_t.0,
            d_log_t,
            n_t: count(log_t.0, log_t.1, d_log_t, "table log_T")?,
        })
    }

    /// The solver's built-in first guess: ρ = 10^-30.25 … 10^6.25 every 0.5 dex, T = 10^-0.125 …
    /// 10^7.125 K every 0.25 dex. The nodes sit half-way between the decades and quarter-decades that
    /// grids of (ρ, T) usually use, so no such point is handed its own answer.
    pub const GUESS: Grid = Grid {
        log_rho0: -30.25,
        d_log_rho: 0.5,
        n_rho: 74,
        log_t0: -0.125,
        d_log_t: 0.25,
        n_t: 30,
    };

    fn nodes(&self) -> usize {
        self.n_rho * self.n_t
    }

    fn log_rho(&self, i: usize) -> f64 {
        self.log_rho0 + i as f64 * self.d_log_rho
    }

    fn log_t(&self, k: usize) -> f64 {
        self.log_t0 + k as f64 * self.d_log_t
    }
}

/// Lower cell index and weight along one axis, clamped to the grid (constant beyond its edges).
#[inline]
fn locate(x: f64, x0: f64, d: f64, n: usize) -> (usize, f64) {
    let u = (x - x0) / d;
    if u.is_nan() || u <= 0.0 {
        return (0, 0.0);
    }
    let last = (n - 2) as f64;
    if u >= last + 1.0 {
        return (n - 2, 1.0);
    }
    let i = (u.floor()).min(last);
    (i as usize, u - i)
}

/// The node values of a table: ln x of every network unknown at every node (NaN where the network has
/// no solution), with the configuration and grid they were solved for.
#[derive(Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TableData {
    /// The configuration the nodes were solved with.
    pub config: Config,
    /// The grid.
    pub grid: Grid,
    /// Network unknowns per node (10 + 2na).
    pub n_x: usize,
    /// ln x, then ln n_e of the network, node-major: node (i_ρ, k_T) at (i_ρ n_t + k_T)(n_x + 1).
    pub ln_x: Vec<f64>,
}

impl std::fmt::Debug for TableData {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TableData")
            .field("grid", &self.grid)
            .field("n_x", &self.n_x)
            .finish_non_exhaustive()
    }
}

impl TableData {
    /// Solves the network at every node of `grid` with `nicil` (without its own first guess).
    pub(crate) fn build(nicil: &Nicil, grid: Grid) -> TableData {
        let n_x = nicil.network.len();
        let stride = n_x + 1;
        let mut ln_x = vec![f64::NAN; grid.nodes() * stride];
        let mut ws = Workspace::default();
        let mut state = nicil.new_state();
        for i in 0..grid.n_rho {
            state.reset();
            let rho = 10f64.powf(grid.log_rho(i));
            for k in 0..grid.n_t {
                let t = 10f64.powf(grid.log_t(k));
                let ok = nicil
                    .evaluate_in(
                        &mut ws,
                        rho,
                        t,
                        1.0,
                        &mut StateView::of(&mut state),
                        Mode::IonisationOnly,
                        None,
                        false,
                    )
                    .ok()
                    .filter(|o| o.converged && o.diag.zero_temperature == 0);
                if let Some(o) = ok {
                    let at = (i * grid.n_t + k) * stride;
                    let per_grain = nicil.grains_per_unknown(rho, t);
                    let ne = std::iter::once(&o.n_e_cr);
                    for (m, (v, &x)) in ln_x[at..at + stride]
                        .iter_mut()
                        .zip(state.network.iter().chain(ne))
                        .enumerate()
                    {
                        // Grain charge states as fractions of their bin (the grain density, with its
                        // kinked evaporation factor, is exact at any point).
                        let x = if m < 2 * nicil.network.na {
                            let g = per_grain(m);
                            if g > 0.0 {
                                x / g
                            } else {
                                0.0
                            }
                        } else {
                            x
                        };
                        *v = if x > 0.0 { x.ln() } else { LN_ZERO };
                    }
                }
            }
        }
        TableData {
            config: nicil.config().clone(),
            grid,
            n_x,
            ln_x,
        }
    }

    /// Bilinear interpolation of ln x at (log₁₀ ρ, log₁₀ T) into `x` (length `n_x`), the grain charge
    /// states as fractions of their bin times `grain(m)` (the grain density of unknown m's bin there);
    /// the interpolated network n_e, or `None` (x partly written) if a corner has no solution.
    #[inline]
    pub fn interpolate(
        &self,
        log_rho: f64,
        log_t: f64,
        grain: impl Fn(usize) -> f64,
        x: &mut [f64],
    ) -> Option<f64> {
        let g = &self.grid;
        let (i, wr) = locate(log_rho, g.log_rho0, g.d_log_rho, g.n_rho);
        let (k, mut wt) = locate(log_t, g.log_t0, g.d_log_t, g.n_t);
        let (t_lo, t_hi) = (10f64.powf(g.log_t(k)), 10f64.powf(g.log_t(k + 1)));
        let t = 10f64.powf(log_t);
        for jump in EVAPORATION_JUMPS {
            if t_lo < jump && jump < t_hi {
                wt = if t <= jump { 0.0 } else { 1.0 };
            }
        }
        let n = self.n_x + 1;
        let a = (i * g.n_t + k) * n;
        let b = a + n;
        let c = a + g.n_t * n;
        let d = c + n;
        let (v00, v01, v10, v11) = (
            &self.ln_x[a..a + n],
            &self.ln_x[b..b + n],
            &self.ln_x[c..c + n],
            &self.ln_x[d..d + n],
        );
        let (w00, w01, w10, w11) = (
            (1.0 - wr) * (1.0 - wt),
            (1.0 - wr) * wt,
            wr * (1.0 - wt),
            wr * wt,
        );
        let value = |m: usize| {
            let l = w00 * v00[m] + w01 * v01[m] + w10 * v10[m] + w11 * v11[m];
            if l <= LN_ZERO + 1.0 {
                0.0
            } else {
                l.exp()
            }
        };
        let n_grain = self.n_x - crate::constants::ion::N_CR;
        for (m, xm) in x[..self.n_x].iter_mut().enumerate() {
            *xm = value(m);
            if xm.is_nan() {
                return None;
            }
            if m < n_grain {
                *xm *= grain(m);
            }
        }
        let ne = value(self.n_x);
        (!ne.is_nan()).then_some(ne)
    }
}

/// Temperatures \[K\] where NICIL's grain evaporation factor ([`crate::grains::evaporation_factor`]) has
/// a kink or a jump: the table's T axis has a node on each side of every one of them, so no cell
/// straddles one and the interpolation in T stays smooth inside each piece.
pub const EVAPORATION_BREAKS: [f64; 9] = [
    725.0, 825.0, 1009.0, 1100.0, 1225.0, 1274.0, 1305.0, 1670.0, 1700.0,
];

/// A carrier whose share of every sum (σ_O, σ_P, the σ_H form in use, S) stays below this at every B
/// is left out of a table cell: the η it moves are ≲ 1e-9 relative, a millionth of the ≤ 1e-3 goal.
const DROP_SHARE: f64 = 1e-6;

/// Above this temperature \[K\] thermal ionisation sets the species, and they change over a few hundredths
/// of a dex as each alkali ionises fully and H2 dissociates (ln n_e has |∂²/∂(log T)²| up to ~500):
/// the T spacing there is the grid's divided by [`HOT_REFINE`] (by default).
pub const HOT_T: f64 = 400.0;

/// Default refinement of the T spacing above [`HOT_T`].
pub const HOT_REFINE: usize = 16;

/// Default node spacing in log₁₀ ρ of [`Table::default_grid`].
pub const DEFAULT_D_LOG_RHO: f64 = 0.1;

/// Default node spacing in log₁₀ T of [`Table::default_grid`] (divided by [`HOT_REFINE`] above
/// [`HOT_T`]).
pub const DEFAULT_D_LOG_T: f64 = 0.05;

/// Marker in [`Output::itry`] for a result from a [`Table`] (no solve).
pub const ITRY_TABLE: i32 = -3;

/// The serialised form of a [`Table`]: the configuration, the axes and, at every node, ln σ_j and
/// ln h_j of every charged carrier j (electrons, the 13 ions, then n_G+ and n_G− of each grain bin),
/// where σ_j = n_j e²/(m_j ν_j) is the carrier's Ohmic conductivity and h_j = n_j e c.
///
/// The Hall parameter per gauss of carrier j is β_j/B = e/(m_j c ν_j) = σ_j/h_j (Wardle & Ng 1999,
/// eq. 21; Wurster 2016, eqs. 20–21), so these two numbers are all the conductivities need at any B.
#[derive(Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TableNodes {
    /// The configuration the nodes were solved with.
    pub config: Config,
    /// log₁₀ ρ [g cm⁻³] of the first ρ node.
    pub log_rho0: f64,
    /// Node spacing in log₁₀ ρ.
    pub d_log_rho: f64,
    /// Number of ρ nodes (≥ 2).
    pub n_rho: usize,
    /// T \[K\] at the ends of the T segments, ascending (segment s is `t_breaks\[s\]..=t_breaks\[s+1\]`).
    pub t_breaks: Vec<f64>,
    /// Cells of each T segment (uniform in log₁₀ T inside it; ≥ 1). A segment has cells + 1 nodes of
    /// its own: the nodes at a shared break are solved on each side of it.
    pub t_cells: Vec<usize>,
    /// Carriers per node: 1 + 13 + 2na.
    pub n_carriers: usize,
    /// (ln σ_j, ln h_j) per carrier, node-major: node (i_ρ, k_T) at 2 n_carriers (i_ρ n_T + k_T); NaN
    /// where the network has no solution or the gas is fully ionised there.
    pub ln_values: Vec<f64>,
}

impl std::fmt::Debug for TableNodes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TableNodes")
            .field("n_rho", &self.n_rho)
            .field("t_cells", &self.t_cells)
            .field("n_carriers", &self.n_carriers)
            .finish_non_exhaustive()
    }
}

impl TableNodes {
    fn n_t(&self) -> usize {
        self.t_cells.iter().map(|c| c + 1).sum()
    }
}

/// Table mode: η for any (ρ, T, B) from per-carrier quantities interpolated over (log ρ, log T).
///
/// Everything but B is a function of (ρ, T) (and of ζ, itself a function of (ρ, T) where it varies):
/// the species from the network and thermal ionisation, and the collision frequencies. The table holds
/// ln σ_j and ln h_j of every carrier (see [`TableNodes`]); a call interpolates them (cubic Hermite in
/// log T with Steffen's (1990) monotone slopes, linear in log ρ) and sums the Hall-parameter terms at
/// this B with β_j = B σ_j/h_j and w_j = 1/(1+β_j²) (Wardle & Ng 1999, eqs. 22–24; Wurster 2016,
/// eqs. 22–24):
///
/// σ_O = Σ σ_j, σ_P = Σ σ_j w_j, σ_H = (1/B) Σ s_j h_j w_j = −B Σ s_j σ_j (σ_j/h_j) w_j,
///
/// then η (Wurster 2016, eqs. 25–27), as the exact path does it (the better-conditioned σ_H form, the
/// cancellation-free S). Carriers negligible in a cell at every B are skipped there. Points outside the
/// table or in a cell with an unsolved corner are solved exactly instead.
#[derive(Clone)]
pub struct Table {
    nicil: Nicil,
    nodes: TableNodes,
    /// The T segments, in order.
    segs: Vec<Segment>,
    /// log₁₀ T of the first break, and bins of the log T axis per dex: bin n starts at
    /// `seg_lt0 + n/seg_bins_per_dex`, at most ⅔ of the narrowest segment wide, so that a bin widened
    /// by [`BIN_MARGIN`] on each side holds at most one break.
    seg_lt0: f64,
    seg_bins_per_dex: f64,
    /// The segments of each bin.
    seg_of_bin: Vec<TBin>,
    /// ρ coordinate u = ln ρ · `rho_scale` − `rho_offset` (in nodes from the first).
    rho_scale: f64,
    rho_offset: f64,
    /// Cells per ρ row.
    n_cells_t: i64,
    /// ρ nodes, and the last one's u (n_rho − 1).
    n_rho: i64,
    rho_last: f64,
    /// T [K] of the first and the last break (the table's T range).
    t_min: f64,
    t_max: f64,
    /// Every cell: its groups of carriers, ρ-row-major.
    cells: Vec<Cell>,
    /// The carrier (index in carrier order) of every lane of `groups`, `u16::MAX` for padding.
    carriers: Vec<u16>,
    /// The CPU has AVX2 and FMA (the sums then run in [`kernel::sums_avx2`]).
    avx2: bool,
    /// Per cell and group of [`LANES`] used carriers, contiguous (one block per cell, so a call reads
    /// one stretch of memory): the cubics of ln σ and ln g in structure-of-arrays form ([`Group`]).
    groups: Vec<Group>,
}

/// Widening of a log T bin [dex] on each side when its break is found: far above the rounding of
/// log₁₀ T (~1e-15), so a log T rounded into the neighbouring bin still finds its segment there.
const BIN_MARGIN: f64 = 1e-9;

/// One bin of the log T axis: the T [K] of the break in it (widened by [`BIN_MARGIN`]; +∞ if none),
/// the segment below it and the one above (T > `split` takes `hi`, so a point at a break the lower
/// side).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct TBin {
    split: f64,
    lo: u16,
    hi: u16,
}

/// One T segment of a [`Table`]: log₁₀ T of its lower break, cells per dex of log T, its cells and
/// the first of them in a ρ row.
#[derive(Clone, Copy, Debug)]
struct Segment {
    lt_lo: f64,
    cells_per_dex: f64,
    /// Cells, as f64 (the clamp of the T coordinate).
    cells: f64,
    /// The first cell (in a ρ row) and the last one's offset from it, cells − 1.
    first_cell: u32,
    last: u32,
}

impl std::fmt::Debug for Table {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Table")
            .field("nodes", &self.nodes)
            .finish_non_exhaustive()
    }
}

/// The charged carriers at one solved state: (σ_j, h_j) in carrier order, into `out`.
#[allow(clippy::too_many_arguments)]
fn carriers_of(nicil: &Nicil, o: &Output, network: &[f64], t: f64, out: &mut Vec<(f64, f64)>) {
    use crate::constants::{C_LIGHT, ION_MASS, K_B, ME_MP, M_P, PI, Q_E};
    out.clear();
    let (h3, hco, hp, e_rate) = crate::conductivity::fitted_rates(t);
    let mut push = |n: f64, mu: f64, rate: f64| {
        // ν_j = ρ_n ⟨σv⟩_j/(m_p(μ_n + μ_j)), σ_j = n_j e²/(m_j ν_j) (Wurster 2016, eqs. 17–19, 22).
        let nu = o.rho_n * rate / (M_P * (o.mu_n + mu));
        let h = n.max(0.0) * Q_E * C_LIGHT;
        let sigma = if nu > 0.0 && n > 0.0 {
            n * Q_E * Q_E / (mu * M_P * nu)
        } else {
            // No collision rate (HCO⁺ where its fit is cut to 0): NICIL's β = 0, σ = 0, the carrier
            // only in Σ s n w of σ_H. β/B = NO_RATE_G and σ = h β/B give that limit (σ ≈ 1e-30 h).
            h * NO_RATE_G
        };
        out.push((sigma, h));
    };
    push(o.n_e, ME_MP, e_rate);
    for (k, (&n, &mu)) in o.ions.iter().zip(&ION_MASS).enumerate() {
        let rate = match k {
            ion::H3P => h3,
            ion::HCOP => hco,
            ion::HP => hp,
            _ => nicil.collisions.langevin(k),
        };
        push(n, mu, rate);
    }
    if let Some(g) = nicil.grains.as_ref() {
        // Grain drag rate δ_gn a² √(128π k_B T/(9 m_p μ_n)) (Wurster 2016, eq. 29).
        let pref = nicil.cfg.delta_gn * (128.0 * PI * K_B / (9.0 * M_P)).sqrt();
        for (j, (&a, &m)) in g.radius.iter().zip(&g.mass).enumerate() {
            let rate = pref * a * a * (t / o.mu_n).sqrt();
            push(network[2 * j], m / M_P, rate);
            push(network[2 * j + 1], m / M_P, rate);
        }
    }
}

/// Largest share of carrier j in σ_O, σ_P, the σ_H form the exact path would use, and S, over a scan
/// of B wide enough that every β runs from ≪ 1 to ≫ 1 (beyond it the shares no longer change); into
/// `share` (length of `c`).
fn carrier_shares(c: &[(f64, f64)], positive: &[bool], share: &mut [f64]) {
    share.iter_mut().for_each(|s| *s = 0.0);
    let g: Vec<f64> = c
        .iter()
        .map(|&(s, h)| if h > 0.0 { s / h } else { 0.0 })
        .collect();
    let (gmin, gmax) = g
        .iter()
        .filter(|&&x| x > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    let sigma_o: f64 = c.iter().map(|x| x.0).sum();
    if !(gmax > 0.0 && sigma_o > 0.0) {
        share.iter_mut().zip(c).for_each(|(s, x)| {
            if x.1 > 0.0 {
                *s = 1.0
            }
        });
        return;
    }
    for (s, x) in share.iter_mut().zip(c) {
        *s = x.0 / sigma_o;
    }
    let mut lb = (1e-3 / gmax).log10();
    let top = (1e3 / gmin).log10();
    while lb <= top + 0.25 {
        let b = 10f64.powf(lb);
        lb += 0.25;
        let (mut sp, mut pa, mut na, mut pb, mut nb, mut um) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for (j, &(s, h)) in c.iter().enumerate() {
            let beta = b * g[j];
            let w = 1.0 / (1.0 + beta * beta);
            sp += s * w;
            let (a, bb) = (h * w, h * beta * beta * w);
            if positive[j] {
                pa += a;
                pb += bb;
                um += s * w * beta;
            } else {
                na += a;
                nb += bb;
                um -= s * w * beta;
            }
        }
        let kappa = |p: f64, n: f64| (p + n) / (p - n).abs().max(1e-300);
        let use_a = kappa(pa, na) <= kappa(pb, nb);
        let net = if use_a { pa - na } else { pb - nb }.abs();
        let parts = if use_a { pa + na } else { pb + nb };
        let net = net.max(1e-8 * parts);
        let mean = um / sp;
        let spread: f64 = c
            .iter()
            .enumerate()
            .map(|(j, &(s, _))| {
                let beta = b * g[j];
                let u = if positive[j] { beta } else { -beta };
                s / (1.0 + beta * beta) * (u - mean) * (u - mean)
            })
            .sum();
        for (j, &(s, h)) in c.iter().enumerate() {
            let beta = b * g[j];
            let w = 1.0 / (1.0 + beta * beta);
            let u = if positive[j] { beta } else { -beta };
            let hall = if use_a { h * w } else { h * beta * beta * w } / net;
            let p = s * w;
            let ambi = if spread > 0.0 {
                p * (u - mean) * (u - mean) / spread
            } else {
                0.0
            };
            share[j] = share[j].max(p / sp).max(hall).max(ambi);
        }
    }
}

/// Steffen's (1990) monotone slope (times the spacing) at the inner nodes of a uniform row `y`; at
/// the ends the parabola's slope limited the same way (his eqs. 26–27).
fn steffen_slopes(y: &[f64], m: &mut [f64]) {
    let n = y.len();
    if n < 2 {
        m.iter_mut().for_each(|v| *v = 0.0);
        return;
    }
    let s = |i: usize| y[i + 1] - y[i];
    if n == 2 {
        m[0] = s(0);
        m[1] = s(0);
        return;
    }
    for (i, mi) in m.iter_mut().enumerate().take(n - 1).skip(1) {
        let (a, b) = (s(i - 1), s(i));
        let p = 0.5 * (a + b);
        *mi = if a == 0.0 || b == 0.0 {
            0.0
        } else {
            (a.signum() + b.signum()) * a.abs().min(b.abs()).min(0.5 * p.abs())
        };
    }
    let end = |s0: f64, s1: f64| {
        let p = 1.5 * s0 - 0.5 * s1;
        if p * s0 <= 0.0 {
            0.0
        } else if p.abs() > 2.0 * s0.abs() {
            2.0 * s0
        } else {
            p
        }
    };
    m[0] = end(s(0), s(1));
    m[n - 1] = end(s(n - 2), s(n - 3));
}

impl Table {
    /// Solves `nicil` at every node: ρ nodes as in `grid`, T from `grid`'s first to last T node, cut at
    /// [`EVAPORATION_BREAKS`] into segments of spacing ≤ `grid.d_log_t` (a node on each side of every
    /// break). The T nodes of each ρ are solved in ascending order, each warm-started from the one below;
    /// in parallel over ρ with the `rayon` feature.
    pub fn build(nicil: &Nicil, grid: Grid) -> Result<Table, ConfigError> {
        Table::build_refined(nicil, grid, HOT_REFINE)
    }

    /// The default resolution ([`DEFAULT_D_LOG_RHO`], [`DEFAULT_D_LOG_T`], refined by [`HOT_REFINE`]
    /// above [`HOT_T`]) over log₁₀ ρ and log₁₀ T ranges: within 1e-3 of the truth in η_OR, η_HE and
    /// η_AD on every converged truth row (measured worst 2.9e-4; test `table_truth.rs`, BENCHMARKS.md).
    pub fn default_grid(log_rho: (f64, f64), log_t: (f64, f64)) -> Result<Grid, ConfigError> {
        Grid::covering(log_rho, DEFAULT_D_LOG_RHO, log_t, DEFAULT_D_LOG_T)
    }

    /// As [`Table::build`], with the T spacing divided by `hot_refine` (≥ 1) above [`HOT_T`].
    pub fn build_refined(
        nicil: &Nicil,
        grid: Grid,
        hot_refine: usize,
    ) -> Result<Table, ConfigError> {
        let hot_refine = hot_refine.max(1) as f64;
        if nicil.constant.is_some() {
            return Err(ConfigError::Invalid {
                key: "table",
                value: "eta_constant".into(),
                reason: "a constant-η mode has nothing to tabulate",
                line: None,
            });
        }
        if grid.n_rho < 2 || grid.n_t < 2 {
            return Err(ConfigError::Invalid {
                key: "table",
                value: format!("{} x {} nodes", grid.n_rho, grid.n_t),
                reason: "needs at least 2 nodes along each axis",
                line: None,
            });
        }
        let (lt0, lt1) = (grid.log_t0, grid.log_t(grid.n_t - 1));
        let mut t_breaks = vec![10f64.powf(lt0)];
        t_breaks.extend(
            std::iter::once(HOT_T)
                .chain(EVAPORATION_BREAKS)
                .filter(|&b| b.log10() > lt0 + 1e-3 * grid.d_log_t && b.log10() < lt1),
        );
        t_breaks.push(10f64.powf(lt1));
        let t_cells: Vec<usize> = t_breaks
            .windows(2)
            .map(|w| {
                let d = if w[0] >= HOT_T {
                    grid.d_log_t / hot_refine
                } else {
                    grid.d_log_t
                };
                (((w[1].log10() - w[0].log10()) / d - 1e-9).ceil() as usize).max(1)
            })
            .collect();
        // Node temperatures: the first node of a segment that starts at a break is solved just above it
        // (the evaporation factor takes its left value at the break itself).
        let mut t_nodes = Vec::new();
        for (s, &cells) in t_cells.iter().enumerate() {
            let (a, b) = (t_breaks[s].log10(), t_breaks[s + 1].log10());
            for k in 0..=cells {
                let t = if k == 0 {
                    t_breaks[s] * if s > 0 { 1.0 + 4.0 * f64::EPSILON } else { 1.0 }
                } else if k == cells {
                    t_breaks[s + 1]
                } else {
                    10f64.powf(a + (b - a) * k as f64 / cells as f64)
                };
                t_nodes.push(t);
            }
        }
        let n_c = 1 + ion::COUNT + 2 * nicil.network.na;
        let row = |i: usize| -> Vec<f64> {
            let rho = 10f64.powf(grid.log_rho(i));
            let mut state = nicil.new_state();
            let mut c = Vec::with_capacity(n_c);
            let mut v = vec![f64::NAN; 2 * n_c * t_nodes.len()];
            for (k, &t) in t_nodes.iter().enumerate() {
                let ok = nicil
                    .update(rho, t, 1.0, &mut state)
                    .ok()
                    .filter(|o| o.converged && !o.fully_ionised && o.diag.zero_temperature == 0);
                let Some(o) = ok else {
                    state.reset();
                    continue;
                };
                carriers_of(nicil, &o, &state.network, t, &mut c);
                for (j, &(s, h)) in c.iter().enumerate() {
                    let ln = |x: f64| if x > 0.0 { x.ln() } else { LN_ZERO };
                    v[2 * (k * n_c + j)] = ln(s);
                    v[2 * (k * n_c + j) + 1] = ln(h);
                }
            }
            v
        };
        #[cfg(feature = "rayon")]
        let rows: Vec<Vec<f64>> = {
            use rayon::prelude::*;
            (0..grid.n_rho).into_par_iter().map(row).collect()
        };
        #[cfg(not(feature = "rayon"))]
        let rows: Vec<Vec<f64>> = (0..grid.n_rho).map(row).collect();
        Table::from_nodes(TableNodes {
            config: nicil.config().clone(),
            log_rho0: grid.log_rho0,
            d_log_rho: grid.d_log_rho,
            n_rho: grid.n_rho,
            t_breaks,
            t_cells,
            n_carriers: n_c,
            ln_values: rows.concat(),
        })
    }

    /// A table from node values (e.g. deserialised): the configuration is validated again, the axes
    /// checked, and the slopes and the carriers of each cell derived.
    pub fn from_nodes(nodes: TableNodes) -> Result<Table, ConfigError> {
        let nicil = Nicil::new(nodes.config.clone())?;
        let n_c = 1 + ion::COUNT + 2 * nicil.network.na;
        let bad = |reason: &'static str| ConfigError::Invalid {
            key: "table",
            value: format!(
                "{} carriers, {} values, {} rho nodes, T cells {:?}",
                nodes.n_carriers,
                nodes.ln_values.len(),
                nodes.n_rho,
                nodes.t_cells
            ),
            reason,
            line: None,
        };
        if nicil.constant.is_some() || nodes.n_carriers != n_c {
            return Err(bad("carriers do not match the configuration"));
        }
        if nodes.n_rho < 2
            || !(nodes.d_log_rho > 0.0 && nodes.log_rho0.is_finite())
            || nodes.t_cells.is_empty()
            || nodes.t_cells.contains(&0)
            || nodes.t_breaks.len() != nodes.t_cells.len() + 1
            || !nodes.t_breaks.windows(2).all(|w| w[0] > 0.0 && w[1] > w[0])
        {
            return Err(bad(
                "axes must be ascending with ≥ 2 ρ nodes and ≥ 1 cell per T segment",
            ));
        }
        let n_t = nodes.n_t();
        if nodes.ln_values.len() != 2 * n_c * n_t * nodes.n_rho {
            return Err(bad("node values do not match the axes"));
        }
        let positive: Vec<bool> = (0..n_c)
            .map(|j| j != 0 && (j <= ion::COUNT || (j - ion::COUNT - 1).is_multiple_of(2)))
            .collect();
        let mut seg_node = vec![0];
        let mut seg_cell = vec![0];
        for &c in &nodes.t_cells {
            seg_node.push(seg_node.last().unwrap() + c + 1);
            seg_cell.push(seg_cell.last().unwrap() + c);
        }
        let n_cells_t = *seg_cell.last().unwrap();
        // Slopes along T inside each segment, per ρ row, carrier and quantity.
        let mut packed = vec![[0.0; 4]; nodes.n_rho * n_t * n_c];
        let mut y = Vec::new();
        let mut m = Vec::new();
        for i in 0..nodes.n_rho {
            for s in 0..nodes.t_cells.len() {
                let (k0, k1) = (seg_node[s], seg_node[s + 1]);
                for j in 0..n_c {
                    for q in 0..2 {
                        y.clear();
                        y.extend(
                            (k0..k1).map(|k| nodes.ln_values[2 * ((i * n_t + k) * n_c + j) + q]),
                        );
                        m.resize(y.len(), 0.0);
                        steffen_slopes(&y, &mut m);
                        for (r, k) in (k0..k1).enumerate() {
                            let p = &mut packed[(i * n_t + k) * n_c + j];
                            p[q] = y[r];
                            p[2 + q] = m[r];
                        }
                    }
                }
            }
        }
        // The carriers each node needs (in parallel over nodes with `rayon`: the B scan of
        // `carrier_shares` is most of a build after the solves), then each cell's union of its
        // corners'.
        let mut need = vec![false; nodes.n_rho * n_t * n_c];
        let node_needs =
            |(c, share): &mut (Vec<(f64, f64)>, Vec<f64>), node: usize, out: &mut [bool]| {
                for (j, x) in c.iter_mut().enumerate() {
                    let p = &packed[node * n_c + j];
                    *x = (p[0].exp(), p[1].exp());
                }
                if c.iter().any(|x| x.0.is_nan() || x.1.is_nan()) {
                    return;
                }
                carrier_shares(c, &positive, share);
                for (o, &sh) in out.iter_mut().zip(share.iter()) {
                    *o = sh > DROP_SHARE;
                }
            };
        let scratch = || (vec![(0.0, 0.0); n_c], vec![0.0; n_c]);
        #[cfg(feature = "rayon")]
        {
            use rayon::prelude::*;
            need.par_chunks_mut(n_c)
                .enumerate()
                .for_each_init(scratch, |sc, (node, out)| node_needs(sc, node, out));
        }
        #[cfg(not(feature = "rayon"))]
        {
            let mut sc = scratch();
            for (node, out) in need.chunks_mut(n_c).enumerate() {
                node_needs(&mut sc, node, out);
            }
        }
        let mut cells = Vec::with_capacity((nodes.n_rho - 1) * n_cells_t);
        let mut carriers = Vec::new();
        let mut groups = Vec::new();
        // Hermite form (y₀, y₁, m₀, m₁) to the cubic's coefficients.
        let cubic = |a: &[f64; 4], b: &[f64; 4], q: usize| {
            let (y0, y1, m0, m1) = (a[q], b[q], a[q + 2], b[q + 2]);
            [
                y0,
                m0,
                -3.0 * y0 + 3.0 * y1 - 2.0 * m0 - m1,
                2.0 * y0 - 2.0 * y1 + m0 + m1,
            ]
        };
        let sub = |a: [f64; 4], b: [f64; 4]| [a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]];
        let mut used = Vec::with_capacity(n_c);
        for i in 0..nodes.n_rho - 1 {
            for s in 0..nodes.t_cells.len() {
                for k in seg_node[s]..seg_node[s + 1] - 1 {
                    let corners = [
                        i * n_t + k,
                        i * n_t + k + 1,
                        (i + 1) * n_t + k,
                        (i + 1) * n_t + k + 1,
                    ];
                    let ok = corners.iter().all(|&nd| {
                        packed[nd * n_c..(nd + 1) * n_c]
                            .iter()
                            .all(|p| p.iter().all(|v| v.is_finite()))
                    });
                    let mut cell = Cell {
                        start: groups.len() as u32,
                        ok,
                        ..Cell::default()
                    };
                    if ok {
                        // The carriers any corner needs, negative ones first.
                        used.clear();
                        let needed = |j: &usize| corners.iter().any(|&nd| need[nd * n_c + j]);
                        used.extend((0..n_c).filter(|j| !positive[*j]).filter(needed));
                        let neg = used.len();
                        used.extend((0..n_c).filter(|j| positive[*j]).filter(needed));
                        let n_groups = used.len().div_ceil(LANES);
                        cell.n_groups = n_groups as u16;
                        cell.neg = neg as u16;
                        cell.used = used.len() as u16;
                        for lanes in used.chunks(LANES) {
                            let mut g = Group::default();
                            for (l, &j) in lanes.iter().enumerate() {
                                let p = |c: usize| &packed[corners[c] * n_c + j];
                                let (lo_s, hi_s) = (cubic(p(0), p(1), 0), cubic(p(2), p(3), 0));
                                let (lo_h, hi_h) = (cubic(p(0), p(1), 1), cubic(p(2), p(3), 1));
                                // ln σ in lanes 0–3, ln g = ln σ − ln h in lanes 4–7.
                                for (h, lo, hi) in
                                    [(0, lo_s, hi_s), (LANES, sub(lo_s, lo_h), sub(hi_s, hi_h))]
                                {
                                    for r in 1..4 {
                                        g.w[r - 1][h + l] = lo[r] as f32;
                                        g.w[2 + r][h + l] = hi[r] as f32;
                                    }
                                    // The step to the upper row from the stored lower c₀.
                                    let c0 = lo[0] as f32;
                                    g.c0[0][h + l] = c0;
                                    g.c0[1][h + l] = (hi[0] - c0 as f64) as f32;
                                }
                            }
                            groups.push(g);
                            carriers.extend(lanes.iter().map(|&j| j as u16));
                            carriers.resize(groups.len() * LANES, u16::MAX);
                        }
                    }
                    cells.push(cell);
                }
            }
        }
        drop(packed);
        // Bins of the log T axis, ⅔ of the narrowest segment wide.
        let log_breaks: Vec<f64> = nodes.t_breaks.iter().map(|t| t.log10()).collect();
        let narrowest = log_breaks
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(f64::INFINITY, f64::min);
        let span = log_breaks[log_breaks.len() - 1] - log_breaks[0];
        let bins_per_dex = 1.5 / narrowest;
        let n_bins = (span * bins_per_dex).ceil() as usize + 1;
        let segs: Vec<Segment> = (0..nodes.t_cells.len())
            .map(|s| Segment {
                lt_lo: log_breaks[s],
                cells_per_dex: nodes.t_cells[s] as f64 / (log_breaks[s + 1] - log_breaks[s]),
                cells: nodes.t_cells[s] as f64,
                first_cell: seg_cell[s] as u32,
                last: nodes.t_cells[s] as u32 - 1,
            })
            .collect();
        let inner = &log_breaks[1..log_breaks.len() - 1];
        let seg_of_bin = (0..n_bins)
            .map(|n| {
                let a = log_breaks[0] + n as f64 / bins_per_dex;
                let b = log_breaks[0] + (n + 1) as f64 / bins_per_dex;
                let mid = 0.5 * (a + b);
                let seg = inner.partition_point(|&x| x < mid) as u16;
                match inner
                    .iter()
                    .position(|&x| x >= a - BIN_MARGIN && x <= b + BIN_MARGIN)
                {
                    // Break j separates segments j and j + 1.
                    Some(j) => TBin {
                        split: nodes.t_breaks[j + 1],
                        lo: j as u16,
                        hi: j as u16 + 1,
                    },
                    None => TBin {
                        split: f64::INFINITY,
                        lo: seg,
                        hi: seg,
                    },
                }
            })
            .collect();
        Ok(Table {
            seg_lt0: log_breaks[0],
            seg_bins_per_dex: bins_per_dex,
            seg_of_bin,
            segs,
            rho_scale: std::f64::consts::LOG10_E / nodes.d_log_rho,
            rho_offset: nodes.log_rho0 / nodes.d_log_rho,
            n_cells_t: n_cells_t as i64,
            n_rho: nodes.n_rho as i64,
            rho_last: (nodes.n_rho - 1) as f64,
            t_min: nodes.t_breaks[0],
            t_max: nodes.t_breaks[nodes.t_breaks.len() - 1],
            nicil,
            nodes,
            cells,
            carriers,
            groups,
            #[cfg(target_arch = "x86_64")]
            avx2: std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma"),
            #[cfg(not(target_arch = "x86_64"))]
            avx2: false,
        })
    }

    /// The node values (what [`Table::to_toml`] writes).
    pub fn nodes(&self) -> &TableNodes {
        &self.nodes
    }

    /// The library object the table was built with (and solves with outside it).
    pub fn nicil(&self) -> &Nicil {
        &self.nicil
    }

    /// Memory the evaluation uses (the per-cell cubics, cell records, lane carriers and the T index)
    /// \[bytes\].
    pub fn memory_bytes(&self) -> usize {
        self.groups.len() * std::mem::size_of::<Group>()
            + self.cells.len() * std::mem::size_of::<Cell>()
            + self.carriers.len() * 2
            + self.seg_of_bin.len() * std::mem::size_of::<TBin>()
    }

    /// Mean number of carriers summed per cell (of 1 + 13 + 2na; the lanes evaluated are this rounded
    /// up to a multiple of 4).
    pub fn mean_carriers(&self) -> f64 {
        let ok = self.cells.iter().filter(|c| c.ok);
        let (n, used) = ok.fold((0usize, 0usize), |(n, u), c| (n + 1, u + c.used as usize));
        used as f64 / n.max(1) as f64
    }

    /// The table as TOML text.
    #[cfg(feature = "toml")]
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string(&self.nodes).map_err(ConfigError::parse)
    }

    /// A table from [`Table::to_toml`]'s text.
    #[cfg(feature = "toml")]
    pub fn from_toml(text: &str) -> Result<Table, ConfigError> {
        let nodes: TableNodes = toml::from_str(text).map_err(ConfigError::parse)?;
        Table::from_nodes(nodes)
    }

    /// The cell of (ρ, T) and its coordinates: (cell index, weight in ρ, coordinate in T); `None`
    /// outside the table. The T segment comes from a uniform bin of log T and, in a bin with a break,
    /// T against that break (so that a point at a break takes the lower side).
    #[inline]
    fn locate(&self, rho: f64, t: f64) -> Option<(usize, f64, f64)> {
        self.locate_ln(t, ln_approx(rho), ln_approx(t))
    }

    /// [`Table::locate`] given ln ρ and ln T.
    #[inline(always)]
    fn locate_ln(&self, t: f64, ln_rho: f64, ln_t: f64) -> Option<(usize, f64, f64)> {
        let u = ln_rho * self.rho_scale - self.rho_offset;
        if !(u >= 0.0 && u <= self.rho_last) {
            return None;
        }
        let i = trunc(u).min(self.n_rho - 2);
        let wr = u - i as f64;
        if !(t >= self.t_min && t <= self.t_max) {
            return None;
        }
        let lt = ln_t * std::f64::consts::LOG10_E;
        // SAFETY: `segment` returns a segment index (its bins hold only those).
        let seg = unsafe { self.segs.get_unchecked(self.segment(t, lt)) };
        let v = ((lt - seg.lt_lo) * seg.cells_per_dex).clamp(0.0, seg.cells);
        let k = trunc(v).min(seg.last as i64);
        let cell = i * self.n_cells_t + (seg.first_cell as i64 + k);
        Some((cell as usize, wr, v - k as f64))
    }

    /// The T segment of T (log₁₀ T = `lt`, T within the breaks): the first whose upper break is ≥ T,
    /// from the uniform bin of `lt` and, in a bin with a break, T against that break.
    #[inline(always)]
    fn segment(&self, t: f64, lt: f64) -> usize {
        // T within the breaks: the bin is ≥ 0 up to rounding, and far inside i64.
        let bin = trunc(((lt - self.seg_lt0) * self.seg_bins_per_dex).max(0.0))
            .min(self.seg_of_bin.len() as i64 - 1);
        // SAFETY: 0 ≤ bin < seg_of_bin.len().
        let b = unsafe { self.seg_of_bin.get_unchecked(bin as usize) };
        if t > b.split {
            b.hi as usize
        } else {
            b.lo as usize
        }
    }

    /// η_OR, η_HE, η_AD [cm² s⁻¹] at (ρ, T, B) from the table, or `None` where the table does not
    /// apply (outside it, an unsolved corner); σ_O, σ_H, σ_P and κ_H into `sig` when asked.
    #[inline(always)]
    fn eta_table(&self, rho: f64, t: f64, b: f64, sig: Option<&mut [f64; 4]>) -> Option<Eta> {
        // ρ > 0 and T within the table's range are checked where the cell is found (NaN fails there).
        if !(0.0..=f64::MAX).contains(&b) {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only where the CPU reports AVX2 and FMA.
            return unsafe { self.eta_table_avx2(rho, t, b, sig) };
        }
        self.eta_table_in::<false>(rho, t, b, sig)
    }

    /// [`Table::eta_table_in`] with AVX2 and FMA: the logarithms and the sums in 256-bit vectors.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn eta_table_avx2(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        sig: Option<&mut [f64; 4]>,
    ) -> Option<Eta> {
        self.eta_table_in::<true>(rho, t, b, sig)
    }

    /// The table's η: ln ρ, ln T and ln B (four lanes at once with `AVX`, which only
    /// [`Table::eta_table_avx2`] sets), the cell, then [`Table::eta_cell`].
    #[inline(always)]
    fn eta_table_in<const AVX: bool>(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        sig: Option<&mut [f64; 4]>,
    ) -> Option<Eta> {
        let normal = |x: f64| (f64::MIN_POSITIVE..=f64::MAX).contains(&x);
        #[cfg(target_arch = "x86_64")]
        let (lr, lt, lb) = if AVX && normal(rho) && normal(t) && normal(b) {
            // SAFETY: AVX is true only inside `eta_table_avx2`, on a CPU with AVX2 and FMA.
            let l = unsafe { kernel::ln_avx2([rho, t, b, 1.0]) };
            (l[0], l[1], l[2])
        } else {
            (ln_approx(rho), ln_approx(t), ln_approx(b))
        };
        #[cfg(not(target_arch = "x86_64"))]
        let (lr, lt, lb) = (ln_approx(rho), ln_approx(t), ln_approx(b));
        let (cell, wr, v) = self.locate_ln(t, lr, lt)?;
        // SAFETY: `locate_ln` returns the index of a cell (i ≤ n_rho − 2, first_cell + k < n_cells_t).
        let cell = unsafe { *self.cells.get_unchecked(cell) };
        if !cell.ok {
            return None;
        }
        Some(self.eta_cell(&cell, wr, v, b, lb, sig, AVX))
    }

    /// η in `cell` at (weight `wr` in ρ, coordinate `v` in T) and field B (ln B = `ln_b`), the sums by
    /// [`kernel::sums_avx2`] if `avx2` (the caller has checked the CPU), else [`kernel::sums_portable`].
    ///
    /// With β_j = B g_j, w_j = 1/(1+β_j²) and P_j = σ_j w_j: σ_O = Σ σ_j, σ_P = Σ P_j, and σ_H in its
    /// two forms Σ s_j P_j/β_j (= (ec/B) Σ s_j n_j w_j) and −Σ s_j P_j β_j (equal under charge
    /// neutrality), the better conditioned one used; S/σ_P = Σ P_j (s_jβ_j − ū)², ū = Σ P s β/σ_P.
    /// Then η_OR = c²/(4π σ_O), η_HE = c² σ_H/(4π σ_⊥²), η_AD = c² S/(4π σ_O σ_⊥²) with
    /// σ_⊥² = σ_P² + σ_H² (Wurster 2016, eqs. 25–27).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn eta_cell(
        &self,
        cell: &Cell,
        wr: f64,
        v: f64,
        b: f64,
        ln_b: f64,
        sig: Option<&mut [f64; 4]>,
        avx2: bool,
    ) -> Eta {
        use crate::constants::C2_OVER_4PI;
        let start = cell.start as usize;
        // SAFETY: a cell's groups are `groups[start..start + n_groups]` by construction.
        let groups = unsafe {
            self.groups
                .get_unchecked(start..start + cell.n_groups as usize)
        };
        let terms = self.nicil.terms;
        let mut eta = Eta::default();
        if b == 0.0 {
            // B → 0: σ_P = σ_O, σ_H = 0, S = 0.
            let mut so = 0.0;
            for (k, g) in groups.iter().enumerate() {
                let (ls, _) = kernel::ln_values(g, wr, v);
                for (l, &x) in ls.iter().enumerate() {
                    if k * LANES + l < cell.used as usize {
                        so += kernel::exp_approx(x);
                    }
                }
            }
            if so.is_nan() || so <= 0.0 {
                if let Some(out) = sig {
                    *out = [0.0, 0.0, 0.0, f64::INFINITY];
                }
                return eta;
            }
            if terms.ohm {
                eta.ohm = C2_OVER_4PI / so;
            }
            if let Some(out) = sig {
                *out = [so, 0.0, so, f64::INFINITY];
            }
            return eta;
        }
        #[cfg(target_arch = "x86_64")]
        let s = if avx2 {
            // SAFETY: `avx2` is set only where the CPU reports AVX2 and FMA.
            unsafe { kernel::sums_avx2(cell, groups, wr, v, ln_b, terms.ambi) }
        } else {
            kernel::sums_portable(cell, groups, wr, v, ln_b, terms.ambi)
        };
        #[cfg(not(target_arch = "x86_64"))]
        let s = {
            let _ = avx2;
            kernel::sums_portable(cell, groups, wr, v, ln_b, terms.ambi)
        };
        eta_of_sums(terms, &s, sig)
    }

    /// η_OR, η_HE, η_AD [cm² s⁻¹] at (ρ, T, B): from the table inside it, solved exactly (cold) where
    /// it does not apply (outside the table, a cell with an unsolved corner, T = 0).
    pub fn eta(&self, rho: f64, t: f64, b: f64) -> Result<Eta, NicilError> {
        // The table takes only valid inputs (finite B ≥ 0 here; ρ and T by its bounds), so the checks
        // and their error messages are needed only off it.
        match self.eta_table(rho, t, b, None) {
            Some(e) => Ok(e),
            None => self.eta_off_table(rho, t, b),
        }
    }

    /// [`Table::eta`] where the table does not apply: the input checks, then the exact solve (cold).
    /// Out of line, so that the table's path carries none of its frame.
    #[cold]
    #[inline(never)]
    fn eta_off_table(&self, rho: f64, t: f64, b: f64) -> Result<Eta, NicilError> {
        check_inputs(rho, t, b)?;
        self.nicil.eta(rho, t, b, &mut self.nicil.new_state())
    }

    /// True if (ρ, T) is served by the table (inside it, every corner of its cell solved).
    pub fn covers(&self, rho: f64, t: f64) -> bool {
        self.locate(rho, t).is_some_and(|(c, ..)| self.cells[c].ok)
    }

    /// The interpolated number density of every carrier at (ρ, T) in carrier order (electrons, the 13
    /// ions, then n_G+ and n_G− of each bin) [cm⁻³], into `n` (0 for a carrier the cell leaves out as
    /// negligible); false where the table does not apply.
    pub fn densities(&self, rho: f64, t: f64, n: &mut [f64]) -> bool {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is set only where the CPU reports AVX2 and FMA.
            return unsafe { self.densities_avx2(rho, t, n) };
        }
        self.densities_in(rho, t, n)
    }

    /// [`Table::densities`] compiled with FMA, so that [`kernel::ln_values`]' f32 `mul_add`s are
    /// instructions rather than calls to libm's `fmaf`.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn densities_avx2(&self, rho: f64, t: f64, n: &mut [f64]) -> bool {
        self.densities_in(rho, t, n)
    }

    #[inline(always)]
    fn densities_in(&self, rho: f64, t: f64, n: &mut [f64]) -> bool {
        use crate::constants::{C_LIGHT, Q_E};
        let Some((cell, wr, v)) = self.locate(rho, t) else {
            return false;
        };
        let cell = self.cells[cell];
        if !cell.ok || n.len() < self.nodes.n_carriers {
            return false;
        }
        n.iter_mut().for_each(|x| *x = 0.0);
        let start = cell.start as usize;
        let groups = &self.groups[start..start + cell.n_groups as usize];
        let lanes = &self.carriers[start * LANES..(start + groups.len()) * LANES];
        for (g, js) in groups.iter().zip(lanes.chunks(LANES)) {
            let (ls, lg) = kernel::ln_values(g, wr, v);
            for (l, &j) in js.iter().enumerate() {
                if j == u16::MAX {
                    continue;
                }
                // ln h = ln σ − ln g.
                let x = ls[l] - lg[l];
                n[j as usize] = if x <= LN_ZERO + 1.0 {
                    0.0
                } else {
                    x.exp() / (Q_E * C_LIGHT)
                };
            }
        }
        true
    }

    /// η and the conductivities at (ρ, T, B) as an [`Output`]: inside the table `eta`, `sigma_o`,
    /// `sigma_h`, `sigma_p`, `kappa_hall`, `n_gas`, the carrier densities `n_e` and `ions`, and `zbar`,
    /// with `itry` = [`ITRY_TABLE`] (the other fields, which the table does not hold, are 0); elsewhere
    /// the exact solve, warm-started from `scratch` (from [`Nicil::new_state`]).
    pub fn update(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        scratch: &mut Ionisation,
    ) -> Result<Output, NicilError> {
        check_inputs(rho, t, b)?;
        let mut sig = [0.0; 4];
        let Some(eta) = self.eta_table(rho, t, b, Some(&mut sig)) else {
            return self.nicil.update(rho, t, b, scratch);
        };
        let mut n = vec![0.0; self.nodes.n_carriers];
        self.densities(rho, t, &mut n);
        let mut out = Output {
            eta,
            sigma_o: sig[0],
            sigma_h: sig[1],
            sigma_p: sig[2],
            kappa_hall: sig[3],
            n_gas: (1.0 - self.nicil.cfg.fdg) * rho / (self.nicil.mu_cold * crate::constants::M_P),
            n_e: n[0],
            itry: ITRY_TABLE,
            converged: true,
            ..Default::default()
        };
        out.diag.calls = 1;
        out.ions.copy_from_slice(&n[1..1 + ion::COUNT]);
        let total: f64 = self.nicil.grain_number_densities(rho, t).sum();
        let charge: f64 = n[1 + ion::COUNT..].chunks(2).map(|c| c[0] - c[1]).sum();
        out.zbar = if total > 0.0 { charge / total } else { 0.0 };
        Ok(out)
    }
}

/// η from the sums of one point (σ_O, σ_P, the two σ_H forms, S/σ_P; see [`kernel::Sums`]) as
/// [`Table::eta_cell`] forms it: the better-conditioned σ_H form, σ_H = 0 below the rounding of its
/// parts, η_OR = c²/(4π σ_O), η_HE = c² σ_H/(4π σ_⊥²), η_AD = c² S/(4π σ_O σ_⊥²) (Wurster 2016,
/// eqs. 25–27); σ_O, σ_H, σ_P and κ_H into `sig` when asked.
#[inline(always)]
fn eta_of_sums(terms: crate::Terms, s: &kernel::Sums, sig: Option<&mut [f64; 4]>) -> Eta {
    use crate::constants::{C2_OVER_4PI, EPS};
    let mut eta = Eta::default();
    let so = s.so;
    if so.is_nan() || so <= 0.0 {
        if let Some(out) = sig {
            *out = [0.0, 0.0, 0.0, f64::INFINITY];
        }
        return eta;
    }
    let inv_so = 1.0 / so;
    if terms.ohm {
        eta.ohm = C2_OVER_4PI * inv_so;
    }
    let sp = s.sp;
    // κ = (Σ₊ + Σ₋)/|Σ₊ − Σ₋| of each form, compared without dividing (both are ≥ 1, or ∞ where
    // the form's net sum is 0); σ_H = 0 below the rounding of its parts (exact path).
    let use_a = s.ha_abs * s.hb.abs() <= s.hb_abs * s.ha.abs();
    let (net, parts) = if use_a {
        (s.ha, s.ha_abs)
    } else {
        (-s.hb, s.hb_abs)
    };
    let sh = if (terms.hall || terms.ambi) && net.abs() >= 5.0 * EPS * (parts + net.abs()) {
        net
    } else {
        0.0
    };
    // 1/σ_⊥², unscaled where the squares cannot overflow or underflow (conductivities far inside
    // 1e±150), else through hypot's scaling.
    let big = sp.max(sh.abs());
    let inv_r2 = if big > 1e-150 && big < 1e150 {
        1.0 / (sp * sp + sh * sh)
    } else {
        let r = big * ((sp / big).powi(2) + (sh / big).powi(2)).sqrt();
        (1.0 / r) / r
    };
    if terms.hall && sh != 0.0 {
        eta.hall = C2_OVER_4PI * sh * inv_r2;
    }
    if terms.ambi {
        // η_AD = (c²/4π) S/(σ_O(σ_P² + σ_H²)) with S = σ_P · spread.
        eta.ambi = C2_OVER_4PI * (sp * s.spread) * inv_so * inv_r2;
    }
    if let Some(out) = sig {
        let kh = if use_a {
            s.ha_abs / s.ha.abs()
        } else {
            s.hb_abs / s.hb.abs()
        };
        *out = [so, sh, sp, kh];
    }
    eta
}

/// ⌊x⌋ for 0 ≤ x < 2⁶³ (a cell or bin coordinate, checked or clamped to its range by the caller): one
/// truncating conversion, where `as` adds the saturation and NaN handling (five more instructions).
#[inline(always)]
fn trunc(x: f64) -> i64 {
    debug_assert!((0.0..9.2e18).contains(&x));
    // SAFETY: x is finite and inside i64 (callers clamp or check it; debug builds assert it).
    unsafe { x.to_int_unchecked::<i64>() }
}

/// β/B [G⁻¹] standing for 0 for a carrier without a collision rate.
const NO_RATE_G: f64 = 1e-30;

fn check_inputs(rho: f64, t: f64, b: f64) -> Result<(), NicilError> {
    use crate::error::finite;
    let (rho, t, b) = (finite("rho", rho)?, finite("T", t)?, finite("B", b)?);
    let bad = |name, value, reason| {
        Err(NicilError::InvalidInput {
            name,
            value,
            reason,
        })
    };
    if rho <= 0.0 {
        return bad("rho", rho, "density must be > 0");
    }
    if t < 0.0 {
        return bad("T", t, "temperature must be ≥ 0");
    }
    if b < 0.0 {
        return bad("B", b, "field strength must be ≥ 0 (pass |B|)");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small_table(na: usize) -> Table {
        let nicil = Nicil::new(Config {
            na,
            ..Config::default()
        })
        .unwrap();
        Table::build(
            &nicil,
            Grid::covering((-20.5, 0.5), 0.5, (0.9, 5.1), 0.25).unwrap(),
        )
        .unwrap()
    }

    /// The segment from the uniform bins is the one a binary search over the breaks finds (the first
    /// whose upper break is ≥ T), at every break, one ulp either side of it, and at 20 000 T spread
    /// over the axis.
    #[test]
    fn segment_bins_agree_with_a_search_over_the_breaks() {
        let table = small_table(1);
        let br = &table.nodes.t_breaks;
        let search = |t: f64| br[1..].partition_point(|&b| b < t).min(br.len() - 2);
        let mut ts: Vec<f64> = br
            .iter()
            .flat_map(|&b| [b.next_down(), b, b.next_up()])
            .filter(|&t| t >= br[0] && t <= br[br.len() - 1])
            .collect();
        let (a, b) = (br[0].log10(), br[br.len() - 1].log10());
        ts.extend((0..=20_000).map(|n| 10f64.powf(a + (b - a) * n as f64 / 20_000.0)));
        let mut bad = 0;
        for &t in &ts {
            let lt = ln_approx(t) * std::f64::consts::LOG10_E;
            if table.segment(t, lt) != search(t) {
                bad += 1;
            }
        }
        eprintln!(
            "{} T over {} segments: {bad} differ from the search",
            ts.len(),
            br.len() - 1
        );
        assert_eq!(bad, 0);
    }

    /// The densities compiled with FMA (their f32 `mul_add`s as instructions) and without (libm's
    /// `fmaf`) are the same numbers: both round each fused step once, exactly.
    #[test]
    fn densities_with_and_without_fma_are_identical() {
        #[cfg(target_arch = "x86_64")]
        {
            let table = small_table(1);
            if !table.avx2 {
                return;
            }
            let n_c = table.nodes.n_carriers;
            let (mut a, mut b) = (vec![0.0; n_c], vec![0.0; n_c]);
            let mut n = 0;
            for i in 0..40 {
                for k in 0..40 {
                    let rho = 10f64.powf(-20.0 + 20.0 * i as f64 / 39.0);
                    let t = 10f64.powf(1.0 + 4.0 * k as f64 / 39.0);
                    // SAFETY: `avx2` says the CPU has AVX2 and FMA.
                    let ok = unsafe { table.densities_avx2(rho, t, &mut a) };
                    assert_eq!(ok, table.densities_in(rho, t, &mut b));
                    if ok {
                        assert_eq!(a, b, "rho {rho:e} T {t:e}");
                        n += 1;
                    }
                }
            }
            assert!(n > 1000);
        }
    }

    /// The AVX2/FMA call and the portable one agree to rounding on every point of a 60 × 60 (ρ, T)
    /// sweep at three B each, one grain size and MRN. They run the same steps in the same order, the
    /// AVX2 one with fused multiply-adds. ln σ_j and ln g_j (|ln| ≲ 60) then differ by a few ulps of
    /// 60 (7e-15 each), so σ_j, β_j and the positive sums by ≲ 1e-13 relative (bound on η_OR), and
    /// σ_H, the difference of its two charge signs' parts, by that much of the parts: 1e-13 κ_H
    /// relative (bound on η_HE and η_AD, which holds σ_H in σ_⊥²).
    #[test]
    fn avx2_and_portable_sums_agree() {
        #[cfg(target_arch = "x86_64")]
        for na in [1, 10] {
            let table = small_table(na);
            if !table.avx2 {
                eprintln!("no AVX2/FMA on this CPU: nothing to compare");
                return;
            }
            let (mut w_ohm, mut w_hall, mut w_ambi, mut n) = (0.0f64, 0.0f64, 0.0f64, 0);
            for i in 0..60 {
                for k in 0..60 {
                    let rho = 10f64.powf(-20.0 + 20.0 * i as f64 / 59.0);
                    let t = 10f64.powf(1.0 + 4.0 * k as f64 / 59.0);
                    for b in [1e-6, 1e-2, 1e2] {
                        let mut sig = [0.0; 4];
                        // SAFETY: `avx2` says the CPU has AVX2 and FMA.
                        let Some(v) = (unsafe { table.eta_table_avx2(rho, t, b, Some(&mut sig)) })
                        else {
                            continue;
                        };
                        let s = table.eta_table_in::<false>(rho, t, b, None).unwrap();
                        let rel = |a: f64, b: f64| {
                            if a == b {
                                0.0
                            } else {
                                ((a - b) / b).abs()
                            }
                        };
                        let kh = sig[3].max(1.0);
                        w_ohm = w_ohm.max(rel(v.ohm, s.ohm));
                        w_hall = w_hall.max(rel(v.hall, s.hall) / kh);
                        w_ambi = w_ambi.max(rel(v.ambi, s.ambi) / kh);
                        n += 1;
                    }
                }
            }
            eprintln!(
                "na = {na}, {n} points: AVX2 vs portable worst relative eta_OR {w_ohm:.2e} \
                 (bound 1e-13), eta_HE/kappa_H {w_hall:.2e}, eta_AD/kappa_H {w_ambi:.2e} \
                 (bound 1e-13)"
            );
            assert!(n > 10_000 && w_ohm < 1e-13 && w_hall < 1e-13 && w_ambi < 1e-13);
        }
    }
}
