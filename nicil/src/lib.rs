//! # nicil — Non-Ideal mhd Coefficient and Ionisation Library
//!
//! A Rust port of NICIL 2.1.1 (Wurster 2016, PASA 33:e041; Wurster 2021, MNRAS 501:5873). From the total
//! density ρ \[g cm⁻³\], temperature T \[K\] and field strength B \[G\] it computes the ionisation (cosmic rays
//! and thermal), the grain charges, the conductivities and the non-ideal MHD coefficients η_OR, η_HE and
//! η_AD [cm² s⁻¹]. Everything is cgs.
//!
//! ```
//! use nicil::{Config, Nicil};
//! let nicil = Nicil::new(Config::default()).unwrap();
//! let mut state = nicil.new_state();              // the warm start a simulation keeps per particle
//! let out = nicil.update(1e-12, 20.0, 1e-3, &mut state).unwrap();
//! assert!(out.eta.ohm > 0.0 && out.eta.ambi > 0.0);
//! assert!(out.converged);
//! ```
//!
//! Three calls match NICIL's modes: [`Nicil::update`] (ionisation and coefficients, `icall = 0`),
//! [`Nicil::update_ionisation`] (`icall = 1`) and [`Nicil::coefficients`] (`icall = 2`, from the stored
//! network state). [`Nicil::update_batch`] runs many points in parallel.
//!
//! ## Decisions where NICIL's behaviour is a choice (spec §12)
//! * **T = 0** (T ≤ ε²): η = 0, the state is reset, `diag.zero_temperature` is counted (as NICIL).
//! * **B = 0**: the ionisation is solved and kept; η_OR (independent of B) is returned and η_HE = η_AD = 0,
//!   their B → 0 limits; `diag.zero_field` is counted. NICIL instead returns η_OR = 0 and resets the state.
//! * **ρ ≤ 0, T < 0, B < 0, NaN, ∞**: [`NicilError::InvalidInput`] naming the value.
//! * **First guess**: a cold start (or a warm start that fails) begins from the network solution
//!   interpolated in a table over (log ρ, log T) that the object solves on first need ([`Grid::GUESS`],
//!   `itry = −2`); NICIL's 262 fallback guesses follow only if Newton fails from there.
//! * **Growth guard and floor**: a Newton step fails if an unknown exceeds 10 × all nuclei, and a
//!   component below ε² × all nuclei is zero. NICIL's 10 (n_H2 + 2n_H + n_He) rejects the real solution
//!   where thermal ionisation has removed almost all neutral H and He (ρ ≲ 1e-17, T ≳ 1e4 K), where
//!   NICIL gives up; the port converges there. Neutral remainders after Saha are kept however small
//!   (NICIL's n − n⁺ loses them below ε), as the quad-precision solution of NICIL's equations has them.
//! * **No network solution** (NICIL's `itry = 262`): the network part is zeroed, the thermal ionisation
//!   kept, `converged = false`, `diag.network_not_converged` counted.
//! * **ρ_n ≤ 0** (ions outweigh the gas): η = 0, σ = 0, `fully_ionised = true` (NICIL reports σ = −1).
//! * **Thermal n_e**: a bracketed Newton solve that gives the cold-start answer from any warm start.
//! * **Tolerance**: Newton stops at `NRtol` as NICIL, then polishes to a relative step ≤ 1e-13 (no
//!   polishing step where the last two steps predict the next one below 1e-16), and n_e is taken from
//!   the final state; η_AD uses the non-cancelling pairwise form of S throughout.
#![warn(missing_docs)]
use std::cell::RefCell;

pub mod coefficients;
pub mod composition;
pub mod conductivity;
pub mod config;
pub mod constants;
pub mod cosmic_rays;
pub mod diagnostics;
pub mod drift;
pub mod error;
pub mod grains;
pub mod heating;
pub mod solve;
pub mod structured;
pub mod table;
pub mod thermal;
pub mod timestep;

pub use coefficients::{Eta, Terms};
pub use config::{Config, ConstantEta};
pub use diagnostics::Diagnostics;
pub use error::{ConfigError, NicilError};
pub use table::{BatchError, Grid, Table, TableData, TableNodes};
pub use timestep::{Timesteps, CDT_DIFF, CDT_HALL};

use constants::{ion, neutral, ION_MASS, M_E, M_P};
use error::finite;
#[cfg(feature = "rayon")]
use rayon::prelude::*;
pub use solve::Workspace;
use solve::{NewtonControls, GAVE_UP};

/// The caller-owned ionisation state of one point (NICIL's `nden`): the cosmic-ray network unknowns in
/// NICIL's order — (n_G+, n_G−) per grain bin, then H3⁺, HCO⁺, O2⁺, H⁺, He⁺, C⁺, O⁺, Si⁺, S⁺, Mg⁺ — and the
/// thermal electron density [cm⁻³]. It is both the initial guess and the result.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Ionisation {
    /// The network unknowns in the order above [cm⁻³].
    pub network: Vec<f64>,
    /// Thermal electron density of the last call, the next call's starting value [cm⁻³].
    pub n_e_thermal: f64,
    /// (ρ, T) at which the network last found no solution from any guess. From a zero state the network
    /// solve depends on (ρ, T) alone, so a repeat call there returns the same flagged result without
    /// re-running all 262 guesses.
    #[cfg_attr(feature = "serde", serde(default))]
    pub gave_up_at: Option<(f64, f64)>,
}

