"""Closed-loop simulation: the NMPC driving the plant (one car for now).

The plant is the same model (Eq. 1, 2) integrated with finer RK4 steps than the planner's,
optionally with parameters off by a few per cent (``plant_car``). The controller runs at
1 / dt (25 Hz); laps are counted when the car's projection on the raceline wraps past the
start. The log keeps states, inputs, solve times and statuses, and the track-limit
violations (a car centre further than half a car width inside from an edge counts).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from racing_lib.drafting import drag_factor
from racing_lib.errors import InputError
from racing_lib.forecast import driver_forecast, forecast_error
from racing_lib.nmpc import NMPCOptions, Opponent, Planner, predict_along
from racing_lib.overtaking import OvertakingOptions, OvertakingPlanner
from racing_lib.params import DraftingParams, VehicleParams
from racing_lib.racecraft import RacecraftPlanner
from racing_lib.raceline import Raceline
from racing_lib.safety import PlanCheck, SafetyOptions, car_corners, rectangles_overlap
from racing_lib.sides import RacecraftOptions
from racing_lib.track import Track
from racing_lib.tracking import DefendingFollower, LineFollower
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
    retried: np.ndarray  # (n,) bool: the first attempt failed, the exact Hessian was tried
    iterations: np.ndarray  # (n,) IPOPT iterations of the solve that made the plan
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
            "solver_retries": int(self.retried.sum()),
            # steps on which the raceline driver steered after failed solves in a row
            "solver_recoveries": int(self.extra.get("recoveries", 0)),
            "solves": len(self.solve_s),
            "iterations_median": float(np.median(self.iterations)),
            "solve_ms_median": round(float(np.median(solve_ms)), 2),
            "solve_ms_p95": round(float(np.percentile(solve_ms, 95)), 2),
        }


def start_state(line: Raceline, s: float = 0.0, offset: float = 0.0, speed: float | None = None,
                heading_error: float = 0.0) -> np.ndarray:
    """A state on (or beside) the raceline at arc length s [m], moving as the optimal lap
    does there: its body velocities and yaw rate (scaled with ``speed`` if given), and
    its body heading (the direction of travel less the body slip), plus
    ``heading_error`` [rad]."""
    pos = line.position(s)
    t = line.tangent(s)
    normal = np.array([-t[1], t[0]])
    grid, at = np.r_[line.s, line.length], float(np.mod(s, line.length))

    def on_line(values: np.ndarray) -> float:
        return float(np.interp(at, grid, np.r_[values, values[0]]))

    vx, vy, r = on_line(line.vx), on_line(line.vy), on_line(line.yaw_rate)
    v_line = float(np.hypot(vx, vy))
    scale = 1.0 if speed is None else speed / v_line
    course = float(np.arctan2(t[1], t[0]))
    heading = course - float(np.arctan2(vy, vx)) + heading_error
    x, y = pos + offset * normal
    return np.array([x, y, heading, scale * vx, scale * vy, scale * r])


STARTS = ("raceline", "offset", "slow", "angle")


def _over_the_edge(track: Track, state: np.ndarray, half_width: float, dt: float,
                   s_guess: float | None = None) -> tuple[bool, float]:
    """A track-limit violation: the car's centre closer than half its width to an edge;
    and where the car's centreline projection starts on its next step, ``dt`` [s] on
    (the ``s_guess`` of that call: its arc length now, moved on by its speed)."""
    s, n = track.project(state[0], state[1], iterations=6 if s_guess is None else 4,
                         s_guess=s_guess)
    left, right = track.room_at(s, n, keep=half_width)
    return bool(min(left, right) < -1e-6), s + state[3] * dt


def corners_over_edge(track: Track, state: np.ndarray, car: VehicleParams, dt: float,
                      s_guess: np.ndarray | None = None) -> tuple[bool, np.ndarray]:
    """A track-limit violation counted with the car's four corners: any corner beyond an
    edge (at body slip a corner reaches further out than the centre plus half the
    width); and the corners' centreline arc lengths moved on by the car's speed over
    ``dt`` [s], the next call's ``s_guess`` [m]."""
    corners = car_corners(state, car.length, car.width)
    s, n = track.project(corners[:, 0], corners[:, 1], iterations=6 if s_guess is None else 4,
                         s_guess=s_guess)
    left, right = track.room_at(s, n)
    over = bool(min(np.min(left), np.min(right)) < -1e-6)
    return over, np.asarray(s, dtype=float) + float(state[3]) * dt


PREDICTIONS = ("line", "driver")


def _count_laps(lap_times: list[float], lap_t0: float, s_log: list[float], t_now: float,
                dt: float, length: float) -> float:
    """Append the laps completed in the last step (a lap ends when the unwrapped arc
    length has grown by another ``length`` since the start, the crossing interpolated
    inside the step); returns the time the current lap began."""
    while len(lap_times) < int(np.floor((s_log[-1] - s_log[0]) / length)):
        target = s_log[0] + (len(lap_times) + 1) * length
        frac = (target - s_log[-2]) / max(s_log[-1] - s_log[-2], 1e-9)
        t_cross = t_now - dt + frac * dt
        lap_times.append(t_cross - lap_t0)
        lap_t0 = t_cross
    return lap_t0


