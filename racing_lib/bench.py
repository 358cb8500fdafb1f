"""The solver benchmark behind ``racing-lib bench`` (paper Sec. VI: 5 Hz with IPOPT).

Every configuration drives the same closed-loop scenario, a lap of the road course
with one slower opponent to pass, so speed is never bought with a worse lap: the record
of each run has the solve times (median, p95, max), every step's IPOPT status, the lap
time and the distance.

Configurations:

- ``paper``: the paper's setting as far as it is given: IPOPT with its defaults at every
  step (exact Hessian, its own barrier strategy, only the primal warm start).
- ``tuned``: the planner's defaults (``NMPCOptions()``): the Euler-curvature Hessian with
  an exact-Hessian retry, shifted multipliers, a small fixed barrier.
- ``generated``: ``tuned`` with the derivatives compiled from CasADi's C code.

The real-time iteration of issue 6 is not built yet; the record says so.
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np

from racing_lib.nmpc import NMPCOptions
from racing_lib.params import av21
from racing_lib.raceline import optimise
from racing_lib.simulation import OpponentSpec, race
from racing_lib.track import load

CONFIGS: dict[str, dict[str, Any]] = {
    "paper": {"hessian": "exact", "tuned": False},
    "tuned": {},
    "generated": {"codegen": True},
}
DEFAULT = "tuned"
MISSING = {"rti": "the real-time iteration (one QP per step) is not built yet (issue 6)"}


def run(configs: tuple[str, ...] = tuple(CONFIGS), track_name: str = "road",
        max_time: float | None = None, progress: bool = False) -> dict[str, Any]:
    """Run each configuration on the scenario; the ``racing-lib bench`` record."""
    unknown = [c for c in configs if c not in CONFIGS]
    if unknown:
        raise ValueError(f"unknown configuration(s) {unknown}; known: {list(CONFIGS)}")
    car = av21()
    track = load(track_name)
    line = optimise(track, car)
    results: dict[str, Any] = {}
    for name in configs:
        options = NMPCOptions(max_opponents=1, **CONFIGS[name])
        log = race(line, track, car, [OpponentSpec(gap=40.0, speed_fraction=0.85)], laps=1,
                   options=options, max_time=max_time, progress=progress)
        ms = 1e3 * log.solve_s
        summary = log.summary()
        results[name] = {
            "solve_ms_median": round(float(np.median(ms)), 2),
            "solve_ms_p95": round(float(np.percentile(ms, 95)), 2),
            "solve_ms_max": round(float(ms.max()), 2),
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
    record: dict[str, Any] = {"track": track.name, "scenario": "one lap, one opponent at "
                              "85 % of the raceline speed starting 40 m ahead",
                              "configurations": results, "missing": MISSING}
    if DEFAULT in results:
        record["solve_ms_median"] = results[DEFAULT]["solve_ms_median"]
        record["solve_ms_p95"] = results[DEFAULT]["solve_ms_p95"]
    if "paper" in results:
        base = results["paper"]["solve_ms_median"]
        record["speedup_vs_paper"] = {name: round(base / r["solve_ms_median"], 2)
                                      for name, r in results.items()}
    return record
