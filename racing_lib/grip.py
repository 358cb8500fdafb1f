"""What grip a turning car has left for braking: the friction ellipse (ours).

At the tyres' lateral limit a_y,max(v) (:func:`racing_lib.vehicle.lateral_limit`, the
model's own skidpad limit) nothing is left for braking; driving straight, all of it.
Between the two, each axle's forces share the friction ellipse of
:func:`racing_lib.tire.combined_axle_forces`, so the braking left is about

    a_b(v, a_y) = a_b(v) sqrt(1 - (a_y / a_y,max(v))^2)

with a_b(v) the straight-line braking of :func:`racing_lib.vehicle.braking_deceleration`.
The racecraft rows' terminal set (:mod:`racing_lib.sides`) and the follow driver
(:class:`racing_lib.tracking.TrackingGains` ``grip_limited``) count on no more than this.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from racing_lib.params import VehicleParams
from racing_lib.vehicle import lateral_limit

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
