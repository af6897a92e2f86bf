//! The cosmic-ray ionisation network: ζ, rate coefficients, and the rate equations f(x) = 0 with their
//! analytic Jacobian (spec §6.2–6.4, §6.7).
//!
//! Unknowns, in NICIL's order: (n_G+,j, n_G−,j) for each bin j, then the ten ions H3⁺, HCO⁺, O2⁺, H⁺, He⁺,
//! C⁺, O⁺, Si⁺, S⁺, Mg⁺. Electrons follow from charge neutrality within the network,
//! n_e = Σ ions + Σ_j (n_G+,j − n_G−,j), and neutral grains from n_G0,j = n_G,j − n_G+,j − n_G−,j.
use crate::constants::{ion, neutral, G_NEWTON, ION_MASS, K_B, M_E, M_P, PI, Q_E};
use crate::grains::{focus_neutral, focus_opposite, GrainBins};
use crate::structured::NetworkJacobian;

#[cfg(target_arch = "x86_64")]
mod mrn_pairs;

/// (α \[cm³ s⁻¹\], β, γ \[K\]) of k = α (T/300)^β exp(−γ/T) for NICIL's 30 reactions (UMIST, McElroy et al.
/// 2013; spec §6.3 table, numbered from 0 here).
pub const REACTIONS: [(f64, f64, f64); 30] = [
    (1.36e-9, -0.14, -3.4),   // 1  H3+ + CO → HCO+ + H2
    (1.00e-9, 0.0, 0.0),      // 2  H3+ + Mg → Mg+ + H + H2
    (4.36e-8, -0.52, 0.0),    // 3  H3+ + e → H2 + H
    (2.34e-8, -0.52, 0.0),    // 4  H3+ + e → 3H
    (2.90e-9, 0.0, 0.0),      // 5  HCO+ + Mg → Mg+ + HCO
    (2.40e-7, -0.69, 0.0),    // 6  HCO+ + e → CO + H
    (6.86e-10, 0.26, 224.3),  // 7  H+ + O → O+ + H
    (2.00e-9, 0.0, 0.0),      // 8  H+ + O2 → O2+ + H
    (9.9e-10, 0.0, 0.0),      // 9  H+ + Si → Si+ + H
    (1.30e-9, 0.0, 0.0),      // 10 H+ + S → S+ + H
    (1.10e-9, 0.0, 0.0),      // 11 H+ + Mg → Mg+ + H
    (3.50e-12, -0.75, 0.0),   // 12 H+ + e → H + γ
    (3.70e-14, 0.0, 35.0),    // 13 He+ + H2 → H+ + H + He
    (1.60e-9, 0.0, 0.0),      // 14 He+ + CO → C+ + O + He
    (1.10e-9, 0.0, 0.0),      // 15 He+ + O2 → O+ + O + He
    (3.30e-9, 0.0, 0.0),      // 16 He+ + Si → Si+ + He
    (5.36e-12, -0.50, 0.0),   // 17 He+ + e → He + γ
    (2.10e-9, 0.0, 0.0),      // 18 C+ + Si → Si+ + C
    (5.00e-11, 0.0, 0.0),     // 19 C+ + S → S+ + C
    (2.36e-12, -0.29, -17.6), // 20 C+ + e → C + γ
    (3.24e-12, -0.66, 0.0),   // 21 O+ + e → O + γ
    (1.60e-9, 0.0, 0.0),      // 22 O2+ + Si → Si+ + O2
    (5.4e-10, 0.0, 0.0),      // 23 O2+ + S → S+ + O2
    (1.95e-7, -0.70, 0.0),    // 24 O2+ + e → O + O
    (2.90e-9, 0.0, 0.0),      // 25 Si+ + Mg → Mg+ + Si
    (4.26e-12, -0.62, 0.0),   // 26 Si+ + e → Si + γ
    (1.60e-9, 0.0, 0.0),      // 27 S+ + Si → Si+ + S
    (2.80e-10, 0.0, 0.0),     // 28 S+ + Mg → Mg+ + S
    (5.49e-12, -0.59, 0.0),   // 29 S+ + e → S + γ
    (2.78e-12, -0.68, 0.0),   // 30 Mg+ + e → Mg + γ
];

/// Ion–neutral reactions: (reaction, reactant ion, neutral partner, product ion).
pub(crate) const TRANSFERS: [(usize, usize, usize, usize); 19] = [
    (0, ion::H3P, neutral::CO, ion::HCOP),
    (1, ion::H3P, neutral::MG, ion::MGP),
    (4, ion::HCOP, neutral::MG, ion::MGP),
    (6, ion::HP, neutral::O, ion::OP),
    (7, ion::HP, neutral::O2, ion::O2P),
    (8, ion::HP, neutral::SI, ion::SIP),
    (9, ion::HP, neutral::S, ion::SP),
    (10, ion::HP, neutral::MG, ion::MGP),
    (12, ion::HEP, neutral::H2, ion::HP),
    (13, ion::HEP, neutral::CO, ion::CP),
    (14, ion::HEP, neutral::O2, ion::OP),
    (15, ion::HEP, neutral::SI, ion::SIP),
    (17, ion::CP, neutral::SI, ion::SIP),
    (18, ion::CP, neutral::S, ion::SP),
    (21, ion::O2P, neutral::SI, ion::SIP),
    (22, ion::O2P, neutral::S, ion::SP),
    (24, ion::SIP, neutral::MG, ion::MGP),
    (26, ion::SP, neutral::SI, ion::SIP),
    (27, ion::SP, neutral::MG, ion::MGP),
];

