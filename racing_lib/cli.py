"""The ``racing-lib`` command.

Every subcommand takes ``--json`` to print one JSON object on stdout. Bad input (a track
file with a broken row, an unknown name, a non-physical parameter) exits with status 2 and
one line on stderr that names the problem; never a traceback. Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence
from typing import Any

EXIT_OK, EXIT_BAD_INPUT = 0, 2
STARTS = ("raceline", "offset", "slow", "angle")  # racing_lib.simulation.STARTS

# Subcommands that report their progress on stderr by default.
PROGRESS = {"raceline", "lap", "race", "bench"}


class CliError(Exception):
    """A problem with the user's input: printed as one line, exit status 2."""


def _emit(result: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(result, sort_keys=True))
        return
    width = max(len(k) for k in result)
    for key, value in result.items():
        text = f"{value:.6g}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {text}")


def _load_track(spec: str) -> Any:
    from racing_lib.track import load

    return load(spec)  # TrackError is a ValueError: reported by main()


def cmd_track(args: argparse.Namespace) -> dict[str, Any]:
    """Length, minimum radius and width range of a track."""
    track = _load_track(args.track)
    w_min, w_max = track.width_range
    return {
        "track": track.name,
        "length_m": round(float(track.length), 3),
        "min_radius_m": round(float(track.min_radius), 3),
        "width_min_m": round(float(w_min), 3),
        "width_max_m": round(float(w_max), 3),
        "points": int(len(track.x)),
    }


def _raceline_options(args: argparse.Namespace) -> Any:
    """The raceline's settings from ``--slide-weight`` (the library's defaults else)."""
    from racing_lib.raceline import RacelineOptions

    if args.slide_weight is None:
        return RacelineOptions()
    try:
        return RacelineOptions(slide_weight=args.slide_weight)
    except ValueError as error:
        raise CliError(f"--slide-weight: {error}") from error


def cmd_raceline(args: argparse.Namespace) -> dict[str, Any]:
    """Compute (or read from the cache) the raceline; progress goes to stderr."""
    from racing_lib.raceline import optimise

    options = _raceline_options(args)
    track = _load_track(args.track)
    line = optimise(track, method=args.method, options=options, cache=not args.no_cache,
                    progress=True)
    if args.out:
        line.to_csv(args.out)
    result = {
        "track": track.name,
        "method": line.method,
        "lap_time_s": round(line.lap_time, 4),
        "centreline_lap_time_s": round(line.centreline_lap_time, 4),
        "compute_s": round(line.compute_s, 3),
        "length_m": round(line.length, 3),
        "v_max_mps": round(float(line.speed.max()), 4),
        "v_min_mps": round(float(line.speed.min()), 4),
        "points": len(line),
    }
    if args.out:
        result["out"] = args.out
    return result


def cmd_lap(args: argparse.Namespace) -> dict[str, Any]:
    """Closed-loop laps with the NMPC on the raceline; a progress bar on stderr."""
    from racing_lib.nmpc import NMPCOptions
    from racing_lib.params import av21
    from racing_lib.raceline import optimise
    from racing_lib.simulation import drive_laps, named_start

    if args.laps < 1:
        raise CliError(f"--laps must be at least 1, got {args.laps}")
    track = _load_track(args.track)
    car = av21()
    line = optimise(track, car, method=args.raceline, progress=True)
    log = drive_laps(line, track, car, laps=args.laps, options=NMPCOptions(cost=args.cost),
                     x0=named_start(line, track, car, args.start), progress=True)
    if log.laps_completed < args.laps:
        raise RuntimeError(f"the car completed {log.laps_completed} of {args.laps} laps "
                           f"({log.summary()['solver_failures']} solver failures)")
    result = {"track": track.name, "cost": args.cost, "start": args.start,
              "raceline_lap_time_s": round(line.lap_time, 3), **log.summary(),
              "max_lateral_error_m": round(log.max_lateral_error(line), 3),
              "planner_build_s": round(log.extra["planner_build_s"], 2)}
    return result


def cmd_race(args: argparse.Namespace) -> dict[str, Any]:
    """The ego car against seeded opponents; a progress bar on stderr."""
    from racing_lib.costs import CostWeights
    from racing_lib.nmpc import NMPCOptions
    from racing_lib.params import av21
    from racing_lib.raceline import optimise
    from racing_lib.safety import SafetyOptions
    from racing_lib.simulation import race, seeded_opponents

    if args.laps < 1:
        raise CliError(f"--laps must be at least 1, got {args.laps}")
    if not 0 <= args.opponents <= 5:
        raise CliError(f"--opponents must be between 0 and 5, got {args.opponents}")
    if not 2 <= args.horizon <= 100:
        raise CliError(f"--horizon must be between 2 and 100 steps, got {args.horizon}")
    raceline_options = _raceline_options(args)
    track = _load_track(args.track)
    car = av21()
    line = optimise(track, car, options=raceline_options, progress=True)
    weights = CostWeights(k_dt=0.0) if args.no_drafting_cost else CostWeights()
    options = NMPCOptions(weights=weights, max_opponents=min(max(args.opponents, 1), 3),
                          codegen=args.codegen, horizon=args.horizon)
    log = race(line, track, car, seeded_opponents(args.opponents, args.seed), laps=args.laps,
               options=options, progress=True,
               safety=SafetyOptions() if args.safety else None)
    result = {"track": track.name, "laps": args.laps, "opponents": args.opponents,
              "seed": args.seed, "drafting_cost": not args.no_drafting_cost,
              "codegen": args.codegen, "horizon_s": round(options.horizon * options.dt, 3),
              "safety": args.safety, **log.summary(),
              "planner_build_s": round(log.extra["planner_build_s"], 1)}
    if args.safety:
        result["brake_steps"] = int(log.extra["brake_steps"])
    if args.animate:
        from racing_lib.plotting import race_html

        with open(args.animate, "w", encoding="utf-8") as out:
            out.write(race_html(log, track, title=f"{track.name}: {args.laps} laps"))
        result["animation"] = args.animate
    return result


