//! Behaviour across regimes: limits, conservation laws, bad input and extremes (tolerances stated inline).
use nicil::constants::ion;
use nicil::{Config, Nicil, NicilError};
use proptest::prelude::*;

fn default() -> Nicil {
    Nicil::new(Config::default()).unwrap()
}

/// Without grains and below every Saha threshold, each cosmic-ray ionisation is balanced by one
/// recombination: Σ sources = n_e Σ_i k_rec,i n_i (charge conservation of the network).
#[test]
fn pure_cosmic_ray_balance_without_grains() {
    let nicil = Nicil::new(Config {
        na: 0,
        ..Config::default()
    })
    .unwrap();
    for &(rho, t) in &[(1e-20, 10.0), (1e-16, 30.0), (1e-12, 100.0), (1e-9, 200.0)] {
        let mut s = nicil.new_state();
        let out = nicil.update(rho, t, 1e-3, &mut s).unwrap();
        assert!(out.converged);
        let res = nicil.network_residual(rho, t, &s).unwrap();
        let worst = res.iter().fold(0.0f64, |m, r| m.max(r.abs()));
        eprintln!(
            "rho {rho:e}: n_e {:.4e}, worst scaled residual {worst:.1e} (tol 1e-10)",
            out.n_e
        );
        assert!(worst < 1e-10);
        // Charge balance: production of charge = recombination, with the network's own rates.
        let n = nicil::composition::neutral_densities(
            0.99 * rho / (nicil::constants::mu_cold() * nicil::constants::M_P),
        );
        let zeta = out.zeta;
        let produced =
            zeta * (2.0 * n[0] + 0.0248 * n[0] + 0.542 * n[2] + 1.92 * n[3] + 2.83 * n[4]);
        let k = nicil::cosmic_rays::rate_coefficients(t);
        let rec = [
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
        ];
        let lost: f64 = (0..ion::N_CR)
            .map(|i| rec[i] * out.n_e * s.network[i])
            .sum();
        eprintln!("  ionisation {produced:.6e} vs recombination {lost:.6e}");
        assert!((produced - lost).abs() <= 1e-9 * produced);
        assert_eq!(out.n_e, out.n_e_cr);
    }
}

/// A converged state is a root of the rate equations for single-size grains and MRN.
#[test]
fn converged_states_solve_the_rate_equations() {
    for na in [1, 10] {
        let nicil = Nicil::new(Config {
            na,
            ..Config::default()
        })
        .unwrap();
        for &(rho, t) in &[
            (1e-18, 10.0),
            (1e-13, 15.0),
            (1e-9, 300.0),
            (1e-6, 30.0),
            (1e-3, 1000.0),
        ] {
            let mut s = nicil.new_state();
            let out = nicil.update(rho, t, 0.1, &mut s).unwrap();
            assert!(out.converged, "na {na} rho {rho:e}");
            let worst = nicil
                .network_residual(rho, t, &s)
                .unwrap()
                .iter()
                .fold(0.0f64, |m, r| m.max(r.abs()));
            assert!(
                worst < 1e-9,
                "na {na} rho {rho:e} T {t}: residual {worst:e}"
            );
        }
    }
}

/// Warm starts from any previous point give the cold-start answer (spec §6.6, §12).
#[test]
fn warm_start_from_elsewhere_matches_cold() {
    let nicil = default();
    let points = [
        (1e-18, 10.0, 1e-5),
        (1e-10, 800.0, 1e-2),
        (1e-8, 2000.0, 0.1),
        (1e-14, 15.0, 1e-4),
        (1e-5, 1500.0, 1.0),
    ];
    let mut warm = nicil.new_state();
    let mut worst: f64 = 0.0;
    for _ in 0..3 {
        for &(r, t, b) in &points {
            let w = nicil.update(r, t, b, &mut warm).unwrap();
            let mut cold = nicil.new_state();
            let c = nicil.update(r, t, b, &mut cold).unwrap();
            worst = worst.max((w.eta.ohm - c.eta.ohm).abs() / c.eta.ohm);
            assert!((w.n_e_thermal - c.n_e_thermal).abs() <= 1e-12 * c.n_e_thermal.max(1e-300));
        }
    }
    eprintln!("worst warm/cold η_OR difference {worst:.2e} (tol 1e-9)");
    assert!(worst < 1e-9);
}

