"""The racing-lib command: JSON output, exit status 2 with one line for bad input."""

import json

import numpy as np
import pytest

from racing_lib.cli import main


def run(capsys, *args):
    status = main(list(args))
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture
def oval_csv(tmp_path, monkeypatch):
    """The small oval of shapes.py as a CSV file, with a fresh raceline cache."""
    from shapes import oval

    monkeypatch.setenv("RACING_LIB_CACHE", str(tmp_path))
    path = tmp_path / "oval.csv"
    oval().to_csv(path)
    return path


def test_track_json_reports_length_radius_and_widths(capsys):
    status, out, err = run(capsys, "track", "--track", "ims", "--json")
    assert status == 0 and err == ""
    result = json.loads(out)
    assert result["length_m"] == pytest.approx(4023.36, rel=5e-3)
    assert 240 < result["min_radius_m"] < 260
    assert result["width_min_m"] == pytest.approx(15.24, abs=0.01)
    assert result["width_max_m"] == pytest.approx(18.288, abs=0.01)


def test_a_bad_track_file_exits_2_with_one_line_naming_the_row(capsys, tmp_path):
    bad = tmp_path / "bad.csv"
    rows = [f"{100 * i},{0},{5},{5}" for i in range(10)]
    rows[3] = "300,nan,5,5"
    bad.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n")
    status, out, err = run(capsys, "track", "--track", str(bad), "--json")
    assert status == 2 and out == ""
    assert len(err.strip().splitlines()) == 1
    assert "line 5" in err and "y_m" in err and "Traceback" not in err


def test_an_unknown_track_name_exits_2(capsys):
    status, _, err = run(capsys, "track", "--track", "nowhere")
    assert status == 2 and "nowhere" in err


