"""Process helpers for the tests that start ``flexarm`` commands and interrupt or kill them (Linux).

A sweep of the tests' size finishes in about a second on 2 cores, so a test that waits for a few
cases to be stored and then sends Ctrl-C races the rest of the sweep: once in CI every case was
stored before the interrupt arrived. :func:`pause_workers` holds the pool's workers (SIGSTOP) the
moment the test has seen what it waited for, so the sweep is still under way when the test acts;
:func:`resume_when_terminated` lets them go on only once the sweep is stopping them.
"""

from __future__ import annotations

import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path


def default_sigint() -> None:
    """``preexec_fn`` for a child that must see Ctrl-C: SIGINT back to its default.

    A shell that starts the suite as a background job without job control ignores SIGINT in it,
    the child inherits that, and Python then installs no KeyboardInterrupt handler (found running
    the README's test command from such a job: the interrupted commands finished with 0).
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _stat(pid: int) -> list[str]:
    """The fields of /proc/PID/stat after the command name (state first, then the parent pid)."""
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def children(pid: int, workers_only: bool = True) -> list[int]:
    """The child processes of ``pid``: only its pool's spawned workers unless ``workers_only`` is
    False (then multiprocessing's resource tracker too)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int(_stat(int(d.name))[1])
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid and (not workers_only or "spawn_main" in cmd):
            out.append(int(d.name))
    return out


def alive(pid: int) -> bool:
    """Whether process ``pid`` is still running (not gone, not a zombie)."""
    try:
        return _stat(pid)[0] != "Z"
    except (OSError, IndexError):
        return False


def alive_after(pids: list[int], timeout: float) -> list[int]:
    """Which of ``pids`` are still running after waiting up to ``timeout`` s for them to end."""
    deadline = time.monotonic() + timeout
    while True:
        left = [p for p in pids if alive(p)]
        if not left or time.monotonic() >= deadline:
            return left
        time.sleep(0.1)


def pause_workers(pid: int) -> list[int]:
    """SIGSTOP to the pool workers of process ``pid``; returns them (none found: an empty list)."""
    workers = children(pid)
    for w in workers:
        os.kill(w, signal.SIGSTOP)
    return workers


def resume(pids: list[int]) -> None:
    """SIGCONT to those of ``pids`` still there."""
    for p in pids:
        try:
            os.kill(p, signal.SIGCONT)
        except ProcessLookupError:
            pass


def _sigterm_pending(pid: int) -> bool:
    """Whether a SIGTERM waits on process ``pid`` (its shared pending mask; gone counts as yes)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return True
    found = re.search(r"^ShdPnd:\s*([0-9a-f]+)", status, re.M)
    return found is None or bool(int(found.group(1), 16) & (1 << (signal.SIGTERM - 1)))


def resume_when_terminated(pids: list[int], timeout: float = 60.0) -> None:
    """Once each paused process of ``pids`` has a SIGTERM waiting (the sweep, interrupted, is
    terminating its pool), SIGCONT them: they die at once, and nothing they could have finished
    in the meantime reaches the results. After ``timeout`` s they are resumed anyway."""
    deadline = time.monotonic() + timeout
    while not all(_sigterm_pending(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.01)
    resume(pids)


def sweep_cli(sweep: Path, db: Path, *extra: str, session: bool = False) -> subprocess.Popen:
    """``flexarm sweep SWEEP --out DB --quiet EXTRA`` in a child process that sees Ctrl-C
    (:func:`default_sigint`); ``session``: in a process group of its own, as a terminal's job (a
    Ctrl-C there reaches every process of the group)."""
    return subprocess.Popen(
        [sys.executable, "-m", "flexarm.cli", "sweep", str(sweep), "--out", str(db), "--quiet", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
        start_new_session=session,
    )


def stored_cases(db: Path) -> int:
    """How many distinct cases a sweep's results file holds (0 while it does not exist yet, or is
    being created)."""
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(f"{db.absolute().as_uri()}?mode=ro", uri=True, timeout=5) as con:
            return con.execute("SELECT COUNT(DISTINCT case_id) FROM results").fetchone()[0]
    except sqlite3.OperationalError:  # created this moment, or a write under way
        return 0


def wait_for_cases(db: Path, n: int, proc: subprocess.Popen, timeout: float = 300) -> None:
    """Until ``n`` cases of the sweep ``proc`` is running are stored in ``db`` (polled every 5 ms,
    so a test acts within a few ms of it); fails if ``proc`` ends first or after ``timeout`` s."""
    t0 = time.monotonic()
    while stored_cases(db) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout
        time.sleep(0.005)


def reap(started: list[subprocess.Popen]) -> None:
    """Kill those of ``started`` still running and reap them all; a process whose pipes orphaned
    pool workers still hold is waited for without reading them."""
    for p in started:
        if p.poll() is None:
            p.kill()
        try:
            p.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            for f in (p.stdout, p.stderr):
                if f is not None:
                    f.close()
            p.wait()
