"""One lap per track, cost formulation and start: the closed-loop NMPC's record.

Prints, for each run, the lap time, distance, track-limit violations, solver failures and
solve times, measured on this machine. The starts are those of
:func:`racing_lib.simulation.named_start`. Two worker processes by default (one per core).

    python benchmarks/lap_matrix.py [--tracks ims road examples/tracks/club.csv]
                                    [--costs paper contouring] [--starts raceline offset]
                                    [--workers 2] [--json]
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(track_name: str, cost: str, start: str) -> dict:
    from racing_lib import params, raceline
    from racing_lib.nmpc import NMPCOptions
    from racing_lib.simulation import drive_laps, named_start
    from racing_lib.track import load

    car = params.av21()
    track = load(track_name)
    line = raceline.optimise(track, car, "mintime")
    t0 = time.perf_counter()
    log = drive_laps(line, track, car, laps=1, options=NMPCOptions(cost=cost),
                     x0=named_start(line, track, car, start))
    summary = log.summary()
    summary.update(track=track.name, cost=cost, start=start, raceline_lap_s=line.lap_time,
                   wall_s=round(time.perf_counter() - t0, 1),
                   max_lateral_m=round(log.max_lateral_error(line), 2))
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracks", nargs="+",
                        default=["ims", "road", str(ROOT / "examples/tracks/club.csv")])
    parser.add_argument("--costs", nargs="+", default=["paper", "contouring"])
    parser.add_argument("--starts", nargs="+", default=["raceline", "offset", "slow", "angle"])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    jobs = [(t, c, s) for t in args.tracks for c in args.costs for s in args.starts]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run, *zip(*jobs, strict=True)))
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    head = (f"{'track':<6} {'cost':<10} {'start':<8} {'lap [s]':>8} {'line [s]':>8} "
            f"{'dist [m]':>8} {'viol':>4} {'fail':>4} {'retry':>5} {'max|n| [m]':>10} "
            f"{'median [ms]':>11} {'p95 [ms]':>8}")
    print(head)
    for r in rows:
        print(f"{r['track']:<6} {r['cost']:<10} {r['start']:<8} {r['lap_time_s'] or 0:>8.2f} "
              f"{r['raceline_lap_s']:>8.2f} {r['distance_m']:>8.1f} "
              f"{r['track_limit_violations']:>4d} {r['solver_failures']:>4d} "
              f"{r['solver_retries']:>5d} "
              f"{r['max_lateral_m']:>10.2f} {r['solve_ms_median']:>11.1f} "
              f"{r['solve_ms_p95']:>8.1f}")


if __name__ == "__main__":
    main()
