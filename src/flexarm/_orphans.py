"""Worker processes that die with their parent (a pool's workers must not outlive a killed command)."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time


def die_with_parent(parent: int) -> None:
    """Make this worker process exit when process ``parent`` (its pool's, passed in) is gone.

    ``parent`` is passed in rather than read here: a worker still starting when its parent is killed
    would otherwise read its new parent (init or a subreaper) and wait on it for ever, blocked on a
    call queue whose other end it holds itself. On Linux the kernel then kills the worker with its
    parent (``PR_SET_PDEATHSIG``: no GIL needed, where a compiled case or a numba compile holds it for
    seconds); everywhere a daemon thread also polls the parent's id once a second.
    """
    if os.getppid() != parent:  # the parent died before this worker got here
        os._exit(1)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
            if os.getppid() != parent:
                os._exit(1)
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="flexarm-parent-watch").start()
