//! Thermal (Saha) ionisation of the ten species NICIL considers, single ionisation only (spec §5.2).
use crate::constants::{ion, neutral, SahaSpecies, EPS, H_PLANCK, K_B, M_E, PI, SAHA_SPECIES};

/// Saha prefactor 2 (g⁺/g) (2π m_e k_B/h²)^{3/2} of each species \[cm⁻³ K^{-3/2}\], and χ/k_B \[K\].
#[derive(Clone, Debug)]
pub struct Saha {
    prefactor: [f64; 10],
    chi_k: [f64; 10],
    threshold: f64,
    /// Zero a neutral remainder below ε of its species, as NICIL's n − n⁺ does (the legacy solver); by
    /// default the cancellation-free remainder is kept however small, as the quad-precision truth has it.
    pub zero_trace: bool,
}

/// Outcome of one Saha solve.
#[derive(Clone, Copy, Debug, Default)]
pub struct ThermalState {
    /// Thermal electron density [cm⁻³].
    pub n_e: f64,
    /// Thermal ion densities in NICIL's ion order (zero for H3⁺, HCO⁺, O2⁺) [cm⁻³].
    pub ions: [f64; ion::COUNT],
    /// Newton iterations used.
    pub iterations: usize,
}

impl Saha {
    /// `threshold` is NICIL's `Texp_thresh0`: a species counts only where T > threshold·χ_k.
    pub fn new(threshold: f64) -> Saha {
        let c = (2.0 * PI * M_E * K_B / (H_PLANCK * H_PLANCK)).powf(1.5);
        Saha {
            prefactor: SAHA_SPECIES.map(|s: SahaSpecies| 2.0 * s.g_ratio * c),
            chi_k: SAHA_SPECIES.map(|s| crate::constants::ev_to_kelvin(s.chi_ev)),
            threshold,
            zero_trace: false,
        }
    }

    /// K_k(T) = 2 (g⁺/g)_k (2π m_e k_B T/h²)^{3/2} exp(−χ_k/T), or 0 below the species' threshold [V2:2063-2165].
    pub fn constant(&self, k: usize, t: f64) -> f64 {
        if t > self.threshold * self.chi_k[k] {
            self.prefactor[k] * t * t.sqrt() * (-self.chi_k[k] / t).exp()
        } else {
            0.0
        }
    }

    /// True if no species can be ionised at T (then the solve is skipped entirely).
    pub fn inactive(&self, t: f64) -> bool {
        self.chi_k.iter().all(|&c| t <= self.threshold * c)
    }

    /// Solves n_e = Σ_k n_k K_k/(n_e + K_k) and removes the ionised part from the neutrals.
    ///
    /// f(n_e) = n_e − Σ n_k K_k/(n_e+K_k) is increasing and concave with one positive root, bracketed by
    /// lo = Σ n_k K_k/(hi + K_k) ≤ n_e ≤ hi = min(Σ n_k, √(Σ n_k K_k)). Newton from a point left of the root
    /// climbs monotonically onto it, and any step that leaves the bracket restarts from its lower end, so
    /// the answer does not depend on the warm start `guess` (unlike NICIL, which can accept n_e = 0; spec §12).
    pub fn solve(&self, n: &mut [f64; neutral::COUNT], t: f64, guess: f64) -> Option<ThermalState> {
        let mut kk = [0.0; 10];
        let mut nk = [0.0; 10];
        let (mut total, mut sum_nk) = (0.0, 0.0);
        for (k, s) in SAHA_SPECIES.iter().enumerate() {
            kk[k] = self.constant(k, t);
            if kk[k] > 0.0 {
                nk[k] = n[s.neutral];
                total += nk[k];
                sum_nk += nk[k] * kk[k];
            }
        }
        let mut out = ThermalState::default();
        if total <= 0.0 || sum_nk <= 0.0 {
            return Some(out);
        }
        let hi0 = total.min(sum_nk.sqrt());
        let lo0: f64 = (0..10)
            .map(|k| {
                if kk[k] > 0.0 {
                    nk[k] * kk[k] / (hi0 + kk[k])
                } else {
                    0.0
                }
            })
            .sum();
        let (mut lo, mut hi) = (lo0, hi0);
        let mut x = if guess > lo && guess < hi { guess } else { lo };
        let mut converged = false;
        for it in 1..=200 {
            out.iterations = it;
            let (mut f, mut fp) = (x, 1.0);
            for k in 0..10 {
                if kk[k] > 0.0 {
                    let d = x + kk[k];
                    f -= nk[k] * kk[k] / d;
                    fp += nk[k] * kk[k] / (d * d);
                }
            }
            if f <= 0.0 {
                lo = lo.max(x);
            } else {
                hi = hi.min(x);
            }
            let mut xn = x - f / fp;
            if !(xn >= lo && xn <= hi) {
                xn = lo;
            }
            if (xn - x).abs() <= 2.0 * EPS * xn || f == 0.0 {
                x = xn;
                converged = true;
                break;
            }
            x = xn;
        }
        if !converged || !x.is_finite() || x <= 0.0 {
            return None;
        }
        out.n_e = x;
        for (k, s) in SAHA_SPECIES.iter().enumerate() {
            if kk[k] > 0.0 {
                let d = x + kk[k];
                out.ions[s.ion] = nk[k] * kk[k] / d;
                let remaining = nk[k] * x / d;
                n[s.neutral] = if self.zero_trace && remaining < EPS * nk[k] {
                    0.0
                } else {
                    remaining
                };
            }
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn only(species: usize, density: f64) -> [f64; neutral::COUNT] {
        let mut n = [0.0; neutral::COUNT];
        n[species] = density;
        n
    }

    #[test]
    fn single_species_matches_the_closed_form() {
        // One species: n_e² + K n_e − nK = 0, so n_e = 2nK/(K + √(K² + 4nK)).
        let saha = Saha::new(0.005);
        for &(n0, t) in &[(1e10, 3000.0), (1e14, 1e4), (1e20, 5000.0), (1.0, 2e4)] {
            let mut n = only(neutral::K, n0);
            let st = saha.solve(&mut n, t, 0.0).unwrap();
            let k = saha.constant(8, t);
            let exact = 2.0 * n0 * k / (k + (k * k + 4.0 * n0 * k).sqrt());
            assert_relative_eq!(st.n_e, exact, max_relative = 1e-14);
            assert_relative_eq!(st.ions[ion::KP], exact, max_relative = 1e-14);
            assert_relative_eq!(n[neutral::K] + st.ions[ion::KP], n0, max_relative = 1e-14);
        }
    }

    #[test]
    fn answer_does_not_depend_on_the_warm_start() {
        let saha = Saha::new(0.005);
        let base = crate::composition::neutral_densities(1e14);
        for &t in &[300.0, 900.0, 2000.0, 6000.0, 3e4] {
            let mut n = base;
            let cold = saha.solve(&mut n, t, 0.0).unwrap().n_e;
            for &g in &[1e-30, 1e-5, 1.0, 1e10, 1e13, 1e14, 1e30] {
                let mut n = base;
                let warm = saha.solve(&mut n, t, g).unwrap().n_e;
                assert_relative_eq!(warm, cold, max_relative = 1e-14);
            }
        }
    }

    #[test]
    fn below_every_threshold_nothing_is_ionised() {
        let saha = Saha::new(0.005);
        assert!(saha.inactive(250.0));
        let mut n = crate::composition::neutral_densities(1e10);
        let st = saha.solve(&mut n, 250.0, 0.0).unwrap();
        assert_eq!(st.n_e, 0.0);
    }
}