impl Ionisation {
    /// Zeroes the state (a cold start on the next call).
    pub fn reset(&mut self) {
        self.network.fill(0.0);
        self.n_e_thermal = 0.0;
        self.gave_up_at = None;
    }
}

/// A borrowed view of one point's state: the [`Ionisation`] fields, or a flat NICIL `nden` slice.
struct StateView<'a> {
    network: &'a mut [f64],
    n_e_thermal: &'a mut f64,
    gave_up_at: Option<&'a mut Option<(f64, f64)>>,
}

impl<'a> StateView<'a> {
    fn of(s: &'a mut Ionisation) -> Self {
        StateView {
            network: &mut s.network,
            n_e_thermal: &mut s.n_e_thermal,
            gave_up_at: Some(&mut s.gave_up_at),
        }
    }

    /// NICIL's `nden` layout: the network unknowns, then the thermal electron density.
    fn flat(nden: &'a mut [f64]) -> Self {
        let (n_e_thermal, network) = nden.split_last_mut().expect("nden is never empty here");
        StateView {
            network,
            n_e_thermal,
            gave_up_at: None,
        }
    }

    fn reset(&mut self) {
        self.network.fill(0.0);
        *self.n_e_thermal = 0.0;
        self.set_gave_up(None);
    }

    fn gave_up_here(&self, rho: f64, t: f64) -> bool {
        self.gave_up_at.as_deref() == Some(&Some((rho, t)))
    }

    fn set_gave_up(&mut self, v: Option<(f64, f64)>) {
        if let Some(g) = self.gave_up_at.as_deref_mut() {
            *g = v;
        }
    }
}

/// Everything one call computes (NICIL's η's and `data_out`, plus solver information).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[non_exhaustive]
pub struct Output {
    /// η_OR, η_HE, η_AD [cm² s⁻¹].
    pub eta: Eta,
    /// Ohmic conductivity [s⁻¹].
    pub sigma_o: f64,
    /// Hall conductivity [s⁻¹].
    pub sigma_h: f64,
    /// Pedersen conductivity [s⁻¹].
    pub sigma_p: f64,
    /// Neutral mass density ρ_gas − Σ(ion + electron mass densities) [g cm⁻³].
    pub rho_n: f64,
    /// ρ_gas/(μ_cold m_p) [cm⁻³].
    pub n_gas: f64,
    /// Neutral H2 and H after dissociation and thermal ionisation [cm⁻³].
    pub n_h2: f64,
    /// Neutral atomic H [cm⁻³].
    pub n_h: f64,
    /// Electron density: total, thermal, and from the cosmic-ray network [cm⁻³].
    pub n_e: f64,
    /// Thermal electron density [cm⁻³].
    pub n_e_thermal: f64,
    /// Cosmic-ray network electron density [cm⁻³].
    pub n_e_cr: f64,
    /// Ion densities (network + thermal) in [`constants::ion`] order [cm⁻³].
    pub ions: [f64; ion::COUNT],
    /// Mean grain charge (Σ n_G+ − Σ n_G−)/Σ n_G (0 without grains).
    pub zbar: f64,
    /// Cosmic-ray ionisation rate used [s⁻¹].
    pub zeta: f64,
    /// Neutral mean mass \[m_p\].
    pub mu_n: f64,
    /// NICIL's `itry`: −1 converged from the incoming state, −2 from the built-in first guess (the
    /// interpolated solution table, [`Grid::GUESS`]), g ≥ 0 from NICIL's fallback guess g, 262 none.
    pub itry: i32,
    /// False if the network found no solution (then only thermal ionisation is included).
    pub converged: bool,
    /// ρ_n ≤ 0: η set to 0.
    pub fully_ionised: bool,
    /// Condition number κ_H of σ_H (∞ if σ_H is 0); η_HE is good to about ε κ_H.
    pub kappa_hall: f64,
    /// κ_H of NICIL's own form of the σ_H sum; where ε κ is large NICIL's η_HE is rounding noise.
    pub kappa_hall_nicil: f64,
    /// Largest loss of precision NICIL's own arithmetic suffers in the neutral densities the network sees:
    /// n_k/(n_k − n_k⁺) for thermally ionised species and the H2-dissociation factor. This port uses
    /// cancellation-free forms; NICIL's neutral remainders (and the ions made from them) are good only to ε κ.
    pub kappa_neutral: f64,
    /// What this call counted.
    pub diag: Diagnostics,
}

/// Summary of an ionisation-only call ([`Nicil::update_ionisation`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[non_exhaustive]
pub struct IonisationSummary {
    /// Total electron density [cm⁻³].
    pub n_e: f64,
    /// Thermal electron density [cm⁻³].
    pub n_e_thermal: f64,
    /// Cosmic-ray network electron density [cm⁻³].
    pub n_e_cr: f64,
    /// Cosmic-ray ionisation rate used [s⁻¹].
    pub zeta: f64,
    /// NICIL's `itry`, as [`Output::itry`].
    pub itry: i32,
    /// False if the network found no solution.
    pub converged: bool,
    /// What this call counted.
    pub diag: Diagnostics,
}

