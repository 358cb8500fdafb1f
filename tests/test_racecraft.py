"""Racecraft by construction: the side, follow and terminal rows, the planner that meets
them, the opponents' forecast by their own driver, the defending driver, and the
corner-counted track limits."""

import numpy as np
import pytest

from racing_lib import sides
from racing_lib.forecast import driver_forecast, forecast_error
from racing_lib.nmpc import NMPCOptions, Opponent, Planner, SideTarget, predict_along
from racing_lib.overtaking import pursuit_trajectory
from racing_lib.params import av21
from racing_lib.racecraft import RacecraftPlanner
from racing_lib.sides import RacecraftOptions
from racing_lib.simulation import (
    car_ahead,
    car_alongside,
    corners_over_edge,
    race,
    start_state,
)
from racing_lib.tracking import DefendingFollower, LineFollower
from racing_lib.vehicle import model

CAR = av21()
OPTIONS = RacecraftOptions()
SIZE = (CAR.length, CAR.width)


def test_the_side_rows_ask_for_room_only_while_the_cars_overlap_along_the_track():
    w_side = OPTIONS.side_width(CAR.width, CAR.width)
    assert w_side == pytest.approx(CAR.width + 0.5)

    def left(ds, dn):
        return float(sides.row_values("left", np.array([ds]), np.array([dn]), np.array([50.0]),
                                      SIZE, SIZE, OPTIONS)[0])

    assert left(0.0, w_side + 0.1) > 0 > left(0.0, w_side - 0.1)  # alongside: the room
    assert left(0.0, -3.0) < -5  # on the other side: far from met
    overlap = OPTIONS.overlap_length(CAR.length, CAR.length)
    assert left(-(overlap + 3.0), 0.0) > 10  # 3 m clear behind: free sideways
    assert left(overlap + 3.0, 0.0) > 10  # and 3 m clear ahead
    right = sides.row_values("right", np.array([0.0]), np.array([-(w_side + 0.1)]),
                             np.array([50.0]), SIZE, SIZE, OPTIONS)
    assert right[0] > 0  # the mirror


def test_the_follow_row_keeps_a_gap_that_grows_with_the_closing_speed():
    overlap = OPTIONS.overlap_length(CAR.length, CAR.length) + OPTIONS.follow_gap
    gap = overlap + OPTIONS.follow_time_gap * 10.0  # closing at 10 m/s
    rows = sides.row_values("follow", np.array([-gap - 0.1, -gap + 0.1]), np.zeros(2),
                            np.full(2, 10.0), SIZE, SIZE, OPTIONS)
    assert rows[0] > 0 > rows[1]
    # As fast as the target, or slower: the overlap length and the standing gap.
    rows = sides.row_values("follow", np.array([-overlap - 0.1, -overlap + 0.1]),
                            np.zeros(2), np.array([0.0, -5.0]), SIZE, SIZE, OPTIONS)
    assert rows[0] > 0 > rows[1]


def test_the_terminal_row_counts_the_braking_distance_to_the_targets_speed():
    scalars = sides.mode_scalars("follow", SIZE, SIZE, v_target=40.0, decel=10.0,
                                 options=OPTIONS)
    # Closing at 10 m/s with 10 m/s^2 of braking: 5 m more, then no longer closing.
    need = OPTIONS.overlap_length(CAR.length, CAR.length) + OPTIONS.follow_gap + 5
    assert float(sides.terminal_row(-need - 0.2, 0.0, 50.0, scalars, OPTIONS)) > 0
    assert float(sides.terminal_row(-need + 0.2, 0.0, 50.0, scalars, OPTIONS)) < 0
    # Not closing: the overlap length.
    assert float(sides.terminal_row(-need + 4.8, 0.0, 40.0, scalars, OPTIONS)) > 0


def test_bad_racecraft_settings_are_refused_with_their_name():
    with pytest.raises(ValueError, match="brake_fraction"):
        RacecraftOptions(brake_fraction=0.0)
    with pytest.raises(ValueError, match="penalty"):
        RacecraftOptions(penalty=-1.0)
    with pytest.raises(ValueError, match="mode"):
        sides.mode_scalars("behind", SIZE, SIZE, 10.0, 5.0, OPTIONS)
    with pytest.raises(ValueError, match="SideTarget.mode"):
        SideTarget("above")


