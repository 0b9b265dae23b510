"""The paper's sliding mode observer (eqs. 13-15) in the consistent form of DESIGN section 4.

Per joint, in torque units, on the nominal model P0 theta'' = tau + d::

    S = theta' - xi                                             (eq. 13)
    P0 xi' = tau + K S + a1 sgn(S) + a2 |S|^p sgn(S)            (eq. 14)
    f_r = K S + a1 sgn(S) + a2 |S|^p sgn(S)                     (eq. 15)

so that P0 S' = d - f_r. If a1 > sup |d| (Lemma 1's bound c), S reaches 0 in
finite time and f_r equals d from then on (equivalent injection); the
estimate is f_r low-pass filtered (time constant ``filter_time``), or, with
``boundary_layer > 0``, computed with sat(S / phi) in place of sgn(S).

Finite-time bound (the paper's eq. 19, corrected): with V = S^T P0 S / 2,
lambda2 = lambda_max(P0), a = 2K / lambda2, b = a2 (2 / lambda2)^((1+p)/2),
V' <= -a V - b V^((1+p)/2), hence
t_f <= lambda2 / (K (1 - p)) ln(1 + a V(0)^((1-p)/2) / b).

The paper gives a1 = diag[0.72, 0.24] and a2 = diag[0.8, 0.42] (:func:`paper_gains`);
K and p are not given. Here p = 0.5, and K = P0 w0 by default, with w0 =
``bandwidth`` (30 rad/s): away from the switching terms, P0 S' = -K S puts
the observer's linear pole at -w0, so the SMO and an ESO tuned to the same
bandwidth w0 (:class:`~flexarm.observers.ESO`) are compared on equal terms.
The observer integrates xi with ``substeps`` explicit Euler steps per sample
(inputs held), so that its own chattering stays below a1 dt / (P0 substeps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError
from ._checks import count, per_joint, scalar

FloatArray = NDArray[np.float64]


def paper_gains() -> dict[str, FloatArray]:
    """The paper's Table I SMO gains a1, a2 (N m), per joint."""
    return {"a1": np.array([0.72, 0.24]), "a2": np.array([0.8, 0.42])}


@dataclass(frozen=True)
class SMO:
    """Sliding mode disturbance observer, per joint (see the module docstring).

    Parameters
    ----------
    P0 : (N,) kg m^2
        Nominal hub inertias.
    dt : float, s
        Sample period.
    a1, a2 : (N,) N m
        Switching and power-rate gains (a1 must exceed the disturbance bound).
    K : (N,) N m s/rad, optional
        Linear gain (default P0 * bandwidth).
    bandwidth : float, rad/s
        w0, used for K when K is not given (default 30).
    p : float
        Exponent in (0, 1).
    filter_time : float, s
        Time constant of the low-pass filter on the injection (0: none).
    boundary_layer : float, rad/s
        phi of sat(S/phi) in place of sgn(S) (0: the pure sgn variant).
    substeps : int
        Euler steps per sample for xi.
    """

    P0: FloatArray
    dt: float
    # (N,) arrays after construction; scalars or sequences accepted
    a1: Any = 0.72
    a2: Any = 0.8
    K: Any = None
    bandwidth: float = 30.0
    p: float = 0.5
    filter_time: float = 0.01
    boundary_layer: float = 0.0
    substeps: int = 10
    name: str = "smo"

    def __post_init__(self) -> None:
        P0 = np.atleast_1d(np.asarray(self.P0, dtype=float))
        N = P0.size
        if np.any(P0 <= 0):
            raise ConfigError(f"SMO.P0 = {P0.tolist()}: must be > 0 (kg m^2)")
        p = scalar("SMO.p", self.p)
        if not 0 < p < 1:
            raise ConfigError(f"SMO.p = {self.p}: must be in (0, 1) (the paper's d1/d2 with d1 < d2)")
        scalar("SMO.dt", self.dt)
        count("SMO.substeps", self.substeps)
        scalar("SMO.bandwidth", self.bandwidth)
        scalar("SMO.filter_time", self.filter_time, allow_zero=True)
        scalar("SMO.boundary_layer", self.boundary_layer, allow_zero=True)
        if self.K is None:
            object.__setattr__(self, "K", P0 * self.bandwidth)
        for nm in ("a1", "a2", "K"):
            object.__setattr__(self, nm, per_joint(f"SMO.{nm}", getattr(self, nm), N))
        object.__setattr__(self, "P0", P0)

    def finite_time_bound(self, S0: ArrayLike) -> float:
        """The corrected eq. 19 bound t_f (s) for an initial sliding variable S0 (rad/s)."""
        S0 = np.asarray(S0, dtype=float)
        lam2 = float(self.P0.max())
        K = float(np.min(np.asarray(self.K)))
        a2 = float(np.min(self.a2))
        V0 = 0.5 * float(np.sum(self.P0 * S0**2))
        a = 2 * K / lam2
        b = a2 * (2 / lam2) ** ((1 + self.p) / 2)
        return lam2 / (K * (1 - self.p)) * math.log(1 + a * V0 ** ((1 - self.p) / 2) / b)

    def _switch(self, S: FloatArray) -> FloatArray:
        if self.boundary_layer > 0:
            return np.clip(S / self.boundary_layer, -1.0, 1.0)
        return np.sign(S)

    def injection(self, S: FloatArray) -> FloatArray:
        """f_r = K S + a1 sgn(S) + a2 |S|^p sgn(S), N m (eq. 15)."""
        sw = self._switch(S)
        return self.K * S + self.a1 * sw + self.a2 * np.abs(S) ** self.p * np.sign(S)

    def initial_state(self, theta_dot0: ArrayLike | None = None) -> FloatArray:
        """State rows: xi (rad/s), filtered estimate (N m)."""
        N = self.P0.size
        xi0 = np.zeros(N) if theta_dot0 is None else np.asarray(theta_dot0, dtype=float)
        return np.array([xi0, np.zeros(N)])

    def kernel_data(self) -> tuple[int, FloatArray, FloatArray]:
        """(kind, parameter rows, initial state rows) for the compiled loop (:mod:`._compiled`)."""
        from ._compiled import SMO_KIND

        N = self.P0.size
        fc = 1 - math.exp(-self.dt / self.filter_time) if self.filter_time > 0 else 1.0
        scalars = [self.p, fc, self.boundary_layer, self.substeps, self.dt]
        par = np.vstack([self.P0, self.a1, self.a2, self.K, np.outer(scalars, np.ones(N))])
        return SMO_KIND, par, self.initial_state()

    def step(
        self, state: FloatArray, theta: ArrayLike, theta_dot: ArrayLike, tau: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """One sample with theta' and tau held: returns d_hat (N,) in N m and the new state."""
        w = np.asarray(theta_dot, dtype=float)
        ta = np.asarray(tau, dtype=float)
        xi, dh = state[0].copy(), state[1].copy()
        h = self.dt / self.substeps
        fr_mean = np.zeros_like(xi)
        for _ in range(self.substeps):
            fr = self.injection(w - xi)
            fr_mean += fr / self.substeps
            xi = xi + h * (ta + fr) / self.P0
        if self.filter_time > 0:
            dh = dh + (1 - math.exp(-self.dt / self.filter_time)) * (fr_mean - dh)
        else:
            dh = fr_mean
        return dh, np.array([xi, dh])
