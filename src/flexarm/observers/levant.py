"""Levant's third-order differentiator as a disturbance observer: d and d' from the hub angle alone.

Per joint, on P0 theta'' = tau + d, the robust exact differentiator of
order 3 (one order above :mod:`.super_twisting`) is run on the measured hub
angle, with the known part of the acceleration (tau / P0) fed forward::

    z0' = v0 = -l3 L^(1/4) |z0 - theta|^(3/4) sgn(z0 - theta) + z1
    z1' = v1 = -l2 L^(1/3) |z1 - v0|^(2/3) sgn(z1 - v0) + z2 + tau / P0
    z2' = v2 = -l1 L^(1/2) |z2 + tau / P0 - v1|^(1/2) sgn(z2 + tau / P0 - v1) + z3
    z3'      = -l0 L sgn(z3 - v2)

With |d''| / P0 <= L, z0..z3 converge in finite time to theta, theta',
d / P0 and d' / P0 (noise-free, continuous time), so d_hat = P0 z2, and the
disturbance's rate P0 z3 comes as a by-product (recorded as
``disturbance_rate_estimate``, N m/s). Sampled at dt with one explicit Euler
step per sample, the estimate of d lags the true one by about two samples
(error ~ 2 dt sup|d'| once converged, whatever L; measured in
``tests/test_levant.py``), and the rate estimate's error is O(L dt), Levant's
accuracy for the highest derivative; the price of the extra order is a
slower start (L bounds z3's rate, so a large d' / P0 takes ~ d' / (P0 L) s to reach).
(Levant, "Higher-order sliding modes,
differentiation and output-feedback control", Int. J. Control 76, 2003;
gains l0..l3 = 1.1, 1.5, 2, 3.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import cfunc, njit
from numpy.typing import ArrayLike, NDArray

from .._checks import count, inertias, per_joint, scalar
from .._observer_abi import OBSERVER_STEP
from ..errors import ConfigError
from .base import register

FloatArray = NDArray[np.float64]


@njit(cache=True, inline="always")
def _sgn(x):  # pragma: no cover - compiled
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@cfunc(OBSERVER_STEP, cache=True, error_model="numpy")
def levant_step_compiled(par, st, theta, theta_dot, tau, d_hat, aux):  # pragma: no cover - compiled
    """:meth:`LevantObserver.step` compiled; par rows: P0, L, l0, l1, l2, l3, substeps, dt;
    st rows z0..z3; aux: the disturbance rate estimate P0 z3 (N m/s)."""
    for i in range(theta.shape[0]):
        P0, L, l0, l1, l2, l3 = par[0, i], par[1, i], par[2, i], par[3, i], par[4, i], par[5, i]
        ns, dt = int(par[6, i]), par[7, i]
        th = theta[i]
        acc = tau[i] / P0
        z0, z1, z2, z3 = st[0, i], st[1, i], st[2, i], st[3, i]
        h = dt / ns
        for _ in range(ns):
            e0 = z0 - th
            v0 = -l3 * L**0.25 * abs(e0) ** 0.75 * _sgn(e0) + z1
            e1 = z1 - v0
            v1 = -l2 * L ** (1 / 3) * abs(e1) ** (2 / 3) * _sgn(e1) + z2 + acc
            e2 = z2 + acc - v1
            v2 = -l1 * L**0.5 * abs(e2) ** 0.5 * _sgn(e2) + z3
            z0, z1, z2, z3 = z0 + h * v0, z1 + h * v1, z2 + h * v2, z3 + h * (-l0 * L * _sgn(z3 - v2))
        st[0, i], st[1, i], st[2, i], st[3, i] = z0, z1, z2, z3
        d_hat[i] = P0 * z2
        aux[i] = P0 * z3


@register(
    "levant",
    {
        "L": "bound on |d''|/P0 per joint, rad/s^4 (default 2000)",
        "substeps": "Euler steps per sample (default 1)",
        "gains": "Levant's differentiator gains (l0, l1, l2, l3) (default 1.1, 1.5, 2, 3)",
    },
    compiled=levant_step_compiled,
    aux_name="disturbance_rate_estimate",
)
@dataclass(frozen=True)
class LevantObserver:
    """Third-order sliding mode observer on the hub angle (see the module docstring).

    Parameters
    ----------
    P0 : (N,) kg m^2
        Nominal hub inertias.
    dt : float, s
        Sample period.
    L : float or (N,), rad/s^4
        Bound on |d''| / P0, the Lipschitz constant of the estimated jerk.
    substeps : int
        Explicit Euler steps per sample (inputs held).
    gains : (l0, l1, l2, l3)
        Levant's gains, l3 on the angle error.
    """

    P0: FloatArray
    dt: float
    L: FloatArray | float = 2000.0
    substeps: int = 1
    gains: tuple[float, float, float, float] = (1.1, 1.5, 2.0, 3.0)
    name: str = "levant"

    def __post_init__(self) -> None:
        P0 = inertias("LevantObserver.P0", self.P0)
        L = per_joint("LevantObserver.L", self.L, P0.size)
        scalar("LevantObserver.dt", self.dt)
        count("LevantObserver.substeps", self.substeps)
        g = self.gains
        if not isinstance(g, (list, tuple)) or len(g) != 4:
            raise ConfigError(f"LevantObserver.gains = {g!r}: give 4 numbers (l0, l1, l2, l3)")
        object.__setattr__(
            self, "gains", tuple(scalar(f"LevantObserver.gains[{i}]", x) for i, x in enumerate(g))
        )
        object.__setattr__(self, "P0", P0)
        object.__setattr__(self, "L", L)

    def initial_state(self, theta0: ArrayLike | None = None) -> FloatArray:
        """Rows z0 (rad), z1 (rad/s), z2 (rad/s^2), z3 (rad/s^3)."""
        z = np.zeros((4, self.P0.size))
        if theta0 is not None:
            z[0] = np.asarray(theta0, dtype=float)
        return z

    def kernel_data(self) -> tuple[FloatArray, FloatArray]:
        """(parameter rows, initial state rows) for :func:`levant_step_compiled`."""
        N = self.P0.size
        scalars = [*self.gains, self.substeps, self.dt]
        par = np.vstack([self.P0, np.asarray(self.L), np.outer(scalars, np.ones(N))])
        return par, self.initial_state()

    def step(
        self, state: FloatArray, theta: ArrayLike, theta_dot: ArrayLike, tau: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """One sample: returns d_hat (N,) in N m and the new state; theta_dot is not used."""
        th = np.asarray(theta, dtype=float)
        acc = np.asarray(tau, dtype=float) / self.P0
        l0, l1, l2, l3 = self.gains
        L = np.asarray(self.L)
        z0, z1, z2, z3 = (state[r].copy() for r in range(4))
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            e0 = z0 - th
            v0 = -l3 * L**0.25 * np.abs(e0) ** 0.75 * np.sign(e0) + z1
            e1 = z1 - v0
            v1 = -l2 * L ** (1 / 3) * np.abs(e1) ** (2 / 3) * np.sign(e1) + z2 + acc
            e2 = z2 + acc - v1
            v2 = -l1 * L**0.5 * np.abs(e2) ** 0.5 * np.sign(e2) + z3
            z0, z1, z2, z3 = z0 + h * v0, z1 + h * v1, z2 + h * v2, z3 + h * (-l0 * L * np.sign(z3 - v2))
        return self.P0 * z2, np.array([z0, z1, z2, z3])

    def rate_estimate(self, state: FloatArray) -> FloatArray:
        """The disturbance rate estimate d'_hat = P0 z3 (N,), N m/s, held in a state."""
        return self.P0 * np.asarray(state)[3]
