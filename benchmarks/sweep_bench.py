"""Throughput of :mod:`racing_lib.sweep`: scenarios per hour with 1 and 2 Dask workers, and
against a process pool that builds everything afresh for each scenario (what
``overtake_batch.py`` did before it called the sweep), on the same scenarios.

    python benchmarks/sweep_bench.py [--track road] [--seed 0] [--count 8]
                                     [--modes pool sweep1 sweep2] [--json]

It prints, measured on this machine (run it idle: the modes run one after the other):

- each mode's wall time and scenarios per hour, and the ratios: 2 workers against 1,
  with the bound that the scenarios' lengths allow (half the work, or the longest
  scenario, whichever is more), and the sweep against the pool;
- the engine's overhead per scenario with one worker: the time from the first
  submission to the last record stored, less the workers' own seconds, per scenario
  (scheduling, serialising, the store), as a fraction of a scenario's mean time; the
  cluster's start-up is printed apart (once per sweep);
- that the three modes gave the same outcomes (passes, collisions, track-limit steps).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from racing_lib import sweep
from racing_lib.sweep_store import ResultStore

OUTCOME = ("passed", "collisions", "track_limit_violations", "corner_track_limit_violations")


def _fresh(values: dict[str, Any]) -> tuple[dict[str, Any], float]:
    """One scenario with nothing kept from an earlier one (its own raceline load, planner
    and NLPs), as a process pool of the batch script ran it; its record and seconds."""
    t0 = time.perf_counter()
    sweep._CONTEXTS.clear()
    return sweep.run(sweep.ScenarioSpec.from_dict(values)), time.perf_counter() - t0


def pool(specs: list[sweep.ScenarioSpec], workers: int) -> dict[str, Any]:
    """The specs on a ProcessPoolExecutor of ``workers``, each scenario built afresh."""
    t0 = time.perf_counter()
    with ProcessPoolExecutor(workers) as executor:
        done = list(executor.map(_fresh, [s.to_dict() for s in specs]))
    return {"wall_s": time.perf_counter() - t0, "records": [r for r, _ in done],
            "worker_s": [s for _, s in done], "startup_s": 0.0}


def on_dask(specs: list[sweep.ScenarioSpec], workers: int) -> dict[str, Any]:
    """The specs as a sweep on a new LocalCluster of ``workers``, into a scratch store."""
    with tempfile.TemporaryDirectory() as scratch, \
            ResultStore(Path(scratch) / "bench.sqlite") as store:
        done = sweep.execute(specs, store, workers=workers, progress=False)
    by_key = {r["key"]: r for r in done.records}
    return {"wall_s": done.wall_s, "records": [by_key[s.key()] for s in specs],
            "worker_s": done.worker_s, "startup_s": done.startup_s, "run_s": done.run_s}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="road")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--count", type=int, default=8, help="passing scenarios 0 to K-1")
    parser.add_argument("--method", default="mintime")
    parser.add_argument("--modes", nargs="+", default=["pool", "sweep1", "sweep2"],
                        choices=("pool", "sweep1", "sweep2"))
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    specs = sweep.scenarios("passing", tracks=[args.track], seeds=[args.seed],
                            count=args.count, method=args.method)
    runs = {}
    for mode in args.modes:
        runs[mode] = pool(specs, 2) if mode == "pool" else on_dask(specs, int(mode[-1]))
    n = len(specs)
    out: dict[str, Any] = {"scenarios": n, "track": args.track, "seed": args.seed}
    for mode, r in runs.items():
        out[mode] = {"wall_s": round(r["wall_s"], 1), "startup_s": round(r["startup_s"], 2),
                     "scenarios_per_hour": round(3600 * n / r["wall_s"], 1)}
    if "sweep1" in runs and "sweep2" in runs:
        out["ratio_2_to_1_workers"] = round(runs["sweep1"]["wall_s"] / runs["sweep2"]["wall_s"],
                                            2)
    if "pool" in runs and "sweep2" in runs:
        out["ratio_sweep2_to_pool"] = round(runs["pool"]["wall_s"] / runs["sweep2"]["wall_s"], 2)
    if "sweep1" in runs:
        r = runs["sweep1"]
        busy = sum(r["worker_s"])
        overhead = (r["run_s"] - busy) / n
        out["engine_overhead_s_per_scenario"] = round(overhead, 3)
        out["engine_overhead_fraction"] = round(overhead / (busy / n), 4)
        # The best 2 workers can do with these scenarios: half the work, or the longest.
        out["ratio_2_to_1_bound"] = round(busy / max(busy / 2, max(r["worker_s"])), 2)
    outcomes = {mode: [[rec[k] for k in OUTCOME] for rec in r["records"]]
                for mode, r in runs.items()}
    out["same_outcomes"] = len({json.dumps(o) for o in outcomes.values()}) == 1
    if args.json:
        print(json.dumps(out, indent=1))
        return
    for key, value in out.items():
        print(f"{key:<32} {value}")


if __name__ == "__main__":
    main()