/// Where thermal ionisation turns on (≈ 1000 K at ρ = 1e-13 the alkali metals), n_e rises by orders of
/// magnitude and η_OR falls; below 252 K (K's threshold) the thermal part is exactly zero.
#[test]
fn thermal_ionisation_turns_on() {
    let nicil = default();
    let mut s = nicil.new_state();
    let cold = nicil.update(1e-13, 200.0, 1e-2, &mut s).unwrap();
    assert_eq!(cold.n_e_thermal, 0.0);
    let warm = nicil.update(1e-13, 2000.0, 1e-2, &mut s).unwrap();
    assert!(
        warm.n_e_thermal > 100.0 * cold.n_e,
        "{} vs {}",
        warm.n_e_thermal,
        cold.n_e
    );
    assert!(warm.eta.ohm < 1e-2 * cold.eta.ohm);
}

/// η_HE changes sign across the density range where grains take over the charge (Wurster 2016 fig. 3):
/// at fixed B both signs occur along the barotropic sweep.
#[test]
fn hall_coefficient_changes_sign() {
    let nicil = default();
    let (mut pos, mut neg) = (0, 0);
    for i in 0..=100 {
        let rho = 10f64.powf(-20.0 + 0.15 * i as f64);
        let mut s = nicil.new_state();
        let o = nicil.update(rho, 10.0, 0.1, &mut s).unwrap();
        if o.eta.hall > 0.0 {
            pos += 1;
        } else if o.eta.hall < 0.0 {
            neg += 1;
        }
    }
    eprintln!("η_HE > 0 at {pos} densities, < 0 at {neg}");
    assert!(pos > 0 && neg > 0);
}

#[test]
fn bad_input_is_a_typed_error_naming_the_value() {
    let nicil = default();
    let mut s = nicil.new_state();
    for (rho, t, b, name) in [
        (0.0, 10.0, 1.0, "rho"),
        (-1e-10, 10.0, 1.0, "rho"),
        (f64::NAN, 10.0, 1.0, "rho"),
        (1e-10, -1.0, 1.0, "T"),
        (1e-10, f64::INFINITY, 1.0, "T"),
        (1e-10, 10.0, -1.0, "B"),
        (1e-10, 10.0, f64::NAN, "B"),
    ] {
        match nicil.update(rho, t, b, &mut s) {
            Err(NicilError::InvalidInput { name: n, .. }) => assert_eq!(n, name),
            other => panic!("{rho} {t} {b}: {other:?}"),
        }
    }
    let mut wrong = nicil::Ionisation {
        network: vec![0.0; 3],
        n_e_thermal: 0.0,
        gave_up_at: None,
    };
    assert!(matches!(
        nicil.update(1e-10, 10.0, 1.0, &mut wrong),
        Err(NicilError::StateSize { .. })
    ));
}

/// T = 0: η = 0, state reset, counted. B = 0: η_OR kept (it does not depend on B), η_HE = η_AD = 0.
#[test]
fn zero_temperature_and_zero_field() {
    let nicil = default();
    let mut s = nicil.new_state();
    let reference = nicil.update(1e-12, 20.0, 1e-3, &mut s).unwrap();
    let keep = s.clone();
    let o = nicil.update(1e-12, 0.0, 1e-3, &mut s).unwrap();
    assert_eq!((o.eta.ohm, o.eta.hall, o.eta.ambi), (0.0, 0.0, 0.0));
    assert_eq!(o.diag.zero_temperature, 1);
    assert!(s.network.iter().all(|&v| v == 0.0) && s.n_e_thermal == 0.0);
    let mut s = keep.clone();
    let o = nicil.update(1e-12, 20.0, 0.0, &mut s).unwrap();
    assert_eq!(o.diag.zero_field, 1);
    assert!((o.eta.ohm - reference.eta.ohm).abs() <= 1e-9 * reference.eta.ohm);
    assert_eq!((o.eta.hall, o.eta.ambi), (0.0, 0.0));
    // The B → 0 limit is continuous: η_HE ∝ B and η_AD ∝ B² at weak field.
    let mut s2 = keep.clone();
    let weak = nicil.update(1e-12, 20.0, 1e-9, &mut s2).unwrap();
    assert!((weak.eta.ohm - o.eta.ohm).abs() <= 1e-9 * o.eta.ohm);
    let mut s3 = keep;
    let weaker = nicil.update(1e-12, 20.0, 1e-10, &mut s3).unwrap();
    assert!((weak.eta.hall / weaker.eta.hall - 10.0).abs() < 1e-3);
    assert!((weak.eta.ambi / weaker.eta.ambi - 100.0).abs() < 1e-2);
}

