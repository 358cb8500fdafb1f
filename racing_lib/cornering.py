"""The terminal cornering set: a plan may not end where the bend ahead carries the car
over the outside edge (ours).

The terminal row of :mod:`racing_lib.sides` asks that the plan's last state can still
brake in behind its target; it says nothing about the bend that goes on past the
horizon. A plan can therefore end heading for the outside of a bend at a speed the
tyres cannot turn away at: one second later no plan stays on the track. These rows look
a time T (``RacecraftOptions.corner_time``) past the plan's last stage N, with the speed
v held and the tyres' lateral limit a_y,max(v) (:func:`racing_lib.vehicle.lateral_limit`)
used in full to turn away from the edge. Where the outside edge curves at kappa(t), the
edge takes v^2 kappa(t) of that, so the car's distance towards the edge grows as

    x(t) = u t + int_0^t (t - tau) (v^2 kappa(tau) - a_y,max(v)) dtau,

with u the rate at which the plan closes on that edge at its end (the fall of its room
over the last step). On J stretches of Delta t = T / J, kappa_i the largest curvature of
the edge over the i-th stretch of v_bar T (v_bar the warm start's last speed):

    x_j = u t_j + sum_{i<j} (t_j - t_i) (v^2 kappa_i - a_y,max(v)) Delta t,
    t_j = j Delta t,  t_i = (i + 1/2) Delta t,

and the rows, for each edge (the right one in left-hand bends, the left one in
right-hand bends) and j = 1..J, are

    m_out,N - x_j >= 0,

with m_out,N the plan's room to that edge at its last stage (the track-limit rows' own,
so the two share their slack and a candidate that breaks them is dropped like one that
leaves the track). A car parallel to the edge (u = 0) drifts out only where the bend
asks more than the tyres give; one still closing on the edge must have the room to turn
away (u^2 / (2 (a_y,max - v^2 kappa)) in a steady bend). a_y,max(v) enters linearised
at v_bar.

The edges' curvature comes from the centreline's: an edge at offset w to the left has
kappa / (1 - w kappa) (the left one w = w_left, the right one w = -w_right).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from racing_lib.grip import LIMIT_SPEEDS, _lateral_limits

if TYPE_CHECKING:
    from racing_lib.params import VehicleParams
    from racing_lib.raceline import Raceline
    from racing_lib.track import Track

SAMPLES = 6
"""J: stretches of the look past the horizon, each with its own curvature."""
POINTS_PER_SAMPLE = 4  # curvature read at this many points per stretch, the largest kept
N_PARAMETERS = 2 * SAMPLES + 2  # kappa_j of the right edge, of the left edge, a_0, a_1
N_ROWS = 2 * SAMPLES  # the rows: J for each outside edge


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


def approach(closing: Any, speed: Any, kappas: Any, a0: Any, a1: Any,
             corner_time: float) -> list[Any]:
    """x_1..x_J: how far the car has come towards the outside edge after each stretch
    [m] (numbers or CasADi), closing on it at ``closing`` [m/s] now, at ``speed`` [m/s],
    with the edge's curvatures ``kappas`` (J) [1/m] and the lateral limit a_0 + a_1 v
    [m/s^2] over T = ``corner_time`` [s].

    Example:
        >>> t = 1.5  # parallel to the edge, a constant excess e drifts e T^2 / 2
        >>> round(float(approach(0.0, 50.0, [0.01] * SAMPLES, 24.0, 0.0, t)[-1]), 3)
        1.125
    """
    dt = corner_time / SAMPLES
    excess = [speed**2 * kappas[i] - (a0 + a1 * speed) for i in range(SAMPLES)]
    out = []
    for j in range(1, SAMPLES + 1):
        t = j * dt
        x = closing * t
        for i in range(j):
            x = x + (t - (i + 0.5) * dt) * dt * excess[i]
        out.append(x)
    return out


def rows(margins_before: tuple[Any, Any], margins: tuple[Any, Any], speed: Any,
         corner: Any, corner_time: float, dt: float) -> list[Any]:
    """The 2 J rows (>= 0 when met) at the plan's last stage: the room to the right edge
    less x_j in left-hand bends, then the same for the left edge [m]. ``margins`` are the
    plan's rooms (left, right) at its last stage, ``margins_before`` one step of ``dt``
    [s] earlier; ``corner``: the :func:`parameters` (N_PARAMETERS of them)."""
    a0, a1 = corner[2 * SAMPLES], corner[2 * SAMPLES + 1]
    out = []
    for side, first in ((1, 0), (0, SAMPLES)):
        closing = (margins_before[side] - margins[side]) / dt
        kappas = [corner[first + j] for j in range(SAMPLES)]
        out += [margins[side] - x
                for x in approach(closing, speed, kappas, a0, a1, corner_time)]
    return out
