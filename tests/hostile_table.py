"""The hostile-input cases of issue 14, run against the installed ``flexarm`` command; prints a table.

Not a test module (pytest does not collect it): it is the evidence table of the reliability issue,
one row per case: the case, the exit code and the first line printed on standard error, and whether a
Python traceback appeared. The contract: exit 0 with outputs, or exactly one line with exit 2 (bad
input) or 1 (a failed computation), 130/143 after an interrupt, never a traceback.

Run: ``python tests/hostile_table.py`` (about two minutes; uses a temporary folder).
"""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import subprocess
import sys
import tempfile
from collections.abc import Callable
from importlib import resources
from pathlib import Path

DATA = resources.files("flexarm") / "data"
PAPER = (DATA / "scenarios" / "paper.toml").read_text()
RIG_CSV = (DATA / "quanser-2dsfl-lqr-square-20s.csv").read_text()
RIG_JSON = json.loads((DATA / "quanser-2dsfl-lqr-square-20s.json").read_text())
ARM_OK = """[[links]]
length = 0.2
mass = 0.15
flexural_rigidity = 2.7
modes = 1

[[hubs]]
inertia = 0.06

[payload]
mass = 0.1
inertia = 3e-5
"""
SWEEP_OK = """[sweep]
name = "h"
scenario = "paper"
cases = 2
seed = 1
columns = ["SFC"]

[override.scenario]
periods = 1

[override.reference]
frequency_hz = 5.0

[vary.payload_mass]
distribution = "uniform"
low = 0.5
high = 2.0
"""


def short_scenario(**edits: str) -> str:
    """The paper scenario cut to one 0.2 s period (5 Hz reference), ``key = value`` lines replaced."""
    text = PAPER.replace("periods = 2 ", "periods = 1 ").replace("frequency_hz = 0.1 ", "frequency_hz = 5.0 ")
    for key, value in edits.items():
        lines = text.splitlines()
        for i, ln in enumerate(lines):
            if ln.split("=")[0].strip() == key:
                lines[i] = f"{key} = {value}"
                break
        else:
            raise KeyError(key)
        text = "\n".join(lines) + "\n"
    return text


def rig(d: Path, csv: str | bytes = RIG_CSV, **sidecar: object) -> Path:
    """A rig record (CSV + JSON sidecar) in ``d``; sidecar keys replaced by ``sidecar``."""
    side = dict(RIG_JSON)
    for k, v in sidecar.items():
        if k.startswith("controller."):
            side["controller"] = {**side["controller"], k.split(".", 1)[1]: v}
        else:
            side[k] = v
    p = d / "rec.csv"
    p.write_bytes(csv if isinstance(csv, bytes) else csv.encode())
    (d / "rec.json").write_text(json.dumps(side))
    return p


def short_rig_csv(nan_rows: int = 0) -> str:
    lines = RIG_CSV.splitlines()
    body = lines[1:1501]
    for i in range(nan_rows):
        cols = body[100 + i].split(",")
        cols[2] = "nan"
        body[100 + i] = ",".join(cols)
    return "\n".join([lines[0], *body]) + "\n"


def result_file(d: Path) -> Path:
    """A real saved result, made by ``flexarm simulate`` on a short scenario."""
    (d / "s.toml").write_text(short_scenario())
    run(["simulate", str(d / "s.toml"), "--out", str(d / "run"), "--column", "SFC"], d)
    return d / "run" / "SFC.npz"


def run(argv: list[str], cwd: Path, stdout: int | None = subprocess.DEVNULL, shell: str | None = None):
    cmd = shell if shell is not None else [sys.executable, "-m", "flexarm.cli", *argv]
    return subprocess.run(
        cmd,
        cwd=cwd,
        stdout=stdout,
        stderr=subprocess.PIPE,
        text=True,
        timeout=300,
        shell=shell is not None,
        preexec_fn=_limit_memory,
    )


def _limit_memory() -> None:
    """At most 12 GiB of address space per case: a case that the budget fails to refuse is killed
    (and shows as such in the table) instead of taking the machine."""
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (12 << 30, 12 << 30))


# Each case: (name, setup(d) -> argv, or a shell string)
Case = tuple[str, Callable[[Path], "list[str] | str"]]


def w(d: Path, name: str, content: str | bytes) -> str:
    p = d / name
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    return str(p)


