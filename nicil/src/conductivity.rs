//! Momentum-transfer rates, Hall parameters and the Ohmic, Hall and Pedersen conductivities (spec §7).
use crate::constants::{ion, C_LIGHT, EPS, ION_MASS, K_B, ME_MP, M_P, PI, Q_E};

/// The parts of the conductivity calculation that do not depend on (ρ, T, B).
#[derive(Clone, Debug)]
pub struct CollisionModel {
    /// Langevin rate 2.81e-9 √(α_H2/μ) [cm³ s⁻¹] for ions without a fitted rate (H2 the only partner).
    langevin: [f64; ion::COUNT],
    /// 1/(μ_k ⟨σv⟩_k) of each ion with a Langevin rate (0 where the rate is fitted, filled per call).
    inv_mu_rate: [f64; ion::COUNT],
    /// Grain mass in m_p for each bin.
    grain_mu: Vec<f64>,
    /// 1/(μ_j δ_gn √(128π k_B/(9 m_p)) a_j²): the grain's 1/(μ⟨σv⟩) times √(T/μ_n).
    grain_inv_mu_rate: Vec<f64>,
}

/// 1/(μ ⟨σv⟩), or 0 where the rate vanishes: NICIL sets β = 0 there (HCO⁺ above ≈ 1e4 K), and the
/// carrier adds nothing to σ_O or σ_P but still counts in σ_H.
fn inv_mu_rate(mu: f64, rate: f64) -> f64 {
    if rate > 0.0 {
        1.0 / (mu * rate)
    } else {
        0.0
    }
}

/// Most carriers whose per-carrier arrays live on the stack: the electrons, 13 ions and 2na grain
/// states for na ≤ 17 (MRN's na = 10 has 34); more go to the heap. One grain size (16) has its own size.
const STACK_CARRIERS: usize = 48;

/// σ_O, σ_H, σ_P [s⁻¹] and the ambipolar combination S = σ_Oσ_P − σ_P² − σ_H² [s⁻²].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Conductivities {
    /// Ohmic conductivity σ_O [s⁻¹].
    pub sigma_o: f64,
    /// Hall conductivity σ_H [s⁻¹].
    pub sigma_h: f64,
    /// Pedersen conductivity σ_P [s⁻¹].
    pub sigma_p: f64,
    /// S/(σ_O (σ_P² + σ_H²)) · σ_O … kept as the two stable factors η_AD is built from, see [`Conductivities::ambi_ratio`].
    ambi_ratio: f64,
    /// σ_H was below the rounding of its positive and negative parts and was set to 0.
    pub sigma_h_zeroed: bool,
    /// Condition number of the σ_H sum that was used; σ_H is good to about ε κ.
    pub kappa_hall: f64,
    /// (S₊ + |S₋|)/|S₊ + S₋| of NICIL's own form Σ s n/(1+β²): NICIL's σ_H is good only to about ε κ.
    pub kappa_hall_nicil: f64,
}

impl Conductivities {
    /// S/(σ_O (σ_P² + σ_H²)) \[s\], so that η_AD = (c²/4π)·ambi_ratio.
    pub fn ambi_ratio(&self) -> f64 {
        self.ambi_ratio
    }
}

/// Pinto & Galli (2008) fits with x = log10 T [V2:1361-1364]: (H3⁺, HCO⁺, H⁺, e) [cm³ s⁻¹].
pub fn fitted_rates(t: f64) -> (f64, f64, f64, f64) {
    let x = t.log10();
    let st = t.sqrt();
    let h3 = 1e-9 * (2.693 - 1.238 * x + 0.664 * x * x - 0.089 * x * x * x);
    let hco = (1e-9 * st * (1.476 - 1.409 * x + 0.555 * x * x - 0.0775 * x * x * x)).max(0.0);
    let hp = 1e-9 * (1.003 + 0.050 * x + 0.136 * x * x - 0.014 * x * x * x);
    let e = 1e-9 * st * (0.535 + 0.203 * x - 0.163 * x * x + 0.050 * x * x * x);
    (h3, hco, hp, e)
}

impl CollisionModel {
    /// `pn_h2` is the H2 polarisability \[Å³\], `delta_gn` the grain drag enhancement; grains as (radius, mass \[g\]).
    pub fn new(pn_h2: f64, delta_gn: f64, grains: &[(f64, f64)]) -> CollisionModel {
        const M_H2: f64 = crate::constants::NEUTRAL_MASS[crate::constants::neutral::H2];
        let langevin = ION_MASS.map(|m| {
            let mu = m * M_H2 / (m + M_H2);
            2.81e-9 * (pn_h2 / mu).sqrt()
        });
        let pref = delta_gn * (128.0 * PI * K_B / (9.0 * M_P)).sqrt();
        let grain_rate: Vec<f64> = grains.iter().map(|(a, _)| pref * a * a).collect();
        let grain_mu: Vec<f64> = grains.iter().map(|(_, m)| m / M_P).collect();
        CollisionModel {
            inv_mu_rate: std::array::from_fn(|k| match k {
                ion::H3P | ion::HCOP | ion::HP => 0.0,
                _ => inv_mu_rate(ION_MASS[k], langevin[k]),
            }),
            langevin,
            grain_inv_mu_rate: grain_mu
                .iter()
                .zip(&grain_rate)
                .map(|(&m, &r)| inv_mu_rate(m, r))
                .collect(),
            grain_mu,
        }
    }

