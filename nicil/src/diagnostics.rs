//! Tally of the warnings and errors NICIL counts in `ierrlist` [V2:168-186], never printed by the library.
use std::fmt;
use std::ops::AddAssign;

/// Counts of each condition NICIL reports, for one call or summed over many (`+=`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub struct Diagnostics {
    /// The cosmic-ray network found no solution from any guess (state zeroed, thermal only) — `ierr_nRconv`.
    pub network_not_converged: u64,
    /// Per-bin dust fraction ≥ `fdg_max` (η = 0) — `ierr_highfdg`.
    pub dust_fraction_too_high: u64,
    /// ρ_n ≤ 0: ions and electrons outweigh the gas (η = 0) — `ierr_alion`.
    pub fully_ionised: u64,
    /// T = 0 (η = 0, state reset) — `ierr_T`.
    pub zero_temperature: u64,
    /// B = 0 (η_HE = η_AD = 0; η_OR kept, see [`crate::Nicil::update`]) — `ierr_B`.
    pub zero_field: u64,
    /// No charged species at all (σ_O = 0, e.g. cosmic rays off below the Saha thresholds): η is returned
    /// as 0, as NICIL does, although the physical η are unbounded.
    pub no_charge_carriers: u64,
    /// σ_H below rounding of its positive and negative parts and set to 0 — `ierr_sigH`.
    pub sigma_hall_zeroed: u64,
    /// Strong-coupling check failed: ρ_n outside 0.9–1.1 ρ_gas (only with `warn_approx`) — `ierr_scN`.
    pub strong_coupling_neutral: u64,
    /// Strong-coupling check failed: ρ_ion > 0.01 ρ_gas (only with `warn_approx`) — `ierr_scI`.
    pub strong_coupling_ion: u64,
    /// η_OR above `eta_thresh_cgs`.
    pub eta_ohm_large: u64,
    /// |η_HE| above `eta_thresh_cgs` (this port tests η_HE itself, not η_OR as NICIL does).
    pub eta_hall_large: u64,
    /// η_AD above `eta_thresh_cgs`.
    pub eta_ambi_large: u64,
    /// Newton iterations spent in the cosmic-ray network.
    pub network_iterations: u64,
    /// Fallback initial guesses tried after the incoming state failed.
    pub fallback_guesses: u64,
    /// Calls made.
    pub calls: u64,
}

impl AddAssign for Diagnostics {
    fn add_assign(&mut self, o: Self) {
        self.network_not_converged += o.network_not_converged;
        self.dust_fraction_too_high += o.dust_fraction_too_high;
        self.fully_ionised += o.fully_ionised;
        self.zero_temperature += o.zero_temperature;
        self.zero_field += o.zero_field;
        self.sigma_hall_zeroed += o.sigma_hall_zeroed;
        self.no_charge_carriers += o.no_charge_carriers;
        self.strong_coupling_neutral += o.strong_coupling_neutral;
        self.strong_coupling_ion += o.strong_coupling_ion;
        self.eta_ohm_large += o.eta_ohm_large;
        self.eta_hall_large += o.eta_hall_large;
        self.eta_ambi_large += o.eta_ambi_large;
        self.network_iterations += o.network_iterations;
        self.fallback_guesses += o.fallback_guesses;
        self.calls += o.calls;
    }
}

impl Diagnostics {
    /// True if any warning (not counting iteration statistics) was raised.
    pub fn any_warning(&self) -> bool {
        self.warnings().any(|(_, n)| n > 0)
    }

    /// (name, count) for each warning condition, in a fixed order.
    pub fn warnings(&self) -> impl Iterator<Item = (&'static str, u64)> {
        [
            ("network_not_converged", self.network_not_converged),
            ("dust_fraction_too_high", self.dust_fraction_too_high),
            ("fully_ionised", self.fully_ionised),
            ("zero_temperature", self.zero_temperature),
            ("zero_field", self.zero_field),
            ("sigma_hall_zeroed", self.sigma_hall_zeroed),
            ("no_charge_carriers", self.no_charge_carriers),
            ("strong_coupling_neutral", self.strong_coupling_neutral),
            ("strong_coupling_ion", self.strong_coupling_ion),
            ("eta_ohm_large", self.eta_ohm_large),
            ("eta_hall_large", self.eta_hall_large),
            ("eta_ambi_large", self.eta_ambi_large),
        ]
        .into_iter()
    }
}

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} calls, {} network iterations, {} fallback guesses",
            self.calls, self.network_iterations, self.fallback_guesses
        )?;
        for (name, n) in self.warnings().filter(|&(_, n)| n > 0) {
            write!(f, "; {name}: {n}")?;
        }
        Ok(())
    }
}
