//! Canonical particle sets for the gravity tests and `nimhd bench gravity` (one definition for both).
use crate::vec3::{self, Vec3};
use std::f64::consts::PI;

/// Deterministic uniform numbers in [0, 1) (splitmix64).
pub fn uniform(seed: &mut u64) -> f64 {
    *seed = seed.wrapping_add(0x9E3779B97F4A7C15);
    let mut z = *seed;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// A sphere of radius 1 and mass 1 of `n` equal-mass random particles: uniform density, or
/// ρ = 1/(4π r²) (`condensed`, M(r) = r). h = 1.2 (m/ρ(r))^{1/3} from the analytic density (the
/// cubic kernel's h_fact; r floored at 1e-3 for h), i.e. ≈ 58 neighbours within 2h on average.
pub fn sphere(n: usize, condensed: bool, seed: u64) -> (Vec<Vec3>, Vec<f64>, Vec<f64>) {
    let mut s = seed;
    let m = 1.0 / n as f64;
    let mut x = Vec::with_capacity(n);
    let mut h = Vec::with_capacity(n);
    while x.len() < n {
        if condensed {
            let r = uniform(&mut s);
            let ct = 2.0 * uniform(&mut s) - 1.0;
            let st = (1.0 - ct * ct).sqrt();
            let ph = 2.0 * PI * uniform(&mut s);
            x.push([r * st * ph.cos(), r * st * ph.sin(), r * ct]);
            let rr = r.max(1e-3);
            let rho = 1.0 / (4.0 * PI * rr * rr);
            h.push(1.2 * (m / rho).cbrt());
        } else {
            let p = [
                2.0 * uniform(&mut s) - 1.0,
                2.0 * uniform(&mut s) - 1.0,
                2.0 * uniform(&mut s) - 1.0,
            ];
            if vec3::norm2(p) < 1.0 {
                x.push(p);
                h.push(1.2 * (m / (3.0 / (4.0 * PI))).cbrt());
            }
        }
    }
    (x, vec![m; n], h)
}

/// Relative force errors |a − a_ref|/|a_ref| over the pairs of vectors: (rms, 99th percentile, max).
pub fn relative_errors(a: &[Vec3], aref: &[Vec3]) -> (f64, f64, f64) {
    let mut e: Vec<f64> = a
        .iter()
        .zip(aref)
        .map(|(a, b)| (vec3::norm2(vec3::sub(*a, *b)) / vec3::norm2(*b)).sqrt())
        .collect();
    if e.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
    e.sort_by(|a, b| a.total_cmp(b));
    let p99 = e[((e.len() as f64 * 0.99) as usize).min(e.len() - 1)];
    (rms, p99, *e.last().unwrap())
}
