"""Input read as meant (issue 21): every bad input of the racing-lib command exits 2 with
one line naming it before any long work; an internal failure exits 1 naming the step.

Nothing here solves a raceline: ``optimise`` and ``bench.run`` are replaced by stand-ins
that record the call, so a test of bad input also shows the refusal came first.
"""

from __future__ import annotations

import math
import types
from pathlib import Path

import numpy as np
import pytest

from racing_lib import bench, cli, raceline, simulation, track
from racing_lib.cli import StepError, main
from racing_lib.errors import InputError
from racing_lib.params import av21
from racing_lib.simulation import GridError, OpponentSpec, check_grid


class ReachedError(Exception):
    """Raised by the stand-ins: the command got past its checks to the long work."""


@pytest.fixture(autouse=True)
def calls(monkeypatch, tmp_path):
    """The long steps replaced by stand-ins that record their calls and raise ReachedError;
    the cache in a fresh folder."""
    monkeypatch.setenv("RACING_LIB_CACHE", str(tmp_path / "cache"))
    made: list[str] = []

    def fake(name):
        def stand_in(*args, **kwargs):
            made.append(name)
            raise ReachedError(name)
        return stand_in

    monkeypatch.setattr(raceline, "optimise", fake("optimise"))
    monkeypatch.setattr(bench, "run", fake("bench.run"))
    return made


def run(capsys, *args: str) -> tuple[int, str, str]:
    status = main(list(args))
    out, err = capsys.readouterr()
    return status, out, err


def assert_refused(status: int, out: str, err: str, calls: list[str], *parts: str) -> None:
    """Exit 2, nothing on stdout, one line on stderr holding ``parts``, no long work."""
    assert status == 2, err
    assert out == ""
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    for part in parts:
        assert part in err, err
    assert calls == []


def circle_csv(tmp_path: Path, length: float, width: float = 6.0, n: int = 80) -> Path:
    """A CSV file of a circular track ``length`` metres long, ``width`` each side."""
    radius = length / (2 * math.pi)
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    path = tmp_path / f"circle_{length:.0f}.csv"
    rows = [f"{radius * math.cos(p):.4f},{radius * math.sin(p):.4f},{width},{width}"
            for p in phi]
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n")
    return path


# --- numeric options ---------------------------------------------------------------------

BASE = {
    "track": ("--track", "ims"),
    "raceline": ("--track", "ims"),
    "lap": ("--track", "ims"),
    "race": ("--track", "ims", "--laps", "1", "--opponents", "1"),
    "bench": (),
    "sweep": ("--out", "never-written.sqlite"),  # numbers are read before the file opens
}
TRACK_LIMITS = [("--max-track-km", v) for v in ("0", "-5", "inf", "nan", "1001", "１０")] + [
    ("--max-track-points", v) for v in ("3", "1e5", "10000001", "１０")]
BAD_NUMBERS = {
    "track": TRACK_LIMITS,
    "raceline": [("--slide-weight", v) for v in ("nan", "inf", "-inf", "-1", "101", "１２.5",
                                                 "1_0", "")] + TRACK_LIMITS,
    "lap": [("--laps", v) for v in ("0", "-1", "101", "1.5", "１", "٣")] + TRACK_LIMITS,
    "race": [("--laps", v) for v in ("0", "101", "2.5")]
    + [("--opponents", v) for v in ("-1", "6", "１")]
    + [("--seed", v) for v in ("-1", "4294967296", "0.5", "１")]
    + [("--horizon", v) for v in ("1", "101", "２５")]
    + [("--opponent-speed", v) for v in ("0", "-0.5", "1.3", "nan", "inf", "０.９")]
    + [("--slide-weight", v) for v in ("nan", "inf", "-1")] + TRACK_LIMITS,
    "bench": [("--max-time", v) for v in ("-1", "0", "0.01", "0.99", "3601", "inf", "nan",
                                          "1e999", "１")]
    + [("--repeat", v) for v in ("0", "21", "1.5", "nan", "１")] + TRACK_LIMITS,
    "sweep": [("--count", v) for v in ("0", "-1", "10001", "1.5", "１")]
    + [("--workers", v) for v in ("0", "1.5", "１")]
    + [("--horizon", v) for v in ("1", "101")]
    + [("--max-time", v) for v in ("0", "0.5", "3601", "nan")]
    + [("--laps", v) for v in ("0", "101")] + [("--opponents", v) for v in ("0", "6")],
}
CASES = [(c, flag, value) for c, cases in BAD_NUMBERS.items() for flag, value in cases]


