"""The results store: one SQLite file per sweep folder, one row per run, appended atomically.

``DIR/results.sqlite`` (write-ahead log, stdlib :mod:`sqlite3`) holds

- ``runs``: one row per finished run, keyed by the hash of the run's full configuration
  (:func:`searchtrack.experiments.sweep.run_key`): kind, status (``ok`` / ``failed``), labels
  (JSON: env, agents, targets, position set, rep, method, seeds, ...), the scenario or payload
  (JSON), metrics (JSON), error text and traceback, wall and CPU time, worker, package
  version, time;
- ``meta``: the sweep's configuration (``sweep_toml``, ``spec_json``), package version, schema;
- ``invocations``: every ``searchtrack sweep`` run on the folder (arguments, counts, times).

Each batch of finished runs is inserted in one transaction, so a sweep killed at any moment
(even by SIGKILL) leaves every committed run intact and loses only the runs in flight.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

DB_NAME = "results.sqlite"
SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('ok', 'failed')),
    labels TEXT NOT NULL,
    payload TEXT NOT NULL,
    metrics TEXT,
    error TEXT,
    traceback TEXT,
    wall_time_s REAL,
    cpu_time_s REAL,
    worker TEXT,
    version TEXT,
    finished_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS invocations (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    started_at REAL NOT NULL,
    finished_at REAL,
    argv TEXT,
    version TEXT,
    backend TEXT,
    workers INTEGER,
    selected INTEGER,
    todo INTEGER,
    ran INTEGER,
    failed INTEGER,
    wall_time_s REAL
);
"""


