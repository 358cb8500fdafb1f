"""The overtaking strategy of paper Sec. IV-B.1 and its Algorithm 1.

Passing a car is a choice between two local minima of the NMPC (left or right of it);
IPOPT finds the one its initial trajectory lies in. Every control step:

1. The previous plan's N - 1 steps are checked against the detected opponents (inside
   the sensor range), each predicted at constant speed: does the ego car come within
   T_d of one of them?
2. If so, the closest one is the target. If it is the same target as in the previous
   step, its stored direction is reused; otherwise the memory is reset.
3. With no stored direction, two initial trajectories are built by pure pursuit towards
   X_t - d and X_t + d (d perpendicular to the target, its length from the two cars'
   widths), both are optimised (by two planners, each keeping its own solver; in two
   worker processes with ``parallel=True``), and the cheaper one wins; its direction is
   stored. With a stored direction only that side is optimised, warm-started from the
   previous plan, which already lies on that side.
4. With no opponent near, the "straight" initial trajectory: the previous plan shifted.

The first input of the result is applied.

Where we had to interpret. A candidate's label is the side of its initial trajectory,
but IPOPT may carry it over to the other side: from 20 m behind, with a one-second
horizon, both candidates often end in the same local minimum. The direction that is
stored (and reported) is therefore the side the optimised plan actually passes on
(:func:`passing_side`), and ``Decision.distinct`` says whether the two candidates ended
on different sides, i.e. whether there was a choice at all. With a stored direction the
warm-started plan is kept only while it stays on that side, or brakes behind the target
all through the horizon (:func:`keeps_side`: such a plan has not taken a side, and its
closest stage, right behind the target at the end of the horizon, may lie on either);
if it drifts to the other side, the stored side's pursuit trajectory is optimised
instead (the paper sets up the initial trajectory from the stored direction at every
step). Before the braking case, a plan braking behind the target read as a drift, the
decision was taken afresh, and the car changed sides behind the target: in chapter 6's
scenario 19 it then took the inside of a hairpin and was squeezed against the apex. A
plan that stays behind while it accelerates still counts as a drift: far behind, every
plan stays behind, and holding the side there kept the bench lap's car behind its
target for 8 s, on the side it could not pass on (lap 73.49 s instead of 71.70 s).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from racing_lib.costs import to_frame
from racing_lib.nmpc import NMPCOptions, Opponent, Plan, Planner
from racing_lib.params import VehicleParams
from racing_lib.raceline import Raceline
from racing_lib.track import Track
from racing_lib.tracking import TrackingGains, pure_pursuit, rate_limited, speed_command
from racing_lib.vehicle import N_CONTROLS, N_STATES, model

SIDES = ("left", "right")


@dataclass(frozen=True)
class OvertakingOptions:
    """Settings of Algorithm 1 (paper Sec. IV-B.1; "ours" marks an addition).

    Attributes:
        vicinity: T_d, the distance between a planned ego position and an opponent's
            predicted one that starts the strategy [m] (default 15).
        sensor_range: opponents further than this are not detected [m] (default 70: the
            tow reaches 65 m behind a car, and each opponent in view costs the NLP).
        side_factor: |d| as a multiple of half the sum of the two cars' widths [-]
            (default 2: the gap between the cars is one car width).
        memory: reuse the stored direction for the same target (default True, Algorithm
            1); False optimises both sides at every step.
        parallel: optimise the two candidates in two worker processes (default False).
        closing_time: how far ahead the target's path is searched for a side that closes
            [s] (default 0: off; ours, :func:`closed_sides`).
        closing_margin: room beyond the ego car's width that a side must keep [m]
            (default 1).
        commit_time: a car clear beside the target that would reach its tail within this
            time [s] keeps that side (default 0: off; ours, :func:`committed_side`).

    Example:
        >>> OvertakingOptions(memory=False).vicinity
        15.0
    """

    vicinity: float = 15.0
    sensor_range: float = 70.0
    side_factor: float = 2.0
    memory: bool = True
    parallel: bool = False
    closing_time: float = 0.0
    closing_margin: float = 1.0
    commit_time: float = 0.0

    def __post_init__(self) -> None:
        if self.vicinity <= 0 or self.sensor_range <= 0 or self.side_factor <= 0:
            raise ValueError("OvertakingOptions: vicinity, sensor_range and side_factor "
                             "must be positive")
        if self.closing_time < 0 or self.closing_margin < 0 or self.commit_time < 0:
            raise ValueError("OvertakingOptions: closing_time, closing_margin and "
                             "commit_time must be >= 0")



@dataclass
class Decision:
    """What Algorithm 1 did at one step."""

    plan: Plan
    target: int | None  # index of the target opponent in the list passed, or None
    direction: str  # "straight", "left", "right" or "follow" (both sides closed)
    candidates: dict[str, Plan]  # the plans optimised this step, by initial side
    reused: bool  # the direction came from the memory
    distinct: bool = False  # the two candidates ended on different sides of the target
    verified: bool = True  # the plan passed the caller's check (or there was none)


def detected(state: np.ndarray, opponents: list[Opponent], sensor_range: float) -> list[int]:
    """Indices of the opponents within the sensor range of the ego car."""
    return [i for i, o in enumerate(opponents)
            if np.hypot(o.x - state[0], o.y - state[1]) <= sensor_range]


def closest_in_vicinity(plan_xy: np.ndarray, opponents: list[Opponent], dt: float,
                        vicinity: float) -> int | None:
    """The opponent that a planned path (rows x, y from now on) comes closest to, if that
    is within ``vicinity``; each opponent is predicted at constant speed."""
    best, best_distance = None, vicinity
    n = len(plan_xy) - 1
    for i, o in enumerate(opponents):
        forecast = o.forecast(n, dt)
        gap = float(np.min(np.hypot(plan_xy[:, 0] - forecast[:, 0],
                                    plan_xy[:, 1] - forecast[:, 1])))
        if gap < best_distance:
            best, best_distance = i, gap
    return best


def passing_side(states: np.ndarray, target: Opponent, dt: float) -> str:
    """The side of ``target`` a plan passes on: "left" or "right" of the target's
    predicted pose at the stage where the plan (rows x, y, ... per stage) comes closest."""
    forecast = target.forecast(len(states) - 1, dt)
    k = int(np.argmin(np.hypot(states[:, 0] - forecast[:, 0], states[:, 1] - forecast[:, 1])))
    phi = forecast[k, 2]
    dy = -np.sin(phi) * (states[k, 0] - forecast[k, 0]) + np.cos(phi) * (states[k, 1]
                                                                       - forecast[k, 1])
    return "left" if dy >= 0.0 else "right"


def stays_behind(states: np.ndarray, target: Opponent, dt: float, ego_length: float) -> bool:
    """Whether a plan (rows x, y, ... per stage) keeps the ego car's nose behind the
    target's predicted tail at every stage (centres more than the two half lengths apart
    along the target's heading): such a plan has not taken a side yet."""
    forecast = target.forecast(len(states) - 1, dt)
    phi = forecast[:, 2]
    dx = (np.cos(phi) * (states[:, 0] - forecast[:, 0])
          + np.sin(phi) * (states[:, 1] - forecast[:, 1]))
    return bool(np.all(dx < -0.5 * (target.length + ego_length)))


