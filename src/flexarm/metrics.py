"""The measures of one closed-loop run: tracking errors, deflections, effort, disturbance estimation.

Our reading of the paper's metrics (the paper defines only RMSE, eq. 24):

* hub angle error: theta_i - theta_d,i (deg);
* tip acceleration error: y_i'' - theta_d,i'' with y_i = theta_i + alpha_i
  the tip angle of eq. 1 (rad/s^2): the tip's angular acceleration against
  the reference's;
* deflection error: the tip deflection w_i(l_i) (mm), whose reference is 0;
* control effort: RMS and peak motor current (A); chattering: the total
  variation of the commanded current per second, sum |u_k+1 - u_k| / T (A/s).

The lumped disturbance an observer should estimate is computed exactly from
the run: d_i = P0_i theta_i'' - tau_i (N m), with theta'' from the truth
plant's equations of motion and tau the motor torque, so each observer's
estimation error, and whether the SMO's sliding condition a1 > |d| held, are
measured rather than assumed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .model import ArmModel
from .observers import SMO
from .scenario import StudySetup
from .simulate import SimulationResult

__all__ = ["metrics", "run_signals", "smo_diagnostics"]

FloatArray = NDArray[np.float64]


def run_signals(setup: StudySetup, res: SimulationResult) -> dict[str, FloatArray]:
    """Accelerations, tip angle and deflection, and the lumped disturbance of one run (module docstring)."""
    model: ArmModel = setup.plant
    N = model.n_links
    drives = setup.drives
    w = res.qd[:, :N]
    fric = np.array([dr.viscous_friction for dr in drives]) * w
    fric += np.array([dr.coulomb_friction for dr in drives]) * np.tanh(
        w / np.array([dr.coulomb_velocity for dr in drives])
    )
    tau_total = res.torque + res.disturbance - fric
    qdd = model.accelerations_series(res.q, res.qd, tau_total)
    C_tip, _ = model.output_matrix(("tip_angle",))
    C_def, _ = model.output_matrix(("tip_deflection",))
    ref_dd = np.column_stack([-((2 * np.pi * s.frequency_hz) ** 2) * s(res.t) for s in setup.reference])
    return {
        "qdd": qdd,
        "tip_angle_acceleration": qdd @ C_tip.T,
        "reference_acceleration": ref_dd,
        "tip_deflection": res.q @ C_def.T,
        "lumped_disturbance": setup.P0 * qdd[:, :N] - res.torque,
    }


def metrics(
    setup: StudySetup, res: SimulationResult, sig: dict[str, FloatArray], observer: Any = None
) -> dict[str, Any]:
    """Every metric of one run (units in the keys; one value per link unless noted)."""
    N = setup.plant.n_links
    T = res.t[-1] - res.t[0]

    def rms(a: FloatArray) -> list[float]:
        return [float(x) for x in np.sqrt(np.mean(a**2, axis=0))]

    settle = res.t >= min(1.0, 0.5 * res.t[-1])  # after the start-up transient (observers, reference)
    e = res.q[:, :N] - res.reference
    acc_err = sig["tip_angle_acceleration"] - sig["reference_acceleration"]
    d = sig["lumped_disturbance"]
    out: dict[str, Any] = {
        "hub_angle_rmse_deg": [math.degrees(x) for x in rms(e)],
        "hub_angle_max_error_deg": [math.degrees(float(x)) for x in np.abs(e).max(axis=0)],
        "tip_acceleration_rmse": rms(acc_err),
        "tip_deflection_rmse_mm": [1e3 * x for x in rms(sig["tip_deflection"])],
        "peak_tip_deflection_mm": [1e3 * float(x) for x in np.abs(sig["tip_deflection"]).max(axis=0)],
        # the start-up transient (the reference starts at full slope) left out
        "peak_tip_deflection_after_1s_mm": [
            1e3 * float(x) for x in np.abs(sig["tip_deflection"][settle]).max(axis=0)
        ],
        "current_rms_A": rms(res.current),
        "current_peak_A": [float(x) for x in np.abs(res.current).max(axis=0)],
        "chattering_A_per_s": [
            float(x) for x in np.abs(np.diff(res.current_command, axis=0)).sum(axis=0) / T
        ],
        "lumped_disturbance_peak_Nm": [float(x) for x in np.abs(d).max(axis=0)],
    }
    if "d_hat" in res.estimates:
        err = res.estimates["d_hat"] - d
        out["estimate_rmse_Nm"] = rms(err[settle])
    if isinstance(observer, SMO):
        out["smo"] = smo_diagnostics(observer, res, d)
    return out


def smo_diagnostics(smo: SMO, res: SimulationResult, d: FloatArray) -> dict[str, Any]:
    """Whether the sliding condition a1 > |d| held, and when S reached its band.

    The band is the discrete ("real") sliding band of a sampled SMO: between
    samples, S moves by up to (a1 + |d|) dt / P0, so |S| within that of 0
    counts as sliding. ``time_to_band_s`` is the first sample in the band
    (0 when S starts there, as it does from rest), ``stays_in_band_after_s``
    the time after which S never leaves it again (None if it leaves at the
    end), ``fraction_in_band`` the share of samples in it. The finite-time
    bound t_f (corrected eq. 19) is reported from the largest |S| of the run,
    and only where its premise, a1 > |d| throughout, held (None otherwise).
    """
    a1 = np.asarray(smo.a1)
    dt = smo.dt
    held = np.abs(d) < a1
    out: dict[str, Any] = {
        "a1_Nm": a1.tolist(),
        "sliding_condition_held_fraction": [float(x) for x in held.mean(axis=0)],
        "sliding_condition_held": [bool(x) for x in np.atleast_1d(held.all(axis=0))],
        "finite_time_bound_s": None,
    }
    S = res.estimates.get("sliding_variable")
    if S is None:
        return out
    band = (a1 + np.abs(d).max(axis=0)) * dt / smo.P0
    inband = np.abs(S) <= band
    first = [int(np.argmax(inband[:, j])) if inband[:, j].any() else None for j in range(S.shape[1])]
    out["band_rad_per_s"] = band.tolist()
    out["time_to_band_s"] = [None if k is None else float(res.t[k]) for k in first]
    stays: list[float | None] = []
    for j in range(S.shape[1]):
        outside = np.flatnonzero(~inband[:, j])
        if outside.size == 0:
            stays.append(float(res.t[0]))
        elif outside[-1] + 1 < res.t.size:
            stays.append(float(res.t[outside[-1] + 1]))
        else:
            stays.append(None)
    out["stays_in_band_after_s"] = stays
    out["fraction_in_band"] = [float(x) for x in inband.mean(axis=0)]
    Smax = np.abs(S).max(axis=0)
    # per joint, the bound of a fresh reaching phase from the largest |S| seen, where a1 > |d| held
    out["finite_time_bound_s"] = [
        smo.finite_time_bound(np.where(np.arange(S.shape[1]) == j, Smax, 0.0))
        if out["sliding_condition_held"][j]
        else None
        for j in range(S.shape[1])
    ]
    return out
