"""The results store of a scenario sweep: one SQLite file, a row per finished scenario.

Why SQLite rather than Parquet: a sweep appends one small record every few seconds and
may be killed at any moment. SQLite commits each record in its own transaction, so a
killed writer leaves the file as it was before the record or with it, never half of it;
it ships with Python, and a reader can open it while the sweep runs. A Parquet file is
written once and closed: appending a row means a new file per record or rewriting the
whole one.

The file holds two tables:

- ``meta``: ``format`` (:data:`FORMAT`) and ``created`` (the UTC time);
- ``records``: ``key`` (the scenario's key, primary), ``spec`` and ``record`` (JSON),
  ``error`` (the exception's one-line text, or NULL) and ``finished`` (the UTC time).

A file that is not such a store (not SQLite, another program's database, a damaged
file) is refused with a one-line :class:`StoreError`, and never written to.

Example:
    >>> import tempfile
    >>> from pathlib import Path
    >>> store = ResultStore(Path(tempfile.mkdtemp()) / "demo.sqlite")
    >>> store.add("k1", {"seed": 0}, {"passed": True})
    >>> sorted(store.keys()), store.records()[0]["passed"]
    (['k1'], True)
    >>> store.close()
"""

from __future__ import annotations

import json
import sqlite3
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from racing_lib.errors import InputError

__all__ = ["FORMAT", "ResultStore", "StoreError"]

#: What ``meta.format`` says in a store of this layout.
FORMAT = "racing_lib.sweep/1"
_SQLITE_HEADER = b"SQLite format 3\x00"
_SCHEMA = """
CREATE TABLE meta (name TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE records (key TEXT PRIMARY KEY, spec TEXT NOT NULL, record TEXT,
                      error TEXT, finished TEXT NOT NULL);
"""


class StoreError(InputError):
    """The results file cannot be used as a sweep's store; names the file and why."""


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


class ResultStore:
    """A sweep's results on disk, appended one record at a time.

    Args:
        path: the SQLite file; created (with its folder) when it does not exist.

    Raises:
        StoreError: the file exists but is not a store of this layout (checked before
            anything is written).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if self.path.exists():
            self._check_existing()
            self._db = sqlite3.connect(self.path)
        else:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._db = sqlite3.connect(self.path)
            except (OSError, sqlite3.Error) as exc:
                raise StoreError(f"{self.path}: cannot create the results file ({exc})") from exc
            with self._db:
                self._db.executescript(_SCHEMA)
                self._db.executemany("INSERT INTO meta VALUES (?, ?)",
                                     [("format", FORMAT), ("created", _now())])

    def _check_existing(self) -> None:
        """Refuse, without writing, a file that is not one of our stores."""
        where = str(self.path)
        if self.path.is_dir():
            raise StoreError(f"{where}: is a folder, not a sweep's results file")
        try:
            with self.path.open("rb") as f:
                header = f.read(len(_SQLITE_HEADER))
        except OSError as exc:
            raise StoreError(f"{where}: cannot read the results file ({exc})") from exc
        if header != _SQLITE_HEADER:
            raise StoreError(f"{where}: not a sweep's results file (not an SQLite database); "
                             f"refusing to overwrite it")
        try:
            # Read-only: a damaged or foreign database is never touched.
            db = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True)
            try:
                tables = {row[0] for row in db.execute(
                    "SELECT name FROM sqlite_master WHERE type = 'table'")}
                found = (db.execute("SELECT value FROM meta WHERE name = 'format'").fetchone()
                         if "meta" in tables else None)
                if found is not None and "records" in tables:
                    db.execute("SELECT key, spec, record, error, finished FROM records LIMIT 1")
                    ok = db.execute("PRAGMA quick_check").fetchone()[0]
                else:
                    ok = "missing tables"
            finally:
                db.close()
        except sqlite3.Error as exc:
            raise StoreError(f"{where}: damaged results file ({exc}); refusing to "
                             f"overwrite it") from exc
        if found is None:
            raise StoreError(f"{where}: an SQLite database of another program (no "
                             f"racing_lib sweep tables); refusing to overwrite it")
        if found[0] != FORMAT:
            raise StoreError(f"{where}: results of format {found[0]!r}, this library writes "
                             f"{FORMAT!r}; use another --out file")
        if ok != "ok":
            raise StoreError(f"{where}: damaged results file (integrity check: {ok}); "
                             f"refusing to overwrite it")

    def keys(self) -> set[str]:
        """The keys of every stored scenario (finished or failed with an error)."""
        return {row[0] for row in self._db.execute("SELECT key FROM records")}

    def add(self, key: str, spec: dict[str, Any], record: dict[str, Any] | None,
            error: str | None = None) -> None:
        """Store one scenario's record (or its error) and commit at once; a key that is
        already stored is kept as it is (a sweep never computes a finished key twice)."""
        with self._db:
            self._db.execute(
                "INSERT OR IGNORE INTO records VALUES (?, ?, ?, ?, ?)",
                (key, json.dumps(spec, sort_keys=True),
                 None if record is None else json.dumps(record, sort_keys=True, default=str),
                 error, _now()))

    def records(self, keys: set[str] | None = None) -> list[dict[str, Any]]:
        """The stored records (only those of ``keys``, if given), in the order they were
        stored; a failed scenario's record is its spec with ``error`` set."""
        rows = self._db.execute("SELECT key, spec, record, error FROM records ORDER BY rowid")
        out = []
        for key, spec, record, error in rows:
            if keys is not None and key not in keys:
                continue
            entry = json.loads(spec) | (json.loads(record) if record else {})
            out.append(entry | {"key": key, "error": error})
        return out

    def close(self) -> None:
        """Close the file."""
        self._db.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
