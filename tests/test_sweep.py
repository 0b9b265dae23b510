"""Sweeps: deterministic cases, local and Dask runs alike, nothing lost or duplicated, clear errors."""

from __future__ import annotations

import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

import flexarm
import flexarm.sweep.cluster
from flexarm import ConfigError, PerformanceWarning
from flexarm.sweep import (
    ResultsStore,
    case_values,
    code_fingerprint,
    dask_worker_config,
    parse_sweep,
    run_sweep,
)
from flexarm.sweep.cluster import _worker_facts
from processes import (
    alive_after,
    children,
    pause_workers,
    resume,
    resume_when_terminated,
    stored_cases,
    sweep_cli,
    wait_for_cases,
)

SWEEP = """
[sweep]
name = "test"
scenario = "paper"
cases = {cases}
seed = 7
columns = ["SFC", "SFC+SMO"]

[override.scenario]
periods = 1

# one period of a 0.5 Hz reference: each column runs 2 s, not the paper's 10 s period. What these
# tests check (which cases are stored, once each, after kills and resumes; the same numbers from
# local processes and from Dask; divergence recorded) does not depend on the run's length.
[override.reference]
frequency_hz = 0.5

[vary.payload_mass]
distribution = "uniform"
low = 0.5
high = 2.0

[vary.coulomb_friction]
distribution = "grid"
low = 0.5
high = 1.5
points = 2

[vary.disturbance]
distribution = "list"
values = [0.5, 1.0]
"""


def _write(tmp_path: Path, cases: int = 8, text: str | None = None) -> Path:
    p = tmp_path / "sweep.toml"
    p.write_text(text or SWEEP.format(cases=cases))
    return p


def _rows(path: Path) -> list[tuple]:
    with sqlite3.connect(path) as db:
        return db.execute(
            "SELECT case_id, column, status, params, metrics, duration_s FROM results"
        ).fetchall()


def _metrics_by_key(rows: list[tuple]) -> dict[tuple[int, str], tuple]:
    return {(r[0], r[1]): (r[2], r[3], r[4]) for r in rows}


def _local_cluster(n_workers: int):
    """A dask.distributed LocalCluster on loopback: single-threaded worker processes, no dashboard.

    The scheduler's HTTP server (its /health and /metrics routes) starts even without a dashboard,
    on port 8787 unless told otherwise; when another cluster holds 8787 (a test or a docs build on
    the other pytest-xdist worker, anyone's on this machine) Dask warns and moves, and the warning
    is an error here. A free loopback port chosen by the system instead.
    """
    distributed = pytest.importorskip("distributed")
    return distributed.LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
    )


@pytest.fixture
def environ():
    """os.environ restored afterwards: a Dask nanny leaks its pre-spawn variables into it
    (MALLOC_TRIM_THRESHOLD_), which later clusters' workers would inherit."""
    saved = dict(os.environ)
    os.environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    yield
    os.environ.clear()
    os.environ.update(saved)


def test_case_values_are_deterministic_and_the_grid_is_a_full_factorial(tmp_path):
    spec = parse_sweep(SWEEP.format(cases=8))
    assert case_values(spec, 5) == case_values(parse_sweep(SWEEP.format(cases=8)), 5)
    vals = [case_values(spec, k) for k in range(8)]
    assert len({v["payload_mass"] for v in vals}) == 8  # drawn per case
    assert len({v["noise_seed"] for v in vals}) == 8
    pairs = {(v["coulomb_friction"], v["disturbance"]) for v in vals[:4]}
    assert pairs == {(0.5, 0.5), (0.5, 1.0), (1.5, 0.5), (1.5, 1.0)}  # 2 x 2 grid, then repeated
    assert all(0.5 <= v["payload_mass"] <= 2.0 for v in vals)


