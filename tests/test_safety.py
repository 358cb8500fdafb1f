"""The plan check of racing_lib.safety: the cautious forecast, the braking model, the
stopping test behind a car in the lane, and the braking fallback."""

import numpy as np
import pytest

from racing_lib.nmpc import Opponent
from racing_lib.params import av21
from racing_lib.safety import (
    PlanCheck,
    SafetyOptions,
    cautious,
)
from racing_lib.vehicle import braking_deceleration, forces

CAR = av21()
DT = 0.04


def straight_plan(x0: float, speed: float, steps: int = 25, y: float = 0.0) -> np.ndarray:
    """States along the x axis at constant speed."""
    x = x0 + speed * DT * np.arange(steps + 1)
    return np.column_stack([x, np.full_like(x, y), np.zeros_like(x), np.full_like(x, speed),
                            np.zeros_like(x), np.zeros_like(x)])


def car_ahead(x: float, speed: float, y: float = 0.0) -> Opponent:
    return Opponent(x, y, 0.0, speed, CAR.length, CAR.width)


def test_the_cautious_forecast_never_speeds_up_and_keeps_the_path():
    t = np.arange(51) * DT
    speed = 40.0 + 10.0 * t  # a car that accelerates at 10 m/s^2
    x = 40.0 * t + 5.0 * t**2
    forecast = np.column_stack([x, np.zeros_like(x), np.zeros_like(x), speed])
    slow = cautious(forecast, DT)
    assert np.all(slow[:, 3] <= 40.0 + 1e-12)
    assert np.allclose(slow[:, 0], 40.0 * t)  # the same path at its speed of now
    steady = np.column_stack([40.0 * t, np.zeros_like(t), np.zeros_like(t), np.full_like(t, 40.0)])
    assert np.allclose(cautious(steady, DT), steady)


def test_braking_is_eq_1s_longitudinal_forces_at_full_brake():
    for v in (20.0, 50.0, 80.0):
        f = forces(v, 0.0, 0.0, 0.0, -1.0, CAR)
        brake = -(f["F_Rx"] + f["F_Fx"]) / CAR.m
        assert braking_deceleration(v, CAR) == pytest.approx(brake, rel=1e-6)
    assert 15.0 < braking_deceleration(60.0, CAR) < 30.0  # m/s^2: brakes and tyres


def test_a_car_ahead_in_the_lane_at_the_same_speed_can_be_followed():
    check = PlanCheck(CAR, DT)
    plan = straight_plan(0.0, 60.0)
    future = cautious(car_ahead(60.0 * 25 * DT + 8.0, 60.0).forecast(100, DT), DT)
    assert check.can_stop_closing(plan[-1], future[25:], CAR.length, CAR.width)


def test_closing_fast_a_few_metres_behind_a_car_cannot_be_stopped():
    check = PlanCheck(CAR, DT)
    end = straight_plan(0.0, 70.0)[-1]
    ahead = cautious(car_ahead(end[0] + 8.0, 55.0).forecast(100, DT), DT)
    assert not check.can_stop_closing(end, ahead, CAR.length, CAR.width)
    # The same car one lane over, or behind, asks for nothing.
    beside = cautious(car_ahead(end[0] + 8.0, 55.0, y=3.0).forecast(100, DT), DT)
    assert check.can_stop_closing(end, beside, CAR.length, CAR.width)
    behind = cautious(car_ahead(end[0] - 8.0, 55.0).forecast(100, DT), DT)
    assert check.can_stop_closing(end, behind, CAR.length, CAR.width)


def test_a_plan_through_a_car_is_not_verified_and_the_fallback_brakes_on_its_steering():
    check = PlanCheck(CAR, DT)
    state = straight_plan(0.0, 70.0)[0]
    slower = [car_ahead(20.0, 50.0)]
    through = straight_plan(0.0, 70.0)
    assert not check.verified(through, slower, 50)
    u, braked = check.fallback(state, [0.01, 0.8], slower)
    assert braked and check.brake_steps == 1
    assert u[0] == pytest.approx(0.01) and u[1] == -1.0
    # Far behind and at its speed, the same plan is verified.
    assert check.verified(through, [car_ahead(200.0, 70.0)], 50)


def test_braking_does_not_help_against_a_car_behind():
    check = PlanCheck(CAR, DT)
    state = straight_plan(0.0, 50.0)[0]
    faster_behind = [car_ahead(-10.0, 70.0)]
    u, braked = check.fallback(state, [0.0, 0.5], faster_behind)
    assert not braked and u[1] == pytest.approx(0.5) and check.brake_steps == 0


@pytest.mark.parametrize("name", ["margin_length", "margin_width", "lane_width"])
def test_negative_margins_are_refused_by_name(name):
    with pytest.raises(ValueError, match=name):
        SafetyOptions(**{name: -0.1})
    with pytest.raises(ValueError, match="horizon_s"):
        SafetyOptions(horizon_s=0.0)