def straight_start(line: Raceline, straight_curvature: float = 1.0 / 500.0) -> float:
    """Arc length of the middle of the raceline's longest straight [m]: the longest run of
    points with |kappa| below ``straight_curvature`` [1/m] (0 if there is none)."""
    flat = np.abs(line.curvature) < straight_curvature
    if flat.all() or not flat.any():
        return 0.0
    shift = int(np.argmin(flat))  # start the scan on a curved point: runs do not wrap
    rolled = np.roll(flat, -shift)
    best_len, best_mid, run_start = 0.0, 0.0, None
    s_rolled = np.mod(np.roll(line.s, -shift) - line.s[shift], line.length)
    for i, is_flat in enumerate(np.r_[rolled, False]):
        if is_flat and run_start is None:
            run_start = i
        elif not is_flat and run_start is not None:
            a, b = s_rolled[run_start], s_rolled[i - 1]
            if b - a > best_len:
                best_len, best_mid = b - a, 0.5 * (a + b)
            run_start = None
    return float(np.mod(best_mid + line.s[shift], line.length))


def named_start(line: Raceline, track: Track, car: VehicleParams, kind: str = "raceline",
                s: float | None = None) -> np.ndarray:
    """One of the standard starts at arc length s of the raceline [m] (``None``: the
    middle of its longest straight, :func:`straight_start`):

    - ``"raceline"``: on the raceline at its speed;
    - ``"offset"``: 3 m beside it (towards the side with more room, at most up to 0.5 m
      from the edge), at the raceline's speed and heading;
    - ``"slow"``: on the raceline at half its speed;
    - ``"angle"``: on the raceline at its speed, heading 0.1 rad (5.7 deg) off, towards
      the side with more room.
    """
    if kind not in STARTS:
        raise ValueError(f"start must be one of {STARTS}, got {kind!r}")
    if s is None:
        s = straight_start(line)
    pos = line.position(s)
    left, right = (float(v) for v in track.room(float(pos[0]), float(pos[1]),
                                                 keep=0.5 * car.width))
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

    Lap k ends when the car's unwrapped arc length on the raceline has grown by k L since
    the start (a flying lap from wherever the car starts).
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
    retried, iterations = [], []
    lap_times: list[float] = []
    lap_t0, violations, distance = 0.0, 0, 0.0
    # The optimal lap's inputs where the car starts: the rate limit's first reference.
    u_prev = np.array([np.interp(np.mod(s_now, line.length), line.s, line.inputs[:, j])
                       for j in range(2)])
    half = 0.5 * car.width
    s_unwrapped = s_now
    # Progress in metres along the raceline, the lap count beside it.
    bar = tqdm(total=round(laps * line.length), desc=f"{options.cost} NMPC", unit="m",
               disable=not progress, leave=False)
    bar_at = 0
    recoveries = 0  # steps of this run on which the raceline driver steered
    edge_guess = None  # the car's next centreline arc length, for the track-limit check
    for k in range(steps):
        plan = planner.solve(x, float(np.mod(s_unwrapped, line.length)), u_prev)
        u = plan.u if plan.success or k > 0 else u_prev
        x_next = np.asarray(plant(x, u, 1.0)).ravel()
        distance += float(np.hypot(x_next[0] - x[0], x_next[1] - x[1]))
        s_next = float(line.project(x_next[0], x_next[1], iterations=4,
                                    s_guess=s_unwrapped + x[3] * dt))
        s_unwrapped = s_next
        over, edge_guess = _over_the_edge(track, x_next, half, dt, edge_guess)
        violations += over
        states.append(x_next)
        inputs.append(u)
        s_log.append(s_unwrapped)
        solve_s.append(plan.solve_s)
        success.append(plan.success)
        statuses.append(plan.status)
        retried.append(plan.retried)
        recoveries += plan.recovery
        iterations.append(plan.iterations)
        x, u_prev = x_next, u
        t_now = (k + 1) * dt
        done = len(lap_times)
        lap_t0 = _count_laps(lap_times, lap_t0, s_log, t_now, dt, line.length)
        if len(lap_times) > done:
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
                  retried=np.array(retried, dtype=bool), iterations=np.array(iterations),
                  lap_times=lap_times, track_limit_violations=violations, distance=distance,
                  laps_completed=len(lap_times),
                  extra={"planner_build_s": planner.build_s, "recoveries": recoveries,
                         "wall_s": time.perf_counter() - wall_t0})


# ---------------------------------------------------------------------------------------
# The multi-car race.


@dataclass(frozen=True)
class OpponentSpec:
    """An opponent of the race: where it starts and how it drives.

    Attributes:
        gap: how far ahead of the ego car it starts, along the raceline [m].
        speed_fraction: its target speed as a fraction of the raceline's [-].
        offset: the line it follows, this far left of the raceline [m].
        car: its parameters (default: the ego car's).
        defend: it covers the inside before braking zones
            (:class:`racing_lib.tracking.DefendingFollower`; default False: it holds
            its line).
    """

    gap: float
    speed_fraction: float = 0.9
    offset: float = 0.0
    car: VehicleParams | None = None
    defend: bool = False


GRID_CLEARANCE = 3.0
"""Least bumper-to-bumper distance between cars one behind the other on the start grid
[m]: the opponents' driver keeps 3 m (``TrackingGains.min_gap``)."""

GRID_LAP_MARGIN = 50.0
"""Road kept free between the front-most opponent's nose and the ego car's tail, one lap
on [m]: about a second at racing speed. Without it the front-most opponent, which the race
ranks ahead of everyone, would start just behind the ego car."""


class GridError(InputError):
    """The cars of a race do not fit on the lap; the message gives the numbers."""


