"""The braking in behind a target past the horizon (racing_lib.grip.BrakingAhead): the
closing distance integrated on a straight, raised by a bend under the brakes and by a
target that slows for it, and the terminal row's fit of it."""

from types import SimpleNamespace

import numpy as np
import pytest

from racing_lib.grip import BrakingAhead
from racing_lib.params import av21
from racing_lib.vehicle import braking_deceleration

CAR = av21()
LENGTH = 4000.0


def _line(speed, curvature=None):
    """A closed line of 4 km sampled every 2 m with the given speed and curvature."""
    s = np.arange(0.0, LENGTH, 2.0)
    return SimpleNamespace(s=s, length=LENGTH, speed=np.asarray(speed(s), float),
                           curvature=np.zeros_like(s) if curvature is None
                           else np.asarray(curvature(s), float))


def test_on_a_straight_the_closing_is_the_integral_of_the_closing_speed_over_the_braking():
    """d = int_{v_o}^{v_e} (v - v_o) / (f a_b(v)) dv, within the 0.1 s steps' error."""
    ahead = BrakingAhead(_line(lambda s: np.full_like(s, 80.0)), CAR)
    v_e, v_o, f = 60.0, 40.0, 0.8
    v = np.linspace(v_o, v_e, 2001)
    integrand = (v - v_o) / (f * braking_deceleration(v, CAR))
    expected = float(np.sum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(v)))
    assert ahead.closing(100.0, v_e, 150.0, v_o, f) == pytest.approx(expected, rel=0.03)
    assert ahead.closing(100.0, v_o, 150.0, v_o, f) == 0.0


def test_a_bend_under_the_brakes_and_a_target_slowing_for_it_both_add_to_the_closing():
    straight = _line(lambda s: np.full_like(s, 80.0))
    bend = _line(lambda s: np.full_like(s, 80.0),
                 lambda s: np.where((s > 100) & (s < 400), 1 / 200, 0.0))
    slowing = _line(lambda s: np.interp(s, [0, 150, 250, LENGTH], [80, 80, 40, 40]))
    args = (100.0, 60.0, 150.0, 40.0, 0.8)
    d_straight = BrakingAhead(straight, CAR).closing(*args)
    assert BrakingAhead(bend, CAR).closing(*args) > 1.2 * d_straight
    # The target at half the line's speed slows to 20 m/s as the line drops to 40.
    assert BrakingAhead(slowing, CAR).closing(*args) > 1.5 * d_straight


def test_the_terminal_rows_fit_gives_the_closing_at_the_last_speed_and_above_it():
    slowing = _line(lambda s: np.interp(s, [0, 150, 250, LENGTH], [80, 80, 40, 40]))
    ahead = BrakingAhead(slowing, CAR)
    v_eff, a_eff = ahead.row_scalars(100.0, 60.0, 150.0, 40.0, 0.8, spread=2.0)
    for v in (60.0, 62.0):
        fitted = max(v - v_eff, 0.0) ** 2 / (2 * a_eff)
        assert fitted == pytest.approx(ahead.closing(100.0, v, 150.0, 40.0, 0.8), rel=1e-6)
    # No closing even 2 m/s faster: the row does not bind.
    v_eff, _ = ahead.row_scalars(100.0, 30.0, 150.0, 40.0, 0.8)
    assert v_eff == 32.0


def test_braking_ahead_refuses_a_duration_that_is_not_positive():
    with pytest.raises(ValueError, match="duration"):
        BrakingAhead(_line(lambda s: np.full_like(s, 80.0)), CAR, duration=0.0)
