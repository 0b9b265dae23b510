"""Linear analysis of the sampled-data loop: is a gain set stable on the rig as it is sampled?

:func:`sampled_loop` builds the exact discrete-time closed loop of the
linearised arm (zero-order hold at the sample rate, ``scipy.linalg.expm``)
under decentralised or centralised state feedback on the rig's measurement
[theta_i, alpha_i, theta_i', alpha_i'], with the velocities from the rig's
filtered differentiator (Tustin or forward Euler, the sensors' ``discretisation``;
a gauge's rate from its low-pass where ``gauge_rate`` says so) and hub viscous
friction included. A gauge's bias removal and offset are constants and left out. Its
spectral radius says whether the sampled loop is stable (< 1), which the
continuous-time closed-loop poles do not: a loop can be stable in continuous
time and unstable at 500 Hz. Coulomb friction, saturation and quantisation
are nonlinear and left out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._sampled import continuous_poles, sampled_parts
from .control import state_feedback
from .hardware import Drive, Sensors
from .measurement import MeasurementLayout
from .model import ArmModel

__all__ = ["SampledLoop", "sampled_loop", "sampled_open_loop"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SampledLoop:
    """The discrete closed loop: state [x (2n); velocity-filter states (4N); gauge low-pass states
    (2N, when a gauge has one)], one step per sample."""

    Ad: FloatArray
    sample_rate: float

    @property
    def eigenvalues(self) -> NDArray[np.complex128]:
        """Discrete closed-loop eigenvalues."""
        return np.asarray(np.linalg.eigvals(self.Ad), dtype=np.complex128)

    @property
    def spectral_radius(self) -> float:
        """max |eigenvalue|: below 1 the sampled loop is stable."""
        return float(np.abs(self.eigenvalues).max())

    @property
    def poles(self) -> NDArray[np.complex128]:
        """The eigenvalues as continuous poles, log(z) fs (1/s), those at z = 0 left out (the
        low-pass states of a gauge without one, beside one with: nothing reaches them), sorted by
        real part (the slowest last)."""
        return continuous_poles(self.eigenvalues, self.sample_rate)

    def unstable_modes(self) -> list[tuple[float, float]]:
        """(frequency Hz, growth rate 1/s) of each eigenvalue outside the unit circle."""
        ev = self.eigenvalues
        s = np.log(ev[np.abs(ev) > 1].astype(complex)) * self.sample_rate
        return sorted({(round(abs(x.imag) / (2 * np.pi), 6), round(x.real, 6)) for x in s})


def sampled_loop(
    model: ArmModel,
    gains: ArrayLike,
    drives: Sequence[Drive],
    sensors: Sensors,
    sample_rate: float = 500.0,
    theta: ArrayLike | None = None,
) -> SampledLoop:
    """The linearised sampled closed loop under u = -G y (see the module docstring).

    Parameters
    ----------
    model : ArmModel
        The plant, linearised about joint angles ``theta`` (rad). A cable's
        preload (:class:`~flexarm.params.Hub` ``cable_preload``) and a hub's
        ``joint_preload`` are constant forces, not part of the linearisation:
        they move the loop's equilibrium, not its stability.
    gains : (N, 4) per-link rows or (N, 4N), A/rad and A s/rad
    drives : one Drive per joint (Ktg, viscous friction used)
    sensors : Sensors (the velocity filter, the gauge scales, the gauge low-passes and their
        discretisation and rate path used)
    sample_rate : Hz

    The loop's state is [q; q'], two velocity-filter states per filtered
    channel (theta_1..N, then alpha_1..N), then, if any gauge has a low-pass
    (:attr:`~flexarm.hardware.Sensors.gauge_cutoff_hz`), two of its states per
    gauge: the kernel's transposed direct form II, sample by sample.
    """
    N = model.n_links
    G = -state_feedback(gains).Dc[:, : MeasurementLayout(N).size]
    phi, gam, Y = sampled_open_loop(model, drives, sensors, sample_rate, theta)
    return SampledLoop(Ad=phi - gam @ G @ Y, sample_rate=sample_rate)


def sampled_open_loop(
    model: ArmModel,
    drives: Sequence[Drive],
    sensors: Sensors,
    sample_rate: float = 500.0,
    theta: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The parts of :func:`sampled_loop`: (Phi, Gamma, Y) with its matrix Phi - Gamma G Y under u = -G y.

    Phi (nx, nx) steps the loop's state (:func:`sampled_loop`) over one sample at
    zero commanded current, Gamma (nx, N) is the step's response to a current
    (A) held over the sample, and Y (4N, nx) gives the measurement y the
    controller sees at a sample, laid out by
    :class:`~flexarm.measurement.MeasurementLayout`. The first 2n states are the
    plant's [q; q'] of ``model.linear_matrices(theta)``.
    """
    return sampled_parts(model, drives, sensors, sample_rate, theta)