impl IonisationSummary {
    /// The ionisation part of an ionisation-only call's output.
    fn of(o: &Output) -> Self {
        IonisationSummary {
            n_e: o.n_e,
            n_e_thermal: o.n_e_thermal,
            n_e_cr: o.n_e_cr,
            zeta: o.zeta,
            itry: o.itry,
            converged: o.converged,
            diag: o.diag,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    Full,
    IonisationOnly,
    CoefficientsOnly,
}

thread_local! {
    static WORKSPACE: RefCell<Workspace> = RefCell::new(Workspace::default());
}

/// The library object: a checked configuration and everything that does not depend on (ρ, T, B).
#[derive(Clone, Debug)]
pub struct Nicil {
    cfg: Config,
    terms: Terms,
    constant: Option<ConstantEta>,
    grains: Option<grains::GrainBins>,
    network: cosmic_rays::NetworkModel,
    collisions: conductivity::CollisionModel,
    saha: thermal::Saha,
    chi_diss_k: f64,
    mu_cold: f64,
    controls: NewtonControls,
    /// The built-in first guess, solved on first need and shared by clones.
    guess: std::sync::Arc<std::sync::OnceLock<TableData>>,
}

impl Nicil {
    /// Validates `cfg` (NICIL's initialisation checks) and precomputes grain bins, rate prefactors,
    /// collision constants and the Saha constants.
    pub fn new(cfg: Config) -> Result<Nicil, ConfigError> {
        cfg.validate()?;
        let grains = if cfg.eta_constant {
            None
        } else {
            grains::GrainBins::from_config(&cfg)
        };
        let bins: Vec<(f64, f64)> = grains
            .iter()
            .flat_map(|g| g.radius.iter().copied().zip(g.mass.iter().copied()))
            .collect();
        Ok(Nicil {
            terms: Terms {
                ohm: cfg.use_ohm,
                hall: cfg.use_hall,
                ambi: cfg.use_ambi,
            },
            constant: cfg.constant_eta(),
            network: cosmic_rays::NetworkModel::new(grains.as_ref(), cfg.prob_i, cfg.prob_e),
            collisions: conductivity::CollisionModel::new(cfg.pn_h2, cfg.delta_gn, &bins),
            saha: thermal::Saha::new(cfg.texp_thresh0),
            chi_diss_k: constants::ev_to_kelvin(constants::CHI_H2_DISSOCIATION_EV),
            mu_cold: constants::mu_cold(),
            controls: NewtonControls {
                tol: cfg.nr_tol,
                max_iter: cfg.nr_ctr_max as usize,
                mp_tol: cfg.mp_tol,
                polish: cfg.polish,
                legacy: false,
                dense: false,
            },
            guess: Default::default(),
            grains,
            cfg,
        })
    }

    /// Solve as the port did before its built-in first guess and physical growth guard (NICIL's own
    /// algorithm: guard 10 (n_H2 + 2n_H + n_He), fallback walk from guess 0, neutral remainders below
    /// ε zeroed). For measuring old against
    /// new in one benchmark run; not part of the stable API.
    #[doc(hidden)]
    pub fn set_legacy_solver(&mut self, on: bool) {
        self.controls.legacy = on;
        self.saha.zero_trace = on;
    }

    /// Take every Newton step with the dense LU of the whole Jacobian, as the port did before the
    /// structured solve ([`structured`]). For measuring old against new in one benchmark run; not part
    /// of the stable API.
    #[doc(hidden)]
    pub fn set_dense_solver(&mut self, on: bool) {
        self.controls.dense = on;
    }

    /// The built-in first guess of the network solve ([`Grid::GUESS`]), solved on first need (once per
    /// `Nicil` and its clones; about 2 200 warm-started solves). `None` in legacy mode, without cosmic
    /// rays, in a constant-η mode and with caller-given dust fractions.
    fn guess_table(&self) -> Option<&TableData> {
        if self.controls.legacy
            || self.constant.is_some()
            || !self.cfg.ion_rays
            || self.cfg.use_fdg_in
        {
            return None;
        }
        Some(
            self.guess
                .get_or_init(|| TableData::build(self, Grid::GUESS)),
        )
    }

    /// The configuration this object was built from.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The grain bins in use (`None` without grains or in a constant-η mode).
    pub fn grains(&self) -> Option<&grains::GrainBins> {
        self.grains.as_ref()
    }

    /// The collision-rate model (Langevin and fitted rates, grain drag) the conductivities use, for
    /// callers that split σ by carrier.
    pub fn collisions(&self) -> &conductivity::CollisionModel {
        &self.collisions
    }

    /// Number of grain bins in the network.
    pub fn bins(&self) -> usize {
        self.network.na
    }

    /// A zeroed state of the right size (a cold start); empty in a constant-η mode, which solves nothing.
    pub fn new_state(&self) -> Ionisation {
        let n = if self.constant.is_some() {
            0
        } else {
            self.network.len()
        };
        Ionisation {
            network: vec![0.0; n],
            n_e_thermal: 0.0,
            gave_up_at: None,
        }
    }

    /// NICIL's suggested initial state (`nden0`): the solution at ρ = 1e-12 g cm⁻³, T = 100 K.
    pub fn suggested_state(&self) -> Ionisation {
        let mut s = self.new_state();
        let _ = self.update_ionisation(1e-12, 100.0, &mut s);
        s
    }

    /// The grain density of the bin of network unknown m (< 2na) at (ρ, T) [cm⁻³].
    pub(crate) fn grains_per_unknown(&self, rho: f64, t: f64) -> impl Fn(usize) -> f64 + '_ {
        let scale = rho * grains::evaporation_factor(t);
        move |m| {
            self.grains
                .as_ref()
                .map_or(0.0, |g| g.number_per_rho[m / 2] * scale)
        }
    }

    /// Grain number density of each bin at (ρ, T), after evaporation [cm⁻³].
    pub fn grain_number_densities(&self, rho: f64, t: f64) -> impl Iterator<Item = f64> + '_ {
        let f = grains::evaporation_factor(t);
        self.grains
            .iter()
            .flat_map(move |g| g.number_per_rho.iter().map(move |c| c * rho * f))
    }

