"""The results store: one SQLite file per sweep folder, one row per run, appended atomically.

``DIR/results.sqlite`` (write-ahead log, stdlib :mod:`sqlite3`) holds

- ``runs``: one row per finished run, keyed by the hash of the run's full configuration
  (:func:`searchtrack.experiments.sweep.run_key`): kind, status (``ok`` / ``failed``), labels
  (JSON: env, agents, targets, position set, rep, method, seeds, ...), the scenario or payload
  (JSON), metrics (JSON), error text and traceback, wall and CPU time, worker, package
  version, time;
- ``meta``: the sweep's configuration (``sweep_toml``, ``spec_json``), package version, schema;
- ``invocations``: every ``searchtrack sweep`` run on the folder (arguments, counts, times,
  and how it ended: ``completed``, ``interrupted (SIGINT)``, ``interrupted (SIGTERM)`` or
  ``failed: ...``; a sweep killed by SIGKILL leaves it empty).

An existing file is checked for what it is before SQLite writes anything to it: the SQLite
header, a size that matches the header (a truncated copy is refused), SQLite's own quick check,
the three tables with their columns and a schema version this code reads. Anything else is a
:class:`~searchtrack.errors.FileFormatError` naming the file; the file is left untouched.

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
SCHEMA_VERSION = 2
"""Version of the layout below. 2 added ``invocations.ended``; a version-1 store is read as it
is and gains the column when a sweep next writes to it."""
SQLITE_HEADER = b"SQLite format 3\x00"
"""The first 16 bytes of every SQLite database file."""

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
    wall_time_s REAL,
    ended TEXT
);
"""

_COLUMNS = {
    "runs": {
        "key",
        "kind",
        "status",
        "labels",
        "payload",
        "metrics",
        "error",
        "traceback",
        "wall_time_s",
        "cpu_time_s",
        "worker",
        "version",
        "finished_at",
    },
    "meta": {"key", "value"},
    "invocations": {
        "id",
        "started_at",
        "finished_at",
        "argv",
        "version",
        "backend",
        "workers",
        "selected",
        "todo",
        "ran",
        "failed",
        "wall_time_s",
    },
}
"""Columns every store has (version 1 on); ``invocations.ended`` is added by migration."""


