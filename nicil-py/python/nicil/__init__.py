"""nicil: non-ideal MHD coefficients (a Rust port of NICIL 2.1.1, Wurster 2016, 2021) over numpy arrays.

All quantities are cgs: rho [g cm^-3] (total, gas + dust), T [K], B [G], eta [cm^2 s^-1].
Configuration is passed as keyword arguments named as NICIL's parameters (the flat TOML keys), e.g.
``eta(rho, T, B, zeta_cgs=1e-16, na=10, use_hall=False)``. Every point starts from a cold state, so
each result depends on its own (rho, T, B) only. Points are evaluated in parallel.

For repeated calls (a particle code, a time series) build :class:`Nicil` once and keep a warm state:

    lib = nicil.Nicil(na=10)
    state = lib.new_state(rho.size)          # (N, nden_len) float64, cold
    eo, eh, ea = lib.eta(rho, T, B, state)   # each point starts from its row, which is overwritten

Errors raise :class:`NicilError` (a bad point: the message names the point index and value) or
:class:`ConfigError` (a bad keyword), both subclasses of ``ValueError``.
"""
import numpy as np

from ._native import ConfigError, NicilError
from . import _native

__all__ = ["Nicil", "eta", "ionisation", "check_config", "NicilError", "ConfigError"]


def _flat(rho, T, B):
    r, t, b = np.broadcast_arrays(
        np.asarray(rho, dtype=np.float64), np.asarray(T, dtype=np.float64), np.asarray(B, dtype=np.float64)
    )
    shape = r.shape
    flat = [np.ascontiguousarray(x).reshape(-1) for x in (r, t, b)]
    return shape, flat


def eta(rho, T, B, **config):
    """(eta_ohm, eta_hall, eta_ambi) [cm^2/s], each an array of the broadcast shape of rho, T, B."""
    shape, (r, t, b) = _flat(rho, T, B)
    return tuple(a.reshape(shape) for a in _native.eta(r, t, b, config))


def ionisation(rho, T, B, **config):
    """The full breakdown per point as a dict of arrays (broadcast shape), named as the reference tables:
    eta_ohm, eta_hall, eta_ambi, sigma_O, sigma_H, sigma_P [s^-1], rho_n, n_gas, n_H2, n_H, n_e,
    n_e_thermal, n_e_CR, n_H3p ... n_Nap (13 ions), n_gpos_j, n_gneu_j, n_gneg_j per grain bin,
    Zbar_grain, zeta, mu_n, itry, converged."""
    shape, (r, t, b) = _flat(rho, T, B)
    return {k: v.reshape(shape) for k, v in _native.ionisation(r, t, b, config).items()}


def check_config(**config):
    """Validates keyword configuration (raises ConfigError); returns the number of grain bins."""
    return _native.check_config(config)


class Nicil:
    """A configured library kept between calls (the configuration is checked and the solver's
    first-guess table built once), with optional warm states.

    ``state`` is a C-contiguous float64 array of shape (N, nden_len) for N = the broadcast size of
    rho, T, B (points in C order), from :meth:`new_state`; it is read as each point's starting
    solution and overwritten with its new one, so a point that moves a little between calls
    converges in one or two Newton steps. Without a state every point starts cold."""

    def __init__(self, **config):
        self._lib = _native.Library(config)

    @property
    def nden_len(self):
        """Length of one point's state (11 + 2 na; 0 with constant eta)."""
        return self._lib.nden_len

    @property
    def bins(self):
        """Number of grain bins."""
        return self._lib.bins

    def new_state(self, n):
        """A cold state for n points: zeros of shape (n, nden_len)."""
        return self._lib.new_state(int(n))

    def eta(self, rho, T, B, state=None):
        """(eta_ohm, eta_hall, eta_ambi) [cm^2/s] in the broadcast shape of rho, T, B."""
        shape, (r, t, b) = _flat(rho, T, B)
        return tuple(a.reshape(shape) for a in self._lib.eta(r, t, b, state))

    def ionisation(self, rho, T, B, state=None):
        """The breakdown of :func:`ionisation`, warm from ``state`` when given."""
        shape, (r, t, b) = _flat(rho, T, B)
        return {k: v.reshape(shape) for k, v in self._lib.ionisation(r, t, b, state).items()}
