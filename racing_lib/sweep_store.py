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

import fcntl
import json
import os
import sqlite3
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from racing_lib.errors import InputError

__all__ = ["FORMAT", "ResultStore", "StoreError"]

#: What ``meta.format`` says in a store of this layout.
FORMAT = "racing_lib.sweep/1"
#: How long a write waits for a reader's lock before it fails [s].
BUSY_TIMEOUT_S = 60.0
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


def _plain(value: Any) -> Any:
    """NumPy scalars and arrays as plain values; anything else that JSON cannot hold is
    an error (not its text: ``str(np.False_)`` would read back as a true value)."""
    if hasattr(value, "item") and getattr(value, "ndim", None) == 0:
        return value.item()
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"a sweep record holds {type(value).__name__}, not a JSON value")


def _json(values: dict[str, Any]) -> str:
    return json.dumps(values, sort_keys=True, default=_plain)


def _inspect(db: sqlite3.Connection) -> tuple[tuple[str] | None, str]:
    """(the ``meta.format`` row or None, the integrity check's answer) of a database."""
    tables = {row[0] for row in db.execute(
        "SELECT name FROM sqlite_master WHERE type = 'table'")}
    if not {"meta", "records"} <= tables:
        return None, "missing tables"
    found = db.execute("SELECT value FROM meta WHERE name = 'format'").fetchone()
    db.execute("SELECT key, spec, record, error, finished FROM records LIMIT 1")
    return found, db.execute("PRAGMA quick_check").fetchone()[0]


class ResultStore:
    """A sweep's results on disk, appended one record at a time.

    Args:
        path: the SQLite file; created (with its folder) when it does not exist.
        writer: open it to add records (default True): the file must be writable, and
            no other writer may have it open (an advisory lock, ``FILE.lock``). With
            False it is only read, beside a sweep that is writing it.

    Raises:
        StoreError: the file exists but is not a store of this layout, cannot be
            written, or another sweep is writing it (all checked before anything is
            written).
    """

    def __init__(self, path: str | Path, *, writer: bool = True):
        self.path = Path(path)
        self.writer = writer
        self._lock: Any = None
        if writer:
            self._lock = self._take_lock()
        try:
            if not self.path.exists():
                if not writer:
                    raise StoreError(f"{self.path}: no such results file")
                self._create()
            self._check_existing()
            self._db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S)
            if writer:
                self._check_writable()
        except BaseException:
            self._release()
            raise

    def _take_lock(self) -> Any:
        """The advisory lock of the file's one writer, or StoreError if another has it."""
        lock_path = self.path.with_name(self.path.name + ".lock")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            handle = lock_path.open("a")
        except OSError as exc:
            raise StoreError(f"{self.path}: cannot create the results file's lock "
                             f"({exc})") from exc
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            handle.close()
            raise StoreError(f"{self.path}: another sweep is writing to this file; wait "
                             f"for it or use another --out") from exc
        return handle

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.close()  # closing the file releases the lock
            self._lock = None

    def _create(self) -> None:
        """Write a new, empty store: built whole in a scratch file beside it, then
        linked into place, so that a stop leaves either no file or a complete one."""
        scratch = self.path.with_name(f".{self.path.name}.{os.getpid()}.part")
        try:
            db = sqlite3.connect(scratch)
            with db:
                db.executescript("BEGIN;" + _SCHEMA + "COMMIT;")
                db.executemany("INSERT INTO meta VALUES (?, ?)",
                               [("format", FORMAT), ("created", _now())])
            db.close()
            os.link(scratch, self.path)  # fails if someone created it meanwhile
        except FileExistsError:
            pass  # theirs is checked like any existing file
        except (OSError, sqlite3.Error) as exc:
            raise StoreError(f"{self.path}: cannot create the results file ({exc})") from exc
        finally:
            scratch.unlink(missing_ok=True)

    def _check_writable(self) -> None:
        try:
            self._db.execute("BEGIN IMMEDIATE")
            self._db.execute("ROLLBACK")
        except sqlite3.Error as exc:
            self._db.close()
            raise StoreError(f"{self.path}: the results file cannot be written "
                             f"({exc})") from exc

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
            # Statements that only read (query_only): a foreign database is never
            # written. SQLite itself still rolls back the journal of a writer that was
            # killed in a commit, as any reader of the file would.
            db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S)
            try:
                db.execute("PRAGMA query_only = ON")
                found, ok = _inspect(db)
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

    def keys(self, *, errors: bool = True) -> set[str]:
        """The keys of the stored scenarios: all of them, or (``errors=False``) only
        those that finished without an error."""
        query = "SELECT key FROM records" + ("" if errors else " WHERE error IS NULL")
        return {row[0] for row in self._db.execute(query)}

    def add(self, key: str, spec: dict[str, Any], record: dict[str, Any] | None,
            error: str | None = None) -> None:
        """Store one scenario's record (or its error) and commit at once. A key that
        finished is kept as it is (a sweep never computes a finished key twice); a key
        stored with an error is replaced."""
        if not self.writer:
            raise StoreError(f"{self.path}: opened for reading only")
        with self._db:
            self._db.execute(
                "INSERT INTO records VALUES (?, ?, ?, ?, ?) ON CONFLICT(key) DO UPDATE SET "
                "spec = excluded.spec, record = excluded.record, error = excluded.error, "
                "finished = excluded.finished WHERE records.error IS NOT NULL",
                (key, _json(spec), None if record is None else _json(record), error, _now()))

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
        """Close the file (and let another writer have it)."""
        self._db.close()
        self._release()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
