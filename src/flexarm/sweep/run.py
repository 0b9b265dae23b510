"""A sweep run: every case not yet stored, on local processes or a Dask cluster."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .cluster import run_dask
from .local import run_local
from .spec import SweepSpec
from .store import ResultsStore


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
            run_dask(scheduler, args, sha, todo, finished, spec)
        else:
            run_local(workers, args, sha, todo, finished, store, spec)
    finally:
        bar.close()
    return {"cases": spec.cases, "skipped": len(done), "ran": ran}
