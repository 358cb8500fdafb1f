"""The on-disk cache of computed racelines: entries that cannot lie.

A raceline takes seconds to minutes to compute, so :func:`racing_lib.raceline.optimise`
keeps each one on disk. An entry must give back exactly what a fresh computation gives,
and never something else:

- **The key** is a hash of the track rounded to :data:`KEY_RESOLUTION_M`, the car, the
  method, the options, the versions of racing_lib, CasADi, NumPy and SciPy, and the
  sources of the model's modules (:data:`MODEL_SOURCES`). Rounding makes the key
  independent of last-bit differences in how the track was built (another CPU's BLAS
  kernel moved the built-in road course by 6e-13 m); the versions make an upgrade
  compute afresh, and the sources a change of the model's code, even one that moves
  only the last bits of the line (a closed loop amplifies them).
- **An entry** is one ``.npz`` file of full-precision arrays, a JSON header and a SHA-256
  checksum of both, so a cached line equals the fresh one to the last bit.
- **Writes are atomic**: a ``.part`` file in the same folder, then a rename, so a reader
  sees the old entry or the new one, never half of one.
- **Computations of one key are serialised** by an advisory lock file
  (:func:`locked`): a second process waits for the first and then reads its entry.
- **Every read is checked** (readable archive, the expected arrays, row count, checksum,
  key); a bad entry is reported with a warning, removed, and computed again.

Example:
    >>> import numpy as np, tempfile
    >>> from pathlib import Path
    >>> path = Path(tempfile.mkdtemp()) / "demo.npz"
    >>> store(path, {"x": np.arange(3.0)}, {"key": "demo"})
    >>> load(path, key="demo")[0]["x"].tolist()
    [0.0, 1.0, 2.0]
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import os
import tempfile
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from racing_lib.errors import InputError

log = logging.getLogger(__name__)

#: Entry layout version: bump when the stored arrays or their meaning change.
FORMAT = 3
#: Resolution of the track geometry in the key [m]: far above floating-point noise
#: (1e-12 m), far below any change of a track that matters (1 mm).
KEY_RESOLUTION_M = 1e-6

__all__ = ["FORMAT", "KEY_RESOLUTION_M", "MODEL_SOURCES", "CacheError", "cache_dir",
           "check_writable", "key", "load", "locked", "model_code", "store", "versions"]


class CacheError(InputError):
    """The cache folder cannot be used (not a folder, not writable); names the path."""


def cache_dir() -> Path:
    """Where racelines are cached: ``$RACING_LIB_CACHE``, else ``$XDG_CACHE_HOME/racing_lib``
    (``~/.cache/racing_lib`` by default)."""
    root = os.environ.get("RACING_LIB_CACHE")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "racing_lib"


def check_writable(folder: Path | None = None) -> Path:
    """The cache folder, created if missing; :class:`CacheError` naming it if it cannot
    hold entries (a file in its place, no write permission). Call it before long work."""
    folder = Path(folder) if folder is not None else cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CacheError(f"raceline cache folder {folder} cannot be created: "
                         f"{err.strerror or err}") from err
    if not folder.is_dir():
        raise CacheError(f"raceline cache folder {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise CacheError(f"raceline cache folder {folder} is not writable")
    return folder


#: The modules whose code computes a raceline: their sources are part of every key, so
#: that a change of the model (even one that only moves the last bits) computes afresh.
MODEL_SOURCES = ("_ops.py", "params.py", "tire.py", "vehicle.py", "track.py", "raceline.py")


@functools.cache
def model_code() -> str:
    """The SHA-256 (16 hex digits) of the sources of :data:`MODEL_SOURCES`."""
    digest = hashlib.sha256()
    folder = Path(__file__).parent
    for name in MODEL_SOURCES:
        digest.update(name.encode() + b"\0" + (folder / name).read_bytes())
    return digest.hexdigest()[:16]


def versions() -> dict[str, str]:
    """The versions of the packages a raceline depends on, and the hash of the model's
    code (:func:`model_code`): part of every key."""
    import casadi
    import scipy

    from racing_lib import __version__

    return {"racing_lib": __version__, "casadi": casadi.__version__,
            "numpy": np.__version__, "scipy": scipy.__version__, "model_code": model_code()}


def key(arrays: Mapping[str, np.ndarray], settings: Mapping[str, Any]) -> str:
    """A stable 24-hex-digit key of geometry ``arrays`` [m] rounded to
    :data:`KEY_RESOLUTION_M` and JSON-able ``settings`` (plus :func:`versions`)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        grid = np.rint(np.asarray(arrays[name], dtype=float) / KEY_RESOLUTION_M)
        h.update(name.encode())
        h.update(grid.astype(np.int64).tobytes())
    payload = {"settings": settings, "versions": versions(), "format": FORMAT}
    h.update(json.dumps(payload, sort_keys=True, default=str).encode())
    return h.hexdigest()[:24]