/// The three call modes agree: ionisation then coefficients equals the combined call.
#[test]
fn call_modes_agree() {
    let nicil = default();
    let mut a = nicil.new_state();
    let full = nicil.update(1e-11, 40.0, 3e-3, &mut a).unwrap();
    let mut b = nicil.new_state();
    nicil.update_ionisation(1e-11, 40.0, &mut b).unwrap();
    let split = nicil.coefficients(1e-11, 40.0, 3e-3, &mut b).unwrap();
    assert!((full.eta.ohm - split.eta.ohm).abs() <= 1e-12 * full.eta.ohm);
    assert!((full.eta.ambi - split.eta.ambi).abs() <= 1e-12 * full.eta.ambi);
    assert!((full.eta.hall - split.eta.hall).abs() <= 1e-10 * full.eta.hall.abs());
}

/// Switched-off coefficients are exactly zero; a constant-η library needs no state at all.
#[test]
fn switches_and_constant_modes() {
    let nicil = Nicil::new(Config {
        use_hall: false,
        use_ambi: false,
        ..Config::default()
    })
    .unwrap();
    let mut s = nicil.new_state();
    let o = nicil.update(1e-12, 20.0, 1e-3, &mut s).unwrap();
    assert!(o.eta.ohm > 0.0 && o.eta.hall == 0.0 && o.eta.ambi == 0.0);
    let c = Nicil::new(Config {
        eta_constant: true,
        eta_const_type: nicil::ConstantEta::Constant,
        ..Config::default()
    })
    .unwrap();
    assert!(c.new_state().network.is_empty());
    let mut s = c.new_state();
    let o = c.update(1e-12, 20.0, 1e-3, &mut s).unwrap();
    assert_eq!((o.eta.ohm, o.eta.hall, o.eta.ambi), (0.1, -0.5, 0.01));
}