def check_grid(opponents: list[OpponentSpec], lap_length: float, car: VehicleParams,
               clearance: float = GRID_CLEARANCE, margin: float = GRID_LAP_MARGIN) -> None:
    """Refuse a start grid that does not fit on the lap, before any work is done.

    The rule: each opponent starts ahead of the ego car by its ``gap`` (centre to centre
    along the raceline [m]). Sorted by gap, every car must start at least half the sum of
    its and the car behind's lengths plus ``clearance`` [m] ahead of it, and the
    front-most opponent's nose must stay ``margin`` [m] short of the ego car's tail one
    lap on: ``max(gap) + (its length + the ego car's) / 2 + margin <= lap_length``. So
    the sum of the gaps between consecutive cars, the car lengths and the margin fit in
    the lap. Gaps beyond a lap would put an opponent a lap ahead, and overlapping cars
    would collide at once; the race's positions would mean nothing.

    Args:
        opponents: the opponents (any order).
        lap_length: length of the lap the gaps are measured along [m].
        car: the ego car (and the opponents' car where their ``car`` is None).
        clearance: least bumper-to-bumper distance on the grid [m].
        margin: road kept free ahead of the front-most opponent, before the ego car [m].

    Raises:
        GridError: naming the cars, their gaps and the lengths needed.
    """
    gaps = [float(spec.gap) for spec in opponents]
    bad = next((i for i, g in enumerate(gaps) if not np.isfinite(g)), None)
    if bad is not None:
        raise GridError(f"race: opponent {bad + 1}'s gap must be a finite number of metres, "
                        f"got {opponents[bad].gap!r}")
    order = sorted(range(len(gaps)), key=gaps.__getitem__)
    lengths = [(spec.car or car).length for spec in opponents]
    behind, behind_gap, behind_length = "the ego car", 0.0, car.length
    for i in order:
        need = 0.5 * (behind_length + lengths[i]) + clearance
        if gaps[i] - behind_gap < need:
            raise GridError(
                f"race: opponent {i + 1} starts {gaps[i]:g} m ahead, {gaps[i] - behind_gap:.1f}"
                f" m ahead of {behind}; cars {behind_length:g} and {lengths[i]:g} m long "
                f"need {need:.1f} m centre to centre ({clearance:g} m between bumpers)")
        behind, behind_gap, behind_length = f"opponent {i + 1}", gaps[i], lengths[i]
    if order:
        front = order[-1]
        need = gaps[front] + 0.5 * (lengths[front] + car.length) + margin
        if need > lap_length:
            raise GridError(
                f"race: the start grid does not fit on the {lap_length:.1f} m lap: "
                f"opponent {front + 1} starts {gaps[front]:.1f} m ahead, and with the car "
                f"lengths and {margin:g} m kept free before the ego car the grid needs "
                f"{need:.1f} m; use fewer opponents, smaller gaps or a longer track")


def tow_factor(follower: np.ndarray, leaders: list[np.ndarray], length: float,
               drafting: DraftingParams) -> float:
    """alpha_cd of a car from the cars around it: the strongest tow of any car ahead.

    dx is the gap from the leader's rear to the follower's nose along the leader's
    heading (centre distance less one car length), dy the offset from its axis.
    """
    if len(leaders) == 0:
        return 1.0
    return float(tow_factors(np.asarray(follower)[None, :],
                             np.asarray(leaders)[None, :, :], length, drafting)[0])


def tow_factors(followers: np.ndarray, leaders: np.ndarray, length: Any,
                drafting: DraftingParams) -> np.ndarray:
    """:func:`tow_factor` for many follower states at once (e.g. every stage of a plan).

    Args:
        followers: (n, >= 5) states [x, y, phi, v_x, v_y, ...].
        leaders: (n, m, >= 3) the m other cars' states at the same n instants.
        length: the car length of the follower(s) [m], a float or (n,).
    """
    f, lead = np.asarray(followers, float), np.asarray(leaders, float)
    c, s = np.cos(lead[..., 2]), np.sin(lead[..., 2])
    ex = c * (f[:, None, 0] - lead[..., 0]) + s * (f[:, None, 1] - lead[..., 1])
    ey = -s * (f[:, None, 0] - lead[..., 0]) + c * (f[:, None, 1] - lead[..., 1])
    v = np.hypot(f[:, 3], f[:, 4])[:, None]
    # Behind a leader (ex < 0) the gap is its rear to the follower's nose.
    gap = -ex - np.broadcast_to(np.asarray(length, float), (len(f),))[:, None]
    alpha = np.where(ex < 0.0, drag_factor(gap, ey, v, drafting), 1.0)
    return alpha.min(axis=1, initial=1.0)


def car_ahead(i: int, s: list[float], lateral: list[float], speeds: list[float],
              cars: list[VehicleParams], reach: float = 80.0) -> tuple[float, float] | None:
    """(gap [m], speed [m/s]) of the nearest car ahead of car ``i`` in its lane, or None.

    In its lane: the two cars' lateral positions on the raceline ``lateral`` [m] are less
    than their half widths plus 0.5 m apart. The gap is bumper to bumper along the
    raceline (``s`` unwrapped, [m]); cars further than ``reach`` [m] are not looked at.
    """
    best = None
    for j in range(len(s)):
        if j == i:
            continue
        centres = s[j] - s[i]
        side = abs(lateral[j] - lateral[i])
        if 0.0 < centres <= reach and side < 0.5 * (cars[i].width + cars[j].width) + 0.5:
            gap = centres - 0.5 * (cars[i].length + cars[j].length)
            if best is None or gap < best[0]:
                best = (gap, speeds[j])
    return best


