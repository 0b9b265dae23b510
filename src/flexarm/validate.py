"""Replay a measured rig experiment in simulation and say how far off the model is.

:func:`replay` runs the recorded experiment on a model: the recorded
controller (gains, 40 Hz velocity filters, 500 Hz, current limit, zero-order
hold), the recorded references, the rig's sensors (encoder quantisation, the
gauges' deflection angle of docs/design.md, section 2), starting at the recorded hub
angles at rest. :func:`compare` measures the difference: RMSE of each hub
angle, deflection angle and current, peak deflections, and frequency and
damping of the link ringing after each reference step.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._io import save_figure, writable_dir, write_text
from .hardware import Drive, Sensors, quanser_sensors
from .measurement import MeasurementLayout
from .model import ArmModel
from .params import Arm
from .results import SimulationResult
from .rig import RigRecord
from .simulate import simulate

__all__ = ["compare", "replay", "ringing", "validate"]

FloatArray = NDArray[np.float64]


def rig_drives(
    record: RigRecord, viscous: Sequence[float] = (0.0, 0.0), coulomb: Sequence[float] = (0.0, 0.0)
) -> tuple[Drive, ...]:
    """The record's drives (Ktg and current limit from the sidecar) with the given friction."""
    ktg = record.meta.get("rig_parameters_recorded_with_the_run", {}).get("Ktg_N_m_per_A", [8.925, 0.87])
    ilim = float(record.meta["controller"].get("current_limit_A", 0.94))
    return tuple(
        Drive(ktg=float(k), current_limit=ilim, viscous_friction=float(v), coulomb_friction=float(c))
        for k, v, c in zip(ktg, viscous, coulomb)
    )


def rig_sensors(record: RigRecord, *, quantise: bool = True) -> Sensors:
    """The record's sensors: encoder quanta and velocity filter from the sidecar, no added noise.

    ``quantise=False`` drops the encoder quantisation (1.5e-5 rad, far below
    any RMSE of interest): identification uses it, because quantisation makes
    the cost piecewise constant at the small steps of a finite-difference
    Jacobian.
    """
    rp = record.meta.get("rig_parameters_recorded_with_the_run", {})
    vf = record.meta["controller"].get("velocity_filter", {})
    base = quanser_sensors()
    enc = tuple(rp.get("encoder_rad_per_count_at_load", base.encoder_resolution)) if quantise else (0.0, 0.0)
    return Sensors(
        encoder_resolution=enc,
        gauge_noise=(0.0, 0.0),
        velocity_cutoff_hz=float(vf.get("cutoff_hz", 40.0)),
        velocity_damping=float(vf.get("damping", 0.9)),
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
    gauge_scale=(0.9, 1.1))``.
    """
    model = plant if isinstance(plant, ArmModel) else ArmModel(plant)
    sl = window or slice(0, record.t.size)
    ref = record.reference[sl]
    q0 = np.zeros(model.n_coordinates)
    q0[:2] = record.hub_angle[sl.start or 0]
    return simulate(
        model,
        controller=record.controller(),
        drives=tuple(drives or rig_drives(record)),
        sensors=sensors if sensors is not None else rig_sensors(record, quantise=quantise),
        sample_rate=record.sample_rate,
        duration=(ref.shape[0] - 1) / record.sample_rate,
        reference=np.ascontiguousarray(ref),
        q0=q0,
        substeps=substeps,
        raise_on_divergence=False,
        seed=0,
    )


def ringing(
    t: FloatArray, y: FloatArray, edges: Sequence[float], *, start: float = 0.15, length: float = 1.5
) -> list[dict[str, float]]:
    """Frequency (Hz) and damping ratio of the ringing of ``y`` after each edge time (s).

    Fits y ~ c + A exp(-zeta w t) cos(w sqrt(1 - zeta^2) t + phi) by least
    squares on [edge + start, edge + start + length); a window that runs past
    the data, or a fit that fails, is skipped.
    """
    from scipy.optimize import least_squares

    out = []
    for te in edges:
        m = (t >= te + start) & (t < te + start + length)
        if m.sum() < 50 or te + start + length > t[-1]:
            continue
        tt, yy = t[m] - t[m][0], y[m]
        yy0 = yy - yy.mean()
        spec = np.abs(np.fft.rfft(yy0 * np.hanning(yy0.size), 8 * yy0.size))
        freqs = np.fft.rfftfreq(8 * yy0.size, tt[1] - tt[0])
        f0 = float(freqs[1:][np.argmax(spec[1:])])

        def res(p: FloatArray, tt: FloatArray = tt, yy: FloatArray = yy) -> FloatArray:
            c, a, f, z, ph = p
            w = 2 * np.pi * f
            return c + a * np.exp(-z * w * tt) * np.cos(w * math.sqrt(max(1 - z * z, 1e-12)) * tt + ph) - yy

        best = None
        for ph in np.linspace(0, 2 * np.pi, 4, endpoint=False):
            r = least_squares(
                res,
                [yy.mean(), np.ptp(yy) / 2, f0, 0.05, ph],
                bounds=([-np.inf, 0, 0.2 * f0, 0, -10], [np.inf, np.inf, 5 * f0, 0.9, 20]),
            )
            if best is None or r.cost < best.cost:
                best = r
        if best is not None and best.success:
            out.append(
                {"edge_s": float(te), "frequency_hz": float(best.x[2]), "damping_ratio": float(best.x[3])}
            )
    return out


def _edges(t: FloatArray, ref: FloatArray) -> list[float]:
    d = np.abs(np.diff(ref))
    idx = np.flatnonzero(d > 0.5 * d.max()) if d.max() > 0 else np.array([], dtype=int)
    starts = [int(i) for k, i in enumerate(idx) if k == 0 or i - idx[k - 1] > 10]
    return [float(t[i]) for i in starts]


def compare(record: RigRecord, result: SimulationResult, window: slice | None = None) -> dict[str, Any]:
    """Metrics of simulation against measurement over ``window`` (sample slice of the record)."""
    sl = window or slice(0, record.t.size)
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

    t = result.t
    out: dict[str, Any] = {
        "simulation": {"success": result.success, "message": result.message, "substeps": result.substeps},
        "samples": int(n),
        "hub_angle_rmse_deg": [math.degrees(x) for x in rmse(sim_theta, meas_theta)],
        "deflection_angle_rmse_deg": [math.degrees(x) for x in rmse(sim_alpha, meas_alpha)],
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
    ring: dict[str, Any] = {}
    for j in range(2):
        edges = _edges(t, record.reference[sl][:n, j])
        ring[f"link{j + 1}"] = {
            "measured": ringing(t, meas_alpha[:, j], edges),
            "simulated": ringing(t, sim_alpha[:, j], edges),
        }
    out["ringing"] = ring
    return out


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
) -> dict[str, Any]:
    """Replay, compare, and write ``summary.json`` and ``validation.png`` to ``out_dir``."""
    out = writable_dir(out_dir)
    model = plant if isinstance(plant, ArmModel) else ArmModel(plant)
    sl = slice(0, record.t.size)
    res = replay(record, model, drives=drives, window=sl)
    summary = {"record": record.source, "arm": label, **compare(record, res, sl)}
    _figure(record, res, sl, out / "validation.png", f"{label} against {Path(record.source).name}")
    write_text(out / "summary.json", json.dumps(summary, indent=2))
    return summary