def test_a_planner_without_racecraft_refuses_a_side(oval_mincurv):
    track, line = oval_mincurv
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=1))
    target = Opponent(*start_state(line, 20.0)[:3], 20.0)
    with pytest.raises(ValueError, match="racecraft"):
        planner.solve(start_state(line, 0.0, speed=25.0), 0.0, np.zeros(2), [target],
                      side=SideTarget("left"))


def _frenet(line, states, s_guess):
    s = np.asarray(line.project(states[:, 0], states[:, 1], iterations=4, s_guess=s_guess))
    return s, np.asarray(line.lateral_error(states[:, 0], states[:, 1], s))


def test_each_candidate_meets_its_rows_on_its_own_side(oval_mincurv):
    """Left and right end on their sides of a slower car 20 m ahead, with their rows met
    at every stage (checked on the plan's own states, not on the solver's slacks)."""
    track, line = oval_mincurv
    options = NMPCOptions(max_opponents=1)
    planner = Planner(line, track, CAR, options, racecraft=OPTIONS)
    x0 = start_state(line, 0.0, speed=30.0)
    pred = predict_along(line, 20.0, 0.0, 15.0, options.horizon, options.dt)
    target = Opponent(*pred[0, :3], 15.0, prediction=pred, s=20.0)
    s_o, n_o = _frenet(line, pred, 20.0 + 15.0 * options.dt * np.arange(26))
    ends = {}
    for mode in ("left", "right"):
        planner.reset()
        guess = pursuit_trajectory(x0, np.zeros(2), target, mode, 3.9, line, CAR, options, 0.0)
        plan = planner.solve(x0, 0.0, np.zeros(2), [target], guess=guess,
                             side=SideTarget(mode))
        assert plan.success and plan.violation <= OPTIONS.feasibility_tol, mode
        s_e, n_e = _frenet(line, plan.states, plan.s)
        rows = sides.row_values(mode, sides.wrapped(s_e - s_o, line.length), n_e - n_o,
                                np.hypot(plan.states[:, 3], plan.states[:, 4]) - pred[:, 3],
                                SIZE, SIZE, OPTIONS)
        assert rows[1:].min() > -0.05, mode
        ends[mode] = n_e[-1] - n_o[-1]
    # 8 m behind the target at its end, the right plan need not be a car's width across.
    assert ends["left"] > 2.0 and ends["right"] < -0.5


def test_the_racecraft_planner_stores_its_mode_and_reuses_it(oval_mincurv):
    from racing_lib.overtaking import closed_sides

    track, line = oval_mincurv
    x0 = start_state(line, 0.0, speed=30.0)
    pred = predict_along(line, 15.0, 0.0, 18.0, 50, 0.04)
    slow = Opponent(*pred[0, :3], 18.0, prediction=pred, s=15.0)
    # With the side look-ahead (2 s), a side that closes is no candidate.
    looking = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1))
    closed = closed_sides(slow, track, CAR.width, 2.0, 0.04, OPTIONS.side_room_margin)
    assert closed  # the oval's line hugs an edge within 2 s of the target
    assert set(looking.step(x0, 0.0, np.zeros(2), [slow]).candidates) == (
        set(sides.MODES) - closed)
    planner = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1),
                               racecraft=RacecraftOptions(side_lookahead=0.0))
    first = planner.step(x0, 0.0, np.zeros(2), [slow], ids=[3])
    assert set(first.candidates) == set(sides.MODES) and not first.reused
    assert first.direction in sides.MODES and first.verified
    # One step on: the car where its plan put it, the target one step along its forecast.
    moved = Opponent(*pred[1, :3], 18.0, prediction=pred[1:], s=15.0 + 18.0 * 0.04)
    again = planner.step(first.plan.states[1], float(first.plan.s[1]), first.plan.u,
                         [moved], ids=[3])
    assert again.reused and again.direction == first.direction
    assert planner.memory == {3: first.direction} and planner.guarded == 0
    with pytest.raises(ValueError, match="verify"):
        planner.step(x0, 0.0, first.plan.u, [slow], verify=lambda states: True)


