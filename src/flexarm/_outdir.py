"""A command's output folder, replaced as a whole: the earlier run's folder or the new one, never a mix.

:func:`output_dir` gives a command a fresh staging folder to write into and,
when the command succeeds, puts it in place of ``--out``; when the command
fails or is interrupted the staging folder is removed and ``--out`` stays as it
was. Each folder flexarm writes holds a manifest, ``.flexarm-manifest.json``,
naming the files of the run that owns the folder (and the command, the
flexarm version, the time). The manifest is what makes replacing safe:

* ``--out`` absent, empty, or holding only what its manifest lists (a folder an
  earlier run wrote): the staging folder is made beside it
  (``.NAME.tmp-XXXXXXXX``) and swapped in: the old folder is renamed aside, the
  new one renamed into place, the old one removed. Files of a column that has
  since diverged cannot survive beside a ``metrics.json`` that lists it as
  failed.
* ``--out`` holding files flexarm did not write (a folder the user keeps other
  things in, ``--out .``) and no manifest: refused at the start, in one line,
  before any work; flexarm never deletes or overwrites a file it did not write.
* ``--out`` with a manifest and files it does not list (the user added one to a
  results folder), or a folder that cannot be renamed (the working directory,
  a mount point, a parent that is not writable): the files the old manifest
  lists are replaced, one rename each, the others left alone (a reader may see
  a mix for the moment the renames take; the interruption of that moment is
  held off, see below).

Why a swap and not only a manifest: a rename of a whole folder is the one step
after which a reader sees either run, never parts of two. Why a manifest as
well: a folder that has other files in it must not be renamed away with them.

Two runs into one ``--out`` at once each put a whole folder in place, the
last one to finish wins: the step that puts a folder in place holds an
exclusive ``flock`` on the parent folder (where the platform has one) and
looks at ``--out`` afresh under it. SIGINT, SIGTERM and SIGHUP are held off
during that step, so an interrupt lands before it (the old folder stays) or
after it (the new folder is whole). A process killed outright (SIGKILL, power
loss) may leave its ``.NAME.tmp-XXXXXXXX`` folder beside ``--out``; ``--out``
itself is still whole, and the next run into it removes such a folder once its
process (named in the folder, with its host) no longer runs.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import json
import os
import secrets
import shutil
import signal
import socket
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .errors import ConfigError

__all__ = ["MANIFEST", "output_dir"]

MANIFEST = ".flexarm-manifest.json"
_STAGING_INSIDE = ".flexarm.tmp-"  # a staging folder made inside --out (when it cannot be beside)
_OWNER = ".flexarm-staging-owner"  # in a staging folder: the host and process writing it
_DISK_FULL = {errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", errno.ENOSPC)}


def _read_manifest(folder: Path) -> list[str] | None:
    """The entries the manifest in ``folder`` lists, or None without a readable manifest."""
    try:
        doc = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        files = doc["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    # plain names in the folder only: a manifest is a file anyone can edit, and its names are removed
    if not (isinstance(files, list) and all(isinstance(f, str) and _plain(f) for f in files)):
        return None
    return files


def _plain(name: str) -> bool:
    return name not in ("", ".", "..", MANIFEST) and not any(c in name for c in ("/", os.sep, "\0"))


def _entries(folder: Path) -> list[str]:
    """The names in ``folder``, without the manifest and flexarm's own staging folders and files."""
    return sorted(
        e.name
        for e in os.scandir(folder)
        if e.name not in (MANIFEST, _OWNER) and not e.name.startswith(_STAGING_INSIDE)
    )


def _claim(staging: Path) -> None:
    """Mark ``staging`` as this process's, so that a later run can tell it was left by a dead one."""
    (staging / _OWNER).write_text(json.dumps({"host": socket.gethostname(), "pid": os.getpid()}))


