"""The examples run, and what they show holds."""

from __future__ import annotations

import runpy
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_observers_example_runs_and_observers_help():
    ns = runpy.run_path(str(EXAMPLES / "observers_on_the_identified_rig.py"))
    rmse = ns["main"]()
    for name in ("SFC+ESO", "SFC+SMO", "SFC+super-twisting"):
        assert all(rmse[name] < rmse["SFC"]), name


def test_example_sweep_file_is_valid_and_its_first_case_runs():
    from flexarm.sweep import load_sweep, run_case

    spec = load_sweep(EXAMPLES / "sweep-payload-friction.toml")
    assert spec.cases == 1000 and spec.columns == ("SFC", "SFC+ESO", "SFC+SMO")
    rows = run_case(spec.text, spec.source, str(EXAMPLES), 0)
    assert [r["status"] for r in rows] == ["ok"] * 3
