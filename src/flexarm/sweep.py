"""Robustness sweeps: many cases of a scenario, on local processes or a Dask cluster, stored in SQLite.

A sweep file (TOML) names a base scenario (:mod:`flexarm.scenario`), the
columns (controllers) to compare, the parameters to vary and how, the number
of cases and a seed::

    [sweep]
    name = "payload-and-friction"
    scenario = "paper"                  # a packaged scenario or a path (relative to this file)
    cases = 1000
    seed = 1
    columns = ["SFC", "SFC+ESO", "SFC+SMO"]

    [override.scenario]                 # optional: keys of the scenario replaced for every case
    periods = 1

    [vary.payload_mass]                 # one table per varied parameter (see PARAMETERS)
    distribution = "uniform"            # uniform, normal, log-uniform, grid or list
    low = 0.5                           # relative = true (default): factors of the scenario's value
    high = 2.0

Case ``k`` draws its values from a generator seeded by (sweep seed, k) alone,
so a case computes the same wherever and whenever it runs; grid parameters
are laid out as a full factorial over the case index, and every case also
gets its own sensor-noise seed. :func:`run_case` computes one case (every
column) and is what local processes and Dask workers run. Results go to
SQLite, one row per (case, column), committed case by case
(:class:`ResultsStore`): re-running resumes, nothing finished is lost to a
crash, an interrupt or a lost worker, and a results file made from another
sweep file is refused.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import sqlite3
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ._io import parse_toml, read_text, save_figure, write_csv, write_text
from .errors import ConfigError, PerformanceWarning, SimulationError, unknown_choice
from .model import ArmModel
from .scenario import SCENARIOS, Scenario, StudySetup, load_scenario
from .signals import Sinusoid

__all__ = [
    "DASK_WORKER_CONFIG_FILE",
    "PARAMETERS",
    "ResultsStore",
    "SweepSpec",
    "case_rows",
    "case_values",
    "check_execution",
    "code_fingerprint",
    "dask_worker_config",
    "load_sweep",
    "run_case",
    "run_sweep",
]

#: Dask settings for a cluster that runs sweeps (``flexarm dask-config`` prints the file):
#: what each setting does and why is written in it.
DASK_WORKER_CONFIG_FILE = Path(__file__).parent / "data" / "dask-workers.yaml"

#: The parameters a sweep can vary: name -> (what, unit of an absolute value).
#: With ``relative = true`` (the default) a drawn value multiplies the scenario's own value
#: (its truth plant's: the paper scenario's payload is already 1.5 x nominal).
PARAMETERS: dict[str, tuple[str, str]] = {
    "payload_mass": ("mass of the truth payload", "kg"),
    "payload_inertia": ("inertia of the truth payload", "kg m^2"),
    "stiffness": ("EI of every link of the truth plant", "N m^2"),
    "damping": ("modal damping ratio of every link of the truth plant", "-"),
    "viscous_friction": ("hub viscous friction of every joint", "N m s/rad"),
    "coulomb_friction": ("hub Coulomb friction of every joint", "N m"),
    "disturbance": ("amplitude of every joint's disturbance torque", "N m"),
}
DISTRIBUTIONS = {
    "uniform": ("low", "high"),
    "log-uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "grid": ("low", "high", "points"),
    "list": ("values",),
}
_SWEEP_KEYS = ("name", "scenario", "cases", "seed", "columns")


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file (see the module docstring). ``sha256`` hashes its text."""

    name: str
    scenario: Scenario
    cases: int
    seed: int
    columns: tuple[str, ...]
    vary: dict[str, dict[str, Any]]
    text: str
    source: str
    sha256: str
    #: the base scenario built (parse_sweep builds it to check the columns): what cases start from
    setup: StudySetup = field(compare=False, repr=False)

    @property
    def grid(self) -> list[tuple[str, list[float]]]:
        """The grid and list parameters with their values, in name order (a full factorial)."""
        out = []
        for name in sorted(self.vary):
            v = self.vary[name]
            if v["distribution"] == "grid":
                out.append((name, np.linspace(v["low"], v["high"], int(v["points"])).tolist()))
            elif v["distribution"] == "list":
                out.append((name, [float(x) for x in v["values"]]))
        return out


