//! The C ABI called from Rust: every path agrees with the `nicil` library and every error is a code and
//! a message.
use nicil::{Config, Nicil};
use nicil_capi::*;
use std::ffi::{CStr, CString};
use std::ptr;

fn last_error() -> String {
    unsafe { CStr::from_ptr(nicil_last_error_message()) }
        .to_str()
        .unwrap()
        .to_string()
}

fn handle(toml: Option<&str>) -> *mut NicilHandle {
    let mut h = ptr::null_mut();
    let rc = match toml {
        None => nicil_new_default(&mut h),
        Some(t) => {
            let c = CString::new(t).unwrap();
            nicil_new_from_toml(c.as_ptr(), &mut h)
        }
    };
    assert_eq!(rc, NICIL_OK, "{}", last_error());
    assert!(!h.is_null());
    h
}

/// The `baro` sweep of the reference README: ρ = 10^(−22+0.1 i), T = T_M(ρ), B = B_U(ρ).
fn baro() -> Vec<(f64, f64, f64)> {
    (0..=220)
        .map(|i| {
            let rho = 10f64.powf(-22.0 + 0.1 * i as f64);
            let n = rho / (2.38095236 * 1.67262158e-24);
            let t = 10.0
                * (1.0 + (n / 1e11).powf(0.8)).sqrt()
                * (1.0 + n / 1e16).powf(-0.3)
                * (1.0 + n / 1e21).powf(0.56667);
            (rho, t, 1.43e-7 * n.sqrt())
        })
        .collect()
}

#[test]
fn update_matches_the_library_bit_for_bit_cold_and_warm() {
    for toml in [
        None,
        Some("na = 10"),
        Some("zeta_cgs = 1e-16\nuse_hall = false"),
        // No network: the C state keeps one double, the library's flat state none.
        Some("eta_constant = true"),
    ] {
        let h = handle(toml);
        let cfg = toml.map_or(Config::default(), |t| Config::from_toml_str(t).unwrap());
        let lib = Nicil::new(cfg).unwrap();
        let size = nicil_state_size(h);
        assert_eq!(size, lib.new_state().network.len() + 1);
        let mut warm_c = vec![0.0; size];
        let mut warm_r = lib.new_state();
        for (rho, t, b) in baro() {
            let mut st = vec![0.0; size];
            let (mut eta, mut out) = (NicilEta::default(), NicilOutput::default());
            assert_eq!(
                nicil_update(h, rho, t, b, st.as_mut_ptr(), size, &mut eta, &mut out),
                NICIL_OK
            );
            let mut s = lib.new_state();
            let o = lib.update(rho, t, b, &mut s).unwrap();
            assert_eq!(NicilEta::from(o.eta), eta);
            assert_eq!(NicilOutput::from(&o), out);
            assert_eq!(&st[..size - 1], &s.network[..]);
            assert_eq!(st[size - 1], s.n_e_thermal);
            let mut e2 = NicilEta::default();
            assert_eq!(
                nicil_update(
                    h,
                    rho,
                    t,
                    b,
                    warm_c.as_mut_ptr(),
                    size,
                    &mut e2,
                    ptr::null_mut()
                ),
                NICIL_OK
            );
            let o2 = lib.update(rho, t, b, &mut warm_r).unwrap();
            assert_eq!(NicilEta::from(o2.eta), e2);
        }
        nicil_free(h);
    }
}

#[test]
fn three_modes_match_the_library() {
    let h = handle(None);
    let lib = Nicil::new(Config::default()).unwrap();
    let size = nicil_state_size(h);
    let (rho, t, b) = (1e-14, 30.0, 1e-4);
    let mut st = vec![0.0; size];
    let mut ion = NicilIonisation::default();
    assert_eq!(
        nicil_update_ionisation(h, rho, t, st.as_mut_ptr(), size, &mut ion),
        NICIL_OK
    );
    let mut s = lib.new_state();
    let r = lib.update_ionisation(rho, t, &mut s).unwrap();
    assert_eq!(ion.n_e, r.n_e);
    assert_eq!(ion.itry, r.itry);
    let mut eta = NicilEta::default();
    assert_eq!(
        nicil_coefficients(
            h,
            rho,
            t,
            b,
            st.as_mut_ptr(),
            size,
            &mut eta,
            ptr::null_mut()
        ),
        NICIL_OK
    );
    let o = lib.coefficients(rho, t, b, &mut s).unwrap();
    assert_eq!(NicilEta::from(o.eta), eta);
    assert!(eta.ohm > 0.0);
    let mut sug = vec![0.0; size];
    assert_eq!(nicil_suggested_state(h, sug.as_mut_ptr(), size), NICIL_OK);
    let s0 = lib.suggested_state();
    assert_eq!(&sug[..size - 1], &s0.network[..]);
    nicil_free(h);
}