def _nested(depth: int) -> str:
    return ARM_OK + "x = " + "[" * depth + "1" + "]" * depth + "\n"


def _sqlite_foreign(d: Path) -> str:
    p = d / "other.sqlite"
    with sqlite3.connect(p) as con:
        con.execute("create table notes (id integer primary key, text text)")
        con.execute("insert into notes (text) values ('mine')")
    return str(p)


def _sqlite_corrupt(d: Path) -> str:
    sweep = w(d, "sw.toml", SWEEP_OK)
    db = d / "res.sqlite"
    run(["sweep", sweep, "--out", str(db), "--quiet", "--workers", "1"], d)
    data = bytearray(db.read_bytes())
    for i in range(4096, min(len(data), 8192)):
        data[i] = 0xFF
    db.write_bytes(bytes(data))
    return str(db)


def _npz_foreign(d: Path) -> str:
    import numpy as np

    p = d / "foreign.npz"
    np.savez(p, a=np.arange(3))
    return str(p)


def _mat_foreign(d: Path) -> str:
    import numpy as np
    import scipy.io

    p = d / "foreign.mat"
    scipy.io.savemat(p, {"a": np.arange(3)})
    return str(p)


def _npz_truncated(d: Path) -> str:
    src = result_file(d)
    p = d / "trunc.npz"
    p.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    return str(p)


def _csv_corrupt(d: Path) -> str:
    src = result_file(d).with_suffix(".csv")
    lines = src.read_text().splitlines()
    lines[10] = "1,2,abc"
    p = d / "bad.csv"
    p.write_text("\n".join(lines))
    return str(p)


def _single_sample(d: Path) -> str:
    import numpy as np

    src = result_file(d)
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["metadata"]))
    for k, shape in meta["shapes"].items():
        arrays[k] = arrays[k][:1]
        meta["shapes"][k] = [1, *shape[1:]]
    for k in list(arrays):
        if k.startswith("estimate_"):
            arrays[k] = arrays[k][:1]
    arrays["metadata"] = np.array(json.dumps(meta))
    p = d / "one.npz"
    np.savez(p, **arrays)
    return str(p)


