"""pytest suite of the nicil Python module.

Compared against the Rust library itself: the CSV of the cargo example `baro` (path in the environment
variable NICIL_RUST_BARO_CSV, set by examples/run.sh) must agree to 1e-12 relative, and against the C ABI
of the same library loaded with ctypes (NICIL_CAPI_LIB, the shared library) for the full output; and
against the original NICIL's tight-tolerance table (data/reference/v2_baro_tight.csv) by the reference README's rule
for eta_OR.
"""
import ctypes
import math
import os
import pathlib

import numpy as np
import pytest

import nicil

ROOT = pathlib.Path(__file__).resolve().parents[2]
MU0, M_P = 2.38095236, 1.67262158e-24


def baro():
    i = np.arange(221)
    rho = 10.0 ** (-22.0 + 0.1 * i)
    n = rho / (MU0 * M_P)
    T = 10.0 * np.sqrt(1.0 + (n / 1e11) ** 0.8) * (1.0 + n / 1e16) ** -0.3 * (1.0 + n / 1e21) ** 0.56667
    return rho, T, 1.43e-7 * np.sqrt(n)


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    m = np.maximum(np.abs(a), np.abs(b))
    return np.where(m == 0, 0.0, np.abs(a - b) / np.where(m == 0, 1.0, m))


def read_csv(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h: data[:, k] for k, h in enumerate(header)}


@pytest.fixture(scope="module")
def rust_csv():
    p = os.environ.get("NICIL_RUST_BARO_CSV")
    if not p:
        pytest.skip("NICIL_RUST_BARO_CSV not set (examples/run.sh sets it)")
    return read_csv(p)


def test_eta_matches_the_rust_example(rust_csv):
    rho, T, B = rust_csv["rho"], rust_csv["T"], rust_csv["B"]
    eo, eh, ea = nicil.eta(rho, T, B)
    for got, want in [(eo, rust_csv["eta_ohm"]), (eh, rust_csv["eta_hall"]), (ea, rust_csv["eta_ambi"])]:
        assert rel(got, want).max() <= 1e-12


class CApi:
    """The same library through its C ABI (ctypes), for an independent full-output check."""

    class Eta(ctypes.Structure):
        _fields_ = [("ohm", ctypes.c_double), ("hall", ctypes.c_double), ("ambi", ctypes.c_double)]

    def __init__(self, path):
        self.lib = ctypes.CDLL(path)
        self.lib.nicil_state_size.restype = ctypes.c_size_t
        self.lib.nicil_last_error_message.restype = ctypes.c_char_p
        self.h = ctypes.c_void_p()
        assert self.lib.nicil_new_default(ctypes.byref(self.h)) == 0
        self.n = self.lib.nicil_state_size(self.h)
        self.lib.nicil_update.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                          ctypes.POINTER(ctypes.c_double), ctypes.c_size_t,
                                          ctypes.POINTER(CApi.Eta), ctypes.c_void_p]

    def eta(self, rho, T, B):
        state = (ctypes.c_double * self.n)()
        e = CApi.Eta()
        rc = self.lib.nicil_update(self.h, rho, T, B, state, self.n, ctypes.byref(e), None)
        assert rc == 0, self.lib.nicil_last_error_message()
        return e.ohm, e.hall, e.ambi, list(state)


@pytest.fixture(scope="module")
def capi():
    p = os.environ.get("NICIL_CAPI_LIB")
    if not p:
        pytest.skip("NICIL_CAPI_LIB not set (examples/run.sh sets it)")
    return CApi(p)


def test_eta_and_ionisation_match_the_c_abi(capi):
    rho, T, B = baro()
    d = nicil.ionisation(rho, T, B)
    for k in range(0, 221, 7):
        eo, eh, ea, state = capi.eta(rho[k], T[k], B[k])
        assert (d["eta_ohm"][k], d["eta_hall"][k], d["eta_ambi"][k]) == (eo, eh, ea)
        # state = (n_G+, n_G-, 10 network ions, thermal n_e); the dict's grains and n_e_thermal come from it
        assert d["n_gpos_1"][k] == state[0] and d["n_gneg_1"][k] == state[1]
        assert d["n_e_thermal"][k] == state[-1]


