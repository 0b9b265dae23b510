"""Where numba keeps flexarm's compiled kernels: a writable place, or none.

The kernels are compiled with ``@njit(cache=True)``. At decoration (when
the module is imported) numba picks the first cache location it can write
(``numba/core/caching.py``, ``_CacheImpl._locator_classes``): the directory
``numba.config.CACHE_DIR`` (``NUMBA_CACHE_DIR``), else the ``__pycache__``
beside the source file, else the user-wide cache
(``$XDG_CACHE_HOME/numba``, by default ``~/.cache/numba``); with none
writable it raises ``RuntimeError: cannot cache function ...: no locator
available``, and the import fails. That is the case of a read-only install
with a read-only ``HOME`` (a container image, a shared lab machine).

Imported first by :mod:`flexarm`, before any kernel is decorated, this module
probes those locations the way numba does (create the directory, create a
temporary file in it). If numba would find one, nothing changes. Otherwise it
points ``numba.config.CACHE_DIR`` (and ``NUMBA_CACHE_DIR``, which numba
re-reads before each compilation and child processes inherit) at a private
per-user directory under the temporary directory, or, when even that is
not writable, lets the kernels compile without a cache (each process then
compiles them again, ~30-60 s). Either way one line on stderr says so.
numba has one cache setting per process, so other numba code in the same
process caches in that directory too.

Freshness. numba stamps a cached kernel with its own source file only
(a content hash in numba 0.68), so a kernel that calls or inlines one from
another file (``_simkernel.run_loop`` inlines ``_kernels.accelerations``)
kept its old compiled body after only the other file changed: a stale
kernel, silently simulating the model as it was (found when a field of
``_kernels.ArmData`` was renamed). :func:`stamp_with_kernel_sources` makes
the stamp of every flexarm kernel include a digest of all flexarm sources
that mention numba, so an edit to any of them recompiles all.
"""

from __future__ import annotations

import hashlib
import os
import stat
import sys
import tempfile
from pathlib import Path
from typing import Any

from numba.core import config
from numba.misc.appdirs import AppDirs

_PACKAGE = Path(__file__).resolve().parent


def _writable(directory: str | os.PathLike[str]) -> bool:
    """Whether numba could cache in ``directory``: its own test (``_CacheLocator.ensure_cache_path``)."""
    try:
        os.makedirs(directory, exist_ok=True)
        tempfile.TemporaryFile(dir=directory).close()
    except OSError:
        return False
    return True


def _user_wide() -> str:
    """numba's user-wide cache directory (``UserWideCacheLocator``)."""
    return str(AppDirs(appname="numba", appauthor=False).user_cache_dir)


def _default_is_writable() -> bool:
    """Whether numba's own locators can cache every flexarm module: in the order numba tries them,
    ``NUMBA_CACHE_DIR``, each package directory's ``__pycache__``, else the user-wide cache (probed only
    when needed, so that it is not created where numba would not use it)."""
    user_dir: str = getattr(config, "CACHE_DIR", "")  # set from the environment by numba (no stub)
    if user_dir and _writable(user_dir):
        return True
    packages = [_PACKAGE, *(d for d in _PACKAGE.iterdir() if (d / "__init__.py").is_file())]
    return all(_writable(d / "__pycache__") for d in packages) or _writable(_user_wide())


def _private_temporary() -> str | None:
    """A per-user cache directory under the temporary directory, or None if there is none we can trust.

    Cached kernels are loaded (unpickled) and run, so the directory must be
    ours and closed to others: on a shared machine another user could
    create it first.
    """
    user = os.getuid() if hasattr(os, "getuid") else os.environ.get("USERNAME", "user")
    try:
        directory = os.path.join(tempfile.gettempdir(), f"flexarm-numba-cache-{user}")
        os.makedirs(directory, mode=0o700, exist_ok=True)
        st = os.lstat(directory)
    except OSError:  # gettempdir raises FileNotFoundError when no temporary directory is usable
        return None
    if not stat.S_ISDIR(st.st_mode) or (hasattr(os, "getuid") and st.st_uid != os.getuid()):
        return None
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return None
    return directory if _writable(directory) else None


