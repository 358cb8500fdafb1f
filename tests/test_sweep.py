"""racing_lib.sweep and its store: stable keys, one-line errors, exact bounds, a results
file that is never overwritten when it is not ours, and sweeps on a 2-worker LocalCluster
that store every record, survive a killed worker and compute nothing twice."""

import json
import os
import re
import shutil
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from racing_lib import sweep
from racing_lib.sweep import ScenarioSpec, SweepError, totals, upper_bound
from racing_lib.sweep_cli import KINDS, read_seeds, read_settings
from racing_lib.sweep_store import ResultStore, StoreError

ROOT = Path(__file__).resolve().parents[1]
CLUB = str(ROOT / "examples/tracks/club.csv")
# Short scenarios (10 control steps) on the club track's quick minimum-curvature line.
SHORT = {"method": "mincurv", "max_time": 0.4}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """One raceline cache for the module's sweeps (the workers inherit it)."""
    folder = tmp_path_factory.mktemp("cache")
    old = os.environ.get("RACING_LIB_CACHE")
    os.environ["RACING_LIB_CACHE"] = str(folder)
    yield folder
    if old is None:
        os.environ.pop("RACING_LIB_CACHE")
    else:
        os.environ["RACING_LIB_CACHE"] = old


def test_keys_are_stable_and_follow_what_decides_the_outcome(tmp_path):
    a = ScenarioSpec(seed=3, index=2)
    assert a.key() == ScenarioSpec(seed=3, index=2).key()
    assert a.key() != ScenarioSpec(seed=4, index=2).key()
    assert a.key() != ScenarioSpec(seed=3, index=2, nmpc={"horizon": 20}).key()
    # A CSV track by its content, not its path.
    copy = tmp_path / "club.csv"
    shutil.copy(CLUB, copy)
    assert ScenarioSpec(track=CLUB).key() == ScenarioSpec(track=str(copy)).key()
    copy.write_text(copy.read_text() + "\n# changed\n")
    assert ScenarioSpec(track=CLUB).key() != ScenarioSpec(track=str(copy)).key()
    assert ScenarioSpec.from_dict(a.to_dict()) == a
    # Fields at their defaults stay out of the key: a field added later keeps old keys.
    assert ScenarioSpec(drafting=True).key() == ScenarioSpec().key()
    assert ScenarioSpec(drafting=False).key() != ScenarioSpec().key()
    assert ScenarioSpec(max_time=30).key() == ScenarioSpec(max_time=30.0).key()
    # What is hashed, pinned: a change here changes every stored key (bump SPEC_VERSION).
    assert a.key_payload() == {"spec": {"seed": 3, "index": 2, "track": "road"}, "format": 1}


@pytest.mark.parametrize(("spec", "message"), [
    (ScenarioSpec(kind="slalom"), "scenario kind must be one of passing, slipstream, race, racing"),
    (ScenarioSpec(seed=-1), "scenario seed must be a whole number >= 0"),
    (ScenarioSpec(kind="racing", index=2), "a racing scenario has one per seed: index 0"),
    (ScenarioSpec(nmpc={"horizont": 20}), "horizont not a field of NMPCOptions"),
    (ScenarioSpec(track="nowhere.csv"), "no built-in track or file named 'nowhere.csv'"),
    (ScenarioSpec(max_time=0.0), "max_time must be in (0, 3600] s"),
])
def test_a_spec_that_cannot_run_gets_a_one_line_error(spec, message):
    with pytest.raises(SweepError, match=message.replace("(", r"\(").replace(")", r"\)")) as e:
        spec.check()
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(("make", "message"), [
    (lambda folder: ScenarioSpec(nmpc={"horizon": 1}), "horizon >= 2"),
    (lambda folder: ScenarioSpec(track=str(folder / "bad.csv")), "bad.csv"),
])
def test_bad_settings_are_found_before_any_cluster_starts(tmp_path, make, message):
    (tmp_path / "bad.csv").write_text("x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,5,five\n")
    with ResultStore(tmp_path / "s.sqlite") as store, pytest.raises(SweepError,
                                                                    match=message) as e:
        sweep.execute([make(tmp_path)], store, scheduler="tcp://127.0.0.1:1",
                      progress=False)
    assert "\n" not in str(e.value) and "scheduler" not in str(e.value)


