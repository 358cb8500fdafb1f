"""The raceline cache (racing_lib.cache): a cached line equals a fresh one to the last bit,
its key ignores floating-point noise in the track, and a broken entry is never served."""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from shapes import oval

from racing_lib import cache
from racing_lib.params import av21
from racing_lib.raceline import optimise

sys.path.insert(0, str(Path(__file__).resolve().parent))

CAR = av21()
FIELDS = ("x", "y", "s", "t", "speed", "vx", "vy", "n", "heading", "curvature", "inputs",
          "yaw_rate")


@pytest.fixture()
def empty_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RACING_LIB_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _entries(folder: Path) -> list[Path]:
    return sorted((folder / "raceline").glob("*.npz"))


def _same(a, b) -> bool:
    return (all(np.array_equal(getattr(a, k), getattr(b, k)) for k in FIELDS)
            and a.lap_time == b.lap_time and a.stats == b.stats
            and a.centreline_lap_time == b.centreline_lap_time)


def test_store_and_load_give_back_every_bit(tmp_path):
    values = {"x": np.array([0.1 + 0.2, np.pi, -1e-300]), "y": np.array([1.0, 2.0, 3.0])}
    cache.store(tmp_path / "e.npz", values, {"key": "k", "note": "x"})
    arrays, meta = cache.load(tmp_path / "e.npz", key="k")
    assert arrays["x"].tobytes() == values["x"].tobytes()
    assert meta["note"] == "x" and meta["rows"] == 3


def test_store_refuses_arrays_of_different_lengths(tmp_path):
    with pytest.raises(ValueError, match="different lengths"):
        cache.store(tmp_path / "e.npz", {"x": np.zeros(3), "y": np.zeros(4)}, {})


def test_a_fresh_line_and_a_cached_one_agree_to_the_last_bit(empty_cache):
    fresh = optimise(oval(), CAR, "mincurv")
    cached = optimise(oval(), CAR, "mincurv")
    assert fresh.compute_s > 0.0 and cached.compute_s == 0.0
    assert _same(fresh, cached)


def test_the_key_ignores_last_bit_noise_in_the_track_and_sees_a_millimetre():
    track = oval()
    settings = {"method": "mincurv"}

    def key(dx: float) -> str:
        return cache.key({"x": track.x + dx, "y": track.y, "w_left": track.w_left,
                          "w_right": track.w_right}, settings)

    assert key(5.7e-13) == key(0.0)  # the road course moved this much on another BLAS
    assert key(1e-3) != key(0.0)


def test_the_key_changes_with_a_package_version(monkeypatch):
    arrays, settings = {"x": np.arange(4.0)}, {"method": "mincurv"}
    before = cache.key(arrays, settings)
    monkeypatch.setattr(cache, "versions", lambda: {"casadi": "0.0.0"})
    assert cache.key(arrays, settings) != before


def test_the_key_changes_with_the_model_code(tmp_path, monkeypatch):
    """An edit of a model module (here a copy of the sources with one comment added to
    tire.py) gives another key: a cached line is never one of older code."""
    arrays, settings = {"x": np.arange(4.0)}, {"method": "mincurv"}
    before = cache.key(arrays, settings)
    folder = Path(cache.__file__).parent
    for name in cache.MODEL_SOURCES:
        (tmp_path / name).write_bytes((folder / name).read_bytes())
    with (tmp_path / "tire.py").open("a") as f:
        f.write("# an edit\n")
    monkeypatch.setattr(cache, "__file__", str(tmp_path / "cache.py"))
    cache.model_code.cache_clear()
    try:
        assert cache.versions()["model_code"] == cache.model_code()
        assert cache.key(arrays, settings) != before
    finally:
        monkeypatch.undo()
        cache.model_code.cache_clear()
    assert cache.key(arrays, settings) == before


