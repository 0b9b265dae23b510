"""A super-twisting (higher-order sliding mode) disturbance observer that needs no velocity.

Per joint, on P0 theta'' = tau + d, Levant's robust exact differentiator of
order 2 is run on the measured hub angle alone, with the known part of the
acceleration (tau / P0) fed forward::

    z0' = v0 = -l2 L^(1/3) |z0 - theta|^(2/3) sgn(z0 - theta) + z1
    z1' = v1 = -l1 L^(1/2) |z1 - v0|^(1/2) sgn(z1 - v0) + z2 + tau / P0
    z2'      = -l0 L sgn(z2 - v1)

With |d'| / P0 <= L, z0, z1 and z2 converge in finite time to theta, theta'
and d / P0 exactly (noise-free, continuous time), so d_hat = P0 z2 needs no
low-pass filter: the discontinuity sits behind two integrators.
(Levant, "Higher-order sliding modes, differentiation and output-feedback
control", Int. J. Control 76, 2003; gains l0, l1, l2 = 1.1, 1.5, 2.)
Run with one explicit Euler step per sample (``substeps = 1``, the default):
sub-stepping against a held angle makes the differentiator chase the
staircase of the samples, and its accuracy, O(L dt) for the estimated
acceleration, gets worse, not better (measured).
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
def sto_step_compiled(par, st, theta, theta_dot, tau, d_hat, aux):  # pragma: no cover - compiled
    """:meth:`SuperTwistingObserver.step` compiled; par rows: P0, L, l0, l1, l2, substeps, dt;
    st rows z0, z1, z2; aux: the rate estimate z1 (rad/s)."""
    for i in range(theta.shape[0]):
        th = theta[i]
        P0, L, l0, l1, l2, ns, dt = (
            par[0, i],
            par[1, i],
            par[2, i],
            par[3, i],
            par[4, i],
            int(par[5, i]),
            par[6, i],
        )
        acc = tau[i] / P0
        z0, z1, z2 = st[0, i], st[1, i], st[2, i]
        h = dt / ns
        for _ in range(ns):
            e0 = z0 - th
            v0 = -l2 * L ** (1 / 3) * abs(e0) ** (2 / 3) * _sgn(e0) + z1
            e1 = z1 - v0
            v1 = -l1 * L**0.5 * abs(e1) ** 0.5 * _sgn(e1) + z2 + acc
            z0, z1, z2 = z0 + h * v0, z1 + h * v1, z2 + h * (-l0 * L * _sgn(z2 + acc - v1))
        st[0, i], st[1, i], st[2, i] = z0, z1, z2
        d_hat[i] = P0 * z2
        aux[i] = z1


@register(
    "super-twisting",
    {
        "L": "bound on |d'|/P0 per joint, rad/s^3 (default 200)",
        "substeps": "Euler steps per sample (default 1; more makes it chase the sample staircase)",
        "gains": "Levant's differentiator gains (l0, l1, l2) (default 1.1, 1.5, 2)",
    },
    compiled=sto_step_compiled,
    aux_name="rate_estimate",
)
@dataclass(frozen=True)
class SuperTwistingObserver:
    """Second-order sliding mode observer on the hub angle (see the module docstring).

    Parameters
    ----------
    P0 : (N,) kg m^2
    dt : float, s
    L : float or (N,), rad/s^3
        Bound on |d'| / P0, the Lipschitz constant of the estimated acceleration.
    substeps : int
    """

    P0: FloatArray
    dt: float
    L: FloatArray | float = 200.0
    substeps: int = 1
    gains: tuple[float, float, float] = (1.1, 1.5, 2.0)
    name: str = "super-twisting"

    def __post_init__(self) -> None:
        P0 = inertias("SuperTwistingObserver.P0", self.P0)
        L = per_joint("SuperTwistingObserver.L", self.L, P0.size)
        scalar("SuperTwistingObserver.dt", self.dt)
        count("SuperTwistingObserver.substeps", self.substeps)
        g = self.gains
        if not isinstance(g, (list, tuple)) or len(g) != 3:
            raise ConfigError(f"SuperTwistingObserver.gains = {g!r}: give 3 numbers (l0, l1, l2)")
        object.__setattr__(
            self, "gains", tuple(scalar(f"SuperTwistingObserver.gains[{i}]", x) for i, x in enumerate(g))
        )
        object.__setattr__(self, "P0", P0)
        object.__setattr__(self, "L", L)

    def initial_state(self, theta0: ArrayLike | None = None) -> FloatArray:
        """Rows z0 (rad), z1 (rad/s), z2 (rad/s^2)."""
        N = self.P0.size
        z = np.zeros((3, N))
        if theta0 is not None:
            z[0] = np.asarray(theta0, dtype=float)
        return z

    def kernel_data(self) -> tuple[FloatArray, FloatArray]:
        """(parameter rows, initial state rows) for :func:`sto_step_compiled`."""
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
        l0, l1, l2 = self.gains
        L = np.asarray(self.L)
        z0, z1, z2 = state[0].copy(), state[1].copy(), state[2].copy()
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            e0 = z0 - th
            v0 = -l2 * L ** (1 / 3) * np.abs(e0) ** (2 / 3) * np.sign(e0) + z1
            e1 = z1 - v0
            v1 = -l1 * L**0.5 * np.abs(e1) ** 0.5 * np.sign(e1) + z2 + acc
            z0, z1, z2 = z0 + h * v0, z1 + h * v1, z2 + h * (-l0 * L * np.sign(z2 + acc - v1))
        return self.P0 * z2, np.array([z0, z1, z2])
