"""The observers' steps in numba, for the compiled closed loop (:func:`flexarm._simkernel.run_loop`).

Each observer's ``step`` in Python (:mod:`.eso`, :mod:`.smo`,
:mod:`.super_twisting`) is the reference; the compiled steps here compute
the same numbers (``tests/test_observers.py`` checks them against each other
to round-off) so that a closed loop with an observer runs at the speed of the
linear one. An observer takes part when it has ``kernel_data() -> (kind,
par, state)``: an integer kind below, its parameters as rows of an array
(rows, N) and its initial state (rows, N).

Recorded per sample (``E``, (K+1, 2N)): the disturbance estimate d_hat (N m)
and an auxiliary signal: the ESO's rate estimate z2, the SMO's sliding
variable S, the super-twisting observer's rate estimate z1 (all rad/s).
"""

from __future__ import annotations

import numpy as np
from numba import njit

ESO_KIND = 1
SMO_KIND = 2
STO_KIND = 3
#: name of the auxiliary signal each kind records (rad/s)
AUX_NAMES = {ESO_KIND: "rate_estimate", SMO_KIND: "sliding_variable", STO_KIND: "rate_estimate"}


@njit(cache=True, inline="always")
def _sgn(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(cache=True, error_model="numpy")
def _eso_step(par, st, i, th, tau):
    """Rows of par: Ad (9, row-major), Bd (6, row-major, inputs [theta, tau]), P0."""
    z0, z1, z2 = st[0, i], st[1, i], st[2, i]
    z = (z0, z1, z2)
    out = np.empty(3)
    for r in range(3):
        s = par[3 * r, i] * z[0] + par[3 * r + 1, i] * z[1] + par[3 * r + 2, i] * z[2]
        s += par[9 + 2 * r, i] * th + par[10 + 2 * r, i] * tau
        out[r] = s
    st[0, i], st[1, i], st[2, i] = out[0], out[1], out[2]
    return par[15, i] * out[2], out[1]


@njit(cache=True, error_model="numpy")
def _smo_step(par, st, i, w, tau):
    """Rows of par: P0, a1, a2, K, p, filter coefficient, boundary layer phi, substeps, dt."""
    P0, a1, a2, Kg, p = par[0, i], par[1, i], par[2, i], par[3, i], par[4, i]
    fc, phi, ns, dt = par[5, i], par[6, i], int(par[7, i]), par[8, i]
    xi, dh = st[0, i], st[1, i]
    h = dt / ns
    inv_ns = 1.0 / ns
    fr_mean = 0.0
    for _ in range(ns):
        S = w - xi
        sw = min(max(S / phi, -1.0), 1.0) if phi > 0.0 else _sgn(S)
        fr = Kg * S + a1 * sw + a2 * abs(S) ** p * _sgn(S)
        fr_mean += fr * inv_ns
        xi = xi + h * (tau + fr) / P0
    dh = dh + fc * (fr_mean - dh)
    st[0, i], st[1, i] = xi, dh
    return dh, w - xi


@njit(cache=True, error_model="numpy")
def _sto_step(par, st, i, th, tau):
    """Rows of par: P0, L, l0, l1, l2, substeps, dt."""
    P0, L, l0, l1, l2, ns, dt = (
        par[0, i],
        par[1, i],
        par[2, i],
        par[3, i],
        par[4, i],
        int(par[5, i]),
        par[6, i],
    )
    acc = tau / P0
    z0, z1, z2 = st[0, i], st[1, i], st[2, i]
    h = dt / ns
    for _ in range(ns):
        e0 = z0 - th
        v0 = -l2 * L ** (1 / 3) * abs(e0) ** (2 / 3) * _sgn(e0) + z1
        e1 = z1 - v0
        v1 = -l1 * L**0.5 * abs(e1) ** 0.5 * _sgn(e1) + z2 + acc
        z0, z1, z2 = z0 + h * v0, z1 + h * v1, z2 + h * (-l0 * L * _sgn(z2 + acc - v1))
    st[0, i], st[1, i], st[2, i] = z0, z1, z2
    return P0 * z2, z1


@njit(cache=True, error_model="numpy")
def observer_step(kind, par, st, theta, theta_dot, tau, dh, aux):
    """One sample of observer ``kind`` on every joint; writes d_hat and aux (N,), updates st."""
    for i in range(theta.shape[0]):
        if kind == ESO_KIND:
            a, b = _eso_step(par, st, i, theta[i], tau[i])
        elif kind == SMO_KIND:
            a, b = _smo_step(par, st, i, theta_dot[i], tau[i])
        else:
            a, b = _sto_step(par, st, i, theta[i], tau[i])
        dh[i] = a
        aux[i] = b


def kernel_data_or_none(observer: object) -> tuple[int, np.ndarray, np.ndarray] | None:
    """(kind, par, state) of an observer the compiled loop knows, or None."""
    fn = getattr(observer, "kernel_data", None)
    if fn is None:
        return None
    kind, par, st = fn()
    return int(kind), np.ascontiguousarray(par, dtype=float), np.ascontiguousarray(st, dtype=float)


__all__ = [
    "AUX_NAMES",
    "ESO_KIND",
    "SMO_KIND",
    "STO_KIND",
    "kernel_data_or_none",
    "observer_step",
]