def _abandoned(staging: Path) -> bool:
    """Whether ``staging`` was left by a process of this host that no longer runs (killed outright)."""
    try:
        doc = json.loads((staging / _OWNER).read_text())
        host, pid = doc["host"], int(doc["pid"])
    except (OSError, ValueError, KeyError, TypeError):
        return False  # not flexarm's, or being made right now: leave it
    if host != socket.gethostname():
        return False  # another machine's (a shared file system): it may be running
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # alive, another user's
        return False
    return False  # alive (or a new process with a reused pid: the safe side)


def _remove_abandoned(final: Path) -> None:
    """Remove staging folders beside and inside ``final`` that dead flexarm runs left behind."""
    for place, prefix in ((final.parent, f".{final.name}.tmp-"), (final, _STAGING_INSIDE)):
        try:
            found = [Path(e.path) for e in os.scandir(place) if e.name.startswith(prefix) and e.is_dir()]
        except OSError:
            continue
        for staging in found:
            if _abandoned(staging):
                _remove(staging)


def _inspect(folder: Path) -> tuple[str, list[str], list[str]]:
    """What ``folder`` holds: (kind, the entries its manifest lists, the entries it lists not).

    ``kind`` is ``"absent"``, ``"empty"``, ``"owned"`` (only what the manifest
    lists), ``"shared"`` (a manifest, and other entries too) or ``"foreign"``
    (entries and no manifest).
    """
    if not folder.exists():
        return "absent", [], []
    names = _entries(folder)
    listed = _read_manifest(folder)
    if listed is None:
        return ("foreign" if names else "empty"), [], names
    others = [n for n in names if n not in set(listed)]
    return ("shared" if others else "owned"), listed, others