def car_alongside(i: int, s: list[float], lateral: list[float], cars: list[VehicleParams],
                  reach: float = 3.0) -> bool:
    """Whether another car overlaps car ``i`` along the raceline (centres closer than the
    half lengths plus 1 m, ``s`` unwrapped [m]) within ``reach`` metres of its side."""
    for j in range(len(s)):
        if j == i:
            continue
        along = abs(s[j] - s[i]) < 0.5 * (cars[i].length + cars[j].length) + 1.0
        if along and abs(lateral[j] - lateral[i]) < 0.5 * (cars[i].width + cars[j].width) + reach:
            return True
    return False


@dataclass
class RaceLog:
    """What a race recorded. Car 0 is the ego car; rows are control steps."""

    t: np.ndarray
    states: np.ndarray  # (cars, n + 1, 6)
    s: np.ndarray  # (cars, n + 1) unwrapped raceline arc length [m]
    inputs: np.ndarray  # (cars, n, 2)
    alpha_cd: np.ndarray  # (cars, n) the drafting factor each car felt
    solve_s: np.ndarray  # (n,) the ego planner's solve times (all candidates)
    success: np.ndarray  # (n,) the applied plan converged
    retried: np.ndarray  # (n,)
    iterations: np.ndarray  # (n,) IPOPT iterations of the applied plan's solve
    directions: list[str]  # Algorithm 1's choice per step
    statuses: list[str]  # IPOPT's return status of the applied plan, per step
    lap_times: list[list[float]]  # per car
    collisions: int
    track_limit_violations: int  # ego car
    overtakes: int  # the ego car moved ahead of an opponent
    passed_by: int  # an opponent moved ahead of the ego car
    wall_s: float
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def final_positions(self) -> list[int]:
        """Race position of each car at the end (1 = leading); index 0 is the ego car."""
        order = np.argsort(-self.s[:, -1], kind="stable")
        positions = np.empty(len(order), dtype=int)
        positions[order] = np.arange(1, len(order) + 1)
        return positions.tolist()

    @property
    def realtime_factor(self) -> float:
        """Simulated time per second of computing (> 1: faster than real time)."""
        return float(self.t[-1] / self.wall_s) if self.wall_s > 0 else float("inf")

    def summary(self) -> dict[str, Any]:
        """The JSON fields of ``racing-lib race``."""
        solve_ms = 1e3 * self.solve_s
        return {
            "lap_times_s": [[round(t, 3) for t in laps] for laps in self.lap_times],
            "final_positions": self.final_positions,
            "overtakes": self.overtakes,
            "passed_by": self.passed_by,
            "collisions": self.collisions,
            "track_limit_violations": self.track_limit_violations,
            "solver_failures": int((~self.success).sum()),
            "solver_retries": int(self.retried.sum()),
            # steps on which the raceline driver steered after failed solves in a row
            "solver_recoveries": int(self.extra.get("recoveries", 0)),
            "solves": len(self.solve_s),
            "iterations_median": float(np.median(self.iterations)),
            "solve_ms_median": round(float(np.median(solve_ms)), 2),
            "solve_ms_p95": round(float(np.percentile(solve_ms, 95)), 2),
            "realtime_factor": round(self.realtime_factor, 2),
            "side_switches": int(self.extra.get("side_switches", 0)),
            # the centre closer than half a width to an edge above; any corner beyond it here
            "corner_track_limit_violations": int(self.extra.get(
                "corner_track_limit_violations", 0)),
            # applied plans that broke their racecraft rows; candidates dropped
            "violating_plans": int(self.extra.get("violating_plans", 0)),
            "dropped_candidates": int(self.extra.get("dropped_candidates", 0)),
            # steps on which every candidate was dropped (the last plan, then the follow driver)
            "guarded_steps": int(self.extra.get("guarded_steps", 0)),
            # steps on which a candidate a little over the edge was applied instead
            "edge_relaxed_steps": int(self.extra.get("edge_relaxed_steps", 0)),
            # steps on which the follow candidate was applied short of its rows, clear behind
            "short_follow_steps": int(self.extra.get("short_follow_steps", 0)),
            "forecast_error": self.extra.get("forecast_error", {}),
        }


SAFETY_PREDICTION_STEPS = 50  # control periods the opponents are forecast past the plan