def keeps_side(states: np.ndarray, target: Opponent, side: str, dt: float,
               ego_length: float) -> bool:
    """Whether a plan (rows x, y, phi, v_x, v_y, r per stage) keeps to the stored ``side``
    of ``target``: it passes on that side (:func:`passing_side`), or it brakes behind the
    target all through the horizon (it ends slower than it starts and
    :func:`stays_behind`), which takes no side."""
    if passing_side(states, target, dt) == side:
        return True
    speeds = np.hypot(states[:, 3], states[:, 4])
    return bool(speeds[-1] < speeds[0]) and stays_behind(states, target, dt, ego_length)


def closed_sides(target: Opponent, track: Track, ego_width: float, horizon_s: float,
                 dt: float, margin: float) -> set[str]:
    """The sides of ``target`` that close within ``horizon_s`` [s] (ours, not the paper's).

    Algorithm 1 picks a side from about 20 m behind and looks no further than the
    NMPC's one-second horizon; a target that turns in towards an apex then squeezes a
    car beside it against the edge, and it does not yield. A side is closed when, at
    any point of the target's predicted path (its ``prediction``, which the race
    simulator makes long enough, else its constant-speed forecast), the room between the
    target's flank and that edge is less than ``ego_width`` plus ``margin`` [m].
    """
    if horizon_s <= 0:
        return set()
    n = max(int(np.ceil(horizon_s / dt)), 1)
    forecast = target.forecast(n, dt)
    left, right = track.room(forecast[:, 0], forecast[:, 1], keep=0.5 * target.width)
    need = ego_width + margin
    return {side for side, room in (("left", left), ("right", right))
            if float(np.min(room)) < need}