@pytest.mark.slow
def test_local_processes_and_a_dask_local_cluster_give_the_same_results(tmp_path, monkeypatch, environ):
    distributed = pytest.importorskip("distributed")
    spec = parse_sweep(SWEEP.format(cases=4), str(tmp_path / "sweep.toml"))
    a = ResultsStore(tmp_path / "local.sqlite", spec)
    run_sweep(spec, a, workers=2, progress=False)
    a.close()
    dask = pytest.importorskip("dask")
    with (
        dask.config.set(dask_worker_config()),  # flexarm dask-config: no PerformanceWarning (they are errors)
        _local_cluster(2) as cluster,
    ):
        b = ResultsStore(tmp_path / "dask.sqlite", spec)
        run_sweep(spec, b, scheduler=cluster.scheduler_address, progress=False)
        b.close()
        with distributed.Client(cluster) as client:  # after the sweep's own client has closed
            facts = list(client.run(_worker_facts).values())
        # the settings reached the worker processes
        expected = {
            "flexarm": flexarm.__version__,
            "code": code_fingerprint(),
            "malloc_trim_threshold": None,
            "profiler": False,
        }
        assert facts == [expected] * 2
        # a client with other flexarm code than its workers is refused before anything runs...
        monkeypatch.setattr(flexarm.sweep.cluster, "code_fingerprint", lambda: "0123456789abcdef")
        c = ResultsStore(tmp_path / "other.sqlite", spec)
        with pytest.raises(ConfigError, match=r"2 of 2 workers run other flexarm code than this client"):
            run_sweep(spec, c, scheduler=cluster.scheduler_address, progress=False)
        # ...and by each case on its worker, for workers that join after that check
        monkeypatch.setattr(flexarm.sweep.cluster, "_check_workers", lambda client, scheduler: None)
        with pytest.raises(
            ConfigError, match=r"a worker on .* runs other flexarm code .* != 0123456789abcdef"
        ):
            run_sweep(spec, c, scheduler=cluster.scheduler_address, progress=False)
        assert c.rows() == []
        c.close()
    ra, rb = _rows(tmp_path / "local.sqlite"), _rows(tmp_path / "dask.sqlite")
    assert len(ra) == len(rb) == 4 * 2
    assert _metrics_by_key(ra) == _metrics_by_key(rb)  # bit-identical metrics, case by case
    assert all(r[2] == "ok" for r in ra)


@pytest.mark.slow
def test_dask_worker_killed_mid_sweep_loses_and_duplicates_nothing(tmp_path, environ):
    pytest.importorskip("distributed")
    spec = parse_sweep(SWEEP.format(cases=12), str(tmp_path / "sweep.toml"))
    store = ResultsStore(tmp_path / "r.sqlite", spec)
    dask = pytest.importorskip("dask")
    defaults = {  # Dask's own, whatever the machine's Dask config files say
        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": 65536,
        "distributed.worker.profile.enabled": True,
    }
    with (
        dask.config.set(defaults),
        _local_cluster(2) as cluster,
    ):
        # the worker processes' pids from their nannies (a second Client in this process would
        # share the event loop with the sweep's own and trip over it)
        pids = [nanny.pid for nanny in cluster.workers.values()]
        assert all(pids)
        killed = []

        def kill_one(case_id):
            if not killed:
                os.kill(pids[0], signal.SIGKILL)  # a lost worker; its nanny starts another
                killed.append(case_id)

        # Dask's default settings: the same results, and a warning that says how to go faster
        slow = "MALLOC_TRIM_THRESHOLD_ set in the workers and the worker profiler on"
        with pytest.warns(PerformanceWarning, match=slow):
            run_sweep(spec, store, scheduler=cluster.scheduler_address, progress=False, on_case=kill_one)
    rows = _rows(tmp_path / "r.sqlite")
    keys = [(r[0], r[1]) for r in rows]
    assert killed and len(keys) == len(set(keys)) == 12 * 2
    assert all(r[2] == "ok" for r in rows)