def _bad(source: str, where: str, msg: str) -> ConfigError:
    return ConfigError(f"{source}: {where}: {msg}")


def _check_vary(source: str, name: str, v: Any) -> dict[str, Any]:
    where = f"vary.{name}"
    if name not in PARAMETERS:
        raise unknown_choice(f"parameter [vary.{name}] in {source}; the", name, PARAMETERS)
    if not isinstance(v, dict) or "distribution" not in v:
        raise _bad(source, where, f"needs distribution = one of {', '.join(DISTRIBUTIONS)}")
    dist = v["distribution"]
    if dist not in DISTRIBUTIONS:
        raise unknown_choice(f"{where}.distribution in {source}:", dist, DISTRIBUTIONS)
    valid = ["distribution", "relative", *DISTRIBUTIONS[dist]]
    for key in v:
        if key not in valid:
            raise unknown_choice(f"key in [{where}] ({dist}) of {source}:", key, valid)
    for key in DISTRIBUTIONS[dist]:
        if key not in v:
            raise _bad(source, where, f"a {dist} distribution needs {', '.join(DISTRIBUTIONS[dist])}")
    rel = v.get("relative", True)
    if not isinstance(rel, bool):
        raise _bad(source, where, f"relative = {rel!r}: must be true or false")

    def num(key: str) -> float:
        x = v[key]
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise _bad(source, where, f"{key} = {x!r}: must be a finite number")
        return float(x)

    if dist in ("uniform", "log-uniform", "grid"):
        lo, hi = num("low"), num("high")
        if not lo < hi:
            raise _bad(source, where, f"low = {lo} must be below high = {hi}")
        if dist == "log-uniform" and lo <= 0:
            raise _bad(source, where, f"low = {lo}: a log-uniform distribution needs low > 0")
        if lo < 0:
            raise _bad(source, where, f"low = {lo}: {name} cannot be negative")
        if dist == "grid" and (not isinstance(v["points"], int) or v["points"] < 2):
            raise _bad(source, where, f"points = {v['points']!r}: must be an integer >= 2")
    elif dist == "normal":
        if num("std") <= 0:
            raise _bad(source, where, f"std = {v['std']}: must be > 0")
        num("mean")
    else:
        vals = v["values"]
        if (
            not isinstance(vals, list)
            or not vals
            or not all(isinstance(x, (int, float)) and x >= 0 for x in vals)
        ):
            raise _bad(source, where, f"values = {vals!r}: must be a non-empty list of numbers >= 0")
    return {**v, "relative": rel}