def _cut(path: Path, where: str) -> None:
    data = path.read_bytes()
    if where == "half":
        path.write_bytes(data[: len(data) // 2])
    elif where == "one byte":
        path.write_bytes(data[:-1])
    elif where == "empty":
        path.write_bytes(b"")
    else:  # a flipped byte in the middle of the arrays: the checksum must see it
        middle = len(data) // 2
        path.write_bytes(data[:middle] + bytes([data[middle] ^ 0xFF]) + data[middle + 1:])


@pytest.mark.parametrize("where", ["half", "one byte", "empty", "flipped byte"])
def test_a_broken_entry_is_never_served_but_computed_again(empty_cache, where, caplog):
    fresh = optimise(oval(), CAR, "mincurv")
    (entry,) = _entries(empty_cache)
    _cut(entry, where)
    with caplog.at_level(logging.WARNING, logger="racing_lib.cache"):
        again = optimise(oval(), CAR, "mincurv")
    assert again.compute_s > 0.0, "the broken entry was served"
    assert _same(fresh, again)
    assert any("is bad" in r.getMessage() and entry.name in r.getMessage()
               for r in caplog.records)
    assert cache.load(entry) is not None  # rewritten whole


def test_an_entry_with_fewer_rows_than_its_header_is_refused(tmp_path):
    cache.store(tmp_path / "e.npz", {"x": np.arange(5.0)}, {"key": "k"})
    arrays, meta = cache.load(tmp_path / "e.npz")
    # A well-formed archive of 3 rows under a 5-row header (as a line cut at a row end).
    import json
    header = json.dumps({**meta, "rows": 5})
    np.savez(tmp_path / "e.npz", __header__=np.array(header),
             __checksum__=np.array("0" * 64), x=arrays["x"][:3])
    assert cache.load(tmp_path / "e.npz") is None


def test_an_entry_of_another_key_is_refused(tmp_path):
    cache.store(tmp_path / "e.npz", {"x": np.arange(3.0)}, {"key": "other"})
    assert cache.load(tmp_path / "e.npz", key="mine") is None


def test_a_cache_folder_that_is_a_file_is_named_before_any_work(tmp_path, monkeypatch):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    monkeypatch.setenv("RACING_LIB_CACHE", str(blocker))
    with pytest.raises(cache.CacheError, match="not-a-folder"):
        optimise(oval(), CAR, "mincurv")


def _writer(path: str, rounds: int) -> None:
    for i in range(rounds):
        cache.store(Path(path), {"x": np.full(2000, float(i)), "y": np.arange(2000.0)},
                    {"key": "k"})


@pytest.mark.slow
def test_a_reader_never_sees_half_of_a_rewrite(tmp_path):
    path = tmp_path / "e.npz"
    _writer(str(path), 1)
    writer = mp.get_context("spawn").Process(target=_writer, args=(str(path), 150))
    writer.start()
    reads = 0
    while writer.is_alive() or reads < 20:
        entry = cache.load(path, key="k")
        assert entry is not None, "a read during a rewrite found a broken entry"
        assert len(entry[0]["x"]) == 2000 and len(set(entry[0]["x"])) == 1
        reads += 1
    writer.join()
    assert writer.exitcode == 0


def _optimise_oval(folder: str, queue) -> None:
    os.environ["RACING_LIB_CACHE"] = folder
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from shapes import oval as make_oval

    line = optimise(make_oval(), av21(), "mincurv")
    queue.put((line.compute_s > 0.0, line.lap_time))


@pytest.mark.slow
def test_two_processes_asking_for_one_key_compute_it_once(tmp_path):
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    workers = [ctx.Process(target=_optimise_oval, args=(str(tmp_path), queue))
               for _ in range(2)]
    for w in workers:
        w.start()
    results = [queue.get(timeout=300) for _ in workers]
    for w in workers:
        w.join()
    assert sorted(computed for computed, _ in results) == [False, True]
    assert results[0][1] == results[1][1]


# Wall-clock fields of the CLI's JSON: measured, so they differ from run to run.
TIMINGS = {"solve_ms_median", "solve_ms_p95", "solve_ms_max", "planner_build_s", "compute_s",
           "realtime_factor", "wall_s"}


def _lap_json(capsys, track_csv: Path) -> dict:
    import json

    from racing_lib.cli import main

    status = main(["lap", "--track", str(track_csv), "--raceline", "mincurv", "--json"])
    out, err = capsys.readouterr()
    assert status == 0, err
    return {k: v for k, v in json.loads(out).items() if k not in TIMINGS}


@pytest.mark.slow
def test_a_lap_gives_the_same_json_on_an_empty_cache_and_on_a_warm_one(
        capsys, empty_cache, tmp_path):
    track_csv = tmp_path / "oval.csv"
    oval().to_csv(track_csv)
    cold = _lap_json(capsys, track_csv)
    assert len(_entries(empty_cache)) == 1
    warm = _lap_json(capsys, track_csv)
    assert cold == warm
