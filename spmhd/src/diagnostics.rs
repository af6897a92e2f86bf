//! Global diagnostics: energies and the divergence error h|∇·B|/|B| (Phantom's `.ev` quantities).
use crate::state::Particles;

pub mod collapse;
pub mod thresholds;
use crate::vec3::norm2;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energies {
    /// Σ ½ m v²
    pub kinetic: f64,
    /// Σ m u (zero without an energy equation: isothermal and barotropic gas store no u)
    pub thermal: f64,
    /// Σ ½ m B²/ρ (μ0 = 1)
    pub magnetic: f64,
    /// E_pot = ½ Σ m φ of the last evaluation (zero without self-gravity)
    pub potential: f64,
    /// kinetic + thermal + magnetic + potential
    pub total: f64,
    /// mean and max of h|∇·B|/|B| over particles with |B| > 1e-6 max|B| (zero in hydro)
    pub divb_mean: f64,
    pub divb_max: f64,
}

/// `add(t(i))` for i = 0..n in index order, the terms computed in parallel (on one thread
/// directly): sums in `add` get the rounding of the serial loop `s += t(i)` bit for bit, with
/// only the additions left serial (these sums run after every substep, and their terms — a
/// division and a square root, or a logarithm of the barotropic energy — were the main thread's
/// serial work).
pub(crate) fn fold_terms<const K: usize>(
    n: usize,
    t: impl Fn(usize) -> [f64; K] + Sync,
    mut add: impl FnMut([f64; K]),
) {
    use rayon::prelude::*;
    if rayon::current_num_threads() == 1 {
        (0..n).for_each(|i| add(t(i)));
    } else {
        let terms: Vec<[f64; K]> = (0..n).into_par_iter().with_min_len(4096).map(&t).collect();
        terms.into_iter().for_each(add);
    }
}

/// Σ ½ m v², Σ m u, Σ ½ m B²/ρ, h|∇·B|/|B| and the stored E_pot: every sum in particle order
/// (the serial loop's rounding, `fold_terms`).
pub fn energies(p: &Particles) -> Energies {
    use rayon::prelude::*;
    let mut e = Energies::default();
    fold_terms(
        p.len(),
        |i| [0.5 * p.m[i] * norm2(p.v[i])],
        |[k]| e.kinetic += k,
    );
    if let Some(t) = p.thermal.as_ref() {
        e.thermal = p.m.iter().zip(&t.u).map(|(m, u)| m * u).sum();
    }
    if let Some(m) = p.mhd.as_ref() {
        // Particles whose |B| is below 1e-6 of the largest are left out of h|∇·B|/|B|: where the
        // field vanishes (outside a current loop) round-off B makes the ratio meaningless.
        let bmax2 =
            m.b.par_iter()
                .with_min_len(4096)
                .map(|b| norm2(*b))
                .reduce(|| 0.0, f64::max);
        let floor2 = 1e-12 * bmax2;
        // [½ m B²/ρ, h|∇·B|/|B| or 0, 1 if counted]
        let mut cnt = 0usize;
        fold_terms(
            p.len(),
            |i| {
                let b2 = norm2(m.b[i]);
                let mag = 0.5 * p.m[i] * b2 / p.rho[i];
                if b2 > floor2 && b2 > 0.0 {
                    [mag, p.h[i] * m.divb[i].abs() / b2.sqrt(), 1.0]
                } else {
                    [mag, 0.0, 0.0]
                }
            },
            |[mag, d, counted]| {
                e.magnetic += mag;
                if counted != 0.0 {
                    e.divb_mean += d;
                    e.divb_max = e.divb_max.max(d);
                    cnt += 1;
                }
            },
        );
        if cnt > 0 {
            e.divb_mean /= cnt as f64;
        }
    }
    if let Some(g) = p.gravity.as_ref() {
        e.potential = g.e_pot;
    }
    e.total = e.kinetic + e.thermal + e.magnetic + e.potential;
    e
}
