"""What grip a turning car has left for braking: the friction ellipse (ours).

At the tyres' lateral limit a_y,max(v) (:func:`racing_lib.vehicle.lateral_limit`, the
model's own skidpad limit) nothing is left for braking; driving straight, all of it.
Between the two, each axle's forces share the friction ellipse of
:func:`racing_lib.tire.combined_axle_forces`, so the braking left is about

    a_b(v, a_y) = a_b(v) sqrt(1 - (a_y / a_y,max(v))^2)

with a_b(v) the straight-line braking of :func:`racing_lib.vehicle.braking_deceleration`.
The racecraft rows' terminal set (:mod:`racing_lib.sides`) and the follow driver
(:class:`racing_lib.tracking.TrackingGains` ``grip_limited``) count on no more than this.

Past a plan's horizon, :class:`BrakingAhead` brakes a car in behind a target along the
raceline's bends with this share: the target keeps its share of the line's speed (it
slows for the bend as the line does), and the car brakes with what the bend under it
leaves, at most a fraction f of it,

    dv_e/dt = -f a_b(v_e) max(sqrt(1 - (v_e^2 kappa(s_e) / a_y,max(v_e))^2), share_min)

until it runs at the target's speed, then holds to it. The largest distance it closes
on the target on the way, d*, is the terminal set's braking distance: it counts the bend
and the target's braking that the horizon does not see yet, so a plan that met the set
on one step still has a continuation that meets it on the next.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from racing_lib.params import VehicleParams
from racing_lib.vehicle import braking_deceleration, lateral_limit

if TYPE_CHECKING:
    from racing_lib.raceline import Raceline

LIMIT_SPEEDS = np.arange(10.0, 101.0, 10.0)
"""Speeds of the lateral-limit table behind :func:`braking_share` [m/s]."""


@lru_cache(maxsize=8)
def _lateral_limits(car: VehicleParams) -> np.ndarray:
    return np.array([lateral_limit(car, float(v)) for v in LIMIT_SPEEDS])


def braking_share(speed: Any, lateral_acceleration: Any, car: VehicleParams) -> Any:
    """The share of the straight-line braking
    (:func:`racing_lib.vehicle.braking_deceleration`) that the
    friction ellipse leaves while the car turns [-]: sqrt(1 - (a_y / a_y,max(v))^2), 0
    at the lateral limit a_y,max of :func:`lateral_limit` (a table over speed, built once
    per car in about 0.4 s).

    Args:
        speed: the car's speed [m/s] (float or array).
        lateral_acceleration: the lateral acceleration the turn takes, v^2 kappa or v r
            [m/s^2]; its sign does not matter.
        car: the car.

    Example:
        >>> from racing_lib.params import av21
        >>> round(float(braking_share(48.0, 0.0, av21())), 2)
        1.0
    """
    limit = np.interp(np.asarray(speed, dtype=float), LIMIT_SPEEDS, _lateral_limits(car))
    used = np.minimum(np.abs(np.asarray(lateral_acceleration, dtype=float)) / limit, 1.0)
    return np.sqrt(1.0 - used**2)


MIN_BRAKE_SHARE = 0.15
"""share_min: the least share of the braking ever counted on (the brakes are never gone)."""


class BrakingAhead:
    """How much closer a car comes to a target ahead while it brakes in behind it along
    the raceline's bends: the terminal safe set past a plan's horizon (see the module).

    Args:
        line: the raceline whose speed and curvature both cars drive by.
        car: the braking car.
        duration: how long past the plan's end the two are followed [s] (default 5).
        step: the integration step [s] (default 0.1).

    Example:
        >>> from racing_lib.params import av21
        >>> from racing_lib.raceline import optimise
        >>> from racing_lib.track import load
        >>> line = optimise(load("road"), av21())
        >>> ahead = BrakingAhead(line, av21())
        >>> d = ahead.closing(2790.0, 69.0, 2818.0, 47.0, 0.8)  # into the hairpin [m]
    """

    def __init__(self, line: Raceline, car: VehicleParams, duration: float = 5.0,
                 step: float = 0.1):
        if not duration > 0 or not step > 0:
            raise ValueError(f"BrakingAhead needs a positive duration and step, got "
                             f"{duration} and {step}")
        self.length, self.duration, self.step = float(line.length), duration, step
        grid = np.arange(0.0, line.length, 1.0)  # 1 m cells of the line
        self._speed = np.interp(grid, np.r_[line.s, line.length], np.r_[line.speed,
                                                                        line.speed[0]])
        self._kappa = np.abs(np.interp(grid, np.r_[line.s, line.length],
                                       np.r_[line.curvature, line.curvature[0]]))
        speeds = np.arange(0.0, 151.0, 1.0)  # 1 m/s cells of speed
        self._brake = np.maximum(braking_deceleration(speeds, car), 1.0)
        self._limit = np.interp(speeds, LIMIT_SPEEDS, _lateral_limits(car))

    def _line_speed(self, s: float) -> float:
        return float(self._speed[int(s % self.length) % self._speed.size])

    def closing(self, s_ego: float, v_ego: float, s_target: float, v_target: float,
                fraction: float) -> float:
        """d* [m]: the largest distance the car at ``s_ego`` [m] on the line and
        ``v_ego`` [m/s] closes on a target at ``s_target``, ``v_target`` while braking
        with ``fraction`` of its grip-limited braking; the target keeps its share of the
        line's speed."""
        share = v_target / max(self._line_speed(s_target), 1.0)
        dt, top = self.step, self._brake.size - 1
        gap = worst = 0.0
        for _ in range(int(round(self.duration / dt))):
            cell = min(int(v_ego), top)
            used = min(v_ego * v_ego * self._kappa[int(s_ego % self.length)
                                                   % self._kappa.size]
                       / self._limit[cell], 1.0)
            decel = fraction * self._brake[cell] * max(np.sqrt(1.0 - used * used),
                                                       MIN_BRAKE_SHARE)
            target_next = share * self._line_speed(s_target + v_target * dt)
            ego_next = max(v_ego - decel * dt, target_next)
            gap += 0.5 * (v_ego + ego_next - v_target - target_next) * dt
            worst = max(worst, gap)
            s_ego += 0.5 * (v_ego + ego_next) * dt
            s_target += 0.5 * (v_target + target_next) * dt
            v_ego, v_target = ego_next, target_next
        return worst

    def row_scalars(self, s_ego: float, v_ego: float, s_target: float, v_target: float,
                    fraction: float, spread: float = 2.0) -> tuple[float, float]:
        """(v_eff [m/s], a_eff [m/s^2]) with max(v - v_eff, 0)^2 / (2 a_eff) = d*(v) at
        ``v_ego`` and ``v_ego + spread`` [m/s]: the terminal row's braking distance
        (:func:`racing_lib.sides.terminal_row`) as a function of the plan's last speed v.
        a_eff stays within the straight-line braking's ``fraction`` and
        ``MIN_BRAKE_SHARE`` of it."""
        low, high = (np.sqrt(2.0 * self.closing(s_ego, v, s_target, v_target, fraction))
                     for v in (v_ego, v_ego + spread))
        full = fraction * float(self._brake[min(int(v_ego), self._brake.size - 1)])
        if high <= 1e-6:  # no closing even faster: the rows are as loose as they can be
            return v_ego + spread, full
        slope = (high - low) / spread
        decel = full if slope <= 0 else float(np.clip(slope**-2, MIN_BRAKE_SHARE * full,
                                                      full))
        return v_ego - low * np.sqrt(decel), decel