/// Radiative/dissociative recombination of each network ion with electrons (reaction numbers);
/// [`recombination`] writes the sums out, and a test checks it against this list.
#[allow(dead_code)]
const RECOMBINATION: [&[usize]; ion::N_CR] = [
    &[2, 3],
    &[5],
    &[23],
    &[11],
    &[16],
    &[19],
    &[20],
    &[25],
    &[28],
    &[29],
];

/// The electron-recombination coefficient of each network ion, Σ k_r over its [`RECOMBINATION`]
/// reactions, written out (H3⁺ has two, every other ion one; the test
/// `recombination_matches_the_reaction_lists` checks the lists).
#[inline(always)]
fn recombination(k: &[f64; 30]) -> [f64; ion::N_CR] {
    [
        k[2] + k[3],
        k[5],
        k[23],
        k[11],
        k[16],
        k[19],
        k[20],
        k[25],
        k[28],
        k[29],
    ]
}

/// 100β of each reaction: every β of the table is a multiple of 0.01 (checked by a test).
const BETA_HUNDREDTHS: [i32; 30] = {
    let mut out = [0i32; 30];
    let mut i = 0;
    while i < 30 {
        let b = REACTIONS[i].1 * 100.0;
        out[i] = if b < 0.0 {
            (b - 0.5) as i32
        } else {
            (b + 0.5) as i32
        };
        i += 1;
    }
    out
};

/// All 30 rate coefficients at T [cm³ s⁻¹], k = α (T/300)^β exp(−γ/T). The ten pure power laws
/// (γ = 0) share one exponential: (T/300)^β = q^(−100β) with q = (T/300)^−0.01, an integer power by
/// repeated squaring; each has a relative error of about (|100β| + 2 log₂|100β|) ε ≤ 1e-14 against
/// exp(β ln(T/300)) (the test bounds the difference by 2e-14). The four
/// with γ ≠ 0 take their own exp(β ln(T/300) − γ/T).
pub fn rate_coefficients(t: f64) -> [f64; 30] {
    let ln = (t / 300.0).ln();
    // q^(2^e) for q = (T/300)^(−0.01): the pure power laws here all have β < 0 (|100β| < 128).
    let mut squares = [(-0.01 * ln).exp(); 7];
    for e in 1..7 {
        squares[e] = squares[e - 1] * squares[e - 1];
    }
    let mut k = [0.0; 30];
    // One arm per reaction with its (α, β, γ) as constants, so that the bit tests of the integer
    // power and the choice of form fold away at compile time (the loop over 30 table entries with
    // seven bit tests each cost ≈ 600 instructions per call).
    macro_rules! rates {
        ($($i:literal)*) => { $( k[$i] = rate_at::<$i>(ln, t, &squares); )* };
    }
    rates!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29);
    k
}

/// Reaction I's k = α (T/300)^β exp(−γ/T): exp(β ln(T/300) − γ/T) where γ ≠ 0, else α q^(−100β) from
/// the squares q^(2^e) of q = (T/300)^(−0.01), multiplied in ascending bit order.
#[inline(always)]
fn rate_at<const I: usize>(ln: f64, t: f64, squares: &[f64; 7]) -> f64 {
    let (a, b, g) = REACTIONS[I];
    let h = BETA_HUNDREDTHS[I];
    if g != 0.0 {
        return a * (b * ln - g / t).exp();
    }
    if h == 0 {
        return a;
    }
    let (mut v, mut bits) = (1.0, h.unsigned_abs());
    for sq in squares {
        if bits & 1 == 1 {
            v *= sq;
        }
        bits >>= 1;
    }
    if h < 0 {
        a * v
    } else {
        a * (1.0 / v)
    }
}

/// ζ = ζ₀ exp(−Σ/Σ_CR) + ζ_min with the column Σ = √(k_B T ρ_gas/(π G μ_n m_p)) (Wurster 2021; spec §6.7).
pub fn attenuated_zeta(
    zeta0: f64,
    zeta_min: f64,
    sigma_cr: f64,
    t: f64,
    rho_gas: f64,
    mu_n: f64,
) -> f64 {
    let column = (K_B * t * rho_gas / (PI * G_NEWTON * mu_n * M_P)).sqrt();
    zeta0 * (-column / sigma_cr).exp() + zeta_min
}

/// The parts of the network that do not depend on (ρ, T): grain geometry and collision prefactors.
#[derive(Clone, Debug)]
pub struct NetworkModel {
    /// Number of grain bins in the network (0 without grains).
    pub na: usize,
    radius: Vec<f64>,
    /// e²/(a_j k_B)⁻¹ factor: τ_j = tau_per_t[j]·T.
    tau_per_t: Vec<f64>,
    /// ProbI √(8π k_B/m_i) for each network ion.
    ion_speed: [f64; ion::N_CR],
    /// ProbE √(8π k_B/m_e).
    electron_speed: f64,
    /// Grain pairs j ≤ l: (j, l, A², √(8π k_B/μ_jl), A k_B/e², a_l²/(a_j²+a_l²)).
    pairs: Vec<(usize, usize, f64, f64, f64, f64)>,
    /// A² √(8π k_B/μ_jl) of each pair (the product `prepare` multiplies by √T), in `pairs` order.
    pair_rate: Vec<f64>,
    /// A k_B/e² of each pair, in `pairs` order.
    pair_tau_per_t: Vec<f64>,
}

