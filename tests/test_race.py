"""The multi-car pieces: car rectangles, the tow between cars, the opponents' driver,
Algorithm 1's memory, and a short race on a small oval."""

import numpy as np
import pytest

from racing_lib.drafting import drag_factor
from racing_lib.nmpc import NMPCOptions, Opponent, predict_along
from racing_lib.overtaking import SIDES, OvertakingOptions, OvertakingPlanner, pursuit_trajectory
from racing_lib.params import DraftingParams, av21
from racing_lib.simulation import (
    OpponentSpec,
    car_corners,
    race,
    rectangles_overlap,
    start_state,
    tow_factor,
)
from racing_lib.tracking import LineFollower
from racing_lib.vehicle import model

CAR = av21()


@pytest.fixture
def setup(oval_mincurv):
    return oval_mincurv


def test_cars_side_by_side_touch_only_when_closer_than_their_width():
    a = car_corners([0.0, 0.0, 0.0], 4.9, 1.93)
    assert not rectangles_overlap(a, car_corners([0.0, 2.0, 0.0], 4.9, 1.93))
    assert rectangles_overlap(a, car_corners([0.0, 1.9, 0.0], 4.9, 1.93))
    # Nose to tail: 4.9 m apart just touch; a car turned by 90 deg is 2.45 + 0.965 long.
    assert not rectangles_overlap(a, car_corners([5.0, 0.0, 0.0], 4.9, 1.93))
    assert rectangles_overlap(a, car_corners([3.3, 0.0, np.pi / 2], 4.9, 1.93))
    assert not rectangles_overlap(a, car_corners([3.5, 0.0, np.pi / 2], 4.9, 1.93))


def test_the_tow_comes_from_the_car_ahead_with_the_bumper_gap():
    p = DraftingParams()
    leader = np.array([100.0, 0.0, 0.0, 80.0, 0.0, 0.0])
    follower = np.array([100.0 - 4.9 - 10.0, 1.0, 0.0, 80.0, 0.0, 0.0])
    expected = float(drag_factor(10.0, 1.0, 80.0, p))
    assert tow_factor(follower, [leader], 4.9, p) == pytest.approx(expected)
    assert expected < 0.95  # 0.93: k_c 0.805 + 0.03 + 0.0825, scaled by v / v_max
    assert tow_factor(leader, [follower], 4.9, p) == 1.0  # no tow for the car in front


def test_the_line_follower_drives_a_clean_lap_at_its_fraction_of_the_speed(setup):
    track, line = setup
    driver = LineFollower(line, CAR, offset=1.0, speed_fraction=0.8)
    step = model(CAR).step_function(0.04, 2)
    x = start_state(line, 0.0, offset=1.0, speed=0.8 * float(line.speed_at(0.0)))
    s, delta, offsets, speeds = 0.0, 0.0, [], []
    for _ in range(int(1.2 * line.lap_time / 0.8 / 0.04)):
        u = driver.control(x, s % line.length, delta, 0.04)
        delta = u[0]
        x = np.asarray(step(x, u, 1.0)).ravel()
        s = float(line.project(x[0], x[1], iterations=4, s_guess=s + x[3] * 0.04))
        offsets.append(float(line.lateral_error(x[0], x[1], s)))
        speeds.append(float(np.hypot(x[3], x[4])) / float(line.speed_at(s)))
        assert track.contains(x[0], x[1])
    assert s > line.length  # a whole lap
    assert np.median(offsets) == pytest.approx(1.0, abs=0.5)
    assert np.median(speeds) == pytest.approx(0.8, abs=0.05)


def test_pursuit_candidates_go_either_side_of_the_target(setup):
    track, line = setup
    options = NMPCOptions(max_opponents=1)
    x0 = start_state(line, 0.0, speed=30.0)
    ahead = start_state(line, 25.0, speed=20.0)
    target = Opponent(ahead[0], ahead[1], ahead[2], 20.0)
    ends = {}
    for side in SIDES:
        z = pursuit_trajectory(x0, np.zeros(2), target, side, 3.9, line, CAR, options, 0.0)
        X = z[:6 * 26].reshape(26, 6)
        ends[side] = float(line.lateral_error(X[-1, 0], X[-1, 1], 30.0 * 1.0))
    assert ends["left"] > 1.0 > -1.0 > ends["right"]


