"""The terminal cornering rows: the outside edges' curvature, the drift a bend past the
horizon forces on a car at its lateral limit, and the rows in the racecraft NLP."""

import numpy as np
import pytest

from racing_lib import cornering
from racing_lib.nmpc import NMPCOptions, Opponent, Planner, predict_along
from racing_lib.params import av21
from racing_lib.sides import RacecraftOptions
from racing_lib.simulation import start_state

CAR = av21()


def test_the_outside_edge_of_a_left_hand_bend_curves_less_than_its_centreline(oval_mincurv):
    """On the counter-clockwise oval (bends of radius 40 m, 6 m to each edge) the right
    edge curves at 1 / 46 mid-bend, 0 on the straights; the left row stays at the trace
    of the spline's wiggle where straight meets bend (the centreline's curvature dips to
    -0.003 there)."""
    track, line = oval_mincurv
    right, left = cornering.outside_curvatures(line, track)
    s_track = np.asarray(track.project(line.x, line.y)[0])
    kappa = np.interp(s_track, track.s, track.curvature)
    mid_bend = kappa > 0.024
    assert mid_bend.sum() > 10
    assert np.median(right[mid_bend]) == pytest.approx(1 / 46, rel=0.01)
    assert right[np.abs(kappa) < 1e-4].max() < 1e-4
    assert left.max() < 3e-3 and np.median(left) == 0.0


def test_the_approach_to_the_edge_is_the_closing_and_the_excess_integrated():
    t, J = 1.5, cornering.SAMPLES
    # Parallel to the edge, below the limit: the car turns away (x < 0 throughout).
    assert max(cornering.approach(0.0, 40.0, [0.01] * J, 20.0, 0.0, t)) < 0.0
    # A constant excess e drifts e t^2 / 2.
    x = cornering.approach(0.0, 50.0, [0.01] * J, 23.0, 0.0, t)
    times = t / J * np.arange(1, J + 1)
    assert x == pytest.approx(2.0 * times**2 / 2)
    # Closing at u with spare grip a: the peak is u^2 / (2 a), reached at u / a.
    u, spare = 6.0, 8.0
    x = cornering.approach(u, 50.0, [0.0] * J, spare, 0.0, t)
    assert max(x) == pytest.approx(u**2 / (2 * spare), rel=0.05)
    # A bend late in the look counts less than one early: less time to drift.
    early = [0.012] + [0.0] * (J - 1)
    late = [0.0] * (J - 1) + [0.012]
    assert max(cornering.approach(0.0, 50.0, early, 20.0, 0.0, t)) > 0.0 > max(
        cornering.approach(0.0, 50.0, late, 20.0, 0.0, t))


def test_the_parameters_linearise_the_lateral_limit_at_the_plans_end_speed(oval_mincurv):
    from racing_lib.vehicle import lateral_limit

    track, line = oval_mincurv
    curv = cornering.outside_curvatures(line, track)
    p = cornering.parameters(curv, line, 100.0, 45.0, CAR, 1.5, share=0.9)
    assert p.size == cornering.N_PARAMETERS
    a0, a1 = p[-2:]
    assert a0 + a1 * 45.0 == pytest.approx(0.9 * lateral_limit(CAR, 45.0), rel=0.03)
    assert a1 > 0  # aero: more grip the faster
    # At s = 100 m on the oval the bend starts within 1.5 s: the right edge's curvature.
    assert p[:cornering.SAMPLES].max() > 0.02
    assert p[cornering.SAMPLES:2 * cornering.SAMPLES].max() < 3e-3  # the spline's wiggle


def test_a_plan_into_a_bend_ends_with_the_room_its_cornering_rows_ask_for(oval_mincurv):
    """Towards the oval's bend at 97 % of the line's speed, a car far ahead (target rows
    inert, the cornering rows on): the NLP carries 2 J rows more than the target's, and
    the plan ends with at least the approach of those rows between it and the right
    edge, computed again from its last two states."""
    track, line = oval_mincurv
    options = NMPCOptions(max_opponents=1)
    s0 = 100.0
    x0 = start_state(line, s0, speed=0.97 * float(line.speed_at(s0)))
    pred = predict_along(line, s0 + 200.0, 0.0, 25.0, options.horizon, options.dt)
    far = Opponent(*pred[0, :3], 25.0, prediction=pred, s=s0 + 200.0)
    planner = Planner(line, track, CAR, options, racecraft=RacecraftOptions())
    plan = planner.solve(x0, s0, np.zeros(2), [far])
    assert plan.success and plan.edge_slack < 0.02
    rows = planner._problem(1).nlp["g"].numel() - planner.lbg.size
    assert rows == options.horizon + 1 + 2 * cornering.SAMPLES
    end, before = plan.states[-1], plan.states[-2]
    speed = float(np.hypot(end[3], end[4]))
    corner = cornering.parameters(planner._outside, line, float(plan.s[-1]), speed, CAR, 1.5)
    _, right = track.room(end[:1], end[1:2], keep=0.5 * CAR.width)
    _, right_before = track.room(before[:1], before[1:2], keep=0.5 * CAR.width)
    closing = float(right_before[0] - right[0]) / options.dt
    need = max(cornering.approach(closing, speed, corner[:cornering.SAMPLES], corner[-2],
                                  corner[-1], 1.5))
    assert float(right[0]) >= need - 0.05