@pytest.mark.slow
def test_dask_config_file_merges_into_dask_defaults(tmp_path):
    pytest.importorskip("distributed")
    # the file form, as the README installs it: `flexarm dask-config > ~/.config/dask/flexarm.yaml`
    text = subprocess.run(
        [sys.executable, "-m", "flexarm.cli", "dask-config"], capture_output=True, text=True, check=True
    ).stdout
    (tmp_path / "flexarm.yaml").write_text(text)
    probe = (
        "import json, dask, distributed; g = dask.config.get; print(json.dumps(["
        "g('distributed.nanny.pre-spawn-environ'), g('distributed.worker.profile.enabled'), "
        "g('distributed.worker.memory.monitor-interval'), g('distributed.scheduler.work-stealing')]))"
    )
    # only this file: no ~/.config/dask, /etc/dask or DASK_* variables of the machine's
    (tmp_path / "root").mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    env.update(DASK_CONFIG=str(tmp_path), DASK_ROOT_CONFIG=str(tmp_path / "root"), HOME=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, env=env)
    environ, profiler, monitor, stealing = json.loads(out.stdout)
    assert environ["MALLOC_TRIM_THRESHOLD_"] is None
    assert environ["OMP_NUM_THREADS"] == 1  # merged into Dask's defaults, not in place of them
    assert (profiler, monitor, stealing) == (False, "1s", True)
    # and the Python form gives the same keys as dotted paths
    assert dask_worker_config() == {
        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
        "distributed.worker.profile.enabled": False,
        "distributed.worker.memory.monitor-interval": "1s",
        "distributed.admin.system-monitor.interval": "2s",
    }


BLOCK_FLEXARM = """
import sys

class NoFlexarm:  # this worker has no flexarm installed
    def find_spec(self, name, path=None, target=None):
        if name == "flexarm" or name.startswith("flexarm."):
            raise ModuleNotFoundError(f"No module named {name!r}")

for name in [m for m in sys.modules if m == "flexarm" or m.startswith("flexarm.")]:
    del sys.modules[name]
sys.meta_path.insert(0, NoFlexarm())
"""


@pytest.mark.slow
def test_a_worker_without_flexarm_is_refused_in_one_line(tmp_path, environ, monkeypatch):
    pytest.importorskip("distributed")
    dask = pytest.importorskip("dask")
    (tmp_path / "block_flexarm.py").write_text(BLOCK_FLEXARM)
    spec = parse_sweep(SWEEP.format(cases=4), str(tmp_path / "sweep.toml"))
    store = ResultsStore(tmp_path / "r.sqlite", spec)
    with (
        dask.config.set(
            {**dask_worker_config(), "distributed.worker.preload": [str(tmp_path / "block_flexarm.py")]}
        ),
        _local_cluster(1) as cluster,
    ):
        with pytest.raises(ConfigError) as err:
            run_sweep(spec, store, scheduler=cluster.scheduler_address, progress=False)
        # a worker that joins after the check: its first case fails to load, in one line too
        monkeypatch.setattr(flexarm.sweep.cluster, "_check_workers", lambda client, scheduler: None)
        with pytest.raises(ConfigError) as late:
            run_sweep(spec, store, scheduler=cluster.scheduler_address, progress=False)
    assert "\n" not in str(late.value)
    assert re.search(r"case \d could not run on a worker .*is this flexarm installed", str(late.value))
    msg = str(err.value)
    assert "\n" not in msg
    assert (
        "cannot import flexarm" in msg and "No module named 'flexarm" in msg and "install this flexarm" in msg
    )
    assert store.rows() == []


def test_cli_prints_a_warning_as_one_line(capsys, monkeypatch):
    import warnings

    from flexarm import cli
    from flexarm.cli import sweep as sweep_commands

    def warns(args):
        warnings.warn("slow settings", PerformanceWarning, stacklevel=1)
        return 0

    monkeypatch.setattr(sweep_commands, "_cmd_dask_config", warns)
    with warnings.catch_warnings():
        warnings.simplefilter("always")  # not an error, as the test suite makes it elsewhere
        assert cli.main(["dask-config"]) == 0
    assert capsys.readouterr().err == "flexarm dask-config: warning: slow settings\n"


