"""Running a scenario's columns: the SFC alone and composed with each observer, each run measured.

:func:`run_study` simulates every column of a scenario (see
:mod:`flexarm.scenario`) and measures each run
(:func:`flexarm.metrics.metrics`); :func:`calibrate_disturbance` solves the
disturbance amplitudes that give a scenario's calibration targets. The
paper's study built on it (Table III, Figs. 3-7, ``flexarm reproduce``) is
:mod:`flexarm.paper`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError, SimulationError
from .metrics import FloatArray, metrics, run_signals
from .scenario import Scenario, StudySetup, load_scenario
from .simulate import SimulationResult, simulate

__all__ = ["StudyResult", "calibrate_disturbance", "metrics", "run_study"]


@dataclass
class Run:
    """One column of the study: its simulation, derived signals and metrics."""

    result: SimulationResult
    signals: dict[str, FloatArray]
    metrics: dict[str, Any]
    seconds: float


@dataclass
class StudyResult:
    """Every column's run, the setup, and the scenario they came from.

    ``runs`` holds the columns that completed; ``failed`` the others, column ->
    why (a diverged simulation), so that one unstable column costs nothing
    of the rest.
    """

    scenario: Scenario
    setup: StudySetup
    runs: dict[str, Run] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)


def run_study(
    scenario: Scenario | str | Path = "paper",
    columns: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
    setup: StudySetup | None = None,
) -> StudyResult:
    """Simulate the chosen ``columns`` (default all) of a scenario and measure each run.

    ``setup``: the scenario already built (:meth:`Scenario.build`), not to build it twice.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    setup = setup or sc.build()
    cols = list(setup.controllers) if columns is None else list(columns)
    for c in cols:
        if c not in setup.controllers:
            from .errors import unknown_choice

            raise unknown_choice("column", c, setup.controllers)
    study = StudyResult(sc, setup)
    kw = setup.simulate_kwargs()
    for c in cols:
        t0 = time.perf_counter()
        res = simulate(setup.plant, controller=setup.controllers[c], raise_on_divergence=False, **kw)
        if not res.success:
            study.failed[c] = res.message
            if progress:
                progress(f"{c}: {res.message} (left out of the tables and figures)")
            continue
        sig = run_signals(setup, res)
        m = metrics(setup, res, sig, setup.observers.get(c))
        study.runs[c] = Run(res, sig, m, time.perf_counter() - t0)
        if progress:
            progress(f"{c}: hub RMSE {', '.join(f'{x:.3f}' for x in m['hub_angle_rmse_deg'])} deg")
    if not study.runs:
        raise SimulationError(
            "every column diverged (" + "; ".join(f"{c}: {m}" for c, m in study.failed.items()) + ")"
        )
    return study


def calibrate_disturbance(
    scenario: Scenario, targets: Sequence[float] | None = None, sweeps: int = 3
) -> list[float]:
    """Disturbance amplitudes (N m) that make the SFC-only hub RMSE equal ``targets`` (deg).

    Default targets: the scenario's ``calibration.target_sfc_rmse_deg``. Each
    joint's amplitude is solved by Brent's method with the others held, and
    the round repeated ``sweeps`` times (the joints interact weakly).
    """
    import scipy.optimize

    tg = list(
        targets
        if targets is not None
        else scenario.data.get("calibration", {}).get("target_sfc_rmse_deg", [])
    )
    amp = [float(a) for a in np.atleast_1d(scenario.data["disturbance"]["amplitude_nm"])]
    if len(tg) != len(amp):
        raise ConfigError(f"calibration targets {tg}: need one per joint ({len(amp)})")

    def sfc_rmse(a: list[float]) -> list[float]:
        st = run_study(scenario.with_values("disturbance", amplitude_nm=a), columns=["SFC"])
        return list(st.runs["SFC"].metrics["hub_angle_rmse_deg"])

    for _ in range(sweeps):
        for j in range(len(amp)):

            def f(x: float, j: int = j) -> float:
                a = list(amp)
                a[j] = x
                return sfc_rmse(a)[j] - tg[j]

            lo, hi = 0.2 * amp[j], 2.0 * amp[j]
            amp[j] = float(scipy.optimize.brentq(f, lo, hi, xtol=1e-4 * amp[j]))
    return amp


def failed_sections(study: StudyResult) -> list[Any]:
    """A report section listing the columns that did not complete, if any."""
    from .report import Section

    if not study.failed:
        return []
    return [
        Section(
            "Columns that did not complete", table=[{"column": c, "why": m} for c, m in study.failed.items()]
        )
    ]


def column_table(study: StudyResult) -> list[dict[str, Any]]:
    """Per column: effort, chattering, deflection and estimation metrics, one row per column and link."""
    rows = []
    for c, run in study.runs.items():
        m = run.metrics
        for j in range(study.setup.plant.n_links):
            row: dict[str, Any] = {
                "column": c,
                "link": j + 1,
                "hub RMSE (deg)": m["hub_angle_rmse_deg"][j],
                "peak tip deflection (mm)": m["peak_tip_deflection_mm"][j],
                "after 1 s (mm)": m["peak_tip_deflection_after_1s_mm"][j],
                "current RMS (A)": m["current_rms_A"][j],
                "current peak (A)": m["current_peak_A"][j],
                "chattering (A/s)": m["chattering_A_per_s"][j],
                "estimate RMSE (N m)": m.get("estimate_rmse_Nm", [None] * (j + 1))[j],
            }
            if "smo" in m:
                row["a1 > |d| held (share of time)"] = m["smo"]["sliding_condition_held_fraction"][j]
                row["S in its band for good after (s)"] = m["smo"].get(
                    "stays_in_band_after_s", [None] * (j + 1)
                )[j]
            rows.append(row)
    return rows
