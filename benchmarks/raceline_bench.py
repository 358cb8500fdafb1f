"""Measured speed and quality of the raceline optimiser (prints figures; not a test).

    python benchmarks/raceline_bench.py [--tracks ims road] [--repeat 1]

For each track: compute time of mincurv and mintime (cache off), lap times of the
centreline (same model), mincurv and mintime, and the gain over the centreline. The
anchor for comparison, measured on this kind of 2-core machine with the TUMFTM package
the paper used: 72 s for its minimum-curvature raceline of Berlin 2018 (2.3 km) and 680 s
on Monza (5.8 km), 4.0 % and 6.5 % faster than its centreline.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time

from racing_lib.raceline import optimise
from racing_lib.track import load


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracks", nargs="+", default=["ims", "road"])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    os.environ["RACING_LIB_CACHE"] = tempfile.mkdtemp(prefix="raceline-bench-")
    rows = []
    for name in args.tracks:
        track = load(name)
        row = {"track": track.name, "length_m": round(track.length, 1)}
        for method in ("mincurv", "mintime"):
            t0 = time.perf_counter()
            line = optimise(track, method=method, cache=False)
            row[f"{method}_compute_s"] = round(time.perf_counter() - t0, 2)
            row[f"{method}_lap_time_s"] = round(line.lap_time, 3)
            row[f"{method}_centreline_lap_time_s"] = round(line.centreline_lap_time, 3)
            if method == "mintime":
                row["mintime_build_s"] = round(line.stats["build_s"], 2)
                row["mintime_solve_s"] = round(line.stats["solve_s"], 2)
                row["mintime_iterations"] = line.stats["iterations"]
        row["mintime_gain_over_centreline_pct"] = round(
            100 * (1 - row["mintime_lap_time_s"] / row["mintime_centreline_lap_time_s"]), 2)
        row["mintime_not_slower_than_mincurv"] = (
            row["mintime_lap_time_s"] <= row["mincurv_lap_time_s"])
        rows.append(row)
    machine = {"cpu_count": os.cpu_count(), "python": platform.python_version(),
               "machine": platform.machine()}
    if args.json:
        print(json.dumps({"machine": machine, "tracks": rows}, indent=1))
        return
    print(f"machine: {machine}")
    for row in rows:
        print(f"\n{row['track']} ({row['length_m']:.0f} m)")
        for key, value in row.items():
            if key not in ("track", "length_m"):
                print(f"  {key:40s} {value}")
    print("\ntargets: mintime < 60 s for 4-6 km, mincurv < 5 s, road mintime >= 5 % faster "
          "than its centreline and never slower than mincurv")


if __name__ == "__main__":
    main()