def test_algorithm_1_stores_the_side_and_reuses_it_for_the_same_target(setup):
    from racing_lib.overtaking import OvertakingOptions

    track, line = setup
    # Algorithm 1 as written: both sides are candidates (our closing check off).
    planner = OvertakingPlanner(line, track, CAR, NMPCOptions(max_opponents=1),
                                OvertakingOptions(closing_time=0.0))
    x0 = start_state(line, 0.0, speed=30.0)
    first = planner.step(x0, 0.0, np.zeros(2), [])
    assert first.direction == "straight" and first.target is None
    ahead = start_state(line, 20.0, speed=18.0)
    slow = Opponent(ahead[0], ahead[1], ahead[2], 18.0,
                    prediction=predict_along(line, 20.0, 0.0, 18.0, 25, 0.04))
    decided = planner.step(x0, 0.0, first.plan.u, [slow], ids=[7])
    assert decided.direction in SIDES and not decided.reused
    assert set(decided.candidates) == set(SIDES)
    again = planner.step(x0, 0.0, decided.plan.u, [slow], ids=[7])
    assert again.reused and again.direction == decided.direction
    assert planner.memory == {7: decided.direction}


def test_a_plan_that_stays_behind_the_target_has_taken_no_side():
    from racing_lib.overtaking import passing_side, stays_behind

    # A target at 20 m/s along x, and plans 1 m to its left, N = 25 stages of 0.04 s.
    target = Opponent(0.0, 0.0, 0.0, 20.0)
    t = 0.04 * np.arange(26)
    braking = np.column_stack([-20.0 + 15.0 * t, np.full(26, 1.0)])  # slower: stays back
    alongside = np.column_stack([-20.0 + 40.0 * t, np.full(26, 1.0)])  # catches up
    assert stays_behind(braking, target, 0.04, CAR.length)
    assert not stays_behind(alongside, target, 0.04, CAR.length)
    assert passing_side(braking, target, 0.04) == passing_side(alongside, target, 0.04) == "left"
    # The nose 1 cm from the tail at the last stage still counts as behind; 1 cm past, not.
    gap = 0.5 * (target.length + CAR.length)
    last_x = 20.0 * t[-1]
    for nose, behind in ((-0.01, True), (0.01, False)):
        plan = braking.copy()
        plan[-1, 0] = last_x - gap + nose
        assert stays_behind(plan, target, 0.04, CAR.length) is behind


def test_a_stored_side_holds_while_the_plan_brakes_behind_the_target():
    from racing_lib.overtaking import keeps_side

    target = Opponent(0.0, 0.0, 0.0, 20.0)
    t = 0.04 * np.arange(26)

    def plan(x0: float, v0: float, accel: float) -> np.ndarray:
        """States 1 m left of the target's line, speed v0 + accel t along x."""
        x = x0 + v0 * t + 0.5 * accel * t**2
        zeros = np.zeros(26)
        return np.column_stack([x, np.ones(26), zeros, v0 + accel * t, zeros, zeros])

    braking, accelerating = plan(-20.0, 25.0, -8.0), plan(-30.0, 25.0, 3.0)
    # Both stay behind and come closest on the left; only the braking one takes no side.
    assert keeps_side(braking, target, "right", 0.04, CAR.length)
    assert not keeps_side(accelerating, target, "right", 0.04, CAR.length)
    assert keeps_side(accelerating, target, "left", 0.04, CAR.length)


def test_a_side_closes_when_the_target_runs_near_that_edge(setup):
    from racing_lib.overtaking import closed_sides

    track, line = setup
    s0 = 20.0
    room_left, room_right = (float(r) for r in track.room(*line.position(s0)))
    for offset, shut in ((room_left - 1.5, {"left"}), (-(room_right - 1.5), {"right"})):
        x = start_state(line, s0, offset=offset, speed=20.0)
        car_ahead = Opponent(x[0], x[1], x[2], 20.0,
                             prediction=predict_along(line, s0, offset, 20.0, 50, 0.04))
        assert closed_sides(car_ahead, track, CAR.width, 2.0, 0.04, 1.0) >= shut
        assert not closed_sides(car_ahead, track, CAR.width, 0.0, 0.04, 1.0)