def test_the_drivers_forecast_is_what_the_driver_then_does(oval_mincurv):
    """Alone on the track, the forecast by its own driver and model is exact."""
    track, line = oval_mincurv
    driver = LineFollower(line, CAR, offset=1.0, speed_fraction=0.8)
    plant = model(CAR).step_function(0.04, 1)
    x = start_state(line, 30.0, offset=1.0, speed=0.8 * float(line.speed_at(30.0)))
    forecast = driver_forecast(line, [driver], [plant], [CAR], x[None, :], np.array([30.0]),
                               np.zeros(1), 25, 0.04, (car_ahead, car_alongside))[0]
    states, s, delta = [x], 30.0, 0.0
    for _ in range(25):
        u = driver.control(x, s, delta, 0.04)
        delta = u[0]
        s += float(np.hypot(x[3], x[4])) * 0.04
        x = np.asarray(plant(x, u, 1.0)).ravel()
        states.append(x)
    error = forecast_error(forecast[None, 25, :3], np.array(states), 25)
    assert error["along_max_m"] < 1e-9 and error["lateral_max_m"] < 1e-9
    plain = predict_along(line, 30.0, 1.0, float(np.hypot(*states[0][3:5])), 25, 0.04)
    assert forecast_error(plain[None, 25, :3], np.array(states), 25)["along_max_m"] > 1e-3


def test_the_defending_driver_covers_the_inside_before_a_braking_zone(oval_mincurv):
    track, line = oval_mincurv
    driver = DefendingFollower(line, CAR, track, speed_fraction=0.9)
    slowest = float(line.s[np.argmin(line.speed)])
    # Where the speed ahead falls by more than 10 % within 2 s, the inside is wanted.
    before = next(s for s in np.arange(slowest - 5.0, slowest - 400.0, -5.0)
                  if line.speed_at(s) > 1.15 * line.speed.min())
    want = driver.wanted_offset(before, float(line.speed_at(before)))
    assert np.sign(want) == np.sign(float(line.curvature_at(slowest))) and abs(want) > 0.5
    assert driver.wanted_offset(slowest, float(line.speed_at(slowest))) == 0.0


def test_a_yawed_car_crosses_the_edge_with_a_corner_before_its_centre_does(oval_mincurv):
    track, line = oval_mincurv
    pt = track.interpolate(100.0)
    normal = np.array([-np.sin(pt.heading), np.cos(pt.heading)])
    centre = np.array([pt.x, pt.y]) + normal * (pt.w_left - 0.5 * CAR.width - 0.1)
    straight = np.r_[centre, pt.heading, 40.0, 0.0, 0.0]
    yawed = straight.copy()
    yawed[2] += 0.2
    assert not corners_over_edge(track, straight, CAR, 0.04)[0]
    assert corners_over_edge(track, yawed, CAR, 0.04)[0]


def test_a_race_refuses_an_unknown_prediction(oval_mincurv):
    track, line = oval_mincurv
    with pytest.raises(ValueError, match="prediction"):
        race(line, track, CAR, [], prediction="psychic")


def test_with_delay_each_control_is_applied_one_step_late(oval_mincurv):
    track, line = oval_mincurv
    late = race(line, track, CAR, [], laps=1, max_time=0.4, delay=True)
    now = race(line, track, CAR, [], laps=1, max_time=0.4)
    assert np.all(late.inputs[0, 0] == 0.0)  # the first step keeps the input it had
    assert not np.allclose(now.inputs[0, 0], 0.0)
    assert late.success.all() and now.success.all()


def test_a_step_whose_candidates_are_all_dropped_applies_none_of_them(oval_mincurv):
    """The guard: the last applied plan goes on for guard_steps, then the follow driver
    steers; every such step is counted and reads as a failed solve."""
    track, line = oval_mincurv
    x0 = start_state(line, 0.0, speed=30.0)
    pred = predict_along(line, 15.0, 0.0, 18.0, 50, 0.04)
    slow = Opponent(*pred[0, :3], 18.0, prediction=pred, s=15.0)
    planner = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1),
                               racecraft=RacecraftOptions(side_lookahead=0.0, guard_steps=1,
                                                          short_follow=False))
    first = planner.step(x0, 0.0, np.zeros(2), [slow])
    assert first.verified and planner.guarded == 0
    # Every candidate breaks its rows from now on (so none can be applied relaxed either).
    planner._meets = lambda plan, edge=None: False
    moved = Opponent(*pred[1, :3], 18.0, prediction=pred[1:], s=15.0 + 18.0 * 0.04)
    second = planner.step(first.plan.states[1], float(first.plan.s[1]), first.plan.u,
                          [moved])
    assert second.plan.status == "Guard_Last_Plan" and not second.plan.success
    assert np.allclose(second.plan.u, first.plan.inputs[1])  # the last plan, one step on
    assert not second.verified and planner.guarded == 1 and planner.memory == {}
    third = planner.step(second.plan.states[1], float(second.plan.s[1]), second.plan.u,
                         [moved])
    assert third.plan.status == "Guard_Follow_Driver" and planner.guarded == 2
    assert np.all(np.isfinite(third.plan.states)) and abs(third.plan.u[0]) <= CAR.delta_max


