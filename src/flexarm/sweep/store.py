"""The SQLite results file of a sweep."""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .spec import SweepSpec


class ResultsStore:
    """The SQLite file of a sweep: its file and hash in ``meta``, one row per (case, column) in ``results``.

    Each case's rows are written in one transaction (all its columns or
    none), keyed on (case_id, column): nothing is ever duplicated, a case is
    stored whole or not at all, and a case re-run after an error replaces
    its error rows.
    """

    def __init__(self, path: str | Path, spec: SweepSpec | None = None) -> None:
        self.path = Path(path)
        if spec is None and not self.path.exists():
            raise ConfigError(f"{self.path}: no such results file")
        try:
            self.db = sqlite3.connect(self.path, timeout=30)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            self.db.execute(
                "CREATE TABLE IF NOT EXISTS results (case_id INTEGER NOT NULL, column TEXT NOT NULL, "
                "status TEXT NOT NULL, error TEXT, duration_s REAL, params TEXT, metrics TEXT, "
                "hub_rmse_max_deg REAL, PRIMARY KEY (case_id, column))"
            )
            self.db.commit()
        except sqlite3.Error as exc:
            raise ConfigError(f"{self.path}: not a usable SQLite results file ({exc})") from None
        self.meta = dict(self.db.execute("SELECT key, value FROM meta").fetchall())
        if spec is not None:
            if self.meta and self.meta.get("sha256") != spec.sha256:
                raise ConfigError(
                    f"{self.path} holds sweep {self.meta.get('name')!r} made from a different sweep file "
                    f"({self.meta.get('source')}); give a new --out file, or restore that sweep file"
                )
            if not self.meta:
                self.meta = {
                    "name": spec.name,
                    "source": spec.source,
                    "sha256": spec.sha256,
                    "sweep_text": spec.text,
                    "scenario_sha256": spec.scenario.sha256,
                    "cases": str(spec.cases),
                    "columns": json.dumps(list(spec.columns)),
                    "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                }
                with self.db:
                    self.db.executemany("INSERT INTO meta VALUES (?, ?)", list(self.meta.items()))

    def done_cases(self, columns: Sequence[str]) -> set[int]:
        """Case ids with a row for every one of ``columns`` and no ``error`` row (those are re-run).

        A diverged column is a result and counts as done; an error (an exception, a
        worker killed again and again) may be the machine's fault and is tried again.
        """
        q = (
            "SELECT case_id FROM results GROUP BY case_id "
            "HAVING COUNT(DISTINCT column) >= ? AND SUM(status = 'error') = 0"
        )
        return {int(r[0]) for r in self.db.execute(q, (len(columns),))}

    def write_case(self, rows: Iterable[dict[str, Any]]) -> None:
        keys = ["case_id", "column", "status", "error", "duration_s", "params", "metrics", "hub_rmse_max_deg"]
        with self.db:  # one transaction per case
            self.db.executemany(
                f"INSERT OR REPLACE INTO results ({', '.join(keys)}) VALUES ({', '.join('?' * len(keys))})",
                [tuple(r[k] for k in keys) for r in rows],
            )

    def rows(self) -> list[dict[str, Any]]:
        cur = self.db.execute("SELECT * FROM results ORDER BY case_id, column")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r)) for r in cur.fetchall()]

    def close(self) -> None:
        self.db.close()
