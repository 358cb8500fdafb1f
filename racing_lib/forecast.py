"""The opponents' forecast from the driver that drives them, and its error (ours).

The NMPC needs each opponent's motion over its horizon (paper Sec. IV-B predicts it at
constant velocity). :func:`racing_lib.nmpc.predict_along` follows the raceline at the
opponent's fraction of its speed; but the opponents of :func:`racing_lib.simulation.race`
are :class:`racing_lib.tracking.LineFollower` drivers, whose pure pursuit cuts corners,
whose speed preview brakes early and whose cruise control holds a gap to the car ahead.
:func:`driver_forecast` runs that driver on the car's own model over the horizon instead,
with the ego car where its last plan has it (the only interaction the drivers react
to). :func:`forecast_error` measures either forecast against what the car then did.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np

from racing_lib.params import VehicleParams
from racing_lib.raceline import Raceline
from racing_lib.tracking import LineFollower


def driver_forecast(line: Raceline, drivers: list[LineFollower],
                    plants: list[Callable[..., Any]], cars: list[VehicleParams],
                    states: np.ndarray, s: np.ndarray, deltas: np.ndarray, steps: int,
                    dt: float, lane_rules: tuple[Callable[..., Any], Callable[..., Any]],
                    ego: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                    ) -> np.ndarray:
    """Every opponent's (steps + 1, 4) rows x, y, phi, speed, driven by its own driver.

    Args:
        line: the raceline the drivers follow.
        drivers, plants, cars: per opponent, its driver, its one-step plant
            ``plant(x, u, alpha_cd)`` and its parameters.
        states: (m, 6) the opponents' states now; s: (m,) their raceline arc lengths
            [m]; deltas: (m,) their last steering angles [rad].
        steps: control periods to forecast; dt: the period [s].
        lane_rules: :func:`racing_lib.simulation.car_ahead` and
            :func:`racing_lib.simulation.car_alongside`, what the drivers react to.
        ego: the ego car's plan as (s [m], lateral [m], speed [m/s]) per stage, held at
            its last stage beyond; None: no ego car in the drivers' view.
    """
    m = len(drivers)
    drivers = [copy.copy(d) for d in drivers]  # a driver with a state (an offset) keeps it
    x = np.array(states, dtype=float).reshape(m, -1)
    s_k = np.array(s, dtype=float).reshape(m)
    delta = np.array(deltas, dtype=float).reshape(m)
    out = np.empty((m, steps + 1, 4))
    out[:, 0] = np.column_stack([x[:, :3], np.hypot(x[:, 3], x[:, 4])])
    all_cars = ([cars[0]] if ego is not None else []) + list(cars)
    for k in range(steps):
        lateral = np.atleast_1d(line.lateral_error(x[:, 0], x[:, 1], s_k))
        speeds = np.hypot(x[:, 3], x[:, 4])
        if ego is not None:
            j = min(k, len(ego[0]) - 1)
            s_all = [float(ego[0][j]), *s_k.tolist()]
            lat_all = [float(ego[1][j]), *lateral.tolist()]
            v_all = [float(ego[2][j]), *speeds.tolist()]
        else:
            s_all, lat_all, v_all = s_k.tolist(), lateral.tolist(), speeds.tolist()
        shift = 1 if ego is not None else 0
        ahead_of, alongside = lane_rules
        for i in range(m):
            u = drivers[i].control(x[i], float(np.mod(s_k[i], line.length)), float(delta[i]),
                                   dt, ahead=ahead_of(i + shift, s_all, lat_all, v_all,
                                                      all_cars),
                                   alongside=alongside(i + shift, s_all, lat_all, all_cars))
            delta[i] = u[0]
            x[i] = np.asarray(plants[i](x[i], u, 1.0)).ravel()
        s_k = s_k + speeds * dt
        out[:, k + 1] = np.column_stack([x[:, :3], np.hypot(x[:, 3], x[:, 4])])
    return out


def forecast_error(predicted: np.ndarray, actual: np.ndarray, lead: int) -> dict[str, float]:
    """How far the forecasts missed, ``lead`` steps on, in each car's frame.

    Args:
        predicted: (n, 3) the forecast x, y, phi made at step k for step k + lead.
        actual: (n + lead, >= 2) the car's states.
        lead: the forecast's lead in steps.

    Returns:
        The 95th percentile and the largest of the error along the car's heading and
        across it [m] (NaN without rows).
    """
    n = min(len(predicted), len(actual) - lead)
    if n <= 0:
        nan = float("nan")
        return {"along_p95_m": nan, "lateral_p95_m": nan, "along_max_m": nan,
                "lateral_max_m": nan}
    p, a = np.asarray(predicted[:n], float), np.asarray(actual[lead:lead + n], float)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    along = np.abs(c * (a[:, 0] - p[:, 0]) + s * (a[:, 1] - p[:, 1]))
    lateral = np.abs(-s * (a[:, 0] - p[:, 0]) + c * (a[:, 1] - p[:, 1]))
    return {"along_p95_m": float(np.percentile(along, 95)),
            "lateral_p95_m": float(np.percentile(lateral, 95)),
            "along_max_m": float(along.max()), "lateral_max_m": float(lateral.max())}