    /// Ionisation and coefficients at one point (NICIL's `icall = 0`); `state` is the warm start and is
    /// updated.
    pub fn update(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        state: &mut Ionisation,
    ) -> Result<Output, NicilError> {
        self.evaluate(rho, t, b, &mut StateView::of(state), Mode::Full, None)
    }

    /// As [`Nicil::update`], writing into `out` (no 384-byte result moved per call in a particle loop).
    pub fn update_into(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        state: &mut Ionisation,
        out: &mut Output,
    ) -> Result<(), NicilError> {
        WORKSPACE.with(|cell| {
            self.evaluate_into(
                &mut cell.borrow_mut(),
                rho,
                t,
                b,
                &mut StateView::of(state),
                Mode::Full,
                None,
                true,
                out,
            )
        })
    }

    /// As [`Nicil::update_into`] with a caller-owned workspace (no thread-local scratch): one
    /// [`Workspace`] per thread, reused for every call; it grows once to the network's size.
    pub fn update_with(
        &self,
        ws: &mut Workspace,
        rho: f64,
        t: f64,
        b: f64,
        state: &mut Ionisation,
        out: &mut Output,
    ) -> Result<(), NicilError> {
        self.evaluate_into(
            ws,
            rho,
            t,
            b,
            &mut StateView::of(state),
            Mode::Full,
            None,
            true,
            out,
        )
    }

    /// η_OR, η_HE, η_AD only [cm² s⁻¹] (the full [`Output`] is computed and dropped); `state` is the
    /// warm start and is updated.
    pub fn eta(&self, rho: f64, t: f64, b: f64, state: &mut Ionisation) -> Result<Eta, NicilError> {
        self.update(rho, t, b, state).map(|o| o.eta)
    }

    /// Ionisation only (NICIL's `icall = 1`): updates `state`; B is not needed.
    pub fn update_ionisation(
        &self,
        rho: f64,
        t: f64,
        state: &mut Ionisation,
    ) -> Result<IonisationSummary, NicilError> {
        let o = self.evaluate(
            rho,
            t,
            1.0,
            &mut StateView::of(state),
            Mode::IonisationOnly,
            None,
        )?;
        Ok(IonisationSummary::of(&o))
    }

    /// Coefficients from the stored network state (NICIL's `icall = 2`); the thermal part is re-solved.
    pub fn coefficients(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        state: &mut Ionisation,
    ) -> Result<Output, NicilError> {
        self.evaluate(
            rho,
            t,
            b,
            &mut StateView::of(state),
            Mode::CoefficientsOnly,
            None,
        )
    }

    /// As [`Nicil::update`], with the dust mass fraction of each bin given by the caller (`use_fdg_in`):
    /// ρ_gas = ρ(1 − Σ f_j), n_G,j = f_j ρ/m_g,j, no evaporation.
    pub fn update_with_dust(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        fdg: &[f64],
        state: &mut Ionisation,
    ) -> Result<Output, NicilError> {
        self.evaluate(rho, t, b, &mut StateView::of(state), Mode::Full, Some(fdg))
    }

    /// [`Nicil::update`] over slices, in parallel with the `rayon` feature (sequentially without). Each point keeps its own state; one result per
    /// point. Panics only if the slices differ in length.
    pub fn update_batch(
        &self,
        rho: &[f64],
        t: &[f64],
        b: &[f64],
        states: &mut [Ionisation],
    ) -> Vec<Result<Output, NicilError>> {
        assert!(
            rho.len() == t.len() && t.len() == b.len() && b.len() == states.len(),
            "slice lengths differ"
        );
        #[cfg(feature = "rayon")]
        let it = states
            .par_iter_mut()
            .zip(rho.par_iter().zip(t.par_iter().zip(b.par_iter())));
        #[cfg(not(feature = "rayon"))]
        let it = states
            .iter_mut()
            .zip(rho.iter().zip(t.iter().zip(b.iter())));
        it.map(|(s, (&r, (&t, &b)))| self.update(r, t, b, s))
            .collect()
    }

