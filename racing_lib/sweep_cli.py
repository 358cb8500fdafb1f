"""``racing-lib sweep``: a seeded scenario sweep on Dask, resumable (:mod:`racing_lib.sweep`).

    racing-lib sweep --kind passing --track road ims --seeds 0-9 --count 20
                     --out sweep.sqlite [--scheduler ADDR] [--workers N]
                     [planner options] [--json]

It prints the totals (passes, collisions, track-limit steps, failed solves, solve-time
percentiles) and the collision and track-limit rates with their exact one-sided 95 %
upper bounds; the records are in ``--out``. Run it again with the same options and it
computes only what is missing.
"""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any

from racing_lib.cli import HORIZON, MAX_TIME, SEED, CliError, Number, _add_number, _step

__all__ = ["add_parser", "cmd_sweep", "read_seeds"]

COUNT = Number("--count", whole=True, lo=1, hi=10_000)
WORKERS = Number("--workers", whole=True, lo=1, hi=1024)
LAPS = Number("--laps", whole=True, lo=1, hi=100)
OPPONENTS = Number("--opponents", whole=True, lo=1, hi=5)
_RANGE = re.compile(r"([0-9]+)-([0-9]+)")
_WHOLE = re.compile(r"[+-]?[0-9]+")
MAX_SEEDS = 100_000
# racing_lib.sweep.KINDS, repeated so that `racing-lib --help` does not import numpy
KINDS = ("passing", "slipstream", "race", "racing")


def read_seeds(tokens: list[str]) -> list[int]:
    """Seeds as written: ``0-9`` (both ends included), ``3``, or several of them, also
    joined by commas (``0,2,5-7``); sorted, each once.

    Example:
        >>> read_seeds(["0-2", "5,7"])
        [0, 1, 2, 5, 7]
    """
    seeds: set[int] = set()
    for part in (p for token in tokens for p in token.split(",") if p):
        found = _RANGE.fullmatch(part)
        if found:
            lo, hi = int(found[1]), int(found[2])
            if hi < lo or hi - lo >= MAX_SEEDS:
                raise CliError(f"--seeds: {part!r} is not a range lo-hi with lo <= hi and "
                               f"at most {MAX_SEEDS} seeds")
            seeds.update(range(lo, hi + 1))
        else:
            seeds.add(int(SEED.read(part)))
    if not seeds:
        raise CliError("--seeds: give at least one seed, e.g. 0-9")
    return sorted(seeds)


def add_parser(p: argparse.ArgumentParser) -> None:
    """The options of ``racing-lib sweep``."""
    p.add_argument("--kind", choices=KINDS, default="passing",
                   help="passing: chapter 6's seeded passing scenarios (default); "
                        "slipstream: the same car ahead at the raceline's full speed; race: "
                        "laps against seeded opponents; racing: an opponent as fast as the "
                        "ego car's ceiling, defending the inside")
    p.add_argument("--track", nargs="+", default=["road"], metavar="NAME|FILE",
                   help="built-in names or racetrack-database CSV files (default road)")
    p.add_argument("--seeds", nargs="+", default=["0"], metavar="S",
                   help="seeds: 0-9, 3, or several (default 0)")
    _add_number(p, COUNT, "passing scenarios per seed and track, 1 to 10000 (default 20)",
                default=20, metavar="K")
    p.add_argument("--out", required=True, metavar="FILE.sqlite",
                   help="the results file: created, or resumed when it holds this sweep's "
                        "records already")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler, e.g. tcp://10.0.0.1:8786 (default: a "
                        "LocalCluster on this machine)")
    _add_number(p, WORKERS, "worker processes of the LocalCluster (default: one per core)",
                metavar="N")
    p.add_argument("--method", choices=("mintime", "mincurv"), default="mintime",
                   help="the raceline's method (default mintime)")
    p.add_argument("--planner", choices=("soft", "racecraft"), default="soft",
                   help="Algorithm 1 with the soft keep-out wall (default) or with the side, "
                        "follow and terminal rows (racing_lib.racecraft)")
    p.add_argument("--prediction", choices=("line", "driver"), default="line",
                   help="forecast the opponents along the raceline (default) or with their "
                        "own driver")
    _add_number(p, HORIZON, "the NMPC's steps of 0.04 s, 2 to 100 (default 25)", metavar="N")
    _add_number(p, MAX_TIME, "simulated seconds of a passing or racing scenario (default 20)",
                metavar="S")
    _add_number(p, LAPS, "laps of a race, 1 to 100 (default 5)", metavar="K")
    _add_number(p, OPPONENTS, "opponents of a race, 1 to 5 (default 3)", metavar="M")
    p.add_argument("--retry-errors", action="store_true",
                   help="run again the scenarios stored with an error")
    p.add_argument("--racecraft", nargs="+", default=[], metavar="NAME=VALUE",
                   help="settings of the racecraft planner, fields of "
                        "racing_lib.sides.RacecraftOptions (e.g. brake_fraction=0.9 "
                        "short_follow=false)")
    for flag, text in (("--codegen", "the NMPC's derivatives in compiled C (cached)"),
                       ("--body-edges", "keep the body, not only the centre, inside the "
                                        "edges"),
                       ("--safety", "check every plan before it is applied"),
                       ("--delay", "apply each control one step late"),
                       ("--no-drafting", "no tow for any car (alpha_cd = 1)"),
                       ("--no-drafting-cost", "no drafting term C_dt in the NMPC")):
        p.add_argument(flag, action="store_true", help=text)


