"""Replay a measured rig experiment in simulation and say how far off the model is.

:func:`replay` runs the recorded experiment on a model: the recorded
controller (gains, 40 Hz velocity filters, 500 Hz, current limit, zero-order
hold), the recorded references, the rig's sensors (encoder quantisation, the
gauges' deflection angle of docs/design.md, section 2), starting at the recorded hub
angles at rest. :func:`compare` measures the difference: RMSE of each hub
angle, deflection angle and current, peak deflections, and frequency and
damping of the free ringing of the links (:func:`free_ringing`). :func:`goals`
holds the metrics against the validation goals (:data:`GOALS`), and
:func:`residual_spectra` says where in frequency the model misses.

Which ringing is a mode: after an edge of joint 1's reference the gauges make
one forced swing lasting the reference's smoothed ramp (~0.9 s on the Quanser
records), a property of the reference and the loop, not of the arm. After an
edge of the outermost joint both gauges ring freely, in phase, for many
cycles, with the hubs held by their friction: the arm's first locked-joint
mode. The ringing metric is therefore measured after the outermost joint's
edges, from :data:`RINGING_START_S` after the edge, over :data:`RINGING_LENGTH_S`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._checks import count, real
from ._checks import positive as _positive
from ._io import save_figure, writable_dir, write_text
from .errors import ConfigError
from .hardware import QUANSER_CURRENT_LIMIT_A, Drive, Sensors, quanser_sensors
from .measurement import MeasurementLayout
from .model import ArmModel
from .params import Arm
from .results import SimulationResult
from .rig import RigRecord, sidecar_discretisation
from .simulate import simulate

__all__ = [
    "GOALS",
    "compare",
    "free_ringing",
    "hold_ringing",
    "hold_ringing_rms",
    "hold_spectrum",
    "hold_windows",
    "goal_matrix_csv",
    "goal_matrix_markdown",
    "goals",
    "replay",
    "residual_spectra",
    "ringing",
    "ringing_rows",
    "unfiltered_gauges",
    "validate",
]

#: The validation goals: (metric, threshold, unit); a metric meets its goal when |value| <= threshold.
GOALS: dict[str, tuple[float, str]] = {
    "hub_angle_rmse_deg": (0.4, "deg"),
    "deflection_angle_rmse_deg": (0.2, "deg"),
    "peak_deflection_error_pct": (15.0, "%"),
    "ringing_frequency_error_pct": (5.0, "%"),
    "current_rmse_A": (0.05, "A"),
}
#: Free-ringing window after an edge of the outermost joint: start (s after the edge) and length (s).
RINGING_START_S, RINGING_LENGTH_S = 0.6, 1.6

FloatArray = NDArray[np.float64]


def rig_drives(
    record: RigRecord, viscous: Sequence[float] = (0.0, 0.0), coulomb: Sequence[float] = (0.0, 0.0)
) -> tuple[Drive, ...]:
    """The record's drives (Ktg and current limit from the sidecar) with the given friction.

    The sidecar's ``current_limit_A`` is one limit or one per joint (A); without one, Quanser's
    controller model's saturations, :data:`flexarm.hardware.QUANSER_CURRENT_LIMIT_A`.
    """
    ktg = record.meta.get("rig_parameters_recorded_with_the_run", {}).get("Ktg_N_m_per_A", [8.925, 0.87])
    lim = record.meta["controller"].get("current_limit_A", list(QUANSER_CURRENT_LIMIT_A))
    lims = [float(x) for x in lim] if isinstance(lim, list) else [float(lim)] * len(ktg)
    return tuple(
        Drive(ktg=float(k), current_limit=ilim, viscous_friction=float(v), coulomb_friction=float(c))
        for k, ilim, v, c in zip(ktg, lims, viscous, coulomb)
    )


def rig_sensors(record: RigRecord, *, quantise: bool = True) -> Sensors:
    """The record's sensors: encoder quanta and velocity filter from the sidecar, no added noise.

    The filter's discretisation is forward Euler where the sidecar's
    ``velocity_filter.discretisation`` says Euler (as Quanser's controller runs it, Simulink's
    ode1: docs/design.md, "Quanser's controller chain"), else Tustin.

    ``quantise=False`` drops the encoder quantisation (1.5e-5 rad, far below
    any RMSE of interest): identification uses it, because quantisation makes
    the cost piecewise constant at the small steps of a finite-difference
    Jacobian.
    """
    rp = record.meta.get("rig_parameters_recorded_with_the_run", {})
    vf = record.meta["controller"].get("velocity_filter", {})
    base = quanser_sensors()
    enc = tuple(rp.get("encoder_rad_per_count_at_load", base.encoder_resolution)) if quantise else (0.0, 0.0)
    disc = sidecar_discretisation(vf.get("discretisation", "tustin")) or "tustin"  # checked on load
    return Sensors(
        encoder_resolution=enc,
        gauge_noise=(0.0, 0.0),
        velocity_cutoff_hz=float(vf.get("cutoff_hz", 40.0)),
        velocity_damping=float(vf.get("damping", 0.9)),
        discretisation=disc,
    )


def replay(
    record: RigRecord,
    plant: Arm | ArmModel,
    *,
    drives: Sequence[Drive] | None = None,
    sensors: Sensors | None = None,
    substeps: int | None = None,
    window: slice | None = None,
    quantise: bool = True,
) -> SimulationResult:
    """Simulate the recorded experiment (see the module docstring) over ``window`` (samples).

    ``drives`` default to :func:`rig_drives` (no friction), ``sensors`` to
    :func:`rig_sensors` with ``quantise``: pass them to replay with other
    hardware elements (current amplifier, friction law, gauge scales; see
    :mod:`flexarm.hardware`), e.g. ``dataclasses.replace(rig_sensors(record),
    gauge_scale=(0.9, 1.1))``. Where the record's gauges read exactly 0 at its
    start (:meth:`flexarm.rig.RigRecord.gauge_dead_samples`: not live yet), the
    model's read 0 over the same samples (:attr:`Sensors.gauge_zero_until_s`,
    unless ``sensors`` set it: pass ``gauge_zero_until_s=(0.0, 0.0)`` for gauges
    live from the start), so the controller sees what the rig's saw and the
    comparison leaves them out. A record that starts at rest with a quantised
    gauge reading exactly 0 counts as not live until its first move; the
    model's gauge reads nearly 0 there too.
    """
    model = plant if isinstance(plant, ArmModel) else ArmModel(plant)
    sl = record.checked_window(window)
    ref = record.reference[sl]
    sensors = sensors if sensors is not None else rig_sensors(record, quantise=quantise)
    if sensors.gauge_bias_removal and not sensors.gauge_zero_until_s:
        sensors = _bias_removal(record, model, drives, sensors, sl, substeps)
    dead = record.gauge_zero_until_s(sl)
    if any(dead) and not sensors.gauge_zero_until_s:  # not live yet: the model's read 0 there too
        sensors = replace(sensors, gauge_zero_until_s=dead)
    # the record starts at rest: links straight, or bent by the cables (ArmModel.rest_configuration)
    q0 = model.rest_configuration(record.hub_angle[sl.start or 0])
    return simulate(
        model,
        controller=record.controller(),
        drives=tuple(drives or rig_drives(record)),
        sensors=sensors,
        sample_rate=record.sample_rate,
        duration=(ref.shape[0] - 1) / record.sample_rate,
        reference=np.ascontiguousarray(ref),
        q0=q0,
        substeps=substeps,
        raise_on_divergence=False,
        seed=0,
    )


def _bias_removal(
    record: RigRecord,
    model: ArmModel,
    drives: Sequence[Drive] | None,
    sensors: Sensors,
    sl: slice,
    substeps: int | None,
) -> Sensors:
    """``sensors`` for a replay of ``record`` over ``sl`` where the rig's software removed the
    gauges' bias over the record's leading zeros (:attr:`Sensors.gauge_bias_removal`).

    Each gauge's bias window is its leading zeros less the low-pass's delay
    (:meth:`Sensors.gauge_filter_delay`: the zeros the filter adds after the window). A replay
    from the record's start removes the bias itself; on a replay that starts later, a channel
    whose window has ended gets the bias as :attr:`Sensors.gauge_offset` (the model's own mean
    reading over the window, from a replay of the record's start through the same bias removal,
    so that a controller that feeds the gauges back saw the zeros the rig's saw), and a channel
    still in its window the rest of it (the model averages from the replay's start).
    """
    N, fs = model.n_links, record.sample_rate
    dead = np.array(record.gauge_dead_samples())
    window = np.maximum(dead - sensors.gauge_filter_delay(N, fs), 0)
    start = sl.start or 0
    if not window.any():
        return sensors
    if start == 0:
        return replace(sensors, gauge_zero_until_s=tuple(float(w) / fs for w in window))
    left = np.maximum(window - start, 0)  # the channels still in their window
    ended = (window > 0) & (left == 0)
    offset = np.zeros(N)
    if ended.any():
        pre = replay(
            record,
            model,
            drives=drives,
            sensors=replace(sensors, gauge_zero_until_s=tuple(float(w) / fs for w in window)),
            substeps=substeps,
            window=slice(0, int(window[ended].max())),
        )
        rows, _ = model.output_matrix(("gauge_deflection_angle",))
        raw = pre.q @ (rows * sensors.gauge_scales(N)[:, None]).T  # what each gauge read, rad
        for j in np.flatnonzero(ended):
            offset[j] = float(raw[: window[j], j].mean())
    return replace(
        sensors, gauge_offset=tuple(offset.tolist()), gauge_zero_until_s=tuple(float(w) / fs for w in left)
    )


def ringing(
    t: FloatArray, y: FloatArray, edges: Sequence[float], *, start: float = 0.15, length: float = 1.5
) -> list[dict[str, float]]:
    """Frequency (Hz) and damping ratio of the ringing of ``y`` after each edge time (s).

    Fits y ~ c + A exp(-zeta w t) cos(w sqrt(1 - zeta^2) t + phi) by least
    squares on [edge + start, edge + start + length); a window that runs past
    the data, or a fit that fails, is skipped.
    """
    out = []
    for te, w in ringing_slices(t, edges, start=start, length=length):
        p = damped_sine_fit(t[w] - t[w][0], y[w])
        if p is not None:
            out.append({"edge_s": float(te), "frequency_hz": float(p[2]), "damping_ratio": float(p[3])})
    return out


def ringing_slices(
    t: FloatArray, edges: Sequence[float], *, start: float = 0.15, length: float = 1.5
) -> list[tuple[float, slice]]:
    """(edge s, samples) of the ringing window [edge + start, edge + start + length) after each edge.

    ``t`` increasing, s. A window with fewer than 50 samples, or that runs past
    the data, is skipped.
    """
    real("ringing", "start", start)
    real("ringing", "length", length, positive=True)
    out = []
    for te in edges:
        m = np.flatnonzero((t >= te + start) & (t < te + start + length))
        if m.size >= 50 and te + start + length <= t[-1]:
            out.append((float(te), slice(int(m[0]), int(m[-1]) + 1)))
    return out


#: The held-hub band, Hz: link 2's first mode with both hubs held, which the records' raw gauge 2
#: rings at in every hold (5.55 Hz on the 2022 rig, 5.43 Hz on the 2011 one; docs/design.md).
HOLD_BAND_HZ = (4.0, 7.5)
#: Hold windows of :func:`hold_windows`: from this long (s) after the references settle to where they
#: move again, when at least :data:`HOLD_MIN_S` long (s).
HOLD_START_S, HOLD_MIN_S = 0.6, 1.0


def unfiltered_gauges(gauges: FloatArray, sensors: Sensors, sample_rate: float) -> FloatArray:
    """What each gauge read before its low-pass (rad, (K, N)): ``gauges`` (the filtered channels,
    as logged or simulated) inverted through ``sensors``' gauge low-pass
    (:meth:`~flexarm.hardware.Sensors.gauge_filter`) at ``sample_rate`` Hz.

    A forward-Euler low-pass (Quanser's) has a numerator of one term, b_d z^-d, so its input
    is its output's FIR image, u[k - d] = (y[k] + a_1 y[k-1] + a_2 y[k-2]) / b_d: exact, the
    rigs' raw readings to their ADC's quantum (``tests/test_rig.py``), whatever the filter's
    state before the first sample (u[k] needs y[k .. k + d] only, with d = 2 for a second-order
    filter and 1 for a first-order one). The last d samples, whose outputs come after the
    record, are NaN. A gauge without a low-pass is returned as it is; a Tustin low-pass (zeros
    at z = -1, no stable inverse) is refused.
    """
    _positive("unfiltered_gauges: sample_rate", sample_rate, "Hz")
    from scipy.signal import lfilter

    y = np.asarray(gauges, dtype=float)
    K, N = y.shape
    b, a = sensors.gauge_filter(N, sample_rate)
    out = np.full((K, N), np.nan)
    for j in range(N):
        nz = np.flatnonzero(b[j])
        if nz.size != 1:
            raise ConfigError(
                f"sensors: gauge {j + 1}'s low-pass ({sensors.discretisation}) has zeros and no stable "
                "inverse: its input cannot be recovered from its output ('euler' can)"
            )
        d = int(nz[0])
        v = lfilter(a[j], [b[j, d]], y[:, j])  # v[k] = u[k - d]; v[:d] would need y before the first
        out[: K - d, j] = v[d:]
    return out


def hold_windows(t: FloatArray, reference: FloatArray, start: float = 0.0) -> list[slice]:
    """The samples of each hold :func:`hold_ringing` measures: where no joint's reference moves,
    from :data:`HOLD_START_S` after it settles (the arm's own transient) to where it moves again,
    at least :data:`HOLD_MIN_S` long, none before ``start`` s (a gauge not live yet)."""
    real("hold_windows", "start", start, nonneg=True)
    ref = np.asarray(reference, dtype=float)
    tol = 1e-12 * max(float(np.abs(ref).max()), 1.0)
    still = np.all(np.abs(np.diff(ref, axis=0)) <= tol, axis=1)  # sample k to k + 1
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    out = []
    for s0, s1 in zip(edges[::2], edges[1::2]):  # still from sample s0 through sample s1
        first = t[s0] + HOLD_START_S if s0 > 0 else t[0]  # the record may start in a hold
        i = int(np.searchsorted(t, max(first, start)))
        if i <= s1 and t[s1] - t[i] >= HOLD_MIN_S:
            out.append(slice(i, s1 + 1))
    return out


def _ends_filled(x: FloatArray) -> FloatArray:
    """A copy of channels ``x`` (K,) or (K, N) with the NaN at each one's ends (where
    :func:`unfiltered_gauges` cannot know the reading) filled from its nearest known sample."""
    y = np.array(x, dtype=float)  # a copy: the caller's NaN stay
    for col in y.reshape(y.shape[0], -1).T:  # views into y
        known = np.flatnonzero(np.isfinite(col))
        col[: known[0]], col[known[-1] + 1 :] = col[known[0]], col[known[-1]]
    return y


def _hold_band(raw: FloatArray, sample_rate: float) -> FloatArray:
    """A raw gauge channel (K,) band-passed over :data:`HOLD_BAND_HZ` (4th order Butterworth,
    forward and backward), NaN at its ends filled from the nearest known sample first."""
    from scipy.signal import butter, sosfiltfilt

    if np.ndim(raw) != 1:
        raise ConfigError(f"raw: shape {np.shape(raw)}: must be one gauge channel, (K,)")
    x = _ends_filled(raw)
    sos = butter(4, HOLD_BAND_HZ, btype="band", fs=sample_rate, output="sos")
    return np.asarray(sosfiltfilt(sos, x))


def _hold_segments(raw: FloatArray, windows: Sequence[slice], sample_rate: float) -> list[FloatArray]:
    """Each hold window's samples of the band-passed channel, less 0.1 s at each end (a window
    that leaves fewer than 2 samples is refused in one line)."""
    _positive("sample_rate", sample_rate, "Hz")
    band = _hold_band(raw, sample_rate)
    trim = int(round(0.1 * sample_rate))
    segs = [band[w.start + trim : w.stop - trim] for w in windows]
    for w, seg in zip(windows, segs):
        if seg.size < 2:
            raise ConfigError(
                f"windows: the hold {w.start}:{w.stop} leaves {seg.size} samples after the 0.1 s trimmed at "
                "each end; a hold must be longer than 0.2 s (flexarm.validate.hold_windows gives >= 1 s)"
            )
    return segs


def hold_ringing(raw: FloatArray, windows: Sequence[slice], sample_rate: float) -> FloatArray:
    """The frequency (Hz) of the held-hub ringing in each hold window of one raw gauge channel.

    ``raw`` (K,) is a gauge's reading before its low-pass (:func:`unfiltered_gauges`; NaN at its
    ends, where unknown, filled from the nearest known sample), band-passed over :data:`HOLD_BAND_HZ` (4th
    order Butterworth, forward and backward); in each window, less 0.1 s at each end, the
    frequency is the least-squares slope of the analytic signal's unwrapped phase over 2 pi.
    Read it with :func:`hold_ringing_rms`: where the band holds little ringing, the phase slope
    is a mixture of the neighbouring modes' tails, not a frequency of its own.
    """
    return np.array([_phase_slope_hz(seg, sample_rate) for seg in _hold_segments(raw, windows, sample_rate)])


def _phase_slope_hz(seg: FloatArray, sample_rate: float) -> float:
    """The least-squares slope of a band-passed segment's analytic phase over 2 pi, Hz."""
    from scipy.signal import hilbert

    phase = np.unwrap(np.angle(hilbert(seg)))
    tt = np.arange(seg.size) / sample_rate
    return float(np.polyfit(tt, phase, 1)[0] / (2 * np.pi))


def hold_ringing_rms(raw: FloatArray, windows: Sequence[slice], sample_rate: float) -> FloatArray:
    """The size of the held-hub ringing in each hold window: the RMS of the channel band-passed
    as in :func:`hold_ringing`, over the same samples, in ``raw``'s unit (a sine of amplitude A
    at 5-6.5 Hz, inside the band, gives A / sqrt(2) to 1 %)."""
    return np.array([_rms(seg) for seg in _hold_segments(raw, windows, sample_rate)])


def _rms(seg: FloatArray) -> float:
    return float(np.sqrt(np.mean(seg**2)))


def free_ringing_windows(t: FloatArray, reference: FloatArray) -> list[slice]:
    """The samples of each window :func:`free_ringing` fits: after the outermost joint's edges."""
    edges = _edges(t, reference[:, -1])
    return [w for _, w in ringing_slices(t, edges, start=RINGING_START_S, length=RINGING_LENGTH_S)]


def damped_sine_fit(
    tt: FloatArray, yy: FloatArray, start: Sequence[float] | FloatArray | None = None
) -> FloatArray | None:
    """Least-squares fit of yy ~ c + A exp(-zeta w t) cos(w sqrt(1 - zeta^2) t + phi), w = 2 pi f.

    Returns [c, A, f (Hz), zeta, phi], or None when the fit fails or ends on
    its frequency bounds (0.2-5 times the window's spectral peak f0). Started
    from four phases at f0, zeta 0.05 (the best kept), or only from ``start``.
    """
    from scipy.optimize import least_squares

    yy0 = yy - yy.mean()
    spec = np.abs(np.fft.rfft(yy0 * np.hanning(yy0.size), 8 * yy0.size))
    freqs = np.fft.rfftfreq(8 * yy0.size, tt[1] - tt[0])
    f0 = float(freqs[1:][np.argmax(spec[1:])])

    def res(p: FloatArray) -> FloatArray:
        c, a, f, z, ph = p
        w = 2 * np.pi * f
        return c + a * np.exp(-z * w * tt) * np.cos(w * math.sqrt(max(1 - z * z, 1e-12)) * tt + ph) - yy

    lo, hi = [-np.inf, 0, 0.2 * f0, 0, -10], [np.inf, np.inf, 5 * f0, 0.9, 20]
    starts = (
        [np.clip(start, np.array(lo) + 1e-12, np.array(hi) - 1e-12)]
        if start is not None
        else [
            [yy.mean(), np.ptp(yy) / 2, f0, 0.05, ph] for ph in np.linspace(0, 2 * np.pi, 4, endpoint=False)
        ]
    )
    best = None
    for p0 in starts:
        r = least_squares(res, p0, bounds=(lo, hi))
        if best is None or r.cost < best.cost:
            best = r
    on_bound = best is not None and not (0.21 * f0 < best.x[2] < 4.9 * f0)
    if best is None or not best.success or on_bound:  # a fit on its frequency bound is no result
        return None
    return np.asarray(best.x, dtype=float)


def _edges(t: FloatArray, ref: FloatArray) -> list[float]:
    d = np.abs(np.diff(ref))
    if d.size == 0 or d.max() <= 0:  # a replay that diverged at its first step has one sample
        return []
    idx = np.flatnonzero(d > 0.5 * d.max())
    starts = [int(i) for k, i in enumerate(idx) if k == 0 or i - idx[k - 1] > 10]
    return [float(t[i]) for i in starts]


def _replayed_window(record: RigRecord, result: SimulationResult, window: slice | None, who: str) -> slice:
    """``record.checked_window(window)``, refused in one line where ``result`` (a replay over it, or
    the part before it stopped) has more samples than the window or other joints than the record."""
    sl = record.checked_window(window)
    n, span = result.t.size, sl.stop - sl.start
    if n > span or result.n_joints != record.hub_angle.shape[1]:
        raise ConfigError(
            f"{who}: the result has {n} samples of {result.n_joints} joints, the window {span} of "
            f"{record.hub_angle.shape[1]}: compare a replay with the window it was run on"
        )
    return sl


def compare(record: RigRecord, result: SimulationResult, window: slice | None = None) -> dict[str, Any]:
    """Metrics of simulation against measurement over ``window`` (sample slice of the record)."""
    sl = _replayed_window(record, result, window, "compare")
    n = result.t.size
    meas_theta = record.hub_angle[sl][:n]
    meas_alpha = record.deflection_angle[sl][:n]
    meas_i = record.current_command[sl][:n]
    lay = MeasurementLayout(result.n_joints)
    sim_theta = result.measurement[:, lay.hub_angle]
    sim_alpha = result.measurement[:, lay.deflection]
    sim_i = result.current_command

    def rmse(a: FloatArray, b: FloatArray) -> list[float]:
        return [float(x) for x in np.sqrt(np.mean((a - b) ** 2, axis=0))]

    dead_in = record.gauge_dead_in(sl)  # samples from the window's start
    dead = [min(d, n) for d in dead_in]
    t = result.t
    out: dict[str, Any] = {
        "simulation": {"success": result.success, "message": result.message, "substeps": result.substeps},
        "samples": int(n),
        "hub_angle_rmse_deg": [math.degrees(x) for x in rmse(sim_theta, meas_theta)],
        # over the samples where the record's gauge was live (both read 0 before); none: NaN
        "deflection_angle_rmse_deg": [
            math.degrees(rmse(sim_alpha[d:, j : j + 1], meas_alpha[d:n, j : j + 1])[0]) if d < n else math.nan
            for j, d in enumerate(dead)
        ],
        "gauge_not_live_s": [d / record.sample_rate for d in dead_in],
        "current_rmse_A": rmse(sim_i, meas_i),
        "peak_deflection_angle_deg": {
            "measured": [math.degrees(float(x)) for x in np.abs(meas_alpha).max(axis=0)],
            "simulated": [math.degrees(float(x)) for x in np.abs(sim_alpha).max(axis=0)],
        },
        "current_saturated_fraction": [
            float(np.mean(np.abs(result.current[:, j]) >= 0.999 * float(dr["current_limit"])))
            for j, dr in enumerate(result.config["drives"])
        ],
    }
    out["ringing"] = free_ringing(t, record.reference[sl][:n], meas_alpha, sim_alpha)
    out["held_hub_ringing"] = held_hub_ringing(record, result, sl)
    return out


def record_gauge_chain(record: RigRecord) -> Sensors | None:
    """The gauge low-pass the record's software ran (its sidecar's ``controller.gauge_filter``:
    ``cutoff_hz``, ``damping``, ``discretisation``), or None where the sidecar gives none."""
    gf = record.meta.get("controller", {}).get("gauge_filter")
    if not gf:
        return None
    n = record.hub_angle.shape[1]
    return Sensors(
        gauge_cutoff_hz=(float(gf["cutoff_hz"]),) * n,
        gauge_damping=float(gf["damping"]),
        discretisation=sidecar_discretisation(gf["discretisation"]) or "tustin",  # checked on load
    )


def _held_raw_gauges(
    record: RigRecord, result: SimulationResult, window: slice | None = None
) -> tuple[FloatArray, FloatArray, list[slice], str] | None:
    """The rig's and the model's raw gauge readings (K, N) rad, the hold windows and where the
    record's low-pass came from (:func:`held_hub_ringing`), or None where either low-pass has no
    exact inverse, neither the sidecar nor the run names one, the run ended early or the record
    has no hold."""
    sl = record.checked_window(window)
    if not result.success or result.t.size != sl.stop - sl.start:
        return None
    run = Sensors(**result.config["sensors"])
    chain, source = record_gauge_chain(record), "sidecar"
    if chain is None and run.has_gauge_lowpass:  # the replay's gauge chain stands for the rig's
        chain, source = run, "replay"
    if chain is None:
        return None
    lay = MeasurementLayout(result.n_joints)
    fs = record.sample_rate
    try:
        sim_raw = unfiltered_gauges(result.measurement[:, lay.deflection], run, fs)
        rig_raw = unfiltered_gauges(record.deflection_angle[sl], chain, fs)
    except ConfigError:
        return None
    t = record.t[sl] - record.t[sl.start or 0]
    holds = hold_windows(t, record.reference[sl], start=max(record.gauge_zero_until_s(sl), default=0.0))
    return (rig_raw, sim_raw, holds, source) if holds else None


def hold_spectrum(
    raw: FloatArray, windows: Sequence[slice], sample_rate: float
) -> tuple[FloatArray, FloatArray]:
    """Amplitude spectrum of raw gauge channels over the hold windows: (frequency Hz (F,),
    amplitude (F, N), or (F,) for a (K,) ``raw``, in ``raw``'s unit), each window's mean
    removed, Hann-windowed and scaled so that a sine of amplitude A reads A at its frequency,
    the windows' spectra combined as an RMS. Each window is taken whole (the Hann window tapers
    its ends; :func:`hold_ringing` trims 0.1 s at each instead).

    ``raw`` is (K,) or (K, N); NaN at its ends (:func:`unfiltered_gauges`'s last samples) are
    filled from the nearest known one, as in :func:`hold_ringing`. No window: refused in one line.
    """
    _positive("hold_spectrum: sample_rate", sample_rate, "Hz")
    if not windows:
        raise ConfigError("windows: no hold window given (flexarm.validate.hold_windows finds them)")
    x = _ends_filled(raw)
    x = x[:, None] if x.ndim == 1 else x
    nfft = max(8192, 1 << int(np.ceil(np.log2(max(w.stop - w.start for w in windows)))))
    power = np.zeros((nfft // 2 + 1, x.shape[1]))
    for w in windows:
        seg = x[w] - x[w].mean(axis=0)
        hann = np.hanning(seg.shape[0])[:, None]
        power += (2.0 * np.abs(np.fft.rfft(seg * hann, nfft, axis=0)) / hann.sum()) ** 2
    amp = np.sqrt(power / len(windows))
    freq = np.asarray(np.fft.rfftfreq(nfft, 1.0 / sample_rate), dtype=np.float64)
    return freq, amp[:, 0] if np.ndim(raw) == 1 else amp


def _holds_figure(record: RigRecord, result: SimulationResult, window: slice, path: Path, title: str) -> bool:
    """Both raw gauges' amplitude spectra over the holds, rig and model (:func:`hold_spectrum`),
    the held-hub band shaded; False (nothing written) where :func:`_held_raw_gauges` gives none."""
    held = _held_raw_gauges(record, result, window)
    if held is None:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rig_raw, sim_raw, holds, _ = held
    f, rig = hold_spectrum(np.degrees(rig_raw), holds, record.sample_rate)
    _, sim = hold_spectrum(np.degrees(sim_raw), holds, record.sample_rate)
    fig, axes = plt.subplots(1, rig.shape[1], figsize=(12, 3.8), squeeze=False)
    for j, ax in enumerate(axes[0]):
        ax.semilogy(f[1:], rig[1:, j], color="k", lw=1.0, label="measured (rig)")
        ax.semilogy(f[1:], sim[1:, j], color="C1", lw=0.9, label="simulated")
        ax.axvspan(*HOLD_BAND_HZ, color="C0", alpha=0.1, label="held-hub band")
        shown = f <= 20.0
        low = min(rig[1:][shown[1:], j].min(), sim[1:][shown[1:], j].min())
        ax.set_xlim(0, 20)
        if low > 0:  # log scale over what is shown (a model without gauge noise falls far lower above)
            ax.set_ylim(bottom=0.5 * low)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("amplitude (deg)")
        ax.set_title(f"raw gauge {j + 1}, over {len(holds)} holds")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)
    return True


def held_hub_ringing(record: RigRecord, result: SimulationResult, window: slice | None = None) -> dict | None:
    """The outer gauge's held-hub ringing in each hold (:func:`hold_windows`): its frequency
    (:func:`hold_ringing`: link 2's first mode with the hubs held, Hz) and its size
    (:func:`hold_ringing_rms`, deg RMS), measured and simulated, each in its raw reading.

    The record's channel is inverted through the low-pass its sidecar names
    (:func:`record_gauge_chain`; ``record_gauge_chain`` ``"sidecar"``), or, where it names none,
    through the run's own, which the replay then assumed the rig ran (``"replay"``: an
    identified rig's record under an older sidecar); the simulated one through the run's own
    sensors (:func:`unfiltered_gauges`). The logged channel keeps an eighth of this ringing
    through Quanser's 2 Hz low-pass, so the other metrics barely see it. None where either
    low-pass has no exact inverse (Tustin), neither the sidecar nor the run has one, the run ended
    early, or the record has no hold.
    """
    held = _held_raw_gauges(record, result, window)
    if held is None:
        return None
    rig_raw, sim_raw, holds, source = held
    fs = record.sample_rate
    # each channel band-passed once, for both the frequency and the size
    rig_segs, sim_segs = (_hold_segments(raw[:, -1], holds, fs) for raw in (rig_raw, sim_raw))
    meas, sim = (np.array([_phase_slope_hz(g, fs) for g in segs]) for segs in (rig_segs, sim_segs))
    meas_rms, sim_rms = (np.degrees([_rms(g) for g in segs]) for segs in (rig_segs, sim_segs))
    return {
        "link": result.n_joints,
        "band_hz": list(HOLD_BAND_HZ),
        "measured_hz": meas.tolist(),
        "simulated_hz": sim.tolist(),
        "median_measured_hz": float(np.median(meas)),
        "median_simulated_hz": float(np.median(sim)),
        "measured_rms_deg": meas_rms.tolist(),
        "simulated_rms_deg": sim_rms.tolist(),
        "median_measured_rms_deg": float(np.median(meas_rms)),
        "median_simulated_rms_deg": float(np.median(sim_rms)),
        "record_gauge_chain": source,
    }


def free_ringing(t: FloatArray, reference: FloatArray, measured: FloatArray, simulated: FloatArray) -> dict:
    """Free ringing of each gauge after the outermost joint's reference edges (module docstring).

    Parameters
    ----------
    t : (K,) s
    reference : (K, N) rad
        The hub references; the edges of column N-1 are used.
    measured, simulated : (K, N) rad
        Deflection angles of the rig and of the model.

    Returns
    -------
    dict
        ``link{i}``: ``measured`` and ``simulated`` lists of :func:`ringing` fits
        (edge s, frequency Hz, damping ratio), and ``frequency_error_pct``, the
        median simulated frequency over the median measured one, minus 1, in %
        (None when either side has no fit).
    """
    edges = _edges(t, reference[:, -1])
    ring: dict[str, Any] = {}
    for j in range(measured.shape[1]):
        kw = {"start": RINGING_START_S, "length": RINGING_LENGTH_S}
        m, s = ringing(t, measured[:, j], edges, **kw), ringing(t, simulated[:, j], edges, **kw)
        err = None
        if m and s:
            fm = float(np.median([x["frequency_hz"] for x in m]))
            fs = float(np.median([x["frequency_hz"] for x in s]))
            err = 100.0 * (fs / fm - 1.0)
        ring[f"link{j + 1}"] = {"measured": m, "simulated": s, "frequency_error_pct": err}
    return ring


def ringing_rows(
    record: RigRecord, metrics: dict[str, Any], window: slice | None = None
) -> list[dict[str, Any]]:
    """One row per outer-joint edge and link of :func:`free_ringing`'s fits in ``metrics``
    (:func:`compare` of ``record`` over ``window``, edge times from the window's start): the hubs'
    references where the ringing is fitted (deg), rig and model frequency (Hz) and damping ratio,
    and the frequency error (%); where one side has no fit at an edge, its cells and the error read
    "-".

    The goal judges the medians; these rows show what the medians hide, such as a rig that rings at
    another frequency in each of two mirror-image holds.
    """
    sl = window or slice(0, record.t.size)
    t, ref = record.t[sl] - record.t[sl][0], record.reference[sl]

    def cell(fit: dict[str, float] | None, key: str, fmt: str) -> str:
        return "-" if fit is None else format(fit[key], fmt)

    rows = []
    for link, r in metrics["ringing"].items():
        meas = {x["edge_s"]: x for x in r["measured"]}
        sim = {x["edge_s"]: x for x in r["simulated"]}  # the same edges (one reference)
        for edge in sorted(meas.keys() | sim.keys()):
            m, s = meas.get(edge), sim.get(edge)
            k = min(int(np.searchsorted(t, edge + RINGING_START_S)), t.size - 1)
            err = "-"
            if m is not None and s is not None:
                err = f"{100 * (s['frequency_hz'] / m['frequency_hz'] - 1):+.2g}"
            rows.append(
                {
                    "record": Path(record.source).name,
                    "edge (s)": f"{edge:.2f}",
                    "hub references (deg)": " / ".join(f"{math.degrees(v):+.3g}" for v in ref[k]),
                    "gauge": link.replace("link", ""),
                    "rig Hz": cell(m, "frequency_hz", ".4g"),
                    "model Hz": cell(s, "frequency_hz", ".4g"),
                    "freq err %": err,
                    "rig zeta": cell(m, "damping_ratio", ".3g"),
                    "model zeta": cell(s, "damping_ratio", ".3g"),
                }
            )
    return rows


def goals(metrics: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Each goal of :data:`GOALS` for a :func:`compare` result: per link, value and met or not.

    The peak deflection error is (simulated peak / measured peak - 1) in %; the
    ringing error is :func:`free_ringing`'s. A value that could not be measured
    (no ringing fit) is None and does not meet its goal.

    Returns
    -------
    dict
        metric name -> {"values": [per link], "met": [per link bool], "goal": threshold, "unit": unit}.
    """
    pk = metrics["peak_deflection_angle_deg"]
    values: dict[str, list[float | None]] = {
        "hub_angle_rmse_deg": list(metrics["hub_angle_rmse_deg"]),
        "deflection_angle_rmse_deg": list(metrics["deflection_angle_rmse_deg"]),
        "peak_deflection_error_pct": [
            100.0 * (s / m - 1.0) if m > 0 else None for s, m in zip(pk["simulated"], pk["measured"])
        ],
        "ringing_frequency_error_pct": [
            metrics["ringing"][k]["frequency_error_pct"] for k in sorted(metrics["ringing"])
        ],
        "current_rmse_A": list(metrics["current_rmse_A"]),
    }
    out = {}
    for name, (limit, unit) in GOALS.items():
        vals = values[name]
        met = [v is not None and math.isfinite(v) and abs(v) <= limit for v in vals]
        out[name] = {"values": vals, "met": met, "goal": limit, "unit": unit}
    return out


_GOAL_LABELS = {
    "hub_angle_rmse_deg": "hub RMSE deg",
    "deflection_angle_rmse_deg": "deflection RMSE deg",
    "peak_deflection_error_pct": "peak deflection err %",
    "ringing_frequency_error_pct": "ringing freq err %",
    "current_rmse_A": "current RMSE A",
}


def _goal_cell(g: dict[str, Any]) -> str:
    def one(v: float | None, ok: bool) -> str:
        return ("n/a" if v is None else f"{v:.3g}") + (" met" if ok else " NOT met")

    return " / ".join(one(v, ok) for v, ok in zip(g["values"], g["met"]))


def goal_matrix_rows(rows: dict[str, dict[str, Any]]) -> list[dict[str, str]]:
    """Table rows (judged window -> one cell per goal, links 1 / 2) of :func:`goals` results."""
    out = []
    for window, g in rows.items():
        row = {"judged window": window}
        for name, (limit, _unit) in GOALS.items():
            row[f"{_GOAL_LABELS[name]} (<= {limit:g})"] = _goal_cell(g[name])
        out.append(row)
    return out


def goal_matrix_markdown(rows: dict[str, dict[str, Any]]) -> str:
    """The goal matrix as a markdown table (rows: judged windows; cells: link 1 / link 2, met or not)."""
    table = goal_matrix_rows(rows)
    if not table:
        return ""
    cols = list(table[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(r[c] for c in cols) + " |" for r in table]
    return "\n".join(lines) + "\n"


def goal_matrix_csv(rows: dict[str, dict[str, Any]]) -> str:
    """The goal matrix as CSV: one line per judged window, metric and link (value, goal, met)."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["judged window", "metric", "link", "value", "goal", "unit", "met"])
    for window, g in rows.items():
        for name, e in g.items():
            for j, (v, ok) in enumerate(zip(e["values"], e["met"])):
                w.writerow([window, name, j + 1, "" if v is None else f"{v:.6g}", e["goal"], e["unit"], ok])
    return buf.getvalue()


def residual_spectra(
    record: RigRecord, result: SimulationResult, window: slice | None = None, nperseg: int = 1024
) -> dict[str, Any]:
    """Welch power spectral density of model minus rig, per channel: where in frequency the model misses.

    Returns
    -------
    dict
        ``frequency_hz`` (F,) Hz and, for each channel, a (F, 2) PSD: ``hub_angle`` and
        ``deflection_angle`` in deg^2/Hz, ``current_command`` in A^2/Hz.
    """
    from scipy.signal import welch

    sl = _replayed_window(record, result, window, "residual_spectra")
    count("residual_spectra: nperseg", nperseg, least=8, unit="samples")
    n = result.t.size
    lay = MeasurementLayout(result.n_joints)
    chans = {
        "hub_angle": (np.degrees(result.measurement[:, lay.hub_angle] - record.hub_angle[sl][:n])),
        "deflection_angle": np.degrees(
            result.measurement[:, lay.deflection] - record.deflection_angle[sl][:n]
        ),
        "current_command": result.current_command - record.current_command[sl][:n],
    }
    out: dict[str, Any] = {}
    for name, r in chans.items():
        f, p = welch(r, fs=record.sample_rate, nperseg=min(nperseg, n), axis=0)
        out["frequency_hz"] = f
        out[name] = p
    return out


def _spectra_figure(spectra: dict[str, Any], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = spectra["frequency_hz"]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, (name, unit) in zip(
        axes, (("hub_angle", "deg^2/Hz"), ("deflection_angle", "deg^2/Hz"), ("current_command", "A^2/Hz"))
    ):
        for j in range(spectra[name].shape[1]):
            ax.semilogy(f[1:], spectra[name][1:, j], lw=0.9, label=f"joint/link {j + 1}")
        ax.set_xlim(0, 30)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(f"PSD of model - rig ({unit})")
        ax.set_title(name.replace("_", " "))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def _figure(record: RigRecord, result: SimulationResult, window: slice, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = result.t.size
    t = result.t
    lay = MeasurementLayout(result.n_joints)
    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    rows: list[tuple[str, FloatArray, FloatArray, Any]] = [
        ("hub angle (deg)", record.hub_angle, result.measurement[:, lay.hub_angle], np.degrees),
        (
            "gauge deflection angle (deg)",
            record.deflection_angle,
            result.measurement[:, lay.deflection],
            np.degrees,
        ),
        ("current command (A)", record.current_command, result.current_command, lambda x: x),
    ]
    for r, (label, meas, sim, f) in enumerate(rows):
        for j in range(2):
            ax = axes[r, j]
            ax.plot(t, f(meas[window][:n, j]), color="k", lw=1.0, label="measured (rig)")
            ax.plot(t, f(sim[:, j]), color="C1", lw=0.8, label="simulated")
            if r == 0:
                ax.plot(
                    t,
                    np.degrees(record.reference[window][:n, j]),
                    color="0.6",
                    ls="--",
                    lw=0.8,
                    label="reference",
                )
                ax.set_title(f"link {j + 1}")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(title)
    save_figure(fig, path)


def validate(
    record: RigRecord,
    plant: Arm | ArmModel,
    out_dir: str | Path,
    *,
    label: str = "model",
    drives: Sequence[Drive] | None = None,
    sensors: Sensors | None = None,
) -> dict[str, Any]:
    """Replay, compare, and write ``summary.json``, ``validation.png`` and ``report.html`` to ``out_dir``."""
    return validate_records([(record, plant, drives, sensors)], out_dir, label=label)[record.source]


def validate_records(
    cases: Sequence[tuple[RigRecord, Arm | ArmModel, Sequence[Drive] | None, Sensors | None]],
    out_dir: str | Path,
    *,
    label: str | Sequence[str] = "model",
    parameters: Sequence[dict[str, Any]] = (),
    judged: Sequence[tuple[str, dict[str, Any]]] = (),
) -> dict[str, Any]:
    """Replay each (record, plant, drives, sensors) case and write its overlay, spectra and the report.

    ``label`` names the plant in titles and summaries: one for all cases, or one per case (each
    packaged record on its own rig's preset).

    Written to ``out_dir``: ``summary.json`` (the :func:`compare` metrics and
    :func:`goals` of the first record at the top level, and of every record
    under ``records``, keyed by record source), ``goals.md`` and
    ``goals.csv`` (the goal matrix, one row per record), ``validation.png``
    (first record) and ``validation-<record>.png`` (overlays of rig and model),
    ``spectra-<record>.png`` (:func:`residual_spectra`), ``holds-<record>.png`` (the raw
    gauges' :func:`hold_spectrum`, rig and model, where the record's gauge low-pass can be
    inverted), and ``report.html`` with all of them and the ``parameters`` table (rows of plain values).
    ``judged``: further goal matrices, (title, row title -> :func:`goals` result), each a section
    of the report after the whole records' goals and under ``judged`` in ``summary.json`` (``flexarm
    validate``: the packaged identification's judgement on what it did not fit).
    """
    from .report import Section, write_report

    out = writable_dir(out_dir)
    summaries: dict[str, Any] = {}
    goal_rows: dict[str, Any] = {}
    figures: list[tuple[Path, str]] = []
    rings: list[dict[str, Any]] = []
    labels = [label] * len(cases) if isinstance(label, str) else list(label)
    if len(labels) != len(cases):
        raise ConfigError(f"label: {len(labels)} labels for {len(cases)} cases (give one, or one per case)")
    for k, (record, plant, drives, sensors) in enumerate(cases):
        model = plant if isinstance(plant, ArmModel) else ArmModel(plant)
        sl = slice(0, record.t.size)
        res = replay(record, model, drives=drives, sensors=sensors, window=sl)
        metrics = compare(record, res, sl)
        g = goals(metrics)
        rings += ringing_rows(record, metrics, sl)
        stem = Path(record.source).stem
        summaries[record.source] = {"record": record.source, "arm": labels[k], **metrics, "goals": g}
        goal_rows[f"{stem} (whole record)"] = g
        title = f"{labels[k]} against {Path(record.source).name}"
        names = [f"validation-{stem}.png", f"spectra-{stem}.png"] + (["validation.png"] if k == 0 else [])
        _figure(record, res, sl, out / names[0], title)
        _spectra_figure(residual_spectra(record, res, sl), out / names[1], f"residual spectra, {title}")
        if k == 0:
            _figure(record, res, sl, out / "validation.png", title)
        figures += [
            (out / names[0], f"rig and model, {stem}"),
            (out / names[1], f"Welch PSD of model - rig, {stem}"),
        ]
        holds_png = out / f"holds-{stem}.png"
        if _holds_figure(record, res, sl, holds_png, f"the gauges' raw readings in the holds, {title}"):
            figures.append(
                (
                    holds_png,
                    f"raw gauges' amplitude spectra over the holds (the gauge low-pass inverted), {stem}",
                )
            )
    first = next(iter(summaries.values()))  # at the top level as before; every record under "records"
    doc = {**first, "records": summaries}
    if judged:
        doc["judged"] = {title: rows for title, rows in judged}
    write_text(out / "summary.json", json.dumps(doc, indent=2, default=_json_default))
    write_text(out / "goals.md", goal_matrix_markdown(goal_rows))
    write_text(out / "goals.csv", goal_matrix_csv(goal_rows))
    sections = [
        Section(
            "Goals",
            text="Each cell: link (joint) 1 / 2, met or not. Ringing: free ringing after the outermost "
            f"joint's edges, {RINGING_START_S:g} s after the edge, {RINGING_LENGTH_S:g} s long.",
            table=goal_matrix_rows(goal_rows),
        ),
        *(Section(title[:1].upper() + title[1:], table=goal_matrix_rows(rows)) for title, rows in judged),
        Section("Rig and model, residual spectra, the raw gauges in the holds", figures=figures),
        Section(
            "Free ringing after each edge",
            text="The damped-sine fit of each gauge after each of the outermost joint's edges, rig "
            "and model (the goal judges their medians), with the hubs' references where it is fitted.",
            table=rings,
        ),
    ]
    if parameters:
        sections.append(Section("Parameters (value, bound, the bound's source)", table=list(parameters)))
    write_report(out / "report.html", f"flexarm validate: {label}", sections)
    return summaries


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