/// The batch call equals point-by-point calls.
#[test]
fn batch_matches_points() {
    let nicil = default();
    let rho: Vec<f64> = (0..64)
        .map(|i| 10f64.powf(-20.0 + 0.3 * i as f64))
        .collect();
    let t: Vec<f64> = rho.iter().map(|r| 10.0 + 1e10 * r.powf(0.6)).collect();
    let b: Vec<f64> = rho
        .iter()
        .map(|r| 1e-3 * (r / 1e-20f64).sqrt().min(1e3))
        .collect();
    let mut states = vec![nicil.new_state(); rho.len()];
    let batch = nicil.update_batch(&rho, &t, &b, &mut states);
    for i in 0..rho.len() {
        let mut s = nicil.new_state();
        let o = nicil.update(rho[i], t[i], b[i], &mut s);
        assert_eq!(o, batch[i]);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    /// Extreme ρ, T and B anywhere in 1e-30…1e5 g cm⁻³, 0.5…1e7 K and 0…1e8 G: never a panic, never NaN,
    /// never a negative Ohmic or ambipolar coefficient.
    #[test]
    fn extremes_never_give_nan(lr in -30.0f64..5.0, lt in -0.3f64..7.0, lb in -14.0f64..8.0, zero_b in proptest::bool::weighted(0.1)) {
        let nicil = default();
        let mut s = nicil.new_state();
        let b = if zero_b { 0.0 } else { 10f64.powf(lb) };
        match nicil.update(10f64.powf(lr), 10f64.powf(lt), b, &mut s) {
            Ok(o) => {
                prop_assert!(o.eta.ohm.is_finite() && o.eta.hall.is_finite() && o.eta.ambi.is_finite());
                prop_assert!(o.eta.ohm >= 0.0 && o.eta.ambi >= 0.0);
                prop_assert!(o.n_e >= 0.0);
            }
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }
}

/// Dust fractions passed in (`use_fdg_in`) with the default dust fraction in one bin reproduce the
/// default calculation where no grains evaporate (T < 725 K); too much dust gives η = 0 and a warning.
#[test]
fn dust_fractions_passed_in() {
    let base = default();
    let fdg = Nicil::new(Config {
        use_fdg_in: true,
        ..Config::default()
    })
    .unwrap();
    for &(rho, t) in &[(1e-16, 10.0), (1e-12, 30.0), (1e-9, 300.0)] {
        let a = base.update(rho, t, 1e-2, &mut base.new_state()).unwrap();
        let b = fdg
            .update_with_dust(rho, t, 1e-2, &[0.01], &mut fdg.new_state())
            .unwrap();
        assert!(
            (a.eta.ohm - b.eta.ohm).abs() <= 1e-12 * a.eta.ohm,
            "{rho:e}"
        );
        assert!(
            (a.eta.ambi - b.eta.ambi).abs() <= 1e-9 * a.eta.ambi,
            "{rho:e}"
        );
    }
    let o = fdg
        .update_with_dust(1e-12, 30.0, 1e-2, &[0.995], &mut fdg.new_state())
        .unwrap();
    assert_eq!(o.diag.dust_fraction_too_high, 1);
    assert_eq!(o.eta.ohm, 0.0);
    assert!(fdg
        .update_with_dust(1e-12, 30.0, 1e-2, &[0.01, 0.01], &mut fdg.new_state())
        .is_err());
    assert!(fdg
        .update_with_dust(1e-12, 30.0, 1e-2, &[-0.1], &mut fdg.new_state())
        .is_err());
}

/// ζ(Σ) = ζ₀ exp(−Σ/Σ_CR) + ζ_min: unattenuated at low column, down to the floor at high column.
#[test]
fn attenuated_ionisation_rate() {
    let nicil = Nicil::new(Config {
        zeta_of_rho: true,
        ..Config::default()
    })
    .unwrap();
    let low = nicil
        .update(1e-20, 10.0, 1e-6, &mut nicil.new_state())
        .unwrap();
    assert!((low.zeta - 1.2e-17).abs() < 1e-3 * 1.2e-17, "{}", low.zeta);
    let high = nicil
        .update(1e-6, 100.0, 1.0, &mut nicil.new_state())
        .unwrap();
    assert!(
        (high.zeta - 1.1e-22).abs() < 1e-6 * 1.1e-22,
        "{}",
        high.zeta
    );
    let const_zeta = default()
        .update(1e-6, 100.0, 1.0, &mut default().new_state())
        .unwrap();
    assert!(high.eta.ohm > 10.0 * const_zeta.eta.ohm);
}

/// NICIL's suggested initial state (`nden0`) converges at once at its own point.
#[test]
fn suggested_state_is_converged() {
    let nicil = default();
    let mut s = nicil.suggested_state();
    let o = nicil.update(1e-12, 100.0, 1e-3, &mut s).unwrap();
    assert_eq!(o.itry, -1);
    assert_eq!(o.diag.network_iterations, 1);
}

/// Spec §12: NICIL carried warm over a random (ρ, T, B) sweep accepts n_e,thermal = 0 in ~10 % of rows.
/// Here a random sweep carried row to row gives the cold-start thermal n_e in every row, and η_OR to 1e-8.
#[test]
fn random_warm_sweep_matches_cold() {
    let nicil = default();
    let mut seed = 2024u64;
    let mut uniform = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut warm = nicil.new_state();
    let (mut worst_ne, mut worst_eta, mut rows) = (0.0f64, 0.0f64, 0);
    for _ in 0..300 {
        let rho = 10f64.powf(-20.0 + 19.0 * uniform());
        let t = 10f64.powf(1.0 + 3.5 * uniform());
        let b = 10f64.powf(-6.0 + 6.0 * uniform());
        let w = nicil.update(rho, t, b, &mut warm).unwrap();
        let c = nicil.update(rho, t, b, &mut nicil.new_state()).unwrap();
        if !(w.converged && c.converged) {
            continue;
        }
        rows += 1;
        if c.n_e_thermal > 0.0 {
            worst_ne = worst_ne.max((w.n_e_thermal - c.n_e_thermal).abs() / c.n_e_thermal);
        } else {
            assert_eq!(w.n_e_thermal, 0.0);
        }
        worst_eta = worst_eta.max((w.eta.ohm - c.eta.ohm).abs() / c.eta.ohm);
    }
    eprintln!("{rows} rows: worst thermal n_e {worst_ne:.1e} (tol 1e-12), η_OR {worst_eta:.1e} (tol 1e-8)");
    assert!(worst_ne <= 1e-12 && worst_eta <= 1e-8);
}

/// The flat `nden` form (NICIL's layout) gives the same results and states as `Ionisation`.
#[test]
fn flat_nden_states_match_ionisation() {
    for na in [1, 10] {
        let nicil = Nicil::new(Config {
            na,
            ..Config::default()
        })
        .unwrap();
        assert_eq!(nicil.nden_len(), 11 + 2 * na);
        let rho: Vec<f64> = (0..40)
            .map(|i| 10f64.powf(-20.0 + 0.5 * i as f64))
            .collect();
        let t: Vec<f64> = rho.iter().map(|r| 10.0 + 3e9 * r.powf(0.5)).collect();
        let b: Vec<f64> = rho
            .iter()
            .map(|r| 1e-3 * (r / 1e-20f64).powf(0.3))
            .collect();
        let mut flat = vec![0.0; nicil.nden_len() * rho.len()];
        let batch = nicil.update_batch_nden(&rho, &t, &b, &mut flat);
        for i in 0..rho.len() {
            let mut s = nicil.new_state();
            let o = nicil.update(rho[i], t[i], b[i], &mut s);
            assert_eq!(o, batch[i]);
            let chunk = &flat[i * nicil.nden_len()..(i + 1) * nicil.nden_len()];
            assert_eq!(&chunk[..chunk.len() - 1], &s.network[..]);
            assert_eq!(chunk[chunk.len() - 1], s.n_e_thermal);
        }
        let mut short = vec![0.0; 3];
        assert!(matches!(
            nicil.update_nden(1e-12, 20.0, 1e-3, &mut short),
            Err(NicilError::StateSize { .. })
        ));
    }
}

/// Ten bins of one radius (radii passed in, equal mass shares) are one grain population split in ten:
/// the grain–grain recombination and charge-transfer terms of the MRN network must then reproduce the
/// single-size result.
#[test]
fn identical_bins_reproduce_a_single_grain_size() {
    let one = default();
    let ten = Nicil::new(Config {
        na: 10,
        a_grain: Some(vec![1e-5; 10]),
        ..Config::default()
    })
    .unwrap();
    let mut worst: f64 = 0.0;
    for &(rho, t, b) in &[
        (1e-18, 10.0, 1e-5),
        (1e-14, 15.0, 1e-4),
        (1e-10, 60.0, 1e-2),
        (1e-7, 300.0, 0.3),
        (1e-3, 30.0, 10.0),
    ] {
        let a = one.update(rho, t, b, &mut one.new_state()).unwrap();
        let mut s = ten.new_state();
        let c = ten.update(rho, t, b, &mut s).unwrap();
        // n_e is a sum of charges of both signs: rounding in the grain charges reaches it as ε κ_e,
        // κ_e = (Σ ions + Σ (n_G+ + n_G−))/n_e (up to 1e8 at ρ = 1e-3, where the grains hold the charge).
        let charges: f64 = s.network.iter().sum();
        let tol = 1e-8f64.max(10.0 * f64::EPSILON * charges / c.n_e);
        for (x, y) in [
            (a.eta.ohm, c.eta.ohm),
            (a.eta.ambi, c.eta.ambi),
            (a.sigma_p, c.sigma_p),
            (a.zbar, c.zbar),
        ] {
            worst = worst.max((x - y).abs() / x.abs().max(1e-300) / tol);
        }
        let gp: Vec<f64> = (0..10).map(|j| s.network[2 * j]).collect();
        assert!(
            gp.iter().all(|g| (g - gp[0]).abs() <= 1e-9 * gp[0].abs()),
            "bins differ: {gp:?}"
        );
    }
    eprintln!("ten identical bins vs one size: worst difference {worst:.2} of max(1e-8, 10 ε κ_e)");
    assert!(worst < 1.0);
}

/// Sources switched off are not computed: without cosmic rays ζ = 0 and the network is empty; below
/// every Saha threshold there is then no carrier at all, which is counted (η = 0 as in NICIL).
#[test]
fn ionisation_sources_switch_off() {
    let thermal_only = Nicil::new(Config {
        ion_rays: false,
        ..Config::default()
    })
    .unwrap();
    let mut s = thermal_only.new_state();
    let hot = thermal_only.update(1e-10, 1500.0, 0.1, &mut s).unwrap();
    assert_eq!(hot.zeta, 0.0);
    assert_eq!(hot.n_e, hot.n_e_thermal);
    assert!(s.network.iter().all(|&v| v == 0.0));
    let cold = thermal_only.update(1e-10, 100.0, 0.1, &mut s).unwrap();
    assert_eq!((cold.n_e, cold.eta.ohm), (0.0, 0.0));
    assert_eq!(cold.diag.no_charge_carriers, 1);
    let cr_only = Nicil::new(Config {
        ion_thermal: false,
        ..Config::default()
    })
    .unwrap();
    let o = cr_only
        .update(1e-10, 1500.0, 0.1, &mut cr_only.new_state())
        .unwrap();
    assert_eq!(o.n_e_thermal, 0.0);
    assert!(o.n_e_cr > 0.0 && o.eta.ohm > hot.eta.ohm);
}

/// The embedding calls give what `update` gives, bit for bit: `update_into` (result written in place),
/// `update_with` (caller-owned workspace, no thread-local) and the η-only `eta`, warm and cold.
#[test]
fn embedding_calls_agree_with_update() {
    for na in [1usize, 10] {
        let nicil = Nicil::new(Config {
            na,
            ..Config::default()
        })
        .unwrap();
        let mut ws = nicil::Workspace::default();
        let (mut s1, mut s2, mut s3, mut s4) = (
            nicil.new_state(),
            nicil.new_state(),
            nicil.new_state(),
            nicil.new_state(),
        );
        let mut out = nicil::Output::default();
        for &(rho, t, b) in &[(1e-18, 10.0, 1e-5), (1e-12, 30.0, 1e-3), (1e-7, 900.0, 0.3)] {
            let want = nicil.update(rho, t, b, &mut s1).unwrap();
            nicil.update_into(rho, t, b, &mut s2, &mut out).unwrap();
            assert_eq!(out, want);
            nicil
                .update_with(&mut ws, rho, t, b, &mut s3, &mut out)
                .unwrap();
            assert_eq!(out, want);
            assert_eq!(nicil.eta(rho, t, b, &mut s4).unwrap(), want.eta);
            assert_eq!(s1, s2);
            assert_eq!(s1, s3);
        }
    }
}

/// Every call kind has a flat-`nden` form (issue 12: a per-particle state that is a flat slice for every
/// call kind): each must give the same output and the same state, bit for bit, as its `Ionisation`
/// form, for one grain size and MRN, warm (a second call from the first's state) and with caller-given
/// dust fractions.
#[test]
fn flat_state_calls_match_the_ionisation_calls() {
    use nicil::{Output, Workspace};
    for na in [1usize, 10] {
        let nicil = Nicil::new(Config {
            na,
            ..Config::default()
        })
        .unwrap();
        let dusty = Nicil::new(Config {
            na,
            use_fdg_in: true,
            ..Config::default()
        })
        .unwrap();
        let fdg = vec![0.01 / na as f64; na];
        let same = |s: &nicil::Ionisation, flat: &[f64]| {
            assert_eq!(&flat[..flat.len() - 1], &s.network[..]);
            assert_eq!(flat[flat.len() - 1].to_bits(), s.n_e_thermal.to_bits());
        };
        let mut ws = Workspace::default();
        for &(rho, t, b) in &[(1e-18, 15.0, 1e-5), (1e-12, 60.0, 1e-2), (1e-6, 1.5e3, 1.0)] {
            let mut s = nicil.new_state();
            let mut flat = vec![0.0; nicil.nden_len()];
            let mut out = Output::default();
            for _ in 0..2 {
                let o = nicil.update(rho, t, b, &mut s).unwrap();
                nicil
                    .update_nden_with(&mut ws, rho, t, b, &mut flat, &mut out)
                    .unwrap();
                assert_eq!(o, out, "update_nden_with, na = {na}, ρ = {rho:e}");
                same(&s, &flat);
                let o = nicil.update_ionisation(1.01 * rho, t, &mut s).unwrap();
                let f = nicil
                    .update_ionisation_nden(1.01 * rho, t, &mut flat)
                    .unwrap();
                assert_eq!(o, f, "update_ionisation_nden, na = {na}, ρ = {rho:e}");
                same(&s, &flat);
                let o = nicil.coefficients(1.01 * rho, t, b, &mut s).unwrap();
                let f = nicil
                    .coefficients_nden(1.01 * rho, t, b, &mut flat)
                    .unwrap();
                assert_eq!(o, f, "coefficients_nden, na = {na}, ρ = {rho:e}");
                same(&s, &flat);
            }
            let mut s = dusty.new_state();
            let mut flat = vec![0.0; dusty.nden_len()];
            let o = dusty.update_with_dust(rho, t, b, &fdg, &mut s).unwrap();
            let f = dusty
                .update_with_dust_nden(rho, t, b, &fdg, &mut flat)
                .unwrap();
            assert_eq!(o, f, "update_with_dust_nden, na = {na}, ρ = {rho:e}");
            same(&s, &flat);
        }
        let mut short = vec![0.0; 3];
        assert!(matches!(
            nicil.coefficients_nden(1e-12, 20.0, 1e-3, &mut short),
            Err(NicilError::StateSize { .. })
        ));
    }
}