def _checksum(arrays: Mapping[str, np.ndarray], header: str) -> str:
    h = hashlib.sha256(header.encode())
    for name in sorted(arrays):
        value = np.ascontiguousarray(arrays[name], dtype=float)
        h.update(name.encode())
        h.update(str(value.shape).encode())
        h.update(value.tobytes())
    return h.hexdigest()


def store(path: Path, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> None:
    """Write one entry atomically: full-precision ``arrays`` (float64) and a JSON ``meta``
    header, with their checksum. The rows of every array must agree."""
    path = Path(path)
    rows = {np.shape(a)[0] for a in arrays.values()}
    if len(rows) != 1:
        raise ValueError(f"cache entry {path.name}: arrays of different lengths {rows}")
    header = json.dumps({**meta, "rows": rows.pop(), "format": FORMAT}, sort_keys=True,
                        default=str)
    data = {name: np.asarray(a, dtype=float) for name, a in arrays.items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, part = tempfile.mkstemp(prefix=path.name + ".", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, __header__=np.array(header), __checksum__=np.array(
                _checksum(data, header)), **data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(part, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(part)
        raise


def _read(path: Path, key_expected: str | None) -> tuple[dict[str, np.ndarray], dict]:
    """The entry's arrays and header; ValueError saying what is wrong with it."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            data = {name: archive[name] for name in archive.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as err:
        raise ValueError(f"unreadable ({type(err).__name__}: {err})") from err
    try:
        header = str(data.pop("__header__"))
        checksum = str(data.pop("__checksum__"))
        meta = json.loads(header)
    except (KeyError, ValueError) as err:
        raise ValueError("no header or checksum") from err
    if meta.get("format") != FORMAT:
        raise ValueError(f"format {meta.get('format')}, expected {FORMAT}")
    if key_expected is not None and meta.get("key") != key_expected:
        raise ValueError(f"key {meta.get('key')!r}, expected {key_expected!r}")
    if any(np.shape(a)[:1] != (meta.get("rows"),) for a in data.values()):
        raise ValueError(f"row counts differ from the header's {meta.get('rows')}")
    if _checksum(data, header) != checksum:
        raise ValueError("checksum mismatch")
    return data, meta


def load(path: Path, *, key: str | None = None,
         required: tuple[str, ...] = ()) -> tuple[dict[str, np.ndarray], dict] | None:
    """The entry at ``path`` as (arrays, meta), or None when there is none or it is bad.

    A bad entry (truncated, cut mid-way, wrong key, checksum mismatch, an array of
    ``required`` missing, a non-finite value) is logged as a warning naming the file and
    removed, so the caller computes it again. Never raises for a bad file.
    """
    path = Path(path)
    if not path.is_file():
        return None
    try:
        data, meta = _read(path, key)
        missing = [name for name in required if name not in data]
        if missing:
            raise ValueError(f"no array {missing[0]!r}")
        if not all(np.all(np.isfinite(a)) for a in data.values()):
            raise ValueError("non-finite values")
    except ValueError as err:
        log.warning("raceline cache entry %s is bad (%s): computing it again", path, err)
        with contextlib.suppress(OSError):
            path.unlink()
        return None
    return data, meta


@contextlib.contextmanager
def locked(path: Path) -> Iterator[None]:
    """Hold an exclusive advisory lock on ``path``'s ``.lock`` file while computing its
    entry: a second process asking for the same key waits here, then finds the entry.
    Where ``fcntl`` is missing (Windows) it does not lock: both processes compute, and
    the atomic rename keeps the entry whole."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    lock_path = Path(path).with_suffix(".lock")
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
