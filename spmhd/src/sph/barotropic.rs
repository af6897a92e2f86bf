//! Phantom's barotropic equation of state `ieos = 8` with the warm-medium transition
//! (`eos_barotropic.f90`, spec `collapse.md` §2; the piecewise law after Bate, Bonnell & Bromm
//! 2003). P/ρ is a function of ρ alone:
//!
//! | range | P/ρ | γ in c_s = √(γ P/ρ) |
//! |---|---|---|
//! | ρ < ρ_T | K₂ | 1 |
//! | ρ_T ≤ ρ < ρ₀ | K₂ (ρ_T/ρ)^s, s = ln(K/K₂)/ln(ρ_T/ρ₀) | 1 |
//! | ρ₀ ≤ ρ < ρ₁ | K | 1 |
//! | ρ₁ ≤ ρ < ρ₂ | K (ρ/ρ₁)^{γ₁−1} | γ₁ |
//! | ρ₂ ≤ ρ < ρ₃ | f₂ (ρ/ρ₂)^{γ₂−1}, f₂ = K(ρ₂/ρ₁)^{γ₁−1} | γ₂ |
//! | ρ₃ ≤ ρ < ρ₄ | f₃ (ρ/ρ₃)^{γ₃−1}, f₃ = f₂(ρ₃/ρ₂)^{γ₂−1} | γ₃ |
//! | ρ ≥ ρ₄ | f₄ (ρ/ρ₄)^{γ₄−1}, f₄ = f₃(ρ₄/ρ₃)^{γ₃−1} | γ₄ |
//!
//! with ρ_T = (1 − d)ρ₀ (d = `drhocrit`), K = c_s² of the cold gas (`polyk`), K₂ = c_s² of the warm
//! medium (`polyk2`). The transition is dropped (a plain switch K₂ → K at ρ₀) if K or K₂ is zero or
//! d = 0, and the warm branch too (K everywhere below ρ₁) if K₂ = 0 (`:88-101`). P/ρ is continuous;
//! c_s jumps by √γ₁ at ρ₁ and √(γ_{i+1}/γ_i) at ρ₂, ρ₃, ρ₄.
//!
//! The barotropic specific energy u_b(ρ) = ∫ P/ρ² dρ (so that E_kin + E_mag + E_pot + Σ m u_b(ρ) is
//! conserved without dissipation, spec §6.2) is integrated piecewise analytically:
//! K ln ρ on isothermal pieces, (K₂/s)[1 − (ρ_T/ρ)^s] + const on the transition,
//! (P/ρ − f_i)/(γ_i − 1) + const on the polytropes, each constant making u_b continuous; the zero
//! is at the top of the lowest (isothermal) piece (ρ_T, or ρ₀/ρ₁ when the lower pieces are absent).
//!
//! Densities are given in g cm⁻³ ([`BarotropicParams`]) and converted to the EOS's units by the
//! unit density at construction, as Phantom does (`:73-77`): [`BarotropicEos::new`] with code-unit
//! K, K₂ and unit density gives a code-unit EOS; unit density 1 and K in (cm/s)² a cgs one;
//! [`BarotropicEos::in_units`] converts a cgs EOS to code units.
use crate::error::{invalid, Result};
use serde::{Deserialize, Serialize};

fn d_default() -> f64 {
    0.5
}
fn r0() -> f64 {
    1e-18
}
fn r1() -> f64 {
    1e-14
}
fn r2() -> f64 {
    1e-10
}
fn r3() -> f64 {
    1e-3
}
fn r4() -> f64 {
    1e-1
}
fn g1() -> f64 {
    1.4
}
fn g2() -> f64 {
    1.1
}
fn g3() -> f64 {
    5.0 / 3.0
}
fn g4() -> f64 {
    1.1
}