# Over the complexity limit (26 against 15): the race loop, to be split into named steps
# (observe and forecast, plan, advance the plants, keep the books).
def race(line: Raceline, track: Track, car: VehicleParams, opponents: list[OpponentSpec],  # noqa: C901
         laps: int = 1, options: NMPCOptions | None = None,
         overtaking: OvertakingOptions | None = None, drafting: bool = True,
         drafting_params: DraftingParams | None = None, start_s: float = 0.0,
         plant_substeps: int = 2, max_time: float | None = None,
         progress: bool = False,
         stop: Callable[[list[float]], bool] | None = None,
         planner: OvertakingPlanner | None = None,
         start_speed: float | None = None,
         safety: SafetyOptions | None = None,
         racecraft: RacecraftOptions | None = None, prediction: str = "line",
         delay: bool = False) -> RaceLog:
    """The ego car (NMPC with Algorithm 1) against opponents driven by :class:`LineFollower`.

    Every car is the same model (each with its own parameters), integrated with
    ``plant_substeps`` RK4 steps per control step; with ``drafting`` each feels the tow
    of the car ahead (:func:`tow_factor`), and the ego planner is told the tow it will
    feel along its plan. The race ends when the ego car has done ``laps`` laps.
    Collisions are counted as new overlaps of the cars' rectangles. ``stop`` ends the
    race early when it returns True for the cars' unwrapped arc lengths. ``planner``: the
    ego car's Algorithm 1 (default: an :class:`OvertakingPlanner` built from the
    arguments; e.g. :class:`racing_lib.rti.RTIOvertakingPlanner`). ``start_speed``: the
    ego car's start speed as a fraction of the raceline's (default: the planner's speed
    ceiling ``options.speed_margin``; a car started faster than its ceiling in a braking
    zone, where the raceline already brakes at the tyres' limit, can never get under it,
    and the plan drifts off the line to project where the ceiling is higher).
    ``safety``: check every plan before it is applied (:mod:`racing_lib.safety`, off by
    default); the check's time is in the solve times, and the steps on which the car
    braked instead are ``log.extra["brake_steps"]``. ``racecraft``: the ego car's
    Algorithm 1 is :class:`racing_lib.racecraft.RacecraftPlanner` with these settings
    (default None: :class:`OvertakingPlanner`). ``prediction``: how the ego car forecasts
    the opponents, ``"line"`` (along the raceline at their fraction of its speed,
    :func:`predict_along`, the default) or ``"driver"`` (their own drivers run on their
    own models, :func:`racing_lib.forecast.driver_forecast`); the forecasts' error one
    horizon on is ``log.extra["forecast_error"]``. ``delay``: each control is applied
    one step late, planned from the state the car is predicted to reach (the paper's
    "send the first control at the end of the time slot"; default False).

    Track-limit violations are the steps with the ego car's centre closer than half its
    width to an edge; ``log.extra["corner_track_limit_violations"]`` counts the steps with
    any of its four corners beyond an edge (:func:`corners_over_edge`), which at body
    slip reach further out. Where they happen: ``log.extra["collision_s"]`` and
    ``log.extra["corner_limit_s"]``, the ego car's unwrapped arc length [m] at each
    collision and each corner-counted step.

    Raises:
        GridError: the cars do not fit on the lap (:func:`check_grid`), before any work.
    """
    # Gaps are along the raceline; a corner-cutting line is shorter than the centreline.
    check_grid(opponents, min(line.length, track.length), car)
    options = options or NMPCOptions()
    drafting_params = drafting_params or DraftingParams()
    ego_fraction = options.speed_margin if start_speed is None else start_speed
    if prediction not in PREDICTIONS:
        raise ValueError(f"race: prediction must be one of {PREDICTIONS}, got {prediction!r}")
    if not 0 < ego_fraction <= 1.5:
        raise ValueError(f"race: start_speed must be in (0, 1.5] of the raceline's speed, "
                         f"got {ego_fraction}")
    dt, N = options.dt, options.horizon
    build_t0 = time.perf_counter()
    if planner is None and racecraft is not None:
        planner = RacecraftPlanner(line, track, car, options, overtaking, racecraft)
    elif planner is None:
        planner = OvertakingPlanner(line, track, car, options, overtaking)
    # Opponents are predicted over the NMPC's horizon (and past it for the plan check), or
    # as far as Algorithm 1 looks for a side that closes, if that is further.
    check = None if safety is None else PlanCheck(car, dt, safety, line)
    extra = 0 if safety is None else SAFETY_PREDICTION_STEPS
    rc = getattr(planner, "racecraft", None)
    n_predict = max(N + extra, int(np.ceil(planner.overtaking.closing_time / dt)),
                    0 if rc is None else int(np.ceil(rc.side_lookahead / dt)))
    planner.build_all()
    build_s = time.perf_counter() - build_t0
    ego_step = model(car).step_function(dt, options.substeps)  # the planner's model
    wall_t0 = time.perf_counter()  # the race itself, for the real-time factor
    cars = [car] + [spec.car or car for spec in opponents]
    plants = [model(c).step_function(dt, plant_substeps) for c in cars]
    # Cars with the same parameters share one plant, evaluated for all of them in one call
    # (CasADi's map: the same arithmetic per column, a third of the calls' overhead).
    groups: dict[int, list[int]] = {}
    for i, plant in enumerate(plants):
        groups.setdefault(id(plant), []).append(i)
    batched = [(plants[idx[0]].map(len(idx)), idx) for idx in groups.values()]
    drivers = [None] + [DefendingFollower(line, cars[i + 1], track, spec.offset,
                                          spec.speed_fraction) if spec.defend
                        else LineFollower(line, cars[i + 1], spec.offset, spec.speed_fraction)
                        for i, spec in enumerate(opponents)]
    x = [start_state(line, start_s, speed=ego_fraction * float(line.speed_at(start_s)))]
    s_now = [start_s]
    for spec in opponents:
        s_i = start_s + spec.gap
        x.append(start_state(line, s_i, offset=spec.offset,
                             speed=spec.speed_fraction * float(line.speed_at(s_i))))
        s_now.append(s_i)
    n_cars = len(cars)
    steps = int((max_time or laps * 2.5 * line.lap_time + 10.0) / dt)
    states = [[xi.copy()] for xi in x]
    s_log = [[si] for si in s_now]
    inputs: list[list[np.ndarray]] = [[] for _ in cars]
    tows: list[list[float]] = [[] for _ in cars]
    solve_s, success, retried, directions, statuses = [], [], [], [], []
    recoveries = 0  # steps of this race on which the raceline driver steered
    brake_steps = 0  # steps on which the plan check refused the plan (full braking)
    iterations = []
    lap_times: list[list[float]] = [[] for _ in cars]
    lap_t0 = [0.0] * n_cars
    u_prev = [np.zeros(2) for _ in cars]
    overlapping: set[tuple[int, int]] = set()
    collisions = violations = overtakes = passed_by = 0
    edge_guess = None  # the ego car's next centreline arc length (track-limit check)
    half = 0.5 * car.width
    ahead = [s_now[0] > s_now[i] for i in range(n_cars)]
    reach = [np.hypot(c.length, c.width) for c in cars]  # the rectangles' diagonals
    bar = tqdm(total=round(laps * line.length), desc="race", unit="m", disable=not progress,
               leave=False)
    bar_at = 0
    predicted: list[list[np.ndarray]] = [[] for _ in cars[1:]]  # forecasts, N steps on
    violating = edge_slack_steps = corner_violations = 0
    u_pending = None  # with delay: the control planned for the coming step
    lag = int(delay)  # the plan starts this many steps from now
    tol = (racecraft or RacecraftOptions()).feasibility_tol
    corner_guess = None
    events: dict[str, list[float]] = {"collision_s": [], "corner_limit_s": []}  # ego's s [m]
    for k in range(steps):
        # The ego car: what it sees, the tow it will feel, Algorithm 1.
        now = np.array(x)
        lateral = np.asarray(line.lateral_error(now[:, 0], now[:, 1], np.array(s_now))).tolist()
        speeds = np.hypot(now[:, 3], now[:, 4]).tolist()
        if prediction == "driver" and n_cars > 1:
            forecasts = driver_forecast(
                line, drivers[1:], plants[1:], cars[1:], now[1:], np.array(s_now[1:]),
                np.array([u[0] for u in u_prev[1:]]), n_predict + lag, dt,
                (car_ahead, car_alongside),
                _ego_path(line, planner, x[0], s_now[0]))
        else:
            forecasts = [predict_along(line, s_now[i], lateral[i], speeds[i],
                                       n_predict + lag, dt) for i in range(1, n_cars)]
        for i in range(1, n_cars):
            predicted[i - 1].append(np.asarray(forecasts[i - 1][N, :3]))
        # The pose seen is the car's own; with delay, its forecast one step on.
        seen = [Opponent(*(x[i][:3] if lag == 0 else f[lag, :3]),
                         speeds[i] if lag == 0 else float(f[lag, 3]), cars[i].length,
                         cars[i].width, f[lag:], s=s_now[i] + lag * speeds[i] * dt)
                for i, f in enumerate(forecasts, start=1)]
        x_plan, s_plan, u_plan = x[0], float(np.mod(s_now[0], line.length)), u_prev[0]
        if delay:
            # Plan from where the car will be when this plan's first control starts.
            u_pending = u_prev[0] if u_pending is None else u_pending
            x_plan = np.asarray(ego_step(x[0], u_pending, 1.0)).ravel()
            s_plan = float(np.mod(s_now[0] + speeds[0] * dt, line.length))
            u_plan = u_pending
        alpha_plan = None
        X = planner.main.planned_states(x_plan) if drafting and seen else None
        if X is not None:
            fc = np.stack([o.forecast(N, dt)[:N] for o in seen], axis=1)
            alpha_plan = tow_factors(X[:N], fc, car.length, drafting_params)
        t0 = time.perf_counter()
        verify = None
        if check is not None and seen:
            verify = partial(check.verified, opponents=seen, extra_steps=extra)
        decision = planner.step(x_plan, s_plan, u_plan, seen, alpha_cd=alpha_plan,
                                verify=verify)
        solve_s.append(time.perf_counter() - t0)
        plan = decision.plan
        success.append(plan.success)
        retried.append(plan.retried)
        recoveries += plan.recovery
        iterations.append(plan.iterations)
        directions.append(decision.direction)
        statuses.append(plan.status)
        # A plan solved with racecraft rows that breaks them or the track (none applies
        # one by construction: the guard steers instead), counted to show it.
        violating += bool(plan.success and plan.mode is not None
                          and max(plan.violation, plan.edge_slack) > tol)
        edge_slack_steps += bool(plan.success and _edge_slack(planner.main, plan) > 0.01)
        u_ego = plan.u if plan.success or k > 0 else np.zeros(2)
        if check is not None and not decision.verified:
            u_ego, braked = check.fallback(x[0], u_ego, seen)
            brake_steps += braked
        if delay:
            u_ego, u_pending = u_pending, u_ego
        u = [u_ego]
        for i in range(1, n_cars):
            u.append(drivers[i].control(x[i], float(np.mod(s_now[i], line.length)),
                                        float(u_prev[i][0]), dt,
                                        ahead=car_ahead(i, s_now, lateral, speeds, cars),
                                        alongside=car_alongside(i, s_now, lateral, cars)))
        # Physics: everyone moves, with the tow of the car ahead.
        a_cd = np.ones(n_cars)
        if drafting and n_cars > 1:
            others = np.stack([np.delete(now, i, axis=0) for i in range(n_cars)])
            a_cd = tow_factors(now, others, [c.length for c in cars], drafting_params)
        moved = np.empty_like(now)
        for plant, idx in batched:
            moved[idx] = np.asarray(plant(now[idx].T, np.array([u[i] for i in idx]).T,
                                          a_cd[idx][None, :])).T
        x_next = list(moved)
        for i in range(n_cars):
            tows[i].append(float(a_cd[i]))
            inputs[i].append(u[i])
        s_now = np.asarray(line.project(moved[:, 0], moved[:, 1], iterations=4,
                                        s_guess=np.array(s_now) + now[:, 3] * dt)).tolist()
        for i in range(n_cars):
            states[i].append(x_next[i])
            s_log[i].append(s_now[i])
        x, u_prev = x_next, u
        # Bookkeeping: track limits (ego), collisions, order changes, laps.
        over, edge_guess = _over_the_edge(track, x[0], half, dt, edge_guess)
        violations += over
        over, corner_guess = corners_over_edge(track, x[0], car, dt, corner_guess)
        corner_violations += over
        if over:
            events["corner_limit_s"].append(s_now[0])
        corners = [car_corners(x[i], cars[i].length, cars[i].width) for i in range(n_cars)]
        for i in range(n_cars):
            for j in range(i + 1, n_cars):
                far = np.hypot(*(moved[i, :2] - moved[j, :2])) > 0.5 * (reach[i] + reach[j])
                hit = not far and rectangles_overlap(corners[i], corners[j])
                if hit and (i, j) not in overlapping:
                    collisions += 1
                    events["collision_s"].append(s_now[0])
                    overlapping.add((i, j))
                elif not hit:
                    overlapping.discard((i, j))
        for i in range(1, n_cars):
            now_ahead = s_now[0] > s_now[i]
            if now_ahead and not ahead[i]:
                overtakes += 1
            elif ahead[i] and not now_ahead:
                passed_by += 1
            ahead[i] = now_ahead
        t_now = (k + 1) * dt
        for i in range(n_cars):
            lap_t0[i] = _count_laps(lap_times[i], lap_t0[i], s_log[i], t_now, dt,
                                    line.length)
        travelled = min(round(s_now[0] - start_s), bar.total)
        if travelled > bar_at:
            bar.update(travelled - bar_at)
            bar_at = travelled
            bar.set_postfix(laps=len(lap_times[0]), overtakes=overtakes, refresh=False)
        if len(lap_times[0]) >= laps or not np.all(np.isfinite(x[0])):
            break
        if stop is not None and stop(s_now):
            break
    bar.close()
    planner.close()
    return RaceLog(t=np.arange(len(states[0])) * dt, states=np.array(states),
                   s=np.array(s_log), inputs=np.array(inputs), alpha_cd=np.array(tows),
                   solve_s=np.array(solve_s), success=np.array(success, dtype=bool),
                   retried=np.array(retried, dtype=bool),
                   iterations=np.array(iterations, dtype=int), directions=directions,
                   statuses=statuses, lap_times=lap_times, collisions=collisions,
                   track_limit_violations=violations, overtakes=overtakes,
                   passed_by=passed_by, wall_s=time.perf_counter() - wall_t0,
                   extra={"side_switches": planner.switches, "planner_build_s": build_s,
                          "line_length": line.length, "recoveries": recoveries,
                          "brake_steps": brake_steps,
                          "corner_track_limit_violations": corner_violations,
                          "violating_plans": violating, "edge_slack_steps": edge_slack_steps,
                          "dropped_candidates": int(getattr(planner, "dropped", 0)),
                          "guarded_steps": int(getattr(planner, "guarded", 0)),
                          "edge_relaxed_steps": int(getattr(planner, "edge_relaxed", 0)),
                          "short_follow_steps": int(getattr(planner, "short_follows", 0)),
                          **events,
                          "forecast_error": _forecast_errors(predicted, states[1:], N)})


