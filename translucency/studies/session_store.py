"""The SQLite file a study server keeps its sessions in: open, schema, serialised writes, reads, export.

Both study servers need the same storage: the 2AFC runner (:mod:`translucency.studies.triplets.runner`,
through :class:`~translucency.studies.triplets.runner_sessions.RunnerSessions`) and the editing study's
session log. A :class:`SessionStore` is one SQLite file in WAL mode, opened once per server:

- one connection shared by the server's threads (FastAPI runs plain handlers in a thread pool),
  every use of it under one lock, so a statement never meets another thread's half-done one;
- :meth:`SessionStore.write` runs a function inside ``BEGIN IMMEDIATE ... COMMIT``: writers are
  serialised in the process by the lock and across processes (another server, an export
  reading the file) by SQLite's write lock, waited on for ``timeout_s``; a write is committed
  (and, with ``synchronous="FULL"``, on disk) before the call returns, and an exception rolls it
  back whole;
- :meth:`SessionStore.rows`, :meth:`SessionStore.row` and :meth:`SessionStore.frame` read
  (dicts by column name, or a DataFrame for an export);
- :meth:`SessionStore.add_columns` brings a database written by an older server up to the schema.

Opening errors (``sqlite3.Error``, ``OSError``) are passed on: each server words its own one-line
:class:`~translucency.errors.StudyError` (the runner names ``--db``, the editing study its log).
"""

from __future__ import annotations

import hashlib
import os
import secrets
import sqlite3
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import pandas as pd

__all__ = ["SessionStore", "SYNCHRONOUS_MODES", "hash_secret", "secret_matches"]

#: ``PRAGMA synchronous`` settings a store accepts. Either way a commit is in the WAL before
#: :meth:`SessionStore.write` returns, so a killed server loses nothing acknowledged; FULL also
#: fsyncs each commit (survives power loss, ~5 ms a commit), NORMAL leaves that to the next
#: checkpoint (~0.3 ms a commit).
SYNCHRONOUS_MODES = ("FULL", "NORMAL")

T = TypeVar("T")


class SessionStore:
    """One study server's SQLite file (WAL), shared by its threads.

    Parameters
    ----------
    path : path-like
        The SQLite file; its folder is created when missing.
    schema : str, optional
        SQL script of ``CREATE TABLE IF NOT EXISTS ...`` statements, run on opening (with the
        switch to WAL). Without it nothing is created or changed: a store that only reads (an
        export of a finished study).
    synchronous : {"FULL", "NORMAL"}, default="FULL"
        See :data:`SYNCHRONOUS_MODES` (case-insensitive).
    timeout_s : float, default=30
        How long a write waits for another process's write lock before ``sqlite3.OperationalError``.

    Raises
    ------
    ValueError
        An unknown ``synchronous``.
    sqlite3.Error, OSError
        ``path`` is not (and cannot become) a SQLite file, or cannot be created.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp, SessionStore(Path(tmp) / "s.sqlite",
    ...         "CREATE TABLE IF NOT EXISTS notes (k TEXT PRIMARY KEY, v INTEGER);") as store:
    ...     store.write(lambda db: db.execute("INSERT INTO notes VALUES ('a', 1)").rowcount)
    ...     store.row("SELECT v FROM notes WHERE k = ?", ("a",))
    1
    {'v': 1}
    """

    def __init__(
        self, path: str | os.PathLike, schema: str | None = None, *, synchronous: str = "FULL", timeout_s: float = 30.0
    ) -> None:
        self.path = Path(path)
        sync = str(synchronous).upper()
        if sync not in SYNCHRONOUS_MODES:
            raise ValueError(f"synchronous={synchronous!r}: use full (fsync each commit) or normal")
        if schema is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        # check_same_thread=False: the lock below keeps the threads apart. isolation_level=None:
        # transactions are only the BEGIN/COMMIT of write().
        db = sqlite3.connect(str(self.path), timeout=timeout_s, isolation_level=None, check_same_thread=False)
        try:
            db.execute(f"PRAGMA busy_timeout = {int(timeout_s * 1000)}")
            db.execute(f"PRAGMA synchronous = {sync}")
            if schema is not None:
                db.execute("PRAGMA journal_mode = WAL")
                db.executescript(schema)
        except BaseException:
            db.close()
            raise
        self._db = db
        self._lock = threading.RLock()

    # -- lifetime ---------------------------------------------------------------------------
    def close(self) -> None:
        """Close the connection (a later use raises ``sqlite3.ProgrammingError``)."""
        with self._lock:
            self._db.close()

    def __enter__(self) -> SessionStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- writes -----------------------------------------------------------------------------
    def write(self, fn: Callable[[sqlite3.Connection], T]) -> T:
        """``fn(connection)`` in one immediate transaction, committed before this returns.

        The lock is re-entrant, but a write must not call :meth:`write` again (SQLite has no
        nested ``BEGIN``): do the whole change in ``fn``. Any exception in ``fn`` rolls the
        transaction back and is raised.
        """
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                out = fn(self._db)
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")
            return out

    def add_columns(self, table: str, columns: Mapping[str, str]) -> list[str]:
        """Add to ``table`` those of ``columns`` (name: SQL type) it lacks (a database written by an
        older server); returns the names added."""

        def do(db: sqlite3.Connection) -> list[str]:
            have = {r[1] for r in db.execute(f"PRAGMA table_info({table})")}
            added = [name for name in columns if name not in have]
            for name in added:
                db.execute(f"ALTER TABLE {table} ADD COLUMN {name} {columns[name]}")
            return added

        return self.write(do)

    # -- reads ------------------------------------------------------------------------------
    def rows(self, sql: str, args: Sequence[Any] = ()) -> list[dict[str, Any]]:
        """The rows of a query, each a dict by column name."""
        with self._lock:
            cur = self._db.execute(sql, args)
            names = [d[0] for d in cur.description]
            return [dict(zip(names, r)) for r in cur.fetchall()]

    def row(self, sql: str, args: Sequence[Any] = ()) -> dict[str, Any] | None:
        """The first row of a query as a dict, or None when it has none."""
        with self._lock:
            cur = self._db.execute(sql, args)
            first = cur.fetchone()
            return None if first is None else dict(zip([d[0] for d in cur.description], first))

    def value(self, sql: str, args: Sequence[Any] = ()) -> Any:
        """The first column of the first row of a query (None when it has no row)."""
        with self._lock:
            first = self._db.execute(sql, args).fetchone()
            return None if first is None else first[0]

    def columns(self, table: str) -> list[str]:
        """``table``'s column names in order (empty for a table that does not exist)."""
        with self._lock:
            return [r[1] for r in self._db.execute(f"PRAGMA table_info({table})")]

    def frame(self, sql: str, args: Sequence[Any] = ()) -> pd.DataFrame:
        """A query as a DataFrame (column names and SQLite's types, NULL as None/NaN): a table export."""
        with self._lock:
            return pd.read_sql_query(sql, self._db, params=tuple(args))


def hash_secret(secret: str) -> str:
    """The SHA-256 (hex) stored for a participant's secret (both study servers store only this)."""
    return hashlib.sha256(secret.encode()).hexdigest()


def secret_matches(secret: str, digest: str | None) -> bool:
    """Whether ``secret`` hashes to the stored ``digest``, compared in constant time."""
    return bool(secret) and digest is not None and secrets.compare_digest(hash_secret(secret), digest)