#[test]
fn batch_matches_single_calls_and_reports_bad_points() {
    let h = handle(None);
    let size = nicil_state_size(h);
    let pts = baro();
    let mut rho: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let t: Vec<f64> = pts.iter().map(|p| p.1).collect();
    let b: Vec<f64> = pts.iter().map(|p| p.2).collect();
    rho[7] = -1.0;
    let n = rho.len();
    let mut states = vec![0.0; n * size];
    let (mut eo, mut eh, mut ea) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let mut status = vec![-1; n];
    let mut failed = 0usize;
    let rc = nicil_update_batch(
        h,
        n,
        rho.as_ptr(),
        t.as_ptr(),
        b.as_ptr(),
        states.as_mut_ptr(),
        eo.as_mut_ptr(),
        eh.as_mut_ptr(),
        ea.as_mut_ptr(),
        status.as_mut_ptr(),
        &mut failed,
    );
    assert_eq!(rc, NICIL_ERR_INVALID_INPUT);
    assert_eq!(failed, 1);
    assert!(last_error().contains("point 7"), "{}", last_error());
    assert!(last_error().contains("rho = -1"), "{}", last_error());
    assert!(
        last_error().contains("density must be > 0"),
        "{}",
        last_error()
    );
    for i in 0..n {
        let mut st = vec![0.0; size];
        let mut eta = NicilEta::default();
        let rc = nicil_update(
            h,
            rho[i],
            t[i],
            b[i],
            st.as_mut_ptr(),
            size,
            &mut eta,
            ptr::null_mut(),
        );
        assert_eq!(rc, status[i]);
        if rc == NICIL_OK {
            assert_eq!((eo[i], eh[i], ea[i]), (eta.ohm, eta.hall, eta.ambi));
            assert_eq!(&states[i * size..(i + 1) * size], &st[..]);
        }
    }
    nicil_free(h);
}

#[test]
fn errors_are_codes_with_messages_naming_the_value() {
    let h = handle(None);
    let size = nicil_state_size(h);
    let mut st = vec![0.0; size];
    let mut eta = NicilEta::default();
    let rc = nicil_update(
        h,
        0.0,
        10.0,
        1e-3,
        st.as_mut_ptr(),
        size,
        &mut eta,
        ptr::null_mut(),
    );
    assert_eq!(rc, NICIL_ERR_INVALID_INPUT);
    let lib = Nicil::new(Config::default()).unwrap();
    let want = lib
        .update(0.0, 10.0, 1e-3, &mut lib.new_state())
        .unwrap_err();
    assert_eq!(last_error(), want.to_string());
    assert!(
        last_error().starts_with("invalid input rho = 0"),
        "{}",
        last_error()
    );
    let rc = nicil_update(
        h,
        1e-12,
        f64::NAN,
        1e-3,
        st.as_mut_ptr(),
        size,
        &mut eta,
        ptr::null_mut(),
    );
    assert_eq!(rc, NICIL_ERR_INVALID_INPUT);
    assert!(last_error().contains("T = NaN"), "{}", last_error());
    let rc = nicil_update(
        h,
        1e-12,
        10.0,
        1e-3,
        st.as_mut_ptr(),
        size - 1,
        &mut eta,
        ptr::null_mut(),
    );
    assert_eq!(rc, NICIL_ERR_STATE_SIZE);
    assert!(
        last_error().contains(&format!("needs {size}")),
        "{}",
        last_error()
    );
    let rc = nicil_update(
        ptr::null(),
        1e-12,
        10.0,
        1e-3,
        st.as_mut_ptr(),
        size,
        &mut eta,
        ptr::null_mut(),
    );
    assert_eq!(rc, NICIL_ERR_NULL);
    assert!(last_error().contains("handle"));
    assert_eq!(nicil_state_size(ptr::null()), 0);

    let mut bad = ptr::null_mut();
    let c = CString::new("fdg = 1.5").unwrap();
    assert_eq!(nicil_new_from_toml(c.as_ptr(), &mut bad), NICIL_ERR_CONFIG);
    assert!(bad.is_null());
    assert!(
        last_error().contains("fdg") && last_error().contains("1.5"),
        "{}",
        last_error()
    );
    let c = CString::new("no_such_key = 1").unwrap();
    assert_eq!(nicil_new_from_toml(c.as_ptr(), &mut bad), NICIL_ERR_CONFIG);
    assert!(last_error().contains("no_such_key"), "{}", last_error());
    let c = CString::new("/nonexistent/nicil.toml").unwrap();
    assert_eq!(nicil_new_from_file(c.as_ptr(), &mut bad), NICIL_ERR_IO);
    assert!(last_error().contains("/nonexistent/nicil.toml"));
    assert_eq!(nicil_new_from_toml(ptr::null(), &mut bad), NICIL_ERR_NULL);

    let mut buf = [0 as std::ffi::c_char; 8];
    let full = nicil_last_error_copy(buf.as_mut_ptr(), buf.len());
    assert_eq!(full, last_error().len());
    let short = unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap();
    assert_eq!(short, &last_error()[..7]);
    for code in 0..=12 {
        assert!(!unsafe { CStr::from_ptr(nicil_error_string(code)) }
            .to_bytes()
            .is_empty());
    }
    nicil_free(h);
}