def test_a_car_clear_beside_the_target_and_about_to_reach_it_keeps_its_side():
    from racing_lib.overtaking import committed_side

    target = Opponent(0.0, 0.0, 0.0, 20.0)  # heading +x at 20 m/s, 4.9 m long

    def ego(x: float, y: float, speed: float) -> np.ndarray:
        return np.array([x, y, 0.0, speed, 0.0, 0.0])

    half_lengths = CAR.length  # both cars are av21: tail gap = -x - length
    # 2.5 m to the left, 5 m from the target's tail, closing at 10 m/s: 0.5 s away.
    assert committed_side(ego(-half_lengths - 5.0, 2.5, 30.0), target, CAR.length,
                          CAR.width, 1.0) == "left"
    assert committed_side(ego(-half_lengths - 5.0, -2.5, 30.0), target, CAR.length,
                          CAR.width, 1.0) == "right"
    # Alongside (overlapping lengthwise) it is committed whatever the speeds.
    assert committed_side(ego(-1.0, 2.5, 15.0), target, CAR.length, CAR.width,
                          1.0) == "left"
    # Free: in the target's lane, far enough back in time, or the rule off.
    assert committed_side(ego(-half_lengths - 5.0, 0.5, 30.0), target, CAR.length,
                          CAR.width, 1.0) is None
    assert committed_side(ego(-half_lengths - 15.0, 2.5, 30.0), target, CAR.length,
                          CAR.width, 1.0) is None
    assert committed_side(ego(-half_lengths - 5.0, 2.5, 30.0), target, CAR.length,
                          CAR.width, 0.0) is None
    with pytest.raises(ValueError, match="commit_time"):
        OvertakingOptions(commit_time=-1.0)


@pytest.mark.slow
def test_the_ego_car_starts_at_its_speed_ceiling_unless_told(setup):
    track, line = setup
    log = race(line, track, CAR, [], laps=1, options=NMPCOptions(), max_time=0.04)
    start = float(np.hypot(*log.states[0, 0, 3:5]))
    assert start == pytest.approx(NMPCOptions().speed_margin * float(line.speed_at(0.0)),
                                  rel=1e-6)
    with pytest.raises(ValueError, match="start_speed"):
        race(line, track, CAR, [], laps=1, start_speed=2.0)


def test_the_prediction_brakes_where_the_raceline_brakes(setup):
    _, line = setup
    s0 = float(line.s[np.argmax(line.speed)])  # the fastest point: the line brakes after it
    v0 = 0.8 * float(line.speed_at(s0))
    kept = predict_along(line, s0, 0.0, v0, 50, 0.04)
    plain = predict_along(line, s0, 0.0, v0, 50, 0.04, keep="speed")
    assert np.allclose(plain[:, 3], v0)
    assert kept[-1, 3] < v0 - 0.5
    assert np.allclose(kept[:, 3] / line.speed_at(line.project_exact(kept[:, 0], kept[:, 1])),
                       0.8, atol=0.02)
    with pytest.raises(ValueError, match="keep"):
        predict_along(line, s0, 0.0, v0, 5, 0.04, keep="pace")


@pytest.mark.slow
def test_a_short_race_behind_a_slower_car_has_no_collision(setup):
    track, line = setup
    log = race(line, track, CAR, [OpponentSpec(gap=30.0, speed_fraction=0.75)], laps=1,
               options=NMPCOptions(max_opponents=1), max_time=8.0)
    summary = log.summary()
    assert summary["collisions"] == 0 and summary["track_limit_violations"] == 0
    assert sorted(summary["final_positions"]) == [1, 2]
    assert log.states.shape[0] == 2 and log.alpha_cd.shape == (2, len(log.solve_s))
    assert summary["solves"] == 200
    for key in ("lap_times_s", "overtakes", "solver_failures", "solve_ms_median",
                "solve_ms_p95", "realtime_factor"):
        assert key in summary
    # A recovery step is a failed solve handed to the raceline driver: never more of them.
    assert 0 <= summary["solver_recoveries"] <= summary["solver_failures"]