def check_store_file(path: Path) -> None:
    """Refuse a file that cannot be a whole SQLite database, reading only its header.

    Raises:
        FileFormatError: not an SQLite file, or shorter than its header says (truncated).
    """
    from searchtrack.errors import FileFormatError

    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            header = fh.read(100)
    except OSError as exc:
        raise FileFormatError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if size == 0:
        return  # an empty file is an empty database to SQLite
    if not header.startswith(SQLITE_HEADER):
        raise FileFormatError(f"{path}: not a results store (not an SQLite database)")
    if len(header) < 100:
        raise FileFormatError(f"{path}: not a results store (truncated SQLite header)")
    page_size = int.from_bytes(header[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    pages = int.from_bytes(header[28:32], "big")
    # The page count in the header is valid when its version stamp matches the change counter.
    if header[92:96] == header[24:28] and pages and size < page_size * pages:
        raise FileFormatError(
            f"{path}: results store is truncated ({size} of {page_size * pages} bytes; an "
            "incomplete copy?)"
        )


class ResultStore:
    """Read and append runs of one sweep folder.

    Args:
        path: the folder (``DIR/results.sqlite`` is used) or the database file itself.
        create: create the database if missing (otherwise a missing file is an error).
    """

    def __init__(self, path: str | Path, create: bool = True) -> None:
        from searchtrack.errors import ConfigError, FileFormatError

        path = Path(path)
        self.path = path / DB_NAME if path.suffix != ".sqlite" else path
        existed = self.path.exists()
        if existed and not self.path.is_file():
            raise FileFormatError(f"{self.path}: is a folder, not a results store")
        if not create and not existed:
            raise ConfigError(f"{path}: no results store ({DB_NAME}) in this folder")
        if existed:
            check_store_file(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
        try:
            # Checked before the first write: a foreign or damaged file is never modified.
            fresh = self._check_schema(create) if existed else True
            self.db.execute("PRAGMA journal_mode=WAL")
            # NORMAL in WAL mode: committed transactions survive a process crash (SIGKILL);
            # only an operating-system crash can lose the last ones.
            self.db.execute("PRAGMA synchronous=NORMAL")
            if create:
                self.db.executescript(_SCHEMA)
                self._migrate()
                if fresh:
                    self.set_meta("schema", str(SCHEMA_VERSION))
        except sqlite3.DatabaseError as exc:
            self.db.close()
            raise FileFormatError(f"{self.path}: not a readable results store ({exc})") from None
        except BaseException:
            self.db.close()
            raise

    def _check_schema(self, create: bool) -> bool:
        """Check an existing file before anything is written; True when it holds no tables
        yet (a new store, when ``create``).

        Raises:
            FileFormatError: damaged, another program's database, or a newer schema.
            sqlite3.DatabaseError: SQLite cannot read it at all.
        """
        from searchtrack.errors import FileFormatError

        check = self.db.execute("PRAGMA quick_check(1)").fetchone()
        if check is None or check[0] != "ok":
            raise FileFormatError(
                f"{self.path}: results store is damaged ({check[0] if check else 'no answer'})"
            )
        tables = {
            name for (name,) in self.db.execute("SELECT name FROM sqlite_master WHERE type='table'")
        }
        tables.discard("sqlite_sequence")
        if not tables:
            if not create:
                raise FileFormatError(f"{self.path}: an empty database, not a results store")
            return True
        for table, columns in _COLUMNS.items():
            if table not in tables:
                raise FileFormatError(
                    f"{self.path}: not a searchtrack results store (no table {table!r}; it has "
                    f"{', '.join(sorted(tables))})"
                )
            have = {row[1] for row in self.db.execute(f"PRAGMA table_info({table})")}
            missing = sorted(columns - have)
            if missing:
                shown = ", ".join(missing[:3]) + (", ..." if len(missing) > 3 else "")
                raise FileFormatError(
                    f"{self.path}: not a searchtrack results store (table {table!r} lacks "
                    f"{len(missing)} of its columns: {shown})"
                )
        # No version: a store killed while it was being created (version 1 then).
        version = self.get_meta("schema") or "1"
        if not version.isdigit():
            raise FileFormatError(f"{self.path}: results store of unknown schema {version!r}")
        if int(version) > SCHEMA_VERSION:
            raise FileFormatError(
                f"{self.path}: results store of schema {version}, written by a newer "
                f"searchtrack (this one reads up to schema {SCHEMA_VERSION})"
            )
        return False

    def _migrate(self) -> None:
        """Bring a version-1 store up to :data:`SCHEMA_VERSION` (columns added, none lost)."""
        have = {row[1] for row in self.db.execute("PRAGMA table_info(invocations)")}
        if "ended" not in have:
            with self._transaction():
                self.db.execute("ALTER TABLE invocations ADD COLUMN ended TEXT")
                self.db.execute(
                    "INSERT INTO meta (key, value) VALUES ('schema', ?) "
                    "ON CONFLICT(key) DO UPDATE SET value = excluded.value",
                    (str(SCHEMA_VERSION),),
                )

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

    def stored_since(self, key: str, since: float) -> bool:
        """Whether the run ``key`` was stored at or after the wall-clock time ``since`` [s]."""
        row = self.db.execute("SELECT finished_at FROM runs WHERE key = ?", (key,)).fetchone()
        return row is not None and row[0] >= since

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
                    "labels": self._decode(key, "labels", labels),
                    "payload": self._decode(key, "payload", payload),
                    "metrics": None if metrics is None else self._decode(key, "metrics", metrics),
                    "error": error,
                    "run_wall_time_s": wall,
                    "run_cpu_time_s": cpu,
                    "worker": worker,
                    "version": ver,
                    "finished_at": fin,
                }
            )
        return out

    def _decode(self, key: str, column: str, text: Any) -> dict[str, Any]:
        """A JSON object stored in ``column`` of run ``key`` (anything else: FileFormatError)."""
        from searchtrack.errors import FileFormatError

        try:
            value = json.loads(text)
        except (TypeError, ValueError):
            value = None
        if not isinstance(value, dict):
            raise FileFormatError(f"{self.path}: run {key}: {column} is not a JSON object")
        return value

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

    def end_invocation(
        self, ident: int, ended: str, ran: int, failed: int, wall_time_s: float
    ) -> None:
        """Record how an invocation ended (``completed``, ``interrupted (SIGTERM)``, ...), with
        the runs it stored and failed and its wall time [s].

        Safe to call while an interruption unwinds: a transaction the interruption left open
        (no run of it was committed) is rolled back first.
        """
        if self.db.in_transaction:
            self.db.execute("ROLLBACK")
        with self._transaction():
            self.db.execute(
                "UPDATE invocations SET finished_at = ?, ended = ?, ran = ?, failed = ?, "
                "wall_time_s = ? WHERE id = ?",
                (time.time(), ended, ran, failed, wall_time_s, ident),
            )

    def invocations(self) -> list[dict[str, Any]]:
        """Every recorded invocation, oldest first (one killed by SIGKILL has no
        ``finished_at``)."""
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
