"""Chapter 6's batch of seeded passing scenarios, with the planner's settings as options.

Runs :func:`racing_lib.simulation.overtake_scenarios` (seeded: start, gap, opponent speed
and line) through :func:`racing_lib.simulation.run_overtake`, as chapter 6 does, and
prints each scenario's record and the totals that issue 5 asks for: collisions and
track-limit violations (both must be 0), passes, solver failures and solve times,
measured on this machine. Use it to judge a change of the planner on several seeds
before it becomes a default; the notebook runs only the defaults on seed 0.

    python benchmarks/overtake_batch.py [--track road] [--method mintime] [--count 20]
                                        [--seeds 0 1] [--horizon 25] [--max-lateral-speed 8]
                                        [--speed-margin 0.97] [--rate-weight 2]
                                        [--slack-weight 1000] [--vicinity 15]
                                        [--closing-time 0] [--commit-time 1] [--slide-weight 1]
                                        [--safety] [--planner soft|racecraft]
                                        [--prediction line|driver] [--delay] [--racing]
                                        [--body-edges] [--codegen] [--reconsider 5]
                                        [--keep-committed-sides] [--corner-time 1.5]
                                        [--pass-margin 1] [--relaxed-edge 1]
                                        [--scenarios 2 5 9] [--workers 2]
                                        [--out batch.sqlite] [--json]

A thin call of :mod:`racing_lib.sweep`: the scenarios run on a Dask LocalCluster of
``--workers`` processes, and with ``--out`` their records are kept in that file, so a
stopped batch resumes where it stopped (without it, in a temporary file).

Each record also goes to standard error as it arrives (a progress log). The record's
``corner_track_limit_violations`` counts the steps with a corner of the car over an
edge, ``violating_plans`` the applied plans that broke their racecraft rows or the
track (an edge-relaxed step among them), ``edge_relaxed_steps`` those on which every
candidate was dropped but one that met its rows and left the track by at most
``--relaxed-edge`` was applied, ``short_follow_steps`` those on which the follow
candidate was applied short of its rows but clear behind the target (``--no-short-follow``
turns that off), ``guarded_steps`` the steps on which none was (the last plan went on,
then the follow driver steered).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from racing_lib.sweep import ScenarioSpec, execute
from racing_lib.sweep_store import ResultStore


def _specs(args: argparse.Namespace, nmpc: dict[str, Any], overtaking: dict[str, Any],
           racecraft: dict[str, Any]) -> list[tuple[int, ScenarioSpec]]:
    """Each scenario's number in the batch (``count`` for the seed's racing scenario) and
    its spec."""
    indices = list(args.scenarios or range(args.count))
    if args.racing and not args.scenarios:
        indices.append(args.count)
    common = {"track": args.track, "method": args.method, "planner": args.planner,
              "prediction": args.prediction, "safety": args.safety, "delay": args.delay,
              "slide_weight": args.slide_weight, "nmpc": nmpc, "overtaking": overtaking,
              "racecraft": racecraft if args.planner == "racecraft" else {}}
    return [(i, ScenarioSpec(kind="racing" if i == args.count else "passing", seed=seed,
                             index=0 if i == args.count else i, **common))
            for seed in args.seeds for i in indices]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="road", help="a built-in track or a CSV file")
    parser.add_argument("--method", default="mintime", help="the raceline's method")
    parser.add_argument("--count", type=int, default=20, help="scenarios per seed")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--scenarios", type=int, nargs="+",
                        help="only these indices of each seed's batch")
    parser.add_argument("--horizon", type=int, help="NMPC steps N (default 25: 1 s)")
    parser.add_argument("--max-lateral-speed", type=float, help="bound on |v_y| [m/s]")
    parser.add_argument("--speed-margin", type=float, help="speed ceiling [-]")
    parser.add_argument("--rate-weight", type=float,
                        help="NMPC weight of the steering rate and throttle steps")
    parser.add_argument("--slack-weight", type=float,
                        help="NMPC weight of the track-limit slack (linear and quadratic)")
    parser.add_argument("--vicinity", type=float, help="Algorithm 1's T_d [m]")
    parser.add_argument("--closing-time", type=float, help="closed-side look-ahead [s]")
    parser.add_argument("--commit-time", type=float,
                        help="side lock when clear beside and this close in time [s]")
    parser.add_argument("--slide-weight", type=float,
                        help="the raceline's RacelineOptions.slide_weight")
    parser.add_argument("--safety", action="store_true", help="check every plan")
    parser.add_argument("--planner", choices=("soft", "racecraft"), default="soft",
                        help="Algorithm 1 with the soft keep-out wall (the library's default) "
                             "or with the side, follow and terminal rows (racing_lib.racecraft)")
    parser.add_argument("--prediction", choices=("line", "driver"), default="line",
                        help="forecast the opponent along the raceline (the default) or with "
                             "its own driver (racing_lib.forecast)")
    parser.add_argument("--candidate-max-iter", type=int,
                        help="RacecraftOptions.candidate_max_iter (with --planner racecraft)")
    parser.add_argument("--body-edges", action="store_true",
                        help="NMPCOptions.body_edges: keep the body, not only the centre, "
                             "inside the edges")
    parser.add_argument("--codegen", action="store_true",
                        help="NMPCOptions.codegen: the derivatives in compiled C (cached)")
    parser.add_argument("--reconsider", type=int,
                        help="RacecraftOptions.reconsider (with --planner racecraft; 1: every "
                             "candidate solved warm every step)")
    parser.add_argument("--corner-time", type=float,
                        help="RacecraftOptions.corner_time [s] (with --planner racecraft; 0: "
                             "the cornering rows off)")
    parser.add_argument("--pass-margin", type=float,
                        help="RacecraftOptions.pass_margin [s] (with --planner racecraft)")
    parser.add_argument("--relaxed-edge", type=float,
                        help="RacecraftOptions.relaxed_edge [m] (with --planner racecraft; 0: "
                             "the guard as soon as every candidate is dropped)")
    parser.add_argument("--no-short-follow", action="store_true",
                        help="RacecraftOptions.short_follow False: the guard instead")
    parser.add_argument("--keep-committed-sides", action="store_true",
                        help="RacecraftOptions.keep_committed_sides (with --planner racecraft)")
    parser.add_argument("--delay", action="store_true",
                        help="apply each control one step late")
    parser.add_argument("--racing", action="store_true",
                        help="add each seed's racing scenario (an opponent as fast as the ego "
                             "car that defends the inside) as scenario number COUNT")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", help="keep the records in this SQLite file (resumable)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    nmpc = {key: value for key, value in (("horizon", args.horizon),
                                          ("max_lateral_speed", args.max_lateral_speed),
                                          ("speed_margin", args.speed_margin),
                                          ("rate_weight", args.rate_weight),
                                          ("slack_weight", args.slack_weight))
            if value is not None}
    if args.body_edges:
        nmpc["body_edges"] = True
    if args.codegen:
        nmpc["codegen"] = True
    overtaking = {key: value for key, value in (("vicinity", args.vicinity),
                                                ("closing_time", args.closing_time),
                                                ("commit_time", args.commit_time))
                  if value is not None}
    racecraft = {key: value for key, value in (("candidate_max_iter", args.candidate_max_iter),
                                               ("reconsider", args.reconsider),
                                               ("corner_time", args.corner_time),
                                               ("pass_margin", args.pass_margin),
                                               ("relaxed_edge", args.relaxed_edge))
                 if value is not None}
    if args.keep_committed_sides:
        racecraft["keep_committed_sides"] = True
    if args.no_short_follow:
        racecraft["short_follow"] = False
    numbered = _specs(args, nmpc, overtaking, racecraft)

    def progress(record: dict[str, Any]) -> None:  # each record as it arrives: a log
        print(json.dumps(record, default=str), file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory() as scratch:
        out = Path(args.out) if args.out else Path(scratch) / "batch.sqlite"
        with ResultStore(out) as store:
            done = execute([spec for _, spec in numbered], store, workers=args.workers,
                           progress=False, on_record=progress)
    by_key = {r["key"]: r for r in done.records}
    rows = []
    for number, spec in numbered:
        record = dict(by_key[spec.key()])
        if record.get("error"):
            raise SystemExit(f"overtake_batch: seed {spec.seed} scenario {number}: "
                             f"{record['error']}")
        record.update(scenario=number, racing=spec.kind == "racing")
        for key in ("key", "error", "kind", "track", "index", "method", "planner",
                    "prediction", "safety", "delay", "max_time", "laps", "opponents",
                    "slide_weight", "nmpc", "overtaking", "racecraft"):
            record.pop(key, None)
        rows.append(record)
    if args.json:
        print(json.dumps(rows, indent=1, default=str))
        return
    print(f"settings: {nmpc or 'defaults'} {overtaking or ''}"
          f"{'' if args.slide_weight is None else f' slide_weight {args.slide_weight}'}"
          f"{' with the plan check' if args.safety else ''}"
          f"{'' if args.planner == 'soft' else ' racecraft planner'}"
          f"{'' if args.prediction == 'line' else ' driver prediction'}"
          f"{' one step of delay' if args.delay else ''}")
    print(f"{'seed':>4} {'sc':>3} {'race':>4} {'passed':>6} {'coll':>4} {'limit':>5} "
          f"{'corner':>6} {'viol':>4} {'fail':>4} {'closest [m]':>11} {'median [ms]':>11} "
          f"{'p95 [ms]':>8} {'wall [s]':>8}")
    for r in rows:
        print(f"{r['seed']:>4} {r['scenario']:>3} {'yes' if r['racing'] else '':>4} "
              f"{r['passed']!s:>6} {r['collisions']:>4} {r['track_limit_violations']:>5} "
              f"{r['corner_track_limit_violations']:>6} "
              f"{r['violating_plans']:>4} {r['solver_failures']:>4} {r['closest_m']:>11.2f} "
              f"{r['solve_ms_median']:>11.1f} {r['solve_ms_p95']:>8.1f} {r['wall_s']:>8.1f}")
    if len(args.seeds) > 1:
        _totals("all", rows)
    for seed in args.seeds:
        _totals(f"seed {seed}", [r for r in rows if r["seed"] == seed])


def _totals(label: str, rows: list[dict[str, Any]]) -> None:
    """One line of totals: passes of the seeded scenarios and of the racing ones, and the
    safety counts over all of them (collisions and corner-counted track-limit steps)."""
    seeded = [r for r in rows if not r["racing"]]
    racing = [r for r in rows if r["racing"]]
    worst = max((r["forecast_error"].get("lateral_max_m", 0.0) for r in rows), default=0.0)
    racing_passes = sum(r["passed"] for r in racing)
    extra = f" (racing: {racing_passes}/{len(racing)})" if racing else ""
    print(f"{label}: {sum(r['passed'] for r in seeded)}/{len(seeded)} passed{extra}, "
          f"{sum(r['collisions'] for r in rows)} collisions "
          f"({sum(r['collisions'] > 0 for r in rows)} scenarios), "
          f"{sum(r['track_limit_violations'] for r in rows)} track-limit steps "
          f"({sum(r['track_limit_violations'] > 0 for r in rows)} scenarios; "
          f"{sum(r['corner_track_limit_violations'] for r in rows)} with a corner over), "
          f"{sum(r['violating_plans'] for r in rows)} plans applied breaking their rows "
          f"or the track ({sum(r.get('edge_relaxed_steps', 0) for r in rows)} "
          f"edge-relaxed, {sum(r.get('short_follow_steps', 0) for r in rows)} short "
          f"follows), {sum(r.get('guarded_steps', 0) for r in rows)} guarded steps, "
          f"{sum(r['solver_failures'] for r in rows)} failed solves, "
          f"forecast error across <= {worst:.2f} m")


if __name__ == "__main__":
    main()
