"""File input and output shared by the commands: one-line errors on reading, atomic writes.

The readers take regular files only, of bounded size (:data:`MAX_CONFIG_BYTES`,
10 MB, for config files; :data:`MAX_DATA_BYTES`, 100 MB, for rig records), in
UTF-8, nested at most :data:`MAX_DEPTH` deep; anything else is a one-line
ConfigError naming the file (and the byte offset, for an encoding error).

Every file a command writes goes first to a temporary file of its own in the
same directory (``.NAME.<random>.part.EXT``: unique per write, so two runs
writing into one ``--out`` never share it), is flushed to disk, and is then
renamed over ``NAME`` in one step (``os.replace``). A reader, or a crash,
sees the earlier file or the new one whole, never a mixture; a write that
fails, or is interrupted (Ctrl-C, ``SystemExit``), removes its temporary
file and leaves the earlier file as it was.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import secrets
import stat
import tempfile
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigError

__all__ = [
    "atomic",
    "parse_toml",
    "read_text",
    "save_figure",
    "toml_value",
    "write_csv",
    "write_text",
    "writable_dir",
]


#: the largest config file (arm, scenario, sweep, sidecar) a reader takes, bytes (10 MB); larger
#: files are refused from their size, without being read
MAX_CONFIG_BYTES = 10 * 2**20
#: the largest data file (a rig record CSV) a reader takes, bytes (100 MB)
MAX_DATA_BYTES = 100 * 2**20
#: the deepest nesting of arrays and tables a config file may have (the paper's scenario has 3)
MAX_DEPTH = 16


_TOML_ESCAPES = {"\\": "\\\\", '"': '\\"', "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def toml_value(v: Any) -> str:
    """``v`` (a number, bool, string or a list of them) as a TOML value that reads back exactly.

    Floats keep every digit (``repr``), in exponent form outside 1e-4 .. 1e6; inf and nan as
    TOML's ``inf`` / ``-inf`` / ``nan``; strings as basic strings with backslash, quote and
    control characters escaped.
    """
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return (
            '"'
            + "".join(_TOML_ESCAPES.get(c, c if c >= " " and c != "\x7f" else f"\\u{ord(c):04x}") for c in v)
            + '"'
        )
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    x = float(v)
    if not math.isfinite(x):
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if x != 0.0 and not 1e-4 <= abs(x) < 1e6:  # the shortest digits that read back, as repr's
        mant, exp = np.format_float_scientific(x, unique=True, trim="-").split("e")
        return f"{mant}e{int(exp)}"
    return repr(x)


def _size(n: float) -> str:
    return f"{n / 2**20:.3g} MB" if n >= 2**20 else f"{int(n)} bytes"


def read_text(path: str | Path, *, limit: int = MAX_CONFIG_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes, or a one-line ConfigError.

    Refused without reading: a missing path, a directory, anything that is not
    a regular file (a device such as ``/dev/zero``, a pipe), a file larger than
    ``limit`` (bytes; default :data:`MAX_CONFIG_BYTES`, 10 MB). Refused after
    reading: bytes that are not UTF-8 (the message gives the byte offset and
    line). A UTF-8 byte-order mark is dropped.
    """
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror or exc})") from None
    except ValueError as exc:  # a NUL character in the name
        raise ConfigError(f"{p}: not a usable file name ({exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{p}: is a directory; give a file")
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{p}: not a regular file (a device, pipe or socket); give a file")
    if st.st_size > limit:
        raise ConfigError(f"{p}: {_size(st.st_size)}; the limit for this file is {_size(limit)}")
    try:
        with p.open("rb") as fh:
            raw = fh.read(limit + 1)  # a file that grew since stat() is still bounded
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror or exc})") from None
    if len(raw) > limit:
        raise ConfigError(f"{p}: more than {_size(limit)}; the limit for this file is {_size(limit)}")
    return decode_utf8(raw, str(p))


def decode_utf8(raw: bytes, source: str) -> str:
    """``raw`` decoded as UTF-8 (a leading byte-order mark dropped), or a one-line ConfigError
    naming ``source``, the byte offset and the line of the first byte that is not UTF-8."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        bad = raw[exc.start : exc.start + 1].hex()
        raise ConfigError(
            f"{source}: not UTF-8 text: byte 0x{bad} at offset {exc.start} (line {line}); "
            "save the file as UTF-8"
        ) from None
    return text.removeprefix("\ufeff")


def _depth(obj: object) -> int:
    """Nesting depth of tables and arrays (a scalar 0), without recursion."""
    deepest, stack = 0, [(obj, 0)]
    while stack:
        o, d = stack.pop()
        if isinstance(o, dict):
            stack.extend((v, d + 1) for v in o.values())
        elif isinstance(o, list):
            stack.extend((v, d + 1) for v in o)
        else:
            deepest = max(deepest, d)
            continue
        deepest = max(deepest, d + 1)
    return deepest


def _check_depth(data: object, source: str) -> None:
    if _depth(data) > MAX_DEPTH:
        raise ConfigError(
            f"{source}: arrays and tables nested more than {MAX_DEPTH} deep; the limit is {MAX_DEPTH}"
        )


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """TOML text parsed, or a one-line ConfigError: invalid TOML (with the line and column),
    nesting deeper than :data:`MAX_DEPTH`, an integer too long to read."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(
            f"{source}: arrays and tables nested more than {MAX_DEPTH} deep; the limit is {MAX_DEPTH}"
        ) from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ConfigError(f"{source}: invalid TOML: {str(exc).splitlines()[0]}") from None
    _check_depth(data, source)
    return data