def test_body_edges_keep_the_corners_further_inside_than_the_centre_rule(oval_mincurv):
    """Near the right edge, heading out by 0.1 rad at 25 m/s: the body rule asks for
    (l/2)|sin e| more room, so the planned corners stay inside; the centre rule's plan
    lets them reach further out (0.04 m and 0.12 m of room here, seen on one machine)."""
    from racing_lib.safety import car_corners

    track, line = oval_mincurv
    s0 = 100.0
    x0 = start_state(line, s0, speed=25.0)
    t = line.tangent(s0)
    _, right = track.room(float(x0[0]), float(x0[1]), keep=0.5 * CAR.width)
    x0[:2] -= (float(right) - 0.5) * np.array([-t[1], t[0]])
    x0[2] -= 0.1

    def worst_corner(body: bool) -> float:
        plan = Planner(line, track, CAR, NMPCOptions(body_edges=body)).solve(x0, s0)
        assert plan.success
        rooms = []
        for state in plan.states[2:]:
            corners = car_corners(state, CAR.length, CAR.width)
            s, n = track.project(corners[:, 0], corners[:, 1], iterations=6)
            rooms.append(min(np.min(r) for r in track.room_at(s, n)))
        return min(rooms)

    body, centre = worst_corner(True), worst_corner(False)
    assert body > 0.0 and body > centre + 0.04


def test_a_car_that_can_no_longer_brake_in_behind_is_committed_to_its_side(oval_mincurv):
    """The follow row after braking, evaluated now: far behind at the target's speed the
    car can still drop in behind it; close behind and closing fast it cannot, so with
    keep_committed_sides no side closes for it."""
    track, line = oval_mincurv
    planner = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1),
                               racecraft=RacecraftOptions(keep_committed_sides=True))
    pred = predict_along(line, 60.0, 0.0, 40.0, 50, 0.04)
    target = Opponent(*pred[0, :3], 40.0, prediction=pred, s=60.0)
    far = start_state(line, 20.0, speed=40.0)
    close = start_state(line, 52.0, speed=60.0)
    assert planner._can_follow(far, 20.0, target)
    assert not planner._can_follow(close, 52.0, target)
    assert planner._closed(close, target)  # the oval's line hugs an edge within 2 s
    step = planner.step(close, 52.0, np.zeros(2), [target])
    assert step.target == 0 and set(step.candidates) == set(sides.MODES)  # none closed


def test_the_friction_ellipse_leaves_less_braking_the_harder_the_car_turns():
    from racing_lib.grip import braking_share
    from racing_lib.vehicle import lateral_limit

    limit = lateral_limit(CAR, 48.0)
    shares = braking_share(48.0, np.array([0.0, 0.5, 0.9, 1.0, 1.2]) * limit, CAR)
    assert shares[0] == pytest.approx(1.0)
    assert shares[1] == pytest.approx(np.sqrt(0.75), abs=0.02)  # the table's interpolation
    assert np.all(np.diff(shares) <= 0) and shares[-2] < 0.05 and shares[-1] == 0.0
    assert braking_share(48.0, -0.5 * limit, CAR) == pytest.approx(shares[1])


