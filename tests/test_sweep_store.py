"""The sweep's results file and process: never written unless flexarm made it, never left hanging.

Only public entry points: ``flexarm.cli.main``, ``python -m flexarm.cli sweep ...`` and
``flexarm.sweep.ResultsStore``.
"""

from __future__ import annotations

import ctypes
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flexarm import ConfigError, SimulationError
from flexarm.cli import main
from flexarm.sweep import ResultsStore, parse_sweep
from processes import alive_after, pause_workers, resume_when_terminated, sweep_cli, wait_for_cases
from processes import children as children_of

SWEEP = """
[sweep]
name = "store"
scenario = "paper"
cases = {cases}
seed = 3
columns = ["SFC", "SFC+SMO"]

[override.scenario]
periods = 1

[vary.payload_mass]
distribution = "uniform"
low = 0.8
high = 1.2
"""
COLUMNS = ("SFC", "SFC+SMO")


def _sweep_file(folder: Path, cases: int = 2, text: str | None = None) -> Path:
    p = folder / "sweep.toml"
    p.write_text(text or SWEEP.format(cases=cases))
    return p


def _row(case_id: int, column: str) -> dict:
    return {
        "case_id": case_id,
        "column": column,
        "status": "ok",
        "error": "",
        "duration_s": 0.0,
        "params": "{}",
        "metrics": "{}",
        "hub_rmse_max_deg": 1.0,
    }


def _stored(db: Path) -> list[tuple[int, str]]:
    with sqlite3.connect(f"{db.absolute().as_uri()}?mode=ro", uri=True) as con:
        return con.execute("SELECT case_id, column FROM results").fetchall()


def _one_line(err: str, pattern: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and re.search(pattern, lines[0]), err


def _foreign_db(path: Path) -> None:
    with sqlite3.connect(path) as con:
        con.execute("CREATE TABLE notes (id INTEGER PRIMARY KEY, text TEXT)")
        con.execute("INSERT INTO notes (text) VALUES ('keep me')")
    con.close()


# 1. flexarm writes only into results files it created


@pytest.mark.parametrize(
    "make, why",
    [
        (_foreign_db, r"a SQLite database without flexarm's mark, tables: notes"),
        (lambda p: p.write_bytes(b""), r"an empty file"),
        (lambda p: p.write_bytes(b"plain text, not a database\n" * 200), r"file is not a database"),
    ],
    ids=["foreign-sqlite", "empty", "not-sqlite"],
)
@pytest.mark.parametrize("command", ["sweep", "sweep-report"])
def test_a_file_flexarm_did_not_create_is_refused_in_one_line_and_left_as_it_was(
    tmp_path, capsys, make, why, command
):
    target = tmp_path / "results.sqlite"
    make(target)
    before = target.read_bytes()
    if command == "sweep":
        argv = ["sweep", str(_sweep_file(tmp_path)), "--out", str(target), "--workers", "1", "--quiet"]
    else:
        argv = ["sweep-report", str(target), "--out", str(tmp_path / "report")]
    assert main(argv) == 2
    _one_line(capsys.readouterr().err, rf"{re.escape(str(target))}: not a flexarm results file \({why}")
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("results")) == ["results.sqlite"]


def test_a_new_results_file_carries_the_mark_and_resumes(tmp_path):
    spec = parse_sweep(SWEEP.format(cases=2), str(tmp_path / "sweep.toml"))
    store = ResultsStore(tmp_path / "r.sqlite", spec)
    store.write_case([_row(0, c) for c in COLUMNS])
    store.close()
    with sqlite3.connect(tmp_path / "r.sqlite") as con:
        assert con.execute("PRAGMA application_id").fetchone()[0] == int.from_bytes(b"FLXA", "big")
        assert con.execute("SELECT value FROM meta WHERE key = 'format'").fetchone()[0] == "1"
    con.close()
    again = ResultsStore(tmp_path / "r.sqlite", spec)
    assert again.done_cases(COLUMNS) == {0}
    again.close()
    assert [p.name for p in tmp_path.iterdir()] == ["r.sqlite"]  # no temporary file left beside it


def _damaged_results(tmp_path: Path) -> Path:
    """A results file of 200 cases with its second page overwritten (a disk or copy fault)."""
    spec = parse_sweep(SWEEP.format(cases=200), str(tmp_path / "sweep.toml"))
    db = tmp_path / "r.sqlite"
    store = ResultsStore(db, spec)
    for k in range(200):
        store.write_case([_row(k, c) for c in COLUMNS])
    store.close()
    page = 4096  # SQLite's default page size
    assert db.stat().st_size > 4 * page
    with open(db, "r+b") as f:
        f.seek(page)
        f.write(b"\xa5" * page)
    return db


