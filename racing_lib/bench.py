"""The solver benchmark behind ``racing-lib bench`` (paper Sec. VI: 5 Hz with IPOPT).

Every configuration drives the same closed-loop scenario, a lap of the road course
with one slower opponent to pass, so speed is never bought with a worse lap: the record
of each run has the solve times (median, p95, max, and median and p95 over the steps on
which Algorithm 1 had a target: ``target_solve_ms_*``), every step's IPOPT status, the
lap time and the distance.

Configurations:

- ``paper``: the paper's setting as far as it is given: IPOPT with its defaults at every
  step (exact Hessian, its own barrier strategy, only the primal warm start).
- ``tuned``: the planner's defaults (``NMPCOptions()``): the Euler-curvature Hessian with
  an exact-Hessian retry, shifted multipliers, a small fixed barrier.
- ``generated``: ``tuned`` with the derivatives compiled from CasADi's C code.
- ``early``: ``generated`` with IPOPT stopping at its first acceptable iterate
  (:data:`EARLY_STOP`): most warm solves end after one iteration (``racing-lib bench
  --json`` prints its solve times and its lap against ``tuned``'s).
  This is the **default** configuration (:data:`DEFAULT`): the full NMPC with all cost
  terms and the one-second horizon, set up for real time. The library's own default,
  ``NMPCOptions()``, stays interpreted, because compiling takes minutes per problem.
- ``racecraft``: ``early`` driving Algorithm 1 as :class:`racing_lib.racecraft.RacecraftPlanner`
  (the side as constraints, a follow candidate, the terminal safe set; the body kept
  inside the edges) with the opponents forecast by their own drivers, as the passing
  batch runs it (``overtake_batch.py --planner racecraft --prediction driver
  --body-edges``). Its ``target_solve_ms_*`` are the steps of Algorithm 1 with the
  opponent in view: every candidate's solve, and the guard's, in one step's time.
- ``rti``: the real-time iteration of :mod:`racing_lib.rti` (one QP per control step,
  qrqp, with the same compiled derivatives), driven by :func:`racing_lib.rti.race`, the
  simulator's loop on RTI planners.

Every configuration but ``tuned`` also has its lap time's difference from ``tuned``'s
(:data:`REFERENCE`, the converged full solve) in per cent (``lap_time_vs_tuned_pct``).

Timings are wall-clock on whatever else the machine is doing: the configurations run
one after the other in one process, so a ratio between them is fairer than any single
number.
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np

from racing_lib import rti
from racing_lib.nmpc import NMPCOptions
from racing_lib.params import av21
from racing_lib.raceline import optimise
from racing_lib.sides import RacecraftOptions
from racing_lib.simulation import OpponentSpec, race
from racing_lib.track import Track, load

# IPOPT's "acceptable" test passed once instead of 3 times in a row, with looser
# tolerances (defaults of the planner: 1e-2, 3 iterations; IPOPT's 1e-2 for
# complementarity), from a barrier of 1e-3 instead of 1e-4 (measured over the road lap:
# with 1e-4, 3 % of the steps needed 11 to 20 iterations, with 1e-3 under 2 %), and no
# second-order corrections in the line search (they made the slow solves slower: p95
# 9.3 ms without them against 9.8 ms with them, the same lap to 0.01 s).
EARLY_STOP: dict[str, Any] = {"acceptable_iter": 1, "acceptable_tol": 3e-2,
                              "acceptable_compl_inf_tol": 0.1, "mu_init": 1e-3,
                              "max_soc": 0}

CONFIGS: dict[str, dict[str, Any]] = {
    "paper": {"hessian": "exact", "tuned": False},
    "tuned": {},
    "generated": {"codegen": True},
    "early": {"codegen": True, "ipopt": EARLY_STOP},
    "racecraft": {"codegen": True, "ipopt": EARLY_STOP, "body_edges": True},
    # Without the edge look-ahead rows: linearised, their second-order extrapolation made
    # the QPs fail (a road lap 17 % slower, 95 failed steps, 220 steps over an edge);
    # without them the lap is within 0.01 % of the full solve's.
    "rti": {"codegen": True, "edge_lookahead": 0.0},
}
REAL_TIME = {"rti"}  # configurations driven by the real-time iteration
# Configurations driven by the racecraft planner, with the drivers' forecasts.
RACECRAFT = {"racecraft"}
DEFAULT = "early"  # the top-level solve_ms_median and solve_ms_p95 of the record
REFERENCE = "tuned"  # the lap the others are compared with
MISSING: dict[str, str] = {}


def _run_config(name: str, line: Any, track: Track, car: Any, max_time: float | None,
                progress: bool, per_step: bool) -> dict[str, Any]:
    """One closed-loop run of configuration ``name``: its record (see :func:`run`)."""
    options = NMPCOptions(max_opponents=1, **CONFIGS[name])
    drive = rti.race if name in REAL_TIME else race
    extra = ({"racecraft": RacecraftOptions(), "prediction": "driver"}
             if name in RACECRAFT else {})
    log = drive(line, track, car, [OpponentSpec(gap=40.0, speed_fraction=0.85)], laps=1,
                options=options, max_time=max_time, progress=progress, **extra)
    ms = 1e3 * log.solve_s
    summary = log.summary()
    # The steps of Algorithm 1 with a target: its candidates, or its stored mode.
    target = ms[np.array(log.directions) != "straight"]
    result = {
        "solve_ms_median": round(float(np.median(ms)), 2),
        "solve_ms_p95": round(float(np.percentile(ms, 95)), 2),
        "solve_ms_max": round(float(ms.max()), 2),
        "target_steps": int(target.size),
        "target_solve_ms_median": (round(float(np.median(target)), 2) if target.size
                                   else None),
        "target_solve_ms_p95": (round(float(np.percentile(target, 95)), 2) if target.size
                                else None),
        "statuses": dict(collections.Counter(log.statuses)),
        "solver_failures": summary["solver_failures"],
        "solver_retries": summary["solver_retries"],
        "lap_time_s": summary["lap_times_s"][0][0] if summary["lap_times_s"][0] else None,
        "distance_m": round(float(np.sum(np.hypot(*np.diff(log.states[0, :, :2],
                                                            axis=0).T))), 1),
        "collisions": summary["collisions"],
        "track_limit_violations": summary["track_limit_violations"],
        "overtakes": summary["overtakes"],
        "steps": summary["solves"],
        "planner_build_s": round(float(log.extra["planner_build_s"]), 1),
    }
    if name in RACECRAFT:
        result.update({key: summary[key] for key in (
            "corner_track_limit_violations", "violating_plans", "dropped_candidates",
            "guarded_steps", "edge_relaxed_steps", "short_follow_steps")})
    if per_step:
        result["solve_ms"] = [round(float(t), 3) for t in ms]
        result["status_per_step"] = list(log.statuses)
    return result


def _merge_repeats(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The first run's record with the solve-time figures the median over ``runs``,
    each run's in ``repeats``."""
    keys = ("solve_ms_median", "solve_ms_p95", "solve_ms_max", "target_solve_ms_median",
            "target_solve_ms_p95")
    merged = dict(runs[0])
    for key in keys:
        values = [r[key] for r in runs if r[key] is not None]
        merged[key] = round(float(np.median(values)), 2) if values else None
    merged["repeats"] = [{key: r[key] for key in keys} for r in runs]
    return merged


