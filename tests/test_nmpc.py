"""The local NMPC (Eq. 10) on a small oval: it builds, solves, falls back safely, and
drives whole laps inside the track from on and off the raceline with both costs."""

import numpy as np
import pytest
from shapes import oval

from racing_lib.nmpc import SLIDE_DECAY, NMPCOptions, Opponent, Planner
from racing_lib.params import av21
from racing_lib.raceline import optimise
from racing_lib.simulation import STARTS, drive_laps, named_start, start_state

CAR = av21()


@pytest.fixture
def setup(oval_mincurv):
    return oval_mincurv


def test_a_solve_from_the_raceline_converges_and_stays_on_it(setup):
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=0))
    plan = planner.solve(start_state(line, speed=30.0), 0.0)
    assert plan.success, plan.status
    assert plan.states.shape == (26, 6) and plan.inputs.shape == (25, 2)
    # One second ahead the plan is still close to the raceline and inside the track.
    end = plan.states[-1]
    assert abs(line.lateral_error(end[0], end[1], plan.s[-1])) < 1.5
    assert track.contains(plan.states[:, 0], plan.states[:, 1]).all()
    assert np.all(np.abs(plan.inputs[:, 0]) <= CAR.delta_max + 1e-9)


def test_the_shifted_plan_is_computed_once_per_state_and_handed_out_as_a_copy(setup):
    """planned_states (asked for by the drafting forecast and Algorithm 1 each step) and
    the next warm start share one shift of the last plan; writing into what
    planned_states returned changes neither, and a new state gets a new shift."""
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=0))
    x0 = start_state(line, speed=30.0)
    plan = planner.solve(x0, 0.0)
    x1 = plan.states[1] + np.array([0.05, -0.05, 0.0, 0.1, 0.0, 0.0])
    first = planner.planned_states(x1)
    expected = first.copy()
    first[:] = np.nan  # a careless caller
    again = planner.planned_states(x1)
    np.testing.assert_array_equal(again, expected)
    np.testing.assert_array_equal(again[0], x1)
    fresh = Planner(line, track, CAR, NMPCOptions(max_opponents=0))
    fresh.adopt(*planner.warm_start())
    np.testing.assert_array_equal(fresh.planned_states(x1), expected)  # no stale cache
    other = planner.planned_states(plan.states[1])
    np.testing.assert_array_equal(other[0], plan.states[1])
    assert not np.array_equal(other, expected)


def test_an_opponent_ahead_pushes_the_plan_aside(setup):
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=1))
    x0 = start_state(line, speed=30.0)
    ahead = start_state(line, s=18.0, speed=15.0)
    plan = planner.solve(x0, 0.0, opponents=[Opponent(ahead[0], ahead[1], ahead[2], 15.0)])
    assert plan.success, plan.status
    gaps = np.hypot(plan.states[:, 0] - (ahead[0] + 15.0 * np.cos(ahead[2]) *
                                         0.04 * np.arange(26)),
                    plan.states[:, 1] - (ahead[1] + 15.0 * np.sin(ahead[2]) *
                                         0.04 * np.arange(26)))
    assert gaps.min() > 2.0  # never through the opponent


def test_a_failed_solve_is_counted_and_returns_a_usable_plan(setup):
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=0, max_iter=1))
    plan = planner.solve(start_state(line, offset=3.0, speed=30.0, heading_error=0.2), 0.0)
    assert not plan.success and planner.failures == 1
    assert np.all(np.isfinite(plan.u)) and plan.u.shape == (2,)


def test_a_second_failure_in_a_row_hands_the_wheel_to_the_raceline_driver(setup):
    # One failure applies the shifted plan; from the second in a row on, the plain
    # pure-pursuit driver steers back to the raceline, and the warm start is dropped.
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=0, max_iter=1))
    x0 = start_state(line, offset=3.0, speed=30.0, heading_error=0.2)
    first = planner.solve(x0, 0.0)
    assert not first.success and not first.recovery and planner.recoveries == 0
    second = planner.solve(x0, 0.0, first.u)
    assert not second.success and second.recovery and planner.recoveries == 1
    assert planner.failed_in_row == 2 and planner._z_prev is None
    assert np.allclose(second.u, planner._driver.control(x0, 0.0, first.u[0], 0.04))
    # The car is 3 m left of the line heading further left: the driver steers right.
    assert second.u[0] < 0.0


def test_a_run_counts_its_own_recovery_steps(setup):
    # Every solve fails (one iteration allowed): the first applies the shifted plan, each
    # later one the raceline driver; a second run on the same planner counts afresh.
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=0, max_iter=1))
    for _ in range(2):
        summary = drive_laps(line, track, CAR, max_time=0.2, planner=planner).summary()
        assert summary["solver_failures"] == summary["solves"] == 5
        assert summary["solver_recoveries"] == 4
        planner.reset()


