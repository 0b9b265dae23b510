"""The SQLite results file of a sweep, and the mark that tells flexarm's files from any other.

flexarm writes only into results files it created itself: each carries
``PRAGMA application_id = APPLICATION_ID`` and a ``meta`` table whose
``format`` key is :data:`FORMAT`. A file without them (another program's
database, an empty file, not SQLite at all) is refused in one line before
anything is written, and so is a damaged file (what ``PRAGMA quick_check``
or a read reports): nothing is ever added to a file flexarm cannot vouch for.

A new results file is built whole under a temporary name beside it and put
in place with a hard link, which fails if the name exists: so flexarm never
leaves (or sees from another flexarm process) a half-made file, and a 0-byte
file is never flexarm's: it is refused like any foreign file.
"""

from __future__ import annotations

import json
import os
import sqlite3
import tempfile
import time
import uuid
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from .. import __version__
from ..errors import ConfigError, SimulationError
from .spec import SweepSpec

T = TypeVar("T")

#: ``PRAGMA application_id`` of every results file flexarm creates (the bytes "FLXA").
APPLICATION_ID = int.from_bytes(b"FLXA", "big")
#: The layout of the results file (``meta`` key ``format``); another one is refused.
FORMAT = 1

_SCHEMA = (
    "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)",
    "CREATE TABLE results (case_id INTEGER NOT NULL, column TEXT NOT NULL, "
    "status TEXT NOT NULL, error TEXT, duration_s REAL, params TEXT, metrics TEXT, "
    "hub_rmse_max_deg REAL, PRIMARY KEY (case_id, column))",
    # which process took a case: a hint that lets two processes on one file run different cases
    "CREATE TABLE claims (case_id INTEGER PRIMARY KEY, owner TEXT NOT NULL)",
)
_KEYS = ("case_id", "column", "status", "error", "duration_s", "params", "metrics", "hub_rmse_max_deg")
_STATUSES = ("ok", "diverged", "error")
#: How long a write waits for another process's transaction on the same file, s.
BUSY_TIMEOUT_S = 60.0
# a stored row stays; an error row is replaced by the case's re-run
_UPSERT = (
    f"INSERT INTO results ({', '.join(_KEYS)}) VALUES ({', '.join('?' * len(_KEYS))}) "
    "ON CONFLICT (case_id, column) DO UPDATE SET "
    + ", ".join(f"{k} = excluded.{k}" for k in _KEYS[2:])
    + " WHERE results.status = 'error'"
)