/// Coefficients of one (ρ, T) point: sources, linear losses and grain rates, fixed during the Newton solve.
#[derive(Clone, Debug, Default)]
pub struct NetworkPoint {
    /// Cosmic-ray production rate of each network ion, ζ-weighted parent densities [cm⁻³ s⁻¹].
    pub source: [f64; ion::N_CR],
    /// Sum of the ion–neutral reaction rates destroying each network ion (loss linear in it) [s⁻¹].
    pub linear_loss: [f64; ion::N_CR],
    /// Rate k n_partner of each of the network's 19 ion–neutral reactions [s⁻¹].
    pub transfer: [f64; 19],
    /// Electron-recombination coefficient of each network ion.
    pub recombination: [f64; ion::N_CR],
    /// Grain number density per bin (after evaporation) [cm⁻³].
    pub grain_total: Vec<f64>,
    /// Ion capture by neutral grains, [ion]\[bin\]: `ion_speed\[i\]·capture_g0\[j\]`. Not filled by
    /// [`NetworkModel::prepare`] (the solver uses the factors); [`NetworkPoint::derive_ion_capture`] fills it.
    pub k_ion_g0: Vec<f64>,
    /// Ion capture by negative grains, [ion]\[bin\]: `ion_speed\[i\]·capture_gneg\[j\]`.
    pub k_ion_gneg: Vec<f64>,
    /// ProbI √(8π k_B/m_i) of each network ion: the ion factor of the capture rates, which separate as
    /// k_ij = s_i c_j (spec §6.3: ion speed times a_j² √T times the focusing factor of bin j).
    pub ion_speed: [f64; ion::N_CR],
    /// Bin factor c_j = a_j² √T (1 + √(π/2τ_j)) of ion capture by neutral grains, per bin.
    pub capture_g0: Vec<f64>,
    /// Bin factor d_j = a_j² √T (1 + 1/τ_j)(1 + √(2/(2 + τ_j))) of ion capture by negative grains.
    pub capture_gneg: Vec<f64>,
    /// Electron capture by neutral grains, per bin.
    pub k_e_g0: Vec<f64>,
    /// Electron capture by positive grains, per bin.
    pub k_e_gpos: Vec<f64>,
    /// G⁺_j + G⁻_l → G0 + G0, \[j\]\[l\].
    pub k_gg: Vec<f64>,
    /// G^±_j + G0_l → G0_j + G^±_l, \[j\]\[l\] (zero on the diagonal).
    pub k_ct: Vec<f64>,
    /// n(H2) + 2n(H) + n(He), the scale of NICIL's floors and guesses.
    pub scale: f64,
    /// Growth guard: a Newton step that makes any unknown larger than this fails. [`NetworkModel::prepare`]
    /// sets NICIL's 10 `scale`; the solver may raise it to a physical bound.
    pub bound: f64,
    /// Newton floor: a component that a step takes below this in magnitude becomes 0. [`NetworkModel::prepare`]
    /// sets NICIL's ε² `scale`.
    pub floor: f64,
}

impl NetworkPoint {
    /// Fills the [ion]\[bin\] capture rates of the dense Jacobian from their factors, k_ij = s_i c_j.
    pub fn derive_ion_capture(&mut self) {
        let na = self.capture_g0.len();
        self.k_ion_g0.resize(ion::N_CR * na, 0.0);
        self.k_ion_gneg.resize(ion::N_CR * na, 0.0);
        for i in 0..ion::N_CR {
            for j in 0..na {
                self.k_ion_g0[i * na + j] = self.ion_speed[i] * self.capture_g0[j];
                self.k_ion_gneg[i * na + j] = self.ion_speed[i] * self.capture_gneg[j];
            }
        }
    }
}

impl NetworkModel {
    /// The network for these grain bins (none: ions only) and sticking probabilities of ions and
    /// electrons on grains (NICIL's `ProbI`, `ProbE`).
    pub fn new(grains: Option<&GrainBins>, prob_i: f64, prob_e: f64) -> NetworkModel {
        let (radius, mass): (Vec<f64>, Vec<f64>) = match grains {
            Some(g) => (g.radius.clone(), g.mass.clone()),
            None => (vec![], vec![]),
        };
        let na = radius.len();
        let e2 = Q_E * Q_E;
        let mut pairs = vec![];
        for j in 0..na {
            for l in j..na {
                let a = radius[j] + radius[l];
                let mu = mass[j] * mass[l] / (mass[j] + mass[l]);
                let share = radius[l].powi(2) / (radius[j].powi(2) + radius[l].powi(2));
                pairs.push((
                    j,
                    l,
                    a * a,
                    (8.0 * PI * K_B / mu).sqrt(),
                    a * K_B / e2,
                    share,
                ));
            }
        }
        NetworkModel {
            na,
            tau_per_t: radius.iter().map(|a| a * K_B / e2).collect(),
            radius,
            ion_speed: std::array::from_fn(|i| {
                prob_i * (8.0 * PI * K_B / (ION_MASS[i] * M_P)).sqrt()
            }),
            electron_speed: prob_e * (8.0 * PI * K_B / M_E).sqrt(),
            pair_rate: pairs.iter().map(|q| q.2 * q.3).collect(),
            pair_tau_per_t: pairs.iter().map(|q| q.4).collect(),
            pairs,
        }
    }