def cmd_bench(args: argparse.Namespace) -> dict[str, Any]:
    """Solve-time figures of each solver configuration on the same closed-loop lap."""
    from racing_lib.bench import CONFIGS, run

    configs = tuple(args.configs or CONFIGS)  # by default every configuration
    return run(configs, args.track, args.max_time, progress=True)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="racing-lib",
        description="Local NMPC on a global optimised path for autonomous racing.",
    )
    parser.add_argument("--verbose", "-v", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, help_text: str, func: Callable[[argparse.Namespace], dict[str, Any]]
            ) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        p.set_defaults(func=func)
        return p

    p = add("track", "describe a track: length, minimum radius, width range", cmd_track)
    p.add_argument("--track", required=True, metavar="NAME|FILE",
                   help="built-in name (ims, road) or a racetrack-database CSV file")

    p = add("raceline", "compute the time-optimal raceline", cmd_raceline)
    p.add_argument("--track", required=True, metavar="NAME|FILE")
    p.add_argument("--method", choices=("mintime", "mincurv"), default="mintime")
    p.add_argument("--out", metavar="FILE.csv", help="write the raceline as CSV")
    p.add_argument("--no-cache", action="store_true", help="recompute even if cached")
    slide_help = ("weight of the lap's mean squared lateral speed in the minimum-time "
                  "cost [s/(m/s)^2] (default: RacelineOptions.slide_weight, 0, the "
                  "plain minimum lap time)")
    p.add_argument("--slide-weight", type=float, metavar="W", help=slide_help)

    p = add("lap", "drive closed-loop laps with the NMPC", cmd_lap)
    p.add_argument("--track", required=True, metavar="NAME|FILE")
    p.add_argument("--cost", choices=("paper", "contouring"), default="paper",
                   help="the paper's progress term or the contouring baseline")
    p.add_argument("--laps", type=int, default=1)
    p.add_argument("--start", choices=STARTS, default="raceline",
                   help="where the car starts: on the raceline, beside it, slow or at an "
                        "angle (see racing_lib.simulation.named_start)")
    p.add_argument("--raceline", choices=("mintime", "mincurv"), default="mintime",
                   help="the reference line")

    p = add("race", "race against opponents", cmd_race)
    p.add_argument("--track", required=True, metavar="NAME|FILE")
    p.add_argument("--laps", type=int, required=True)
    p.add_argument("--opponents", type=int, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-drafting-cost", action="store_true")
    p.add_argument("--slide-weight", type=float, metavar="W", help=slide_help)
    p.add_argument("--animate", metavar="race.html")
    p.add_argument("--codegen", action="store_true",
                   help="compile the NMPC's derivatives to C with gcc first (minutes, once; "
                        "cached), then solve about twice as fast")
    p.add_argument("--horizon", type=int, default=25, metavar="N",
                   help="the NMPC's steps of 0.04 s (default 25: the paper's one second)")
    p.add_argument("--safety", action="store_true",
                   help="check every plan before it is applied and brake when none passes "
                        "(racing_lib.safety; ours, off by default); adds brake_steps")

    p = add("bench", "print solve-time figures of each solver configuration", cmd_bench)
    p.add_argument("--configs", nargs="+", default=None,
                   help="configurations (default: all of racing_lib.bench.CONFIGS; early: "
                        "generated, stopping at IPOPT's first acceptable iterate; rti: the "
                        "real-time iteration, one QP per step)")
    p.add_argument("--track", default="road", metavar="NAME|FILE")
    p.add_argument("--max-time", type=float, default=None,
                   help="stop each run after this many simulated seconds")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``racing-lib``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)  # argparse itself exits 2 with a usage line
    # Progress and warnings of the library go to stderr; stdout keeps the result alone.
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("racing-lib: %(message)s"))
    library_log = logging.getLogger("racing_lib")
    library_log.addHandler(handler)
    library_log.setLevel(logging.INFO if args.verbose or args.command in PROGRESS
                         else logging.WARNING)
    try:
        result = args.func(args)
    except (CliError, ValueError, OSError, RuntimeError) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"racing-lib {args.command}: error: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        library_log.removeHandler(handler)
    _emit(result, args.json)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
