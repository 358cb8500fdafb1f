"""A simple driver: pure pursuit for the steering and a proportional speed controller.

The opponents of the race follow the raceline (or a line beside it) with it, at a chosen
fraction of the raceline's speed; Algorithm 1 uses the same pure pursuit to build its two
initial trajectories towards either side of an opponent. It is deliberately plain: the
NMPC is the subject of the paper, the opponents only need to drive a clean line.

Pure pursuit (Coulter 1992) steers the bicycle onto the arc through a look-ahead point
at distance l_d:

    delta = atan(2 (l_f + l_r) sin(eta) / l_d)

where eta is the angle of the look-ahead point seen from the car's axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from racing_lib.params import VehicleParams
from racing_lib.raceline import Raceline


@dataclass(frozen=True)
class TrackingGains:
    """Settings of the driver.

    Attributes:
        lookahead_time: look-ahead distance per unit speed [s].
        min_lookahead: shortest look-ahead distance [m].
        speed_gain: driving command per m/s of speed error [s/m].
        preview_time: the speed target is the slowest of the next preview_time x speed
            metres of the line [s].
        time_gap: a car in the driver's lane ahead is followed at least this far behind,
            in seconds at the driver's speed, plus ``min_gap`` [s].
        min_gap: the shortest bumper-to-bumper gap kept to a car ahead [m].
        gap_gain: speed target per metre of gap error while following [1/s].
    """

    lookahead_time: float = 0.5
    min_lookahead: float = 10.0
    speed_gain: float = 0.3
    preview_time: float = 0.6
    time_gap: float = 0.3
    min_gap: float = 3.0
    gap_gain: float = 0.5

    def __post_init__(self) -> None:
        if self.lookahead_time <= 0 or self.min_lookahead <= 0 or self.speed_gain <= 0:
            raise ValueError("TrackingGains: lookahead_time, min_lookahead and speed_gain "
                             "must be positive")


def pure_pursuit(state: Any, target_x: float, target_y: float, car: VehicleParams) -> float:
    """Steering angle [rad] that puts the car on the arc through (target_x, target_y)."""
    x, y, phi = float(state[0]), float(state[1]), float(state[2])
    dx, dy = target_x - x, target_y - y
    distance = max(np.hypot(dx, dy), 1e-3)
    eta = np.arctan2(dy, dx) - phi
    delta = np.arctan(2.0 * (car.lf + car.lr) * np.sin(eta) / distance)
    return float(np.clip(delta, -car.delta_max, car.delta_max))


def speed_command(speed: float, target: float, gains: TrackingGains) -> float:
    """Driving command D in [-1, 1] from the speed error [m/s]."""
    return float(np.clip(gains.speed_gain * (target - speed), -1.0, 1.0))


def rate_limited(delta: float, previous: float, car: VehicleParams, dt: float) -> float:
    """The steering angle moved at most delta_rate_max dt from the previous one [rad]."""
    step = car.delta_rate_max * dt
    return float(np.clip(delta, previous - step, previous + step))


class LineFollower:
    """Drives along a raceline, ``offset`` metres to its left, at ``speed_fraction`` of it.

    Args:
        line: the line to follow.
        car: the follower's parameters (for the wheelbase and the steering limits).
        offset: lateral offset from the line, positive to the left [m].
        speed_fraction: target speed as a fraction of the line's speed [-].
        gains: the driver's settings.
    """

    def __init__(self, line: Raceline, car: VehicleParams, offset: float = 0.0,
                 speed_fraction: float = 1.0, gains: TrackingGains | None = None):
        if not 0.0 < speed_fraction <= 1.2:
            raise ValueError(f"speed_fraction must be in (0, 1.2], got {speed_fraction}")
        self.line, self.car, self.offset = line, car, float(offset)
        self.speed_fraction = float(speed_fraction)
        self.gains = gains or TrackingGains()

    def point(self, s: float) -> np.ndarray:
        """The followed line's point at raceline arc length s [m]."""
        t = self.line.tangent(s)
        return self.line.position(s) + self.offset * np.array([-t[1], t[0]])

    def target_speed(self, s: float, preview: float = 0.0) -> float:
        """The speed the follower aims for at arc length s [m/s]: its fraction of the
        slowest raceline speed over the next ``preview`` metres (so it brakes in time)."""
        ahead = s + np.linspace(0.0, preview, 8)
        return self.speed_fraction * float(np.min(self.line.speed_at(ahead)))

    def control(self, state: Any, s: float, previous_delta: float, dt: float,
                ahead: tuple[float, float] | None = None) -> np.ndarray:
        """Inputs [delta, D] at ``state`` whose raceline arc length is ``s``.

        ``ahead``: (gap [m], speed [m/s]) of the nearest car ahead in the driver's lane,
        gap bumper to bumper. The driver keeps its line and does not pass: it holds
        ``min_gap + time_gap * speed`` behind (a plain adaptive cruise control).
        """
        g = self.gains
        speed = float(np.hypot(state[3], state[4]))
        lookahead = max(g.min_lookahead, g.lookahead_time * speed)
        target = self.point(s + lookahead)
        delta = rate_limited(pure_pursuit(state, target[0], target[1], self.car),
                             previous_delta, self.car, dt)
        v_target = self.target_speed(s, g.preview_time * speed)
        if ahead is not None:
            gap, v_ahead = ahead
            v_target = min(v_target, v_ahead + g.gap_gain * (gap - g.min_gap
                                                             - g.time_gap * speed))
        return np.array([delta, speed_command(speed, v_target, g)])
