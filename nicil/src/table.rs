//! Tables of the network solution over (log ρ, log T): the built-in first guess of the solver and the
//! table mode [`Table`].
//!
//! The cosmic-ray network's unknowns (grain charge states and ions, NICIL's `nden`) depend on (ρ, T)
//! only — not on B — and ζ, where it varies (`zeta_of_rho`), is itself a function of (ρ, T). A table of
//! ln x over a regular grid in (log₁₀ ρ, log₁₀ T), bilinearly interpolated, therefore gives the
//! species at any (ρ, T, B); the conductivities and η are then computed exactly from them (with the
//! thermal ionisation re-solved), so η is exact for the interpolated densities and its error is the
//! interpolation error of the densities.
//!
//! The nodes are solved by continuation: at each ρ node the T nodes are solved in ascending order, each
//! warm-started from the one below (and from NICIL's fallback guesses where that fails).
use crate::error::NicilError;
use crate::solve::Workspace;
use crate::{Config, ConfigError, Ionisation, Mode, Nicil, Output, StateView};

/// ln of a density taken as zero: nodes where an unknown is exactly 0 store this.
const LN_ZERO: f64 = -700.0;

/// Temperatures [K] where NICIL's grain evaporation factor jumps (from 0.1640 to 0.1625, 0.0827 to
/// 0.0815, 0.0045 to 0.005 and 0.002 to 0; [`crate::grains::evaporation_factor`]): the species jump
/// with it, so a cell that straddles one takes the node on the point's own side.
const EVAPORATION_JUMPS: [f64; 4] = [1009.0, 1274.0, 1305.0, 1700.0];

/// A regular grid in (log₁₀ ρ [g cm⁻³], log₁₀ T [K]): `n_rho` × `n_t` nodes from the lower corner.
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

    /// [`TableData::interpolate`], then, where the grains hold more charge than the electrons, the charge
    /// of the bin holding most shifted so that the state's own n_e (Σ ions + Σ (n_G+ − n_G−)) is the
    /// interpolated one. Where the grains carry
    /// the charge, n_e is a small difference of large grain densities (κ_e up to 1e12): interpolating
    /// them separately would break neutrality by κ_e times the interpolation error.
    pub(crate) fn interpolate_neutral(
        &self,
        nicil: &Nicil,
        log_rho: f64,
        log_t: f64,
        x: &mut [f64],
    ) -> bool {
        let (rho, t) = (10f64.powf(log_rho), 10f64.powf(log_t));
        let Some(ne) = self.interpolate(log_rho, log_t, nicil.grains_per_unknown(rho, t), x) else {
            return false;
        };
        let na = nicil.network.na;
        if na == 0 {
            return true;
        }
        // Only where the grains hold more charge than the electrons: elsewhere n_e is mostly the sum
        // of the ions, which interpolates as well as they do, and a shift would swamp the grains.
        let grain_charge: f64 = x[..2 * na].iter().sum();
        if grain_charge <= ne {
            return true;
        }
        let excess = nicil.network.electrons(x) - ne;
        let j = (0..na)
            .max_by(|&p, &q| (x[2 * p] + x[2 * p + 1]).total_cmp(&(x[2 * q] + x[2 * q + 1])))
            .unwrap_or(0);
        if excess > 0.0 {
            x[2 * j + 1] += excess;
        } else {
            x[2 * j] -= excess;
        }
        true
    }
}

/// Table mode: η for any (ρ, T, B) from the network species interpolated in a [`TableData`], with the
/// thermal ionisation and the conductivities computed exactly from them (NICIL's `icall = 2` on the
/// interpolated state). Save and load with serde (`to_toml`/`from_toml`).
#[derive(Clone, Debug)]
pub struct Table {
    nicil: Nicil,
    data: TableData,
}

impl Table {
    /// Solves the network of `nicil` at every node of `grid`.
    pub fn build(nicil: &Nicil, grid: Grid) -> Table {
        Table {
            nicil: nicil.clone(),
            data: TableData::build(nicil, grid),
        }
    }