class ResultsStore:
    """The SQLite file of a sweep: its file and hash in ``meta``, one row per (case, column) in ``results``.

    Each case's rows are written in one transaction (all its columns or
    none), keyed on (case_id, column): nothing is ever duplicated, a case is
    stored whole or not at all, a stored row is never replaced but a case
    re-run after an error replaces its error rows. Several processes may
    write one file at once: each write is a ``BEGIN IMMEDIATE`` transaction
    that waits up to :data:`BUSY_TIMEOUT_S` for the others', and
    :meth:`claim` lets them run different cases.

    Parameters
    ----------
    path : str or Path
        The results file.
    spec : SweepSpec, optional
        The sweep that writes: the file is created (marked as flexarm's) if
        it does not exist, or resumed if it is flexarm's results file of the
        same sweep file. Without it the file is opened read-only (SQLite's
        ``mode=ro``): nothing this object does can change it.

    Raises
    ------
    ConfigError
        No such file (to read); not a flexarm results file (another
        program's database, an empty file, not SQLite); a results file of
        another sweep file or of an earlier flexarm (to resume); a file
        that cannot be created, or written (to resume: a read-only file or
        folder).
    SimulationError
        A damaged results file (rerun the sweep into a new file).
    """

    def __init__(self, path: str | Path, spec: SweepSpec | None = None) -> None:
        self.path = Path(path)
        self.owner = uuid.uuid4().hex  # this store's claims (see claim)
        if spec is not None and not self.path.exists():
            self._create(spec)
        if not self.path.is_file():
            raise ConfigError(f"{self.path}: no such results file")
        if self.path.stat().st_size == 0:  # flexarm's files are never empty (made whole, then linked)
            raise self._foreign("an empty file")
        # read-only to read (sweep-report): nothing can change the file, which may be another
        # user's or on a read-only disk; read-write to resume, but never create (mode=rw)
        mode = "ro" if spec is None else "rw"
        target = f"{self.path.absolute().as_uri()}?mode={mode}"
        try:
            # autocommit: each write opens its own BEGIN IMMEDIATE transaction (_write)
            self.db = sqlite3.connect(target, timeout=BUSY_TIMEOUT_S, uri=True, isolation_level=None)
        except sqlite3.Error as exc:
            raise self._error(exc) from None
        try:
            self.meta = self._check(writing=spec is not None)
        except BaseException:
            self.db.close()
            raise
        if spec is not None and self.meta.get("sha256") != spec.sha256:
            self.db.close()
            raise ConfigError(
                f"{self.path} holds sweep {self.meta.get('name')!r} made from a different sweep file "
                f"({self.meta.get('source')}); give a new --out file, or restore that sweep file"
            )
        if spec is not None:
            try:  # a read-only file or folder says so now, not when the first case is done
                probe = "UPDATE meta SET value = value WHERE key = 'format'"
                self._write(lambda: self.db.execute(probe), commit=False)
            except BaseException:
                self.db.close()
                raise

    def _create(self, spec: SweepSpec) -> None:
        """A new results file, marked and with its ``meta``, built beside ``path`` and linked into place."""
        meta = {
            "format": str(FORMAT),
            "flexarm": __version__,
            "name": spec.name,
            "source": spec.source,
            "sha256": spec.sha256,
            "sweep_text": spec.text,
            "scenario_sha256": spec.scenario.sha256,
            "cases": str(spec.cases),
            "columns": json.dumps(list(spec.columns)),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".part", dir=self.path.parent)
        except OSError as exc:
            raise ConfigError(f"{self.path}: cannot create the results file ({exc.strerror})") from None
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would make the results file private
        try:
            db = sqlite3.connect(tmp)  # a 0-byte file of ours: SQLite makes it a database
            try:
                db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                with db:
                    for statement in _SCHEMA:
                        db.execute(statement)
                    db.executemany("INSERT INTO meta VALUES (?, ?)", list(meta.items()))
            finally:
                db.close()
            try:
                os.link(tmp, self.path)  # atomic, and never over a file that appeared meanwhile
            except FileExistsError:
                pass  # another flexarm process created it first: that one is resumed
            except OSError:  # a file system without hard links: create-if-absent, then copy
                try:
                    out = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
                except FileExistsError:
                    return
                with os.fdopen(out, "wb") as f:
                    f.write(Path(tmp).read_bytes())
        except sqlite3.Error as exc:
            raise ConfigError(f"{self.path}: cannot create the results file ({exc})") from None
        finally:
            os.unlink(tmp)

    def _check(self, writing: bool) -> dict[str, str]:
        """The file's ``meta``, after checking that it is an undamaged flexarm results file.

        A results file of an earlier flexarm (no mark: format 0) is read, never written.
        """
        try:
            app = self.db.execute("PRAGMA application_id").fetchone()[0]
            q = "SELECT name FROM sqlite_master WHERE type = 'table'"
            tables = sorted(r[0] for r in self.db.execute(q))
            if app != APPLICATION_ID:
                what = f"tables: {', '.join(tables)}" if tables else "no tables"
                earlier = app == 0 and {"meta", "results"} <= set(tables) and self._earlier_layout()
                if not earlier:
                    raise self._foreign(f"a SQLite database without flexarm's mark, {what}")
                if writing:
                    raise ConfigError(
                        f"{self.path}: a results file of an earlier flexarm (without the mark of format "
                        f"{FORMAT}): sweep-report reads it, but a sweep resumes only a file of format "
                        f"{FORMAT}; give a new --out file"
                    )
            meta = dict(self.db.execute("SELECT key, value FROM meta").fetchall())
            if app != APPLICATION_ID:
                meta["format"] = "0"
            elif meta.get("format") != str(FORMAT):
                raise ConfigError(
                    f"{self.path}: a flexarm results file of format {meta.get('format')} "
                    f"(flexarm {meta.get('flexarm')}); this flexarm reads format {FORMAT}"
                )
            problems = [r[0] for r in self.db.execute("PRAGMA quick_check(3)")]
        except sqlite3.Error as exc:
            raise self._error(exc) from None
        if problems != ["ok"]:
            raise self._damaged("; ".join(problems))
        return meta

    def _earlier_layout(self) -> bool:
        """Whether an unmarked file has the tables an earlier flexarm made (read, never written)."""
        cols = [r[1] for r in self.db.execute("PRAGMA table_info(results)")]
        keys = {r[0] for r in self.db.execute("SELECT key FROM meta")}
        return cols == list(_KEYS) and {"sha256", "sweep_text", "columns"} <= keys

    def _foreign(self, why: str) -> ConfigError:
        return ConfigError(
            f"{self.path}: not a flexarm results file ({why}); flexarm writes only into results files "
            "it created"
        )

    def _damaged(self, why: str) -> SimulationError:
        return SimulationError(f"{self.path}: damaged ({why}); the sweep can be rerun into a new file")

    def _error(self, exc: sqlite3.Error) -> ConfigError | SimulationError:
        """One line for a SQLite error on this file."""
        name = getattr(exc, "sqlite_errorname", "")
        if name == "SQLITE_NOTADB":
            return self._foreign(str(exc))
        if name == "SQLITE_CORRUPT" or "malformed" in str(exc):
            return self._damaged(str(exc))
        if name == "SQLITE_BUSY":
            return SimulationError(
                f"{self.path}: locked by another program for more than {BUSY_TIMEOUT_S:.0f} s ({exc})"
            )
        if name.startswith("SQLITE_READONLY") or name == "SQLITE_CANTOPEN" or "readonly" in str(exc):
            return ConfigError(
                f"{self.path}: read-only ({exc}); make it writable to resume, or give a new --out file"
            )
        return SimulationError(f"{self.path}: {exc}")

    def done_cases(self, columns: Sequence[str]) -> set[int]:
        """Case ids with a row for every one of ``columns`` and no ``error`` row (those are re-run).

        A diverged column is a result and counts as done; an error (an exception, a
        worker killed again and again) may be the machine's fault and is tried again.
        """
        q = (
            "SELECT case_id FROM results GROUP BY case_id "
            "HAVING COUNT(DISTINCT column) >= ? AND SUM(status = 'error') = 0"
        )
        try:
            return {int(r[0]) for r in self.db.execute(q, (len(columns),))}
        except sqlite3.Error as exc:
            raise self._error(exc) from None

    def error_cases(self) -> tuple[int, dict[str, Any] | None]:
        """How many cases have an ``error`` row, and the first such row (case_id, column, error)."""
        try:
            (n,) = self.db.execute(
                "SELECT COUNT(DISTINCT case_id) FROM results WHERE status = 'error'"
            ).fetchone()
            first = self.db.execute(
                "SELECT case_id, column, error FROM results WHERE status = 'error' ORDER BY case_id, column"
            ).fetchone()
        except sqlite3.Error as exc:
            raise self._error(exc) from None
        return int(n), None if first is None else dict(zip(("case_id", "column", "error"), first))

    def is_done(self, case_id: int, columns: Sequence[str]) -> bool:
        """Whether case ``case_id`` is stored: a row for every one of ``columns``, none an error."""
        q = "SELECT COUNT(*), SUM(status = 'error') FROM results WHERE case_id = ?"
        try:
            n, errors = self.db.execute(q, (case_id,)).fetchone()
        except sqlite3.Error as exc:
            raise self._error(exc) from None
        return n >= len(columns) and not errors

    def claim(self, case_id: int) -> bool:
        """Take case ``case_id`` for this store; False if another store (process) took it first.

        A hint only: a process that stops leaves its claims, and a case claimed
        by another is still run once this process has run its own (if it is not
        stored by then).
        """

        def take() -> bool:
            self.db.execute("INSERT OR IGNORE INTO claims VALUES (?, ?)", (case_id, self.owner))
            row = self.db.execute("SELECT owner FROM claims WHERE case_id = ?", (case_id,)).fetchone()
            return bool(row[0] == self.owner)

        return self._write(take)

    def write_case(self, rows: Iterable[dict[str, Any]]) -> None:
        """Store one case's rows (every column) in one transaction; rows stored already stay."""
        data = [tuple(r[k] for k in _KEYS) for r in rows]
        self._write(lambda: self.db.executemany(_UPSERT, data))

    def _write(self, body: Callable[[], T], commit: bool = True) -> T:
        """``body()`` in one ``BEGIN IMMEDIATE`` transaction: the write lock first, waiting for
        another process's transaction, so that two writers never fail each other halfway.
        ``commit=False``: rolled back (a probe of whether the file can be written)."""
        try:
            self.db.execute("BEGIN IMMEDIATE")
            try:
                out = body()
                self.db.execute("COMMIT" if commit else "ROLLBACK")
            except BaseException:  # an error, or Ctrl-C: nothing of this transaction is kept
                if self.db.in_transaction:
                    self.db.execute("ROLLBACK")
                raise
        except sqlite3.Error as exc:
            raise self._error(exc) from None
        return out

    def rows(self) -> list[dict[str, Any]]:
        """Every stored row, by case and column (a row whose fields do not parse: damaged)."""
        try:
            cur = self.db.execute("SELECT * FROM results ORDER BY case_id, column")
            names = [d[0] for d in cur.description]
            out = [dict(zip(names, r)) for r in cur.fetchall()]
        except sqlite3.Error as exc:
            raise self._error(exc) from None
        for r in out:
            try:
                if r["status"] not in _STATUSES:
                    raise ValueError(f"status {r['status']!r}")
                json.loads(r["params"])
                json.loads(r["metrics"])
            except (TypeError, ValueError) as exc:
                raise self._damaged(f"case {r['case_id']}, column {r['column']}: {exc}") from None
        return out

    def close(self) -> None:
        self.db.close()
