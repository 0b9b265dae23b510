"""A sweep on local worker processes (a process pool restarted when a worker dies)."""

from __future__ import annotations

import collections
import contextlib
import signal
from collections.abc import Callable, Iterator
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
    """Run the cases ``todo`` on ``workers`` local processes, passing each case's rows to ``finished``.

    Cases go to the pool a few at a time, each first claimed in ``store``:
    a case another process has stored or claimed meanwhile (a second
    ``flexarm sweep`` on the same file) is skipped, or run last if it is
    still not stored then. A worker that dies (killed, out of memory) gets
    the pool restarted for the cases not stored; three deaths in a row with
    no case finishing raise :class:`SimulationError`. On any other exit
    (Ctrl-C, an error) the workers are terminated at once: the cases they
    were running are not stored, and no process is left behind.
    """
    import os
    from concurrent.futures.process import BrokenProcessPool

    n = workers or os.cpu_count() or 1
    remaining = list(todo)
    restarts = 0
    while remaining:
        with _no_sigint():
            ex = _pool(n)
        try:
            _run_pool(ex, 2 * n, args, sha, remaining, finished, store, spec)
            remaining = []
            ex.shutdown()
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
        except BaseException:  # Ctrl-C, SIGTERM (as the CLI raises it), an error: stop now
            _stop(ex)
            raise


@contextlib.contextmanager
def _no_sigint() -> Iterator[None]:
    """SIGINT held back (delivered when the block ends) while worker processes start.

    A started process inherits the mask, so a Ctrl-C at the terminal, which
    reaches every process of the group, never interrupts a worker before
    :func:`_worker_init` makes it ignore SIGINT: it is the parent's to handle.
    """
    if not hasattr(signal, "pthread_sigmask"):  # not POSIX
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _stop(ex: Any) -> None:
    """Terminate the pool's workers now and wait for its manager thread (a few seconds at most).

    ``shutdown(cancel_futures=True)`` alone would wait for the running
    cases, and a second Ctrl-C would then interrupt Python's own exit.
    """
    processes = list((ex._processes or {}).values())
    manager = ex._executor_manager_thread
    ex.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        p.terminate()
    for p in processes:
        p.join(5.0)
        if p.is_alive():
            p.kill()
            p.join(5.0)
    if manager is not None:
        manager.join(10.0)  # it sees its workers gone, marks the pool broken and ends


def _pool(n: int) -> Any:
    import os
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    return ProcessPoolExecutor(
        n, mp_context=get_context("spawn"), initializer=_worker_init, initargs=(os.getpid(),)
    )


def _run_pool(
    ex: Any,
    window: int,
    args: tuple[str, str, str | None],
    sha: str,
    cases: list[int],
    finished: Callable[[list[dict[str, Any]]], None],
    store: ResultsStore,
    spec: SweepSpec,
) -> None:
    """Every case of ``cases`` not stored meanwhile, at most ``window`` in the pool at once."""
    from concurrent.futures import FIRST_COMPLETED, wait

    queue = collections.deque(cases)
    others: collections.deque[int] = collections.deque()  # claimed by another process: run last
    running: dict[Any, int] = {}
    tail = False  # our own claims all run: now the others' cases not stored yet
    while queue or others or running:
        while len(running) < window and (queue or others):
            if queue:
                c = queue.popleft()
                if store.is_done(c, spec.columns):
                    continue
                if not store.claim(c):
                    others.append(c)
                    continue
            elif running and not tail:
                break  # the other process is likely running them right now: wait for ours first
            else:
                tail = True
                c = others.popleft()
                if store.is_done(c, spec.columns):
                    continue
            with _no_sigint():  # a submit may start a worker process
                running[ex.submit(run_case, *args, c, sha)] = c
        if not running:
            continue
        done, _ = wait(running, return_when=FIRST_COMPLETED)
        for f in done:
            del running[f]
            finished(f.result())


def _worker_init(parent: int) -> None:
    """Worker initializer: Ctrl-C is the parent's to handle (it stores what finished and stops),
    and a worker whose parent ``parent`` (the pool's pid) died, killed with SIGKILL so that nothing
    could stop its pool, exits instead of lingering as an orphan (:func:`flexarm._orphans.die_with_parent`).
    """
    from .._orphans import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked by _no_sigint
    die_with_parent(parent)
