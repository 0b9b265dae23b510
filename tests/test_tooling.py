"""The installed package: its console script.

ruff and mypy are not run from here: CI runs them as their own steps before pytest (``.ci/run``,
versions pinned in pyproject's ``lint`` extra).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path


def test_console_script_installed():
    assert shutil.which("flexarm") or (Path(sys.executable).parent / "flexarm").exists()
