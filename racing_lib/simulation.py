"""Closed-loop simulation: the NMPC driving the plant (one car for now).

The plant is the same model (Eq. 1, 2) integrated with finer RK4 steps than the planner's,
optionally with parameters off by a few per cent (``plant_car``). The controller runs at
1 / dt (25 Hz); laps are counted when the car's projection on the raceline wraps past the
start. The log keeps states, inputs, solve times and statuses, and the track-limit
violations (a car centre further than half a car width inside from an edge counts).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from racing_lib.nmpc import NMPCOptions, Planner
from racing_lib.params import VehicleParams
from racing_lib.raceline import Raceline
from racing_lib.track import Track
from racing_lib.vehicle import model


@dataclass
class LapLog:
    """What a closed-loop run recorded, one row per control step."""

    t: np.ndarray
    states: np.ndarray  # (n + 1, 6)
    inputs: np.ndarray  # (n, 2)
    s: np.ndarray  # (n + 1,) raceline arc length, unwrapped [m]
    solve_s: np.ndarray  # (n,)
    success: np.ndarray  # (n,) bool
    statuses: list[str]
    lap_times: list[float]
    track_limit_violations: int
    distance: float
    laps_completed: int
    extra: dict[str, Any] = field(default_factory=dict)

    def lateral_errors(self, line: Raceline) -> np.ndarray:
        """Signed distance of the car from the raceline at every logged state [m]."""
        return np.asarray(line.lateral_error(self.states[:, 0], self.states[:, 1], self.s))

    def max_lateral_error(self, line: Raceline) -> float:
        """The largest distance of the car from the raceline [m]."""
        return float(np.max(np.abs(self.lateral_errors(line))))

    def summary(self) -> dict[str, Any]:
        """The JSON fields of ``racing-lib lap``."""
        solve_ms = 1e3 * self.solve_s
        return {
            "lap_time_s": round(self.lap_times[-1], 3) if self.lap_times else None,
            "lap_times_s": [round(t, 3) for t in self.lap_times],
            "distance_m": round(self.distance, 2),
            "track_limit_violations": self.track_limit_violations,
            "collisions": 0,
            "solver_failures": int((~self.success).sum()),
            "solves": len(self.solve_s),
            "solve_ms_median": round(float(np.median(solve_ms)), 2),
            "solve_ms_p95": round(float(np.percentile(solve_ms, 95)), 2),
        }


def start_state(line: Raceline, s: float = 0.0, offset: float = 0.0, speed: float | None = None,
                heading_error: float = 0.0) -> np.ndarray:
    """A state on (or beside) the raceline at arc length s [m]."""
    pos = line.position(s)
    t = line.tangent(s)
    normal = np.array([-t[1], t[0]])
    heading = float(np.interp(s, line.s, line.heading)) + heading_error
    v = float(line.speed_at(s)) if speed is None else speed
    x, y = pos + offset * normal
    return np.array([x, y, heading, v, 0.0, 0.0])


STARTS = ("raceline", "offset", "slow", "angle")


def named_start(line: Raceline, track: Track, car: VehicleParams, kind: str = "raceline",
                s: float = 0.0) -> np.ndarray:
    """One of the standard starts at arc length s of the raceline [m]:

    - ``"raceline"``: on the raceline at its speed;
    - ``"offset"``: 3 m beside it (towards the side with more room, at most up to 0.5 m
      from the edge), at the raceline's speed and heading;
    - ``"slow"``: on the raceline at half its speed;
    - ``"angle"``: on the raceline at its speed, heading 0.1 rad (5.7 deg) off, towards
      the side with more room.
    """
    if kind not in STARTS:
        raise ValueError(f"start must be one of {STARTS}, got {kind!r}")
    pos = line.position(s)
    s_track, n_line = track.project(float(pos[0]), float(pos[1]))
    pt = track.interpolate(s_track)
    half = 0.5 * car.width
    left, right = float(pt.w_left) - n_line - half, float(pt.w_right) + n_line - half
    side = 1.0 if left >= right else -1.0
    if kind == "offset":
        return start_state(line, s, offset=side * min(3.0, max(left, right) - 0.5))
    if kind == "slow":
        return start_state(line, s, speed=0.5 * float(line.speed_at(s)))
    if kind == "angle":
        return start_state(line, s, heading_error=side * 0.1)
    return start_state(line, s)


def drive_laps(line: Raceline, track: Track, car: VehicleParams, laps: int = 1,
               options: NMPCOptions | None = None, x0: np.ndarray | None = None,
               plant_car: VehicleParams | None = None, plant_substeps: int = 4,
               max_time: float | None = None, progress: bool = False,
               planner: Planner | None = None) -> LapLog:
    """Drive ``laps`` laps with the NMPC from ``x0`` (default: on the raceline at s = 0).

    Lap k ends when the car's unwrapped arc length on the raceline passes k L; the first
    lap is timed from the start.
    """
    options = options or NMPCOptions()
    wall_t0 = time.perf_counter()
    planner = planner or Planner(line, track, car, options)
    dt = options.dt
    plant = model(plant_car or car).step_function(dt, plant_substeps)
    x = start_state(line) if x0 is None else np.asarray(x0, dtype=float)
    s_now = float(line.project_exact(x[0], x[1]))
    if s_now > 0.9 * line.length:  # just behind the line: count from it
        s_now -= line.length
    max_time = max_time or laps * 3.0 * line.lap_time + 10.0
    steps = int(max_time / dt)
    states, inputs, s_log, solve_s, success, statuses = [x.copy()], [], [s_now], [], [], []
    lap_times: list[float] = []
    lap_t0, violations, distance = 0.0, 0, 0.0
    u_prev = np.zeros(2)
    half = 0.5 * car.width
    s_unwrapped = s_now
    # Progress in metres along the raceline, the lap count beside it.
    bar = tqdm(total=round(laps * line.length), desc=f"{options.cost} NMPC", unit="m",
               disable=not progress, leave=False)
    bar_at = 0
    for k in range(steps):
        plan = planner.solve(x, float(np.mod(s_unwrapped, line.length)), u_prev)
        u = plan.u if plan.success or k > 0 else np.array([0.0, 0.0])
        x_next = np.asarray(plant(x, u, 1.0)).ravel()
        distance += float(np.hypot(x_next[0] - x[0], x_next[1] - x[1]))
        s_next = float(line.project(x_next[0], x_next[1], iterations=4,
                                    s_guess=s_unwrapped + x[3] * dt))
        s_unwrapped = s_next
        s_t, n = track.project(x_next[0], x_next[1])
        pt = track.interpolate(s_t)
        if n > pt.w_left - half + 1e-6 or -n > pt.w_right - half + 1e-6:
            violations += 1
        states.append(x_next)
        inputs.append(u)
        s_log.append(s_unwrapped)
        solve_s.append(plan.solve_s)
        success.append(plan.success)
        statuses.append(plan.status)
        x, u_prev = x_next, u
        t_now = (k + 1) * dt
        while len(lap_times) < int(np.floor(s_unwrapped / line.length)):
            # The crossing of the next multiple of L, interpolated inside the step.
            target = (len(lap_times) + 1) * line.length
            frac = (target - s_log[-2]) / max(s_log[-1] - s_log[-2], 1e-9)
            t_cross = t_now - dt + frac * dt
            lap_times.append(t_cross - lap_t0)
            lap_t0 = t_cross
            bar.set_postfix(laps=len(lap_times), refresh=False)
        travelled = min(round(s_unwrapped - s_log[0]), bar.total)
        if travelled > bar_at:
            bar.update(travelled - bar_at)
            bar_at = travelled
        if len(lap_times) >= laps:
            break
        if not np.all(np.isfinite(x)):
            break
    bar.close()
    return LapLog(t=np.arange(len(states)) * dt, states=np.array(states),
                  inputs=np.array(inputs), s=np.array(s_log), solve_s=np.array(solve_s),
                  success=np.array(success, dtype=bool), statuses=statuses,
                  lap_times=lap_times, track_limit_violations=violations, distance=distance,
                  laps_completed=len(lap_times),
                  extra={"planner_build_s": planner.build_s,
                         "wall_s": time.perf_counter() - wall_t0})
