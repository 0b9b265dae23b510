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
plant's equations of motion under the recorded joint torque and tau the motor torque, so each observer's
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
    qdd = model.accelerations_series(res.q, res.qd, res.joint_torque)  # the torque the joints felt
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
    diagnostics = getattr(observer, "diagnostics", None)
    if diagnostics is not None:  # an observer's own measures (the SMO's sliding condition, ...)
        out[observer.name] = diagnostics(res, d)
    return out


def smo_diagnostics(smo: SMO, res: SimulationResult, d: FloatArray) -> dict[str, Any]:
    """The SMO's own diagnostics of a run (:meth:`flexarm.observers.SMO.diagnostics`), kept by this name."""
    return smo.diagnostics(res, d)
