"""Identify what the rig does not tell, by least squares on a measured record.

The parameters (:data:`PARAMETERS`): hub viscous and Coulomb friction, the
modal damping ratio of each link, the housing inertia of hub 2, and a scale
on each hub's inertia (the residuals of the plain preset point to it: under
the rig's own gains the preset's sampled loop is unstable at ~39 Hz, which
the real rig is not; a larger effective hub inertia, such as a motor-shaft
encoder or tachometer not counted in Jm, is what stabilises it).

The fit replays the record's first window (:func:`flexarm.validate.replay`)
and minimises the normalised residuals of hub angles, gauge deflection
angles and current commands with ``scipy.optimize.least_squares`` inside
physical bounds (no negative friction or damping). Uncertainties come from
the Jacobian at the optimum, cov = s^2 (J^T J)^-1 with s^2 the residual
variance; the correlation matrix is reported beside them. The model is then
judged on a different window than the one it was fitted on.
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .hardware import Drive
from .measurement import MeasurementLayout
from .model import ArmModel
from .params import Arm
from .rig import RigRecord
from .validate import compare, replay, rig_drives

__all__ = ["PARAMETERS", "IdentificationResult", "apply", "identify"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Parameter:
    """One identified quantity: name, unit, initial value and bounds."""

    name: str
    unit: str
    initial: float
    lower: float
    upper: float


#: What :func:`identify` fits by default: each parameter's name, unit, initial value and bounds.
PARAMETERS: tuple[Parameter, ...] = (
    Parameter("hub1_inertia_scale", "-", 2.0, 0.5, 6.0),
    Parameter("hub2_inertia_scale", "-", 2.0, 0.5, 6.0),
    Parameter("hub2_housing_inertia", "kg m^2", 1e-3, 0.0, 0.02),
    Parameter("link1_damping_ratio", "-", 0.05, 1e-3, 0.5),
    Parameter("link2_damping_ratio", "-", 0.05, 1e-3, 0.5),
    Parameter("hub1_viscous_friction", "N m s/rad", 0.1, 0.0, 5.0),
    Parameter("hub2_viscous_friction", "N m s/rad", 0.01, 0.0, 0.5),
    Parameter("hub1_coulomb_friction", "N m", 0.05, 0.0, 1.0),
    Parameter("hub2_coulomb_friction", "N m", 0.005, 0.0, 0.1),
)

# residual scales: the validation goals (docs/design.md): 0.5 deg hub, 0.2 deg deflection, 0.05 A
_SCALES = (math.radians(0.5), math.radians(0.2), 0.05)


#: The half of the packaged 20 s record the identification never fits on, s (judged there).
HELD_OUT_WINDOW_S = (10.0, 19.998)


def apply(arm: Arm, record: RigRecord, values: dict[str, float]) -> tuple[Arm, tuple[Drive, ...]]:
    """The arm and drives with identified ``values`` (names of :data:`PARAMETERS`) applied."""
    h1, h2 = arm.hubs
    h1 = replace(h1, inertia=h1.inertia * values.get("hub1_inertia_scale", 1.0))
    h2 = replace(
        h2,
        inertia=h2.inertia * values.get("hub2_inertia_scale", 1.0),
        housing_inertia=values.get("hub2_housing_inertia", h2.housing_inertia),
    )
    links = tuple(
        replace(ln, damping_ratio=values.get(f"link{i + 1}_damping_ratio", ln.damping_ratio))
        for i, ln in enumerate(arm.links)
    )
    drives = rig_drives(
        record,
        viscous=(values.get("hub1_viscous_friction", 0.0), values.get("hub2_viscous_friction", 0.0)),
        coulomb=(values.get("hub1_coulomb_friction", 0.0), values.get("hub2_coulomb_friction", 0.0)),
    )
    return replace(arm, hubs=(h1, h2), links=links), drives


def residuals(arm: Arm, record: RigRecord, values: dict[str, float], window: slice) -> FloatArray:
    """Normalised residuals (hub angles, deflection angles, currents) of one replay over ``window``."""
    a, drives = apply(arm, record, values)
    res = replay(record, ArmModel(a), drives=drives, window=window, quantise=False)
    n = res.t.size
    K = window.stop - window.start
    lay = MeasurementLayout(res.n_joints)
    th = (res.measurement[:, lay.hub_angle] - record.hub_angle[window][:n]) / _SCALES[0]
    al = (res.measurement[:, lay.deflection] - record.deflection_angle[window][:n]) / _SCALES[1]
    cu = (res.current_command - record.current_command[window][:n]) / _SCALES[2]
    r = np.concatenate([th.ravel(), al.ravel(), cu.ravel()])
    if n < K:  # diverged: penalise the missing samples heavily (keeps the cost continuous-ish)
        r = np.concatenate([r, np.full(6 * (K - n), 100.0)])
    return r / math.sqrt(K)


@dataclass(frozen=True)
class IdentificationResult:
    """Fitted values with 1-sigma uncertainties, their correlation, and provenance."""

    values: dict[str, float]
    sigma: dict[str, float]
    correlation: FloatArray
    cost: float
    provenance: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """Plain data for a JSON file (values, 1-sigma, correlation, provenance)."""
        return {
            "values": self.values,
            "sigma": self.sigma,
            "correlation": {"names": list(self.values), "matrix": np.round(self.correlation, 4).tolist()},
            "cost": self.cost,
            "provenance": self.provenance,
        }

    def table(self) -> str:
        """The fitted values as a text table."""
        lines = [f"{'parameter':<24}{'value':>12}{'1-sigma':>12}  unit"]
        units = {p.name: p.unit for p in PARAMETERS}
        for k, v in self.values.items():
            lines.append(f"{k:<24}{v:>12.4g}{self.sigma[k]:>12.2g}  {units.get(k, '')}")
        return "\n".join(lines)


def identify(
    arm: Arm,
    record: RigRecord,
    *,
    fit_window: tuple[float, float] = (0.0, 10.0),
    parameters: tuple[Parameter, ...] = PARAMETERS,
    max_nfev: int = 60,
) -> IdentificationResult:
    """Fit ``parameters`` on ``fit_window`` (s) of ``record`` by bounded least squares."""
    from scipy.optimize import least_squares

    win = record.window(*fit_window)
    names = [p.name for p in parameters]

    def fun(x: FloatArray) -> FloatArray:
        return residuals(arm, record, dict(zip(names, x)), win)

    x0 = np.array([p.initial for p in parameters])
    lo = np.array([p.lower for p in parameters])
    hi = np.array([p.upper for p in parameters])
    # The cost is far from convex where the replayed loop chatters (the plain preset):
    # start from the best point of a coarse grid over what decides the loop's stability
    # (the hub inertia scales) and the modal damping, then refine all by least squares.
    grid_names = ("hub1_inertia_scale", "hub2_inertia_scale", "link1_damping_ratio", "link2_damping_ratio")
    grid_cost = [(float(np.sum(fun(x0) ** 2)), x0)]
    use_grid = any(nm in names for nm in grid_names)
    for s1 in (1.0, 1.5, 2.0, 3.0, 4.0) if use_grid else ():
        for s2 in (1.0, 1.5, 2.0, 3.0):
            for z in (0.02, 0.1, 0.25):
                x = x0.copy()
                for nm, v in zip(grid_names, (s1, s2, z, z)):
                    if nm in names:
                        x[names.index(nm)] = v
                grid_cost.append((float(np.sum(fun(x) ** 2)), x))
    grid_cost.sort(key=lambda c: c[0])
    x_start = np.clip(grid_cost[0][1], lo, hi)
    # diff_step 1e-2: the sampled, saturating replay is not smooth at much finer steps
    sol = least_squares(
        fun,
        x_start,
        bounds=(lo, hi),
        x_scale=np.maximum(np.abs(x_start), 1e-3),
        diff_step=1e-2,
        max_nfev=max_nfev,
    )
    J = sol.jac
    m, p = J.shape
    s2 = 2 * sol.cost / max(m - p, 1)
    try:
        cov = s2 * np.linalg.pinv(J.T @ J)
    except np.linalg.LinAlgError:
        cov = np.full((p, p), np.nan)
    sig = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sig, sig)
    prov = {
        "data": record.source,
        "fit_window_s": list(fit_window),
        "cost": float(sol.cost),
        "grid_start": dict(zip(names, map(float, x_start))),
        "grid_start_cost": 0.5 * grid_cost[0][0],
        "nfev": int(sol.nfev),
        "status": sol.message,
        "date": _dt.date.today().isoformat(),
        "method": "scipy.optimize.least_squares (trf, bounds); residuals scaled by 0.5 deg, 0.2 deg, 0.05 A",
    }
    return IdentificationResult(
        values=dict(zip(names, map(float, sol.x))),
        sigma=dict(zip(names, map(float, sig))),
        correlation=corr,
        cost=float(sol.cost),
        provenance=prov,
    )


def held_out(
    arm: Arm, record: RigRecord, values: dict[str, float], window: tuple[float, float] = HELD_OUT_WINDOW_S
) -> dict[str, Any]:
    """Validation metrics on a window the parameters were not fitted on."""
    a, drives = apply(arm, record, values)
    win = record.window(*window)
    res = replay(record, ArmModel(a), drives=drives, window=win)
    return compare(record, res, win)