def _remove(path: Path) -> None:
    """Remove a file or a folder tree; what is already gone is no error."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


@contextlib.contextmanager
def _exclusive(folder: Path) -> Iterator[bool]:
    """An exclusive ``flock`` on ``folder`` for the block, where the platform and file system have
    one; yields whether the lock is held."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield False
        return
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # a parent we may not read: go on unlocked rather than lose the run
        yield False
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            locked = True
        except OSError:  # no locks on this file system (some NFS): likewise
            locked = False
        yield locked
    finally:
        os.close(fd)  # closing releases the lock


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP held off for the block; one that arrived is delivered after it."""
    held = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - not POSIX
        yield
        return
    before = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _in_use_as_cwd(folder: Path) -> bool:
    """Whether ``folder`` is the working directory or one of its parents (renaming it would strand us)."""
    cwd = Path.cwd().resolve()
    return folder == cwd or folder in cwd.parents


def _manifest(files: list[str], command: str | None, run: str) -> str:
    from . import __version__

    return json.dumps(
        {
            "written_by": f"flexarm {__version__}",
            "command": command,
            "run": run,
            "finished_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "files": files,
            "note": "flexarm replaces this folder as a whole on the next run into it; "
            "files not listed here are left alone",
        },
        indent=2,
    )


def _commit(staging: Path, final: Path, beside: bool, command: str | None, run: str, shown: str) -> None:
    """Put the staging folder's entries in place of ``final``'s (see the module's description)."""
    new = _entries(staging)
    with _exclusive(final.parent) as locked, _signals_held():
        if locked:  # every swap finishes under the lock, so an old folder set aside is a dead run's
            for e in os.scandir(final.parent):
                if e.name.startswith(f".{final.name}.old-") and e.is_dir():
                    _remove(Path(e.path))
        kind, listed, others = _inspect(final)  # afresh: another run may have finished meanwhile
        if beside and kind in ("absent", "empty", "owned"):
            (staging / MANIFEST).write_text(_manifest(new, command, run), encoding="utf-8")
            (staging / _OWNER).unlink()
            if kind == "absent":
                os.rename(staging, final)
                return
            os.chmod(staging, stat.S_IMODE(os.stat(final).st_mode))  # a group folder stays one
            aside = final.with_name(f".{final.name}.old-{secrets.token_hex(4)}")
            os.rename(final, aside)
            try:
                os.rename(staging, final)
            except BaseException:
                os.rename(aside, final)
                raise
            _remove(aside)
            return
        # replace only what the old manifest lists; never touch another file
        clash = [n for n in new if n in others]
        if clash:
            raise ConfigError(
                f"--out {shown}: would overwrite {', '.join(clash[:3])}, which flexarm did not write; "
                "give a new or empty folder"
            )
        final.mkdir(parents=True, exist_ok=True)
        # first a manifest that covers both runs, so that a crash half-way leaves nothing unowned
        union = sorted(set(listed) | set(new))
        tmp_manifest = staging / (MANIFEST + ".part")
        tmp_manifest.write_text(_manifest(union, command, run), encoding="utf-8")
        os.replace(tmp_manifest, final / MANIFEST)
        for n in listed:
            if n not in new:
                _remove(final / n)
        for n in new:
            target = final / n
            if (staging / n).is_dir() and target.is_dir():
                _remove(target)
            os.replace(staging / n, target)
        (staging / MANIFEST).write_text(_manifest(new, command, run), encoding="utf-8")
        os.replace(staging / MANIFEST, final / MANIFEST)
        _remove(staging)


@contextlib.contextmanager
def output_dir(
    out: str | os.PathLike[str], *, command: str | None = None, flag: str = "--out"
) -> Iterator[Path]:
    """A staging folder to write a run's outputs into, put in place of ``out`` when the block succeeds.

    Parameters
    ----------
    out : path
        The output folder the user gave (created with its parents if needed).
    command : str, optional
        The command, recorded in the folder's manifest (``"flexarm simulate a.toml"``).
    flag : str
        The option that named ``out``, for the one-line errors.

    Yields
    ------
    pathlib.Path
        The staging folder, empty; write every output file into it.

    Raises
    ------
    ConfigError
        Before the block runs: ``out`` holds files flexarm did not write (and no
        manifest), or cannot be written. The earlier folder is untouched.

    Notes
    -----
    On any exception in the block (an error, a full disk, Ctrl-C, SIGTERM as
    :class:`flexarm._boundary.Terminated`) the staging folder is removed, ``out``
    is left as it was and the exception goes on; an ``OSError`` without a file
    name and a full disk's errno (a write to an open file) gets ``out`` as its
    file name, so that the one-line message can say where the disk was full.
    """
    shown = os.fspath(out)
    final = Path(os.path.realpath(out))  # a symlinked --out: its target is replaced, the link stays
    kind, _, others = _inspect(final) if final.is_dir() or not final.exists() else ("file", [], [])
    if kind == "file":
        raise ConfigError(f"{flag} {shown}: cannot write there (a file, not a folder)")
    if kind == "foreign":
        more = f" and {len(others) - 3} more" if len(others) > 3 else ""
        raise ConfigError(
            f"{flag} {shown}: holds files flexarm did not write ({', '.join(others[:3])}{more}) and no "
            f"{MANIFEST}; give a new or empty folder (flexarm replaces a folder it wrote as a whole)"
        )
    _remove_abandoned(final)
    beside = not _in_use_as_cwd(final) and not (final.exists() and os.path.ismount(final))
    staging = None
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        if beside:
            try:
                staging = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
                os.chmod(staging, 0o777 & ~_umask())  # mkdtemp's 0700 would become the folder's mode
            except PermissionError:  # a writable --out in a parent we may not write: stage inside
                beside = False
        if staging is None:
            final.mkdir(exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=_STAGING_INSIDE, dir=final))
        _claim(staging)
    except OSError as exc:
        if staging is not None:
            _remove(staging)
        raise ConfigError(f"{flag} {shown}: cannot write there ({exc.strerror or exc})") from None
    run = secrets.token_hex(8)
    try:
        yield staging
        _commit(staging, final, beside, command, run, shown)
    except BaseException as exc:
        _remove(staging)
        if isinstance(exc, OSError) and exc.filename is None and exc.errno in _DISK_FULL:
            exc.filename = shown
        raise