def parse_json(text: str, source: str) -> Any:
    """JSON text parsed (NaN and Infinity refused), or a one-line ConfigError as :func:`parse_toml`."""

    def constant(name: str) -> Any:
        raise ConfigError(f"{source}: invalid JSON: {name} is not a JSON number; give a finite number")

    try:
        data = json.loads(text, parse_constant=constant)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{source}: invalid JSON: {exc}") from None
    except RecursionError:
        raise ConfigError(
            f"{source}: arrays and objects nested more than {MAX_DEPTH} deep; the limit is {MAX_DEPTH}"
        ) from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ConfigError(f"{source}: invalid JSON: {str(exc).splitlines()[0]}") from None
    _check_depth(data, source)
    return data


def writable_dir(out: str | Path, flag: str = "--out") -> Path:
    """``out`` created if needed and checked writable, or a one-line ConfigError naming ``flag``."""
    p = Path(out)
    try:
        p.mkdir(parents=True, exist_ok=True)
        # a probe of its own (a fixed name would race with a second run checking the same directory)
        with tempfile.NamedTemporaryFile(dir=p, prefix=".write-test."):
            pass
    except OSError as exc:
        raise ConfigError(f"{flag} {p}: cannot write there ({exc.strerror})") from None
    return p


def _new_temporary(p: Path) -> Path:
    """Create an empty file beside ``p`` with a name no other write uses; return its path.

    ``O_EXCL`` makes the name ours alone; the mode is the default one
    (0o666 less the umask), as a plain ``open`` would give the final file
    (``tempfile.mkstemp`` would make it 0o600). The extension stays last
    because writers infer the format from it (matplotlib, ``scipy.io.savemat``).
    """
    for _ in range(100):
        tmp = p.with_name(f".{p.name}.{secrets.token_hex(6)}.part{p.suffix}")
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return tmp
    raise FileExistsError(f"{p}: no free temporary name beside it")  # 100 collisions of 48 random bits


def _fsync(path: Path) -> None:
    """Flush a written file's data to disk; an error (EIO, or ENOSPC on NFS) is raised."""
    fd = os.open(path, os.O_RDWR if os.name == "nt" else os.O_RDONLY)  # Windows syncs writable handles only
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    """Flush a directory's entries (a rename) to disk, where the platform and file system allow it."""
    try:
        fd = os.open(path, os.O_RDONLY)  # fails on Windows, which needs no directory sync
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # EINVAL: a file system that cannot sync a directory
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic(p: Path) -> Iterator[Path]:
    """Yield a new temporary path beside ``p`` to write; moved onto ``p`` on success, removed on any
    failure or interruption.

    The temporary name (``.NAME.<random>.part.EXT``) is unique to this
    write, so concurrent writes to ``p`` each replace it whole (the last one
    wins). Its data are flushed to disk before the rename, and the directory
    after it, so a power cut leaves the old file or the new one, not an empty
    one.
    """
    tmp = _new_temporary(p)
    try:
        yield tmp
        _fsync(tmp)
        tmp.replace(p)  # os.replace: atomic on POSIX, overwrites on Windows too
    except BaseException:  # KeyboardInterrupt and SystemExit too: no temporary file is left behind
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(p.parent)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    p = Path(path)
    with atomic(p) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return p


def write_csv(path: str | Path, rows: Sequence[Mapping[str, Any]], fields: Sequence[str]) -> Path:
    """Rows (dicts) as CSV with a header, atomically; None is written as an empty cell."""
    p = Path(path)
    with atomic(p) as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(fields))
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
    return p


def save_figure(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """A matplotlib figure as PNG (tight layout), atomically; the figure is closed."""
    import matplotlib.pyplot as plt

    p = Path(path)
    try:
        with atomic(p) as tmp:
            fig.tight_layout()
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
    return p


def json_default(o: Any) -> Any:
    """``json.dumps(default=...)`` for numpy scalars (as Python numbers); anything else a TypeError."""
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def versions() -> dict[str, str]:
    """The versions of Python, flexarm and the libraries its numbers depend on (for a run's record)."""
    import importlib.metadata as md
    import platform

    out = {"python": platform.python_version()}
    for pkg in ("flexarm", "numpy", "scipy", "numba", "control", "matplotlib"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "not installed"
    return out