@pytest.mark.parametrize(("command", "flag", "value"), CASES)
def test_a_bad_number_exits_2_naming_the_option_before_any_work(
        capsys, calls, command, flag, value):
    """Not finite, out of range, not whole, or not in ASCII digits: refused by name."""
    status, out, err = run(capsys, command, *BASE[command], f"{flag}={value}")  # = for -inf
    assert_refused(status, out, err, calls, f"racing-lib {command}: error: {flag} must be")


def test_every_numeric_option_of_every_subcommand_is_checked_and_tested():
    """No subcommand reads a number with argparse's int or float (which take '１２' and
    'nan'), and every numeric option has bad values in BAD_NUMBERS."""
    parser = cli.build_parser()
    subparsers = next(a for a in parser._actions if a.dest == "command").choices
    assert set(subparsers) == set(BAD_NUMBERS)
    for name, sub in subparsers.items():
        assert all(a.type not in (int, float) for a in sub._actions), name
        checked = {spec.flag for spec in sub.get_default("numbers")}
        assert checked == {flag for flag, _ in BAD_NUMBERS[name]}, name


def test_the_help_states_the_library_limits():
    assert cli.DEFAULT_MAX_TRACK_KM == track.MAX_LENGTH_KM
    assert cli.DEFAULT_MAX_TRACK_POINTS == track.MAX_POINTS


@pytest.mark.parametrize("args", [
    ("bench", "--max-time", "1"),  # the least accepted: 25 control steps
    ("bench", "--max-time", "3600", "--configs", "tuned"),
    ("race", *BASE["race"], "--opponents", "2", "--opponent-speed", "0.85"),
    ("race", *BASE["race"], "--opponents", "2", "--opponent-speed", "0.85", "1.2"),
    ("race", *BASE["race"], "--seed", "4294967295", "--horizon", "100", "--laps", "100"),
    ("raceline", "--track", "ims", "--slide-weight", "0", "--max-track-km", "1000"),
])
def test_numbers_in_range_reach_the_work(capsys, calls, args):
    status, _, err = run(capsys, *args)
    assert status == 1 and "internal error: ReachedError" in err, err
    assert len(calls) == 1


def test_opponent_speeds_one_for_all_or_one_each(capsys, calls):
    status, out, err = run(capsys, "race", *BASE["race"], "--opponents", "3",
                           "--opponent-speed", "0.8", "0.9")
    assert_refused(status, out, err, calls, "--opponent-speed gives 2 fractions for 3 "
                   "opponents")


def test_argparse_errors_are_one_line_too(capsys, calls):
    status, out, err = run(capsys, "race", "--track", "ims", "--laps", "1")
    assert_refused(status, out, err, calls, "required: --opponents",
                   "(see racing-lib race --help)")


def test_bench_refuses_an_unknown_configuration_before_any_work(capsys, calls):
    status, out, err = run(capsys, "bench", "--configs", "paper", "fastest")
    assert_refused(status, out, err, calls, "--configs", "fastest")


# --- track files ---------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["track", "raceline", "lap", "race", "bench"])
def test_dev_zero_as_a_track_exits_2_with_one_line(capsys, calls, command):
    args = ("--track", "/dev/zero") + (("--laps", "1", "--opponents", "1")
                                       if command == "race" else ())
    status, out, err = run(capsys, command, *args)
    assert_refused(status, out, err, calls, "/dev/zero: not a regular file")


def test_a_non_ascii_number_in_the_csv_exits_2_naming_row_and_column(capsys, calls,
                                                                      tmp_path):
    path = circle_csv(tmp_path, 600.0)
    lines = path.read_text().splitlines()
    lines[3] = "１２.5," + lines[3].split(",", 1)[1]
    path.write_text("\n".join(lines) + "\n")
    status, out, err = run(capsys, "raceline", "--track", str(path))
    assert_refused(status, out, err, calls, "line 4, column x_m", "ASCII digits", "U+FF11")


def test_a_reordered_header_is_not_a_mirrored_track(capsys, tmp_path):
    path = circle_csv(tmp_path, 600.0)
    lines = path.read_text().splitlines()
    swapped = ["# y_m,x_m,w_tr_right_m,w_tr_left_m"] + [
        ",".join([f[1], f[0], f[2], f[3]]) for f in (row.split(",") for row in lines[1:])]
    path.write_text("\n".join(swapped) + "\n")
    direct = track.load_csv(circle_csv(tmp_path, 600.0))
    again = track.load_csv(path)
    assert again.direction == direct.direction
    np.testing.assert_allclose(again.centreline, direct.centreline, atol=1e-9)


