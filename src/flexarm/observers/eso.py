"""Extended state observer (ESO), the paper's baseline (its ref. [14]; docs/design.md, section 4).

Per joint, on theta'' = b0 tau + f with b0 = 1 / P0 (P0 the nominal hub
inertia, kg m^2) and f = d / P0 the lumped unknown acceleration::

    z1' = z2 + beta1 e,  z2' = z3 + b0 tau + beta2 e,  z3' = beta3 e,  e = theta - z1

Default tuning by bandwidth w0 (rad/s): beta = (3 w0, 3 w0^2, w0^3), all three
observer poles at -w0. The estimate of the disturbance torque is
d_hat = z3 / b0 = P0 z3. The observer is linear, so it is discretised exactly
(zero-order hold on its inputs theta and tau) at the sample period.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from numba import cfunc
from numpy.typing import ArrayLike, NDArray

from .._checks import inertias, per_joint, real_array, scalar
from .._observer_abi import OBSERVER_STEP
from ..errors import ConfigError, shown
from .base import register

FloatArray = NDArray[np.float64]


@cfunc(OBSERVER_STEP, cache=True, error_model="numpy")
def eso_step_compiled(par, st, theta, theta_dot, tau, d_hat, aux):  # pragma: no cover - compiled
    """:meth:`ESO.step` compiled; par rows: Ad (9, row-major), Bd (6, row-major, inputs
    [theta, tau]), P0; st rows z1, z2, z3; aux: the rate estimate z2 (rad/s)."""
    for i in range(theta.shape[0]):
        z0, z1, z2 = st[0, i], st[1, i], st[2, i]
        th, ta = theta[i], tau[i]
        # the same sums in the same order as the reference kernel (bit-identical runs)
        o0 = par[0, i] * z0 + par[1, i] * z1 + par[2, i] * z2
        o0 += par[9, i] * th + par[10, i] * ta
        o1 = par[3, i] * z0 + par[4, i] * z1 + par[5, i] * z2
        o1 += par[11, i] * th + par[12, i] * ta
        o2 = par[6, i] * z0 + par[7, i] * z1 + par[8, i] * z2
        o2 += par[13, i] * th + par[14, i] * ta
        st[0, i], st[1, i], st[2, i] = o0, o1, o2
        d_hat[i] = par[15, i] * o2
        aux[i] = o1


@register(
    "eso",
    {
        "bandwidth": "w0, rad/s: beta = (3 w0, 3 w0^2, w0^3), all poles at -w0 (default 30)",
        "betas": "gains [[beta1...], [beta2...], [beta3...]], 1/s, 1/s^2, 1/s^3 (instead of bandwidth)",
    },
    compiled=eso_step_compiled,
    aux_name="rate_estimate",
)
@dataclass(frozen=True)
class ESO:
    """Extended state observer, per joint.

    Parameters
    ----------
    P0 : array_like, shape (N,)
        Nominal hub inertias, kg m^2.
    dt : float
        Sample period, s.
    bandwidth : float or array_like (N,), optional
        w0, rad/s (default 30).
    betas : array_like (3, N), optional
        Explicit gains (beta1 1/s, beta2 1/s^2, beta3 1/s^3) instead of the bandwidth.
    """

    P0: FloatArray
    dt: float
    bandwidth: FloatArray | float = 30.0
    betas: FloatArray | None = None
    name: str = "eso"
    _Ad: FloatArray = field(init=False, repr=False, compare=False, default_factory=lambda: np.zeros(0))
    _Bd: FloatArray = field(init=False, repr=False, compare=False, default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        P0 = inertias("ESO.P0", self.P0)
        scalar("ESO.dt", self.dt)
        N = P0.size
        if self.betas is None:
            w0 = per_joint("ESO.bandwidth", self.bandwidth, N)
            with np.errstate(over="ignore"):  # an overflow is refused below, in one line
                b = np.array([3 * w0, 3 * w0**2, w0**3])
        else:
            given = real_array(self.betas)
            if given is None:
                raise ConfigError(f"ESO.betas = {shown(self.betas)}: must be numbers, 3 rows of {N}")
            b = given
            if b.ndim == 1 and b.size == 3:
                b = b[:, None]
            if b.ndim != 2 or b.shape[0] != 3 or b.shape[1] not in (1, N):
                raise ConfigError(
                    f"ESO.betas: shape {b.shape}; need 3 rows (beta1, beta2, beta3) of 1 or {N}"
                )
            b = b * np.ones((1, N))
            if np.any(b <= 0) or not np.all(np.isfinite(b)):
                raise ConfigError(f"ESO.betas = {b.tolist()}: must be finite and > 0")
        object.__setattr__(self, "P0", P0)
        object.__setattr__(self, "betas", b)
        # exact discretisation of each joint's observer: state z (3), inputs [theta, tau]
        Ad, Bd = [], []
        for i in range(N):
            b1, b2, b3 = b[:, i]
            A = np.array([[-b1, 1, 0], [-b2, 0, 1], [-b3, 0, 0]])
            B = np.array([[b1, 0], [b2, 1 / P0[i]], [b3, 0]])
            E = scipy.linalg.expm(np.block([[A, B], [np.zeros((2, 5))]]) * self.dt)
            Ad.append(E[:3, :3])
            Bd.append(E[:3, 3:])
        for i in range(N):
            if not (np.all(np.isfinite(Ad[i])) and np.all(np.isfinite(Bd[i]))):
                raise ConfigError(
                    f"ESO: joint {i + 1}'s betas {b[:, i].tolist()} (1/s, 1/s^2, 1/s^3) over dt = "
                    f"{self.dt:g} s overflow its discretisation; lower its bandwidth or betas"
                )
        object.__setattr__(self, "_Ad", np.array(Ad))
        object.__setattr__(self, "_Bd", np.array(Bd))

    def poles(self) -> FloatArray:
        """Continuous observer poles per joint (3, N), 1/s."""
        b = self.betas
        assert b is not None
        return np.array([np.roots([1, b[0, i], b[1, i], b[2, i]]) for i in range(self.P0.size)]).T

    def initial_state(self) -> FloatArray:
        return np.zeros((self.P0.size, 3))

    def kernel_data(self) -> tuple[FloatArray, FloatArray]:
        """(parameter rows, initial state rows) for :func:`eso_step_compiled`."""
        N = self.P0.size
        par = np.vstack([self._Ad.reshape(N, 9).T, self._Bd.reshape(N, 6).T, self.P0[None, :]])
        return par, self.initial_state().T.copy()

    def step(
        self, state: FloatArray, theta: ArrayLike, theta_dot: ArrayLike, tau: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        """One sample: returns d_hat (N,) in N m and the new state. theta_dot is not used."""
        th, ta = np.asarray(theta, dtype=float), np.asarray(tau, dtype=float)
        u = np.column_stack([th, ta])
        z = np.einsum("nij,nj->ni", self._Ad, state) + np.einsum("nij,nj->ni", self._Bd, u)
        return self.P0 * z[:, 2], z