/// The `.in` options of Phantom's barotropic EOS with its defaults (`eos_barotropic.f90:31-41`).
/// The sphere-in-box sets `rho_crit0` = 4ρ_med (9.893e-19 g cm⁻³ as its run reads it back).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BarotropicParams {
    /// Transition width as a fraction of ρ_crit0 (`drhocrit`), 0 ≤ d < 1.
    #[serde(default = "d_default")]
    pub drhocrit: f64,
    /// ρ_crit0..ρ_crit4 [g cm⁻³] (`rhocrit0`..`rhocrit4`).
    #[serde(default = "r0")]
    pub rho_crit0: f64,
    #[serde(default = "r1")]
    pub rho_crit1: f64,
    #[serde(default = "r2")]
    pub rho_crit2: f64,
    #[serde(default = "r3")]
    pub rho_crit3: f64,
    #[serde(default = "r4")]
    pub rho_crit4: f64,
    /// Adiabatic indices above ρ_crit1..ρ_crit4 (`gamma1`..`gamma4`), ≥ 1.
    #[serde(default = "g1")]
    pub gamma1: f64,
    #[serde(default = "g2")]
    pub gamma2: f64,
    #[serde(default = "g3")]
    pub gamma3: f64,
    #[serde(default = "g4")]
    pub gamma4: f64,
}

impl Default for BarotropicParams {
    fn default() -> Self {
        Self {
            drhocrit: d_default(),
            rho_crit0: r0(),
            rho_crit1: r1(),
            rho_crit2: r2(),
            rho_crit3: r3(),
            rho_crit4: r4(),
            gamma1: g1(),
            gamma2: g2(),
            gamma3: g3(),
            gamma4: g4(),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Law {
    /// P/ρ = k.
    Isothermal { k: f64 },
    /// P/ρ = k2 (ρ_T/ρ)^s from lo = ρ_T.
    Transition { k2: f64, s: f64 },
    /// P/ρ = f (ρ/lo)^{γ−1}.
    Polytrope { f: f64, gamma: f64 },
}

/// One density range [lo, hi) with its law, the γ used for c_s and u_b(lo).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Piece {
    lo: f64,
    hi: f64,
    law: Law,
    gamma_cs: f64,
    u_lo: f64,
}

impl Piece {
    fn p_on_rho(&self, rho: f64) -> f64 {
        match self.law {
            Law::Isothermal { k } => k,
            Law::Transition { k2, s } => k2 * (self.lo / rho).powf(s),
            Law::Polytrope { f, gamma } => f * (rho / self.lo).powf(gamma - 1.0),
        }
    }
    /// ∫_lo^ρ P/ρ'² dρ' (for the lowest piece, lo = 0, measured from hi instead).
    fn du(&self, rho: f64) -> f64 {
        match self.law {
            Law::Isothermal { k } if self.lo == 0.0 => k * (rho / self.hi).ln(),
            Law::Isothermal { k } => k * (rho / self.lo).ln(),
            Law::Transition { k2, s: 0.0 } => k2 * (rho / self.lo).ln(),
            // (K₂/s)[1 − (ρ_T/ρ)^s]
            Law::Transition { k2, s } => -(k2 / s) * (-s * (rho / self.lo).ln()).exp_m1(),
            Law::Polytrope { f, gamma: 1.0 } => f * (rho / self.lo).ln(),
            // (P/ρ − f)/(γ − 1)
            Law::Polytrope { f, gamma } => {
                f * ((gamma - 1.0) * (rho / self.lo).ln()).exp_m1() / (gamma - 1.0)
            }
        }
    }
}

/// P/ρ, P, c_s and the γ of c_s at one density.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarotropicState {
    pub p_on_rho: f64,
    pub pressure: f64,
    pub sound_speed: f64,
    pub gamma: f64,
}

/// Phantom's `ieos = 8` in the units it was built in (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct BarotropicEos {
    params: BarotropicParams,
    polyk: f64,
    polyk2: f64,
    unit_density: f64,
    pieces: Vec<Piece>,
    /// ρ_T, ρ₀, ρ₁, ρ₂, ρ₃, ρ₄ in the EOS's units (after the no-transition rules).
    thresholds: [f64; 6],
    slope: f64,
}