def test_the_cli_kinds_are_the_library_kinds_and_seeds_read_as_written():
    assert KINDS == sweep.KINDS
    assert read_seeds(["0-3", "7,9", "2"]) == [0, 1, 2, 3, 7, 9]
    with pytest.raises(ValueError, match="not a range"):
        read_seeds(["5-2"])


@pytest.mark.parametrize(("extra", "message"), [
    (["--racecraft", "brake_fraction=2"], "--racecraft: RacecraftOptions.brake_fraction must "
                                          "be in (0, 1], got 2"),
    (["--racecraft", "brake_fractoin=0.9"], "--racecraft: .*brake_fractoin"),
    (["--racecraft", "brake_fraction"], "--racecraft: 'brake_fraction' is not NAME=VALUE"),
    (["--planner", "soft", "--racecraft", "short_follow=false"],
     "--racecraft: give --planner racecraft too"),
])
def test_bad_racecraft_settings_get_one_line_before_any_work(tmp_path, capsys, extra, message):
    from racing_lib.cli import main

    args = ["sweep", "--out", str(tmp_path / "s.sqlite"), "--planner", "racecraft", *extra]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert re.search(message.replace("(", r"\(").replace("]", r"\]"), err), err
    assert err.count("\n") == 1 and not (tmp_path / "s.sqlite").exists()


def test_racecraft_settings_read_as_written():
    assert read_settings(["brake_fraction=0.9", "guard_steps=3", "short_follow=False"],
                         "--racecraft") == {"brake_fraction": 0.9, "guard_steps": 3,
                                            "short_follow": False}


def test_the_upper_bound_is_the_exact_one_sided_clopper_pearson_bound():
    # With no event the bound is 1 - alpha^(1/n) in closed form.
    for n in (20, 60, 300):
        assert upper_bound(0, n) == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-9)
    assert round(upper_bound(0, 20), 3) == 0.139 and upper_bound(0, 300) < 0.01
    assert upper_bound(3, 3) == 1.0 and upper_bound(0, 0) == 1.0
    assert upper_bound(1, 20) > upper_bound(0, 20)


def test_totals_count_scenarios_with_events_and_leave_errors_out():
    base = {"passed": True, "collisions": 0, "track_limit_violations": 0,
            "corner_track_limit_violations": 0, "solver_failures": 0, "solves": 10,
            "solve_ms_median": 20.0, "solve_ms_p95": 40.0, "error": None}
    records = [base, base | {"collisions": 2, "passed": False},
               base | {"corner_track_limit_violations": 3}, {"error": "RuntimeError: x"}]
    t = totals(records)
    assert (t["scenarios"], t["errors"], t["passed"], t["collisions"]) == (3, 1, 2, 2)
    assert t["collision_scenarios"] == 1 and t["collision_rate"] == round(1 / 3, 4)
    assert t["track_limit_scenarios"] == 1
    assert t["collision_rate_upper95"] == round(upper_bound(1, 3), 4)


def test_the_store_keeps_a_finished_key_replaces_an_error_and_reopens(tmp_path):
    import numpy as np

    path = tmp_path / "s.sqlite"
    with ResultStore(path) as store:
        store.add("a", {"seed": 0}, {"passed": np.True_, "closest_m": np.float64(1.5)})
        store.add("a", {"seed": 0}, {"passed": False})  # a finished key is never replaced
        store.add("b", {"seed": 1}, None, "RuntimeError: boom")
        assert store.keys() == {"a", "b"} and store.keys(errors=False) == {"a"}
        store.add("b", {"seed": 1}, {"passed": False})  # an error is replaced by a record
    with ResultStore(path, writer=False) as store:
        first, second = store.records()
        assert first["passed"] is True and first["closest_m"] == 1.5 and not first["error"]
        assert second["seed"] == 1 and second["error"] is None and second["passed"] is False
        with pytest.raises(StoreError, match="opened for reading only"):
            store.add("c", {}, {})


