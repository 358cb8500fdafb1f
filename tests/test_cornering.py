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


def test_the_drift_is_the_excess_over_the_limit_integrated_twice():
    t = 1.5
    below = cornering.drift(40.0, [0.01] * cornering.SAMPLES, 20.0, 0.0, t)
    assert 0.0 < below < 1e-3  # 16 of 20 m/s^2: only the rounding's trace
    # A constant excess e drifts e T^2 / 2; the rounding adds e (sqrt(1 + r^2/e^2) - 1)/2.
    assert cornering.drift(50.0, [0.01] * cornering.SAMPLES, 23.0, 0.0, t) == pytest.approx(
        2.0 * t**2 / 2, rel=1e-3)
    # Curvature late in the look counts less than early: less time to drift.
    early = [0.012] + [0.0] * (cornering.SAMPLES - 1)
    late = [0.0] * (cornering.SAMPLES - 1) + [0.012]
    assert cornering.drift(50.0, early, 20.0, 0.0, t) > 5 * cornering.drift(
        50.0, late, 20.0, 0.0, t)
    speeds = np.array([30.0, 40.0, 50.0, 60.0])
    drifts = [cornering.drift(v, [0.01] * cornering.SAMPLES, 10.0, 0.1, t) for v in speeds]
    assert np.all(np.diff(drifts) > 0)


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


def test_a_plan_into_a_bend_ends_slow_enough_to_hold_the_outside_edge(oval_mincurv):
    """Towards the oval's bend at 97 % of the line's speed, a car far ahead (rows inert,
    the cornering rows on): counting on 80 % of the lateral limit the plan ends slower
    than counting on all of it, and each ends with at least the drift of its own rows
    between the car and the right edge."""
    track, line = oval_mincurv
    options = NMPCOptions(max_opponents=1)
    s0 = 100.0
    x0 = start_state(line, s0, speed=0.97 * float(line.speed_at(s0)))
    pred = predict_along(line, s0 + 200.0, 0.0, 25.0, options.horizon, options.dt)
    far = Opponent(*pred[0, :3], 25.0, prediction=pred, s=s0 + 200.0)
    ends = {}
    for share in (1.0, 0.8):
        planner = Planner(line, track, CAR, options,
                          racecraft=RacecraftOptions(corner_share=share))
        plan = planner.solve(x0, s0, np.zeros(2), [far])
        assert plan.success and plan.edge_slack < 0.02, share
        end = plan.states[-1]
        ends[share] = speed = float(np.hypot(end[3], end[4]))
        corner = cornering.parameters(planner._outside, line, float(plan.s[-1]), speed,
                                      CAR, 1.5, share)
        need = cornering.drift(speed, corner[:cornering.SAMPLES], corner[-2], corner[-1],
                               1.5)
        _, right = track.room(end[:1], end[1:2], keep=0.5 * CAR.width)
        assert need > 1.0 and float(right[0]) >= need - 0.05, share
    assert ends[0.8] < ends[1.0] - 2.0