def _ego_path(line: Raceline, planner: OvertakingPlanner, state: np.ndarray, s: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The ego car's last plan as the opponents' drivers see it: (s [m], lateral [m],
    speed [m/s]) per stage; None before the first plan."""
    X = planner.main.planned_states(state)
    if X is None:
        return None
    along = np.r_[0.0, np.cumsum(np.hypot(np.diff(X[:, 0]), np.diff(X[:, 1])))]
    s_plan = np.asarray(line.project(X[:, 0], X[:, 1], iterations=3, s_guess=s + along))
    s_plan = s_plan + np.round((s + along - s_plan) / line.length) * line.length
    return (s_plan, np.asarray(line.lateral_error(X[:, 0], X[:, 1], s_plan)),
            np.hypot(X[:, 3], X[:, 4]))


def _edge_slack(planner: Planner, plan: Any) -> float:
    """The largest track-limit slack of an applied plan [m] (0: inside its limits)."""
    z = planner.warm_start()[0]
    if z is None:
        return 0.0
    N = planner.options.horizon
    start = planner._n_x + planner._n_u
    return float(np.max(z[start:start + N + 1]))


def _forecast_errors(predicted: list[list[np.ndarray]], states: list[list[np.ndarray]],
                     lead: int) -> dict[str, float]:
    """The worst of every opponent's :func:`racing_lib.forecast.forecast_error`."""
    errors = [forecast_error(np.array(p), np.array(st), lead)
              for p, st in zip(predicted, states, strict=True) if len(p)]
    if not errors:
        return {}
    return {key: round(max(e[key] for e in errors), 3) for key in errors[0]}


def seeded_opponents(count: int, seed: int = 0, first_gap: float = 40.0,
                     spacing: float = 45.0) -> list[OpponentSpec]:
    """``count`` opponents spread out ahead, each slower than the raceline: reproducible
    from ``seed``. Gaps grow by about ``spacing`` [m]; speed fractions are drawn from
    0.80 to 0.92 and offsets from -1.5 to 1.5 m."""
    if count < 0:
        raise ValueError(f"the number of opponents must be >= 0, got {count}")
    rng = np.random.default_rng(seed)
    specs = []
    for i in range(count):
        gap = first_gap + i * spacing + float(rng.uniform(-5.0, 5.0))
        specs.append(OpponentSpec(gap=gap, speed_fraction=float(rng.uniform(0.80, 0.92)),
                                  offset=float(rng.uniform(-1.5, 1.5))))
    return specs


@dataclass(frozen=True)
class OvertakeScenario:
    """One seeded passing manoeuvre: an opponent ahead of the ego car at the start."""

    start_s: float  # where the ego car starts on the raceline [m]
    gap: float  # the opponent's head start along the raceline [m]
    speed_fraction: float  # the opponent's speed as a fraction of the raceline's [-]
    offset: float  # the opponent's line, left of the raceline [m]
    defend: bool = False  # it covers the inside before braking zones


def overtake_scenarios(count: int, line: Raceline, seed: int = 0) -> list[OvertakeScenario]:
    """``count`` reproducible scenarios: start anywhere on the lap, gaps 20 to 60 m,
    opponents at 75 to 90 % of the raceline's speed, on lines -2 to 2 m from it."""
    rng = np.random.default_rng(seed)
    return [OvertakeScenario(start_s=float(rng.uniform(0.0, line.length)),
                             gap=float(rng.uniform(20.0, 60.0)),
                             speed_fraction=float(rng.uniform(0.75, 0.90)),
                             offset=float(rng.uniform(-2.0, 2.0)))
            for _ in range(count)]


RACING_SPEED_FRACTION = 0.97
"""The racing opponent's speed as a fraction of the raceline's: the ego planner's speed
ceiling (``NMPCOptions.speed_margin``), so the two cars are equally fast."""


def racing_scenario(line: Raceline, seed: int = 0) -> OvertakeScenario:
    """A reproducible scenario against an opponent that races: as fast as the ego car
    (:data:`RACING_SPEED_FRACTION`) and covering the inside before braking zones, on the
    raceline, 20 to 60 m ahead, anywhere on the lap."""
    rng = np.random.default_rng([seed, 1])
    return OvertakeScenario(start_s=float(rng.uniform(0.0, line.length)),
                            gap=float(rng.uniform(20.0, 60.0)),
                            speed_fraction=RACING_SPEED_FRACTION, offset=0.0, defend=True)


def slipstream_scenario(line: Raceline, seed: int = 0) -> OvertakeScenario:
    """A reproducible scenario against an equal car: the same car on the raceline at the
    raceline's full speed, 20 to 60 m ahead of the ego car, anywhere on the lap (the tow
    is the only way past, as between equal cars on an oval)."""
    rng = np.random.default_rng([seed, 2])
    return OvertakeScenario(start_s=float(rng.uniform(0.0, line.length)),
                            gap=float(rng.uniform(20.0, 60.0)), speed_fraction=1.0,
                            offset=0.0)


def run_overtake(line: Raceline, track: Track, car: VehicleParams,
                 scenario: OvertakeScenario, options: NMPCOptions | None = None,
                 overtaking: OvertakingOptions | None = None, max_time: float = 20.0,
                 clear: float = 10.0, safety: SafetyOptions | None = None,
                 racecraft: RacecraftOptions | None = None, prediction: str = "line",
                 delay: bool = False, planner: OvertakingPlanner | None = None,
                 drafting: bool = True) -> dict[str, Any]:
    """Race one scenario until the ego car is ``clear`` metres ahead (the pass is done)
    or ``max_time`` [s] is up; the manoeuvre's record (with ``safety``, the plan check of
    :func:`race`, also its ``brake_steps``). ``racecraft``, ``prediction``, ``delay``,
    ``planner``, ``drafting``: as for :func:`race`."""
    log = race(line, track, car, [OpponentSpec(scenario.gap, scenario.speed_fraction,
                                               scenario.offset, defend=scenario.defend)],
               laps=100, options=options or NMPCOptions(max_opponents=1),
               overtaking=overtaking, start_s=scenario.start_s, max_time=max_time,
               stop=lambda s: s[0] - s[1] > clear, safety=safety, racecraft=racecraft,
               prediction=prediction, delay=delay, planner=planner, drafting=drafting)
    ahead = log.s[0] - log.s[1]
    done = bool(ahead[-1] > clear)
    summary = log.summary()
    return {"scenario": scenario, "passed": done,
            "time_to_pass_s": float(log.t[-1]) if done else None,
            "collisions": summary["collisions"],
            "track_limit_violations": summary["track_limit_violations"],
            "solver_failures": summary["solver_failures"],
            "side_switches": summary["side_switches"],
            "corner_track_limit_violations": summary["corner_track_limit_violations"],
            "violating_plans": summary["violating_plans"],
            "guarded_steps": summary["guarded_steps"],
            "edge_relaxed_steps": summary["edge_relaxed_steps"],
            "short_follow_steps": summary["short_follow_steps"],
            "forecast_error": summary["forecast_error"],
            "closest_m": float(np.min(np.hypot(*(log.states[0, :, :2] - log.states[1, :, :2]).T))),
            "log": log} | ({} if safety is None
                           else {"brake_steps": int(log.extra["brake_steps"])})