CASES: list[Case] = [
    ("arm file of binary garbage", lambda d: ["modes", w(d, "g.toml", os.urandom(256))]),
    (
        "arm file with a Latin-1 byte in a comment",
        lambda d: ["modes", w(d, "l.toml", b"# caf\xe9\n" + ARM_OK.encode())],
    ),
    (
        "scenario file not UTF-8",
        lambda d: ["simulate", w(d, "s.toml", b"\xff\xfe" + PAPER.encode()), "--out", str(d / "o")],
    ),
    (
        "sweep file not UTF-8",
        lambda d: ["sweep", w(d, "sw.toml", b"# \xe9\n" + SWEEP_OK.encode()), "--out", str(d / "r.sqlite")],
    ),
    (
        "rig CSV not UTF-8",
        lambda d: ["validate", "--data", str(rig(d, b"\xff\xfe\x00garbage\n")), "--out", str(d / "o")],
    ),
    ("5000-level nested array in an arm", lambda d: ["modes", w(d, "n.toml", _nested(5000))]),
    (
        "arm length 1e300",
        lambda d: ["modes", w(d, "a.toml", ARM_OK.replace("length = 0.2", "length = 1e300"))],
    ),
    (
        "arm flexural rigidity 1e-300",
        lambda d: [
            "modes",
            w(d, "a.toml", ARM_OK.replace("flexural_rigidity = 2.7", "flexural_rigidity = 1e-300")),
        ],
    ),
    (
        "scenario gains rows of strings",
        lambda d: [
            "simulate",
            w(d, "s.toml", short_scenario(gains='[["a","b","c","d"],["a","b","c","d"]]')),
            "--out",
            str(d / "o"),
        ],
    ),
    (
        "scenario gains ragged rows",
        lambda d: [
            "simulate",
            w(d, "s.toml", short_scenario(gains="[[1.0, 2.0], [1.0, 2.0, 3.0, 4.0]]")),
            "--out",
            str(d / "o"),
        ],
    ),
    (
        'observer kind = ["eso"]',
        lambda d: ["simulate", w(d, "s.toml", short_scenario(kind='["eso"]')), "--out", str(d / "o")],
    ),
    (
        'plant preset = ["x"]',
        lambda d: ["simulate", w(d, "s.toml", short_scenario(preset='["x"]')), "--out", str(d / "o")],
    ),
    (
        "plant preset an inline table",
        lambda d: ["simulate", w(d, "s.toml", short_scenario(preset="{a = 1}")), "--out", str(d / "o")],
    ),
    (
        "rig sidecar controller a list",
        lambda d: [
            "validate",
            "--data",
            str(rig(d, short_rig_csv(), controller=[1, 2])),
            "--out",
            str(d / "o"),
        ],
    ),
    (
        "rig sidecar sample_rate_hz = 0",
        lambda d: [
            "validate",
            "--data",
            str(rig(d, short_rig_csv(), sample_rate_hz=0)),
            "--out",
            str(d / "o"),
        ],
    ),
    (
        'rig sidecar sample_rate_hz = "fast"',
        lambda d: [
            "validate",
            "--data",
            str(rig(d, short_rig_csv(), sample_rate_hz="fast")),
            "--out",
            str(d / "o"),
        ],
    ),
    (
        "rig sidecar K1 of strings",
        lambda d: [
            "validate",
            "--data",
            str(rig(d, short_rig_csv(), **{"controller.K1": ["a", "b", "c", "d"]})),
            "--out",
            str(d / "o"),
        ],
    ),
    (
        "rig CSV header only",
        lambda d: ["validate", "--data", str(rig(d, RIG_CSV.splitlines()[0] + "\n")), "--out", str(d / "o")],
    ),
    (
        "rig CSV garbage",
        lambda d: ["validate", "--data", str(rig(d, "a,b\n1,2\nx,y\n")), "--out", str(d / "o")],
    ),
    (
        "rig CSV with NaN on ten rows",
        lambda d: ["validate", "--data", str(rig(d, short_rig_csv(10))), "--out", str(d / "o")],
    ),
    ("--data a directory", lambda d: ["validate", "--data", str(d), "--out", str(d / "o")]),
    ("animate input a directory", lambda d: ["animate", str(d), "--out", str(d / "a.gif")]),
    ("animate a JSON file named .npz", lambda d: ["animate", w(d, "j.npz", "{}"), "--out", str(d / "a.gif")]),
    (
        "animate a PNG named .npz",
        lambda d: [
            "animate",
            w(d, "p.npz", b"\x89PNG\r\n\x1a\n" + os.urandom(64)),
            "--out",
            str(d / "a.gif"),
        ],
    ),
    ("animate a truncated .npz", lambda d: ["animate", _npz_truncated(d), "--out", str(d / "a.gif")]),
    ("animate a corrupted .csv result", lambda d: ["animate", _csv_corrupt(d), "--out", str(d / "a.gif")]),
    ("animate a foreign .npz", lambda d: ["animate", _npz_foreign(d), "--out", str(d / "a.gif")]),
    ("animate a foreign .mat", lambda d: ["animate", _mat_foreign(d), "--out", str(d / "a.gif")]),
    ("animate a single-sample result", lambda d: ["animate", _single_sample(d), "--out", str(d / "a.gif")]),
    (
        "animate --fps inf",
        lambda d: ["animate", str(result_file(d)), "--out", str(d / "a.gif"), "--fps", "inf"],
    ),
    ("identify --max-nfev 0", lambda d: ["identify", "--max-nfev", "0", "--out", str(d / "o")]),
    ("identify --max-nfev -5", lambda d: ["identify", "--max-nfev", "-5", "--out", str(d / "o")]),
    ("identify --restarts -1", lambda d: ["identify", "--restarts", "-1", "--out", str(d / "o")]),
    ("identify --cross-start bogus", lambda d: ["identify", "--cross-start", "bogus", "--out", str(d / "o")]),
    (
        "observer column name of 300 characters",
        lambda d: [
            "simulate",
            w(d, "s.toml", short_scenario().replace("[observers.ESO]", f"[observers.{'E' * 300}]")),
            "--out",
            str(d / "o"),
        ],
    ),
    (
        "observer column name with a newline",
        lambda d: [
            "simulate",
            w(d, "s.toml", short_scenario().replace("[observers.ESO]", '[observers."E\\nX"]')),
            "--out",
            str(d / "o"),
        ],
    ),
    (
        "scenario sample_rate_hz = 1e9",
        lambda d: [
            "simulate",
            w(d, "s.toml", PAPER.replace("sample_rate_hz = 500.0", "sample_rate_hz = 1e9")),
            "--out",
            str(d / "o"),
        ],
    ),
    (
        "scenario sample_rate_hz = 1e6 (the paper's 20 s)",
        lambda d: [
            "simulate",
            w(d, "s.toml", PAPER.replace("sample_rate_hz = 500.0", "sample_rate_hz = 1e6")),
            "--out",
            str(d / "o"),
        ],
    ),
    (
        "scenario periods = 1e9",
        lambda d: ["simulate", w(d, "s.toml", short_scenario(periods="1e9")), "--out", str(d / "o")],
    ),
    ("arm file /dev/zero", lambda d: ["modes", "/dev/zero"]),
    (
        "sweep cases = 1e12",
        lambda d: [
            "sweep",
            w(d, "sw.toml", SWEEP_OK.replace("cases = 2", "cases = 1000000000000")),
            "--out",
            str(d / "r.sqlite"),
            "--quiet",
        ],
    ),
    (
        "sweep list distribution holding inf",
        lambda d: [
            "sweep",
            w(
                d,
                "sw.toml",
                SWEEP_OK.replace(
                    'distribution = "uniform"\nlow = 0.5\nhigh = 2.0',
                    'distribution = "list"\nvalues = [1.0, inf]',
                ),
            ),
            "--out",
            str(d / "r.sqlite"),
            "--quiet",
            "--workers",
            "1",
        ],
    ),
    (
        "sweep-report --worst -1",
        lambda d: ["sweep-report", str(d / "r.sqlite"), "--out", str(d / "o"), "--worst", "-1"],
    ),
    (
        "sweep --out an unrelated SQLite database",
        lambda d: [
            "sweep",
            w(d, "sw.toml", SWEEP_OK),
            "--out",
            _sqlite_foreign(d),
            "--quiet",
            "--workers",
            "1",
        ],
    ),
    (
        "sweep-report on a 0-byte file",
        lambda d: ["sweep-report", w(d, "empty.sqlite", b""), "--out", str(d / "o")],
    ),
    (
        "sweep-report on a foreign SQLite file",
        lambda d: ["sweep-report", _sqlite_foreign(d), "--out", str(d / "o")],
    ),
    (
        "sweep-report on a corrupted results file",
        lambda d: ["sweep-report", _sqlite_corrupt(d), "--out", str(d / "o")],
    ),
    (
        "params into a full stdout (/dev/full)",
        lambda d: f"{sys.executable} -m flexarm.cli params > /dev/full",
    ),
    (
        "modes --json into a full stdout",
        lambda d: f"{sys.executable} -m flexarm.cli modes --json > /dev/full",
    ),
    ("params piped into head -1", lambda d: f"{sys.executable} -m flexarm.cli params | head -1 > /dev/null"),
]