    /// Number of unknowns, 10 + 2na.
    pub fn len(&self) -> usize {
        ion::N_CR + 2 * self.na
    }

    /// True if the network has no unknowns (never: the ten ions are always there).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Fills `p` for neutral densities `n` (after thermal depletion), ζ, T and grain densities.
    pub fn prepare(
        &self,
        p: &mut NetworkPoint,
        n: &[f64; neutral::COUNT],
        zeta: f64,
        t: f64,
        grain_total: &[f64],
    ) {
        let k = rate_coefficients(t);
        let na = self.na;
        p.source = [0.0; ion::N_CR];
        p.source[ion::H3P] = 2.0 * zeta * n[neutral::H2];
        p.source[ion::HP] = zeta * (0.0248 * n[neutral::H2] + 0.498 * n[neutral::H]);
        p.source[ion::HEP] = 0.542 * zeta * n[neutral::HE];
        p.source[ion::CP] = 1.92 * zeta * n[neutral::C];
        p.source[ion::OP] = 2.83 * zeta * n[neutral::O];
        p.linear_loss = [0.0; ion::N_CR];
        // The 19 transfers in table order, written out with their indices as constants.
        macro_rules! transfers {
            ($($m:literal)*) => { $({
                let (r, from, partner, _) = const { TRANSFERS[$m] };
                p.transfer[$m] = k[r] * n[partner];
                p.linear_loss[from] += p.transfer[$m];
            })* };
        }
        transfers!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18);
        p.recombination = recombination(&k);
        p.scale = n[neutral::H2] + 2.0 * n[neutral::H] + n[neutral::HE];
        p.bound = 10.0 * p.scale;
        p.floor = crate::constants::EPS2 * p.scale;
        p.grain_total.clear();
        p.grain_total.extend_from_slice(grain_total);
        let sqrt_t = t.sqrt();
        p.ion_speed = self.ion_speed;
        p.capture_g0.resize(na, 0.0);
        p.capture_gneg.resize(na, 0.0);
        p.k_e_g0.resize(na, 0.0);
        p.k_e_gpos.resize(na, 0.0);
        // Every entry of k_gg and k_ct is written (k_ct's diagonal, no reaction, is zero): no
        // clearing pass.
        p.k_gg.resize(na * na, 0.0);
        p.k_ct.resize(na * na, 0.0);
        #[cfg(target_arch = "x86_64")]
        if na > 1 && std::arch::is_x86_feature_detected!("avx") {
            #[target_feature(enable = "avx")]
            fn avx(m: &NetworkModel, p: &mut NetworkPoint, t: f64, sqrt_t: f64) {
                m.grain_rates(p, t, sqrt_t)
            }
            // SAFETY: `avx` needs only the AVX instructions, and the CPU was just checked to have them.
            unsafe { avx(self, p, t, sqrt_t) };
            return;
        }
        self.grain_rates(p, t, sqrt_t);
    }

    /// The grain rates of [`NetworkModel::prepare`] (`p`'s grain vectors sized): per bin, ion and
    /// electron capture; per pair, neutralisation and charge transfer. The focusing factors are
    /// computed in loops over bins and pairs without dependences (divisions and square roots in
    /// vectors where the compiler can, correctly rounded as the scalar ones: the same bits), then
    /// placed in the [j][l] matrices.
    #[inline(always)]
    fn grain_rates(&self, p: &mut NetworkPoint, t: f64, sqrt_t: f64) {
        let na = self.na;
        for ((((g0, gm), e0), ep), (&r, &tpt)) in p
            .capture_g0
            .iter_mut()
            .zip(p.capture_gneg.iter_mut())
            .zip(p.k_e_g0.iter_mut())
            .zip(p.k_e_gpos.iter_mut())
            .zip(self.radius.iter().zip(&self.tau_per_t))
        {
            let tau = tpt * t;
            let base = r * r * sqrt_t;
            let (fn_, fo) = (focus_neutral(tau), focus_opposite(tau));
            *g0 = base * fn_;
            *gm = base * fo;
            *e0 = self.electron_speed * base * fn_;
            *ep = self.electron_speed * base * fo;
        }
        // Per pair (v = A² √(8π k_B/μ) √T): k_gg = v × opposite-charge focusing, the charge
        // transfer's v × neutral focusing; for 4…64 pairs (MRN's na = 10 has 55) first in a loop
        // over stack buffers, one grain size directly.
        #[inline(always)]
        fn place(
            p: &mut NetworkPoint,
            na: usize,
            (j, l, share): (usize, usize, f64),
            kgg: f64,
            kn: f64,
        ) {
            p.k_gg[j * na + l] = kgg;
            p.k_gg[l * na + j] = kgg;
            if j != l {
                p.k_ct[j * na + l] = kn * share;
                p.k_ct[l * na + j] = kn * (1.0 - share);
            } else {
                p.k_ct[j * na + j] = 0.0;
            }
        }
        const MOST: usize = 64;
        if (4..=MOST).contains(&self.pairs.len()) {
            let (mut gg, mut nn) = ([0.0f64; MOST], [0.0f64; MOST]);
            for (((g, n), &rate), &tpt) in gg
                .iter_mut()
                .zip(nn.iter_mut())
                .zip(&self.pair_rate)
                .zip(&self.pair_tau_per_t)
            {
                let tau = tpt * t;
                let v = rate * sqrt_t;
                *g = v * focus_opposite(tau);
                *n = v * focus_neutral(tau);
            }
            for (q, &(j, l, _, _, _, share)) in self.pairs.iter().enumerate() {
                place(p, na, (j, l, share), gg[q], nn[q]);
            }
        } else {
            for &(j, l, a2, speed, tau_per_t, share) in &self.pairs {
                let tau = tau_per_t * t;
                let v = a2 * speed * sqrt_t;
                place(
                    p,
                    na,
                    (j, l, share),
                    v * focus_opposite(tau),
                    v * focus_neutral(tau),
                );
            }
        }
    }

    /// Electron density of a network state, from charge neutrality.
    pub fn electrons(&self, x: &[f64]) -> f64 {
        let g: f64 = (0..self.na).map(|j| x[2 * j] - x[2 * j + 1]).sum();
        x[2 * self.na..].iter().sum::<f64>() + g
    }

    /// Residual f(x) (production − loss of each unknown) and its Jacobian J = ∂f/∂x (row-major) at x.
    /// Returns n_e. Follows the rate equations of spec §6.4 term by term.
    pub fn evaluate(&self, p: &NetworkPoint, x: &[f64], f: &mut [f64], jac: &mut [f64]) -> f64 {
        let na = self.na;
        let n = self.len();
        let off = 2 * na;
        let ne = self.electrons(x);
        f[..n].fill(0.0);
        jac[..n * n].fill(0.0);
        // ∂n_e/∂x_m: +1 for ions and G+, −1 for G−. `add_dne(row, c)` adds c ∂n_e/∂x to a Jacobian row.
        let add_dne = |row: &mut [f64], c: f64| {
            for pair in row[..off].chunks_exact_mut(2) {
                pair[0] += c;
                pair[1] -= c;
            }
            for v in &mut row[off..] {
                *v += c;
            }
        };
        for i in 0..ion::N_CR {
            let r = off + i;
            let rec = p.recombination[i];
            f[r] += p.source[i] - (p.linear_loss[i] + rec * ne) * x[r];
            let row = &mut jac[r * n..(r + 1) * n];
            add_dne(row, -rec * x[r]);
            row[r] -= p.linear_loss[i] + rec * ne;
        }
        for (m, &(_, from, _, to)) in TRANSFERS.iter().enumerate() {
            let c = p.transfer[m];
            f[off + to] += c * x[off + from];
            jac[(off + to) * n + off + from] += c;
        }
        for j in 0..na {
            let (gp, gm) = (2 * j, 2 * j + 1);
            let g0 = p.grain_total[j] - x[gp] - x[gm];
            for i in 0..ion::N_CR {
                let r = off + i;
                let xi = x[r];
                // Ion + G0 → G+.
                let k0 = p.ion_speed[i] * p.capture_g0[j];
                f[r] -= k0 * xi * g0;
                f[gp] += k0 * xi * g0;
                jac[r * n + r] -= k0 * g0;
                jac[r * n + gp] += k0 * xi;
                jac[r * n + gm] += k0 * xi;
                jac[gp * n + r] += k0 * g0;
                jac[gp * n + gp] -= k0 * xi;
                jac[gp * n + gm] -= k0 * xi;
                // Ion + G− → G0.
                let km = p.ion_speed[i] * p.capture_gneg[j];
                f[r] -= km * xi * x[gm];
                f[gm] -= km * xi * x[gm];
                jac[r * n + r] -= km * x[gm];
                jac[r * n + gm] -= km * xi;
                jac[gm * n + r] -= km * x[gm];
                jac[gm * n + gm] -= km * xi;
            }
            // e + G0 → G−.
            let ke0 = p.k_e_g0[j];
            f[gm] += ke0 * ne * g0;
            add_dne(&mut jac[gm * n..(gm + 1) * n], ke0 * g0);
            jac[gm * n + gp] -= ke0 * ne;
            jac[gm * n + gm] -= ke0 * ne;
            // e + G+ → G0.
            let kep = p.k_e_gpos[j];
            f[gp] -= kep * ne * x[gp];
            add_dne(&mut jac[gp * n..(gp + 1) * n], -kep * x[gp]);
            jac[gp * n + gp] -= kep * ne;
        }
        grain_grain_terms::<false>(na, x, &p.grain_total, &p.k_gg, &p.k_ct, f, jac, n);
        ne
    }

    /// The residual f(x) of [`NetworkModel::evaluate`] (the same terms, grouped: equal to rounding) and
    /// its Jacobian in the block form of [`crate::structured`]: J = J₀ + u wᵀ with wᵀx = n_e, the
    /// ion–ion block of J₀ triangular, and the ion–grain blocks rank one because the capture rates
    /// separate, k_ij = s_i c_j: B₀ = b sᵀ, C₀ = q cᵀ. `jac` must be sized for this network
    /// (`NetworkJacobian::ensure`). Returns n_e.
    pub fn evaluate_structured(
        &self,
        p: &NetworkPoint,
        x: &[f64],
        f: &mut [f64],
        jac: &mut NetworkJacobian,
    ) -> f64 {
        // Literal sizes for one grain size and MRN (na = 10), so the compiler can drop the bounds checks.
        match self.na {
            1 => self.evaluate_structured_n::<false>(p, x, f, jac, 1),
            10 => self.evaluate_structured_wide(p, x, f, jac),
            na => self.evaluate_structured_n::<false>(p, x, f, jac, na),
        }
    }

    /// [`NetworkModel::evaluate_structured_n`] for MRN (na = 10) compiled a second time for AVX where
    /// the CPU has it: the same operations in the same order (no FMA contraction), so the same bits.
    #[inline(always)]
    fn evaluate_structured_wide(
        &self,
        p: &NetworkPoint,
        x: &[f64],
        f: &mut [f64],
        jac: &mut NetworkJacobian,
    ) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            #[target_feature(enable = "avx")]
            fn avx(
                this: &NetworkModel,
                p: &NetworkPoint,
                x: &[f64],
                f: &mut [f64],
                jac: &mut NetworkJacobian,
            ) -> f64 {
                this.evaluate_structured_n::<true>(p, x, f, jac, 10)
            }
            // SAFETY: `avx` needs only the AVX instructions, and the CPU was just checked to have them.
            return unsafe { avx(self, p, x, f, jac) };
        }
        self.evaluate_structured_n::<false>(p, x, f, jac, 10)
    }

    /// `MRN_AVX` (only from the AVX function of `evaluate_structured_wide`, na = 10): the grain–grain
    /// terms by [`mrn_pairs`], the same bits.
    #[inline(always)]
    pub(crate) fn evaluate_structured_n<const MRN_AVX: bool>(
        &self,
        p: &NetworkPoint,
        x: &[f64],
        f: &mut [f64],
        jac: &mut NetworkJacobian,
        na: usize,
    ) -> f64 {
        let g = 2 * na;
        let n = g + ion::N_CR;
        let (x, f) = (&x[..n], &mut f[..n]);
        let (xg, xi) = x.split_at(g);
        let ne = xg.chunks_exact(2).map(|q| q[0] - q[1]).sum::<f64>() + xi.iter().sum::<f64>();
        f.fill(0.0);
        // Every entry of G₀ is assigned before it is accumulated (`grain_grain_terms::<true>`).
        let jg = &mut jac.g0[..g * g];
        let (cg0, cgm) = (&p.capture_g0[..na], &p.capture_gneg[..na]);
        let (ke0, kep, total) = (&p.k_e_g0[..na], &p.k_e_gpos[..na], &p.grain_total[..na]);
        let (bv, cv, u) = (&mut jac.b[..g], &mut jac.c[..g], &mut jac.u[..n]);
        // Ion capture by grains per unit ion speed, Σ_j (c_j n_G0,j + d_j n_G−,j) [s⁻¹ per cm s⁻¹],
        // and the ion flux onto unit grain cross-section, Σ_i s_i n_i.
        let mut capture = 0.0;
        for j in 0..na {
            let (gp, gm) = (2 * j, 2 * j + 1);
            let g0 = total[j] - x[gp] - x[gm];
            bv[gp] = cg0[j] * g0;
            bv[gm] = -cgm[j] * x[gm];
            cv[gp] = cg0[j];
            cv[gm] = cg0[j] - cgm[j];
            capture += cg0[j] * g0 + cgm[j] * x[gm];
        }
        let flux: f64 = p.ion_speed.iter().zip(xi).map(|(s, v)| s * v).sum();
        for i in 0..ion::N_CR {
            let r = g + i;
            let rec = p.recombination[i];
            let grain = p.ion_speed[i] * capture;
            f[r] += p.source[i] - (p.linear_loss[i] + rec * ne + grain) * x[r];
            u[r] = -rec * x[r];
            jac.ion_diag[i] = -(p.linear_loss[i] + rec * ne + grain);
            jac.margin[i] = rec * ne + grain;
            jac.q[i] = p.ion_speed[i] * x[r];
        }
        // The transfers' production terms in table order, indices as constants.
        let fi: &mut [f64; ion::N_CR] = (&mut f[g..]).try_into().expect("ten ions");
        let xi: &[f64; ion::N_CR] = xi.try_into().expect("ten ions");
        macro_rules! transfers {
            ($($m:literal)*) => { $({
                let (_, from, _, to) = const { TRANSFERS[$m] };
                fi[to] += p.transfer[$m] * xi[from];
            })* };
        }
        transfers!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18);
        for j in 0..na {
            let (gp, gm) = (2 * j, 2 * j + 1);
            let g0 = total[j] - x[gp] - x[gm];
            // Ion + G0 → G+, ion + G− → G0, e + G0 → G−, e + G+ → G0.
            f[gp] += bv[gp] * flux - kep[j] * ne * x[gp];
            f[gm] += ke0[j] * ne * g0 + bv[gm] * flux;
            u[gm] = ke0[j] * g0;
            u[gp] = -kep[j] * x[gp];
            // The first terms of G₀'s diagonal 2 × 2 blocks: assigned as 0 − t (G₀ is not cleared).
            jg[gp * g + gp] = 0.0 - (cg0[j] * flux + kep[j] * ne);
            jg[gp * g + gm] = 0.0 - cg0[j] * flux;
            jg[gm * g + gp] = 0.0 - ke0[j] * ne;
            jg[gm * g + gm] = 0.0 - (cgm[j] * flux + ke0[j] * ne);
        }
        let (kgg, kct) = (&p.k_gg[..na * na], &p.k_ct[..na * na]);
        #[cfg(target_arch = "x86_64")]
        if MRN_AVX {
            let arrays = (
                x.try_into().expect("na = 10"),
                total.try_into().expect("na = 10"),
                kgg.try_into().expect("na = 10"),
                kct.try_into().expect("na = 10"),
                f.try_into().expect("na = 10"),
                jg.try_into().expect("na = 10"),
            );
            // SAFETY: MRN_AVX is set only by the AVX function of `evaluate_structured_wide`.
            unsafe {
                mrn_pairs::grain_grain_mrn(
                    arrays.0, arrays.1, arrays.2, arrays.3, arrays.4, arrays.5,
                )
            };
            return ne;
        }
        grain_grain_terms::<true>(na, x, total, kgg, kct, f, jg, g);
        ne
    }
}