def test_a_header_naming_an_unknown_column_exits_2_naming_it(capsys, calls, tmp_path):
    path = circle_csv(tmp_path, 600.0)
    path.write_text(path.read_text().replace("w_tr_left_m", "w_left", 1))
    status, out, err = run(capsys, "track", "--track", str(path))
    assert_refused(status, out, err, calls, "line 1: unknown column 'w_left'")


def test_a_track_over_the_length_limit_exits_2_and_the_option_raises_it(capsys, calls,
                                                                        tmp_path):
    path = circle_csv(tmp_path, 50e3, n=400)
    status, out, err = run(capsys, "raceline", "--track", str(path))
    assert_refused(status, out, err, calls, "50 km", "--max-track-km")
    status, out, err = run(capsys, "track", "--track", str(path), "--max-track-km", "60",
                           "--json")
    assert status == 0, err
    assert '"length_m": 5' in out


def test_a_track_with_too_many_points_exits_2_and_the_option_raises_it(capsys, calls,
                                                                       tmp_path):
    path = circle_csv(tmp_path, 600.0, n=80)
    status, out, err = run(capsys, "race", "--track", str(path), "--laps", "1",
                           "--opponents", "1", "--max-track-points", "50")
    assert_refused(status, out, err, calls, "too many points", "--max-track-points")
    status, _, err = run(capsys, "track", "--track", str(path), "--max-track-points", "200")
    assert status == 0, err


def test_a_track_too_narrow_for_the_car_exits_2_before_the_solve(capsys, calls, tmp_path):
    path = circle_csv(tmp_path, 600.0, width=1.2)  # 2.4 m: the car is 1.93 m + margins
    status, out, err = run(capsys, "lap", "--track", str(path))
    assert_refused(status, out, err, calls, "narrower than the car plus margins")


# --- the start grid ----------------------------------------------------------------------


def test_a_race_whose_cars_do_not_fit_exits_2_before_any_work(capsys, calls, tmp_path):
    """Five opponents on a 190 m track used to race, giving final_positions 6, 5, ... 1."""
    path = circle_csv(tmp_path, 190.0)
    status, out, err = run(capsys, "race", "--track", str(path), "--laps", "1",
                           "--opponents", "5")
    assert_refused(status, out, err, calls, "--opponents 5", "does not fit on the 190.0 m "
                   "lap", "opponent 5 starts", "needs 278.")
    status, _, err = run(capsys, "race", "--track", str(path), "--laps", "1",
                         "--opponents", "3")  # 134 m + 4.9 m + 50 m: fits
    assert status == 1 and calls == ["optimise"], err


def test_check_grid_states_the_numbers():
    car = av21()
    check_grid([OpponentSpec(gap=40.0), OpponentSpec(gap=85.0)], 200.0, car)
    check_grid([], 10.0, car)
    with pytest.raises(GridError, match=r"opponent 2 starts 85\.0 m ahead.*needs 139\.9 m"):
        check_grid([OpponentSpec(gap=40.0), OpponentSpec(gap=85.0)], 139.0, car)
    with pytest.raises(GridError, match=r"opponent 2 starts 42 m ahead, 2\.0 m ahead of "
                                        r"opponent 1; cars 4\.9 and 4\.9 m long need 7\.9 m"):
        check_grid([OpponentSpec(gap=40.0), OpponentSpec(gap=42.0)], 500.0, car)
    with pytest.raises(GridError, match="opponent 1 starts -10 m ahead, -10.0 m ahead of "
                                        "the ego car"):
        check_grid([OpponentSpec(gap=-10.0)], 500.0, car)
    with pytest.raises(GridError, match="finite"):
        check_grid([OpponentSpec(gap=math.nan)], 500.0, car)
    assert issubclass(GridError, InputError) and issubclass(GridError, ValueError)


def test_race_refuses_a_grid_that_does_not_fit_before_building_the_planner(monkeypatch):
    """The rule holds in the library: race() checks against the shorter of the raceline
    and the centreline before anything is built."""
    def no_planner(*args, **kwargs):
        raise AssertionError("the planner was built")

    monkeypatch.setattr(simulation, "OvertakingPlanner", no_planner)
    oval = track.load("ims")
    line = types.SimpleNamespace(length=150.0)  # the raceline decides here
    with pytest.raises(GridError, match="150.0 m lap"):
        simulation.race(line, oval, av21(), [OpponentSpec(gap=100.0)])