def main() -> int:
    rows = []
    for name, setup in CASES:
        d = Path(tempfile.mkdtemp(prefix="hostile-"))
        try:
            argv = setup(d)
            if isinstance(argv, str):
                p = run([], d, shell=argv)
            else:
                p = run(argv, d)
            err = [ln for ln in p.stderr.splitlines() if ln.strip()]
            tb = "Traceback" in p.stderr
            first = err[0] if err else ""
            rows.append((name, p.returncode, len(err), tb, first))
        except subprocess.TimeoutExpired:
            rows.append((name, "timeout", 0, False, ""))
        finally:
            shutil.rmtree(d, ignore_errors=True)
        r = rows[-1]
        print(
            f"{r[1]!s:>4} {r[2]:>2} {'TB' if r[3] else '  '} {name}: {r[4][:160]}",
            file=sys.stderr,
            flush=True,
        )
    print("| case | exit | stderr lines | traceback | first line |")
    print("|---|---|---|---|---|")
    for name, rc, n, tb, first in rows:
        first = first.replace("|", "\\|")
        if len(first) > 200:
            first = first[:200] + " ..."
        print(f"| {name} | {rc} | {n} | {'yes' if tb else 'no'} | `{first}` |")
    bad = [r for r in rows if r[3] or r[2] > 1 or r[1] not in (0, 1, 2, 130, 141, 143)]
    print(f"\n{len(rows)} cases, {len(rows) - len(bad)} meet the contract, {len(bad)} do not")
    return 0


if __name__ == "__main__":
    sys.exit(main())