    /// Length of a flat state in NICIL's `nden` layout (`n_nden` = 11 + 2na): the network unknowns, then the
    /// thermal electron density. 0 in a constant-η mode.
    pub fn nden_len(&self) -> usize {
        if self.constant.is_some() {
            0
        } else {
            self.network.len() + 1
        }
    }

    /// [`Nicil::update`] on a caller-owned flat state in NICIL's `nden` layout (length [`Nicil::nden_len`]),
    /// for callers that keep states in one array (C, Fortran, Python). The memo of a total network failure
    /// that [`Ionisation`] carries has no slot there, so a repeated failure re-runs the guesses.
    pub fn update_nden(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        nden: &mut [f64],
    ) -> Result<Output, NicilError> {
        self.nden_call(rho, t, b, nden, Mode::Full, None)
    }

    /// [`Nicil::update_ionisation`] on a flat `nden` state (see [`Nicil::update_nden`]).
    pub fn update_ionisation_nden(
        &self,
        rho: f64,
        t: f64,
        nden: &mut [f64],
    ) -> Result<IonisationSummary, NicilError> {
        let o = self.nden_call(rho, t, 1.0, nden, Mode::IonisationOnly, None)?;
        Ok(IonisationSummary::of(&o))
    }

    /// [`Nicil::coefficients`] on a flat `nden` state (see [`Nicil::update_nden`]).
    pub fn coefficients_nden(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        nden: &mut [f64],
    ) -> Result<Output, NicilError> {
        self.nden_call(rho, t, b, nden, Mode::CoefficientsOnly, None)
    }

    /// [`Nicil::update_with_dust`] on a flat `nden` state (see [`Nicil::update_nden`]).
    pub fn update_with_dust_nden(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        fdg: &[f64],
        nden: &mut [f64],
    ) -> Result<Output, NicilError> {
        self.nden_call(rho, t, b, nden, Mode::Full, Some(fdg))
    }

    /// [`Nicil::update_with`] on a flat `nden` state: caller-owned workspace, state and output, so a
    /// particle loop over one array of states allocates, copies and moves nothing per call.
    pub fn update_nden_with(
        &self,
        ws: &mut Workspace,
        rho: f64,
        t: f64,
        b: f64,
        nden: &mut [f64],
        out: &mut Output,
    ) -> Result<(), NicilError> {
        self.check_nden(nden)?;
        if nden.is_empty() {
            let mut empty = self.new_state();
            return self.update_with(ws, rho, t, b, &mut empty, out);
        }
        let mut view = StateView::flat(nden);
        self.evaluate_into(ws, rho, t, b, &mut view, Mode::Full, None, true, out)
    }

    fn check_nden(&self, nden: &[f64]) -> Result<(), NicilError> {
        if nden.len() != self.nden_len() {
            return Err(NicilError::StateSize {
                found: nden.len(),
                expected: self.nden_len(),
                na: self.network.na,
            });
        }
        Ok(())
    }

    /// One call of any kind on a flat `nden` state; a constant-η mode (empty state) takes the
    /// [`Ionisation`] path with an empty state.
    fn nden_call(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        nden: &mut [f64],
        mode: Mode,
        fdg: Option<&[f64]>,
    ) -> Result<Output, NicilError> {
        self.check_nden(nden)?;
        if nden.is_empty() {
            let mut empty = self.new_state();
            return self.evaluate(rho, t, b, &mut StateView::of(&mut empty), mode, fdg);
        }
        self.evaluate(rho, t, b, &mut StateView::flat(nden), mode, fdg)
    }

    /// [`Nicil::update_nden`] over arrays, in parallel with the `rayon` feature: `nden` holds one state of length
    /// [`Nicil::nden_len`] per point, back to back. Panics only if the lengths disagree.
    pub fn update_batch_nden(
        &self,
        rho: &[f64],
        t: &[f64],
        b: &[f64],
        nden: &mut [f64],
    ) -> Vec<Result<Output, NicilError>> {
        let stride = self.nden_len().max(1);
        assert!(
            rho.len() == t.len() && t.len() == b.len() && nden.len() == stride * rho.len()
                || self.nden_len() == 0,
            "slice lengths differ"
        );
        if self.nden_len() == 0 {
            return rho
                .iter()
                .zip(t)
                .zip(b)
                .map(|((&r, &t), &b)| self.update(r, t, b, &mut self.new_state()))
                .collect();
        }
        #[cfg(feature = "rayon")]
        let it = nden
            .par_chunks_mut(stride)
            .zip(rho.par_iter().zip(t.par_iter().zip(b.par_iter())));
        #[cfg(not(feature = "rayon"))]
        let it = nden
            .chunks_mut(stride)
            .zip(rho.iter().zip(t.iter().zip(b.iter())));
        it.map(|(s, (&r, (&t, &b)))| self.update_nden(r, t, b, s))
            .collect()
    }

    /// Non-ideal timesteps for η at smoothing length h \[cm\], with `Cdt_diff` and `Cdt_hall`.
    pub fn timesteps(&self, eta: &Eta, h: f64) -> Timesteps {
        timestep::timesteps(eta, h, self.cfg.cdt_diff, self.cfg.cdt_hall)
    }

