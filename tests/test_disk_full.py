"""A disk that fills up part-way through a command's writes damages no output (issue 14, point 5).

Each command writes its outputs once, then again with the file-size limit of ``ulimit -f``
(``RLIMIT_FSIZE``, SIGXFSZ ignored: a write past the limit fails with EFBIG, as on a full disk) set
below the size of its larger files. Facts checked for ``simulate``, ``reproduce``, ``validate``,
``animate`` and ``sweep-report``: exit status 1 with one line on stderr (after any progress lines)
that says the disk is full, no traceback; the earlier output byte for byte as it was; nothing
temporary left beside it.
"""

from __future__ import annotations

import resource
import signal
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

DATA = resources.files("flexarm") / "data"
#: the file-size limit of the second run, bytes: below every figure and time series the commands
#: write (the smallest, the animation, about 16 kB), above the manifest
LIMIT = 8 * 1024


def _short_scenario(d: Path) -> Path:
    """The paper's scenario cut to one period of a 5 Hz reference (0.2 s) of 10 deg.

    (At the paper's 20 deg, 5 Hz drives link 1's first mode past the deflection limit at 0.186 s under
    SFC once the LuGre hubs are integrated accurately; it ran through only while their bristles took
    RK4 steps beyond RK4's stability limit at those hub rates.)
    """
    text = (DATA / "scenarios" / "paper.toml").read_text()
    text = (
        text.replace("periods = 2 ", "periods = 1 ", 1)
        .replace("frequency_hz = 0.1 ", "frequency_hz = 5.0 ", 1)
        .replace("amplitude_deg = 20.0 ", "amplitude_deg = 10.0 ", 1)
    )
    p = d / "short.toml"
    p.write_text(text)
    return p


def _short_record(d: Path) -> Path:
    """The packaged rig record's first 3 s, with its sidecar."""
    lines = (DATA / "quanser-2dsfl-lqr-square-20s.csv").read_text().splitlines()
    p = d / "rec.csv"
    p.write_text("\n".join(lines[:1501]) + "\n")
    (d / "rec.json").write_text((DATA / "quanser-2dsfl-lqr-square-20s.json").read_text())
    return p


def _limit_file_size() -> None:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


def _flexarm(argv: list[str], cwd: Path, limited: bool = False) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "flexarm.cli", *argv],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        preexec_fn=_limit_file_size if limited else None,
    )


def _snapshot(path: Path) -> dict[str, bytes]:
    if path.is_file():
        return {path.name: path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def _commands(d: Path) -> dict[str, tuple[list[str], Path]]:
    """Each command's arguments and its output, set up in ``d``."""
    scenario = _short_scenario(d)
    sweep = d / "sweep.toml"
    sweep.write_text(
        f'[sweep]\nname = "disk"\nscenario = "{scenario.name}"\ncases = 2\nseed = 1\ncolumns = ["SFC"]\n\n'
        '[vary.payload_mass]\ndistribution = "uniform"\nlow = 0.5\nhigh = 2.0\n'
    )
    return {
        "simulate": (["simulate", str(scenario), "--out", "sim", "--column", "SFC"], d / "sim"),
        "reproduce": (["reproduce", "--scenario", str(scenario), "--out", "repro"], d / "repro"),
        "validate": (["validate", "--data", str(_short_record(d)), "--out", "val"], d / "val"),
        "animate": (["animate", "sim/SFC.npz", "--out", "arm.gif", "--fps", "10"], d / "arm.gif"),
        "sweep-report": (["sweep-report", "res.sqlite", "--out", "rep"], d / "rep"),
        "_sweep": (
            ["sweep", str(sweep), "--out", "res.sqlite", "--workers", "1", "--quiet"],
            d / "res.sqlite",
        ),
    }


@pytest.fixture(scope="module")
def done(tmp_path_factory) -> tuple[Path, dict[str, tuple[list[str], Path]]]:
    """Every command run once, whole, into one folder."""
    d = tmp_path_factory.mktemp("disk")
    cmds = _commands(d)
    for name in ("simulate", "reproduce", "validate", "animate", "_sweep", "sweep-report"):
        r = _flexarm(cmds[name][0], d)
        assert r.returncode == 0, (name, r.stderr)
    return d, cmds


@pytest.mark.parametrize("command", ["simulate", "reproduce", "validate", "animate", "sweep-report"])
def test_a_disk_full_part_way_is_one_line_and_leaves_the_earlier_output_whole(done, command):
    d, cmds = done
    argv, out = cmds[command]
    before = _snapshot(out)
    assert max(len(v) for v in before.values()) > LIMIT  # the limit does cut a file part-way
    entries = sorted(p.name for p in d.iterdir())
    r = _flexarm(argv, d, limited=True)
    assert r.returncode == 1, r.stderr
    lines = r.stderr.splitlines()  # progress lines, then the one line of the failure
    assert "Traceback" not in r.stderr and sum(ln.startswith("flexarm ") for ln in lines) == 1, r.stderr
    assert lines[-1].startswith(f"flexarm {command}: ") and "disk full" in lines[-1], r.stderr
    assert _snapshot(out) == before
    assert sorted(p.name for p in d.iterdir()) == entries  # nothing temporary beside it