# --- output paths and the cache ------------------------------------------------------------


@pytest.mark.parametrize(("command", "flag"), [("raceline", "--out"), ("race", "--animate")])
def test_an_output_path_that_cannot_be_written_exits_2_before_any_work(
        capsys, calls, tmp_path, monkeypatch, command, flag):
    extra = ("--laps", "1", "--opponents", "1") if command == "race" else ()
    base = (command, "--track", "ims", *extra, flag)
    missing = tmp_path / "no" / "such" / "out.file"
    assert_refused(*run(capsys, *base, str(missing)), calls, f"{flag} {missing}",
                   "does not exist")
    assert_refused(*run(capsys, *base, str(tmp_path)), calls, "is a folder")
    a_file = tmp_path / "file"
    a_file.write_text("")
    assert_refused(*run(capsys, *base, str(a_file / "out")), calls, "is not a folder")
    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = cli.os.access
    monkeypatch.setattr(cli.os, "access",  # root may write anywhere: pretend it may not
                        lambda p, mode: Path(p) != locked and real_access(p, mode))
    assert_refused(*run(capsys, *base, str(locked / "out")), calls, "not writable")


@pytest.mark.parametrize("command", ["raceline", "lap", "race", "bench"])
def test_a_cache_folder_that_cannot_be_written_exits_2_before_any_work(
        capsys, calls, tmp_path, monkeypatch, command):
    a_file = tmp_path / "not_a_folder"
    a_file.write_text("")
    args = (command, *BASE[command])
    for cache in (a_file, a_file / "below"):
        monkeypatch.setenv("RACING_LIB_CACHE", str(cache))
        assert_refused(*run(capsys, *args), calls, "raceline cache", "$RACING_LIB_CACHE")


def test_a_cache_folder_yet_to_be_made_or_not_used_is_fine(capsys, calls, tmp_path,
                                                          monkeypatch):
    monkeypatch.setenv("RACING_LIB_CACHE", str(tmp_path / "new" / "deeper"))
    assert run(capsys, "raceline", "--track", "ims")[0] == 1  # reached the solve
    a_file = tmp_path / "file"
    a_file.write_text("")
    monkeypatch.setenv("RACING_LIB_CACHE", str(a_file))
    assert run(capsys, "raceline", "--track", "ims", "--no-cache")[0] == 1
    assert calls == ["optimise", "optimise"]


# --- exit status: bad input 2, internal failure 1 --------------------------------------------


def test_a_failed_solve_exits_1_naming_the_step(capsys, monkeypatch):
    def fails(*args, **kwargs):
        raise raceline.RacelineError("IPOPT stopped:\nRestoration_Failed")

    monkeypatch.setattr(raceline, "optimise", fails)
    status, out, err = run(capsys, "raceline", "--track", "ims")
    assert status == 1 and out == ""
    assert err.strip() == ("racing-lib raceline: raceline: internal error: RacelineError: "
                           "IPOPT stopped: Restoration_Failed")


@pytest.mark.parametrize(("error", "status"), [
    (ZeroDivisionError("float division by zero"), 1),
    (ValueError("a bug deep in the planner"), 1),  # not input: raised by the work
    (IndexError("index -1 is out of bounds"), 1),
    (GridError("race: the start grid does not fit"), 2),  # input, found by the library
    (track.TrackError("x.csv: line 3: bad"), 2),
])
def test_errors_in_the_work_are_told_apart(capsys, monkeypatch, error, status):
    def fails(*args, **kwargs):
        raise error

    monkeypatch.setattr(bench, "run", fails)
    got, out, err = run(capsys, "bench", "--configs", "tuned")
    assert got == status and out == "" and len(err.strip().splitlines()) == 1
    assert ("bench: internal error: " in err) == (status == 1)
    assert "Traceback" not in err


def test_debug_raises_the_error_again(capsys, monkeypatch):
    def fails(*args, **kwargs):
        raise raceline.RacelineError("solve failed")

    monkeypatch.setattr(raceline, "optimise", fails)
    with pytest.raises(StepError) as info:
        main(["--debug", "raceline", "--track", "ims"])
    assert isinstance(info.value.__cause__, raceline.RacelineError)
    with pytest.raises(track.TrackError, match="/dev/zero"):
        main(["--debug", "track", "--track", "/dev/zero"])
