"""The global raceline (Eq. 4) and the projection P (Eq. 5), on a small oval."""

import casadi as ca
import numpy as np
import pytest
from shapes import oval

from racing_lib.params import av21
from racing_lib.raceline import (
    Raceline,
    RacelineError,
    RacelineOptions,
    optimise,
    projection_accuracy,
)

CAR = av21()


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def lines(cache):
    import os

    os.environ["RACING_LIB_CACHE"] = str(cache)
    track = oval()
    return track, optimise(track, CAR, "mincurv"), optimise(track, CAR, "mintime")


def test_mintime_beats_the_centreline_and_mincurv(lines):
    _, mincurv, mintime = lines
    assert mintime.lap_time < mintime.centreline_lap_time
    assert mintime.lap_time <= mincurv.lap_time
    assert mincurv.lap_time < mincurv.centreline_lap_time


def test_the_raceline_uses_the_width_and_stays_inside(lines):
    track, _, mintime = lines
    keep = CAR.width / 2 + 0.5
    n = track.lateral_offset(mintime.x, mintime.y)
    assert n.max() > 3.0 and n.min() < -3.0  # out wide on the straights, in at the apex
    assert track.contains(mintime.x, mintime.y, margin=keep - 0.05).all()
    assert mintime.stats["edge_clearance_m"] >= 0.45


def test_the_mintime_lap_is_a_trajectory_of_the_model(lines):
    # Integrating Eq. 1 with the optimal inputs from each point lands on the next one.
    _, _, mintime = lines
    assert mintime.stats["defect_position_m"] < 0.1
    assert mintime.stats["defect_speed_mps"] < 0.1


def test_xyv_is_the_papers_n_by_4_array(lines):
    _, _, line = lines
    xyv = line.xyv
    assert xyv.shape == (len(line), 4)
    np.testing.assert_allclose(np.hypot(xyv[:, 2], xyv[:, 3]), line.speed)


def test_a_second_call_reads_the_cache_and_a_changed_car_recomputes(lines, cache):
    track, _, mintime = lines
    again = optimise(track, CAR, "mintime")
    assert again.compute_s == 0.0
    assert again.lap_time == pytest.approx(mintime.lap_time, abs=1e-3)
    heavier = optimise(track, CAR.with_(m=CAR.m * 1.2), "mincurv")
    assert heavier.compute_s > 0.0


def test_csv_round_trip(lines, tmp_path):
    _, _, line = lines
    line.to_csv(tmp_path / "line.csv")
    back = Raceline.from_csv(tmp_path / "line.csv")
    assert back.lap_time == pytest.approx(line.lap_time, rel=1e-5)
    np.testing.assert_allclose(back.xyv, line.xyv, atol=1e-5)


def test_three_projection_iterations_are_enough(lines):
    track, _, line = lines
    acc = projection_accuracy(line, track, guess_error=5.0)
    assert acc[1]["max_m"] > 1e-3  # one step is not enough from 5 m off
    assert acc[3]["max_m"] < 1e-6


def test_symbolic_projection_matches_the_numeric_one(lines):
    _, _, line = lines
    x, y, s0 = ca.SX.sym("x"), ca.SX.sym("y"), ca.SX.sym("s0")
    fn = ca.Function("P", [x, y, s0], [line.project(x, y, iterations=3, s_guess=s0)])
    px, py = line.x[10] + 1.0, line.y[10] - 0.5
    numeric = line.project(px, py, iterations=3, s_guess=line.s[10] + 2.0)
    # B-spline interpolant against the cubic spline: the same to a tenth of a millimetre.
    assert float(fn(px, py, line.s[10] + 2.0)) == pytest.approx(float(numeric), abs=1e-4)


def test_casadi_interpolants_follow_the_line(lines):
    _, _, line = lines
    f = line.casadi_functions()
    s = line.s[7] + 0.3
    assert float(f["x"](s)) == pytest.approx(line.position(s)[0], abs=1e-3)
    # Past the end of the lap the heading keeps growing by one turn.
    turn = float(f["heading"](s + line.length)) - float(f["heading"](s))
    assert turn == pytest.approx(2 * np.pi, abs=1e-3)


def test_a_track_narrower_than_the_car_is_refused():
    with pytest.raises(RacelineError, match="narrower than the car"):
        optimise(oval(width=2.5), CAR, "mincurv", cache=False)


def test_an_unknown_method_is_refused():
    with pytest.raises(ValueError, match="method"):
        optimise(oval(), CAR, "fastest")


def test_the_slide_weight_trades_a_little_lap_time_for_less_sliding(lines):
    """A line with slide_weight 1 slides less than the plain minimum-time line (the
    default) and is at most 3 % slower (1.9 % on this oval, all tight turns; 0.5 % on
    the road course); a negative weight is refused."""
    track, _, plain = lines
    smooth = optimise(track, CAR, "mintime", options=RacelineOptions(slide_weight=1.0))
    assert np.sqrt(np.mean(smooth.vy**2)) < np.sqrt(np.mean(plain.vy**2))
    assert plain.lap_time <= smooth.lap_time <= 1.03 * plain.lap_time
    with pytest.raises(ValueError, match="slide_weight"):
        RacelineOptions(slide_weight=-1.0)