def test_a_second_writer_is_refused_and_a_reader_is_not(tmp_path):
    path = tmp_path / "s.sqlite"
    with ResultStore(path) as store:
        store.add("a", {"seed": 0}, {"passed": True})
        with pytest.raises(StoreError, match="another sweep is writing to this file"):
            ResultStore(path)
        with ResultStore(path, writer=False) as reader:
            assert reader.keys() == {"a"}
    with ResultStore(path) as again:  # the first writer closed it: free again
        assert again.keys() == {"a"}
    assert not list(tmp_path.glob(".*.part"))  # no scratch file left behind
    with pytest.raises(StoreError, match="no such results file"):
        ResultStore(tmp_path / "missing.sqlite", writer=False)


def _foreign_database(path: Path) -> None:
    db = sqlite3.connect(path)
    with db:
        db.execute("CREATE TABLE songs (title TEXT)")
    db.close()


def _other_format(path: Path) -> None:
    with ResultStore(path):
        pass
    db = sqlite3.connect(path)
    with db:
        db.execute("UPDATE meta SET value = 'someone.else/9' WHERE name = 'format'")
    db.close()


def _truncated(path: Path) -> None:
    with ResultStore(path) as store:
        for i in range(200):
            store.add(f"k{i}", {"seed": i}, {"passed": True, "pad": "x" * 500})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])


@pytest.mark.parametrize(("make", "message"), [
    (lambda p: p.write_text("seed,passed\n0,True\n"), "not an SQLite database"),
    (_foreign_database, "an SQLite database of another program"),
    (_other_format, "results of format 'someone.else/9'"),
    (_truncated, "damaged results file"),
])
def test_a_foreign_or_damaged_results_file_is_refused_and_left_as_it_was(tmp_path, make,
                                                                          message):
    path = tmp_path / "results.sqlite"
    make(path)
    before = path.read_bytes()
    with pytest.raises(StoreError, match=message) as e:
        ResultStore(path)
    assert "\n" not in str(e.value) and str(path) in str(e.value)
    assert path.read_bytes() == before


def test_a_scheduler_that_does_not_answer_gets_one_line_and_exit_2(tmp_path, cache):
    command = [sys.executable, "-m", "racing_lib.cli", "sweep", "--track", CLUB,
               "--method", "mincurv", "--count", "1", "--out", str(tmp_path / "s.sqlite"),
               "--scheduler", "tcp://127.0.0.1:1"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        done.stderr.strip()] and "--scheduler tcp://127.0.0.1:1: no Dask scheduler answers" \
        in done.stderr


@pytest.mark.slow
def test_a_worker_reuses_its_planner_and_gets_the_record_of_a_fresh_one(cache):
    from racing_lib import params, raceline
    from racing_lib.nmpc import NMPCOptions
    from racing_lib.simulation import overtake_scenarios, run_overtake
    from racing_lib.track import load

    spec = ScenarioSpec(track=CLUB, index=1, **(SHORT | {"max_time": 1.0}))
    first, again = sweep.run(spec), sweep.run(spec)  # the second on the kept NLPs
    assert first["build_s"] > 0 and again["build_s"] == 0.0
    track = load(CLUB)
    line = raceline.optimise(track, params.av21(), "mincurv")
    fresh = run_overtake(line, track, params.av21(), overtake_scenarios(2, line)[1],
                         NMPCOptions(max_opponents=1), max_time=1.0)
    for key in ("passed", "collisions", "track_limit_violations", "solver_failures",
                "side_switches"):
        assert first[key] == again[key] == fresh[key], key
    assert first["closest_m"] == again["closest_m"] == round(fresh["closest_m"], 2)