def test_recovery_off_keeps_applying_the_shifted_plan(setup):
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=0, max_iter=1,
                                                    recovery_after=0))
    x0 = start_state(line, offset=3.0, speed=30.0, heading_error=0.2)
    u = np.zeros(2)
    for _ in range(3):
        plan = planner.solve(x0, 0.0, u)
        u = plan.u
        assert not plan.recovery
    assert planner.failures == 3 and planner.recoveries == 0


def test_the_lateral_speed_bound_holds_on_the_plan_and_lets_a_slide_shrink(setup):
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=0))
    x0 = start_state(line, speed=30.0)
    plan = planner.solve(x0, 0.0)
    assert plan.success and np.all(np.abs(plan.states[1:, 4]) <= 8.0 + 1e-6)
    # A car sliding at 12 m/s sideways, beyond the 8 m/s bound, still gets a plan: stage
    # 0 is the measurement, and the bound closes in on 8 m/s by SLIDE_DECAY a stage.
    x0[4] = 12.0
    sliding = Planner(line, track, CAR, NMPCOptions(max_opponents=0)).solve(x0, 0.0)
    assert sliding.success, sliding.status
    bound = np.maximum(8.0, 12.0 - SLIDE_DECAY * np.arange(1, 26))
    assert np.all(np.abs(sliding.states[1:, 4]) <= bound + 1e-6)
    # Without the bound the measured slide is not bounded at all.
    free = Planner(line, track, CAR, NMPCOptions(max_opponents=0, max_lateral_speed=None))
    lbx, ubx = free.bounds(x0)
    assert np.all(ubx[4:26 * 6:6] >= 1e3)


@pytest.mark.parametrize("field, value", [("recovery_after", -1), ("recovery_speed", 0.0),
                                          ("recovery_speed", 1.5),
                                          ("max_lateral_speed", 0.0),
                                          ("keep_out_exponent", 3)])
def test_bad_recovery_and_slide_settings_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        NMPCOptions(**{field: value})


def test_a_bad_cost_name_is_refused():
    with pytest.raises(ValueError, match="cost"):
        NMPCOptions(cost="fastest")


def test_two_seconds_of_closed_loop_follow_the_raceline(setup):
    from racing_lib.simulation import drive_laps

    track, line = setup
    log = drive_laps(line, track, CAR, laps=1, options=NMPCOptions(max_opponents=0),
                     x0=start_state(line, speed=30.0), max_time=2.0)
    assert len(log.solve_s) == 50 and log.track_limit_violations == 0
    travelled = log.s[-1] - log.s[0]
    assert travelled == pytest.approx(log.distance, rel=0.05)  # along the line, not across
    assert 50.0 < travelled < 90.0  # about 30 m/s or faster for 2 s
    assert log.summary()["solves"] == 50


@pytest.mark.slow
def test_a_car_at_rest_gets_going_and_its_solves_converge(setup):
    """At v = 0 the speed in the path rows has no derivative; the planner starts from a
    creep instead, so the first solves may fail (counted) but never with a NaN, and the
    car pulls away under the plans."""
    from racing_lib.simulation import drive_laps

    track, line = setup
    log = drive_laps(line, track, CAR, laps=1, options=NMPCOptions(max_opponents=0),
                     x0=start_state(line, speed=0.0), max_time=2.0)
    assert "Invalid_Number_Detected" not in log.statuses
    assert log.success[-25:].all()  # the last second of plans converged
    assert np.hypot(*log.states[-1, 3:5]) > 5.0  # moving after 2 s at full throttle


def test_a_state_that_is_not_six_finite_numbers_is_refused(setup):
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=0))
    with pytest.raises(ValueError, match="6 finite numbers"):
        planner.solve([0.0, 0.0, 0.0, np.nan, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="6 finite numbers"):
        planner.solve([0.0, 0.0, 0.0, 30.0], 0.0)


@pytest.mark.parametrize("cost,start", [("paper", "offset"), ("paper", "angle"),
                                        ("contouring", "offset"), ("contouring", "slow")])
@pytest.mark.slow
def test_a_lap_from_off_the_raceline_stays_inside_the_track(setup, cost, start):
    track, line = setup
    x0 = named_start(line, track, CAR, start, s=20.0)
    log = drive_laps(line, track, CAR, laps=1, options=NMPCOptions(cost=cost), x0=x0)
    assert log.laps_completed == 1
    assert log.track_limit_violations == 0
    assert log.summary()["solver_failures"] <= 1  # the cold start may take one
    # Back on the raceline: the second half of the lap is within a metre of it.
    late = log.lateral_errors(line)[len(log.s) // 2:]
    assert np.abs(late).max() < 1.0
    assert log.lap_times[0] < 1.3 * line.lap_time


def test_named_starts_are_where_they_say():
    track = oval()
    line = optimise(track, CAR, "mincurv")
    on = named_start(line, track, CAR, "raceline", s=30.0)
    offset = named_start(line, track, CAR, "offset", s=30.0)
    slow = named_start(line, track, CAR, "slow", s=30.0)
    angle = named_start(line, track, CAR, "angle", s=30.0)
    assert abs(line.lateral_error(offset[0], offset[1], 30.0)) == pytest.approx(3.0, abs=0.01)
    assert slow[3] == pytest.approx(0.5 * on[3])
    assert abs(angle[2] - on[2]) == pytest.approx(0.1)
    assert track.contains(offset[0], offset[1])
    with pytest.raises(ValueError, match="start"):
        named_start(line, track, CAR, "sideways")
    assert set(STARTS) == {"raceline", "offset", "slow", "angle"}


def test_an_opponent_in_view_switches_to_the_problem_with_its_terms(setup):
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=2))
    x0 = start_state(line, speed=30.0)
    planner.solve(x0, 0.0)
    assert sorted(planner._problems) == [0]
    far_ahead = start_state(line, s=60.0, speed=20.0)
    plan = planner.solve(x0, 0.0, opponents=[Opponent(*far_ahead[:3], 20.0)])
    assert plan.success and sorted(planner._problems) == [0, 1]