    /// A table from node values (e.g. deserialised); the configuration is validated again.
    pub fn from_data(data: TableData) -> Result<Table, ConfigError> {
        let nicil = Nicil::new(data.config.clone())?;
        if nicil.network.len() != data.n_x
            || data.ln_x.len() != (data.n_x + 1) * data.grid.nodes()
            || data.grid.n_rho < 2
            || data.grid.n_t < 2
        {
            return Err(ConfigError::Invalid {
                key: "table",
                value: format!(
                    "n_x = {}, {} values, grid {} x {}",
                    data.n_x,
                    data.ln_x.len(),
                    data.grid.n_rho,
                    data.grid.n_t
                ),
                reason: "node values do not match the configuration and grid",
                line: None,
            });
        }
        Ok(Table { nicil, data })
    }

    /// The node values.
    pub fn data(&self) -> &TableData {
        &self.data
    }

    /// The library object the table evaluates with.
    pub fn nicil(&self) -> &Nicil {
        &self.nicil
    }

    /// The table as TOML text.
    #[cfg(feature = "toml")]
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string(&self.data).map_err(|e| ConfigError::Parse(e.to_string()))
    }

    /// A table from [`Table::to_toml`]'s text.
    #[cfg(feature = "toml")]
    pub fn from_toml(text: &str) -> Result<Table, ConfigError> {
        let data: TableData =
            toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        Table::from_data(data)
    }

    /// η, σ and the species at (ρ, T, B) from the interpolated network state; `scratch` (from
    /// [`Nicil::new_state`]) receives that state. Where a cell corner has no network solution the
    /// network is solved exactly instead (warm-started from `scratch`).
    pub fn update(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        scratch: &mut Ionisation,
    ) -> Result<Output, NicilError> {
        if self.nicil.constant.is_some() {
            return self.nicil.update(rho, t, b, scratch);
        }
        if scratch.network.len() != self.data.n_x {
            return Err(NicilError::StateSize {
                found: scratch.network.len(),
                expected: self.data.n_x,
                na: self.nicil.bins(),
            });
        }
        if rho > 0.0
            && t > 0.0
            && self.data.interpolate_neutral(
                &self.nicil,
                rho.log10(),
                t.log10(),
                &mut scratch.network,
            )
        {
            self.nicil.coefficients(rho, t, b, scratch)
        } else {
            self.nicil.update(rho, t, b, scratch)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Inside a smooth region (no evaporation jump, no thermal onset) bilinear interpolation of ln x is
    /// second order: at 0.025 dex the species, and so η (computed exactly from them), are good to ≤ 1e-3
    /// (measured 4.8e-3 at 0.05 dex, at ρ = 3.3e-14, T = 17 K).
    /// The table round-trips through TOML unchanged and its η follows B as the exact solve's does.
    #[test]
    fn table_matches_the_exact_solve_and_round_trips() {
        let nicil = Nicil::new(Config::default()).unwrap();
        let grid = Grid::covering((-15.0, -9.0), 0.025, (1.0, 2.5), 0.025).unwrap();
        let table = Table::build(&nicil, grid);
        let mut scratch = nicil.new_state();
        let mut worst: f64 = 0.0;
        for &(rho, t) in &[
            (3.3e-14, 17.0),
            (1.7e-12, 42.0),
            (6.1e-11, 150.0),
            (2.2e-10, 25.0),
        ] {
            for b in [1e-5, 1e-3, 1e-1] {
                let exact = nicil.update(rho, t, b, &mut nicil.new_state()).unwrap();
                let o = table.update(rho, t, b, &mut scratch).unwrap();
                for (x, y) in [
                    (o.eta.ohm, exact.eta.ohm),
                    (o.eta.hall, exact.eta.hall),
                    (o.eta.ambi, exact.eta.ambi),
                ] {
                    worst = worst.max((x - y).abs() / y.abs());
                }
            }
        }
        eprintln!("table at 0.025 dex: worst relative error in eta {worst:.2e} (bound 1e-3)");
        assert!(worst < 1e-3);
        #[cfg(feature = "toml")]
        {
            let back = Table::from_toml(&table.to_toml().unwrap()).unwrap();
            assert_eq!(back.data(), table.data());
            let (a, b) = (
                table.update(1.7e-12, 42.0, 1e-3, &mut scratch).unwrap(),
                back.update(1.7e-12, 42.0, 1e-3, &mut nicil.new_state())
                    .unwrap(),
            );
            assert_eq!(a.eta, b.eta);
        }
    }
}