def _start(procs: list[subprocess.Popen], sweep: Path, db: Path) -> subprocess.Popen:
    """``flexarm sweep`` on 2 local workers, reaped by the ``procs`` fixture."""
    proc = sweep_cli(sweep, db, "--workers", "2")
    procs.append(proc)
    return proc


def _under_way(
    tmp_path: Path, procs: list[subprocess.Popen]
) -> tuple[Path, Path, subprocess.Popen, list[int]]:
    """A 40-case sweep started, with 3 cases stored and its workers paused (:mod:`processes`).

    Returns (sweep file, results file, its process, its paused workers); the test resumes them.
    """
    sweep, db = _write(tmp_path, cases=40), tmp_path / "r.sqlite"
    proc = _start(procs, sweep, db)
    wait_for_cases(db, 3, proc)
    workers = pause_workers(proc.pid)
    # both workers held, and room for the results they may have had in flight
    assert len(workers) == 2 and stored_cases(db) < 40 - len(workers), "the sweep ran ahead of the pause"
    return sweep, db, proc, workers


def _every_case_once(db: Path) -> set[tuple[int, str]]:
    """The (case, column) keys of a finished 40-case sweep, checked present exactly once each."""
    keys = [(r[0], r[1]) for r in _rows(db)]
    assert len(keys) == len(set(keys)) == 40 * 2
    return set(keys)


@pytest.mark.slow
def test_local_worker_killed_mid_sweep_loses_and_duplicates_nothing(tmp_path, procs):
    sweep, db, proc, workers = _under_way(tmp_path, procs)
    os.kill(workers[0], signal.SIGKILL)
    resume(workers[1:])
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    _every_case_once(db)


@pytest.mark.slow
def test_interrupted_sweep_resumes_with_no_loss_and_no_duplicates(tmp_path, procs):
    sweep, db, proc, workers = _under_way(tmp_path, procs)
    proc.send_signal(signal.SIGINT)  # Ctrl-C
    resume_when_terminated(workers)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "run the same command again to resume" in err
    before = {(r[0], r[1]): r for r in _rows(db)}
    assert 3 * 2 <= len(before) < 40 * 2
    proc = _start(procs, sweep, db)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    _every_case_once(db)
    for r in _rows(db):  # what was stored before the interrupt was kept as it was, not re-run
        if (r[0], r[1]) in before:
            assert r == before[(r[0], r[1])]
    assert f"{len(before) // 2} already stored" in err


def test_changed_sweep_file_under_existing_results_is_refused(tmp_path):
    spec = parse_sweep(SWEEP.format(cases=4), "a.toml")
    ResultsStore(tmp_path / "r.sqlite", spec).close()
    other = parse_sweep(SWEEP.format(cases=8), "a.toml")
    with pytest.raises(ConfigError, match="made from a different sweep file") as exc:
        ResultsStore(tmp_path / "r.sqlite", other)
    assert "\n" not in str(exc.value)


