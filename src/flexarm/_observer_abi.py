"""The compiled observer step's calling convention, shared by the compiled loop and the observers.

It sits below both :mod:`flexarm._simkernel` (the simulator's compiled loop,
which calls an observer's step) and :mod:`flexarm.observers` (whose modules
each define one), so that neither imports the other: the simulator knows no
observer, and an observer knows nothing of the simulator but this signature.
"""

from __future__ import annotations

import numpy as np
from numba import cfunc, njit, types

__all__ = ["OBSERVER_STEP", "no_observer", "run_observer"]

#: The compiled observer step's signature: ``step(par, st, theta, theta_dot, tau, d_hat, aux)``,
#: par (rows, N) parameters, st (rows, N) state (updated in place), theta (N,) rad,
#: theta_dot (N,) rad/s, tau (N,) N m the torque applied over the last sample; it writes
#: d_hat (N,) N m and an auxiliary signal aux (N,).
OBSERVER_STEP = types.void(
    types.float64[:, ::1],
    types.float64[:, ::1],
    types.float64[::1],
    types.float64[::1],
    types.float64[::1],
    types.float64[::1],
    types.float64[::1],
)


@cfunc(OBSERVER_STEP, cache=True)
def no_observer(par, st, theta, theta_dot, tau, d_hat, aux):  # pragma: no cover - compiled
    """The step passed when the loop runs without an observer (never called)."""
    return


@njit(cache=True, error_model="numpy")
def run_observer(obs_step, par, st0, theta, theta_dot, tau):
    """An observer's compiled step over a recorded series, open loop: (d_hat, aux), (K, N) each.

    theta, theta_dot, tau (K, N): the inputs of each sample (rad, rad/s, N m). For
    checking a compiled step against its Python reference, and for offline estimation.
    """
    K, N = theta.shape
    st = st0.copy()
    dh = np.zeros((K, N))
    aux = np.zeros((K, N))
    a = np.zeros(N)
    b = np.zeros(N)
    th = np.zeros(N)
    thd = np.zeros(N)
    ta = np.zeros(N)
    for k in range(K):
        for i in range(N):
            th[i] = theta[k, i]
            thd[i] = theta_dot[k, i]
            ta[i] = tau[k, i]
        obs_step(par, st, th, thd, ta, a, b)
        dh[k] = a
        aux[k] = b
    return dh, aux