    /// The Langevin rate used for ion k [cm³ s⁻¹].
    pub fn langevin(&self, k: usize) -> f64 {
        self.langevin[k]
    }

    /// Conductivities from the charged populations. `ions` are the 13 ion densities, `grains` the
    /// (n_G+, n_G−) of each bin, ρ_n the neutral mass density and μ_n the neutral mean mass \[m_p\].
    /// B = 0 gives the B → 0 limit: σ_P = σ_O, σ_H = 0 and S = 0.
    ///
    /// ν_jn = ρ_n⟨σv⟩_j/(m_p(μ_n+μ_j)), β_j = e B/(m_j c ν_jn) and σ_j = n_j e²/(m_j ν_jn), so that
    /// σ_O = Σσ_j, σ_P = Σσ_j/(1+β_j²), σ_H = (ec/B)Σ s_j n_j/(1+β_j²) (Wurster 2016, eqs. 17–19 and 22–24).
    /// `need_hall`/`need_ambi` false skip σ_H and S.
    #[allow(clippy::too_many_arguments)]
    pub fn conductivities(
        &self,
        n_e: f64,
        ions: &[f64; ion::COUNT],
        grains: impl Iterator<Item = (f64, f64)>,
        rho_n: f64,
        mu_n: f64,
        t: f64,
        b: f64,
        need_hall: bool,
        need_ambi: bool,
    ) -> Conductivities {
        // At most one (n_G+, n_G−) pair per bin of the model.
        let bins = grains
            .size_hint()
            .1
            .map_or(self.grain_mu.len(), |h| h.min(self.grain_mu.len()));
        let most = 1 + ion::COUNT + 2 * bins;
        // Scratch arrays sized for one grain size, for up to 17 bins, or on the heap.
        let args = (n_e, ions, rho_n, mu_n, t, b, need_hall, need_ambi);
        if most <= 16 {
            self.conductivities_n::<16>(args, grains, bins)
        } else if most <= STACK_CARRIERS {
            self.conductivities_n::<STACK_CARRIERS>(args, grains, bins)
        } else {
            self.conductivities_n::<0>(args, grains, bins)
        }
    }

    /// [`CollisionModel::conductivities`] with five scratch arrays of N carriers on the stack (N = 0:
    /// on the heap).
    #[allow(clippy::type_complexity)]
    #[inline(always)]
    fn conductivities_n<const N: usize>(
        &self,
        (n_e, ions, rho_n, mu_n, t, b, need_hall, need_ambi): (
            f64,
            &[f64; ion::COUNT],
            f64,
            f64,
            f64,
            f64,
            bool,
            bool,
        ),
        grains: impl Iterator<Item = (f64, f64)>,
        bins: usize,
    ) -> Conductivities {
        // Carriers in a fixed order (electrons, the 13 ions, then G⁺_j, G⁻_j per bin) as parallel
        // arrays: n, the charge sign s, and a = 1/(μ⟨σv⟩) [m_p⁻¹ cm⁻³ s], so that with
        // ν = ρ_n⟨σv⟩/(m_p(μ_n + μ)), 1/(mν) = (μ_n + μ) a/ρ_n.
        let (h3, hco, hp, e_rate) = fitted_rates(t);
        let most = 1 + ion::COUNT + 2 * bins;
        let mut stack = [[0.0f64; N]; 5];
        let mut heap: Vec<f64> = Vec::new();
        let [n, sign, a, ps, w] = if N > 0 {
            let [n, s, a, p, w] = &mut stack;
            [&mut n[..], &mut s[..], &mut a[..], &mut p[..], &mut w[..]]
        } else {
            heap.resize(5 * most, 0.0);
            let (n, rest) = heap.split_at_mut(most);
            let (s, rest) = rest.split_at_mut(most);
            let (a, rest) = rest.split_at_mut(most);
            let (p, w) = rest.split_at_mut(most);
            [n, s, a, p, w]
        };
        // A carrier of zero (or negative, or NaN) density is no carrier, as in NICIL's sums.
        n[0] = n_e.max(0.0);
        sign[0] = -1.0;
        a[0] = (mu_n + ME_MP) * inv_mu_rate(ME_MP, e_rate);
        // 1/(μ⟨σv⟩): the Langevin ions' precomputed, the three fitted ones per call.
        let mut rates = self.inv_mu_rate;
        rates[ion::H3P] = inv_mu_rate(ION_MASS[ion::H3P], h3);
        rates[ion::HCOP] = inv_mu_rate(ION_MASS[ion::HCOP], hco);
        rates[ion::HP] = inv_mu_rate(ION_MASS[ion::HP], hp);
        for (k, &r) in rates.iter().enumerate() {
            n[1 + k] = ions[k].max(0.0);
            sign[1 + k] = 1.0;
            a[1 + k] = (mu_n + ION_MASS[k]) * r;
        }
        // Grains: ⟨σv⟩_j = grain_rate_j √(T/μ_n), so 1/(μ⟨σv⟩) = grain_inv_mu_rate_j √(μ_n/T).
        let sqrt_mu_t = (mu_n / t).sqrt();
        let mut count = 1 + ion::COUNT;
        for (j, (gp, gm)) in grains.enumerate().take(bins) {
            let r = (mu_n + self.grain_mu[j]) * self.grain_inv_mu_rate[j] * sqrt_mu_t;
            n[count] = gp.max(0.0);
            n[count + 1] = gm.max(0.0);
            sign[count] = 1.0;
            sign[count + 1] = -1.0;
            a[count] = r;
            a[count + 1] = r;
            count += 2;
        }
        let inv_rho = if rho_n > 0.0 { 1.0 / rho_n } else { 0.0 };
        self.sums(
            &n[..count],
            &sign[..count],
            &mut a[..count],
            &mut ps[..count],
            &mut w[..count],
            inv_rho,
            b,
            need_hall,
            need_ambi,
        )
    }