def test_a_damaged_results_file_is_refused_in_one_line_by_report_and_resume(tmp_path, capsys):
    db = _damaged_results(tmp_path)
    sweep = _sweep_file(tmp_path, cases=200)
    assert main(["sweep-report", str(db), "--out", str(tmp_path / "report")]) == 1
    damaged = rf"{re.escape(str(db))}: damaged \(.+\); the sweep can be rerun into a new file"
    _one_line(capsys.readouterr().err, damaged)
    assert main(["sweep", str(sweep), "--out", str(db), "--workers", "1", "--quiet"]) == 1
    _one_line(capsys.readouterr().err, damaged)
    with pytest.raises(SimulationError, match="damaged"):
        ResultsStore(db)


# 2. sweep-report only reads


def _results_with_metrics(folder: Path, cases: int = 4) -> Path:
    """A finished results file of ``cases`` cases whose rows hold hub RMSEs (deg) for two links."""
    spec = parse_sweep(SWEEP.format(cases=cases), str(folder / "sweep.toml"))
    db = folder / "r.sqlite"
    store = ResultsStore(db, spec)
    for k in range(cases):
        rows = []
        for j, c in enumerate(COLUMNS):
            r = _row(k, c)
            r["params"] = f'{{"noise_seed": {k}, "payload_mass": {1 + k / 10}}}'
            r["metrics"] = f'{{"hub_angle_rmse_deg": [{k + j}, {k + 2 * j}]}}'
            r["hub_rmse_max_deg"] = float(k + 2 * j)
            rows.append(r)
        store.write_case(rows)
    store.close()
    return db


@pytest.fixture
def shared_dir(tmp_path):
    """A folder whose permissions a test takes away (given back afterwards, so that it can be removed)."""
    yield tmp_path
    for p in [tmp_path, *tmp_path.rglob("*")]:
        p.chmod(0o755 if p.is_dir() else 0o644)


def _without_root_file_access() -> None:
    """In a child about to exec: root loses what lets it write any file (CAP_DAC_OVERRIDE,
    CAP_DAC_READ_SEARCH, CAP_FOWNER), so that a 0444 file and a 0555 folder are read-only to it
    as to any user. Nothing to do for another user."""
    if os.geteuid() != 0:
        return
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2, 3):
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP: gone from the bounding set at exec
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


def _run_read_only(argv: list[str]) -> subprocess.CompletedProcess:
    """``argv`` run as a process for which 0444 files and 0555 folders are read-only."""
    try:
        return subprocess.run(argv, capture_output=True, text=True, preexec_fn=_without_root_file_access)
    except subprocess.SubprocessError as exc:  # prctl refused: root here cannot give up the capabilities
        pytest.skip(f"no read-only file can be made for root here ({exc})")


def _read_only(*paths: Path) -> None:
    for p in paths:
        p.chmod(0o555 if p.is_dir() else 0o444)


@pytest.mark.slow
def test_sweep_report_reads_a_file_it_cannot_write_and_changes_nothing(shared_dir):
    db = _results_with_metrics(shared_dir)
    out = shared_dir / "report"
    out.mkdir()
    _read_only(db, shared_dir)  # no journal can be made beside it either
    before = (db.read_bytes(), db.stat().st_mtime_ns)
    time.sleep(0.01)  # an mtime written now would differ
    done = _run_read_only([sys.executable, "-m", "flexarm.cli", "sweep-report", str(db), "--out", str(out)])
    assert done.returncode == 0, done.stderr
    assert (out / "summary.csv").is_file()
    assert "| SFC | 4 | 0 | 1.5 | " in done.stdout  # link 1 of SFC: the median of 0, 1, 2, 3 deg
    assert (db.read_bytes(), db.stat().st_mtime_ns) == before
    assert sorted(p.name for p in shared_dir.iterdir()) == ["r.sqlite", "report"]


# 3. two writers on one file