impl BarotropicEos {
    /// From the options, K = `polyk` and K₂ = `polyk2` (squared sound speeds in the EOS's units)
    /// and the unit density [g cm⁻³] that converts the cgs thresholds (`init_eos_barotropic`).
    pub fn new(
        params: &BarotropicParams,
        polyk: f64,
        polyk2: f64,
        unit_density: f64,
    ) -> Result<Self> {
        let p = params;
        if !(unit_density > 0.0 && unit_density.is_finite()) {
            return Err(invalid("unit_density", unit_density, "must be > 0"));
        }
        for (k, v) in [("polyk", polyk), ("polyk2", polyk2)] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(invalid(k, v, "must be ≥ 0 and finite"));
            }
        }
        if !(0.0..1.0).contains(&p.drhocrit) {
            return Err(invalid("drhocrit", p.drhocrit, "must be in [0, 1)"));
        }
        if !(p.rho_crit0 >= 0.0 && p.rho_crit0.is_finite()) {
            return Err(invalid("rho_crit0", p.rho_crit0, "must be ≥ 0 g/cm^3"));
        }
        let cgs = [p.rho_crit1, p.rho_crit2, p.rho_crit3, p.rho_crit4];
        for (i, v) in cgs.iter().enumerate() {
            if !(*v > 0.0 && v.is_finite()) {
                return Err(invalid(
                    &format!("rho_crit{}", i + 1),
                    v,
                    "must be > 0 g/cm^3",
                ));
            }
        }
        let all = [
            p.rho_crit0,
            p.rho_crit1,
            p.rho_crit2,
            p.rho_crit3,
            p.rho_crit4,
        ];
        for i in 0..4 {
            if all[i] > all[i + 1] {
                return Err(invalid(
                    &format!("rho_crit{i}"),
                    all[i],
                    &format!("must not exceed rho_crit{} = {}", i + 1, all[i + 1]),
                ));
            }
        }
        let gammas = [p.gamma1, p.gamma2, p.gamma3, p.gamma4];
        for (i, g) in gammas.iter().enumerate() {
            if !(*g >= 1.0 && g.is_finite()) {
                return Err(invalid(&format!("gamma{}", i + 1), g, "must be ≥ 1"));
            }
        }
        let [rho1, rho2, rho3, rho4] = cgs.map(|v| v / unit_density);
        let mut rho0 = p.rho_crit0 / unit_density;
        let mut d = p.drhocrit;
        if polyk == 0.0 || polyk2 == 0.0 {
            d = 0.0;
        }
        if polyk2 == 0.0 {
            // No warm medium: K from ρ = 0 up (Phantom resets rhocrit0 = 0 with a warning).
            rho0 = 0.0;
        }
        let rho_t = (1.0 - d) * rho0;
        let slope = if d > 0.0 && rho_t > 0.0 {
            (polyk / polyk2).ln() / (rho_t / rho0).ln()
        } else {
            0.0
        };
        let f2 = polyk * (rho2 / rho1).powf(p.gamma1 - 1.0);
        let f3 = f2 * (rho3 / rho2).powf(p.gamma2 - 1.0);
        let f4 = f3 * (rho4 / rho3).powf(p.gamma3 - 1.0);
        let raw = [
            (0.0, rho_t, Law::Isothermal { k: polyk2 }, 1.0),
            (
                rho_t,
                rho0,
                Law::Transition {
                    k2: polyk2,
                    s: slope,
                },
                1.0,
            ),
            (rho0, rho1, Law::Isothermal { k: polyk }, 1.0),
            (
                rho1,
                rho2,
                Law::Polytrope {
                    f: polyk,
                    gamma: p.gamma1,
                },
                p.gamma1,
            ),
            (
                rho2,
                rho3,
                Law::Polytrope {
                    f: f2,
                    gamma: p.gamma2,
                },
                p.gamma2,
            ),
            (
                rho3,
                rho4,
                Law::Polytrope {
                    f: f3,
                    gamma: p.gamma3,
                },
                p.gamma3,
            ),
            (
                rho4,
                f64::INFINITY,
                Law::Polytrope {
                    f: f4,
                    gamma: p.gamma4,
                },
                p.gamma4,
            ),
        ];
        let mut pieces: Vec<Piece> = Vec::new();
        for (lo, hi, law, gamma_cs) in raw {
            if hi <= lo {
                continue;
            }
            let u_lo = match pieces.last() {
                None => f64::NEG_INFINITY,
                Some(prev) if prev.lo == 0.0 => prev.du(prev.hi),
                Some(prev) => prev.u_lo + prev.du(prev.hi),
            };
            pieces.push(Piece {
                lo,
                hi,
                law,
                gamma_cs,
                u_lo,
            });
        }
        Ok(Self {
            params: p.clone(),
            polyk,
            polyk2,
            unit_density,
            pieces,
            thresholds: [rho_t, rho0, rho1, rho2, rho3, rho4],
            slope,
        })
    }

    /// A cgs EOS: K and K₂ in (cm s⁻¹)², densities in g cm⁻³.
    pub fn cgs(params: &BarotropicParams, polyk_cgs: f64, polyk2_cgs: f64) -> Result<Self> {
        Self::new(params, polyk_cgs, polyk2_cgs, 1.0)
    }

    /// The same EOS in code units of density `unit_density` [g cm⁻³] and velocity
    /// `unit_velocity` [cm s⁻¹] (K/u_v², ρ_i/u_ρ), from an EOS built in cgs.
    pub fn in_units(&self, unit_density: f64, unit_velocity: f64) -> Result<Self> {
        if !(unit_velocity > 0.0 && unit_velocity.is_finite()) {
            return Err(invalid("unit_velocity", unit_velocity, "must be > 0"));
        }
        let v2 = unit_velocity * unit_velocity;
        let k = self.polyk / v2;
        let k2 = self.polyk2 / v2;
        Self::new(&self.params, k, k2, self.unit_density * unit_density)
    }

    /// ρ_T, ρ₀, ρ₁, ρ₂, ρ₃, ρ₄ in this EOS's units.
    pub fn thresholds(&self) -> [f64; 6] {
        self.thresholds
    }
    /// The transition slope s = ln(K/K₂)/ln(ρ_T/ρ₀) (0 without transition).
    pub fn slope(&self) -> f64 {
        self.slope
    }
    pub fn polyk(&self) -> f64 {
        self.polyk
    }
    pub fn polyk2(&self) -> f64 {
        self.polyk2
    }

    fn piece(&self, rho: f64) -> Result<&Piece> {
        if !(rho > 0.0 && rho.is_finite()) {
            return Err(invalid(
                "rho",
                rho,
                "barotropic EOS needs a density > 0 and finite",
            ));
        }
        // Lower bounds inclusive (Phantom's `rho < rhocrit_i` chain).
        Ok(self
            .pieces
            .iter()
            .find(|p| rho < p.hi)
            .unwrap_or_else(|| self.pieces.last().expect("the top piece is never empty")))
    }

    /// P/ρ, P, c_s = √(γ P/ρ) and γ at density ρ (`get_eos_barotropic`).
    pub fn state(&self, rho: f64) -> Result<BarotropicState> {
        let pc = self.piece(rho)?;
        let p_on_rho = pc.p_on_rho(rho);
        Ok(BarotropicState {
            p_on_rho,
            pressure: p_on_rho * rho,
            sound_speed: (pc.gamma_cs * p_on_rho).sqrt(),
            gamma: pc.gamma_cs,
        })
    }
    pub fn pressure(&self, rho: f64) -> Result<f64> {
        Ok(self.state(rho)?.pressure)
    }
    pub fn sound_speed(&self, rho: f64) -> Result<f64> {
        Ok(self.state(rho)?.sound_speed)
    }

    /// Barotropic specific energy u_b(ρ) = ∫ P/ρ² dρ, continuous, zero at the top of the lowest
    /// isothermal piece (module docs); only differences are physical.
    pub fn u_b(&self, rho: f64) -> Result<f64> {
        let pc = self.piece(rho)?;
        Ok(if pc.lo == 0.0 {
            pc.du(rho)
        } else {
            pc.u_lo + pc.du(rho)
        })
    }
}

