"""Hostile input as tests: generated arm, scenario and rig files, valid ones and near-misses.

The contract, through the public loaders and through the command line in-process: a valid
file gives exit 0 and its outputs; anything else gives exactly one line on stderr and exit 2
(bad input) or 1 (a computation that failed), never a traceback. The loaders raise
:class:`~flexarm.errors.ConfigError` with a one-line message, nothing else.

The near-misses are a valid file with one thing wrong: a value replaced at any depth (extreme
floats, huge integers, strings, booleans, lists, tables), a key removed or added, the bytes
re-encoded (Latin-1, UTF-16, a byte-order mark, binary garbage) or nested 5000 deep. Examples
are drawn from a fixed seed (``derandomize=True``) and bounded so that this file runs in well
under a minute; each test prints its example count and time (``pytest -s`` shows them).
"""

from __future__ import annotations

import json
import math
import re
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from flexarm import ConfigError, load_arm
from flexarm.cli import main
from flexarm.rig import MIN_ROWS, load_record
from flexarm.scenario import check_work, estimate_work, load_scenario

SETTINGS = dict(
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

# ---------------------------------------------------------------- rendering and running


def toml_value(v: Any) -> str:
    """A Python value as an inline TOML value (tables inline, strings as basic strings)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_text(doc: dict[str, Any]) -> str:
    """A document as TOML: scalars and arrays inline, tables (and tables of tables) as [headers]."""
    lines, tables = [], []
    for k, v in doc.items():
        (tables if isinstance(v, dict) else lines).append((k, v))
    out = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in lines]
    for k, table in tables:
        out.append(f"[{json.dumps(k)}]")
        for k2, v2 in table.items():
            out.append(f"{json.dumps(k2)} = {toml_value(v2)}")
    return "\n".join(out) + "\n"


class Stats:
    """Examples run per test and their wall time, printed at the end of each test."""

    def __init__(self, name: str) -> None:
        self.name, self.n, self.t0, self.kinds = name, 0, time.perf_counter(), {}

    def count(self, kind: str) -> None:
        self.n += 1
        self.kinds[kind] = self.kinds.get(kind, 0) + 1

    def report(self) -> None:
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(self.kinds.items()))
        print(f"\n{self.name}: {self.n} examples ({kinds}) in {time.perf_counter() - self.t0:.1f} s")


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``flexarm ARGV`` in-process: (exit status, stdout, stderr). Any exception escapes (a traceback)."""
    capsys.readouterr()
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code if isinstance(exc.code, int) else 2
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_line_error(rc: int, err: str, command: str) -> None:
    assert rc in (1, 2), (rc, err)
    assert err.endswith("\n") and err.count("\n") == 1, f"not exactly one line on stderr: {err!r}"
    assert err.startswith(f"flexarm {command}: "), err
    assert "Traceback" not in err


def one_line(exc: BaseException) -> str:
    msg = str(exc)
    assert msg and "\n" not in msg and "\r" not in msg, repr(msg)
    return msg


# ---------------------------------------------------------------- hostile values and mutations

EXTREME_FLOATS = [1e300, -1e300, 1e-300, -1e-300, 5e-324, 0.0, -0.0, math.inf, -math.inf, math.nan, 1e308]
HOSTILE = st.one_of(
    st.sampled_from(EXTREME_FLOATS),
    st.sampled_from([10**30, -(10**30), 2**63, 0, -1, 10**4000]),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["x" * 300, "a\nb", "eso", "paper", "quanser-2dsfl", ""]),
    st.lists(st.sampled_from([1.0, "x", math.nan]), max_size=3),
    st.just([[1.0, 2.0], [3.0]]),
    st.just([[["deep"]]]),
    st.dictionaries(st.sampled_from(["a", "kind", "mass"]), st.integers(-2, 2), max_size=2),
)


def paths(obj: Any, here: tuple = ()) -> list[tuple]:
    """Every path (keys and indices) into nested dicts and lists, the root excluded."""
    out = []
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else []
    for k, v in items:
        out.append((*here, k))
        out.extend(paths(v, (*here, k)))
    return out


def _get(obj: Any, path: tuple) -> Any:
    for k in path:
        obj = obj[k]
    return obj