def read_settings(tokens: list[str], flag: str) -> dict[str, Any]:
    """``NAME=VALUE`` tokens as a dict: true/false, whole numbers and finite numbers.

    Example:
        >>> read_settings(["brake_fraction=0.9", "short_follow=false"], "--racecraft")
        {'brake_fraction': 0.9, 'short_follow': False}
    """
    settings: dict[str, Any] = {}
    for token in tokens:
        name, sep, text = token.partition("=")
        if not sep or not name.isidentifier():
            raise CliError(f"{flag}: {token!r} is not NAME=VALUE")
        if text.lower() in ("true", "false"):
            settings[name] = text.lower() == "true"
        else:
            value = Number(f"{flag} {name}", whole=False, lo=-1e12, hi=1e12).read(text)
            settings[name] = int(value) if _WHOLE.fullmatch(text) else value
    return settings


def _racecraft(args: argparse.Namespace) -> dict[str, Any]:
    """The checked ``--racecraft`` settings (only with ``--planner racecraft``)."""
    settings = read_settings(args.racecraft, "--racecraft")
    if settings and args.planner != "racecraft":
        raise CliError("--racecraft: give --planner racecraft too")
    from racing_lib.sides import RacecraftOptions

    try:
        RacecraftOptions(**settings)
    except (TypeError, ValueError) as error:
        raise CliError(f"--racecraft: {error}") from None
    return settings


def _specs(args: argparse.Namespace) -> list[Any]:
    from racing_lib.sweep import scenarios

    nmpc: dict[str, Any] = {}
    if args.horizon is not None:
        nmpc["horizon"] = args.horizon
    if args.codegen:
        nmpc["codegen"] = True
    if args.body_edges:
        nmpc["body_edges"] = True
    settings: dict[str, Any] = {"method": args.method, "planner": args.planner,
                                "prediction": args.prediction, "safety": args.safety,
                                "delay": args.delay, "nmpc": nmpc,
                                "drafting": not args.no_drafting,
                                "drafting_cost": not args.no_drafting_cost,
                                "racecraft": _racecraft(args)}
    for name in ("max_time", "laps", "opponents"):
        if getattr(args, name) is not None:
            settings[name] = getattr(args, name)
    return scenarios(args.kind, tracks=args.track, seeds=read_seeds(args.seeds),
                     count=args.count, **settings)


def cmd_sweep(args: argparse.Namespace) -> dict[str, Any]:
    """Run the sweep's missing scenarios and return its totals. The exit status is 1
    when a scenario raised (its error is stored) or was lost (it is not)."""
    from racing_lib.sweep import code_version, execute, totals
    from racing_lib.sweep_store import ResultStore

    specs = _specs(args)  # every spec checked before any work
    with ResultStore(args.out) as store, _step("sweep"):
        result = execute(specs, store, workers=args.workers, scheduler=args.scheduler,
                         progress=True, retry_errors=args.retry_errors)
    out = {"out": args.out, "computed": result.computed, "skipped": result.skipped,
           "lost": result.lost, **totals(result.records)}
    other = sum(r.get("code") not in (None, code_version()) for r in result.records)
    if other:
        print(f"racing-lib sweep: {other} of the records were computed by other code than "
              f"this racing_lib's; to compute them afresh, use another --out",
              file=sys.stderr)
    if out["errors"] or result.lost:
        print(f"racing-lib sweep: {out['errors']} scenarios raised (errors stored in "
              f"{args.out}; --retry-errors runs them again), {result.lost} lost",
              file=sys.stderr)
        args.exit_status = 1
    return out