@pytest.mark.slow
def test_two_sweeps_started_together_on_one_file_share_the_cases_and_both_finish(tmp_path, procs):
    cases = 8
    sweep, db = _sweep_file(tmp_path, cases=cases), tmp_path / "r.sqlite"
    procs += [sweep_cli(sweep, db, "--workers", "1") for _ in range(2)]
    errs = [p.communicate(timeout=900)[1] for p in procs]
    for p, err in zip(procs, errs):
        assert p.returncode == 0, err
        assert "Error" not in err and "Traceback" not in err, err
        assert f"{db} holds all {cases}" in err
    keys = _stored(db)
    assert len(keys) == len(set(keys)) == cases * len(COLUMNS)
    # each ran the cases it claimed; at the end, at most the 2 (--workers 1: a window of 2) the
    # other had in its pool are run again
    ran = [int(re.search(r"(\d+) cases run", err).group(1)) for err in errs]
    assert sum(ran) <= cases + 2 * 2, errs


# 4. Ctrl-C twice and SIGTERM stop at once, and leave nothing behind


@pytest.mark.parametrize(
    "signals, code, said",
    [
        ((signal.SIGINT, signal.SIGINT), 130, "interrupted"),
        ((signal.SIGTERM,), 143, r"interrupted \(SIGTERM\)"),
    ],
    ids=["ctrl-c-twice", "sigterm"],
)
@pytest.mark.slow
def test_ctrl_c_twice_or_sigterm_stops_the_sweep_at_once_in_one_line(tmp_path, procs, signals, code, said):
    sweep, db = _sweep_file(tmp_path, cases=40), tmp_path / "r.sqlite"
    proc = sweep_cli(sweep, db, "--workers", "2", session=True)
    procs.append(proc)
    wait_for_cases(db, 2, proc)
    workers = pause_workers(proc.pid)  # still under way when the signals arrive (tests/processes.py)
    assert len(workers) == 2 and len(_stored(db)) < 40 * len(COLUMNS)
    children = children_of(proc.pid, workers_only=False)  # the workers and the resource tracker
    t0 = time.monotonic()
    for s in signals:
        if s == signal.SIGINT:
            os.killpg(proc.pid, s)  # Ctrl-C at a terminal: the sweep and its workers get it
        else:
            os.kill(proc.pid, s)  # kill PID, a batch system's stop
        time.sleep(0.05)
    resume_when_terminated(workers)
    _, err = proc.communicate(timeout=120)
    stopped = time.monotonic() - t0
    assert proc.returncode == code, err
    lines = err.strip().splitlines()  # nothing else: no traceback, no leaked-semaphore warning
    assert len(lines) == 2 and lines[0].startswith("flexarm sweep: 'store', 40 cases"), err
    assert re.fullmatch(
        rf"flexarm sweep: {said}; \d+ of 40 cases are stored in {re.escape(str(db))}; "
        "run the same command again to resume",
        lines[1],
    ), err
    # it stopped its workers instead of waiting for their cases (or for ever, as on main); the
    # bound only tells a stop from a wait: a case takes about as long
    assert stopped < 20
    assert not alive_after(children, 5.0), "processes left behind"  # 5 s: for init to reap the re-parented


@pytest.mark.slow
def test_resuming_onto_a_read_only_results_file_is_refused_in_one_line(shared_dir):
    sweep = _sweep_file(shared_dir, cases=4)
    spec = parse_sweep(sweep.read_text(), str(sweep))
    db = shared_dir / "r.sqlite"
    store = ResultsStore(db, spec)
    for k in range(2):  # half done
        store.write_case([_row(k, c) for c in COLUMNS])
    store.close()
    _read_only(db, shared_dir)
    done = _run_read_only(
        [sys.executable, "-m", "flexarm.cli", "sweep", str(sweep), "--out", str(db), "--quiet"]
    )
    assert done.returncode == 2
    _one_line(done.stderr, rf"{re.escape(str(db))}: read-only \(.+\); make it writable to resume")


# 5. the sweep file's values: finite, and a budget on the cases

LIST = '\n[vary.disturbance]\ndistribution = "list"\nvalues = [0.5, {x}]\n'


@pytest.mark.parametrize(
    "text, message",
    [
        (
            SWEEP.format(cases=2) + LIST.format(x="inf"),
            r"vary.disturbance.values\[1\] = inf: must be a finite",
        ),
        (SWEEP.format(cases=2).replace("high = 1.2", "high = inf"), r"vary.payload_mass.high = inf: must be"),
        (
            SWEEP.format(cases=2) + "\n[vary.damping]\ndistribution = 'normal'\nmean = 1.0\nstd = nan\n",
            r"vary.damping.std = nan: must be a finite number",
        ),
    ],
    ids=["list-inf", "uniform-inf", "normal-nan"],
)
def test_a_non_finite_value_in_a_sweep_file_is_refused_in_one_line(tmp_path, capsys, text, message):
    db = tmp_path / "r.sqlite"
    assert main(["sweep", str(_sweep_file(tmp_path, text=text)), "--out", str(db), "--quiet"]) == 2
    _one_line(capsys.readouterr().err, message)
    assert not db.exists()