def test_a_grip_limited_driver_brakes_only_with_the_grip_the_turn_leaves(oval_mincurv):
    from racing_lib.grip import braking_share
    from racing_lib.tracking import TrackingGains

    _, line = oval_mincurv
    x = start_state(line, 100.0, speed=40.0)
    x[5] = 0.9 * 18.5 / 40.0  # yaw rate of a turn at 90 % of the lateral limit
    ahead = (1.0, 20.0)  # a slow car 1 m ahead: the plain driver brakes fully
    plain = LineFollower(line, CAR).control(x, 100.0, 0.0, 0.04, ahead=ahead)
    limited = LineFollower(line, CAR, gains=TrackingGains(grip_limited=True)).control(
        x, 100.0, 0.0, 0.04, ahead=ahead)
    share = float(braking_share(40.0, x[3] * x[5], CAR))
    assert plain[1] == -1.0 and limited[1] == pytest.approx(-share)
    assert 0.2 < share < 0.6


def test_a_grip_limited_driver_gives_no_throttle_beyond_the_lateral_limit(oval_mincurv):
    from racing_lib.tracking import TrackingGains
    from racing_lib.vehicle import lateral_limit

    _, line = oval_mincurv
    x = start_state(line, 100.0, speed=20.0)  # far below the line's speed: full throttle
    gains = TrackingGains(grip_limited=True)
    limit = lateral_limit(CAR, 20.0)
    x[5] = 0.9 * limit / x[3]  # turning at 90 % of the lateral limit: still full throttle
    assert LineFollower(line, CAR, gains=gains).control(x, 100.0, 0.0, 0.04)[1] == 1.0
    x[5] = 1.2 * limit / x[3]  # sliding beyond it: no throttle at all
    assert LineFollower(line, CAR, gains=gains).control(x, 100.0, 0.0, 0.04)[1] == 0.0
    assert LineFollower(line, CAR).control(x, 100.0, 0.0, 0.04)[1] == 1.0  # the plain one


def test_the_racecraft_planner_starts_cold_from_its_drivers_rollout(oval_mincurv):
    track, line = oval_mincurv
    x0 = start_state(line, 50.0, speed=40.0)
    x0[:2] += 4.0 * np.array([-line.tangent(50.0)[1], line.tangent(50.0)[0]])  # 4 m left
    racecraft = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1))
    z = racecraft.main.driver_guess(x0, 50.0, np.zeros(2))
    N = racecraft.options.horizon
    X = z[:6 * (N + 1)].reshape(N + 1, 6)
    U = z[6 * (N + 1):6 * (N + 1) + 2 * N].reshape(N, 2)
    step = model(CAR).step_function(racecraft.options.dt, racecraft.options.substeps)
    assert np.allclose(X[0], x0)
    assert np.allclose(X[1:], [np.asarray(step(X[k], U[k], 1.0)).ravel() for k in range(N)])
    offsets = [abs(float(line.lateral_error(x[0], x[1], 50.0 + 40.0 * 0.04 * k)))
               for k, x in enumerate(X)]
    assert offsets[-1] < offsets[0] - 0.5  # it steers back towards the line
    soft = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1),
                            racecraft=RacecraftOptions(grip_recovery=False))
    assert racecraft.main._cold_from_driver and not soft.main._cold_from_driver


@pytest.mark.parametrize("solo", [True, False])
def test_with_no_target_engaged_the_main_planner_plans_alone(oval_mincurv, solo):
    track, line = oval_mincurv
    planner = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1),
                               racecraft=RacecraftOptions(solo_straight=solo))
    x0 = start_state(line, 0.0, speed=50.0)
    pred = predict_along(line, 60.0, 0.0, 50.0, 25, 0.04)  # 60 m ahead, as fast
    held: list[int] = []
    solve = planner.main.solve

    def recording(state, s0, u_prev, opponents, alpha_cd=None, **kwargs):
        held.append(len(opponents))
        return solve(state, s0, u_prev, opponents, alpha_cd, **kwargs)

    planner.main.solve = recording
    step = planner.step(x0, 0.0, np.zeros(2), [Opponent(*pred[0, :3], 50.0, prediction=pred,
                                                        s=60.0)])
    assert step.direction == "straight" and held == [0 if solo else 1]


