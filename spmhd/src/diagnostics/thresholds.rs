//! The times at which ρ_max first reaches each density threshold of a collapse, and |B| of the densest
//! particle then (issue 13's `result t_rho_max_1e-N` and `result B_at_rho_max_1e-N` lines).

/// Records first crossings of 10⁻ᴺ g cm⁻³ by ρ_max, interpolated linearly in log ρ between two
/// evaluations (t, log ρ_max); |B| at the crossing is interpolated the same way in log |B|.
#[derive(Clone, Debug, PartialEq)]
pub struct Thresholds {
    /// The exponents N, in the order given (e.g. 17 … 11).
    pub exponents: Vec<i32>,
    /// First crossing time of each, once reached.
    pub t: Vec<Option<f64>>,
    /// |B| \[G\] of the densest particle at that crossing.
    pub b: Vec<Option<f64>>,
    /// The latest evaluation (t, log₁₀ ρ_max, log₁₀ |B|), from which the next crossing is
    /// interpolated.
    pub last: Option<(f64, f64, f64)>,
}

impl Thresholds {
    pub fn new(exponents: impl IntoIterator<Item = i32>) -> Self {
        let exponents: Vec<i32> = exponents.into_iter().collect();
        let n = exponents.len();
        Self {
            exponents,
            t: vec![None; n],
            b: vec![None; n],
            last: None,
        }
    }

    /// One evaluation: time, ρ_max \[g cm⁻³\] and |B| \[G\] of the densest particle.
    pub fn record(&mut self, t: f64, rho_max: f64, b_max: f64) {
        let (lr, lb) = (rho_max.log10(), b_max.max(f64::MIN_POSITIVE).log10());
        for (k, &n) in self.exponents.iter().enumerate() {
            if self.t[k].is_some() {
                continue;
            }
            let target = -(n as f64);
            if lr < target {
                continue;
            }
            match self.last {
                Some((t0, lr0, lb0)) if lr0 < target && lr > lr0 => {
                    let f = (target - lr0) / (lr - lr0);
                    self.t[k] = Some(t0 + f * (t - t0));
                    self.b[k] = Some(10f64.powf(lb0 + f * (lb - lb0)));
                }
                _ => {
                    self.t[k] = Some(t);
                    self.b[k] = Some(b_max);
                }
            }
        }
        self.last = Some((t, lr, lb));
    }

    /// Has ρ_max reached every threshold?
    pub fn all_reached(&self) -> bool {
        self.t.iter().all(Option::is_some)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ρ_max = 10^{-20 + t} with |B| = 10^{-3 + t/2}: each crossing lands at t = 20 − N exactly and
    /// |B| = 10^{-3 + (20−N)/2}, from evaluations every 0.3 in t (interpolation is exact for
    /// log-linear histories; tolerance 1e-12).
    #[test]
    fn log_linear_history_is_exact() {
        let mut th = Thresholds::new(17..=19);
        let mut t = 0.0;
        while !th.all_reached() {
            th.record(t, 10f64.powf(-20.0 + t), 10f64.powf(-3.0 + t / 2.0));
            t += 0.3;
        }
        for (k, &n) in th.exponents.iter().enumerate() {
            let te = 20.0 - n as f64;
            assert!((th.t[k].unwrap() - te).abs() < 1e-12, "N = {n}");
            let be = 10f64.powf(-3.0 + te / 2.0);
            assert!((th.b[k].unwrap() / be - 1.0).abs() < 1e-12);
        }
    }

    /// A threshold already exceeded at the first record is dated at that record; a later dip and
    /// re-crossing does not move a recorded crossing.
    #[test]
    fn first_crossing_only() {
        let mut th = Thresholds::new([15, 14]);
        th.record(1.0, 1e-14, 1.0);
        assert_eq!(th.t, vec![Some(1.0), Some(1.0)]);
        th.record(2.0, 1e-16, 1.0);
        th.record(3.0, 1e-13, 1.0);
        assert_eq!(th.t, vec![Some(1.0), Some(1.0)]);
    }
}