/// Σ m u_b(ρ), the barotropic term of E_cons = E_kin + E_mag + E_pot + Σ m u_b(ρ) (spec §6.2);
/// errors name the first particle with a bad density.
pub fn barotropic_energy(eos: &BarotropicEos, mass: &[f64], rho: &[f64]) -> Result<f64> {
    if mass.len() != rho.len() {
        return Err(invalid(
            "rho",
            format!("{} values", rho.len()),
            &format!("needs one per particle ({} masses)", mass.len()),
        ));
    }
    let mut e = 0.0;
    for (i, (m, r)) in mass.iter().zip(rho).enumerate() {
        e += m * eos.u_b(*r).map_err(|_| crate::SpmhdError::BadParticle {
            index: i,
            what: "density",
            value: *r,
        })?;
    }
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setups::sphere_in_box::{CodeUnits, SOLAR_MASS_G};

    /// The anchor's EOS in code units: K, K₂ of the default sphere-in-box, ρ_crit0 = 9.893e-19.
    fn anchor() -> BarotropicEos {
        let u = CodeUnits::new(1e16, SOLAR_MASS_G).unwrap();
        let cs = 21_888.0 / u.velocity();
        let k = cs * cs;
        let params = BarotropicParams {
            rho_crit0: 9.893e-19,
            ..Default::default()
        };
        BarotropicEos::new(&params, k, 30.0 * k, u.density()).unwrap()
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn thresholds_and_slope_as_in_spec() {
        let e = anchor();
        let [rt, r0, r1, r2, _, _] = e.thresholds();
        // Spec §2 quotes 5 digits (s: 6): 1e-4 (2e-6) relative.
        for (name, got, want, tol) in [
            ("rho_T", rt, 2.4868e-4, 1e-4),
            ("rho_0", r0, 4.9736e-4, 1e-4),
            ("rho_1", r1, 5.0274, 1e-4),
            ("rho_2", r2, 5.0274e4, 1e-4),
            ("s", e.slope(), 4.90689, 2e-6),
        ] {
            println!(
                "{name} = {got:.6e} (spec {want:e}, rel {:.1e})",
                rel(got, want)
            );
            assert!(rel(got, want) < tol, "{name}");
        }
        // K₂ (ρ_T/ρ₀)^s = K to round-off.
        let k = e.polyk2() * 0.5f64.powf(e.slope());
        println!("K2 (1/2)^s / K − 1 = {:.1e}", k / e.polyk() - 1.0);
        assert!(rel(k, e.polyk()) < 1e-14);
        // The medium (ρ_med = 1.2434e-4) sits below ρ_T, the sphere (3.73e-3) above ρ₀.
        assert!(1.2434e-4 < rt && 3.73e-3 > r0);
        // Branch values: K₂ below ρ_T, K between ρ₀ and ρ₁.
        assert_eq!(e.state(1e-4).unwrap().p_on_rho, e.polyk2());
        assert_eq!(e.state(1.0).unwrap().p_on_rho, e.polyk());
    }

    /// The (left limit, right value) of P/ρ and c_s at a threshold; the left limit by evaluating
    /// just below it (ρ(1 − 1e-13)): with |d ln(P/ρ)/d ln ρ| ≤ s ≈ 4.9 that shifts P/ρ by ≤ 5e-13.
    fn across(e: &BarotropicEos, rho: f64) -> (BarotropicState, BarotropicState) {
        (e.state(rho * (1.0 - 1e-13)).unwrap(), e.state(rho).unwrap())
    }

    #[test]
    fn pressure_continuous_and_sound_speed_jumps() {
        let e = anchor();
        let p = BarotropicParams::default();
        let jumps = [
            1.0,
            1.0,
            p.gamma1,
            p.gamma2 / p.gamma1,
            p.gamma3 / p.gamma2,
            p.gamma4 / p.gamma3,
        ];
        for (i, (rho, jump)) in e.thresholds().into_iter().zip(jumps).enumerate() {
            let (l, r) = across(&e, rho);
            let dp = rel(l.pressure, r.pressure);
            let cs = r.sound_speed / l.sound_speed;
            println!(
                "threshold {i} ρ = {rho:.5e}: P rel jump {dp:.1e}, c_s ratio {cs:.12} (want √{jump:.6})"
            );
            assert!(dp < 1e-11, "P jumps at threshold {i}");
            assert!((cs - jump.sqrt()).abs() < 1e-11, "c_s at threshold {i}");
        }
        // In the transition P ∝ ρ^{1−s} falls by 15 from ρ_T to ρ₀ (2 × 1/30).
        let [rt, r0, ..] = e.thresholds();
        let fall = e.pressure(rt).unwrap() / e.pressure(r0).unwrap();
        println!("P(ρ_T)/P(ρ_0) = {fall:.12}");
        assert!(rel(fall, 15.0) < 1e-13);
    }

    /// ∫_a^b P/ρ² dρ = ∫ (P/ρ) d ln ρ by composite Simpson in ln ρ with n panels; the pieces'
    /// breaks are not given to it.
    fn simpson(e: &BarotropicEos, a: f64, b: f64, n: usize) -> f64 {
        let (la, lb) = (a.ln(), b.ln());
        let h = (lb - la) / n as f64;
        let f = |x: f64| e.state(x.exp()).unwrap().p_on_rho;
        let mut s = f(la) + f(lb);
        for i in 1..n {
            s += f(la + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * h / 3.0
    }

    #[test]
    fn u_b_matches_quadrature_across_every_piece() {
        let e = anchor();
        let [rt, r0, r1, r2, r3, r4] = e.thresholds();
        // Intervals inside single pieces and spanning breaks, up to past ρ₄.
        let pairs = [
            (1e-6, 0.9 * rt),
            (1.01 * rt, 0.99 * r0),
            (1e-6, 1e-2),
            (1e-3, 10.0 * r1),
            (2.0 * r1, 0.5 * r2),
            (1e-5, 10.0 * r3),
            (0.1 * r3, 100.0 * r4),
            (1e-7, 1e3 * r4),
        ];
        // Simpson's error: h⁴ within smooth pieces; at a kink of P/ρ (in ln ρ) the panel
        // straddling it errs by ~ h² |Δ slope| |P/ρ|, slope jump ≤ s: with n = 20 000 panels over
        // ≤ 40 in ln ρ, h ≤ 2e-3, ≤ 6 kinks → ≤ 6·4e-6·4.9·max(P/ρ) ~ 1e-4 max(P/ρ) absolute.
        for (a, b) in pairs {
            let exact = e.u_b(b).unwrap() - e.u_b(a).unwrap();
            let num = simpson(&e, a, b, 20_000);
            let scale = e
                .state(a)
                .unwrap()
                .p_on_rho
                .max(e.state(b).unwrap().p_on_rho);
            let bound = 1e-4 * scale.max(e.polyk2());
            println!(
                "u_b({b:.3e}) − u_b({a:.3e}) = {exact:.12e}, Simpson {num:.12e}, diff {:.1e} (bound {bound:.1e})",
                (exact - num).abs()
            );
            assert!((exact - num).abs() < bound);
        }
        // Within one smooth piece Simpson converges as h⁴: 1e-10 relative.
        for (a, b) in [
            (1.01 * rt, 0.99 * r0),
            (2.0 * r1, 0.5 * r2),
            (1.1 * r3, 0.9 * r4),
        ] {
            let exact = e.u_b(b).unwrap() - e.u_b(a).unwrap();
            let num = simpson(&e, a, b, 2_000);
            println!("smooth piece {a:.3e}..{b:.3e}: rel {:.1e}", rel(num, exact));
            assert!(rel(num, exact) < 1e-10);
        }
        // Continuity of u_b itself at every break, and the spec's u_b(ρ₀) − u_b(ρ_T) = (K₂ − K)/s.
        // Stepping 1e-13 ρ below a break moves u_b by 1e-13 P/ρ; round-off adds ~ ε|u_b|.
        for rho in e.thresholds() {
            let (l, r) = (e.u_b(rho * (1.0 - 1e-13)).unwrap(), e.u_b(rho).unwrap());
            let bound = 1e-12 * (r.abs() + e.state(rho).unwrap().p_on_rho);
            assert!((l - r).abs() < bound, "u_b jumps at {rho}: {l} vs {r}");
        }
        let du = e.u_b(r0).unwrap() - e.u_b(rt).unwrap();
        let want = (e.polyk2() - e.polyk()) / e.slope();
        println!("u_b(ρ0) − u_b(ρT) = {du:.12e}, (K2 − K)/s = {want:.12e}");
        assert!(rel(du, want) < 1e-13);
    }

    #[test]
    fn transition_dropped_as_phantom_does() {
        let u = CodeUnits::new(1e16, SOLAR_MASS_G).unwrap();
        let p = BarotropicParams::default();
        // d = 0: K₂ jumps to K at ρ₀.
        let e = BarotropicEos::new(
            &BarotropicParams {
                drhocrit: 0.0,
                ..p.clone()
            },
            0.04,
            1.2,
            u.density(),
        )
        .unwrap();
        let r0 = e.thresholds()[1];
        assert_eq!(e.thresholds()[0], r0);
        assert_eq!(e.state(r0 * 0.999).unwrap().p_on_rho, 1.2);
        assert_eq!(e.state(r0).unwrap().p_on_rho, 0.04);
        // u_b still continuous across the switch (P/ρ jumps, ∫ P/ρ² does not).
        let (l, r) = (e.u_b(r0 * (1.0 - 1e-13)).unwrap(), e.u_b(r0).unwrap());
        assert!((l - r).abs() < 1e-11);
        // K₂ = 0: no warm medium, K from ρ → 0.
        let e = BarotropicEos::new(&p, 0.04, 0.0, u.density()).unwrap();
        assert_eq!(e.state(1e-12).unwrap().p_on_rho, 0.04);
        assert_eq!(e.thresholds()[0], 0.0);
        assert!(e.u_b(1e-12).unwrap().is_finite());
    }

    #[test]
    fn cgs_and_code_units_agree() {
        let u = CodeUnits::new(1e16, SOLAR_MASS_G).unwrap();
        let p = BarotropicParams {
            rho_crit0: 9.893e-19,
            ..Default::default()
        };
        let cs = 21_888.0f64;
        let cgs = BarotropicEos::cgs(&p, cs * cs, 30.0 * cs * cs).unwrap();
        let code = cgs.in_units(u.density(), u.velocity()).unwrap();
        let direct = anchor();
        let up = u.density() * u.velocity().powi(2);
        for rho_cgs in [1e-20, 6e-19, 9e-19, 1e-17, 3e-14, 1e-11, 1e-5, 1.0] {
            let pc = cgs.pressure(rho_cgs).unwrap();
            let pk = code.pressure(rho_cgs / u.density()).unwrap() * up;
            let pd = direct.pressure(rho_cgs / u.density()).unwrap() * up;
            let cc = cgs.sound_speed(rho_cgs).unwrap();
            let ck = code.sound_speed(rho_cgs / u.density()).unwrap() * u.velocity();
            assert!(rel(pk, pc) < 1e-12 && rel(pd, pc) < 1e-12, "P at {rho_cgs}");
            assert!(rel(ck, cc) < 1e-12, "c_s at {rho_cgs}");
            // u_b is specific energy: differences scale with u_v².
            let du_c = cgs.u_b(rho_cgs).unwrap() - cgs.u_b(1e-20).unwrap();
            let du_k = (code.u_b(rho_cgs / u.density()).unwrap()
                - code.u_b(1e-20 / u.density()).unwrap())
                * u.velocity().powi(2);
            assert!((du_c - du_k).abs() <= 1e-11 * du_c.abs().max(cs * cs));
        }
        // At 1e-11 g/cm³ (the runs' end) the gas is on the γ₁ = 1.4 piece: c_s = √1.4 K^{1/2}
        // (ρ/ρ₁)^{0.2} with K^{1/2} = 21 888 cm/s.
        let want = (1.4f64).sqrt() * cs * (1e-11f64 / 1e-14).powf(0.2);
        println!(
            "c_s(1e-11 g/cc) = {:.6} cm/s",
            cgs.sound_speed(1e-11).unwrap()
        );
        assert!(rel(cgs.sound_speed(1e-11).unwrap(), want) < 1e-13);
    }

    #[test]
    fn barotropic_energy_of_a_compression() {
        // Compressing mass m from ρ_a to ρ_b isentropically does work m ∫ P/ρ² dρ: with all
        // particles in one isothermal piece that is m K ln(ρ_b/ρ_a) exactly.
        let e = anchor();
        let m = vec![0.5; 4];
        let (a, b) = (vec![1e-2; 4], vec![3e-2; 4]);
        let de = barotropic_energy(&e, &m, &b).unwrap() - barotropic_energy(&e, &m, &a).unwrap();
        let want = 2.0 * e.polyk() * 3f64.ln();
        println!("ΔΣ m u_b = {de:.15e}, 2 K ln 3 = {want:.15e}");
        assert!(rel(de, want) < 1e-14);
        let err = barotropic_energy(&e, &m, &[1.0, 1.0, -1.0, 1.0]).unwrap_err();
        assert!(err.to_string().contains("particle 2"), "{err}");
        assert!(barotropic_energy(&e, &m, &[1.0]).is_err());
    }

    #[test]
    fn bad_inputs_are_named() {
        let e = anchor();
        for rho in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let msg = e.state(rho).unwrap_err().to_string();
            assert!(msg.contains("rho"), "{msg}");
            assert!(e.u_b(rho).is_err());
        }
        let bad = BarotropicParams {
            rho_crit2: 1e-15,
            ..Default::default()
        };
        let msg = BarotropicEos::new(&bad, 1.0, 30.0, 1.0)
            .unwrap_err()
            .to_string();
        println!("{msg}");
        assert!(msg.contains("rho_crit1"));
        let bad = BarotropicParams {
            gamma3: 0.9,
            ..Default::default()
        };
        assert!(BarotropicEos::new(&bad, 1.0, 30.0, 1.0).is_err());
        assert!(BarotropicEos::new(&BarotropicParams::default(), -1.0, 30.0, 1.0).is_err());
        let p: BarotropicParams = toml::from_str("rho_crit0 = 9.893e-19").unwrap();
        assert_eq!(p.gamma1, 1.4);
        assert!(toml::from_str::<BarotropicParams>("rhocrit0 = 1").is_err());
    }
}