def test_a_target_closed_on_fast_is_engaged_before_the_plan_comes_near_it(oval_mincurv):
    track, line = oval_mincurv
    planner = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1))
    x0 = start_state(line, 0.0, speed=60.0)

    def target(gap: float, speed: float) -> Opponent:
        pred = predict_along(line, gap, 0.0, speed, 25, 0.04)
        return Opponent(*pred[0, :3], speed, prediction=pred, s=gap)

    # 60 m ahead, 30 m/s slower: even braking now, the car is there within 2 s.
    assert planner._engaged(x0, 0.0, [target(60.0, 30.0)]) == 0
    # As fast as the car, or 60 m ahead and 2 m/s slower: not yet.
    assert planner._engaged(x0, 0.0, [target(30.0, 60.0)]) is None
    assert planner._engaged(x0, 0.0, [target(60.0, 58.0)]) is None


def test_a_side_closes_only_if_its_room_goes_before_the_pass_would_be_done(oval_mincurv):
    """The oval's line takes a slow car 400 m on to its left edge 1.25 s later. Far
    behind and closing slowly, the pass would not be done by then: the left is closed.
    10 m behind and closing at 25 m/s it is done in 0.64 s, so the left stays open, unless
    pass_margin (1 s) more must be clear too."""
    from racing_lib.overtaking import closed_sides

    track, line = oval_mincurv
    pred = predict_along(line, 400.0, 0.0, 20.0, 125, 0.04)
    target = Opponent(*pred[0, :3], 20.0, prediction=pred, s=400.0)
    assert closed_sides(target, track, CAR.width, 1.3, 0.04, 0.5) == {"left"}
    assert not closed_sides(target, track, CAR.width, 1.2, 0.04, 0.5)
    slow_far = start_state(line, 360.0, speed=24.0)
    fast_near = start_state(line, 390.0, speed=45.0)
    plain = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1))
    tight = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1),
                             racecraft=RacecraftOptions(pass_margin=0.0))
    assert plain._closed(slow_far, target) == tight._closed(slow_far, target) == {"left"}
    assert not tight._closed(fast_near, target)
    assert plain._closed(fast_near, target) == {"left"}


def test_a_candidate_clear_of_the_target_but_over_the_edge_goes_before_the_guard(
        oval_mincurv):
    """Every candidate dropped, but some meet their rows and leave the track by at most
    relaxed_edge: the one that leaves it least is applied (counted in edge_relaxed, not
    in guarded); with relaxed_edge 0 the guard steers."""
    track, line = oval_mincurv
    x0 = start_state(line, 0.0, speed=30.0)
    pred = predict_along(line, 15.0, 0.0, 18.0, 50, 0.04)
    slow = Opponent(*pred[0, :3], 18.0, prediction=pred, s=15.0)
    for relaxed in (1.0, 0.0):
        planner = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1),
                                   racecraft=RacecraftOptions(side_lookahead=0.0,
                                                              relaxed_edge=relaxed,
                                                              short_follow=False))
        strict = RacecraftPlanner._meets.__get__(planner)
        # As if each left the track a little: only the relaxed check can pass.
        planner._meets = lambda plan, edge=None, _strict=strict: (
            edge is not None and _strict(plan, edge))
        step = planner.step(x0, 0.0, np.zeros(2), [slow])
        if relaxed:
            met = [m for m, p in step.candidates.items() if strict(p, relaxed)]
            assert met and step.direction == min(
                met, key=lambda m: step.candidates[m].edge_slack)
            assert step.plan.success and planner.edge_relaxed == 1 and planner.guarded == 0
        else:
            assert not step.plan.success and planner.guarded == 1
            assert planner.edge_relaxed == 0


