"""The command line's error boundary: every way a command can end, as one line and an exit status.

:func:`run_command` runs one command and turns whatever ends it into one
line on standard error and the documented exit status:

=====================================  ======  ==============================================
what ended the command                 status  the line
=====================================  ======  ==============================================
it returned                            its own (none)
:class:`~flexarm.errors.ConfigError`   2       ``flexarm CMD: error: MESSAGE`` (bad input)
:class:`~flexarm.errors.SimulationError` 1     ``flexarm CMD: failed: MESSAGE``
``OSError`` ENOSPC, EDQUOT, EFBIG      1       ``flexarm CMD: failed: PATH: disk full (...)``
``OSError`` the user can fix (a path   2       ``flexarm CMD: error: PATH: STRERROR``
that is missing, not allowed, a
directory, read-only, ...)
any other ``OSError``                  1       ``flexarm CMD: failed: PATH: STRERROR``
``MemoryError``                        1       ``flexarm CMD: failed: out of memory; HINT``
Ctrl-C (``KeyboardInterrupt``)         130     ``flexarm CMD: interrupted; ...``
SIGTERM, SIGHUP                        143,    ``flexarm CMD: terminated (SIGTERM); ...``
                                       129
standard output closed by its reader   141     (none: ``flexarm params | head -1``)
(``BrokenPipeError``)
anything else (a bug)                  1       ``flexarm CMD: internal error (TYPE: MESSAGE);
                                               this is a bug: the traceback is in PATH``
=====================================  ======  ==============================================

SIGTERM and SIGHUP are turned into :class:`Terminated`, a
``KeyboardInterrupt``, raised in the main thread, so every ``finally`` and
every output folder's clean-up (:mod:`flexarm._outdir`) runs as it does for
Ctrl-C. A bug's full traceback goes to a log file under
``$XDG_STATE_HOME/flexarm/`` (default ``~/.local/state/flexarm/``), or the
temporary folder where that cannot be written, never to the terminal.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import os
import signal
import sys
import tempfile
import threading
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import FrameType

from .errors import ConfigError, SimulationError

__all__ = [
    "EXIT_BROKEN_PIPE",
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_USAGE",
    "Terminated",
    "crash_log_dir",
    "run_command",
    "terminate_as_interrupt",
]

EXIT_FAILED = 1  # set up right, but the computation (or the machine) failed
EXIT_USAGE = 2  # bad usage or bad input: the user can fix it
EXIT_INTERRUPTED = 128 + signal.SIGINT  # 130, as a shell reports a job ended by Ctrl-C
EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE  # 141, as a shell reports `yes | head -1`'s yes

DEFAULT_MEMORY_HINT = "give the command less to hold (a shorter or coarser run, fewer columns or cases)"

# errno values of an OSError on a named file that the user fixes by giving another path or
# fixing the file's permissions: bad input (2). Any other errno is the machine failing (1).
_USER_ERRNOS = frozenset(
    getattr(errno, name)
    for name in (
        "ENOENT",
        "EACCES",
        "EPERM",
        "EISDIR",
        "ENOTDIR",
        "EROFS",
        "EEXIST",
        "ENOTEMPTY",
        "ENAMETOOLONG",
        "ELOOP",
        "EXDEV",
    )
    if hasattr(errno, name)
)
_DISK_FULL = {
    errno.ENOSPC: "disk full",
    errno.EFBIG: "disk full: file too large for its file system",
    **({errno.EDQUOT: "disk full: quota exceeded"} if hasattr(errno, "EDQUOT") else {}),
}


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived: raised in the main thread so that clean-up runs as for Ctrl-C.

    A ``KeyboardInterrupt`` so that code which already stops cleanly on Ctrl-C
    (closing a Dask cluster, a results file) does the same here.

    Parameters
    ----------
    signum : int
        The signal's number.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum

    @property
    def status(self) -> int:
        """The exit status a shell reports for a process ended by this signal (128 + signum)."""
        return 128 + self.signum


class _Signals:
    received: int | None = None


@contextlib.contextmanager
def terminate_as_interrupt(signums: Sequence[int] = (signal.SIGTERM, signal.SIGHUP)) -> Iterator[_Signals]:
    """Within the block, the signals ``signums`` raise :class:`Terminated` in the main thread.

    Only installed from the main thread (Python runs signal handlers there), and
    only for a signal whose handler is the default one: a signal the parent set
    to be ignored (``nohup`` ignores SIGHUP) stays ignored. A second signal while
    the first one's clean-up runs is ignored, so the clean-up finishes. A process
    forked inside the block (a worker) that gets the signal ends as the signal's
    default action would, without running the parent's clean-up. The earlier
    handlers are restored on leaving.

    Yields
    ------
    state
        ``state.received``: the number of the first signal that arrived, or None.
    """
    state = _Signals()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return
    owner = os.getpid()

    def handler(signum: int, frame: FrameType | None) -> None:
        if os.getpid() != owner:  # a forked child: die as this signal would have it die
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        if state.received is not None:  # the clean-up of the first one is running: let it finish
            return
        state.received = signum
        raise Terminated(signum)

    earlier = {}
    for s in signums:
        if signal.getsignal(s) is signal.SIG_DFL:
            earlier[s] = signal.signal(s, handler)
    try:
        yield state
    finally:
        for s, h in earlier.items():
            signal.signal(s, h)


def crash_log_dir() -> Path:
    """The folder for bug reports' tracebacks: ``$XDG_STATE_HOME/flexarm`` (default ``~/.local/state``)."""
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "flexarm"


