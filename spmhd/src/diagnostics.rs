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

pub fn energies(p: &Particles) -> Energies {
    let mut e = Energies::default();
    for i in 0..p.len() {
        e.kinetic += 0.5 * p.m[i] * norm2(p.v[i]);
    }
    if let Some(t) = p.thermal.as_ref() {
        e.thermal = p.m.iter().zip(&t.u).map(|(m, u)| m * u).sum();
    }
    if let Some(m) = p.mhd.as_ref() {
        // Particles whose |B| is below 1e-6 of the largest are left out of h|∇·B|/|B|: where the
        // field vanishes (outside a current loop) round-off B makes the ratio meaningless.
        let bmax2 = m.b.iter().map(|b| norm2(*b)).fold(0.0, f64::max);
        let floor2 = 1e-12 * bmax2;
        let mut cnt = 0usize;
        for i in 0..p.len() {
            let rho = p.rho[i];
            let b2 = norm2(m.b[i]);
            e.magnetic += 0.5 * p.m[i] * b2 / rho;
            if b2 > floor2 && b2 > 0.0 {
                let d = p.h[i] * m.divb[i].abs() / b2.sqrt();
                e.divb_mean += d;
                e.divb_max = e.divb_max.max(d);
                cnt += 1;
            }
        }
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