/// Grain–grain terms of the residual f and Jacobian J (row stride `stride`; grains are unknowns
/// 2j (G+_j) and 2j + 1 (G−_j)): neutralisation G+_j + G−_l → G0 + G0 (rate k_gg) and charge
/// transfer G±_j + G0_l → G0_j + G±_l (rate k_ct), n_G0,l = total_l − n_G+,l − n_G−,l. Shared by
/// the dense and the structured assembly.
///
/// `ASSIGN` (the structured G₀, whose diagonal 2 × 2 blocks the caller has assigned): every entry
/// outside those blocks is assigned at its first term, as 0 ± t, instead of accumulated into a cleared
/// matrix, which gives the same bits. Entry (G+_j, G−_l) first receives k_jl x_G+_j at pair (j, l); the
/// others of pair (j, l) outside the blocks, (G−_l, G+_j), (G+_l, G+_j), (G+_j, G+_l), (G−_l, G−_j),
/// (G−_j, G+_l), (G−_j, G−_l), first at pair (j, l) if j < l and at pair (l, j) otherwise
/// (`structured_g0_needs_no_clearing` fills G₀ with NaN first).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn grain_grain_terms<const ASSIGN: bool>(
    na: usize,
    x: &[f64],
    total: &[f64],
    kgg: &[f64],
    kct: &[f64],
    f: &mut [f64],
    jac: &mut [f64],
    stride: usize,
) {
    // v ← v − t, or v ← 0 − t at a first term.
    #[inline(always)]
    fn sub(v: &mut f64, t: f64, first: bool) {
        *v = if first { 0.0 - t } else { *v - t };
    }
    #[inline(always)]
    fn add(v: &mut f64, t: f64, first: bool) {
        *v = if first { 0.0 + t } else { *v + t };
    }
    // Pair (j, l); `off` = ASSIGN and j ≠ l, `first` = ASSIGN and j < l (constants at each call).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn pair(
        (j, l, na, stride): (usize, usize, usize, usize),
        x: &[f64],
        total: &[f64],
        kgg: &[f64],
        kct: &[f64],
        f: &mut [f64],
        jac: &mut [f64],
        off: bool,
        first: bool,
    ) {
        let gpj = 2 * j;
        let gmj = 2 * j + 1;
        let gpl = 2 * l;
        let gml = 2 * l + 1;
        // G+_j + G−_l → G0 + G0.
        let k = kgg[j * na + l];
        let r = k * x[gpj] * x[gml];
        f[gpj] -= r;
        f[gml] -= r;
        jac[gpj * stride + gpj] -= k * x[gml];
        sub(&mut jac[gpj * stride + gml], k * x[gpj], off);
        sub(&mut jac[gml * stride + gpj], k * x[gml], first);
        jac[gml * stride + gml] -= k * x[gpj];
        if j == l {
            return;
        }
        // Charge transfer G±_j + G0_l → G0_j + G±_l.
        let kc = kct[j * na + l];
        let g0l = total[l] - x[gpl] - x[gml];
        // G+_j + G0_l → G0_j + G+_l.
        let (sj, sl) = (gpj, gpl);
        let r = kc * x[sj] * g0l;
        f[sj] -= r;
        f[sl] += r;
        let d_own = kc * g0l;
        let d_other = -kc * x[sj];
        jac[sj * stride + sj] -= d_own;
        add(&mut jac[sl * stride + sj], d_own, first);
        sub(&mut jac[sj * stride + gpl], d_other, first);
        jac[sj * stride + gml] -= d_other;
        jac[sl * stride + gpl] += d_other;
        jac[sl * stride + gml] += d_other;
        // G−_j + G0_l → G0_j + G−_l.
        let (sj, sl) = (gmj, gml);
        let r = kc * x[sj] * g0l;
        f[sj] -= r;
        f[sl] += r;
        let d_own = kc * g0l;
        let d_other = -kc * x[sj];
        jac[sj * stride + sj] -= d_own;
        add(&mut jac[sl * stride + sj], d_own, first);
        sub(&mut jac[sj * stride + gpl], d_other, first);
        sub(&mut jac[sj * stride + gml], d_other, first);
        jac[sl * stride + gpl] += d_other;
        jac[sl * stride + gml] += d_other;
    }
    for j in 0..na {
        // In pair order (l ascending): l < j, l = j, l > j, each with its constant flags.
        for l in 0..j {
            pair(
                (j, l, na, stride),
                x,
                total,
                kgg,
                kct,
                f,
                jac,
                ASSIGN,
                false,
            );
        }
        pair((j, j, na, stride), x, total, kgg, kct, f, jac, false, false);
        for l in j + 1..na {
            pair(
                (j, l, na, stride),
                x,
                total,
                kgg,
                kct,
                f,
                jac,
                ASSIGN,
                ASSIGN,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::composition::neutral_densities;
    use crate::config::Config;
    use approx::assert_relative_eq;

    fn point(model: &NetworkModel, t: f64, rho: f64) -> NetworkPoint {
        let mut p = NetworkPoint::default();
        let n = neutral_densities(rho * 0.99 / (2.3082451254 * M_P));
        let g = GrainBins::from_config(&Config {
            na: model.na.max(1),
            ..Config::default()
        });
        let tot: Vec<f64> = match (model.na, g) {
            (0, _) | (_, None) => vec![],
            (_, Some(g)) => g.number_per_rho.iter().map(|c| c * rho).collect(),
        };
        model.prepare(&mut p, &n, 1.2e-17, t, &tot);
        p
    }

    /// The analytic Jacobian against central differences, for one grain size and MRN.
    #[test]
    fn jacobian_matches_finite_differences() {
        for na in [0usize, 1, 4] {
            let cfg = Config {
                na: na.max(1),
                ..Config::default()
            };
            let g = GrainBins::from_config(&cfg).unwrap();
            let model = NetworkModel::new(if na == 0 { None } else { Some(&g) }, 1.0, 0.6);
            let p = point(&model, 50.0, 1e-15);
            let n = model.len();
            let x: Vec<f64> = (0..n)
                .map(|m| {
                    if m < 2 * model.na {
                        1e-3 * p.grain_total[m / 2] * (1.0 + 0.1 * m as f64)
                    } else {
                        1e-4 * (1.0 + m as f64)
                    }
                })
                .collect();
            let (mut f, mut jac) = (vec![0.0; n], vec![0.0; n * n]);
            model.evaluate(&p, &x, &mut f, &mut jac);
            let (mut fp, mut fm, mut scratch) = (vec![0.0; n], vec![0.0; n], vec![0.0; n * n]);
            let mut worst: f64 = 0.0;
            for c in 0..n {
                let h = 1e-6 * x[c];
                let mut xp = x.clone();
                xp[c] += h;
                model.evaluate(&p, &xp, &mut fp, &mut scratch);
                let mut xm = x.clone();
                xm[c] -= h;
                model.evaluate(&p, &xm, &mut fm, &mut scratch);
                for r in 0..n {
                    let fd = (fp[r] - fm[r]) / (2.0 * h);
                    let row_scale = (0..n)
                        .map(|m| (jac[r * n + m] * x[m]).abs())
                        .fold(0.0, f64::max);
                    let err = (fd - jac[r * n + c]).abs() * x[c] / row_scale.max(1e-300);
                    worst = worst.max(err);
                }
            }
            eprintln!("na = {na}: worst Jacobian error relative to row scale {worst:.2e} (tolerance 1e-7)");
            assert!(worst < 1e-7);
        }
    }

    /// The shared-power form against α (T/300)^β exp(−γ/T) term by term, 5 … 1e5 K: within 2e-14
    /// relative (the bound of [`rate_coefficients`] for |100β| ≤ 75 is ≈ 1.9e-14); β on the 0.01 grid.
    #[test]
    fn rate_coefficients_match_the_direct_form() {
        for (i, &(_, b, _)) in REACTIONS.iter().enumerate() {
            assert!(
                (b * 100.0 - BETA_HUNDREDTHS[i] as f64).abs() < 1e-9,
                "reaction {i}: β = {b}"
            );
        }
        let mut worst: f64 = 0.0;
        for e in 0..=400 {
            let t = 5.0 * 10f64.powf(e as f64 * 0.01 * (20000f64).log10());
            let k = rate_coefficients(t);
            for (i, &(a, b, g)) in REACTIONS.iter().enumerate() {
                let direct = a * ((t / 300.0).ln() * b - g / t).exp();
                worst = worst.max((k[i] - direct).abs() / direct);
            }
        }
        eprintln!("rate coefficients: worst relative difference from the direct form {worst:.1e} (≤ 2e-14)");
        assert!(worst <= 2e-14);
    }

    /// The written-out sums equal the sums over [`RECOMBINATION`], bit for bit.
    #[test]
    fn recombination_matches_the_reaction_lists() {
        for t in [7.0, 30.0, 300.0, 4e3, 9e4] {
            let k = rate_coefficients(t);
            let got = recombination(&k);
            for (i, rs) in RECOMBINATION.iter().enumerate() {
                let want: f64 = rs.iter().map(|&r| k[r]).sum();
                assert_eq!(got[i].to_bits(), want.to_bits(), "ion {i} at {t} K");
            }
        }
    }

    #[test]
    fn rate_coefficients_at_300k_are_alpha() {
        let k = rate_coefficients(300.0);
        assert_relative_eq!(k[2], 4.36e-8, max_relative = 1e-15);
        assert_relative_eq!(
            k[6],
            6.86e-10 * (-224.3f64 / 300.0).exp(),
            max_relative = 1e-15
        );
        let k = rate_coefficients(30.0);
        assert_relative_eq!(k[29], 2.78e-12 * 0.1f64.powf(-0.68), max_relative = 1e-14);
    }

    #[test]
    fn zeta_attenuation_matches_closed_form() {
        // Σ/Σ_CR = 2.0668e5 √(T ρ_gas/μ_n) in cgs for Σ_CR = 96 g cm⁻² (spec §6.7).
        let (t, rho, mu) = (20.0, 1e-12, 2.3);
        let z = attenuated_zeta(1.2e-17, 1.1e-22, 96.0, t, rho, mu);
        let expect = 1.2e-17 * (-2.0668e5 * (t * rho / mu).sqrt()).exp() + 1.1e-22;
        assert_relative_eq!(z, expect, max_relative = 1e-4);
    }
}