def test_a_scenario_key_of_the_override_may_be_inf_where_the_scenario_allows_it():
    # inf is the scenario's own "no current limit" (A)
    for limit, expected in [("2.0", 2.0), ("inf", float("inf"))]:
        spec = parse_sweep(
            SWEEP.format(cases=2) + f"\n[override.plant]\ncurrent_limit_a = {limit}\n", "s.toml"
        )
        assert [d.current_limit for d in spec.setup.drives] == [expected, expected]


def test_a_sweep_above_the_row_budget_is_refused_with_its_size_unless_the_file_allows_it(tmp_path, capsys):
    big = SWEEP.format(cases=10**12)
    db = tmp_path / "r.sqlite"
    assert main(["sweep", str(_sweep_file(tmp_path, text=big)), "--out", str(db), "--quiet"]) == 2
    _one_line(
        capsys.readouterr().err,
        r"sweep.cases = 1000000000000 x 2 columns = 2e\+12 result rows \(about 2.6 PB of results file\) "
        r"is above the limit of 1000000 rows; set sweep.max_rows to allow more",
    )
    assert not db.exists()
    # a raised limit lets it through (parsed, not run)
    allowed = big.replace("seed = 3", "seed = 3\nmax_rows = 2000000000000")
    assert parse_sweep(allowed, "s.toml").cases == 10**12
    with pytest.raises(ConfigError, match=r"sweep.max_rows = 0: must be an integer >= 1"):
        parse_sweep(big.replace("seed = 3", "seed = 3\nmax_rows = 0"), "s.toml")


@pytest.mark.slow
def test_a_sweep_with_error_rows_says_how_many_cases_it_holds_and_exits_1(tmp_path, capsys):
    # EI = 0 for every second case: the model refuses it, so each of those cases is error rows
    text = SWEEP.format(cases=2).replace(
        '[vary.payload_mass]\ndistribution = "uniform"\nlow = 0.8\nhigh = 1.2',
        '[vary.stiffness]\ndistribution = "list"\nvalues = [1.0, 0.0]',
    )
    db = tmp_path / "r.sqlite"
    assert (
        main(["sweep", str(_sweep_file(tmp_path, text=text)), "--out", str(db), "--workers", "1", "--quiet"])
        == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2, err  # the start line, and this
    assert re.fullmatch(
        rf"flexarm sweep: failed: 2 cases run, 0 already stored; {re.escape(str(db))} holds 1 of 2 cases: "
        r"1 with errors \(case 1, SFC: ConfigError: link.youngs_modulus = 0.0: must be > 0\); "
        "flexarm sweep-report lists them, and the same command again retries them",
        err[1],
    )


def test_a_results_file_of_an_earlier_flexarm_is_reported_but_not_resumed(tmp_path, capsys):
    # made as flexarm 0.x made them: no application_id, no format key, no claims table
    db = _results_with_metrics(tmp_path)
    old = tmp_path / "old.sqlite"
    with sqlite3.connect(old) as con:
        con.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)")
        con.execute(
            "CREATE TABLE results (case_id INTEGER NOT NULL, column TEXT NOT NULL, status TEXT NOT NULL, "
            "error TEXT, duration_s REAL, params TEXT, metrics TEXT, hub_rmse_max_deg REAL, "
            "PRIMARY KEY (case_id, column))"
        )
        con.execute(f"ATTACH '{db}' AS new")
        con.execute("INSERT INTO meta SELECT * FROM new.meta WHERE key != 'format'")
        con.execute("INSERT INTO results SELECT * FROM new.results")
    con.close()
    before = old.read_bytes()
    assert main(["sweep-report", str(old), "--out", str(tmp_path / "report")]) == 0
    assert "| SFC | 4 | 0 | 1.5 | " in capsys.readouterr().out
    sweep = _sweep_file(tmp_path, cases=4)
    assert main(["sweep", str(sweep), "--out", str(old), "--workers", "1", "--quiet"]) == 2
    _one_line(capsys.readouterr().err, r"a results file of an earlier flexarm .*give a new --out file")
    assert old.read_bytes() == before