@st.composite
def mutated(draw: st.DrawFn, doc: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """``doc`` with one thing wrong: (what was done, the new document)."""
    doc = json.loads(json.dumps(doc))  # a deep copy
    where = draw(st.sampled_from(paths(doc)))
    parent, key = _get(doc, where[:-1]), where[-1]
    how = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add", "wrap"]))
    if how == "replace":
        parent[key] = draw(HOSTILE)
    elif how == "delete":
        del parent[key]
    elif how == "add":
        target = parent if isinstance(parent, dict) else doc
        target[draw(st.sampled_from(["extra", "mas", "Length", "preset ", "kind"]))] = draw(HOSTILE)
    else:
        parent[key] = [parent[key]]
    return how, doc


@st.composite
def garbled(draw: st.DrawFn, text: str) -> tuple[str, bytes]:
    """``text`` with its bytes spoiled: (how, the bytes)."""
    how = draw(st.sampled_from(["latin-1", "utf-16", "bom", "binary", "nul", "truncated", "deep"]))
    raw = text.encode("utf-8")
    if how == "latin-1":
        return how, raw.replace(b"\n", b" # caf\xe9\n", 1)
    if how == "utf-16":
        return how, text.encode("utf-16")
    if how == "bom":  # a UTF-8 byte-order mark is allowed: the file stays valid
        return how, b"\xef\xbb\xbf" + raw
    if how == "binary":
        return how, draw(st.binary(min_size=1, max_size=200))
    if how == "nul":
        return how, raw.replace(b"\n", b"\x00\n", 1)
    if how == "truncated":
        return how, raw[: draw(st.integers(1, max(1, len(raw) - 1)))]
    depth = draw(st.sampled_from([17, 400, 5000]))
    return how, raw + b"zz = " + b"[" * depth + b"]" * depth + b"\n"


# ---------------------------------------------------------------- arms

pos = st.floats


def nonneg(hi: float) -> st.SearchStrategy[float]:
    """0, or a value well inside the allowed range (params.LIMITS: 1e-9 kg, 1e-15 kg m^2 at the bottom)."""
    return st.one_of(st.just(0.0), st.floats(1e-6, hi))


@st.composite
def valid_arm(draw: st.DrawFn) -> dict[str, Any]:
    n = draw(st.integers(1, 3))
    links = [
        {
            "length": draw(pos(0.05, 1.0)),
            "mass": draw(pos(0.01, 2.0)),
            "flexural_rigidity": draw(pos(0.1, 50.0)),
            "modes": draw(st.integers(0, 3)),
            "damping_ratio": draw(nonneg(0.1)),
        }
        for _ in range(n)
    ]
    hubs = [{"inertia": draw(pos(1e-4, 0.1)), "mass": 0.0 if i == 0 else draw(nonneg(2.0))} for i in range(n)]
    arm: dict[str, Any] = {
        "name": draw(st.sampled_from(["arm", "fuzz", "a b"])),
        "links": links,
        "hubs": hubs,
    }
    if draw(st.booleans()):
        arm["payload"] = {"mass": draw(nonneg(1.0)), "inertia": draw(nonneg(1e-3))}
    return arm


ARM_CASES = st.one_of(
    valid_arm().map(lambda d: ("valid", toml_text(d).encode())),
    valid_arm().flatmap(mutated).map(lambda hd: (hd[0], toml_text(hd[1]).encode())),
    valid_arm().flatmap(lambda d: garbled(toml_text(d))),
)


def _arm_ok(arm_path: Path, kind: str) -> bool:
    """The loader's contract: an Arm, or a one-line ConfigError; True if it loaded."""
    try:
        load_arm(arm_path)
    except ConfigError as exc:
        one_line(exc)
        assert kind != "valid", exc
        return False
    return True


@pytest.mark.slow
def test_fuzz_arm_files_through_the_loader_and_modes_params(tmp_path, capsys):
    stats = Stats("arm files: load_arm, flexarm modes --json, flexarm params")
    path = tmp_path / "arm.toml"

    @settings(max_examples=150, **SETTINGS)
    @given(ARM_CASES)
    def check(case: tuple[str, bytes]) -> None:
        kind, raw = case
        stats.count(kind)
        path.write_bytes(raw)
        loaded = _arm_ok(path, kind)
        rc, out, err = run_cli(["modes", str(path), "--json"], capsys)
        if rc == 0:
            assert loaded
            res = json.loads(out)
            for link in res["links"]:
                assert all(math.isfinite(f) and f > 0 for f in link["frequencies_hz"])
            assert all(math.isfinite(f) for f in res["locked_joints_hz"] + res["free_joints_hz"])
        else:
            assert_one_line_error(rc, err, "modes")
            assert rc == 1 or not loaded
        rc, out, err = run_cli(["params", str(path)], capsys)
        if rc == 0:  # what params prints loads back to the same arm
            again = tmp_path / "again.toml"
            again.write_text(out)
            assert load_arm(again) == load_arm(path)
        else:
            assert_one_line_error(rc, err, "params")
            assert not loaded

    check()
    stats.report()


def test_fuzz_arm_quantities_at_the_edge_of_their_ranges(tmp_path, capsys):
    """Every quantity at the ends of params.LIMITS, in any mix: modes either computes finite
    frequencies or fails in one line (exit 1), never overflows."""
    from flexarm.params import LIMITS

    stats = Stats("arm quantities at their range ends: flexarm modes --json")
    path = tmp_path / "arm.toml"

    def end(name: str) -> st.SearchStrategy[float]:
        lo, hi, _ = LIMITS[name]
        return st.sampled_from([lo, hi, math.sqrt(lo * hi) if lo > 0 else hi / 2])

    @settings(max_examples=60, phases=[Phase.explicit, Phase.generate], **SETTINGS)  # no shrinking
    @given(
        st.lists(
            st.fixed_dictionaries(
                {
                    "length": end("length"),
                    "mass": end("mass"),
                    "flexural_rigidity": end("flexural_rigidity"),
                    "modes": st.integers(0, 2),
                    "damping_ratio": end("damping_ratio"),
                }
            ),
            min_size=1,
            max_size=2,
        ),
        st.lists(
            st.fixed_dictionaries({"inertia": end("inertia"), "mass": end("mass")}), min_size=2, max_size=2
        ),
        st.fixed_dictionaries({"mass": end("mass"), "inertia": end("inertia")}),
    )
    def check(links: list, hubs: list, payload: dict) -> None:
        stats.count(f"{len(links)} link(s)")
        hubs = hubs[: len(links)]
        path.write_text(toml_text({"links": links, "hubs": hubs, "payload": payload}))
        rc, out, err = run_cli(["modes", str(path), "--json"], capsys)
        if rc == 0:
            res = json.loads(out)
            assert all(math.isfinite(f) for f in res["locked_joints_hz"] + res["free_joints_hz"])
        else:
            assert_one_line_error(rc, err, "modes")

    check()
    stats.report()


def test_arm_files_that_are_not_files(tmp_path, capsys):
    (tmp_path / "big.toml").write_bytes(b"# " + b"x" * (10 * 2**20) + b"\n")
    for path, message in (
        (tmp_path, "is a directory"),
        (Path("/dev/zero"), "not a regular file"),
        (tmp_path / "big.toml", "the limit for this file is 10 MB"),
        (tmp_path / "missing.toml", "no such file"),
    ):
        rc, _, err = run_cli(["modes", str(path), "--json"], capsys)
        assert_one_line_error(rc, err, "modes")
        assert rc == 2 and message in err, err


# ---------------------------------------------------------------- scenarios


def paper_doc() -> dict[str, Any]:
    import tomllib

    text = resources.files("flexarm").joinpath("data", "scenarios", "paper.toml").read_text()
    return tomllib.loads(text)


def short_paper_doc() -> dict[str, Any]:
    """The paper's scenario cut to a fast run: 1 period at 2 Hz, SFC + ESO."""
    doc = paper_doc()
    doc["scenario"].update(periods=1, sample_rate_hz=200.0)
    doc["reference"]["frequency_hz"] = 2.0
    doc["plant"]["current_limit_a"] = (
        0.94  # the rig's joint-1 limit on both: unlimited, the identified plant's SFC diverges at 2 Hz
    )
    doc["observers"] = {"ESO": doc["observers"]["ESO"], "SMO": doc["observers"]["SMO"]}
    return doc


@st.composite
def valid_scenario(draw: st.DrawFn) -> dict[str, Any]:
    doc = short_paper_doc()
    doc["scenario"].update(periods=draw(st.integers(1, 3)), sample_rate_hz=draw(st.floats(50.0, 1000.0)))
    doc["reference"]["frequency_hz"] = draw(st.floats(0.5, 5.0))
    doc["plant"]["modes"] = draw(st.integers(0, 3))
    keep = draw(st.lists(st.sampled_from(sorted(doc["observers"])), unique=True))
    doc["observers"] = {k: doc["observers"][k] for k in keep}
    return doc


SCENARIO_CASES = st.one_of(
    valid_scenario().map(lambda d: ("valid", toml_text(d).encode())),
    st.builds(short_paper_doc).flatmap(mutated).map(lambda hd: (hd[0], toml_text(hd[1]).encode())),
    st.builds(short_paper_doc).flatmap(lambda d: garbled(toml_text(d))),
)


@pytest.mark.slow
def test_fuzz_scenario_files_through_load_build_and_the_cli(tmp_path, capsys):
    """load_scenario + build (with the work budget) either give a setup or one ConfigError line;
    for a refused file, ``flexarm simulate`` exits 2 with that line (a valid file is not run here:
    it would take seconds, see test_runs.py)."""
    stats = Stats("scenario files: load_scenario, build, flexarm simulate on refusals")
    path = tmp_path / "scenario.toml"

    @settings(max_examples=120, **SETTINGS)
    @given(SCENARIO_CASES)
    def check(case: tuple[str, bytes]) -> None:
        kind, raw = case
        stats.count(kind)
        path.write_bytes(raw)
        try:
            setup = load_scenario(path).build()
        except ConfigError as exc:
            msg = one_line(exc)
            assert kind != "valid", msg
            rc, _, err = run_cli(["simulate", str(path), "--out", str(tmp_path / "out")], capsys)
            assert_one_line_error(rc, err, "simulate")
            assert rc == 2 and err == f"flexarm simulate: error: {msg}\n"
            return
        assert setup.duration > 0 and setup.sample_rate > 0
        assert "SFC" in setup.controllers

    check()
    stats.report()


def test_observer_column_names_are_file_names(tmp_path):
    doc = short_paper_doc()
    for column, ok in (
        ("SFC+ESO", True),
        ("eso_2.v1-b", True),
        ("x" * 64, True),
        ("x" * 65, False),
        ("x" * 300, False),
        ("a\nb", False),
        ("a/b", False),
        (".hidden", False),
        ("a b", False),
        ("", False),
        (3, False),
    ):
        doc["observers"]["ESO"]["column"] = column
        path = tmp_path / "s.toml"
        path.write_text(toml_text(doc))
        if ok:
            assert column in load_scenario(path).build().controllers
        else:
            with pytest.raises(
                ConfigError, match=r"must be a name usable as a file name: 1 to 64 char"
            ) as exc:
                load_scenario(path)
            one_line(exc.value)


# ---------------------------------------------------------------- the work budget


def test_work_estimate_counts_what_a_run_holds(tmp_path):
    from flexarm.study import run_study

    path = tmp_path / "short.toml"
    path.write_text(toml_text(short_paper_doc()))
    sc = load_scenario(path)
    est = estimate_work(sc)
    setup = sc.build()
    # samples from the scenario: 1 period of 2 Hz at 200 Hz, both ends included
    assert est.samples == 101 and est.columns == len(setup.controllers) == 3
    study = run_study(sc, setup=setup)
    for column, run in study.runs.items():
        r = run.result
        assert r.t.size == est.samples
        arrays = [v for v in vars(r).values() if isinstance(v, np.ndarray)] + list(r.estimates.values())
        held = sum(a.size for a in arrays) / r.t.size  # float64 values per sample, counted on the run
        # the observer columns hold every channel the estimate counts; the SFC has no estimates
        assert held == est.channels if column != "SFC" else held <= est.channels, (column, held)
    assert est.rk4_steps == est.samples * est.substeps * est.columns
    check_work(estimate_work(load_scenario("paper")))  # the paper's scenario is inside the defaults


def test_work_budget_refuses_a_too_large_run_before_running_it(tmp_path, capsys):
    doc = paper_doc()
    doc["scenario"]["sample_rate_hz"] = 1e6
    path = tmp_path / "fast.toml"
    path.write_text(toml_text(doc))
    sc = load_scenario(path)
    est = estimate_work(sc)
    assert est.samples == 20 * 1e6 + 1 and est.columns == 6  # 20 s at 1 MHz
    rc, _, err = run_cli(["simulate", str(path), "--out", str(tmp_path / "out")], capsys)
    assert_one_line_error(rc, err, "simulate")
    m = re.search(
        r"2e\+07 samples x 6 columns x (\d+) channels need about ([\d.]+) GB of memory; "
        r"the limit is 4 GB \(--max-memory\)$",
        err.strip(),
    )
    assert rc == 2 and m, err
    assert int(m[1]) == est.channels and float(m[2]) > 4 * 6  # 6 columns of > 37 x 8 B x 2e7
    assert not (tmp_path / "out").exists()  # refused before anything ran or was written
    # the limits are overridable
    check_work(est, max_memory=1e12, max_steps=1e12)
    with pytest.raises(ConfigError, match=r"RK4 steps; the limit is 1e\+06 \(--max-steps\)$"):
        check_work(est, max_memory=1e12, max_steps=1e6)
    # an observer's own substeps count too
    doc["observers"]["SMO"]["substeps"] = 10**9
    path.write_text(toml_text(doc))
    with pytest.raises(ConfigError, match=r"need about 2e\+16 observer steps; the limit is 1e\+09"):
        check_work(estimate_work(load_scenario(path)), max_memory=1e12)
    del doc["observers"]["SMO"]["substeps"]
    # a scenario that gives less than one sample
    doc["scenario"].update(sample_rate_hz=1e-3, periods=1)
    path.write_text(toml_text(doc))
    with pytest.raises(ConfigError, match=r"gives 1.01 samples; a run needs at least 2$"):
        load_scenario(path).build()


# ---------------------------------------------------------------- rig records

_PACKAGED = resources.files("flexarm") / "data"
RIG_LINES = (_PACKAGED / "quanser-2dsfl-lqr-square-20s.csv").read_text().splitlines()
RIG_SIDE = json.loads((_PACKAGED / "quanser-2dsfl-lqr-square-20s.json").read_text())


RECORD_KINDS = [
    "valid",
    "valid",
    "nan",
    "time",
    "rate",
    "short",
    "cell",
    "ragged",
    "column",
    "sidecar",
    "big",
]


@st.composite
def short_record(draw: st.DrawFn, kinds: list[str] = RECORD_KINDS) -> tuple[str, list[str], dict[str, Any]]:
    """A short window of the packaged record: (kind, CSV lines, sidecar), perhaps spoiled."""
    rows = draw(st.integers(MIN_ROWS, 60))
    start = draw(st.integers(1, len(RIG_LINES) - rows - 1))
    lines = [RIG_LINES[0], *RIG_LINES[start : start + rows]]
    side = json.loads(json.dumps(RIG_SIDE))
    kind = draw(st.sampled_from(kinds))
    r = draw(st.integers(1, rows))
    cells = lines[r].split(",")
    j = draw(st.integers(0, len(cells) - 1))
    if kind == "nan":
        cells[j] = draw(st.sampled_from(["nan", "NaN", "inf", "-inf"]))
    elif kind == "time" and r > 1:
        cells[0] = lines[r - 1].split(",")[0]
    elif kind == "rate":
        side["sample_rate_hz"] = draw(st.sampled_from([1000, 499, 0, -500, "fast", None, [500], 1e300]))
    elif kind == "short":
        lines = lines[: draw(st.integers(0, MIN_ROWS))]
    elif kind == "cell":
        cells[j] = draw(st.sampled_from(["", "x", "1,5", "0x10", "--1", "1e999"]))
    elif kind == "ragged":
        cells = cells[: draw(st.integers(0, len(cells) - 1))] if draw(st.booleans()) else [*cells, "1"]
    elif kind == "column":
        lines[0] = lines[0].replace(draw(st.sampled_from(lines[0].split(","))), "renamed", 1)
    elif kind == "sidecar":
        _, side = draw(mutated(side))
    elif kind == "big":
        cells[max(j, 1)] = "1e300"
    if lines and r < len(lines):
        lines[r] = ",".join(cells)
    return kind, lines, side


@st.composite
def record_files(draw: st.DrawFn, kinds: list[str] = RECORD_KINDS) -> tuple[str, bytes, bytes]:
    kind, lines, side = draw(short_record(kinds))
    csv_bytes = ("\n".join(lines) + "\n").encode()
    json_bytes = json.dumps(side).encode()
    if draw(st.integers(0, 9)) == 0:
        if draw(st.booleans()):
            how, csv_bytes = draw(garbled(csv_bytes.decode()))
        else:
            how, json_bytes = draw(garbled(json_bytes.decode()))
        kind = "valid" if how == "bom" and kind == "valid" else f"bytes ({how})"
    return kind, csv_bytes, json_bytes


def test_fuzz_rig_records_through_the_loader(tmp_path):
    stats = Stats("rig records: load_record")
    csv = tmp_path / "run.csv"

    @settings(max_examples=250, **SETTINGS)
    @given(record_files())
    def check(case: tuple[str, bytes, bytes]) -> None:
        kind, csv_bytes, json_bytes = case
        stats.count(kind)
        csv.write_bytes(csv_bytes)
        csv.with_suffix(".json").write_bytes(json_bytes)
        try:
            rec = load_record(csv)
        except ConfigError as exc:
            one_line(exc)
            assert kind != "valid", exc
            return
        assert rec.t.size >= MIN_ROWS and np.all(np.diff(rec.t) > 0)
        for a in (rec.reference, rec.hub_angle, rec.deflection_angle, rec.current_command, rec.current):
            assert a.shape == (rec.t.size, 2) and np.all(np.isfinite(a))
        rec.controller()

    check()
    stats.report()


@pytest.mark.slow
def test_fuzz_validate_command_on_short_records(tmp_path, capsys):
    """flexarm validate --data on short records: exit 0 with a summary.json that is strict JSON
    (no NaN), or one line and exit 2/1."""
    stats = Stats("rig records: flexarm validate --data")
    csv = tmp_path / "run.csv"

    # half of them valid: those are the slow ones (a simulation and a figure each)
    @settings(max_examples=12, **SETTINGS)
    @given(record_files(["valid"] * 9 + RECORD_KINDS[2:]))
    def check(case: tuple[str, bytes, bytes]) -> None:
        kind, csv_bytes, json_bytes = case
        stats.count(kind)
        csv.write_bytes(csv_bytes)
        csv.with_suffix(".json").write_bytes(json_bytes)
        out = tmp_path / f"out{stats.n}"
        rc, stdout, err = run_cli(
            ["validate", "--data", str(csv), "--preset", "quanser-2dsfl", "--out", str(out)], capsys
        )
        if rc == 0:
            text = (out / "summary.json").read_text()

            def no_constants(name: str) -> None:
                raise AssertionError(f"summary.json holds {name}")

            summary = json.loads(text, parse_constant=no_constants)
            assert summary["samples"] >= MIN_ROWS
        else:
            assert_one_line_error(rc, err, "validate")
            assert kind != "valid", err

    check()
    stats.report()


def test_rig_record_refusals_name_the_row(tmp_path, capsys):
    csv = tmp_path / "run.csv"
    side = json.dumps(RIG_SIDE)
    csv.with_suffix(".json").write_text(side)
    lines = RIG_LINES[:41]
    nan_rows = list(lines)
    for i in range(20, 30):
        cells = lines[i].split(",")
        cells[3] = "nan"
        nan_rows[i] = ",".join(cells)
    cases = [
        (nan_rows, r"line 21: theta12_deg = nan: must be a finite number \(10 row\(s\) hold NaN or inf\)"),
        (lines[:1], r"0 data rows; a record needs at least 10"),
        ([*lines[:5], lines[3], *lines[6:]], r"line 6: time_s = 0.004 is not after the previous 0.006"),
        (
            [*lines[:5], *lines[6:]],
            r"line 6: time step 0.004 s from the previous row; the samples must be uniform",
        ),
    ]
    for rows, message in cases:
        csv.write_text("\n".join(rows) + "\n")
        with pytest.raises(ConfigError, match=message) as exc:
            load_record(csv)
        one_line(exc.value)
    rc, _, err = run_cli(["validate", "--data", str(tmp_path), "--out", str(tmp_path / "o")], capsys)
    assert_one_line_error(rc, err, "validate")
    assert rc == 2 and "a folder, not a rig record" in err
