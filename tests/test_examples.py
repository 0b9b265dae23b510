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
