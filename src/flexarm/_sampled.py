"""The sampled-data loop's parts, below both the controllers that design on it and the analysis.

:func:`sampled_parts` is :func:`flexarm.analysis.sampled_open_loop` (documented there): the
exact discrete loop of the linearised arm through the rig's sensors, which
:func:`flexarm.analysis.sampled_loop` closes under a gain and :func:`flexarm.control.lqr`
designs a gain on.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ._checks import positive
from .errors import ConfigError, shown
from .hardware import Drive, Sensors
from .measurement import MeasurementLayout
from .model import ArmModel

FloatArray = NDArray[np.float64]


def continuous_poles(z: NDArray[np.complex128], sample_rate: float) -> NDArray[np.complex128]:
    """Discrete eigenvalues z as continuous poles log(z) fs (1/s), those at z = 0 left out (the
    low-pass states of a gauge without one, beside one with: nothing reaches them), slowest last."""
    s = np.log(np.asarray(z, dtype=complex)[z != 0]) * sample_rate
    return s[np.argsort(s.real)]


def sampled_parts(
    model: ArmModel,
    drives: Sequence[Drive],
    sensors: Sensors,
    sample_rate: float,
    theta: ArrayLike | None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(Phi, Gamma, Y) of :func:`flexarm.analysis.sampled_open_loop`."""
    if not isinstance(model, ArmModel):
        raise ConfigError(f"model = {shown(model)}: give a flexarm.ArmModel (ArmModel(arm))")
    if not isinstance(sensors, Sensors):
        raise ConfigError(f"sensors = {shown(sensors)}: give a flexarm.hardware.Sensors")
    if drives is None or not all(isinstance(d, Drive) for d in drives):
        raise ConfigError(f"drives = {shown(drives)}: give one flexarm.hardware.Drive per joint")
    positive("sample_rate", sample_rate, "Hz")
    N, n = model.n_links, model.n_coordinates
    lay = MeasurementLayout(N)
    if len(drives) != N:
        raise ConfigError(f"drives: {len(drives)} given for {N} joints")
    if len(sensors.encoder_resolution) != N or len(sensors.gauge_noise) != N:
        raise ConfigError(f"sensors: encoder_resolution and gauge_noise need {N} entries each")
    A, B, _, _ = model.linear_matrices(theta)
    A = A.copy()
    A[:, n : n + N] -= B @ np.diag([d.viscous_friction for d in drives])  # hub viscous friction
    Bi = B @ np.diag([d.ktg for d in drives])  # current input
    Ts = 1.0 / sample_rate
    E = scipy.linalg.expm(np.block([[A, Bi], [np.zeros((N, 2 * n + N))]]) * Ts)
    Ad, Bd = E[: 2 * n, : 2 * n], E[: 2 * n, 2 * n :]
    rows, _ = model.output_matrix(("hub_angle", "gauge_deflection_angle"))
    b, a = sensors.velocity_filter(sample_rate)
    gb, ga = sensors.gauge_filter(N, sample_rate)
    rb, ra, rlow = sensors.gauge_rate_filter(N, sample_rate)
    lowpass = sensors.has_gauge_lowpass
    og = 2 * n + 4 * N  # the gauge low-passes' states, if any
    nx = og + (2 * N if lowpass else 0)  # 2 filter states per filtered channel, 2N channels
    gauge = np.zeros((N, nx))  # what each gauge reads before its low-pass (its calibration scale in)
    gauge[:, :n] = rows[N:] * sensors.gauge_scales(N)[:, None]
    pos = np.zeros((2 * N, nx))  # channel c: theta_1..N, then alpha_1..N (after the low-pass)
    pos[:N, :n] = rows[:N]
    pos[N:] = gb[:, :1] * gauge  # alpha = gb0 g (+ zg0): b0 = 1 on a gauge without a low-pass
    if lowpass:
        for i in range(N):
            pos[N + i, og + 2 * i] += 1.0
    Z0 = np.zeros((2 * N, nx))
    for c in range(2 * N):
        Z0[c, 2 * n + 2 * c] = 1.0
    # each channel's rate filter (the hubs', then the gauges') and its input: the channel as read,
    # or the gauge before its low-pass where the rate is the low-pass's derivative
    fbs, fas = np.vstack([np.broadcast_to(b, (N, 3)), rb]), np.vstack([np.broadcast_to(a, (N, 3)), ra])
    rin = np.where(np.r_[np.zeros(N, dtype=bool), rlow][:, None], np.vstack([pos[:N], gauge]), pos)
    vel = fbs[:, :1] * rin + Z0  # filter output v = b0 u + z0 (transposed direct form II)
    Y = np.zeros((lay.size, nx))
    Y[lay.hub_angle], Y[lay.deflection] = pos[:N], pos[N:]
    Y[lay.hub_rate], Y[lay.deflection_rate] = vel[:N], vel[N:]
    Acl = np.zeros((nx, nx))
    Acl[: 2 * n, : 2 * n] = Ad
    for c in range(2 * N):
        k = 2 * n + 2 * c
        fb, fa = fbs[c], fas[c]
        Acl[k] = fb[1] * rin[c] - fa[1] * vel[c]
        Acl[k, k + 1] += 1.0
        Acl[k + 1] = fb[2] * rin[c] - fa[2] * vel[c]
    if lowpass:
        for i in range(N):
            k = og + 2 * i
            Acl[k] = gb[i, 1] * gauge[i] - ga[i, 1] * pos[N + i]
            Acl[k, k + 1] += 1.0
            Acl[k + 1] = gb[i, 2] * gauge[i] - ga[i, 2] * pos[N + i]
    gam = np.zeros((nx, N))
    gam[: 2 * n] = Bd
    return Acl, gam, Y