@pytest.fixture(scope="module")
def client(cache):
    """A LocalCluster of 2 single-threaded worker processes, as the sweep starts one."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as c:
        yield c


@pytest.mark.slow
def test_two_workers_store_four_records_and_a_rerun_computes_nothing(tmp_path, client):
    specs = sweep.scenarios("passing", tracks=[CLUB], seeds=[0], count=4, **SHORT)
    path = tmp_path / "s.sqlite"
    seen = []
    with ResultStore(path) as store:
        done = sweep.execute(specs, store, client=client, progress=False,
                             on_record=seen.append)
    assert (done.computed, done.skipped, len(done.records), len(seen)) == (4, 0, 4, 4)
    assert sorted(r["index"] for r in done.records) == [0, 1, 2, 3]
    assert all(r["error"] is None and r["solves"] == 10 for r in done.records)
    with ResultStore(path) as store:  # a new sweep of the same specs: no cluster, no run
        again = sweep.execute(specs, store, progress=False)
    assert (again.computed, again.skipped, again.startup_s) == (4 - 4, 4, 0.0)
    assert [r["key"] for r in again.records] == [r["key"] for r in done.records]


@pytest.mark.slow
def test_a_killed_worker_loses_no_record(tmp_path, client):
    specs = sweep.scenarios("passing", tracks=[CLUB], seeds=[1], count=6,
                            **(SHORT | {"max_time": 1.0}))
    pids = list(client.run(os.getpid).values())
    killed = []

    def kill_one(record):  # at the first record, the other worker is busy with its own
        if not killed:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

    with ResultStore(tmp_path / "s.sqlite") as store:
        done = sweep.execute(specs, store, client=client, progress=False,
                             on_record=kill_one)
        stored = store.records()
    assert killed and done.computed == 6 and len(stored) == 6
    assert all(r["error"] is None for r in stored), [r["error"] for r in stored]
    assert totals(stored)["scenarios"] == 6
    client.wait_for_workers(2, timeout=60)  # the nanny restarts the killed worker


def _fail_index_one() -> None:
    """On a worker: make scenario index 1 raise (run() looked up at call time)."""
    import racing_lib.sweep as module

    original = module.__dict__.setdefault("_original_run", module.run)

    def failing(spec):
        if spec.index == 1:
            raise RuntimeError("boom\non two lines")
        return original(spec)

    module.run = failing


def _restore_run() -> None:
    import racing_lib.sweep as module

    module.run = module.__dict__.pop("_original_run", module.run)


@pytest.mark.slow
def test_a_scenario_that_raises_is_stored_with_its_error_and_the_sweep_goes_on(tmp_path,
                                                                              client):
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    client.run(_fail_index_one)
    try:
        specs = sweep.scenarios("passing", tracks=[CLUB], seeds=[2], count=2, **SHORT)
        with ResultStore(tmp_path / "s.sqlite") as store:
            done = sweep.execute(specs, store, client=client, progress=False)
            assert store.keys(errors=False) == {specs[0].key()}
    finally:
        client.run(_restore_run)
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    by_index = {r["index"]: r for r in done.records}
    assert by_index[0]["error"] is None
    assert by_index[1]["error"] == "RuntimeError: boom on two lines"
    assert json.dumps(totals(done.records))  # plain JSON values
    assert totals(done.records)["errors"] == 1 and done.computed == 2
    with ResultStore(tmp_path / "s.sqlite") as store:  # retried, with the real run()
        again = sweep.execute(specs, store, client=client, progress=False,
                              retry_errors=True)
    assert again.computed == 1 and totals(again.records)["errors"] == 0


@pytest.mark.slow
def test_the_slipstream_kind_races_the_same_car_and_drafting_can_be_switched_off(cache):
    towed = sweep.run(ScenarioSpec(kind="slipstream", track=CLUB, **SHORT))
    still = sweep.run(ScenarioSpec(kind="slipstream", track=CLUB, drafting=False, **SHORT))
    assert towed["opponent_speed_fraction"] == 1.0 and 20 <= towed["gap_m"] <= 60
    assert towed["alpha_cd_min"] <= 1.0 and still["alpha_cd_min"] == 1.0
    assert towed["collisions"] == 0 and towed["start_s"] == still["start_s"]


@pytest.mark.slow
def test_the_race_kind_drives_its_laps_against_seeded_opponents(cache):
    record = sweep.run(ScenarioSpec(kind="race", track=CLUB, method="mincurv", laps=1,
                                    opponents=1))
    assert len(record["lap_times_s"][0]) == 1 and len(record["final_positions"]) == 2
    assert record["passed"] == (record["final_positions"][0] == 1)
    # The opponent starts ahead: the ego car finishes first if it passed it once more
    # than it was passed.
    assert record["passed"] == (record["overtakes"] - record["passed_by"] == 1)
    assert record["solves"] > 500
