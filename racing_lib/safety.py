"""A check of each plan before it is applied, with a braking fallback (ours, not the paper's).

The NMPC looks one second ahead and keeps the cars apart with soft terms. Closing at
10 m/s on a car that brakes, that second can end where nothing the next plan does avoids
the car ahead: every plan on the way was collision-free, and the last one is not. A
safety layer common in automated driving closes the gap (the "safe distance" of
responsibility-sensitive safety, Shalev-Shwartz, Shammah and Shashua 2017,
arXiv:1708.06374). A plan is *verified* when

1. its states keep clear of every opponent's forecast (the cars' rectangles, each
   widened by a margin, do not overlap at any stage), and
2. from its last state the car could still stop closing on any opponent ahead of it in
   its lane by braking, with that opponent assumed to keep to its path and not to speed
   up (:func:`cautious`).

Algorithm 1 keeps the cheaper of its candidates that is verified
(:meth:`racing_lib.overtaking.OvertakingPlanner.step` with ``verify``). If none is, the
plan's steering is kept and the car brakes fully while an opponent is ahead of it: a
step counted as a *brake step* of the race, never hidden.

How hard the ego car can brake: at least with the longitudinal part of Eq. 1 (the
drivetrain at D = -1, rolling resistance and drag), and, given the raceline, as hard as
the raceline itself brakes at that speed. Eq. 1 has no combined slip, so the
minimum-time line scrubs speed with its tyres' side forces on top of the brakes (chapter
4's weave); the opponents, at a fraction of that line's speed, brake at that fraction
squared of its deceleration, and a check with the brakes alone would keep the ego car
tens of metres behind every car ahead of a braking zone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from racing_lib.costs import to_frame
from racing_lib.nmpc import Opponent
from racing_lib.params import VehicleParams
from racing_lib.raceline import Raceline
from racing_lib.vehicle import braking_deceleration


@dataclass(frozen=True)
class SafetyOptions:
    """Settings of the plan check.

    Attributes:
        margin_length: the cars' rectangles are checked this much longer at each end [m].
        margin_width: ... and this much wider on each side [m].
        lane_width: an opponent is in the ego car's lane when their centres are less than
            the two half widths plus this apart sideways [m].
        horizon_s: how long the braking after a plan is followed at most [s].
    """

    margin_length: float = 1.0
    margin_width: float = 0.3
    lane_width: float = 0.2
    horizon_s: float = 6.0

    def __post_init__(self) -> None:
        for name in ("margin_length", "margin_width", "lane_width"):
            if getattr(self, name) < 0:
                raise ValueError(f"SafetyOptions.{name} must be >= 0")
        if not self.horizon_s > 0:
            raise ValueError("SafetyOptions.horizon_s must be positive")


def car_corners(state: Any, length: float, width: float) -> np.ndarray:
    """(4, 2) corners of a car's rectangle, centred on its reference point [m]."""
    x, y, phi = float(state[0]), float(state[1]), float(state[2])
    c, s = np.cos(phi), np.sin(phi)
    half = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * (0.5 * length, 0.5 * width)
    return np.column_stack([x + c * half[:, 0] - s * half[:, 1],
                            y + s * half[:, 0] + c * half[:, 1]])


def rectangles_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Do two convex quadrilaterals ((4, 2) corners each) overlap? Separating axes."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for ex, ey in edges:
            axis = np.array([-ey, ex])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def cautious(forecast: np.ndarray, dt: float) -> np.ndarray:
    """A forecast (rows x, y, phi, speed, one per dt [s]) re-timed so that the car never
    goes faster than it does now: the same path, driven at min(forecast speed, speed now).

    The opponents' drivers lag behind the raceline's speed where it rises; a forecast
    that has the car ahead pull away lets the ego car plan too close behind it.
    """
    speed = np.minimum(forecast[:, 3], forecast[0, 3])
    along = np.r_[0.0, np.cumsum(np.hypot(np.diff(forecast[:, 0]), np.diff(forecast[:, 1])))]
    driven = np.minimum(np.r_[0.0, np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)], along)
    rows = [np.interp(driven, along, forecast[:, j]) for j in range(3)]
    return np.column_stack([*rows, speed])