    /// The conductivity sums of [`CollisionModel::conductivities`] over carriers in its order (e⁻, the
    /// 13 ions, then (G⁺_j, G⁻_j) per bin), given as n, sign and
    /// (μ_n + μ) a (overwritten by 1/(mν) = (μ_n + μ) a/ρ_n).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn sums(
        &self,
        n: &[f64],
        sign: &[f64],
        t_inv: &mut [f64],
        ps: &mut [f64],
        w: &mut [f64],
        inv_rho: f64,
        b: f64,
        need_hall: bool,
        need_ambi: bool,
    ) -> Conductivities {
        let q2 = Q_E * Q_E;
        for v in t_inv.iter_mut() {
            *v *= inv_rho;
        }
        // σ_j = n_j e²/(m_j ν_j), in `ps` (later P_j = σ_j w_j).
        for ((s, n), t) in ps.iter_mut().zip(n).zip(&*t_inv) {
            *s = n * q2 * t;
        }
        let sigma_o: f64 = ps.iter().sum();
        let mut out = Conductivities {
            sigma_o,
            ..Default::default()
        };
        if b == 0.0 {
            out.sigma_p = sigma_o;
            return out;
        }
        // β_j = e B/(m_j c ν_j), w_j = 1/(1 + β_j²): t_inv becomes β and a second array w, in loops
        // without a reduction (they vectorise); the sums follow in the carriers' order.
        let eb_c = Q_E * b / C_LIGHT;
        let beta = t_inv;
        for ((bj, wj), pj) in beta.iter_mut().zip(w.iter_mut()).zip(ps.iter_mut()) {
            *bj *= eb_c;
            *wj = 1.0 / (1.0 + *bj * *bj);
            *pj *= *wj;
        }
        let (beta, w, ps) = (&*beta, &*w, &*ps);
        // P_j = σ_j w_j.
        out.sigma_p = ps.iter().sum();
        if need_hall || need_ambi {
            // σ_H = (ec/B) Σ s_j n_j w_j with w_j = 1/(1+β_j²). Under charge neutrality (Σ s_j n_j = 0) the same
            // value is −(ec/B) Σ s_j n_j (1 − w_j). NICIL uses the first form only; where all β ≪ 1 its positive
            // and negative parts cancel to κ_H ~ 1e12 and the result is rounding noise. Each form is evaluated
            // with its condition number and the better conditioned one is used.
            // Positive and negative parts, each summed in the carriers' order; the carriers' signs
            // are fixed by their order (e⁻; the ions; then G⁺_j, G⁻_j), so no per-carrier branch.
            let (mut pos_a, mut neg_a, mut pos_b, mut neg_b) = (0.0, 0.0, 0.0, 0.0);
            let part = |j: usize| (n[j] * w[j], n[j] * (beta[j] * beta[j] * w[j]));
            let (v, u) = part(0);
            neg_a += v;
            neg_b += u;
            for j in 1..(1 + ion::COUNT).min(n.len()) {
                let (v, u) = part(j);
                pos_a += v;
                pos_b += u;
            }
            for j in (1 + ion::COUNT..n.len()).step_by(2) {
                let (v, u) = part(j);
                pos_a += v;
                pos_b += u;
                let (v, u) = part(j + 1);
                neg_a += v;
                neg_b += u;
            }
            let kappa = |p: f64, n: f64| {
                if p != n {
                    (p + n) / (p - n).abs()
                } else {
                    f64::INFINITY
                }
            };
            let (ka, kb) = (kappa(pos_a, neg_a), kappa(pos_b, neg_b));
            let (net, pos, neg, k) = if ka <= kb {
                (pos_a - neg_a, pos_a, neg_a, ka)
            } else {
                (neg_b - pos_b, pos_b, neg_b, kb)
            };
            out.kappa_hall = k;
            out.kappa_hall_nicil = ka;
            if net.abs() < 10.0 * EPS * pos.max(neg) {
                out.sigma_h_zeroed = true;
            } else {
                out.sigma_h = Q_E * C_LIGHT / b * net;
            }
        }
        if need_ambi {
            // S = Σ_{i<p} P_i P_p (s_iβ_i − s_pβ_p)² with P = σ_j/(1+β_j²) (exact under charge neutrality),
            // evaluated as (ΣP)·ΣP(u − ū)², u = sβ, ū the P-weighted mean: no cancellation.
            let total: f64 = out.sigma_p;
            let u = |j: usize| sign[j] * beta[j];
            let mean: f64 = (0..n.len()).map(|j| ps[j] * u(j)).sum::<f64>() / total;
            let spread: f64 = (0..n.len())
                .map(|j| {
                    let d = u(j) - mean;
                    ps[j] * d * d
                })
                .sum();
            // η_AD/(c²/4π) = S/(σ_O(σ_P² + σ_H²)) = (σ_P/r)(spread/σ_O)/r with r = hypot(σ_P, σ_H).
            let r = out.sigma_p.hypot(out.sigma_h);
            out.ambi_ratio = if r > 0.0 && sigma_o > 0.0 {
                (total / r) * (spread / sigma_o) / r
            } else {
                0.0
            };
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::constants::M_E;
    use approx::assert_relative_eq;

    #[test]
    fn single_carrier_pair_conductivity() {
        // Electrons and one ion species (Mg⁺): σ_O = Σ n e²/(m ν), the classic Drude result, and with
        // two carriers S reduces to P_e P_i (β_e + β_i)².
        let model = CollisionModel::new(0.804, 1.3, &[]);
        let mut ions = [0.0; ion::COUNT];
        let n = 1e3;
        ions[ion::MGP] = n;
        let (rho_n, mu_n, t, b) = (1e-15, 2.3, 50.0, 1e-4);
        let c = model.conductivities(n, &ions, std::iter::empty(), rho_n, mu_n, t, b, true, true);
        let (_, _, _, e_rate) = fitted_rates(t);
        let nu_e = rho_n * e_rate / (M_P * (mu_n + ME_MP));
        let m_i = ION_MASS[ion::MGP];
        let nu_i = rho_n * model.langevin(ion::MGP) / (M_P * (mu_n + m_i));
        let s_e = n * Q_E * Q_E / (M_E * nu_e);
        let s_i = n * Q_E * Q_E / (m_i * M_P * nu_i);
        assert_relative_eq!(c.sigma_o, s_e + s_i, max_relative = 1e-14);
        let be = Q_E * b / (M_E * C_LIGHT * nu_e);
        let bi = Q_E * b / (m_i * M_P * C_LIGHT * nu_i);
        let pe = s_e / (1.0 + be * be);
        let pi = s_i / (1.0 + bi * bi);
        assert_relative_eq!(c.sigma_p, pe + pi, max_relative = 1e-14);
        let sh = Q_E * C_LIGHT / b * (n / (1.0 + bi * bi) - n / (1.0 + be * be));
        assert_relative_eq!(c.sigma_h, sh, max_relative = 1e-12);
        let s = pe * pi * (be + bi).powi(2);
        let direct = c.sigma_o * c.sigma_p - c.sigma_p.powi(2) - c.sigma_h.powi(2);
        assert_relative_eq!(s, direct, max_relative = 1e-8);
        assert_relative_eq!(
            c.ambi_ratio(),
            s / (c.sigma_o * (c.sigma_p.powi(2) + c.sigma_h.powi(2))),
            max_relative = 1e-13
        );
        // B → 0: σ_O is independent of B.
        let c0 = model.conductivities(
            n,
            &ions,
            std::iter::empty(),
            rho_n,
            mu_n,
            t,
            0.0,
            true,
            true,
        );
        assert_relative_eq!(c0.sigma_o, c.sigma_o, max_relative = 1e-15);
        assert_eq!(c0.sigma_h, 0.0);
    }
}
