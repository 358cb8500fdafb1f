"""The terminal cornering set: a plan may not end where the bend ahead carries the car
over the outside edge (ours).

The terminal row of :mod:`racing_lib.sides` asks that the plan's last state can still
brake in behind its target; it says nothing about the bend that goes on past the
horizon. A plan can therefore end on the outside of a long bend at a speed the tyres
cannot hold there: one second later no plan stays on the track. This row looks a time
T (``RacecraftOptions.corner_time``) past the plan's last stage N. With the speed v
held, the tyres' lateral limit a_y,max(v) (:func:`racing_lib.vehicle.lateral_limit`)
used in full, and the outside edge curving at kappa(t), the edge closes in on the car
at v^2 kappa(t) - a_y,max(v) when that is positive. Started parallel to the edge, the
car drifts towards it by

    d(v) = int_0^T (T - t) max(v^2 kappa(t) - a_y,max(v), 0) dt
         ~ sum_j (T - t_j) max(v^2 kappa_j - a_y,max(v), 0) Delta t,

with J samples t_j = (j + 1/2) Delta t, Delta t = T / J, and kappa_j the largest
curvature of that edge over the j-th stretch of v_bar T (v_bar the warm start's last
speed). The row, for each edge (the right one in left-hand bends, the left one in
right-hand bends), is

    m_out,N - d(v_N) >= 0,

with m_out,N the plan's room to that edge at its last stage (the track-limit rows' own,
so the two share their slack and a candidate that breaks it is dropped like one that
leaves the track). a_y,max(v) enters linearised at v_bar; max(., 0) is rounded.

The edges' curvature comes from the centreline's: an edge at offset w to the left has
kappa / (1 - w kappa) (the left one w = w_left, the right one w = -w_right).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from racing_lib._ops import ops_for
from racing_lib.grip import LIMIT_SPEEDS, _lateral_limits

if TYPE_CHECKING:
    from racing_lib.params import VehicleParams
    from racing_lib.raceline import Raceline
    from racing_lib.track import Track

SAMPLES = 6
"""J: stretches of the look past the horizon, each with its own curvature."""
POINTS_PER_SAMPLE = 4  # curvature read at this many points per stretch, the largest kept
N_PARAMETERS = 2 * SAMPLES + 2  # kappa_j of the right edge, of the left edge, a_0, a_1
ROUNDING = 0.05  # m/s^2, the rounding of max(., 0) in the drift


def outside_curvatures(line: Raceline, track: Track) -> np.ndarray:
    """(2, len(line.s)): at each raceline sample, the curvature of the right edge where
    the track turns left (else 0), and that of the left edge where it turns right, as a
    positive number [1/m].
    On a ring of radius R turning left, the first row is 1 / (R + w_right), the second 0.
    """
    s_track = np.asarray(track.project(line.x, line.y)[0], dtype=float)
    grid = np.r_[track.s, track.length]

    def at(values: np.ndarray) -> np.ndarray:
        return np.interp(np.mod(s_track, track.length), grid, np.r_[values, values[0]])

    kappa, w_left, w_right = at(track.curvature), at(track.w_left), at(track.w_right)
    left_edge = kappa / np.maximum(1.0 - w_left * kappa, 1e-3)
    right_edge = kappa / np.maximum(1.0 + w_right * kappa, 1e-3)
    return np.vstack([np.maximum(right_edge, 0.0), np.maximum(-left_edge, 0.0)])


def parameters(curvatures: np.ndarray, line: Raceline, s_end: float, speed: float,
               car: VehicleParams, corner_time: float, share: float = 1.0) -> np.ndarray:
    """The row's parameters for a plan ending at arc length ``s_end`` [m] at ``speed``
    [m/s]: kappa_j of the right edge, of the left edge (J each) [1/m], then a_0 [m/s^2]
    and a_1 [1/s] of share * a_y,max(v) ~ a_0 + a_1 v, linearised at ``speed``.

    ``curvatures`` are :func:`outside_curvatures`; ``corner_time`` is T [s].
    """
    speed = max(float(speed), 1.0)
    stretch = speed * corner_time / SAMPLES
    at = s_end + stretch * (np.arange(SAMPLES * POINTS_PER_SAMPLE) + 0.5) / POINTS_PER_SAMPLE
    grid = np.r_[line.s, line.length]
    kappas = [np.interp(np.mod(at, line.length), grid, np.r_[row, row[0]])
              .reshape(SAMPLES, POINTS_PER_SAMPLE).max(axis=1) for row in curvatures]
    limits = _lateral_limits(car)
    v = float(np.clip(speed, LIMIT_SPEEDS[0], LIMIT_SPEEDS[-1]))
    k = min(int(np.searchsorted(LIMIT_SPEEDS, v, side="right")) - 1, LIMIT_SPEEDS.size - 2)
    slope = (limits[k + 1] - limits[k]) / (LIMIT_SPEEDS[k + 1] - LIMIT_SPEEDS[k])
    value = limits[k] + slope * (v - LIMIT_SPEEDS[k])
    return np.r_[kappas[0], kappas[1], share * (value - slope * v), share * slope]


def drift(speed: Any, kappas: Any, a0: Any, a1: Any, corner_time: float) -> Any:
    """d(v): how far the outside edge closes in on a car at ``speed`` [m/s] over the
    time T = ``corner_time`` [s] with curvatures ``kappas`` (J of them) [1/m] and the
    lateral limit a_0 + a_1 v [m/s^2], in metres (numbers or CasADi).

    Example:
        >>> t = 1.5  # a constant excess e drifts e T^2 / 2
        >>> round(float(drift(50.0, [0.01] * SAMPLES, 24.0, 0.0, t)), 3)
        1.126
    """
    op = ops_for(speed, a0)
    dt = corner_time / SAMPLES
    total = 0.0
    for j in range(SAMPLES):
        excess = speed**2 * kappas[j] - (a0 + a1 * speed)
        total = total + (corner_time - (j + 0.5) * dt) * dt * 0.5 * (
            excess + op.sqrt(excess**2 + ROUNDING**2))
    return total


def rows(margin_left: Any, margin_right: Any, speed: Any, corner: Any,
         corner_time: float) -> list[Any]:
    """The two rows (>= 0 when met) at the plan's last stage: the room to the right edge
    less the drift towards it in left-hand bends, and the same on the left [m].
    ``corner``: the :func:`parameters` (N_PARAMETERS of them)."""
    a0, a1 = corner[2 * SAMPLES], corner[2 * SAMPLES + 1]
    right = [corner[j] for j in range(SAMPLES)]
    left = [corner[SAMPLES + j] for j in range(SAMPLES)]
    return [margin_right - drift(speed, right, a0, a1, corner_time),
            margin_left - drift(speed, left, a0, a1, corner_time)]