def _compile_without_cache() -> None:
    """Let ``cache=True`` kernels that find no cache location compile uncached instead of failing.

    numba raises from ``Dispatcher.enable_caching`` (``CFunc.enable_caching`` for a
    ``cfunc``) at decoration; the object already holds a ``NullCache`` then, which is what is
    wanted.
    Only that error is absorbed, so every other numba behaviour is unchanged.
    """
    from numba.core.ccallback import CFunc
    from numba.core.dispatcher import Dispatcher

    for cls in (Dispatcher, CFunc):  # njit kernels, and the cfuncs of the observers' compiled steps
        cls.enable_caching = _skip_without_locator(cls.enable_caching)  # type: ignore[method-assign]


def _skip_without_locator(enable: Any) -> Any:
    def enable_or_skip(self: Any) -> None:
        try:
            enable(self)
        except RuntimeError as exc:
            if "no locator available" not in str(exc):
                raise

    return enable_or_skip


def configure() -> str | None:
    """Make sure the kernels can be decorated; return the stderr note when falling back, else None."""
    if _default_is_writable():
        return None
    places = [str(_PACKAGE / "__pycache__"), _user_wide()]
    user_dir: str = getattr(config, "CACHE_DIR", "")
    if user_dir:
        places.insert(0, f"NUMBA_CACHE_DIR={user_dir}")
    where = ", ".join(places[:-1]) + " and " + places[-1]
    directory = _private_temporary()
    if directory is None:
        _compile_without_cache()
        return f"flexarm: cannot write {where}, nor a temporary directory: compiling without a cache"
    config.CACHE_DIR = directory  # type: ignore[attr-defined]
    os.environ["NUMBA_CACHE_DIR"] = directory
    return f"flexarm: cannot write {where}: caching compiled code in {directory}"


def kernel_digest(root: Path = _PACKAGE) -> str:
    """sha256 over every ``.py`` file under ``root`` that mentions numba, with its path relative to
    ``root``: everything a compiled flexarm kernel may call, inline or freeze as a constant."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if b"numba" in text:
            h.update(path.relative_to(root).as_posix().encode() + b"\0" + text + b"\0")
    return h.hexdigest()


def _in_package(py_file: str) -> bool:
    """Whether ``py_file`` lies in this package, through symlinks and (on Windows) any case."""
    real = os.path.normcase(os.path.realpath(py_file))
    return real.startswith(os.path.normcase(str(_PACKAGE)) + os.sep)


def stamp_with_kernel_sources() -> bool:
    """Put :func:`kernel_digest` into the cache stamp of flexarm's kernels (module docstring).

    Adds, in front of numba's cache locators, a subclass of each file-backed one
    (numba's own cache directory choices unchanged) that takes only files of this
    package and stamps them with (numba's stamp, the digest). Returns False, and
    leaves numba as it is, if this numba's locators are not where numba 0.59-0.68
    keep them (``_UserProvidedCacheLocator`` up to 0.61, ``UserProvidedCacheLocator``
    from 0.62, ...); the caller then says so on stderr. Adds them once per process.
    """
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - numba always has it today
        return False
    impl = getattr(caching, "CacheImpl", getattr(caching, "_CacheImpl", None))
    names = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")
    bases = [getattr(caching, n, getattr(caching, "_" + n, None)) for n in names]
    classes = getattr(impl, "_locator_classes", None)
    if not isinstance(classes, list) or None in bases:
        return False
    if any(getattr(c, "_flexarm", False) for c in classes):
        return True
    digest = kernel_digest()

    def ours(base: Any) -> Any:
        class Locator(base):
            _flexarm = True

            @classmethod
            def from_function(cls, py_func: Any, py_file: str) -> Any:
                if not _in_package(py_file):
                    return None
                return super().from_function(py_func, py_file)

            def get_source_stamp(self) -> Any:
                return (super().get_source_stamp(), digest)

        Locator.__name__ = Locator.__qualname__ = f"Flexarm{base.__name__.lstrip('_')}"
        return Locator

    classes[:0] = [ours(b) for b in bases]
    return True


_note = configure()
if _note:
    print(_note, file=sys.stderr)
if not stamp_with_kernel_sources():
    print(
        "flexarm: this numba's cache locators are not the ones flexarm knows: after editing a kernel "
        "source, delete the __pycache__ folders, or a kernel may run its old compiled code",
        file=sys.stderr,
    )
