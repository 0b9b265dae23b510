"""The paper's sliding mode observer (eqs. 13-15) in the consistent form of docs/design.md, section 4.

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
from numba import cfunc, njit
from numpy.typing import ArrayLike, NDArray

from .._checks import count, inertias, per_joint, scalar
from .._observer_abi import OBSERVER_STEP
from ..errors import ConfigError
from .base import register

FloatArray = NDArray[np.float64]


def paper_gains() -> dict[str, FloatArray]:
    """The paper's Table I SMO gains a1, a2 (N m), per joint."""
    return {"a1": np.array([0.72, 0.24]), "a2": np.array([0.8, 0.42])}


@njit(cache=True, inline="always")
def _sgn(x):  # pragma: no cover - compiled
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@cfunc(OBSERVER_STEP, cache=True, error_model="numpy")
def smo_step_compiled(par, st, theta, theta_dot, tau, d_hat, aux):  # pragma: no cover - compiled
    """:meth:`SMO.step` compiled; par rows: P0, a1, a2, K, p, filter coefficient, boundary layer
    phi, substeps, dt; st rows xi, d_hat; aux: the sliding variable S (rad/s)."""
    for i in range(theta.shape[0]):
        w, ta = theta_dot[i], tau[i]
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
            xi = xi + h * (ta + fr) / P0
        dh = dh + fc * (fr_mean - dh)
        st[0, i], st[1, i] = xi, dh
        d_hat[i] = dh
        aux[i] = w - xi


def _smo(P0: Any, dt: float, **options: Any) -> SMO:
    """The SMO, with the paper's gains a1, a2 on two joints unless given."""
    if np.size(P0) == 2:
        for k, v in paper_gains().items():
            options.setdefault(k, v)
    return SMO(P0=P0, dt=dt, **options)


@register(
    "smo",
    {
        "a1": "switching gain per joint, N m; sliding needs a1 > sup|d| (default: the paper's 0.72, 0.24)",
        "a2": "power-rate gain per joint, N m (default: the paper's 0.8, 0.42)",
        "K": "linear gain per joint, N m s/rad (default P0 * bandwidth)",
        "bandwidth": "w0 of the linear part, rad/s, used when K is not given (default 30)",
        "p": "exponent d1/d2 in (0, 1) (default 0.5)",
        "filter_time": "time constant of the low-pass on the equivalent injection, s (0: none; default 0.01)",
        "boundary_layer": "phi of sat(S/phi) in place of sgn(S), rad/s (0: sgn; default 0)",
        "substeps": "Euler steps per sample for the observer state (default 10)",
    },
    compiled=smo_step_compiled,
    aux_name="sliding_variable",
    builder=lambda P0, dt, **o: _smo(P0, dt, **o),
)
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
        Time constant of the low-pass filter on the injection (0: none; default 0.01 s, a 16 Hz
        cut-off). The injection carries the switching's high frequencies: on a truth whose
        unmodelled flexible mode is lightly damped near the filter's pass band the loop can pump
        it until it diverges (the paper scenario's link 2, 0.3 % damped, at 0.01 s; it runs from
        0.015 s: docs/design.md, section 5, and the scenario's 0.02 s).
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
        P0 = inertias("SMO.P0", self.P0)
        N = P0.size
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
        # Euler on P0 S' = -K S - ...: S is multiplied by 1 - K h / P0 each step (h = dt / substeps),
        # which diverges beyond 2 (the estimates went to NaN with success = True)
        r = float(np.max(np.asarray(self.K) * (self.dt / self.substeps) / P0))
        if not r < 2.0:
            need = math.floor(r * self.substeps / 2.0) + 1
            raise ConfigError(
                f"SMO: K dt / (P0 substeps) = {r:.3g}: must be < 2, or its explicit Euler steps diverge; "
                f"give substeps >= {need} or a lower bandwidth (or K)"
            )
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

    def kernel_data(self) -> tuple[FloatArray, FloatArray]:
        """(parameter rows, initial state rows) for :func:`smo_step_compiled`."""
        N = self.P0.size
        fc = 1 - math.exp(-self.dt / self.filter_time) if self.filter_time > 0 else 1.0
        scalars = [self.p, fc, self.boundary_layer, self.substeps, self.dt]
        par = np.vstack([self.P0, self.a1, self.a2, self.K, np.outer(scalars, np.ones(N))])
        return par, self.initial_state()

    def diagnostics(self, result: Any, disturbance: ArrayLike | None = None) -> dict[str, Any]:
        """Whether the sliding condition a1 > |d| held, and when S reached its band.

        ``result`` a :class:`~flexarm.results.SimulationResult` of a loop with
        this observer; ``disturbance`` the true lumped disturbance (K+1, N), N m.
        The band is the discrete ("real") sliding band of a sampled SMO: between
        samples, S moves by up to (a1 + |d|) dt / P0, so |S| within that of 0
        counts as sliding. ``time_to_band_s`` is the first sample in the band
        (0 when S starts there, as it does from rest), ``stays_in_band_after_s``
        the time after which S never leaves it again (None if it leaves at the
        end), ``fraction_in_band`` the share of samples in it. The finite-time
        bound t_f (corrected eq. 19) is reported from the largest |S| of the run,
        and only where its premise, a1 > |d| throughout, held (None otherwise).
        Without ``disturbance`` only the gains are reported.
        """
        a1 = np.asarray(self.a1)
        out: dict[str, Any] = {"a1_Nm": a1.tolist()}
        if disturbance is None:
            return out
        d = np.asarray(disturbance, dtype=float)
        held = np.abs(d) < a1
        out["sliding_condition_held_fraction"] = [float(x) for x in held.mean(axis=0)]
        out["sliding_condition_held"] = [bool(x) for x in np.atleast_1d(held.all(axis=0))]
        out["finite_time_bound_s"] = None
        S = result.estimates.get("sliding_variable")
        if S is None:
            return out
        t = result.t
        band = (a1 + np.abs(d).max(axis=0)) * self.dt / self.P0
        inband = np.abs(S) <= band
        first = [int(np.argmax(inband[:, j])) if inband[:, j].any() else None for j in range(S.shape[1])]
        out["band_rad_per_s"] = band.tolist()
        out["time_to_band_s"] = [None if k is None else float(t[k]) for k in first]
        stays: list[float | None] = []
        for j in range(S.shape[1]):
            outside = np.flatnonzero(~inband[:, j])
            if outside.size == 0:
                stays.append(float(t[0]))
            elif outside[-1] + 1 < t.size:
                stays.append(float(t[outside[-1] + 1]))
            else:
                stays.append(None)
        out["stays_in_band_after_s"] = stays
        out["fraction_in_band"] = [float(x) for x in inband.mean(axis=0)]
        Smax = np.abs(S).max(axis=0)
        # per joint, the bound of a fresh reaching phase from the largest |S| seen, where a1 > |d| held
        out["finite_time_bound_s"] = [
            self.finite_time_bound(np.where(np.arange(S.shape[1]) == j, Smax, 0.0))
            if out["sliding_condition_held"][j]
            else None
            for j in range(S.shape[1])
        ]
        return out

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
