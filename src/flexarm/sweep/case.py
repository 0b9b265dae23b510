"""One case of a sweep, every column: what local processes and Dask workers run."""

from __future__ import annotations

import functools
import json
import time
import traceback
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .fingerprint import code_fingerprint
from .spec import SweepSpec, apply_values, case_values, parse_sweep


@functools.lru_cache(maxsize=4)
def _spec_from_text(text: str, source: str, base_dir: str | None) -> SweepSpec:
    """The sweep a worker process runs, parsed (and its scenario built) once per process."""
    return parse_sweep(text, source, Path(base_dir) if base_dir else None)


def run_case(
    text: str,
    source: str,
    base_dir: str | None,
    case_id: int,
    scenario_sha256: str | None = None,
    flexarm_code: str | None = None,
) -> list[dict[str, Any]]:
    """Every column of one case: rows of (case_id, column, status, error, duration_s, params, metrics).

    Pure: the same arguments give the same rows (but ``duration_s``), in any process.
    A diverging column is a row with status ``diverged``; any other failure
    of a column, status ``error`` with the error text; the other columns go on.
    ``scenario_sha256`` and ``flexarm_code`` (:func:`code_fingerprint`), when
    given, are the sweep's: a process that reads another scenario file or
    runs other flexarm code raises :class:`ConfigError` instead of computing.
    """
    if flexarm_code and flexarm_code != code_fingerprint():
        import socket

        from .. import __version__

        raise ConfigError(
            f"a worker on {socket.gethostname()} runs other flexarm code than the sweep's client "
            f"(version {__version__}, code {code_fingerprint()} != {flexarm_code}); "
            "install the same flexarm on every worker"
        )

    spec = _spec_from_text(text, source, base_dir)
    if scenario_sha256 and spec.scenario.sha256 != scenario_sha256:
        # a worker that reads another scenario file than the sweep began with (edited meanwhile,
        # or another machine's copy) would store other physics under this sweep's name
        raise ConfigError(
            f"{spec.scenario.source} differs from the scenario the sweep began with "
            f"(sha256 {spec.scenario.sha256[:12]} != {scenario_sha256[:12]}); "
            "restore it, or start a new sweep"
        )
    return case_rows(spec, case_id)


def case_rows(spec: SweepSpec, case_id: int) -> list[dict[str, Any]]:
    """Every column of case ``case_id`` of a loaded sweep: the rows :func:`run_case` returns."""
    from ..metrics import metrics, run_signals
    from ..simulate import simulate

    values = case_values(spec, case_id)
    rows = []
    try:
        setup = apply_values(spec, values)
    except Exception as exc:  # a drawn value the model refuses: every column of the case fails alike
        return error_rows(spec, case_id, f"{type(exc).__name__}: {exc}")
    for c in spec.columns:
        t0 = time.perf_counter()
        try:
            res = simulate(
                setup.plant,
                controller=setup.controllers[c],
                raise_on_divergence=False,
                **setup.simulate_kwargs(),
            )
            if not res.success:
                rows.append(_row(case_id, c, "diverged", res.message, time.perf_counter() - t0, values, {}))
                continue
            m = metrics(setup, res, run_signals(setup, res), setup.observers.get(c))
            rows.append(_row(case_id, c, "ok", "", time.perf_counter() - t0, values, m))
        except Exception as exc:
            err = f"{type(exc).__name__}: {exc} ({traceback.extract_tb(exc.__traceback__)[-1].name})"
            rows.append(_row(case_id, c, "error", err, time.perf_counter() - t0, values, {}))
    return rows


def error_rows(spec: SweepSpec, case_id: int, error: str) -> list[dict[str, Any]]:
    """A case none of whose columns could run: one ``error`` row per column."""
    values = case_values(spec, case_id)
    return [_row(case_id, c, "error", error, 0.0, values, {}) for c in spec.columns]


def _row(
    case_id: int,
    column: str,
    status: str,
    error: str,
    dur: float,
    values: dict[str, float],
    m: dict[str, Any],
) -> dict[str, Any]:
    hub = m.get("hub_angle_rmse_deg")
    return {
        "case_id": int(case_id),
        "column": column,
        "status": status,
        "error": error,
        "duration_s": float(dur),
        "params": json.dumps(values, sort_keys=True),
        "metrics": json.dumps(m, sort_keys=True, allow_nan=True),
        "hub_rmse_max_deg": None if hub is None else float(max(hub)),
    }