def test_a_missed_deadline_is_a_counted_failure_with_the_shifted_plan(setup):
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=0))
    x0 = start_state(line, speed=30.0)
    good = planner.solve(x0, 0.0)
    assert good.success
    hurried = Planner(line, track, CAR, NMPCOptions(max_opponents=0, deadline=1e-6))
    hurried._z_prev, hurried._lam_prev = planner._z_prev, planner._lam_prev
    plan = hurried.solve(x0, 0.0, good.u)
    assert not plan.success and hurried.failures == 1
    assert "Time" in plan.status or "time" in plan.status  # IPOPT's wall-time exit
    # The applied input is the last plan's second one (the plan shifted by one step).
    assert np.allclose(plan.u, good.inputs[1])


@pytest.mark.slow
def test_compiled_derivatives_give_the_interpreted_plan(setup, tmp_path, monkeypatch):
    """codegen=True: build_all generates the C code, gcc compiles it into the cache and
    the solve matches the interpreted one; a second planner loads the cached library."""
    import shutil

    if shutil.which("gcc") is None:
        pytest.skip("no C compiler on this machine")
    monkeypatch.setenv("RACING_LIB_CACHE", str(tmp_path))
    track, line = setup
    x0 = start_state(line, speed=30.0)
    plain = Planner(line, track, CAR, NMPCOptions(max_opponents=0)).solve(x0, 0.0)
    compiled = Planner(line, track, CAR, NMPCOptions(max_opponents=0, codegen=True))
    compiled.build_all()
    libraries = list((tmp_path / "nmpc").glob("*.so"))
    assert len(libraries) == 1
    plan = compiled.solve(x0, 0.0)
    assert plan.success and plain.success
    assert np.allclose(plan.states, plain.states, atol=1e-5)
    again = Planner(line, track, CAR, NMPCOptions(max_opponents=0, codegen=True))
    again.build_all()
    assert list((tmp_path / "nmpc").glob("*.so")) == libraries


def test_a_compiler_error_is_raised_with_its_message(tmp_path):
    import shutil

    from racing_lib.nmpc import compile_libraries

    if shutil.which("gcc") is None:
        pytest.skip("no C compiler on this machine")
    broken = tmp_path / "broken.c"
    broken.write_text("this is not C\n")
    with pytest.raises(RuntimeError, match="gcc failed on broken.so"):
        compile_libraries([(tmp_path / "broken.so", broken)])
    assert not (tmp_path / "broken.so").exists()


def test_without_a_compiler_codegen_stays_interpreted(setup, monkeypatch, caplog):
    from racing_lib import nmpc

    monkeypatch.setenv("CC", "no-such-compiler-here")
    monkeypatch.setitem(nmpc._WARNED, "compiler", False)
    track, line = setup
    planner = Planner(line, track, CAR, NMPCOptions(max_opponents=0, codegen=True))
    with caplog.at_level("WARNING", logger="racing_lib.nmpc"):
        planner.build_all()
    assert "no C compiler" in caplog.text
    assert planner.solve(start_state(line, speed=30.0), 0.0).success


def test_the_early_stop_of_the_benchmark_ends_warm_solves_sooner_on_the_same_path(setup):
    # bench.EARLY_STOP: IPOPT stops at its first acceptable iterate. Driven for 1 s from
    # the raceline, the warm solves take fewer iterations in all and end within 0.3 m of
    # the converged planner's path.
    from racing_lib.bench import EARLY_STOP

    track, line = setup
    runs = {}
    for name, ipopt in (("tuned", {}), ("early", EARLY_STOP)):
        log = drive_laps(line, track, CAR, laps=1, max_time=1.0,
                         options=NMPCOptions(max_opponents=0, ipopt=ipopt))
        assert log.summary()["solver_failures"] == 0
        runs[name] = log
    tuned, early = (np.asarray(runs[n].iterations[1:]) for n in ("tuned", "early"))
    assert early.sum() < tuned.sum()
    gap = np.hypot(*(runs["early"].states[:, :2] - runs["tuned"].states[:, :2]).T)
    assert gap.max() < 0.3