def test_raceline_json_prints_the_contract_fields(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("RACING_LIB_CACHE", str(tmp_path))
    out_csv = tmp_path / "line.csv"
    status, out, err = run(capsys, "raceline", "--track", "ims", "--method", "mincurv",
                           "--out", str(out_csv), "--json")
    assert status == 0, err
    result = json.loads(out)
    for key in ("lap_time_s", "centreline_lap_time_s", "compute_s", "length_m", "v_max_mps",
                "v_min_mps"):
        assert key in result
    assert result["lap_time_s"] < result["centreline_lap_time_s"]
    assert out_csv.is_file() and "minimum-curvature" in err  # progress on stderr
    assert result["braking"] == "tyres"


def test_braking_selects_the_paper_s_model_and_refuses_others(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("RACING_LIB_CACHE", str(tmp_path))
    status, out, err = run(capsys, "raceline", "--track", "ims", "--method", "mincurv",
                           "--braking", "paper", "--json")
    assert status == 0, err
    assert json.loads(out)["braking"] == "paper"
    status, _, err = run(capsys, "raceline", "--track", "ims", "--braking", "abs")
    assert status == 2 and "invalid choice: 'abs'" in err


@pytest.mark.slow
def test_lap_json_prints_the_contract_fields(capsys, oval_csv):
    from shapes import oval

    from racing_lib.cli import STARTS
    from racing_lib.simulation import STARTS as LIBRARY_STARTS

    assert STARTS == LIBRARY_STARTS
    track_csv = oval_csv
    status, out, err = run(capsys, "lap", "--track", str(track_csv), "--cost", "contouring",
                           "--start", "offset", "--raceline", "mincurv", "--json")
    assert status == 0, err
    result = json.loads(out)
    for key in ("lap_time_s", "lap_times_s", "distance_m", "track_limit_violations",
                "collisions", "solver_failures", "solves", "solve_ms_median", "solve_ms_p95"):
        assert key in result
    assert len(result["lap_times_s"]) == 1 and result["track_limit_violations"] == 0
    assert result["distance_m"] > 0.9 * oval().length
    assert "NMPC" in err  # the progress bar on stderr


def test_lap_refuses_zero_laps(capsys):
    status, out, err = run(capsys, "lap", "--track", "ims", "--laps", "0")
    assert status == 2 and out == "" and "--laps" in err


@pytest.mark.slow
def test_race_json_and_animation(capsys, tmp_path, monkeypatch, oval_csv):
    track_csv = oval_csv
    page = tmp_path / "race.html"
    status, out, err = run(capsys, "race", "--track", str(track_csv), "--laps", "1",
                           "--opponents", "1", "--seed", "3", "--animate", str(page), "--json")
    assert status == 0, err
    result = json.loads(out)
    for key in ("lap_times_s", "final_positions", "overtakes", "collisions",
                "track_limit_violations", "solver_failures", "solve_ms_median",
                "solve_ms_p95", "realtime_factor"):
        assert key in result
    assert len(result["final_positions"]) == 2 and len(result["lap_times_s"][0]) == 1
    assert result["horizon_s"] == 1.0 and result["safety"] is False
    assert result["planner"] == "soft" and result["prediction"] == "line"
    assert result["corner_track_limit_violations"] >= 0 and result["violating_plans"] == 0
    assert "brake_steps" not in result
    html = page.read_text()
    assert "<svg" in html and "<script>" in html and "http" not in html.replace(
        "http://www.w3.org/2000/svg", "")  # self-contained: nothing from the network


def test_race_refuses_a_horizon_out_of_range_before_any_work(capsys):
    status, out, err = run(capsys, "race", "--track", "ims", "--laps", "1", "--opponents",
                           "1", "--horizon", "1", "--json")
    assert status == 2 and out == ""
    assert err.strip() == ("racing-lib race: error: --horizon must be between 2 and 100 "
                           "steps, got 1")


def test_race_refuses_the_plan_check_on_the_racecraft_planner_before_any_work(capsys):
    status, out, err = run(capsys, "race", "--track", "ims", "--laps", "1", "--opponents",
                           "1", "--planner", "racecraft", "--safety", "--json")
    assert status == 2 and out == "" and "--safety" in err and "--planner soft" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("command", ["raceline", "race"])
def test_a_negative_slide_weight_exits_2_naming_the_option(capsys, command):
    extra = ("--laps", "1", "--opponents", "1") if command == "race" else ()
    status, out, err = run(capsys, command, "--track", "ims", *extra, "--slide-weight",
                           "-1", "--json")
    assert status == 2 and out == ""
    assert len(err.strip().splitlines()) == 1
    assert "--slide-weight" in err and "slide_weight" in err and "Traceback" not in err


@pytest.mark.slow
def test_bench_json_compares_configurations_on_the_same_run(capsys, monkeypatch, oval_csv):
    track_csv = oval_csv
    from racing_lib import bench

    # The default configuration with interpreted derivatives: compiling them would take
    # minutes in a fresh cache.
    monkeypatch.setitem(bench.CONFIGS, "early", {"ipopt": bench.EARLY_STOP})
    status, out, err = run(capsys, "bench", "--track", str(track_csv), "--configs", "paper",
                           "tuned", "early", "--max-time", "1.0", "--json")
    assert status == 0, err
    result = json.loads(out)
    assert set(result["configurations"]) == {"paper", "tuned", "early"}
    tuned, early = result["configurations"]["tuned"], result["configurations"]["early"]
    assert result["default_configuration"] == "early"
    assert (result["solve_ms_median"], result["solve_ms_p95"]) == (
        early["solve_ms_median"], early["solve_ms_p95"])
    assert "lap_time_vs_tuned_pct" in early and "lap_time_vs_tuned_pct" not in tuned
    assert tuned["steps"] == 25 and sum(tuned["statuses"].values()) == 25
    assert result["missing"] == {}  # the real-time iteration is built (issue 6)
    assert result["speedup_vs_paper"]["paper"] == 1.0


def test_bench_repeat_reports_the_median_of_its_runs(capsys, oval_csv):
    track_csv = oval_csv
    status, out, err = run(capsys, "bench", "--track", str(track_csv), "--configs", "tuned",
                           "--max-time", "1.0", "--repeat", "3", "--json")
    assert status == 0, err
    tuned = json.loads(out)["configurations"]["tuned"]
    runs = [r["solve_ms_p95"] for r in tuned["repeats"]]
    assert len(runs) == 3 and tuned["solve_ms_p95"] == round(float(np.median(runs)), 2)
    status, _, err = run(capsys, "bench", "--configs", "tuned", "--repeat", "0")
    assert status == 2 and "--repeat" in err