def line_deceleration(line: Raceline, bin_width: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """The raceline's deceleration envelope: (speeds [m/s], the largest deceleration the
    line reaches within bin_width of each [m/s^2])."""
    decel = -np.gradient(line.speed, line.s) * line.speed
    edges = np.arange(np.floor(line.speed.min()), line.speed.max() + bin_width, bin_width)
    centres, peaks = [], []
    for lo in edges[:-1]:
        inside = (line.speed >= lo) & (line.speed < lo + bin_width)
        if inside.any():
            centres.append(lo + 0.5 * bin_width)
            peaks.append(max(float(decel[inside].max()), 0.0))
    return np.array(centres), np.array(peaks)


DECELERATION_TOP_SPEED = 120.0  # m/s, the top of the check's deceleration table


class PlanCheck:
    """The check of one car's plans against the opponents' forecasts, and its fallback.

    Args:
        car: the ego car's parameters.
        dt: the control period [s] (one plan stage).
        options: the settings.
        line: the raceline, whose deceleration envelope the car is taken to reach
            (:func:`line_deceleration`); without it, the brakes alone.
    """

    def __init__(self, car: VehicleParams, dt: float, options: SafetyOptions | None = None,
                 line: Raceline | None = None):
        self.car, self.dt = car, float(dt)
        self.options = options or SafetyOptions()
        # The deceleration on a speed grid, computed once: the check brakes step by step.
        self._speeds = np.arange(0.0, DECELERATION_TOP_SPEED + 1.0, 1.0)
        decel = braking_deceleration(self._speeds, car)
        if line is not None:
            decel = np.maximum(decel, np.interp(self._speeds, *line_deceleration(line)))
        self._deceleration = decel
        self.brake_steps = 0  # plans that were not verified

    def deceleration(self, speed: float) -> float:
        """How hard the car is taken to brake at ``speed`` [m/s^2]."""
        return float(np.interp(speed, self._speeds, self._deceleration))

    def clear(self, ego: np.ndarray, other: np.ndarray, length: float, width: float) -> bool:
        """Whether the two cars' widened rectangles keep apart."""
        o = self.options
        grow_l, grow_w = 2 * o.margin_length, 2 * o.margin_width
        reach = 0.5 * (np.hypot(self.car.length + grow_l, self.car.width + grow_w)
                       + np.hypot(length + grow_l, width + grow_w))
        if np.hypot(other[0] - ego[0], other[1] - ego[1]) > reach:
            return True
        return not rectangles_overlap(
            car_corners(ego, self.car.length + grow_l, self.car.width + grow_w),
            car_corners(other, length + grow_l, width + grow_w))

    def can_stop_closing(self, ego: np.ndarray, future: np.ndarray, length: float,
                         width: float) -> bool:
        """Whether the car at ``ego`` can stop closing on the car whose cautious forecast
        is ``future`` (rows from the same instant on) by braking in a straight line, if
        that car is ahead in its lane; True if it is not."""
        o = self.options
        dx, dy = to_frame(ego[0], ego[1], *future[0, :3])
        if dx >= 0 or abs(dy) >= 0.5 * (width + self.car.width) + o.lane_width:
            return True
        gap = -dx - 0.5 * (length + self.car.length) - o.margin_length
        speed = float(np.hypot(ego[3], ego[4]))
        for k in range(int(np.ceil(o.horizon_s / self.dt))):
            ahead = float(future[min(k, len(future) - 1), 3])
            if speed <= ahead:
                return True
            if gap < 0:
                return False
            step = max(speed - self.deceleration(speed) * self.dt, 0.0)
            gap += (ahead - 0.5 * (speed + step)) * self.dt
            speed = step
        return gap >= 0

    def verified(self, states: np.ndarray, opponents: list[Opponent],
                 extra_steps: int) -> bool:
        """Whether a plan (rows of states, one per control period from now) keeps clear
        of every opponent's cautious forecast and ends where braking suffices;
        ``extra_steps``: how far past the plan the forecasts reach."""
        n = len(states) - 1
        for opp in opponents:
            future = cautious(opp.forecast(n + extra_steps, self.dt), self.dt)
            if not all(self.clear(states[k], future[k], opp.length, opp.width)
                       for k in range(1, n + 1)):
                return False
            if not self.can_stop_closing(states[n], future[n:], opp.length, opp.width):
                return False
        return True

    def fallback(self, state: Any, u: Any, opponents: list[Opponent]) -> tuple[np.ndarray, bool]:
        """The input for a plan that was not verified: its steering with full braking,
        if an opponent is ahead of the car (counted in ``brake_steps``); ``u`` itself if
        every opponent is behind, where braking would not help. (input, braked)"""
        u = np.asarray(u, dtype=float).ravel()
        state = np.asarray(state, dtype=float).ravel()
        if not any(to_frame(state[0], state[1], o.x, o.y, o.phi)[0] < 0 for o in opponents):
            return u, False
        self.brake_steps += 1
        return np.array([u[0], -1.0]), True