def committed_side(state: np.ndarray, target: Opponent, ego_length: float,
                   ego_width: float, commit_time: float) -> str | None:
    """The side of ``target`` the ego car can no longer leave (ours, not the paper's), or
    None.

    A car that is already clear of the target sideways, and that would reach the
    target's tail within ``commit_time`` [s] at its closing speed, cannot cross over to
    the other side: that path runs through the target's rear. (Chapter 6's collisions on
    the road course came from such late crossings in braking zones.) A car behind the
    target in its lane, or far enough back, is free to choose.
    """
    if commit_time <= 0:
        return None
    dx, dy = to_frame(state[0], state[1], target.x, target.y, target.phi)
    if abs(dy) < 0.5 * (target.width + ego_width):
        return None  # in the target's lane: no side taken yet
    # the ego car's body velocity (v_x, v_y) along the target's heading, less its speed
    relative_heading = state[2] - target.phi
    v_along = state[3] * np.cos(relative_heading) - state[4] * np.sin(relative_heading)
    closing = max(v_along - target.speed, 0.0)
    tail_gap = -dx - 0.5 * (target.length + ego_length)  # < 0: overlapping lengthwise
    if tail_gap > closing * commit_time:
        return None
    return "left" if dy >= 0.0 else "right"


def pursuit_trajectory(state: np.ndarray, u_prev: np.ndarray, target: Opponent, side: str,
                       offset: float, line: Raceline, car: VehicleParams,
                       options: NMPCOptions, s0: float,
                       gains: TrackingGains | None = None) -> np.ndarray:
    """An initial trajectory (the planner's ``z`` layout) towards one side of ``target``.

    Pure pursuit aims at X_t + d (left) or X_t - d (right), d = ``offset`` times the
    target's left normal, with the target predicted at constant speed; the aim point is
    kept at least one look-ahead distance ahead of the car along the target's heading.
    The speed controller holds the raceline's speed (times the planner's margin).
    """
    gains = gains or TrackingGains()
    N, dt = options.horizon, options.dt
    sign = 1.0 if side == "left" else -1.0
    forecast = target.forecast(N, dt)
    normal = np.array([-np.sin(target.phi), np.cos(target.phi)])
    heading = np.array([np.cos(target.phi), np.sin(target.phi)])
    step = model(car).step_function(dt, options.substeps)
    X = np.empty((N + 1, N_STATES))
    U = np.empty((N, N_CONTROLS))
    X[0] = state
    delta = float(u_prev[0])
    s = s0
    for k in range(N):
        x = X[k]
        speed = float(np.hypot(x[3], x[4]))
        lookahead = max(gains.min_lookahead, gains.lookahead_time * speed)
        aim = forecast[min(k + 1, N), :2] + sign * offset * normal
        ahead = float(np.dot(aim - x[:2], heading))
        if ahead < lookahead:
            aim = aim + (lookahead - ahead) * heading
        delta = rate_limited(pure_pursuit(x, aim[0], aim[1], car), delta, car, dt)
        v_target = options.speed_margin * float(line.speed_at(s))
        U[k] = delta, speed_command(speed, v_target, gains)
        X[k + 1] = np.asarray(step(x, U[k], 1.0)).ravel()
        s += speed * dt
    return np.r_[X.ravel(), U.ravel(), np.zeros(2 * (N + 1))]


