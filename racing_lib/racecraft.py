"""Algorithm 1 with its side as constraints: three candidates, checked, one applied (ours).

The paper's Algorithm 1 (Sec. IV-B.1; :mod:`racing_lib.overtaking`) optimises a plan
towards each side of the target and keeps the cheaper; the side is only the initial
trajectory. Here every candidate carries the rows of :mod:`racing_lib.sides`: pass on
the left, pass on the right, or follow behind, each with the terminal safe set. Every
control step, with a target in the vicinity (T_d, as in Algorithm 1):

1. A side whose room beside the target closes before the pass would be done (at today's
   closing speed, and ``pass_margin`` after; at most ``side_lookahead``) is no candidate
   while the ego car is still behind the target (:func:`racing_lib.overtaking.closed_sides`);
   with ``keep_committed_sides``, only while it can still brake in behind it too.
2. With a stored mode for the same target, that candidate alone is solved, warm-started
   from its own previous plan; if it meets its rows (and stays on the track) it is
   applied. Every ``reconsider`` steps, or when it fails, the decision is taken afresh.
3. Afresh, every open candidate is solved: first the stored one and those that
   converged on the step before, from their own plans (with ``reconsider`` 1, every
   step: the candidates stay warm); then the others from their initial trajectories
   (pure pursuit towards X_t + d or X_t - d, and a follower that keeps the gap), in
   worker processes with ``OvertakingOptions.parallel``. When a warm one already met
   its rows, the others are alternatives: ``alternative_max_iter`` iterations at most,
   without the exact-Hessian retry. A candidate that did not converge, broke its rows or
   left the track by more than ``feasibility_tol`` is dropped (counted in
   :attr:`RacecraftPlanner.dropped`). The cheapest of the rest is applied, and the stored
   mode is kept unless another is cheaper by ``switch_margin`` (the memory of Algorithm
   1, as a hysteresis).
4. If every candidate is dropped but some met their rows and left the track by at most
   ``relaxed_edge``, the one that left it least is applied (clear of the target, a
   little over the edge; counted in :attr:`RacecraftPlanner.edge_relaxed`).
5. Else, with ``short_follow``, the follow candidate that converged short of its rows
   is applied if its plan keeps the car's nose behind the target's tail (counted in
   :attr:`RacecraftPlanner.short_follows`): the L1 penalty brakes it as hard as the
   model allows.
6. Otherwise none is applied. The last applied plan goes on (it
   met its rows and the terminal safe set) for up to ``guard_steps`` steps; then the
   follow driver of :func:`follow_trajectory` steers (it holds the car's offset inside
   the track and keeps the gap to the target, so alongside it drops back). The step
   reads as a failed solve and is counted (:attr:`RacecraftPlanner.guarded`), and the
   next step decides afresh.

With no target near, the main planner plans without rows, as in Algorithm 1.

    planner = RacecraftPlanner(line, track, car, NMPCOptions(max_opponents=1))
    decision = planner.step(state, s, u_prev, opponents)   # plan
    u = decision.plan.u                                     # step the car with it
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from racing_lib import grip, sides
from racing_lib.costs import to_frame
from racing_lib.nmpc import TERMINAL_STAGES, NMPCOptions, Opponent, Plan, Planner, SideTarget
from racing_lib.overtaking import (
    Decision,
    OvertakingOptions,
    OvertakingPlanner,
    closed_sides,
    closest_in_vicinity,
)
from racing_lib.params import VehicleParams
from racing_lib.raceline import Raceline
from racing_lib.sides import MODES, RacecraftOptions
from racing_lib.track import Track
from racing_lib.tracking import LineFollower, TrackingGains, rollout
from racing_lib.vehicle import N_CONTROLS, N_STATES, model


def follow_trajectory(state: np.ndarray, u_prev: np.ndarray, target: Opponent,
                      line: Raceline, car: VehicleParams, options: NMPCOptions,
                      s0: float, track: Track | None = None, keep: float = 0.3
                      ) -> np.ndarray:
    """The follow candidate's initial trajectory (the planner's ``z`` layout): the
    raceline driver of :mod:`racing_lib.tracking` at the car's lateral offset, at the
    planner's speed ceiling, keeping its gap to the target's forecast (a car alongside
    it has a negative gap, so it drops back at its offset). With ``track`` the offset is
    kept ``keep`` metres [m] plus the car's half width inside the edges. It drives and
    brakes only with the grip the turn leaves (``TrackingGains.grip_limited``)."""
    N, dt = options.horizon, options.dt
    forecast = target.forecast(N, dt)
    offset = float(line.lateral_error(state[0], state[1], s0))
    if track is not None:
        point = line.position(s0)
        left, right = track.room(float(point[0]), float(point[1]),
                                 keep=0.5 * car.width + keep)
        offset = float(np.clip(offset, -max(float(right), 0.0), max(float(left), 0.0)))
    driver = LineFollower(line, car, offset=offset,
                          speed_fraction=min(options.speed_margin, 1.2),
                          gains=TrackingGains(grip_limited=True))
    half = 0.5 * (target.length + car.length)

    def ahead(k: int, x: np.ndarray) -> tuple[float, float]:
        dx, _ = to_frame(x[0], x[1], *forecast[k, :3])
        return -dx - half, float(forecast[k, 3])

    X, U = rollout(driver, model(car).step_function(dt, options.substeps), state, s0,
                   float(u_prev[0]), N, dt, ahead)
    return np.r_[X.ravel(), U.ravel(), np.zeros(2 * (N + 1))]


@dataclass
class _Outcome:
    plan: Plan
    z: np.ndarray | None
    lam: Any


_WORKER: dict[str, Planner] = {}


def _alternatives_solver(planner: Planner, racecraft: RacecraftOptions) -> None:
    """Build the cold-start solver of the alternatives (``alternative_max_iter``)."""
    if racecraft.alternative_max_iter > 0:
        for m in range(1, planner.options.max_opponents + 1):
            planner._problem(m).solver(False, max_iter=racecraft.alternative_max_iter)


def _worker_init(line: Raceline, track: Track, car: VehicleParams, options: NMPCOptions,
                 racecraft: RacecraftOptions) -> None:
    options = replace(options, max_iter=racecraft.candidate_max_iter)
    planner = Planner(line, track, car, options, racecraft=racecraft)
    planner.build_all()  # every solver now, not in a control step
    _alternatives_solver(planner, racecraft)
    _WORKER["planner"] = planner


def _worker_solve(args: tuple[Any, ...], max_iter: int | None = None
                  ) -> tuple[Plan, np.ndarray | None, Any]:
    planner = _WORKER["planner"]
    planner.reset()
    plan = planner.solve(*args, max_iter=max_iter)
    return (plan, *planner.warm_start())


class RacecraftPlanner(OvertakingPlanner):
    """Algorithm 1 with the racecraft rows: :meth:`step` once per control step.

    Args:
        line, track, car, options, overtaking: as for
            :class:`~racing_lib.overtaking.OvertakingPlanner` (``closing_time`` and
            ``commit_time`` are not used: the rows keep the side).
        racecraft: the rows' settings (default :class:`racing_lib.sides.RacecraftOptions`).
        share: as for :class:`~racing_lib.overtaking.OvertakingPlanner`; a racecraft
            planner's candidates' NLPs are reused too.

    Counters: ``dropped`` (candidates that broke their rows or did not converge),
    ``edge_relaxed`` (steps on which every candidate was dropped but one that met its
    rows and left the track by at most ``relaxed_edge`` was applied), ``short_follows``
    (steps on which the follow candidate was applied short of its rows but clear behind
    the target, see ``short_follow``), ``guarded`` (steps
    on which none was applied), ``switches`` (changes of side for the same target).
    """

    def __init__(self, line: Raceline, track: Track, car: VehicleParams,
                 options: NMPCOptions | None = None,
                 overtaking: OvertakingOptions | None = None,
                 racecraft: RacecraftOptions | None = None,
                 share: RacecraftPlanner | None = None):
        super().__init__(line, track, car, options, overtaking, share)
        self.racecraft = racecraft or RacecraftOptions()
        if self.racecraft.grip_recovery:
            self.main.recover_with(TrackingGains(grip_limited=True))
        self.dropped = 0
        self.guarded = 0
        self.edge_relaxed = 0
        self.short_follows = 0
        self._guard_run = 0  # guarded steps in a row
        self._fresh: set[str] = set()  # candidates that converged on the last step
        self._since_decision = 0  # steps since the candidates were last all solved

    def _candidate_planner(self, side: str) -> Planner:
        options = replace(self.options, max_iter=self.racecraft.candidate_max_iter)
        if not self._candidates:
            source = self._share
            first = Planner(self.line, self.track, self.car, options, racecraft=self.racecraft,
                            share=None if not isinstance(source, RacecraftPlanner)
                            else source._candidate_planner(MODES[0]))
            self._candidates[MODES[0]] = first
        if side not in self._candidates:
            self._candidates[side] = Planner(self.line, self.track, self.car, options,
                                             share=self._candidates[MODES[0]],
                                             racecraft=self.racecraft)
        return self._candidates[side]

    def _solve_modes(self, modes: tuple[str, ...], args: dict[str, tuple[Any, ...]],
                     keep: set[str]) -> dict[str, _Outcome]:
        """Solve each mode's candidate. The planners of ``keep`` continue from their own
        warm starts (their guesses are None), in this process, first; the others start
        afresh from their guesses, in the worker processes with
        ``OvertakingOptions.parallel``, with ``alternative_max_iter`` when a kept one
        already met its rows."""
        results: dict[str, _Outcome] = {}
        for m in (m for m in modes if m in keep):
            planner = self._candidate_planner(m)
            plan = planner.solve(*args[m])
            results[m] = _Outcome(plan, *planner.warm_start())
        budget = self.racecraft.alternative_max_iter
        max_iter = (budget if budget > 0 and any(self._meets(r.plan) for r in results.values())
                    else None)
        fresh = [m for m in modes if m not in keep]
        futures: dict[str, Future] = {}
        if self.overtaking.parallel and len(fresh) > 1:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(
                    len(MODES), initializer=_worker_init,
                    initargs=(self.line, self.track, self.car, self.options,
                              self.racecraft))
            futures = {m: self._pool.submit(_worker_solve, args[m], max_iter) for m in fresh}
        for m in fresh:
            if m in futures:
                continue
            planner = self._candidate_planner(m)
            planner.reset()
            plan = planner.solve(*args[m], max_iter=max_iter)
            results[m] = _Outcome(plan, *planner.warm_start())
        for m, f in futures.items():  # each continues from its own plan next time
            results[m] = _Outcome(*f.result())
            self._candidate_planner(m).adopt(results[m].z, results[m].lam)
        return {m: results[m] for m in modes}

    def build_all(self) -> float:
        """Build the main planner's NLPs and the candidates' (with their rows, and the
        alternatives' solver) now; the seconds it took (compiled ones are cached by their
        source)."""
        seconds = self.main.build_all() + self._candidate_planner(MODES[0]).build_all()
        t0 = time.perf_counter()
        for mode in MODES:
            self._candidate_planner(mode)
        _alternatives_solver(self._candidate_planner(MODES[0]), self.racecraft)
        grip.braking_share(0.0, 0.0, self.car)  # the follow driver's table, built once
        return seconds + time.perf_counter() - t0

    def _record(self, direction: str) -> None:
        # A switch is a change between left and right for the same target; following in
        # between does not reset the side it left.
        if direction not in ("left", "right"):
            return
        if self._last_direction in ("left", "right") and direction != self._last_direction:
            self.switches += 1
        self._last_direction = direction

    def _meets(self, plan: Plan, edge: float | None = None) -> bool:
        """Converged, meets its racecraft rows, and leaves the track by at most ``edge``
        [m] (default ``feasibility_tol``; the edge-relaxed choice: ``relaxed_edge``)."""
        tol = self.racecraft.feasibility_tol
        return plan.success and plan.violation <= tol and plan.edge_slack <= (
            tol if edge is None else edge)

    def _guess(self, mode: str, state: np.ndarray, u_prev: np.ndarray, target: Opponent,
               s0: float) -> np.ndarray:
        if mode == "follow":
            return follow_trajectory(state, u_prev, target, self.line, self.car,
                                     self.options, s0)
        return self._pursuit(state, u_prev, target, mode, s0)

    def step(self, state: Any, s0: float, u_prev: Any, opponents: list[Opponent],
             ids: list[int] | None = None, alpha_cd: Any = None, verify: Any = None
             ) -> Decision:
        """One control step (see the module's text); ``verify`` is not used (the rows and
        the terminal safe set are the check) and must be None."""
        if verify is not None:
            raise ValueError("RacecraftPlanner.step: the rows are the check; verify must "
                             "be None")
        state = np.asarray(state, dtype=float).ravel()
        u_prev = np.asarray(u_prev, dtype=float).ravel()
        ids = list(range(len(opponents))) if ids is None else list(ids)
        seen = self.in_view(state, opponents)
        in_view = [opponents[i] for i in seen]
        near = None
        if in_view:
            planned = self.main.planned_states(state)
            if planned is None:
                planned = self.main.states_of(self.main.initial_guess(state, s0, u_prev))
            near = closest_in_vicinity(planned[:self.options.horizon, :2], in_view,
                                       self.options.dt, self.overtaking.vicinity)
            if near is None:
                near = self._engaged(state, s0, in_view)
        if near is None:
            self.memory.clear()
            self._last_target = None
            self._fresh = set()
            held = [] if self.racecraft.solo_straight else in_view
            plan = self.main.solve(state, s0, u_prev, held, alpha_cd)
            return Decision(plan, None, "straight", {}, False)
        target_id = ids[seen[near]]
        if target_id != self._last_target or not self.overtaking.memory:
            self.memory.clear()
            if target_id != self._last_target:
                self._last_direction = None
                self._fresh = set()
        self._last_target = target_id
        stored = self.memory.get(target_id)
        self._since_decision += 1
        closed = self._closed(state, in_view[near], s0)
        if self.racecraft.keep_committed_sides and not self._can_follow(state, s0,
                                                                        in_view[near]):
            closed = set()
        if stored in closed:
            stored = None
        if stored is not None and self._since_decision < self.racecraft.reconsider:
            planner = self._candidate_planner(stored)
            plan = planner.solve(state, s0, u_prev, in_view, alpha_cd,
                                 side=SideTarget(stored, near))
            self._fresh = {stored} if plan.success else set()
            if self._meets(plan):
                self._guard_run = 0
                self.main.adopt(*planner.warm_start())
                self._record(stored)
                return Decision(plan, seen[near], stored, {stored: plan}, True)
            stored = None  # it broke its rows: decide afresh, without it
        return self._decide_afresh(state, s0, u_prev, in_view, seen, near, target_id,
                                   alpha_cd, stored, closed)

    def _engaged(self, state: np.ndarray, s0: float, in_view: list[Opponent]) -> int | None:
        """The nearest opponent ahead that the car reaches within ``engage_time`` even if it
        braked in behind it (:meth:`~racing_lib.nmpc.Planner.closing_distance`): its rows
        start now, while the car can still brake in behind it, not when its plan comes
        within T_d of it (a car closing fast would be in the bend by then)."""
        rc = self.racecraft
        speed = float(np.hypot(state[3], state[4]))
        best, best_gap = None, np.inf
        for i, o in enumerate(in_view):
            if o.s is None:
                continue
            gap = -float(sides.wrapped(s0 - o.s, self.line.length))
            closing = speed - o.speed
            if gap <= 0 or closing <= 0:
                continue
            free = (gap - rc.overlap_length(self.car.length, o.length) - rc.follow_gap
                    - self.main.closing_distance(s0, state, float(o.s), o.speed))
            if free < rc.engage_time * closing and gap < best_gap:
                best, best_gap = i, gap
        return best

    def _can_follow(self, state: np.ndarray, s0: float, target: Opponent) -> bool:
        """Whether the car can still drop in behind ``target``: the follow row after a
        brake to its speed (the terminal row of :mod:`racing_lib.sides`) holds now. A car
        that cannot is committed to a side (see ``keep_committed_sides``)."""
        if target.s is None:
            return True
        rc = self.racecraft
        scalars = sides.mode_scalars("follow", (self.car.length, self.car.width),
                                     (target.length, target.width), target.speed, 1.0, rc)
        delta_s = float(sides.wrapped(s0 - target.s, self.line.length))
        braked = delta_s + self.main.closing_distance(s0, state, float(target.s),
                                                      target.speed)
        return float(sides.row(braked, 0.0, 0.0, scalars, rc)) >= 0.0

    def _closed(self, state: np.ndarray, target: Opponent, s0: float | None = None
                ) -> set[str]:
        """The sides of ``target`` that close while the ego car is still behind it
        (alongside, its side is kept: the rows let it drop back), before the pass would
        be done (:meth:`_pass_time`) and ``pass_margin`` after (at least the horizon, at
        most ``side_lookahead``): a squeeze after the ego car is past is no reason to
        close. ``s0``: the ego car's arc length on the raceline [m] (default: projected)."""
        rc = self.racecraft
        dx, _ = to_frame(state[0], state[1], target.x, target.y, target.phi)
        overlap = rc.overlap_length(self.car.length, target.length)
        if dx > -overlap:
            return set()
        past = self._pass_time(state, target, dx, s0) + rc.pass_margin
        horizon = self.options.horizon * self.options.dt
        lookahead = min(max(past, horizon), rc.side_lookahead)
        return closed_sides(target, self.track, self.car.width, lookahead,
                            self.options.dt, rc.side_room_margin)

    def _pass_time(self, state: np.ndarray, target: Opponent, dx: float,
                   s0: float | None) -> float:
        """How long until the ego car, ``dx`` [m] behind ``target`` (< 0), is the overlap
        length ahead of it [s] (inf: not within ``side_lookahead``). Each car keeps its
        share of the raceline's speed, so both slow for the bends as the line does: into
        a hairpin the closing speed of the braking zone is gone by the apex. Without the
        target's arc length, at today's closing speed."""
        rc, line, dt = self.racecraft, self.line, self.options.dt
        overlap = rc.overlap_length(self.car.length, target.length)
        speed = float(np.hypot(state[3], state[4]))
        if target.s is None:
            return (-dx + overlap) / max(speed - target.speed, 1e-3)
        s_e = float(line.project(state[0], state[1])) if s0 is None else float(s0)
        s_t = s_e - dx
        share_e = speed / max(float(line.speed_at(s_e)), 1.0)
        share_t = target.speed / max(float(line.speed_at(s_t)), 1.0)
        for k in range(int(np.ceil(rc.side_lookahead / dt))):
            if s_e - s_t >= overlap:
                return k * dt
            s_e += share_e * float(line.speed_at(s_e)) * dt
            s_t += share_t * float(line.speed_at(s_t)) * dt
        return float("inf")

    def _decide_afresh(self, state: np.ndarray, s0: float, u_prev: np.ndarray,
                       in_view: list[Opponent], seen: list[int], near: int, target_id: int,
                       alpha_cd: Any, stored: str | None, closed: set[str]) -> Decision:
        """The candidates of the open modes; the stored mode (if any), and every candidate
        that converged on the step before, continue from their own plans; the stored mode
        is kept unless another is cheaper by ``switch_margin``."""
        target = in_view[near]
        modes = tuple(m for m in MODES if m not in closed)
        warm = {m for m in modes if m == stored or m in self._fresh}
        args = {m: (state, s0, u_prev, in_view, alpha_cd,
                    None if m in warm else self._guess(m, state, u_prev, target, s0),
                    SideTarget(m, near))
                for m in modes}
        results = self._solve_modes(modes, args, keep=warm)
        plans = {m: r.plan for m, r in results.items()}
        self._fresh = {m for m in modes if plans[m].success}
        good = [m for m in modes if self._meets(plans[m])]
        self.dropped += len(modes) - len(good)
        self._since_decision = 0
        distinct = all(m in good for m in ("left", "right")) and not np.allclose(
            plans["left"].states[:, :2], plans["right"].states[:, :2], atol=0.5)
        if good:
            best = min(good, key=lambda m: plans[m].cost)
            margin = self.racecraft.switch_margin
            if stored in good and plans[stored].cost <= plans[best].cost + margin:
                best = stored
        else:
            # Clear of the target, a little over the edge: better than the guard's driver.
            safe = ([m for m in modes if self._meets(plans[m], self.racecraft.relaxed_edge)]
                    if self.racecraft.relaxed_edge > 0 else [])
            if safe:
                best = min(safe, key=lambda m: plans[m].edge_slack)
                self.edge_relaxed += 1
            elif "follow" in plans and self._clear_behind(plans["follow"], target):
                best = "follow"  # short of its rows, but behind the target all along
                self.short_follows += 1
            else:
                return self._guard(state, s0, u_prev, target, seen[near], plans)
        chosen = results[best]
        self._guard_run = 0
        self.main.adopt(chosen.z, chosen.lam)
        self.memory = {target_id: best} if good and self.overtaking.memory else {}
        self._record(best)
        return Decision(plans[best], seen[near], best, plans, best == stored,
                        distinct=distinct)

    def _clear_behind(self, plan: Plan, target: Opponent) -> bool:
        """Whether ``plan`` (a follow candidate that converged, on the track within
        ``relaxed_edge``, short of its rows) keeps the car's nose ``side_clearance``
        behind the target's tail at every stage along the raceline, and still after
        braking to the target's speed at its end (``short_follow``)."""
        rc = self.racecraft
        if not rc.short_follow or target.s is None or not plan.success \
                or plan.edge_slack > rc.relaxed_edge:
            return False
        N, dt = self.options.horizon, self.options.dt
        forecast = target.forecast(N, dt)
        along = target.s + np.r_[0.0, np.cumsum(forecast[:-1, 3]) * dt]
        s_target = np.asarray(self.line.project(forecast[:, 0], forecast[:, 1],
                                                iterations=4, s_guess=along), dtype=float)
        gap = (-sides.wrapped(plan.s - s_target, self.line.length)
               - 0.5 * (self.car.length + target.length) - rc.side_clearance)
        braking = self.main.closing_distance(float(plan.s[-1]), plan.states[-TERMINAL_STAGES:],
                                             float(s_target[-1]), float(forecast[-1, 3]))
        return bool(np.min(gap) >= 0.0 and gap[-1] - braking >= 0.0)

    def _guard(self, state: np.ndarray, s0: float, u_prev: np.ndarray, target: Opponent,
               target_index: int, plans: dict[str, Plan]) -> Decision:
        """No candidate met its rows: none is applied. The last applied plan, which met
        its rows and the terminal safe set, goes on one step (the fallback of recursive
        feasibility in MPC) for up to ``guard_steps`` steps in a row; then the follow
        driver steers. Counted in ``guarded``; the plan reads as a failed solve, and the
        next step decides afresh."""
        self.guarded += 1
        self._guard_run += 1
        self._fresh = set()
        N = self.options.horizon
        z_prev = self.main.warm_start()[0]
        if z_prev is not None and self._guard_run <= self.racecraft.guard_steps:
            z = self.main._shifted(z_prev, state).copy()
            status = "Guard_Last_Plan"
        else:
            z = follow_trajectory(state, u_prev, target, self.line, self.car, self.options,
                                  s0, track=self.track)
            status = "Guard_Follow_Driver"
        X = z[:N_STATES * (N + 1)].reshape(N + 1, N_STATES)
        U = z[N_STATES * (N + 1):N_STATES * (N + 1) + N_CONTROLS * N].reshape(N, N_CONTROLS)
        s = s0 + np.r_[0.0, np.cumsum(np.hypot(X[:-1, 3], X[:-1, 4]) * self.options.dt)]
        plan = Plan(u=U[0].copy(), states=X.copy(), inputs=U.copy(), s=s, success=False,
                    status=status, solve_s=0.0, iterations=0, cost=float("nan"),
                    recovery=True, mode="follow")
        self.main.adopt(z, None)
        self.main.failed_in_row = 0
        for planner in self._candidates.values():
            planner.reset()
        self.memory.clear()
        self._since_decision = self.racecraft.reconsider
        return Decision(plan, target_index, "follow", plans, False, verified=False)