@pytest.mark.slow
def test_diverging_case_is_recorded_and_the_sweep_goes_on(tmp_path):
    # the paper's 10 s period here: links 1e4 times softer leave their deflection limits within it,
    # not within the 2 s of SWEEP's 0.5 Hz reference (measured on quanser-2dsfl-identified)
    text = (
        SWEEP.format(cases=4)
        .replace(
            '[vary.disturbance]\ndistribution = "list"\nvalues = [0.5, 1.0]',
            '[vary.stiffness]\ndistribution = "list"\nvalues = [1.0, 1e-4]',
        )
        .replace("frequency_hz = 0.5", "frequency_hz = 0.1")
    )
    spec = parse_sweep(text, str(tmp_path / "s.toml"))
    store = ResultsStore(tmp_path / "r.sqlite", spec)
    run_sweep(spec, store, workers=1, progress=False)
    rows = store.rows()
    store.close()
    assert len({(r["case_id"], r["column"]) for r in rows}) == 4 * 2
    soft = [r for r in rows if json.loads(r["params"])["stiffness"] == 1e-4]
    stiff = [r for r in rows if json.loads(r["params"])["stiffness"] == 1.0]
    assert len(soft) == len(stiff) == 4
    assert all(r["status"] == "ok" for r in stiff)
    assert all(r["status"] in ("diverged", "error") and r["error"] for r in soft), soft


BAD = [
    ("[sweep]\ncases = 4\nsed = 1\n", r"unknown key in \[sweep\].*'sed' \(did you mean 'seed'\?\)"),
    ("[sweep]\ncases = 0\n", r"sweep.cases = 0: must be an integer >= 1"),
    (
        '[sweep]\ncases = 4\n[vary.payload_mass]\ndistribution = "uniform"\nlow = 2.0\nhigh = 1.0\n',
        r"vary.payload_mass: low = 2.0 must be below high = 1.0",
    ),
    (
        '[sweep]\ncases = 4\n[vary.payload_mass]\ndistribution = "log-uniform"\nlow = 0.0\nhigh = 1.0\n',
        r"log-uniform distribution needs low > 0",
    ),
    (
        '[sweep]\ncases = 4\n[vary.payload]\ndistribution = "uniform"\nlow = 1\nhigh = 2\n',
        r"did you mean 'payload_mass'",
    ),
    ('[sweep]\ncases = 4\ncolumns = ["SFC+SMOO"]\n', r"did you mean 'SFC\+SMO'"),
    (
        '[sweep]\ncases = 3\n[vary.damping]\ndistribution = "grid"\nlow = 0.5\nhigh = 1.0\npoints = 2\n',
        r"must be a multiple of the grid's 2 points",
    ),
    ("[sweep\n", r"invalid TOML"),
]


@pytest.mark.parametrize("text, message", BAD)
def test_malformed_sweep_files_get_one_line_errors(text, message):
    with pytest.raises(ConfigError, match=message) as exc:
        parse_sweep(text, "s.toml")
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--workers", "0"], r"--workers 0: must be >= 1"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], r"--workers 2 with --scheduler: the"),
    ],
)
def test_sweep_worker_options_get_one_line_errors(tmp_path, capsys, extra, message):
    from flexarm.cli import main

    db = tmp_path / "r.sqlite"
    assert main(["sweep", str(_write(tmp_path, cases=4)), "--out", str(db), "--quiet", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0])
    assert not db.exists()  # refused before a results file is made


