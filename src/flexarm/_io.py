"""File input and output shared by the commands: one-line errors on reading, atomic writes.

Every file a command writes goes to ``NAME.part`` first and is renamed into
place, so a crash never leaves a half-written file that looks whole; a write
that fails removes its ``.part`` file.
"""

from __future__ import annotations

import contextlib
import csv
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from .errors import ConfigError

__all__ = ["atomic", "parse_toml", "read_text", "save_figure", "write_csv", "write_text", "writable_dir"]


def read_text(path: str | Path) -> str:
    """The text of a file, or a one-line ConfigError (missing, unreadable)."""
    p = Path(path)
    try:
        return p.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror})") from None


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """TOML text parsed, or a one-line ConfigError with the line and column."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML: {exc}") from None


def writable_dir(out: str | Path, flag: str = "--out") -> Path:
    """``out`` created if needed and checked writable, or a one-line ConfigError naming ``flag``."""
    p = Path(out)
    try:
        p.mkdir(parents=True, exist_ok=True)
        probe = p / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"{flag} {p}: cannot write there ({exc.strerror})") from None
    return p


@contextlib.contextmanager
def atomic(p: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``p`` (``NAME.part.EXT``) to write; renamed to ``p`` on
    success, removed on any failure."""
    tmp = p.with_name(p.stem + ".part" + p.suffix)
    try:
        yield tmp
        tmp.replace(p)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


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