#[test]
fn config_from_file_and_toml_agree() {
    let dir = std::env::temp_dir().join(format!("nicil-capi-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("c.toml");
    std::fs::write(&path, "na = 10\nfdg = 0.02\n").unwrap();
    let p = CString::new(path.to_str().unwrap()).unwrap();
    let mut hf = ptr::null_mut();
    assert_eq!(nicil_new_from_file(p.as_ptr(), &mut hf), NICIL_OK);
    let ht = handle(Some("na = 10\nfdg = 0.02\n"));
    assert_eq!(nicil_state_size(hf), 31);
    assert_eq!(nicil_bins(hf), 10);
    let mut s1 = vec![0.0; 31];
    let mut s2 = vec![0.0; 31];
    let (mut e1, mut e2) = (NicilEta::default(), NicilEta::default());
    nicil_update(
        hf,
        1e-13,
        20.0,
        1e-3,
        s1.as_mut_ptr(),
        31,
        &mut e1,
        ptr::null_mut(),
    );
    nicil_update(
        ht,
        1e-13,
        20.0,
        1e-3,
        s2.as_mut_ptr(),
        31,
        &mut e2,
        ptr::null_mut(),
    );
    assert_eq!(e1, e2);
    let mut g = vec![0.0; 30];
    assert_eq!(
        nicil_grain_densities(hf, 1e-13, 20.0, s1.as_ptr(), 31, g.as_mut_ptr(), 30),
        NICIL_OK
    );
    assert!(g.iter().all(|&x| x >= 0.0) && g[1] > 0.0);
    assert_eq!(
        nicil_grain_densities(hf, 1e-13, 20.0, s1.as_ptr(), 31, g.as_mut_ptr(), 29),
        NICIL_ERR_BUFFER
    );
    nicil_free(hf);
    nicil_free(ht);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn timestep_heating_and_drift_helpers_match_the_library() {
    let h = handle(None);
    let lib = Nicil::new(Config::default()).unwrap();
    let eta = NicilEta {
        ohm: 1e18,
        hall: -3e17,
        ambi: 2e19,
    };
    let mut dt = NicilTimesteps::default();
    assert_eq!(nicil_timesteps(h, &eta, 1e14, &mut dt), NICIL_OK);
    let r = lib.timesteps(&eta.into(), 1e14);
    assert_eq!((dt.ohm, dt.hall, dt.ambi), (r.ohm, r.hall, r.ambi));
    assert_eq!(
        nicil_timesteps(h, &eta, 0.0, &mut dt),
        NICIL_ERR_INVALID_INPUT
    );
    assert!(last_error().contains("h = 0e0"));
    let (j, b, v) = ([1.0, 2.0, 3.0], [0.5, -1.0, 2.0], [1.0, 0.0, 0.0]);
    let mut dudt = 0.0;
    assert_eq!(
        nicil_heating_rate(&eta, j.as_ptr(), b.as_ptr(), 1e-12, &mut dudt),
        NICIL_OK
    );
    assert_eq!(dudt, nicil::heating::heating_rate(&eta.into(), j, b, 1e-12));
    assert_eq!(
        nicil_heating_rate(&eta, j.as_ptr(), b.as_ptr(), -1.0, &mut dudt),
        NICIL_ERR_INVALID_INPUT
    );
    let (mut vh, mut va, mut vi) = ([0.0; 3], [0.0; 3], [0.0; 3]);
    assert_eq!(
        nicil_drift_velocities(
            &eta,
            j.as_ptr(),
            b.as_ptr(),
            vh.as_mut_ptr(),
            va.as_mut_ptr()
        ),
        NICIL_OK
    );
    assert_eq!((vh, va), nicil::drift::drift_velocities(&eta.into(), j, b));
    assert_eq!(
        nicil_ion_velocity(&eta, v.as_ptr(), j.as_ptr(), b.as_ptr(), vi.as_mut_ptr()),
        NICIL_OK
    );
    assert_eq!(vi, nicil::drift::ion_velocity(&eta.into(), v, j, b));
    let jn = [f64::INFINITY, 0.0, 0.0];
    assert_eq!(
        nicil_heating_rate(&eta, jn.as_ptr(), b.as_ptr(), 1.0, &mut dudt),
        NICIL_ERR_INVALID_INPUT
    );
    assert!(last_error().contains("J[0] = inf"), "{}", last_error());
    nicil_free(h);
}

#[test]
fn one_handle_is_shared_by_threads() {
    let h = handle(None) as usize;
    let lib = Nicil::new(Config::default()).unwrap();
    let pts = baro();
    std::thread::scope(|s| {
        for k in 0..4 {
            let pts = &pts;
            let lib = &lib;
            s.spawn(move || {
                let h = h as *const NicilHandle;
                let size = nicil_state_size(h);
                let mut st = vec![0.0; size];
                let mut ls = lib.new_state();
                for &(rho, t, b) in pts.iter().skip(k).step_by(3) {
                    let mut eta = NicilEta::default();
                    assert_eq!(
                        nicil_update(
                            h,
                            rho,
                            t,
                            b,
                            st.as_mut_ptr(),
                            size,
                            &mut eta,
                            ptr::null_mut()
                        ),
                        NICIL_OK
                    );
                    assert_eq!(
                        NicilEta::from(lib.update(rho, t, b, &mut ls).unwrap().eta),
                        eta
                    );
                }
            });
        }
    });
    nicil_free(h as *mut NicilHandle);
}

#[test]
fn dust_fractions_passed_in_match_the_library() {
    let toml = "use_fdg_in = true\nna = 3";
    let h = handle(Some(toml));
    let lib = Nicil::new(Config::from_toml_str(toml).unwrap()).unwrap();
    let size = nicil_state_size(h);
    let fdg = [0.002, 0.004, 0.001];
    let mut st = vec![0.0; size];
    let mut eta = NicilEta::default();
    let rc = nicil_update_with_dust(
        h,
        1e-13,
        25.0,
        1e-3,
        fdg.as_ptr(),
        3,
        st.as_mut_ptr(),
        size,
        &mut eta,
        ptr::null_mut(),
    );
    assert_eq!(rc, NICIL_OK, "{}", last_error());
    let mut s = lib.new_state();
    let o = lib
        .update_with_dust(1e-13, 25.0, 1e-3, &fdg, &mut s)
        .unwrap();
    assert_eq!(NicilEta::from(o.eta), eta);
    let rc = nicil_update_with_dust(
        h,
        1e-13,
        25.0,
        1e-3,
        fdg.as_ptr(),
        2,
        st.as_mut_ptr(),
        size,
        &mut eta,
        ptr::null_mut(),
    );
    assert_eq!(rc, NICIL_ERR_DUST_FRACTION);
    assert!(
        last_error().contains("one fraction per bin"),
        "{}",
        last_error()
    );
    nicil_free(h);
}