def parse_sweep(text: str, source: str = "sweep", base_dir: Path | None = None) -> SweepSpec:
    """Validate a sweep file's text (one-line :class:`ConfigError` for anything wrong)."""
    data = parse_toml(text, source)
    for sec in data:
        if sec not in ("sweep", "override", "vary"):
            raise unknown_choice(f"section in {source}:", sec, ["sweep", "override", "vary"])
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise ConfigError(f"{source}: missing [sweep] table (keys: {', '.join(_SWEEP_KEYS)})")
    for key in sw:
        if key not in _SWEEP_KEYS:
            raise unknown_choice(f"key in [sweep] of {source}:", key, _SWEEP_KEYS)
    cases = sw.get("cases")
    if isinstance(cases, bool) or not isinstance(cases, int) or cases < 1:
        raise ConfigError(f"{source}: sweep.cases = {cases!r}: must be an integer >= 1")
    seed = sw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{source}: sweep.seed = {seed!r}: must be an integer >= 0")
    scen = sw.get("scenario", "paper")
    if not isinstance(scen, str):
        raise ConfigError(f"{source}: sweep.scenario = {scen!r}: must be a scenario name or a path")
    if scen not in SCENARIOS and base_dir is not None and not Path(scen).is_absolute():
        scen = str(base_dir / scen)
    scenario = load_scenario(scen)
    for sec, values in data.get("override", {}).items():
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: [override.{sec}] must be a table of scenario keys")
        scenario = scenario.with_values(sec, **values)
    setup = scenario.build()
    cols = sw.get("columns", list(setup.controllers))
    if not isinstance(cols, list) or not cols:
        raise ConfigError(f"{source}: sweep.columns = {cols!r}: must be a non-empty list")
    for c in cols:
        if c not in setup.controllers:
            raise unknown_choice(f"column in sweep.columns of {source}:", c, setup.controllers)
    vary = {name: _check_vary(source, name, v) for name, v in data.get("vary", {}).items()}
    spec = SweepSpec(
        name=str(sw.get("name", Path(source).stem)),
        scenario=scenario,
        cases=cases,
        seed=seed,
        columns=tuple(cols),
        vary=vary,
        text=text,
        source=source,
        sha256=hashlib.sha256((text + scenario.sha256).encode()).hexdigest(),
        setup=setup,
    )
    g = math.prod(len(vals) for _, vals in spec.grid)
    if cases % g:
        raise ConfigError(f"{source}: sweep.cases = {cases}: must be a multiple of the grid's {g} points")
    return spec


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file."""
    p = Path(path)
    return parse_sweep(read_text(p), str(p), p.parent)


def case_values(spec: SweepSpec, case_id: int) -> dict[str, float]:
    """The parameter values of case ``case_id`` (factors or absolute, as the file says) and its noise seed."""
    if not 0 <= case_id < spec.cases:
        raise ConfigError(f"case {case_id}: the sweep has cases 0 to {spec.cases - 1}")
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, case_id]))
    out: dict[str, float] = {}
    grid = spec.grid
    if grid:
        idx = np.unravel_index(case_id % math.prod(len(v) for _, v in grid), [len(v) for _, v in grid])
        for (name, vals), i in zip(grid, idx):
            out[name] = float(vals[int(i)])
    for name in sorted(spec.vary):
        v = spec.vary[name]
        d = v["distribution"]
        if d == "uniform":
            out[name] = float(rng.uniform(v["low"], v["high"]))
        elif d == "log-uniform":
            out[name] = float(np.exp(rng.uniform(math.log(v["low"]), math.log(v["high"]))))
        elif d == "normal":
            out[name] = float(max(0.0, rng.normal(v["mean"], v["std"])))  # physical values are >= 0
    out["noise_seed"] = int(rng.integers(2**31 - 1))
    return out


def apply_values(spec: SweepSpec, values: dict[str, float]) -> StudySetup:
    """The sweep's setup with a case's values applied to the truth plant, drives, disturbance and
    noise seed."""
    setup = spec.setup

    def val(name: str, nominal: float) -> float:
        x = values[name]
        return x * nominal if spec.vary[name]["relative"] else x

    arm = setup.plant.arm
    if "payload_mass" in values or "payload_inertia" in values:
        pay = arm.payload
        arm = replace(
            arm,
            payload=replace(
                pay,
                mass=val("payload_mass", pay.mass) if "payload_mass" in values else pay.mass,
                inertia=val("payload_inertia", pay.inertia) if "payload_inertia" in values else pay.inertia,
            ),
        )
    if "stiffness" in values or "damping" in values:
        links = []
        for ln in arm.links:
            if "stiffness" in values:
                if ln.flexural_rigidity is not None:
                    ln = replace(ln, flexural_rigidity=val("stiffness", ln.flexural_rigidity))
                else:
                    assert ln.youngs_modulus is not None  # EI is given one way or the other
                    ln = replace(ln, youngs_modulus=ln.youngs_modulus * val("stiffness", ln.EI) / ln.EI)
            if "damping" in values:
                ln = replace(ln, damping_ratio=val("damping", ln.damping_ratio))
            links.append(ln)
        arm = replace(arm, links=tuple(links))
    plant = setup.plant if arm is setup.plant.arm else ArmModel(arm)
    drives = tuple(
        replace(
            dr,
            viscous_friction=val("viscous_friction", dr.viscous_friction)
            if "viscous_friction" in values
            else dr.viscous_friction,
            coulomb_friction=val("coulomb_friction", dr.coulomb_friction)
            if "coulomb_friction" in values
            else dr.coulomb_friction,
        )
        for dr in setup.drives
    )
    dist = setup.disturbance
    if "disturbance" in values:
        dist = [Sinusoid(val("disturbance", s.amplitude), s.frequency_hz, s.phase, s.offset) for s in dist]
    return replace(setup, plant=plant, drives=drives, disturbance=dist, seed=int(values["noise_seed"]))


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

        from . import __version__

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
    from .simulate import simulate
    from .study import _signals, metrics

    values = case_values(spec, case_id)
    rows = []
    try:
        setup = apply_values(spec, values)
    except Exception as exc:  # a drawn value the model refuses: every column of the case fails alike
        return _error_rows(spec, case_id, f"{type(exc).__name__}: {exc}")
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
            m = metrics(setup, res, _signals(setup, res), setup.observers.get(c))
            rows.append(_row(case_id, c, "ok", "", time.perf_counter() - t0, values, m))
        except Exception as exc:
            err = f"{type(exc).__name__}: {exc} ({traceback.extract_tb(exc.__traceback__)[-1].name})"
            rows.append(_row(case_id, c, "error", err, time.perf_counter() - t0, values, {}))
    return rows


def _error_rows(spec: SweepSpec, case_id: int, error: str) -> list[dict[str, Any]]:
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


class ResultsStore:
    """The SQLite file of a sweep: its file and hash in ``meta``, one row per (case, column) in ``results``.

    Each case's rows are written in one transaction (all its columns or
    none), keyed on (case_id, column): nothing is ever duplicated, a case is
    stored whole or not at all, and a case re-run after an error replaces
    its error rows.
    """

    def __init__(self, path: str | Path, spec: SweepSpec | None = None) -> None:
        self.path = Path(path)
        if spec is None and not self.path.exists():
            raise ConfigError(f"{self.path}: no such results file")
        try:
            self.db = sqlite3.connect(self.path, timeout=30)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            self.db.execute(
                "CREATE TABLE IF NOT EXISTS results (case_id INTEGER NOT NULL, column TEXT NOT NULL, "
                "status TEXT NOT NULL, error TEXT, duration_s REAL, params TEXT, metrics TEXT, "
                "hub_rmse_max_deg REAL, PRIMARY KEY (case_id, column))"
            )
            self.db.commit()
        except sqlite3.Error as exc:
            raise ConfigError(f"{self.path}: not a usable SQLite results file ({exc})") from None
        self.meta = dict(self.db.execute("SELECT key, value FROM meta").fetchall())
        if spec is not None:
            if self.meta and self.meta.get("sha256") != spec.sha256:
                raise ConfigError(
                    f"{self.path} holds sweep {self.meta.get('name')!r} made from a different sweep file "
                    f"({self.meta.get('source')}); give a new --out file, or restore that sweep file"
                )
            if not self.meta:
                self.meta = {
                    "name": spec.name,
                    "source": spec.source,
                    "sha256": spec.sha256,
                    "sweep_text": spec.text,
                    "scenario_sha256": spec.scenario.sha256,
                    "cases": str(spec.cases),
                    "columns": json.dumps(list(spec.columns)),
                    "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                }
                with self.db:
                    self.db.executemany("INSERT INTO meta VALUES (?, ?)", list(self.meta.items()))

    def done_cases(self, columns: Sequence[str]) -> set[int]:
        """Case ids with a row for every one of ``columns`` and no ``error`` row (those are re-run).

        A diverged column is a result and counts as done; an error (an exception, a
        worker killed again and again) may be the machine's fault and is tried again.
        """
        q = (
            "SELECT case_id FROM results GROUP BY case_id "
            "HAVING COUNT(DISTINCT column) >= ? AND SUM(status = 'error') = 0"
        )
        return {int(r[0]) for r in self.db.execute(q, (len(columns),))}

    def write_case(self, rows: Iterable[dict[str, Any]]) -> None:
        keys = ["case_id", "column", "status", "error", "duration_s", "params", "metrics", "hub_rmse_max_deg"]
        with self.db:  # one transaction per case
            self.db.executemany(
                f"INSERT OR REPLACE INTO results ({', '.join(keys)}) VALUES ({', '.join('?' * len(keys))})",
                [tuple(r[k] for k in keys) for r in rows],
            )

    def rows(self) -> list[dict[str, Any]]:
        cur = self.db.execute("SELECT * FROM results ORDER BY case_id, column")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r)) for r in cur.fetchall()]

    def close(self) -> None:
        self.db.close()


def _progress(total: int, initial: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total, initial=initial, unit="case", disable=not enabled, smoothing=0.1, dynamic_ncols=True
    )


def check_execution(scheduler: str | None, workers: int | None) -> None:
    """Refuse, in one line, ``workers`` below 1 or given with a ``scheduler``."""
    if scheduler and workers is not None:
        raise ConfigError(
            f"--workers {workers} with --scheduler: the cluster's own workers run the cases; "
            "--workers is for local processes"
        )
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers {workers}: must be >= 1")


def run_sweep(
    spec: SweepSpec,
    store: ResultsStore,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    on_case: Callable[[int], None] | None = None,
) -> dict[str, int]:
    """Run every case not yet in ``store``; returns counts (``cases``, ``skipped``, ``ran``).

    Without ``scheduler``: on ``workers`` local processes (default: the
    number of cores). With ``scheduler = "tcp://host:port"``: on that
    ``dask.distributed`` cluster. Its workers must run this flexarm's code
    (:func:`code_fingerprint`; else :class:`ConfigError`); a
    cluster on Dask's default settings gets a :class:`PerformanceWarning`
    (see :func:`dask_worker_config`).
    """
    check_execution(scheduler, workers)
    done = store.done_cases(spec.columns)
    todo = [c for c in range(spec.cases) if c not in done]
    bar = _progress(spec.cases, len(done), progress)
    base_dir = str(Path(spec.source).parent) if spec.source else None
    args = (spec.text, spec.source, base_dir)
    sha = spec.scenario.sha256
    ran = 0

    def finished(rows: list[dict[str, Any]]) -> None:
        nonlocal ran
        store.write_case(rows)
        ran += 1
        bar.update(1)
        if on_case:
            on_case(rows[0]["case_id"])

    try:
        if not todo:
            pass  # a finished sweep: nothing to submit, no cluster needed
        elif scheduler:
            _run_dask(scheduler, args, sha, todo, finished, spec)
        else:
            _run_local(workers, args, sha, todo, finished, store, spec)
    finally:
        bar.close()
    return {"cases": spec.cases, "skipped": len(done), "ran": ran}


def _run_local(
    workers: int | None,
    args: tuple[str, str, str | None],
    sha: str,
    todo: list[int],
    finished: Callable[[list[dict[str, Any]]], None],
    store: ResultsStore,
    spec: SweepSpec,
) -> None:
    import os
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool
    from multiprocessing import get_context

    n = workers or os.cpu_count() or 1
    remaining = list(todo)
    restarts = 0
    while remaining:
        ex = ProcessPoolExecutor(n, mp_context=get_context("spawn"), initializer=_worker_init)
        try:
            futs = {ex.submit(run_case, *args, c, sha): c for c in remaining}
            for f in as_completed(futs):
                finished(f.result())
            remaining = []
            ex.shutdown()
        except KeyboardInterrupt:  # what finished is stored; drop the rest at once
            ex.shutdown(wait=False, cancel_futures=True)
            raise
        except BrokenProcessPool:
            ex.shutdown(wait=False, cancel_futures=True)
            # a worker process died (killed, out of memory): what finished is stored;
            # start new workers for the cases not yet stored
            stored = store.done_cases(spec.columns)  # one query, not one per case
            left = [c for c in remaining if c not in stored]
            if len(left) == len(remaining):
                restarts += 1
            else:
                restarts = 0
            if restarts >= 3:
                raise SimulationError(
                    f"worker processes died 3 times in a row with no case finishing; {len(left)} cases "
                    "are not stored; run the same command again to resume"
                ) from None
            remaining = left


def _worker_init() -> None:
    """Worker initializer: Ctrl-C is the parent's to handle (it stores what finished and stops),
    and a worker whose parent died (killed with SIGKILL, so that nothing could stop its pool)
    exits instead of lingering as an orphan."""
    import os
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="flexarm-parent-watch").start()


def dask_worker_config() -> dict[str, Any]:
    """Dask settings for a cluster that runs sweeps, as dotted keys for ``dask.config.set``.

    Read from :data:`DASK_WORKER_CONFIG_FILE`. They make Dask's own
    bookkeeping lighter (no glibc malloc threshold in the workers, no
    statistical profiler, slower memory and system monitors); the results
    are the same with or without them. Set them before the cluster starts::

        with dask.config.set(dask_worker_config()):
            cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1)

    Needs PyYAML, which ``flexarm[cluster]`` brings with Dask.
    """
    try:
        import yaml
    except ImportError:
        raise ConfigError("dask_worker_config needs PyYAML: pip install 'flexarm[cluster]'") from None

    # dotted keys: dask.config.set({"distributed": {...}}) would replace the whole subtree
    def flat(prefix: str, d: dict[str, Any]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(flat(f"{prefix}{k}.", v) if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    return flat("", yaml.safe_load(DASK_WORKER_CONFIG_FILE.read_text(encoding="utf-8")))


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """The first 16 hex digits of a SHA-256 over this flexarm's installed source and data files.

    Equal fingerprints mean the same code and packaged data, whatever the
    version string says (two editable installs at different commits share
    one). A sweep's Dask workers must match the client's.
    """
    root = Path(__file__).parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and "__pycache__" not in p.relative_to(root).parts:
            h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _worker_facts() -> dict[str, Any]:
    """What :func:`_check_workers` needs from a Dask worker (run there by ``client.run``)."""
    import os

    import dask

    from . import __version__

    return {
        "flexarm": __version__,
        "code": code_fingerprint(),
        "malloc_trim_threshold": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
        "profiler": bool(dask.config.get("distributed.worker.profile.enabled", True)),
    }


def _check_workers(client: Any, scheduler: str) -> None:
    """Refuse the workers that have joined if they lack flexarm or run other flexarm code; warn
    on Dask's slow defaults.

    Best effort, before anything is submitted: workers that join later (an
    adaptive cluster, a batch queue) are checked by each case itself
    (``run_case(flexarm_code=...)``).
    """
    from . import __version__

    facts = client.run(_worker_facts, on_error="return")
    seen = {}
    for address, f in facts.items():
        if isinstance(f, BaseException):
            # _worker_facts goes by reference to flexarm.sweep: a worker without flexarm fails to
            # unpickle it (Dask re-raises that as a bare Exception with its text)
            if isinstance(f, ImportError) or "No module named" in str(f):
                raise ConfigError(
                    f"--scheduler {scheduler}: the worker {address} cannot import flexarm ({f}); "
                    "install this flexarm on every worker"
                )
            continue  # a worker that left or restarted meanwhile
        seen[address] = f
    other = {a: f for a, f in seen.items() if f["code"] != code_fingerprint()}
    if other:
        a, f = next(iter(other.items()))
        raise ConfigError(
            f"--scheduler {scheduler}: {len(other)} of {len(seen)} workers run other flexarm code "
            f"than this client (the worker {a}: version {f['flexarm']}, code {f['code']}; here: "
            f"{__version__}, {code_fingerprint()}); install the same flexarm everywhere, "
            "or results would mix two"
        )
    slow = []
    if any(f["malloc_trim_threshold"] is not None for f in seen.values()):
        slow.append("MALLOC_TRIM_THRESHOLD_ set in the workers")
    if any(f["profiler"] for f in seen.values()):
        slow.append("the worker profiler on")
    if slow:
        import warnings

        warnings.warn(
            f"the cluster runs with {' and '.join(slow)} (Dask's defaults): the same results, but "
            "each case runs slower; `flexarm dask-config` prints the settings that avoid this",
            PerformanceWarning,
            stacklevel=4,  # the caller of run_sweep
        )


def _case_by_value() -> Callable[..., list[dict[str, Any]]]:
    """:func:`run_case` behind a local function, which cloudpickle sends by value.

    A worker without flexarm then fails when the task runs (an error Dask
    reports to the client) rather than when it unpickles the task message,
    which (distributed 2026.11) breaks the worker's link to the scheduler and
    leaves the sweep waiting for ever.
    """

    def case(*args: Any) -> list[dict[str, Any]]:
        from flexarm.sweep import run_case

        return run_case(*args)

    return case


def _run_dask(
    scheduler: str,
    args: tuple[str, str, str | None],
    sha: str,
    todo: list[int],
    finished: Callable[[list[dict[str, Any]]], None],
    spec: SweepSpec,
) -> None:
    try:
        from distributed import Client, as_completed
        from distributed.scheduler import KilledWorker
    except ImportError:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'flexarm[cluster]'") from None
    try:
        client = Client(scheduler, timeout=10)
    except OSError as exc:
        raise ConfigError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    try:
        _check_workers(client, scheduler)
        tag = hashlib.sha256(args[0].encode()).hexdigest()[:12]
        n = len(todo)
        futs = client.map(  # one graph for the scheduler, not one per case
            _case_by_value(),
            [args[0]] * n,
            [args[1]] * n,
            [args[2]] * n,
            todo,
            [sha] * n,
            [code_fingerprint()] * n,
            key=[f"flexarm-case-{tag}-{c}" for c in todo],
            pure=False,
        )
        case_of = {f.key: c for f, c in zip(futs, todo)}
        for f in as_completed(futs):
            try:
                rows = f.result()
            except KilledWorker as exc:  # the case itself kills workers, again and again
                rows = _error_rows(spec, case_of[f.key], f"KilledWorker: {exc}")
            except ConfigError:  # run_case's own refusal (other code or scenario on that worker)
                raise
            except Exception as exc:  # run_case keeps column errors in its rows: this is the worker
                raise ConfigError(
                    f"--scheduler {scheduler}: case {case_of[f.key]} could not run on a worker "
                    f"({type(exc).__name__}: {exc}); is this flexarm installed on every worker?"
                ) from None
            finished(rows)
            f.release()
    finally:
        client.close()


def report(store: ResultsStore, out_dir: str | Path, worst: int = 10) -> dict[str, Any]:
    """Per column: median, 95th percentile and worst hub RMSE per link, failures; plots; worst cases.

    Writes ``summary.csv``, ``summary.md``, ``worst_cases.csv``,
    ``hub_rmse_distribution.png`` and ``rmse_vs_<parameter>.png`` to ``out_dir``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = store.rows()
    if not rows:
        raise ConfigError(f"{store.path}: no results yet")
    columns = json.loads(store.meta.get("columns", "[]")) or sorted({r["column"] for r in rows})
    by_col: dict[str, list[dict[str, Any]]] = {c: [r for r in rows if r["column"] == c] for c in columns}
    ok_rows = [r for r in rows if r["status"] == "ok"]
    n_links = len(json.loads(ok_rows[0]["metrics"])["hub_angle_rmse_deg"]) if ok_rows else 1
    table = []
    for c, rs in by_col.items():
        ok = [json.loads(r["metrics"])["hub_angle_rmse_deg"] for r in rs if r["status"] == "ok"]
        a = np.array(ok) if ok else np.zeros((0, n_links))
        entry: dict[str, Any] = {
            "column": c,
            "cases": len(rs),
            "failures": sum(r["status"] != "ok" for r in rs),
        }
        for j in range(a.shape[1] if a.size else 0):
            entry[f"link {j + 1} median (deg)"] = float(np.median(a[:, j]))
            entry[f"link {j + 1} p95 (deg)"] = float(np.percentile(a[:, j], 95))
            entry[f"link {j + 1} worst (deg)"] = float(a[:, j].max())
        table.append(entry)
    keys = list(dict.fromkeys(k for e in table for k in e))

    write_csv(out / "summary.csv", table, keys)
    md = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    md += [
        "| "
        + " | ".join(f"{e.get(k):.4g}" if isinstance(e.get(k), float) else str(e.get(k, "")) for k in keys)
        + " |"
        for e in table
    ]
    write_text(out / "summary.md", "\n".join(md) + "\n")
    # the worst cases, with the command that re-runs each alone
    src = store.meta.get("source", "SWEEP.toml")
    ranked = sorted(
        (r for r in rows if r["hub_rmse_max_deg"] is not None), key=lambda r: -r["hub_rmse_max_deg"]
    )
    failed = [r for r in rows if r["status"] != "ok"]
    worst_rows = [
        {
            "case_id": r["case_id"],
            "column": r["column"],
            "status": r["status"],
            "hub_rmse_max_deg": r["hub_rmse_max_deg"],
            "error": r["error"],
            "params": r["params"],
            "rerun": f"flexarm sweep {src} --case {r['case_id']}",
        }
        for r in failed + ranked[:worst]
    ]
    write_csv(
        out / "worst_cases.csv",
        worst_rows,
        ["case_id", "column", "status", "hub_rmse_max_deg", "error", "params", "rerun"],
    )
    figs = []
    fig, axes = plt.subplots(1, n_links, figsize=(5.5 * n_links, 4.5), sharey=True, squeeze=False)
    for j, ax in enumerate(axes[0]):
        data = [
            [json.loads(r["metrics"])["hub_angle_rmse_deg"][j] for r in by_col[c] if r["status"] == "ok"]
            for c in columns
        ]
        ax.boxplot([d if d else [np.nan] for d in data], tick_labels=columns, showfliers=True)
        ax.set_title(f"link {j + 1}: hub angle RMSE over {len(rows) // max(1, len(columns))} cases")
        ax.set_ylabel("deg")
        ax.grid(alpha=0.3)
        ax.tick_params(axis="x", rotation=20)
    save_figure(fig, out / "hub_rmse_distribution.png")
    figs.append("hub_rmse_distribution.png")
    params = sorted({k for r in rows for k in json.loads(r["params"]) if k != "noise_seed"})
    for p in params:
        fig, ax = plt.subplots(figsize=(7, 4.2))
        for i, c in enumerate(columns):
            rs = [r for r in by_col[c] if r["status"] == "ok"]
            ax.scatter(
                [json.loads(r["params"])[p] for r in rs],
                [r["hub_rmse_max_deg"] for r in rs],
                s=8,
                alpha=0.6,
                color=f"C{i}",
                label=c,
            )
        ax.set_xlabel(f"{p} (factor of nominal or absolute, as the sweep file says)")
        ax.set_ylabel("hub RMSE, worse link (deg)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        save_figure(fig, out / f"rmse_vs_{p}.png")
        figs.append(f"rmse_vs_{p}.png")
    return {"table": table, "worst": worst_rows, "figures": figs, "markdown": "\n".join(md)}
