"""A sweep on a Dask cluster: the workers' settings, the check of their flexarm code, the cases sent."""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import ConfigError, PerformanceWarning
from .case import error_rows
from .fingerprint import code_fingerprint
from .spec import SweepSpec

#: Dask settings for a cluster that runs sweeps (``flexarm dask-config`` prints the file):
#: what each setting does and why is written in it.
DASK_WORKER_CONFIG_FILE = Path(__file__).parents[1] / "data" / "dask-workers.yaml"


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


def _worker_facts() -> dict[str, Any]:
    """What :func:`_check_workers` needs from a Dask worker (run there by ``client.run``)."""
    import os

    import dask

    from .. import __version__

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
    from .. import __version__

    facts = client.run(_worker_facts, on_error="return")
    seen = {}
    for address, f in facts.items():
        if isinstance(f, BaseException):
            # _worker_facts goes by reference to flexarm.sweep.cluster: a worker without flexarm fails to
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
        from flexarm.sweep.case import run_case

        return run_case(*args)

    return case


def run_dask(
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
                rows = error_rows(spec, case_of[f.key], f"KilledWorker: {exc}")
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