@pytest.mark.slow
def test_sweep_report_summarises_and_lists_reruns(tmp_path, capsys):
    from flexarm.cli import main

    sweep = _write(tmp_path, cases=4)
    db = tmp_path / "r.sqlite"
    assert main(["sweep", str(sweep), "--out", str(db), "--workers", "1", "--quiet"]) == 0
    assert main(["sweep-report", str(db), "--out", str(tmp_path / "rep")]) == 0
    printed = capsys.readouterr().out
    names = {p.name for p in (tmp_path / "rep").iterdir()}
    assert {"summary.csv", "summary.md", "worst_cases.csv", "hub_rmse_distribution.png"} <= names
    assert "rmse_vs_payload_mass.png" in names
    with sqlite3.connect(db) as con:
        worst = max(r[0] for r in con.execute("SELECT hub_rmse_max_deg FROM results"))
    assert f"{worst:.3f}" in printed
    assert f"flexarm sweep {sweep} --case" in printed
    # and the listed case re-runs alone to the same numbers
    case = json.loads(
        subprocess.run(
            [sys.executable, "-m", "flexarm.cli", "sweep", str(sweep), "--case", "0"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    )
    with sqlite3.connect(db) as con:
        stored = json.loads(
            con.execute("SELECT metrics FROM results WHERE case_id = 0 AND column = 'SFC'").fetchone()[0]
        )
    sfc = next(r for r in case["rows"] if r["column"] == "SFC")
    assert sfc["metrics"]["hub_angle_rmse_deg"] == stored["hub_angle_rmse_deg"]


def test_error_rows_are_retried_on_resume_but_diverged_ones_are_kept(tmp_path):
    spec = parse_sweep(SWEEP.format(cases=4), "a.toml")
    store = ResultsStore(tmp_path / "r.sqlite", spec)

    def row(case, col, status):
        return {
            "case_id": case,
            "column": col,
            "status": status,
            "error": "",
            "duration_s": 0.0,
            "params": "{}",
            "metrics": "{}",
            "hub_rmse_max_deg": None,
        }

    store.write_case([row(0, "SFC", "ok"), row(0, "SFC+SMO", "ok")])
    store.write_case([row(1, "SFC", "ok"), row(1, "SFC+SMO", "diverged")])
    store.write_case([row(2, "SFC", "ok"), row(2, "SFC+SMO", "error")])
    assert store.done_cases(spec.columns) == {0, 1}
    store.write_case([row(2, "SFC", "ok"), row(2, "SFC+SMO", "ok")])  # the re-run replaces, not adds
    assert store.done_cases(spec.columns) == {0, 1, 2}
    assert len(store.rows()) == 6
    store.close()


@pytest.mark.slow
def test_sweep_killed_outright_leaves_no_orphans_and_resumes(tmp_path, procs):
    # kill -9 of the sweep itself (a crash): its workers exit, and a re-run completes every case once
    sweep, db, proc, workers = _under_way(tmp_path, procs)
    proc.kill()
    proc.wait()
    resume(workers)
    assert not alive_after(workers, 10.0), "orphaned workers"
    before = {(r[0], r[1]) for r in _rows(db)}
    proc = _start(procs, sweep, db)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert before <= _every_case_once(db)


@pytest.mark.slow
def test_a_sweep_killed_while_its_workers_start_leaves_no_orphans(tmp_path, procs):
    # kill -9 while the first worker is still importing (its process exists, its initializer has not
    # run): before the pool passed its pid to the workers, that worker outlived the sweep for ever
    sweep, db = _write(tmp_path, cases=40), tmp_path / "r.sqlite"
    proc = _start(procs, sweep, db)
    deadline = time.time() + 60
    while not (workers := children(proc.pid)) and time.time() < deadline:
        time.sleep(0.01)
    assert workers
    time.sleep(0.2)  # inside the import of flexarm, which takes about a second
    proc.kill()
    proc.wait()
    assert not alive_after(workers, 30.0), "orphaned workers"


def test_a_worker_whose_parent_is_already_gone_exits_at_once():
    # the race behind an orphan seen on a fresh clone: a spawned worker still importing when the sweep
    # is killed reaches its initializer with a new parent (init or a subreaper); told the pool's pid,
    # it sees the difference and exits instead of waiting on that new parent for ever
    def run(call: str) -> subprocess.CompletedProcess:
        code = f"{call}; print('alive')"
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)

    for call in (
        "from flexarm.sweep.local import _worker_init; _worker_init(-1)",
        "from flexarm.identify import _pool_init; _pool_init(None, [], [], -1)",  # the identification's
    ):
        p = run(call)
        assert p.returncode == 1 and "alive" not in p.stdout and not p.stderr, (
            p.returncode,
            p.stdout,
            p.stderr,
        )
    p = run(f"from flexarm.sweep.local import _worker_init; _worker_init({os.getpid()})")
    assert p.returncode == 0 and "alive" in p.stdout, (p.returncode, p.stdout, p.stderr)