def run(configs: tuple[str, ...] = tuple(CONFIGS), track_name: str | Track = "road",
        max_time: float | None = None, progress: bool = False,
        per_step: bool = False, repeat: int = 1) -> dict[str, Any]:
    """Run each configuration on the scenario; the ``racing-lib bench`` record.

    Args:
        configs: names of :data:`CONFIGS`, run one after the other.
        track_name: the track (a built-in name, a CSV file or a loaded :class:`Track`).
        max_time: simulated time limit [s] (None: until the lap is done).
        progress: show a progress bar per configuration.
        per_step: also record every step's solve time [ms] and status, in order
            (``solve_ms``, ``status_per_step``), e.g. for a histogram (of the first run).
        repeat: runs of every configuration, taken in turn (all configurations once,
            then again), default 1; with more, each solve-time figure is the median
            over the runs and ``repeats`` has every run's: the machine's noise between
            runs is of the order of the p95 goal's margin.
    """
    unknown = [c for c in configs if c not in CONFIGS]
    if unknown:
        raise ValueError(f"unknown configuration(s) {unknown}; known: {list(CONFIGS)}")
    if repeat < 1:
        raise ValueError(f"repeat must be at least 1, got {repeat}")
    car = av21()
    track = track_name if isinstance(track_name, Track) else load(track_name)
    line = optimise(track, car)
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in configs}
    for k in range(repeat):
        for name in configs:
            runs[name].append(_run_config(name, line, track, car, max_time, progress,
                                          per_step and k == 0))
    results = {name: runs[name][0] if repeat == 1 else _merge_repeats(runs[name])
               for name in configs}
    record: dict[str, Any] = {"track": track.name, "scenario": "one lap, one opponent at "
                              "85 % of the raceline speed starting 40 m ahead",
                              "configurations": results, "missing": MISSING}
    if DEFAULT in results:  # without it, the record has no top-level figures
        record["default_configuration"] = DEFAULT
        record["solve_ms_median"] = results[DEFAULT]["solve_ms_median"]
        record["solve_ms_p95"] = results[DEFAULT]["solve_ms_p95"]
    lap_reference = results.get(REFERENCE, {}).get("lap_time_s")
    for name in set(results) - {REFERENCE}:
        lap = results[name]["lap_time_s"]
        results[name][f"lap_time_vs_{REFERENCE}_pct"] = (
            None if lap is None or lap_reference is None
            else round(100.0 * (lap - lap_reference) / lap_reference, 3))
    if "paper" in results:
        base = results["paper"]["solve_ms_median"]
        record["speedup_vs_paper"] = {name: round(base / r["solve_ms_median"], 2)
                                      for name, r in results.items()}
    return record