def _write_crash_log(prog: str, argv: Sequence[str] | None, exc: BaseException) -> Path | None:
    """The traceback of ``exc`` (with the command line and versions) in a new log file, or None."""
    from . import __version__

    now = datetime.datetime.now(datetime.UTC)
    text = (
        f"{prog} {' '.join(argv or [])}\n"
        f"when: {now.isoformat(timespec='seconds')}\n"
        f"flexarm {__version__}, Python {sys.version.split()[0]} on {sys.platform}\n\n"
        + "".join(traceback.format_exception(exc))
    )
    prefix = f"crash-{now:%Y%m%d-%H%M%S}-"
    for folder, pre in ((crash_log_dir(), prefix), (Path(tempfile.gettempdir()), "flexarm-" + prefix)):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(prefix=pre, suffix=".log", dir=folder)
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            return Path(name)
        except OSError:
            continue
    return None


def _one_line(text: object, limit: int = 300) -> str:
    """``text`` as one line of at most ``limit`` characters."""
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _stdout_reader_gone() -> bool:
    """Whether standard output is a pipe whose reading end was closed (``| head -1`` finished)."""
    try:
        import select

        fd = sys.__stdout__.fileno() if sys.__stdout__ else 1
        p = select.poll()
        p.register(fd, select.POLLOUT)
        return any(ev & select.POLLERR for _, ev in p.poll(0))  # Linux: POLLERR, reader gone
    except (AttributeError, OSError, ValueError):  # no poll (Windows), stdout closed or replaced
        return True  # the Python documentation's recipe: take it to be stdout


def _quiet_stdout() -> None:
    """Point standard output at the null device, so that the exit's flush raises nothing."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.__stdout__.fileno() if sys.__stdout__ else 1)
        os.close(devnull)
    except (OSError, ValueError):
        pass


def _os_error(exc: OSError) -> tuple[int, str]:
    """The status and the line (without the command's prefix) for an OSError."""
    where = ""
    if exc.filename is not None:
        where = f"{os.fsdecode(exc.filename)}: "
        if exc.filename2 is not None:
            where = f"{os.fsdecode(exc.filename)} -> {os.fsdecode(exc.filename2)}: "
    why = exc.strerror or _one_line(exc) or type(exc).__name__
    if exc.errno in _DISK_FULL:
        return EXIT_FAILED, f"failed: {where}{_DISK_FULL[exc.errno]} ({why})"
    if exc.filename is not None and exc.errno in _USER_ERRNOS:
        return EXIT_USAGE, f"error: {where}{why}"
    return EXIT_FAILED, f"failed: {where}{why}"


def _say(line: str) -> None:
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr closed as well: the status alone tells
        pass


def run_command(
    prog: str,
    fn: Callable[[], int],
    *,
    argv: Sequence[str] | None = None,
    memory_hint: str = DEFAULT_MEMORY_HINT,
) -> int:
    """Run ``fn`` and return its exit status, every failure turned into one line on stderr.

    Parameters
    ----------
    prog : str
        The command's name as the user typed it, the prefix of every line
        (``"flexarm simulate"``).
    fn : callable
        The command, returning its exit status (0 on success).
    argv : sequence of str, optional
        The command's arguments, written into a bug's log file.
    memory_hint : str
        What to reduce when the command runs out of memory, said after
        "out of memory; ".

    Returns
    -------
    int
        ``fn``'s status, or the status of what ended it (see the module's table).
    """
    with terminate_as_interrupt() as sig:
        try:
            try:
                status = int(fn())
                sys.stdout.flush()  # a closed pipe shows here, while the boundary can still say so
            except BrokenPipeError:
                if _stdout_reader_gone():
                    _quiet_stdout()
                    return EXIT_BROKEN_PIPE
                raise
            if sig.received is not None and status == EXIT_INTERRUPTED:
                # the command caught the Terminated as a KeyboardInterrupt and said so itself
                return 128 + sig.received
            return status
        except Terminated as exc:
            _say(f"{prog}: terminated ({signal.Signals(exc.signum).name}); nothing half-written was left")
            return exc.status
        except KeyboardInterrupt:
            _say(f"{prog}: interrupted; nothing half-written was left")
            return EXIT_INTERRUPTED
        except ConfigError as exc:
            _say(f"{prog}: error: {_one_line(exc)}")
            return EXIT_USAGE
        except SimulationError as exc:  # set up right, but the computation failed (a divergence, ...)
            _say(f"{prog}: failed: {_one_line(exc)}")
            return EXIT_FAILED
        except MemoryError:
            _say(f"{prog}: failed: out of memory; {memory_hint}")
            return EXIT_FAILED
        except OSError as exc:
            status, line = _os_error(exc)
            _say(f"{prog}: {line}")
            return status
        except Exception as exc:
            log = _write_crash_log(prog, argv, exc)
            where = f"the traceback is in {log}" if log else "its traceback could not be saved"
            what = f"{type(exc).__name__}: {_one_line(exc, 200)}"
            _say(f"{prog}: internal error ({what}); this is a bug: {where}")
            return EXIT_FAILED