# ---- worker processes for the parallel candidates ----------------------------------------
_WORKER: dict[str, Planner] = {}


def _worker_init(line: Raceline, track: Track, car: VehicleParams,
                 options: NMPCOptions) -> None:
    _WORKER["planner"] = Planner(line, track, car, options)


def _worker_solve(args: tuple[Any, ...]) -> tuple[Plan, np.ndarray | None, Any]:
    planner = _WORKER["planner"]
    planner.reset()
    plan = planner.solve(*args)
    return (plan, *planner.warm_start())


class OvertakingPlanner:
    """Algorithm 1 around the NMPC: :meth:`step` once per control step.

    Args:
        line, track, car: as for :class:`~racing_lib.nmpc.Planner`.
        options: the NMPC's settings (all planners share them).
        overtaking: Algorithm 1's settings.
        share: a planner built for the same raceline, car and settings whose NLPs (and
            compiled code) this one reuses instead of building its own (default None:
            build them); the state (warm starts, memory, counters) stays this one's own.
    """

    def __init__(self, line: Raceline, track: Track, car: VehicleParams,
                 options: NMPCOptions | None = None,
                 overtaking: OvertakingOptions | None = None,
                 share: OvertakingPlanner | None = None):
        self.line, self.track, self.car = line, track, car
        self.options = options or NMPCOptions()
        self.overtaking = overtaking or OvertakingOptions()
        self._share = share
        self.main = Planner(line, track, car, self.options,
                            share=None if share is None else share.main)
        self._candidates: dict[str, Planner] = {}
        self._pool: ProcessPoolExecutor | None = None
        self.memory: dict[int, str] = {}  # target id -> stored direction
        self._last_target: int | None = None
        self.switches = 0  # changes of the chosen side while the target stays the same
        self._last_direction: str | None = None

    @property
    def failures(self) -> int:
        """Failed solves of the plans that were applied."""
        return self.main.failures

    def build_all(self) -> float:
        """Build every NLP the planner may use now, not at first use; the seconds it took."""
        return self.main.build_all()

    def close(self) -> None:
        """Stop the worker processes, if any."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def in_view(self, state: np.ndarray, opponents: list[Opponent]) -> list[int]:
        """Indices of the opponents the NMPC holds: those within the sensor range,
        nearest first, at most ``max_opponents`` of them."""
        seen = detected(state, opponents, self.overtaking.sensor_range)
        seen.sort(key=lambda i: np.hypot(opponents[i].x - state[0], opponents[i].y - state[1]))
        return seen[:self.options.max_opponents]

    def _candidate_planner(self, side: str) -> Planner:
        if side not in self._candidates:
            self._candidates[side] = Planner(self.line, self.track, self.car, self.options,
                                             share=self.main)
        return self._candidates[side]

    def _solve_sides(self, sides: tuple[str, ...], args: dict[str, tuple[Any, ...]]
                     ) -> dict[str, tuple[Plan, np.ndarray | None, Any]]:
        if self.overtaking.parallel and len(sides) > 1:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(
                    2, initializer=_worker_init,
                    initargs=(self.line, self.track, self.car, self.options))
            futures: dict[str, Future] = {side: self._pool.submit(_worker_solve, args[side])
                                          for side in sides}
            return {side: f.result() for side, f in futures.items()}
        results = {}
        for side in sides:
            planner = self._candidate_planner(side)
            planner.reset()
            plan = planner.solve(*args[side])
            results[side] = (plan, *planner.warm_start())
        return results

    def step(self, state: Any, s0: float, u_prev: Any, opponents: list[Opponent],
             ids: list[int] | None = None, alpha_cd: Any = None,
             verify: Callable[[np.ndarray], bool] | None = None) -> Decision:
        """One control step of Algorithm 1.

        Args:
            state, s0, u_prev, alpha_cd: as for :meth:`Planner.solve`.
            opponents: every opponent (the sensor range is applied here).
            ids: a stable identity per opponent (default: its index), for the memory.
            verify: a check of a plan's (N + 1, 6) states (ours, e.g.
                :meth:`racing_lib.safety.PlanCheck.verified`). A plan that fails it is
                not kept: both sides of the target (or of the nearest opponent in view)
                are optimised afresh and the cheaper one that passes wins, as Algorithm 1
                keeps the cheaper candidate; if neither passes, the decision is marked
                ``verified=False`` for the caller's fallback.
        """
        decision = self._decide(state, s0, u_prev, opponents, ids, alpha_cd)
        if verify is None or verify(decision.plan.states):
            return decision
        return self._verified_candidate(decision, state, s0, u_prev, opponents, ids,
                                        alpha_cd, verify)

    def _verified_candidate(self, decision: Decision, state: Any, s0: float, u_prev: Any,
                            opponents: list[Opponent], ids: list[int] | None,
                            alpha_cd: Any, verify: Callable[[np.ndarray], bool]) -> Decision:
        state = np.asarray(state, dtype=float).ravel()
        u_prev = np.asarray(u_prev, dtype=float).ravel()
        seen = self.in_view(state, opponents)
        target = decision.target if decision.target is not None else (seen[0] if seen
                                                                      else None)
        if target is None:
            decision.verified = False
            return decision
        in_view = [opponents[i] for i in seen]
        o = opponents[target]
        args = {side: (state, s0, u_prev, in_view, alpha_cd,
                       self._pursuit(state, u_prev, o, side, s0)) for side in SIDES}
        results = self._solve_sides(SIDES, args)
        plans = {side: r[0] for side, r in results.items()}
        good = [side for side in SIDES if plans[side].success and verify(plans[side].states)]
        if not good:
            decision.verified = False
            return decision
        ended = {side: passing_side(plans[side].states, o, self.options.dt) for side in good}
        best = min(good, key=lambda side: plans[side].cost)
        _, z, lam = results[best]
        self.main.adopt(z, lam)
        target_id = target if ids is None else ids[target]
        self.memory = {target_id: ended[best]}
        self._last_target = target_id
        self._record(ended[best])
        return Decision(plans[best], target, ended[best], plans, False,
                        distinct=len(set(ended.values())) == 2)

    def _pursuit(self, state: np.ndarray, u_prev: np.ndarray, target: Opponent, side: str,
                 s0: float) -> np.ndarray:
        """Algorithm 1's initial trajectory towards one side of ``target``, |d| from the
        two cars' widths (``OvertakingOptions.side_factor``)."""
        offset = self.overtaking.side_factor * 0.5 * (target.width + self.car.width)
        return pursuit_trajectory(state, u_prev, target, side, offset, self.line, self.car,
                                  self.options, s0)

    def _decide(self, state: Any, s0: float, u_prev: Any, opponents: list[Opponent],
                ids: list[int] | None = None, alpha_cd: Any = None) -> Decision:
        state = np.asarray(state, dtype=float).ravel()
        u_prev = np.asarray(u_prev, dtype=float).ravel()
        ids = list(range(len(opponents))) if ids is None else list(ids)
        opt, ot = self.options, self.overtaking
        seen = self.in_view(state, opponents)
        in_view = [opponents[i] for i in seen]
        target = near = None
        if in_view:
            # The previous plan's N - 1 steps; before the first plan, the straight guess.
            planned = self.main.planned_states(state)
            if planned is None:
                planned = self.main.states_of(self.main.initial_guess(state, s0, u_prev))
            xy = planned[:opt.horizon, :2]
            near = closest_in_vicinity(xy, in_view, opt.dt, ot.vicinity)
            target = None if near is None else seen[near]
        if target is None:
            self.memory.clear()
            self._last_target = None
            plan = self.main.solve(state, s0, u_prev, in_view, alpha_cd)
            return Decision(plan, None, "straight", {}, False)

        target_id = ids[target]
        stored = None
        if target_id == self._last_target and ot.memory:
            stored = self.memory.get(target_id)
        else:
            self.memory.clear()
            if target_id != self._last_target:
                self._last_direction = None  # a new target: its first choice is no switch
        self._last_target = target_id
        o = opponents[target]
        at = near  # the target's index among the opponents in view
        closed = closed_sides(o, self.track, self.car.width, ot.closing_time, opt.dt,
                              ot.closing_margin)
        locked = committed_side(state, o, self.car.length, self.car.width, ot.commit_time)
        if locked is not None:
            # Its own side stays open even when it narrows: the edge rows of the NMPC
            # keep the car on the road, braking beside the target if need be.
            closed = {side for side in SIDES if side != locked}
        open_sides = tuple(side for side in SIDES if side not in closed)
        if stored in closed:
            stored = None
            self.memory.pop(target_id, None)
        if not open_sides:
            return self._follow(state, s0, u_prev, in_view, alpha_cd, target)

        def guess(side: str) -> np.ndarray:
            return self._pursuit(state, u_prev, o, side, s0)

        if stored is not None:
            plan = self.main.solve(state, s0, u_prev, in_view, alpha_cd)
            if plan.success and keeps_side(plan.states, in_view[at], stored, opt.dt,
                                           self.car.length):
                self._record(stored)
                return Decision(plan, target, stored, {stored: plan}, True)
            # The warm start drifted to the other side (or failed): optimise the stored
            # side's initial trajectory, as the paper does at every step.
            results = self._solve_sides((stored,), {stored: (state, s0, u_prev, in_view,
                                                             alpha_cd, guess(stored))})
            plan, z, lam = results[stored]
            if plan.success and keeps_side(plan.states, in_view[at], stored, opt.dt,
                                           self.car.length):
                self.main.adopt(z, lam)
                self._record(stored)
                return Decision(plan, target, stored, {stored: plan}, True)
            # That side no longer works: decide afresh below.
        args = {side: (state, s0, u_prev, in_view, alpha_cd, guess(side))
                for side in open_sides}
        results = self._solve_sides(open_sides, args)
        plans = {side: r[0] for side, r in results.items()}
        converged = [side for side in open_sides if plans[side].success]
        ended = {side: passing_side(plans[side].states, in_view[at], opt.dt)
                 for side in converged}
        good = [side for side in converged if ended[side] not in closed]
        if not converged:
            # Neither side converged: the main planner's shifted plan is the fallback.
            plan = self.main.solve(state, s0, u_prev, in_view, alpha_cd)
            return Decision(plan, target, "straight", plans, False)
        if not good:
            # Every plan passes on a side that closes: wait behind the target.
            return self._follow(state, s0, u_prev, in_view, alpha_cd, target)
        best = min(good, key=lambda side: plans[side].cost)
        _, z, lam = results[best]
        self.main.adopt(z, lam)
        direction = ended[best]
        self.memory[target_id] = direction
        self._record(direction)
        return Decision(plans[best], target, direction, plans, False,
                        distinct=len(set(ended.values())) == 2)

    def _follow(self, state: np.ndarray, s0: float, u_prev: np.ndarray,
                in_view: list[Opponent], alpha_cd: Any, index: int) -> Decision:
        """Both sides close: no pass is set up; the NMPC plans from its shifted plan, and
        its opponent terms keep it behind the target. (A lower speed ceiling, tried
        here, is one the car cannot get under in a braking zone; see ``race``.)"""
        plan = self.main.solve(state, s0, u_prev, in_view, alpha_cd)
        return Decision(plan, index, "follow", {}, False)

    def _record(self, direction: str) -> None:
        if self._last_direction in SIDES and direction != self._last_direction:
            self.switches += 1
        self._last_direction = direction
