"""Reference and disturbance signals: callables of time, evaluated on arrays.

Every signal maps a time array ``t`` (s, shape (k,)) to values of shape (k,).
Signals of several joints are given as a sequence (one per joint). Random
signals take a seed (``numpy.random.Generator`` or int): the same seed gives
the same signal bit for bit.

References are angles (rad); disturbances are torques (N m).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ._checks import finite
from .errors import ConfigError, shown

__all__ = ["BandLimitedNoise", "Constant", "Signal", "Sinusoid", "SmoothSquare", "SmoothStep", "Step"]

FloatArray = NDArray[np.float64]
Signal = Callable[[FloatArray], FloatArray]


@dataclass(frozen=True)
class Constant:
    """A constant value."""

    value: float = 0.0

    def __post_init__(self) -> None:
        finite("constant", value=self.value)

    def __call__(self, t: FloatArray) -> FloatArray:
        return np.full(np.shape(t), float(self.value))


@dataclass(frozen=True)
class Sinusoid:
    """offset + amplitude sin(2 pi f t + phase). Units of amplitude; f in Hz; phase in rad."""

    amplitude: float
    frequency_hz: float
    phase: float = 0.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        finite(
            "sinusoid",
            amplitude=self.amplitude,
            frequency_hz=self.frequency_hz,
            phase=self.phase,
            offset=self.offset,
        )

    def __call__(self, t: FloatArray) -> FloatArray:
        return self.offset + self.amplitude * np.sin(
            2 * np.pi * self.frequency_hz * np.asarray(t) + self.phase
        )


def _smooth_unit_step(s: FloatArray) -> FloatArray:
    """0 for s <= 0, 1 for s >= 1, raised-cosine in between (continuous slope)."""
    s = np.clip(s, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * s)


@dataclass(frozen=True)
class SmoothStep:
    """A step of ``amplitude`` starting at ``time`` (s), rising over ``rise_time`` (s), raised cosine."""

    amplitude: float
    time: float = 0.0
    rise_time: float = 0.1
    offset: float = 0.0

    def __post_init__(self) -> None:
        finite(
            "smooth_step",
            amplitude=self.amplitude,
            time=self.time,
            rise_time=self.rise_time,
            offset=self.offset,
        )
        if self.rise_time <= 0:
            raise ConfigError(f"smooth_step.rise_time = {self.rise_time}: must be > 0 (s)")

    def __call__(self, t: FloatArray) -> FloatArray:
        return self.offset + self.amplitude * _smooth_unit_step((np.asarray(t) - self.time) / self.rise_time)


@dataclass(frozen=True)
class SmoothSquare:
    """A square wave between offset -/+ amplitude at ``frequency_hz``, edges smoothed over ``rise_time`` s.

    Starts at offset - amplitude and rises at t = 0 (unless ``phase`` in
    periods shifts it).
    """

    amplitude: float
    frequency_hz: float
    rise_time: float = 0.1
    offset: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        finite(
            "smooth_square",
            amplitude=self.amplitude,
            frequency_hz=self.frequency_hz,
            rise_time=self.rise_time,
            offset=self.offset,
            phase=self.phase,
        )
        if self.frequency_hz <= 0:
            raise ConfigError(f"smooth_square.frequency_hz = {self.frequency_hz}: must be > 0")
        if not 0 < self.rise_time < 0.5 / self.frequency_hz:
            raise ConfigError(f"smooth_square.rise_time = {self.rise_time}: must be in (0, half a period)")

    def __call__(self, t: FloatArray) -> FloatArray:
        period = 1.0 / self.frequency_hz
        tau = np.mod(np.asarray(t) / period + self.phase, 1.0) * period
        up = _smooth_unit_step(tau / self.rise_time)
        down = _smooth_unit_step((tau - period / 2) / self.rise_time)
        return self.offset + self.amplitude * (2 * (up - down) - 1)


@dataclass(frozen=True)
class Step:
    """A step of ``amplitude`` at ``time`` (s) (a disturbance torque, N m)."""

    amplitude: float
    time: float = 0.0

    def __post_init__(self) -> None:
        finite("step", amplitude=self.amplitude, time=self.time)

    def __call__(self, t: FloatArray) -> FloatArray:
        return np.where(np.asarray(t) >= self.time, float(self.amplitude), 0.0)


#: The most points :class:`BandLimitedNoise` draws its white noise on (about 160 MB each copy).
MAX_NOISE_POINTS = 2e7


@dataclass(frozen=True)
class BandLimitedNoise:
    """Gaussian noise of standard deviation ``std`` low-passed to ``bandwidth_hz``.

    White noise drawn on a grid of ``1 / (20 bandwidth)`` s from ``seed``,
    filtered by a 4th-order Butterworth, scaled to ``std``, and linearly
    interpolated: the same seed gives the same signal at any time.
    """

    std: float
    bandwidth_hz: float
    seed: int = 0
    duration: float = 100.0

    def __post_init__(self) -> None:
        finite("band_limited_noise", std=self.std, bandwidth_hz=self.bandwidth_hz, duration=self.duration)
        if self.std < 0 or self.bandwidth_hz <= 0:
            raise ConfigError(
                f"band_limited_noise: std = {self.std} must be >= 0 and "
                f"bandwidth_hz = {self.bandwidth_hz} > 0"
            )
        if self.duration <= 0:
            raise ConfigError(f"band_limited_noise.duration = {self.duration}: must be > 0 (s)")
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f"band_limited_noise.seed = {shown(seed)}: must be an integer >= 0")
        points = self.duration * 20.0 * self.bandwidth_hz
        if points > MAX_NOISE_POINTS:
            raise ConfigError(
                f"band_limited_noise: duration = {self.duration:g} s at bandwidth_hz = {self.bandwidth_hz:g} "
                f"needs {points:.3g} grid points (20 per period of the bandwidth); the most is "
                f"{MAX_NOISE_POINTS:.0e}: shorten duration to the run's"
            )

    def _grid(self) -> tuple[FloatArray, FloatArray]:
        dt = 1.0 / (20.0 * self.bandwidth_hz)
        k = int(math.ceil(self.duration / dt)) + 2
        rng = np.random.default_rng(self.seed)
        white = rng.standard_normal(k + 200)
        import scipy.signal  # imported here: it is slow to import and only noise needs it

        sos = scipy.signal.butter(4, 2 * self.bandwidth_hz * dt, output="sos")
        y = scipy.signal.sosfilt(sos, white)[200:]  # drop the filter's start-up
        y = y * (self.std / y.std()) if y.std() > 0 else y
        return np.arange(k, dtype=np.float64) * dt, np.asarray(y, dtype=np.float64)

    def __call__(self, t: FloatArray) -> FloatArray:
        tg, y = self._grid()
        t = np.asarray(t)
        if t.size and t.max() > tg[-1]:
            raise ConfigError(
                f"band_limited_noise.duration = {self.duration}: shorter than the "
                f"simulation ({float(t.max())} s)"
            )
        return np.interp(t, tg, y)