def test_eta_ohm_matches_the_original_nicil_tight_table():
    ref = read_csv(ROOT / "data" / "reference" / "v2_baro_tight.csv")
    eo, _, _ = nicil.eta(ref["rho_cgs"], ref["T_K"], ref["B_G"])
    ok = (ref["converged"] == 1) & (ref["itry"] != 262)
    assert ok.sum() > 200
    assert rel(eo[ok], ref["eta_ohm"][ok]).max() < 1e-6


def test_broadcasting_and_shapes():
    rho = np.logspace(-18, -8, 6).reshape(2, 3)
    eo, eh, ea = nicil.eta(rho, 30.0, 1e-3)
    assert eo.shape == eh.shape == ea.shape == (2, 3)
    scalar = nicil.eta(1e-12, 30.0, 1e-3)
    assert all(np.ndim(x) == 0 for x in scalar)
    # cold start: a point's value does not depend on its neighbours or order
    e1 = nicil.eta(rho.ravel(), 30.0, 1e-3)[0]
    e2 = nicil.eta(rho.ravel()[::-1], 30.0, 1e-3)[0][::-1]
    assert np.array_equal(e1, e2)
    assert np.array_equal(e1.reshape(2, 3), eo)
    assert nicil.eta([], [], [])[0].shape == (0,)


def test_ionisation_breakdown_is_consistent():
    rho, T, B = baro()
    d = nicil.ionisation(rho, T, B, na=10)
    ions = ["H3p", "HCOp", "O2p", "Hp", "Hep", "Cp", "Op", "Sip", "Sp", "Mgp", "H2p", "Kp", "Nap"]
    for k in ["n_e", "n_e_thermal", "n_e_CR", "sigma_O", "sigma_H", "sigma_P", "Zbar_grain", "zeta", "itry",
              "converged"] + ["n_" + i for i in ions] + [f"n_g{c}_{j}" for c in ("pos", "neu", "neg") for j in range(1, 11)]:
        assert k in d and d[k].shape == rho.shape, k
    assert "n_gpos_11" not in d
    np.testing.assert_allclose(d["n_e"], d["n_e_thermal"] + d["n_e_CR"], rtol=1e-14)
    # eta_OR = c^2 / (4 pi sigma_O) with NICIL's constants
    np.testing.assert_allclose(d["eta_ohm"], 2.997924e10**2 / 12.5663706144 / d["sigma_O"], rtol=1e-12)
    assert d["converged"].all()
    assert (d["zeta"] == 1.2e-17).all()
    # eta from ionisation() is eta()
    eo, eh, ea = nicil.eta(rho, T, B, na=10)
    assert np.array_equal(eo, d["eta_ohm"]) and np.array_equal(ea, d["eta_ambi"])


def test_configuration_keywords_take_effect():
    rho, T, B = baro()
    eo, eh, ea = nicil.eta(rho, T, B, use_hall=False)
    assert (eh == 0).all() and (eo > 0).all()
    eo, eh, ea = nicil.eta(rho, T, B, eta_constant=True, eta_const_type=3)
    assert (eo == 0.1).all() and (eh == -0.5).all() and (ea == 0.01).all()
    z = nicil.ionisation(1e-14, 20.0, 1e-4, zeta_cgs=1e-16)
    assert z["zeta"] == 1e-16
    assert nicil.check_config(na=10) == 10


