"""The composite controller of the paper (eq. 22): state feedback minus the observer's estimate.

u = u_c - d_hat / Ktg, with u_c = -G (y - y_d) the SFC of eq. 23 (currents,
A) and d_hat the observer's disturbance-torque estimate (N m) turned into
current by each drive's Ktg. It runs on the controller interface of
:mod:`flexarm.control` (from Python, one step per sample); the observer sees
the measured hub angle and filtered rate and the torque applied over the
previous sample (the saturated current times Ktg). When the observer's
class registered a compiled step (:mod:`.base`; every observer of this
package does), :meth:`CompositeController.compiled_loop` hands it to the
simulator, which then runs this law compiled, with the same numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import observer_for, per_joint
from ..control import CompiledObserverLoop, state_feedback
from ..measurement import MeasurementLayout
from .base import compiled_step

FloatArray = NDArray[np.float64]


class CompositeController:
    """SFC plus disturbance compensation by an observer (paper eq. 22).

    Parameters
    ----------
    gains : (N, 4) per-link rows or (N, 4N)
        SFC gains on [theta_i, alpha_i, theta_i', alpha_i'] (A/rad, A s/rad).
    observer : Observer
        ESO, SMO or any object with initial_state() and
        step(state, theta, theta_dot, tau) -> (d_hat, state) (:class:`.base.Observer`)
    ktg : (N,) N m/A
    current_limit : (N,) A
    """

    def __init__(
        self,
        gains: ArrayLike,
        observer: Any,
        ktg: ArrayLike,
        current_limit: ArrayLike,
        name: str | None = None,
    ) -> None:
        self.sfc = state_feedback(gains)
        self.n_inputs = N = self.sfc.n_inputs
        self.observer = observer_for(observer, N, "the gains for")
        self.ktg = per_joint("CompositeController.ktg", ktg, N)
        self.limit = per_joint("CompositeController.current_limit", current_limit, N, allow_inf=True)
        self.name = name or f"sfc+{getattr(observer, 'name', 'observer')}"
        self.layout = MeasurementLayout(self.n_inputs)

    def compiled_loop(self) -> CompiledObserverLoop | None:
        """The SFC, beliefs and the observer's compiled step for the compiled loop, or None."""
        cs = compiled_step(self.observer)
        if cs is None:
            return None
        return CompiledObserverLoop(self.sfc, self.ktg, self.limit, cs.step, cs.par, cs.state, cs.aux_name)

    def initial_state(self) -> tuple[Any, FloatArray, FloatArray]:
        """(observer state, torque applied over the last sample (N m), last estimate (N m))."""
        return (self.observer.initial_state(), np.zeros(self.n_inputs), np.zeros(self.n_inputs))

    @staticmethod
    def estimate(state: tuple[Any, FloatArray, FloatArray]) -> FloatArray:
        """The observer's disturbance estimate d_hat (N,), N m, held in a controller state."""
        return state[2]

    def step(
        self, state: tuple[Any, FloatArray, FloatArray], measurement: FloatArray, reference: FloatArray
    ) -> tuple[FloatArray, tuple[Any, FloatArray, FloatArray]]:
        obs_state, tau_prev, _ = state
        uc, _ = self.sfc.step(np.zeros(0), measurement, reference)
        lay = self.layout
        d_hat, obs_state = self.observer.step(
            obs_state, measurement[lay.hub_angle], measurement[lay.hub_rate], tau_prev
        )
        u = uc - d_hat / self.ktg
        tau = self.ktg * np.clip(u, -self.limit, self.limit)
        return u, (obs_state, tau, np.asarray(d_hat, dtype=float))
