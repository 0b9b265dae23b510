"""The documentation site builds, offline, with warnings as errors, its notebooks executed.

A broken cross-reference (a renamed function a page or docstring still names), a docstring that
no longer parses, or a tutorial that no longer runs on the current API fails here. The build
needs the ``docs`` extra (``pip install ".[docs]"``); without it the test is skipped, unless
FLEXARM_REQUIRE_DOCS=1 (CI) makes that a failure.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NEEDED = ("sphinx", "myst_nb", "numpydoc", "pydata_sphinx_theme", "sphinx_design", "ipykernel")


@pytest.mark.slow
def test_docs_build_without_warnings(tmp_path):
    missing = [m for m in NEEDED if importlib.util.find_spec(m) is None]
    if missing:
        if os.environ.get("FLEXARM_REQUIRE_DOCS") == "1":
            pytest.fail(f"FLEXARM_REQUIRE_DOCS=1 but {', '.join(missing)} missing: pip install '.[docs]'")
        pytest.skip(f"the docs extra is not installed ({', '.join(missing)} missing)")
    env = {
        **os.environ,
        "FLEXARM_DOCS_EXECUTE": "force",  # run every notebook on this code, not a cached result
        "MPLBACKEND": "Agg",
    }
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]
    cmd += ["-d", str(tmp_path / "doctrees"), str(ROOT / "docs"), str(tmp_path / "html")]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, timeout=1200)
    assert p.returncode == 0, p.stderr[-6000:]
    html = tmp_path / "html"
    for page in ("index", "gallery", "tutorials/first-flexible-arm", "api/generated/flexarm.simulate"):
        assert (html / f"{page}.html").is_file(), page
    # every figure on the tutorial and gallery pages was made by this build
    gallery = (html / "gallery.html").read_text()
    assert gallery.count("<img") >= 8, "the gallery's figures are missing"