def test_bad_points_raise_nicil_error_with_the_message():
    with pytest.raises(nicil.NicilError, match=r"point 1: invalid input rho = 0(e0|\.0): density must be > 0"):
        nicil.eta([1e-12, 0.0], 20.0, 1e-3)
    with pytest.raises(nicil.NicilError, match=r"T = -1(e0|\.0)"):
        nicil.eta(1e-12, -1.0, 1e-3)
    with pytest.raises(nicil.NicilError, match=r"B = NaN"):
        nicil.ionisation(1e-12, 20.0, math.nan)
    with pytest.raises(ValueError):  # NicilError is a ValueError
        nicil.eta(-1.0, 20.0, 1e-3)


def test_bad_configuration_raises_config_error_naming_the_key():
    with pytest.raises(nicil.ConfigError, match=r"1\.5 for `fdg`"):
        nicil.eta(1e-12, 20.0, 1e-3, fdg=1.5)
    with pytest.raises(nicil.ConfigError, match="no_such_key"):
        nicil.eta(1e-12, 20.0, 1e-3, no_such_key=1)
    with pytest.raises(nicil.ConfigError, match="`na`"):
        nicil.eta(1e-12, 20.0, 1e-3, na="ten")
    with pytest.raises(TypeError, match="zeta_cgs"):
        nicil.eta(1e-12, 20.0, 1e-3, zeta_cgs=object())


def test_library_cold_calls_equal_the_module_functions():
    rho, T, B = baro()
    lib = nicil.Nicil(na=10)
    assert lib.bins == 10 and lib.nden_len == 11 + 2 * 10
    for got, want in zip(lib.eta(rho, T, B), nicil.eta(rho, T, B, na=10)):
        assert np.array_equal(got, want)
    d, want = lib.ionisation(rho, T, B), nicil.ionisation(rho, T, B, na=10)
    assert d.keys() == want.keys()
    for k in d:
        assert np.array_equal(d[k], want[k]), k


def test_warm_state_is_the_solution_and_restarts_from_it():
    rho, T, B = baro()
    lib = nicil.Nicil()
    state = lib.new_state(rho.size)
    assert state.shape == (rho.size, lib.nden_len) and (state == 0).all()
    cold = lib.ionisation(rho, T, B, state)
    # the state now holds each point's solution: grains (+, -) first, thermal n_e last
    assert np.array_equal(state[:, 0], cold["n_gpos_1"]) and np.array_equal(state[:, 1], cold["n_gneg_1"])
    assert np.array_equal(state[:, -1], cold["n_e_thermal"])
    # a step later: rho and T moved by ~1 %; warm from the old solution = cold at the new point, to the
    # solver's tolerance (NRtol = 1e-8 on the unknowns; eta is a smooth function of them: allow 1e-6)
    rho2, T2 = rho * 1.01, T * (1 - 0.007)
    warm = lib.eta(rho2, T2, B, state)
    ref = nicil.eta(rho2, T2, B)
    for w, c in zip(warm, ref):
        assert rel(w, c).max() < 1e-6
    assert not np.array_equal(state[:, 0], cold["n_gpos_1"])  # the rows were overwritten


def test_warm_state_broadcast_shape_and_bad_states():
    lib = nicil.Nicil()
    rho = np.logspace(-18, -8, 6).reshape(2, 3)
    state = lib.new_state(6)
    eo, _, _ = lib.eta(rho, 30.0, 1e-3, state)
    assert eo.shape == (2, 3)
    with pytest.raises(ValueError, match=r"state has shape \[5, 13\]; expected \(6, 13\)"):
        lib.eta(rho, 30.0, 1e-3, lib.new_state(5))
    with pytest.raises(ValueError, match="C-contiguous"):
        lib.eta(rho.ravel()[:3], 30.0, 1e-3, np.zeros((13, 3)).T)
    with pytest.raises(TypeError):
        lib.eta(rho, 30.0, 1e-3, np.zeros((6, 13), dtype=np.float32))
    with pytest.raises(nicil.ConfigError, match="`na`"):
        nicil.Nicil(na="ten")