    fn evaluate(
        &self,
        rho: f64,
        t: f64,
        b: f64,
        state: &mut StateView,
        mode: Mode,
        fdg_in: Option<&[f64]>,
    ) -> Result<Output, NicilError> {
        Self::output_in_place(|out| {
            WORKSPACE.with(|cell| {
                let mut ws = cell.borrow_mut();
                self.evaluate_into(&mut ws, rho, t, b, state, mode, fdg_in, true, out)
            })
        })
    }

    /// Runs `fill` on an `Output` that lives in the returned `Result` itself (the one local that is
    /// returned, so the compiler builds it in the caller's return slot): no 384-byte result is copied
    /// out of the call.
    #[inline(always)]
    fn output_in_place(
        fill: impl FnOnce(&mut Output) -> Result<(), NicilError>,
    ) -> Result<Output, NicilError> {
        let mut res = Ok(Output::default());
        if let Ok(out) = &mut res {
            if let Err(e) = fill(out) {
                res = Err(e);
            }
        }
        res
    }

    /// [`Nicil::evaluate_into`], returning the output.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn evaluate_in(
        &self,
        ws: &mut Workspace,
        rho: f64,
        t: f64,
        b: f64,
        state: &mut StateView,
        mode: Mode,
        fdg_in: Option<&[f64]>,
        allow_guess: bool,
    ) -> Result<Output, NicilError> {
        Self::output_in_place(|out| {
            self.evaluate_into(ws, rho, t, b, state, mode, fdg_in, allow_guess, out)
        })
    }

    /// One evaluation with an explicit workspace, written into `out`; `allow_guess` = false keeps the
    /// built-in first guess out (the table builder, which makes that guess, solves this way).
    #[allow(clippy::too_many_arguments)]
    fn evaluate_into(
        &self,
        ws: &mut Workspace,
        rho: f64,
        t: f64,
        b: f64,
        state: &mut StateView,
        mode: Mode,
        fdg_in: Option<&[f64]>,
        allow_guess: bool,
        out: &mut Output,
    ) -> Result<(), NicilError> {
        let rho = finite("rho", rho)?;
        let t = finite("T", t)?;
        let b = finite("B", b)?;
        if rho <= 0.0 {
            return Err(NicilError::InvalidInput {
                name: "rho",
                value: rho,
                reason: "density must be > 0",
            });
        }
        if t < 0.0 {
            return Err(NicilError::InvalidInput {
                name: "T",
                value: t,
                reason: "temperature must be ≥ 0",
            });
        }
        if b < 0.0 {
            return Err(NicilError::InvalidInput {
                name: "B",
                value: b,
                reason: "field strength must be ≥ 0 (pass |B|)",
            });
        }
        // Field by field into `out` (a struct literal with `..Default::default()` is built aside and
        // copied in).
        *out = Output::default();
        out.converged = true;
        out.itry = -1;
        out.diag.calls = 1;
        if let Some(law) = self.constant {
            out.eta = coefficients::constant(&self.cfg, law, rho, b, self.terms);
            return Ok(());
        }
        let nx = self.network.len();
        if state.network.len() != nx {
            return Err(NicilError::StateSize {
                found: state.network.len(),
                expected: nx,
                na: self.network.na,
            });
        }
        if t <= constants::EPS2 {
            state.reset();
            out.diag.zero_temperature = 1;
            return Ok(());
        }
        let mut rho_gas = (1.0 - self.cfg.fdg) * rho;
        let guess = (allow_guess && fdg_in.is_none())
            .then(|| self.guess_table())
            .flatten();
        {
            let mut totals = std::mem::take(&mut ws.grain_total);
            totals.clear();
            match fdg_in {
                Some(f) => {
                    if f.len() != self.network.na {
                        return Err(NicilError::DustFraction {
                            bin: f.len(),
                            value: f64::NAN,
                            reason: "one fraction per bin needed",
                        });
                    }
                    let mut sum = 0.0;
                    for (j, &fj) in f.iter().enumerate() {
                        if !(fj.is_finite() && (0.0..1.0).contains(&fj)) {
                            return Err(NicilError::DustFraction {
                                bin: j,
                                value: fj,
                                reason: "must lie in [0, 1)",
                            });
                        }
                        let fj = if fj < self.cfg.mp_val { 0.0 } else { fj };
                        sum += fj;
                        totals.push(fj * rho / self.grains.as_ref().map_or(1.0, |g| g.mass[j]));
                    }
                    if sum >= self.cfg.fdg_max {
                        state.reset();
                        out.diag.dust_fraction_too_high = 1;
                        ws.grain_total = totals;
                        return Ok(());
                    }
                    rho_gas = rho * (1.0 - sum);
                }
                None => totals.extend(self.grain_number_densities(rho, t)),
            }
            let r = self.chemistry(rho, rho_gas, t, b, state, mode, &totals, ws, guess, out);
            ws.grain_total = totals;
            r
        }?;
        for (name, v) in [
            ("eta_ohm", out.eta.ohm),
            ("eta_hall", out.eta.hall),
            ("eta_ambi", out.eta.ambi),
            ("sigma_O", out.sigma_o),
            ("sigma_H", out.sigma_h),
            ("sigma_P", out.sigma_p),
            ("n_e", out.n_e),
            ("rho_n", out.rho_n),
        ] {
            if !v.is_finite() {
                return Err(NicilError::NonFinite {
                    quantity: name,
                    rho,
                    temperature: t,
                    b,
                });
            }
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn chemistry(
        &self,
        rho: f64,
        rho_gas: f64,
        t: f64,
        b: f64,
        state: &mut StateView,
        mode: Mode,
        totals: &[f64],
        ws: &mut Workspace,
        guess: Option<&table::TableData>,
        out: &mut Output,
    ) -> Result<(), NicilError> {
        let cfg = &self.cfg;
        out.n_gas = rho_gas / (self.mu_cold * M_P);
        let mut n = composition::neutral_densities(out.n_gas);
        out.kappa_neutral =
            composition::dissociate_h2(&mut n, t, self.chi_diss_k, cfg.texp_thresh0);
        out.mu_n = composition::neutral_mean_mass(&n);
        let before = n;
        let saha_active = cfg.ion_thermal && !self.saha.inactive(t);
        let thermal = if saha_active {
            self.saha.solve(&mut n, t, *state.n_e_thermal).ok_or(
                NicilError::ThermalNotConverged {
                    rho,
                    temperature: t,
                    n_e: *state.n_e_thermal,
                    iterations: 200,
                },
            )?
        } else {
            thermal::ThermalState::default()
        };
        *state.n_e_thermal = thermal.n_e;
        // Without Saha the neutrals are unchanged (every ratio 1, and κ from dissociation is ≥ 1).
        if saha_active {
            for (a, b) in before.iter().zip(n.iter()) {
                if *b > 0.0 {
                    out.kappa_neutral = out.kappa_neutral.max(a / b);
                }
            }
        }
        out.n_h2 = n[neutral::H2];
        out.n_h = n[neutral::H];

        out.zeta = self.ionisation_rate(t, rho_gas, out.mu_n);

        let na = self.network.na;
        if cfg.ion_rays {
            if mode == Mode::CoefficientsOnly {
                out.n_e_cr = self.network.electrons(state.network).max(0.0);
            } else {
                let repeat_failure =
                    state.gave_up_here(rho, t) && state.network.iter().all(|&v| v == 0.0);
                let sol = if repeat_failure {
                    solve::NetworkSolution {
                        itry: GAVE_UP,
                        iterations: 0,
                        n_e: 0.0,
                    }
                } else {
                    self.network.prepare(&mut ws.point, &n, out.zeta, t, totals);
                    if !self.controls.legacy {
                        // Physical guard and floor, on the nuclei rather than on the neutral H and
                        // He left: no ion can exceed ten times all the nuclei, and one below ε² of
                        // them is zero. NICIL's 10 (n_H2 + 2n_H + n_He) rejects the real solution
                        // once thermal ionisation has removed nearly all neutral H and He, and its
                        // floor ε² (n_H2 + 2n_H + n_He) then lets a vanishing ion halve for ever.
                        let nuclei = 2.0 * before[neutral::H2]
                            + before
                                .iter()
                                .enumerate()
                                .filter(|&(k, _)| k != neutral::H2)
                                .map(|(_, v)| v)
                                .sum::<f64>();
                        ws.point.bound = ws.point.bound.max(10.0 * nuclei);
                        ws.point.floor = ws.point.floor.max(constants::EPS2 * nuclei);
                    }
                    // log ρ, log T only when the first guess is needed (not on a warm call).
                    let interp = |x: &mut [f64]| {
                        guess.is_some_and(|g| {
                            g.interpolate(rho.log10(), t.log10(), |m| totals[m / 2], x)
                                .is_some()
                        })
                    };
                    let guess_fn: Option<solve::Guess> =
                        if guess.is_some() { Some(&interp) } else { None };
                    solve::solve_network(
                        &self.network,
                        ws,
                        &n,
                        state.network,
                        guess_fn,
                        self.controls,
                    )
                };
                state.set_gave_up((sol.itry == GAVE_UP).then_some((rho, t)));
                out.itry = sol.itry;
                out.n_e_cr = sol.n_e;
                out.diag.network_iterations = sol.iterations as u64;
                out.diag.fallback_guesses = if sol.itry >= 0 {
                    sol.itry as u64 + 1
                } else {
                    0
                };
                if sol.itry == GAVE_UP {
                    out.converged = false;
                    out.diag.network_not_converged = 1;
                }
            }
        } else {
            state.network.fill(0.0);
        }
        out.n_e_thermal = thermal.n_e;
        out.n_e = out.n_e_cr + thermal.n_e;
        for k in 0..ion::COUNT {
            let cr = if k < ion::N_CR {
                state.network[2 * na + k]
            } else {
                0.0
            };
            out.ions[k] = cr + thermal.ions[k];
        }
        let (mut gpos, mut gneg) = (0.0, 0.0);
        for j in 0..na {
            gpos += state.network[2 * j];
            gneg += state.network[2 * j + 1];
        }
        let gtot: f64 = totals.iter().sum();
        out.zbar = if gtot > 0.0 {
            (gpos - gneg) / gtot
        } else {
            0.0
        };

        let charged_mass: f64 = out
            .ions
            .iter()
            .zip(ION_MASS.iter())
            .map(|(n, m)| n * m * M_P)
            .sum::<f64>()
            + out.n_e * M_E;
        out.rho_n = rho_gas - charged_mass;
        if cfg.warn_approx {
            if !(0.9 * rho_gas..=1.1 * rho_gas).contains(&out.rho_n) {
                out.diag.strong_coupling_neutral = 1;
            }
            if charged_mass > 0.01 * rho_gas {
                out.diag.strong_coupling_ion = 1;
            }
        }
        if mode == Mode::IonisationOnly {
            return Ok(());
        }
        if out.rho_n <= 0.0 {
            out.fully_ionised = true;
            out.diag.fully_ionised = 1;
            out.rho_n = 0.0;
            return Ok(());
        }
        if b == 0.0 {
            out.diag.zero_field = 1;
        }
        let grains = (0..na).map(|j| (state.network[2 * j], state.network[2 * j + 1]));
        let c = self.collisions.conductivities(
            out.n_e,
            &out.ions,
            grains,
            out.rho_n,
            out.mu_n,
            t,
            b,
            self.terms.hall,
            self.terms.ambi,
        );
        out.sigma_o = c.sigma_o;
        out.sigma_h = c.sigma_h;
        out.sigma_p = c.sigma_p;
        out.kappa_hall = c.kappa_hall;
        out.kappa_hall_nicil = c.kappa_hall_nicil;
        if c.sigma_h_zeroed {
            out.diag.sigma_hall_zeroed = 1;
        }
        out.eta = coefficients::from_conductivities(&c, self.terms);
        if c.sigma_o <= 0.0 {
            // No charge carriers: the true η are unbounded; NICIL returns 0 (ideal MHD). Counted.
            out.diag.no_charge_carriers = 1;
        }
        let th = cfg.eta_thresh_cgs;
        out.diag.eta_ohm_large = (out.eta.ohm > th) as u64;
        out.diag.eta_hall_large = (out.eta.hall.abs() > th) as u64;
        out.diag.eta_ambi_large = (out.eta.ambi > th) as u64;
        Ok(())
    }
}

impl Nicil {
    /// The network coefficients at (ρ, T) as a cold call prepares them (the thermal solve from a cold
    /// start); `None` in a constant-η mode or for ρ, T ≤ 0.
    pub(crate) fn network_point(&self, rho: f64, t: f64) -> Option<cosmic_rays::NetworkPoint> {
        if self.constant.is_some() || !(rho > 0.0 && t > 0.0) {
            return None;
        }
        let rho_gas = (1.0 - self.cfg.fdg) * rho;
        let mut n = composition::neutral_densities(rho_gas / (self.mu_cold * M_P));
        composition::dissociate_h2(&mut n, t, self.chi_diss_k, self.cfg.texp_thresh0);
        let mu_n = composition::neutral_mean_mass(&n);
        if self.cfg.ion_thermal && !self.saha.inactive(t) {
            self.saha.solve(&mut n, t, 0.0)?;
        }
        let zeta = self.ionisation_rate(t, rho_gas, mu_n);
        let totals: Vec<f64> = self.grain_number_densities(rho, t).collect();
        let mut p = cosmic_rays::NetworkPoint::default();
        self.network.prepare(&mut p, &n, zeta, t, &totals);
        Some(p)
    }

    /// The network model (grain geometry and rate prefactors), for the crate's solver tests.
    #[cfg(test)]
    pub(crate) fn network_model(&self) -> &cosmic_rays::NetworkModel {
        &self.network
    }

    /// ζ [s⁻¹]: 0 without cosmic rays, `zeta_cgs`, or the attenuated ζ(Σ) of spec §6.7.
    fn ionisation_rate(&self, t: f64, rho_gas: f64, mu_n: f64) -> f64 {
        let cfg = &self.cfg;
        if !cfg.ion_rays {
            0.0
        } else if cfg.zeta_of_rho {
            cosmic_rays::attenuated_zeta(
                cfg.zeta_cgs,
                cfg.zeta_cgs_min,
                cfg.sigma_cr,
                t,
                rho_gas,
                mu_n,
            )
        } else {
            cfg.zeta_cgs
        }
    }

    /// Residual of each network equation at `state` (ρ, T), divided by the largest production or loss
    /// term of that equation: a scale-free check that a state solves the rate equations.
    pub fn network_residual(&self, rho: f64, t: f64, state: &Ionisation) -> Option<Vec<f64>> {
        let n_x = self.network.len();
        if state.network.len() != n_x {
            return None;
        }
        let p = self.network_point(rho, t)?;
        let (mut f, mut jac) = (vec![0.0; n_x], vec![0.0; n_x * n_x]);
        self.network.evaluate(&p, &state.network, &mut f, &mut jac);
        // Largest term of row r: max_m |J_rm x_m| bounds the size of the production and loss terms.
        Some(
            (0..n_x)
                .map(|r| {
                    let scale = (0..n_x)
                        .map(|m| (jac[r * n_x + m] * state.network[m]).abs())
                        .fold(0.0, f64::max);
                    if scale > 0.0 {
                        f[r] / scale
                    } else {
                        f[r]
                    }
                })
                .collect(),
        )
    }
}
