"""A sweep on local worker processes (a process pool restarted when a worker dies)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from ..errors import SimulationError
from .case import run_case
from .spec import SweepSpec
from .store import ResultsStore


def run_local(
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