@pytest.mark.slow
def test_with_the_plan_check_every_applied_plan_was_verified_or_braked(setup):
    from racing_lib.safety import PlanCheck, SafetyOptions

    track, line = setup
    calls = {"verified": 0, "refused": 0}
    original = PlanCheck.verified

    def counting(self, states, opponents, extra_steps):
        ok = original(self, states, opponents, extra_steps)
        calls["verified" if ok else "refused"] += 1
        return ok

    PlanCheck.verified = counting
    try:
        log = race(line, track, CAR, [OpponentSpec(gap=30.0, speed_fraction=0.75)], laps=1,
                   options=NMPCOptions(max_opponents=1), max_time=6.0,
                   safety=SafetyOptions())
    finally:
        PlanCheck.verified = original
    summary = log.summary()
    assert summary["collisions"] == 0 and summary["track_limit_violations"] == 0
    assert calls["verified"] > 0  # the check ran on the plans
    # A brake step is a step whose plan (and both of Algorithm 1's fresh candidates)
    # failed the check: never more of them than refusals.
    assert 0 <= log.extra["brake_steps"] <= calls["refused"]


def test_algorithm_1_replaces_a_plan_that_fails_the_check_by_a_candidate_that_passes(setup):
    track, line = setup
    planner = OvertakingPlanner(line, track, CAR, NMPCOptions(max_opponents=1))
    state = start_state(line, 0.0)
    opponent = Opponent(*line.position(18.0), float(np.arctan2(*line.tangent(18.0)[::-1])),
                        0.7 * float(line.speed_at(18.0)), CAR.length, CAR.width)
    seen = []

    def refuse_the_first(states):
        seen.append(states)
        return len(seen) > 1  # the first plan fails; every candidate after it passes

    decision = planner.step(state, 0.0, np.zeros(2), [opponent], verify=refuse_the_first)
    assert decision.verified and set(decision.candidates) == set(SIDES)
    assert decision.plan is min(decision.candidates.values(), key=lambda plan: plan.cost)
    never = planner.step(state, 0.0, np.zeros(2), [opponent], verify=lambda states: False)
    assert not never.verified


@pytest.mark.slow
def test_the_two_candidates_solved_in_worker_processes_match_the_sequential_ones(setup):
    from racing_lib.overtaking import OvertakingOptions

    track, line = setup
    x0 = start_state(line, 0.0, speed=30.0)
    ahead = start_state(line, 20.0, speed=18.0)
    slow = Opponent(ahead[0], ahead[1], ahead[2], 18.0,
                    prediction=predict_along(line, 20.0, 0.0, 18.0, 25, 0.04))
    decisions = {}
    for parallel in (False, True):
        planner = OvertakingPlanner(line, track, CAR, NMPCOptions(max_opponents=1),
                                    OvertakingOptions(parallel=parallel, closing_time=0.0))
        first = planner.step(x0, 0.0, np.zeros(2), [])
        decisions[parallel] = planner.step(x0, 0.0, first.plan.u, [slow])
        planner.close()
    assert decisions[True].direction == decisions[False].direction
    for side in SIDES:
        assert decisions[True].candidates[side].cost == pytest.approx(
            decisions[False].candidates[side].cost, rel=1e-6)


@pytest.mark.slow
def test_a_small_seeded_batch_of_passes_has_no_collision_and_stays_on_track(setup):
    """The chapter-6 batch in small: three seeded scenarios on the oval, each raced until
    the ego car is 10 m ahead (or 12 s are up).

    A known failure this does not cover (issue 5's goal, not met; see chapter 6): seeds 1
    and 2 each have one scenario where the ego car gets alongside on the inside just
    before the oval's tight turn (R = 40 m) and the opponent, which does not yield,
    squeezes it against the inside edge at the apex: one collision each."""
    from racing_lib.simulation import overtake_scenarios, run_overtake

    track, line = setup
    results = [run_overtake(line, track, CAR, scenario, max_time=12.0)
               for scenario in overtake_scenarios(3, line, seed=0)]
    for r in results:
        assert r["collisions"] == 0, r["scenario"]
        assert r["track_limit_violations"] == 0, r["scenario"]
        assert r["closest_m"] > 0.5 * CAR.width  # the centres never came near each other
    assert sum(r["passed"] for r in results) >= 2  # the third is not done within 12 s