def test_alternatives_to_a_candidate_that_met_its_rows_get_a_capped_solve(oval_mincurv):
    """Afresh, the warm candidates are solved first; when one met its rows, the others
    (from their initial trajectories) get alternative_max_iter iterations and no retry;
    with alternative_max_iter 0 they get the candidates' own limit."""
    track, line = oval_mincurv
    x0 = start_state(line, 0.0, speed=30.0)
    pred = predict_along(line, 15.0, 0.0, 18.0, 50, 0.04)
    slow = Opponent(*pred[0, :3], 18.0, prediction=pred, s=15.0)
    moved = Opponent(*pred[1, :3], 18.0, prediction=pred[1:], s=15.0 + 18.0 * 0.04)
    for budget in (12, 0):
        planner = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1),
                                   racecraft=RacecraftOptions(side_lookahead=0.0, reconsider=1,
                                                              alternative_max_iter=budget))
        first = planner.step(x0, 0.0, np.zeros(2), [slow], ids=[3])
        assert first.verified and planner.memory == {3: first.direction}
        asked: dict[str, object] = {}
        for mode in sides.MODES:
            candidate = planner._candidate_planner(mode)

            def solve(*args, _mode=mode, _solve=candidate.solve, _asked=asked, **kwargs):
                _asked[_mode] = kwargs.get("max_iter")
                return _solve(*args, **kwargs)

            candidate.solve = solve
        planner._fresh = set()  # only the stored mode continues warm
        planner.step(first.plan.states[1], float(first.plan.s[1]), first.plan.u, [moved],
                     ids=[3])
        others = set(sides.MODES) - {first.direction}
        assert asked[first.direction] is None
        assert {asked[m] for m in others} == {budget or None}


def test_a_follow_plan_short_of_its_rows_is_applied_only_if_it_stays_behind(oval_mincurv):
    """short_follow: with no candidate applicable, the follow candidate that converged
    short of its rows is applied if its plan keeps the nose behind the target's tail,
    after braking to its speed too (counted in short_follows, not guarded); a plan that
    closes into the target's tail, or short_follow False, leaves it to the guard."""
    from racing_lib.nmpc import Plan

    track, line = oval_mincurv
    planner = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1))
    N, dt = planner.options.horizon, planner.options.dt

    def plan_at(speed: float) -> Plan:  # the ego car on the line from s = 0 at `speed`
        s = speed * dt * np.arange(N + 1)
        states = np.zeros((N + 1, 6))
        states[:, :2], states[:, 3] = line.position(s), speed
        return Plan(u=np.zeros(2), states=states, inputs=np.zeros((N, 2)), s=s, success=True,
                    status="Solved_To_Acceptable_Level", solve_s=0.0, iterations=3, cost=0.0,
                    mode="follow", violation=1.0)

    pred = predict_along(line, 20.0, 0.0, 20.0, N, dt)
    target = Opponent(*pred[0, :3], 20.0, prediction=pred, s=20.0)
    assert planner._clear_behind(plan_at(20.0), target)  # 15 m behind, as fast
    assert not planner._clear_behind(plan_at(40.0), target)  # closes into its tail
    x0 = start_state(line, 0.0, speed=30.0)
    for short in (True, False):
        planner = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1),
                                   racecraft=RacecraftOptions(side_lookahead=0.0,
                                                              short_follow=short))
        planner._meets = lambda plan, edge=None: False
        planner._clear_behind = lambda plan, target, _short=short: _short
        step = planner.step(x0, 0.0, np.zeros(2), [target])
        assert (step.direction == "follow" and step.plan.success) == short
        assert (planner.short_follows, planner.guarded) == ((1, 0) if short else (0, 1))


def test_into_a_bend_the_pass_takes_longer_than_at_todays_closing_speed(oval_mincurv):
    """_pass_time: each car keeps its share of the raceline's speed, so where the line
    brakes for a bend the closing speed falls with it and the pass takes longer than
    today's closing speed says; on a stretch of constant line speed the two agree."""
    track, line = oval_mincurv
    s = np.arange(0.0, line.length, 5.0)
    drop = line.speed_at(s) - line.speed_at(s + 60.0)
    brake, flat = float(s[np.argmax(drop)]), float(s[np.argmin(np.abs(drop))])
    planner = RacecraftPlanner(line, track, CAR, NMPCOptions(max_opponents=1))
    overlap = OPTIONS.overlap_length(CAR.length, CAR.length)
    for s_ego, longer in ((brake, True), (flat, False)):
        v_line = float(line.speed_at(s_ego))
        ego = start_state(line, s_ego, speed=0.97 * v_line)
        target_s = s_ego + 15.0
        v_target = 0.8 * float(line.speed_at(target_s))
        pred = predict_along(line, target_s, 0.0, v_target, 50, 0.04)
        target = Opponent(*pred[0, :3], v_target, prediction=pred, s=target_s)
        today = (15.0 + overlap) / (0.97 * v_line - v_target)
        took = planner._pass_time(ego, target, -15.0, s_ego)
        assert (took > 1.1 * today) == longer, (s_ego, took, today)