class ResultStore:
    """Read and append runs of one sweep folder.

    Args:
        path: the folder (``DIR/results.sqlite`` is used) or the database file itself.
        create: create the database if missing (otherwise a missing file is an error).
    """

    def __init__(self, path: str | Path, create: bool = True) -> None:
        from searchtrack.errors import ConfigError

        path = Path(path)
        self.path = path / DB_NAME if path.suffix != ".sqlite" else path
        if not create and not self.path.is_file():
            raise ConfigError(f"{path}: no results store ({DB_NAME}) in this folder")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
        self.db.execute("PRAGMA journal_mode=WAL")
        # NORMAL in WAL mode: committed transactions survive a process crash (SIGKILL); only an
        # operating-system crash can lose the last ones.
        self.db.execute("PRAGMA synchronous=NORMAL")
        if create:
            self.db.executescript(_SCHEMA)
            if self.get_meta("schema") is None:
                self.set_meta("schema", str(SCHEMA_VERSION))

    # ------------------------------------------------------------------ meta
    def get_meta(self, key: str) -> str | None:
        """A meta value, or None."""
        try:
            row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        except sqlite3.OperationalError:
            return None
        return None if row is None else row[0]

    def set_meta(self, key: str, value: str) -> None:
        """Set a meta value (one transaction)."""
        with self._transaction():
            self.db.execute(
                "INSERT INTO meta (key, value) VALUES (?, ?) "
                "ON CONFLICT(key) DO UPDATE SET value = excluded.value",
                (key, value),
            )

    # ------------------------------------------------------------------ runs
    def finished_keys(self, include_failed: bool = True) -> set[str]:
        """Keys of the runs already stored (optionally only the successful ones)."""
        sql = "SELECT key FROM runs" + ("" if include_failed else " WHERE status = 'ok'")
        return {k for (k,) in self.db.execute(sql)}

    def add(self, rows: Iterable[dict[str, Any]], version: str) -> int:
        """Insert finished runs in one transaction (a re-run of a key replaces it).

        Each row has ``key, kind, status, labels, payload, metrics, error, traceback,
        wall_time_s, worker``. Returns the number inserted.
        """
        now = time.time()
        values = [
            (
                r["key"],
                r["kind"],
                r["status"],
                json.dumps(r["labels"], sort_keys=True),
                json.dumps(r["payload"], sort_keys=True),
                None if r.get("metrics") is None else json.dumps(r["metrics"]),
                r.get("error"),
                r.get("traceback"),
                r.get("wall_time_s"),
                r.get("cpu_time_s"),
                r.get("worker"),
                version,
                now,
            )
            for r in rows
        ]
        with self._transaction():
            self.db.executemany(
                "INSERT OR REPLACE INTO runs (key, kind, status, labels, payload, metrics, error,"
                " traceback, wall_time_s, cpu_time_s, worker, version, finished_at)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                values,
            )
        return len(values)

    def rows(self) -> list[dict[str, Any]]:
        """Every stored run, decoded (labels, payload and metrics as dicts)."""
        cur = self.db.execute(
            "SELECT key, kind, status, labels, payload, metrics, error, wall_time_s, cpu_time_s,"
            " worker, version, finished_at FROM runs ORDER BY finished_at, key"
        )
        out = []
        for key, kind, status, labels, payload, metrics, error, wall, cpu, worker, ver, fin in cur:
            out.append(
                {
                    "key": key,
                    "kind": kind,
                    "status": status,
                    "labels": json.loads(labels),
                    "payload": json.loads(payload),
                    "metrics": None if metrics is None else json.loads(metrics),
                    "error": error,
                    "run_wall_time_s": wall,
                    "run_cpu_time_s": cpu,
                    "worker": worker,
                    "version": ver,
                    "finished_at": fin,
                }
            )
        return out

    def frame(self):
        """The runs as a pandas DataFrame: one row per run, labels and metrics as columns."""
        import pandas as pd

        records = []
        for r in self.rows():
            rec = {
                "key": r["key"],
                "kind": r["kind"],
                "status": r["status"],
                "error": r["error"],
                "run_wall_time_s": r["run_wall_time_s"],
                "run_cpu_time_s": r["run_cpu_time_s"],
            }
            rec.update(r["labels"])
            for k, v in (r["metrics"] or {}).items():
                rec.setdefault(k, v)  # labels win (e.g. method label over method name)
            records.append(rec)
        return pd.DataFrame.from_records(records)

    def counts(self) -> dict[str, int]:
        """Runs stored per status."""
        return dict(self.db.execute("SELECT status, COUNT(*) FROM runs GROUP BY status"))

    def recent_wall_time(self, kind: str, limit: int = 50) -> float | None:
        """Median wall time of the last ``limit`` runs of ``kind`` [s] (chunk sizing)."""
        walls = [
            w
            for (w,) in self.db.execute(
                "SELECT wall_time_s FROM runs WHERE kind = ? AND wall_time_s IS NOT NULL"
                " ORDER BY finished_at DESC LIMIT ?",
                (kind, limit),
            )
        ]
        if not walls:
            return None
        walls.sort()
        return float(walls[len(walls) // 2])

    # ------------------------------------------------------------------ invocations
    def start_invocation(self, **fields: Any) -> int:
        """Record the start of a sweep invocation; returns its id."""
        cols = ["started_at", *fields]
        with self._transaction():
            cur = self.db.execute(
                f"INSERT INTO invocations ({', '.join(cols)}) VALUES "
                f"({', '.join('?' * len(cols))})",
                (time.time(), *fields.values()),
            )
        return int(cur.lastrowid or 0)

    def finish_invocation(self, ident: int, **fields: Any) -> None:
        """Record the end of an invocation."""
        sets = ", ".join(f"{k} = ?" for k in ["finished_at", *fields])
        with self._transaction():
            self.db.execute(
                f"UPDATE invocations SET {sets} WHERE id = ?",
                (time.time(), *fields.values(), ident),
            )

    def invocations(self) -> list[dict[str, Any]]:
        """Every recorded invocation, oldest first (unfinished ones have no ``wall_time_s``)."""
        cur = self.db.execute("SELECT * FROM invocations ORDER BY id")
        names = [d[0] for d in cur.description]
        return [dict(zip(names, row, strict=True)) for row in cur.fetchall()]

    # ------------------------------------------------------------------ plumbing
    def _transaction(self):
        return _Transaction(self.db)

    def close(self) -> None:
        """Close the database (checkpointing the write-ahead log)."""
        try:
            self.db.close()
        except sqlite3.Error:
            pass

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Transaction:
    """``BEGIN IMMEDIATE`` … ``COMMIT`` (rolled back on error)."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self.db = db

    def __enter__(self) -> None:
        self.db.execute("BEGIN IMMEDIATE")

    def __exit__(self, exc_type, exc, tb) -> None:
        self.db.execute("COMMIT" if exc_type is None else "ROLLBACK")
