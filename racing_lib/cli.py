"""The ``racing-lib`` command.

Every subcommand takes ``--json`` to print one JSON object on stdout. Progress goes to
stderr. Exit status:

- 0: done.
- 2: bad input (a number out of its range, a track that cannot be read or is too large,
  an output or cache folder that cannot be written, cars that do not fit on the track):
  one line on stderr names it, before any long work (each command checks before solving).
- 1: an internal failure (a failed solve, a bug): one line naming the step, e.g.
  ``racing-lib race: raceline: internal error: RacelineError: ...``.

Never a traceback, unless ``--debug`` comes before the subcommand (Python prints it).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from racing_lib.errors import InputError, read_number
from racing_lib.params import BRAKING_MODELS

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
STARTS = ("raceline", "offset", "slow", "angle")  # racing_lib.simulation.STARTS

PROGRESS = {"raceline", "lap", "race", "bench", "sweep"}  # progress on stderr by default
# The library's size limits of a track (racing_lib.track.MAX_LENGTH_KM, MAX_POINTS),
# repeated for the help text so that `racing-lib --help` does not import numpy.
DEFAULT_MAX_TRACK_KM, DEFAULT_MAX_TRACK_POINTS = 30.0, 100_000
# bench --max-time: one control step (0.04 s) is the least that runs at all; under 25
# steps (1 s) the median and p95 of the solve times are not worth printing.
MIN_BENCH_TIME = 1.0

_WHOLE = re.compile(r"[+-]?[0-9]+")


class CliError(InputError):
    """A problem with the user's input: printed as one line, exit status 2."""


class StepError(Exception):
    """An internal failure in one step of a command: printed as one line, exit status 1.

    Attributes:
        step: the step's name, e.g. ``"raceline"``.
    """

    def __init__(self, step: str, error: BaseException) -> None:
        text = " ".join(str(error).split()) or "no message"
        super().__init__(f"{step}: internal error: {type(error).__name__}: {text}")
        self.step = step


@contextmanager
def _step(name: str) -> Iterator[None]:
    """One step of a command's work: bad input found inside passes unchanged (exit 2),
    anything else becomes a :class:`StepError` naming the step (exit 1)."""
    try:
        yield
    except InputError:
        raise
    except Exception as exc:
        raise StepError(name, exc) from exc


# ---------------------------------------------------------------------------------------
# Numeric options: read from text here rather than by argparse's int and float, which
# take full-width digits ("１２"), underscores, nan and inf.


@dataclass(frozen=True)
class Number:
    """A numeric option and its range.

    Attributes:
        flag: the option, e.g. ``"--laps"``.
        whole: an integer (else a real number).
        lo, hi: the least and largest value accepted.
        unit: put after the range in messages, e.g. ``" steps"``.
        lo_open: ``lo`` itself is refused (the value must be greater).
        field: the library's name of the setting, for messages, e.g.
            ``"RacelineOptions.slide_weight"``.
    """

    flag: str
    whole: bool
    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    field: str = ""

    @property
    def dest(self) -> str:
        """The option's attribute in argparse's namespace."""
        return self.flag.lstrip("-").replace("-", "_")

    def read(self, text: str | float) -> int | float:
        """The value of ``text`` (a default may already be a number), range-checked.

        Raises:
            CliError: not ASCII, not a (whole) number, not finite or out of range.
        """
        value = self._parse(text.strip()) if isinstance(text, str) else text
        low_ok = value > self.lo if self.lo_open else value >= self.lo
        if not (low_ok and value <= self.hi):
            low = f"greater than {_show(self.lo)} and at most" if self.lo_open else (
                f"between {_show(self.lo)} and")
            field = f" ({self.field})" if self.field else ""
            raise CliError(f"{self.flag} must be {low} {_show(self.hi)}{self.unit}{field}, "
                           f"got {text}")
        return value

    def _parse(self, text: str) -> int | float:
        try:
            value = read_number(text)  # ASCII digits, finite: as a track file's fields
        except ValueError as error:
            raise CliError(f"{self.flag} must be {str(error).removeprefix('expected ')}") from None
        if not self.whole:
            return value
        if not _WHOLE.fullmatch(text):
            raise CliError(f"{self.flag} must be a whole number, got {text!r}")
        return int(text)


def _show(value: float) -> str:
    """A bound as people write it: 4294967295 rather than 4.29497e+09, 1.2, 0."""
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def _add_number(p: argparse.ArgumentParser, spec: Number, help_text: str,
                default: int | float | None = None, **kwargs: Any) -> None:
    """Add a numeric option, read and checked by :func:`_read_numbers` after parsing."""
    p.add_argument(spec.flag, default=default, help=help_text, **kwargs)
    numbers = p.get_default("numbers") or ()
    p.set_defaults(numbers=(*numbers, spec))


def _read_numbers(args: argparse.Namespace) -> None:
    """Replace the text of every numeric option by its checked value."""
    for spec in getattr(args, "numbers", ()) or ():
        raw = getattr(args, spec.dest)
        if raw is None:
            continue
        value = [spec.read(r) for r in raw] if isinstance(raw, list) else spec.read(raw)
        setattr(args, spec.dest, value)


LAPS = Number("--laps", whole=True, lo=1, hi=100)
OPPONENTS = Number("--opponents", whole=True, lo=0, hi=5)
SEED = Number("--seed", whole=True, lo=0, hi=2**32 - 1)
HORIZON = Number("--horizon", whole=True, lo=2, hi=100, unit=" steps")
SLIDE_WEIGHT = Number("--slide-weight", whole=False, lo=0.0, hi=100.0, unit=" s/(m/s)^2",
                      field="RacelineOptions.slide_weight")
OPPONENT_SPEED = Number("--opponent-speed", whole=False, lo=0.0, hi=1.2, lo_open=True)
MAX_TIME = Number("--max-time", whole=False, lo=MIN_BENCH_TIME, hi=3600.0, unit=" s")
REPEAT = Number("--repeat", whole=True, lo=1, hi=20)
MAX_TRACK_KM = Number("--max-track-km", whole=False, lo=0.0, hi=1000.0, unit=" km",
                      lo_open=True)
MAX_TRACK_POINTS = Number("--max-track-points", whole=True, lo=4, hi=10_000_000)


# ---------------------------------------------------------------------------------------
# Checks of the input that come before any long work.


def _load_track(args: argparse.Namespace) -> Any:
    """The track of ``--track`` within ``--max-track-km`` and ``--max-track-points``."""
    from racing_lib.track import load

    limits = {"max_length_km": args.max_track_km, "max_points": args.max_track_points}
    with _step("track"):  # a TrackError is bad input (exit 2), anything else a bug
        return load(args.track, **{k: v for k, v in limits.items() if v is not None})


def _check_width(track: Any, car: Any, options: Any = None) -> None:
    """Refuse a track too narrow for the car and the raceline's margins, before the solve."""
    from racing_lib.raceline import RacelineError, RacelineOptions, track_limits

    try:
        track_limits(track, car, options or RacelineOptions())
    except RacelineError as error:
        raise CliError(f"--track {track.name}: {error}") from error


def _writable_folder(folder: Path, what: str) -> None:
    """Refuse a folder that is missing, not a folder or not writable; ``what`` names it."""
    if not folder.exists():
        raise CliError(f"{what}: the folder {folder} does not exist")
    if not folder.is_dir():
        raise CliError(f"{what}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise CliError(f"{what}: the folder {folder} is not writable")


def _check_output(flag: str, path: str | None) -> None:
    """Refuse an output path that could not be written, before the work that fills it."""
    if path is None:
        return
    target = Path(path)
    if not path.strip():
        raise CliError(f"{flag}: expected a file name, got an empty path")
    if target.is_dir():
        raise CliError(f"{flag} {path}: is a folder, expected a file name")
    _writable_folder(target.parent, f"{flag} {path}")
    if target.exists() and not os.access(target, os.W_OK):
        raise CliError(f"{flag} {path}: the file is not writable")


def _check_cache() -> None:
    """Refuse a cache folder ($RACING_LIB_CACHE) that could not be written: racelines and
    generated solvers are written there after their work."""
    from racing_lib import cache

    try:
        cache.check_writable()
    except cache.CacheError as error:
        hint = " ($RACING_LIB_CACHE)" if os.environ.get("RACING_LIB_CACHE") else ""
        raise CliError(f"{error}{hint}") from error


def _raceline_options(args: argparse.Namespace) -> Any:
    """The raceline's settings from ``--slide-weight`` (the library's defaults else)."""
    from racing_lib.raceline import RacelineOptions

    if args.slide_weight is None:
        return RacelineOptions()
    try:
        return RacelineOptions(slide_weight=args.slide_weight)
    except ValueError as error:
        raise CliError(f"--slide-weight: {error}") from error


def _opponents(args: argparse.Namespace, track: Any, car: Any) -> list[Any]:
    """The seeded opponents, with ``--opponent-speed``, checked to fit on the track."""
    from dataclasses import replace

    from racing_lib.simulation import GridError, check_grid, seeded_opponents

    specs = seeded_opponents(args.opponents, args.seed)
    speeds = args.opponent_speed
    if speeds is not None:
        if len(speeds) not in (1, len(specs)):
            raise CliError(f"--opponent-speed gives {len(speeds)} fractions for "
                           f"{len(specs)} opponents: give one for all or one each")
        speeds = speeds * len(specs) if len(speeds) == 1 else speeds
        specs = [replace(s, speed_fraction=f) for s, f in zip(specs, speeds, strict=True)]
    try:
        # Against the centreline's length: the raceline is not known yet; race() checks
        # again against the raceline's own.
        check_grid(specs, track.length, car)
    except GridError as error:
        raise CliError(f"--opponents {args.opponents} on --track {track.name}: "
                       f"{str(error).removeprefix('race: ')}") from error
    return specs


# ---------------------------------------------------------------------------------------
# The subcommands: checks first, then the steps of the work.


def _emit(result: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(result, sort_keys=True))
        return
    width = max(len(k) for k in result)
    for key, value in result.items():
        text = f"{value:.6g}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {text}")


def cmd_track(args: argparse.Namespace) -> dict[str, Any]:
    """Length, minimum radius and width range of a track."""
    track = _load_track(args)
    with _step("track"):
        w_min, w_max = track.width_range
        return {
            "track": track.name,
            "length_m": round(float(track.length), 3),
            "min_radius_m": round(float(track.min_radius), 3),
            "width_min_m": round(float(w_min), 3),
            "width_max_m": round(float(w_max), 3),
            "points": int(len(track.x)),
        }


def _car(args: argparse.Namespace) -> Any:
    """The AV-21 with the longitudinal model of --braking."""
    from racing_lib.params import av21

    return av21().with_(braking=args.braking)


def cmd_raceline(args: argparse.Namespace) -> dict[str, Any]:
    """Compute (or read from the cache) the raceline; progress goes to stderr."""
    from racing_lib.raceline import optimise

    options = _raceline_options(args)
    _check_output("--out", args.out)
    if not args.no_cache:
        _check_cache()
    track = _load_track(args)
    car = _car(args)
    _check_width(track, car, options)
    with _step("raceline"):
        line = optimise(track, car, method=args.method, options=options,
                        cache=not args.no_cache, progress=True)
    if args.out:
        with _step("writing --out"):
            line.to_csv(args.out)
    result = {
        "track": track.name,
        "braking": car.braking,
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
    from racing_lib.raceline import optimise
    from racing_lib.simulation import drive_laps, named_start

    options = NMPCOptions(cost=args.cost)
    _check_cache()
    track = _load_track(args)
    car = _car(args)
    _check_width(track, car)
    with _step("raceline"):
        line = optimise(track, car, method=args.raceline, progress=True)
    with _step("laps"):
        log = drive_laps(line, track, car, laps=args.laps, options=options,
                         x0=named_start(line, track, car, args.start), progress=True)
        if log.laps_completed < args.laps:
            raise RuntimeError(f"the car completed {log.laps_completed} of {args.laps} laps "
                               f"({log.summary()['solver_failures']} solver failures)")
        return {"track": track.name, "braking": car.braking, "cost": args.cost,
                "start": args.start,
                "raceline_lap_time_s": round(line.lap_time, 3), **log.summary(),
                "max_lateral_error_m": round(log.max_lateral_error(line), 3),
                "planner_build_s": round(log.extra["planner_build_s"], 2)}


def cmd_race(args: argparse.Namespace) -> dict[str, Any]:
    """The ego car against seeded opponents; a progress bar on stderr."""
    from racing_lib.costs import CostWeights
    from racing_lib.nmpc import NMPCOptions
    from racing_lib.raceline import optimise
    from racing_lib.safety import SafetyOptions
    from racing_lib.sides import RacecraftOptions
    from racing_lib.simulation import race

    if args.safety and args.planner == "racecraft":
        raise CliError("--safety checks the plans of --planner soft; racecraft has its rows")
    raceline_options = _raceline_options(args)
    weights = CostWeights(k_dt=0.0) if args.no_drafting_cost else CostWeights()
    options = NMPCOptions(weights=weights, max_opponents=min(max(args.opponents, 1), 3),
                          codegen=args.codegen, horizon=args.horizon,
                          body_edges=args.body_edges)
    _check_output("--animate", args.animate)
    _check_cache()
    track = _load_track(args)
    car = _car(args)
    _check_width(track, car, raceline_options)
    opponents = _opponents(args, track, car)
    with _step("raceline"):
        line = optimise(track, car, options=raceline_options, progress=True)
    with _step("race"):
        log = race(line, track, car, opponents, laps=args.laps, options=options,
                   progress=True, safety=SafetyOptions() if args.safety else None,
                   racecraft=RacecraftOptions() if args.planner == "racecraft" else None,
                   prediction=args.prediction, delay=args.delay)
        result = {"track": track.name, "braking": car.braking, "laps": args.laps,
                  "opponents": args.opponents,
                  "seed": args.seed, "drafting_cost": not args.no_drafting_cost,
                  "codegen": args.codegen, "horizon_s": round(options.horizon * options.dt, 3),
                  "safety": args.safety, "planner": args.planner,
                  "prediction": args.prediction, "delay": args.delay,
                  "body_edges": args.body_edges, **log.summary(),
                  "planner_build_s": round(log.extra["planner_build_s"], 1)}
    if args.safety:
        result["brake_steps"] = int(log.extra["brake_steps"])
    if args.animate:
        from racing_lib.plotting import race_html

        with _step("writing --animate"), open(args.animate, "w", encoding="utf-8") as out:
            out.write(race_html(log, track, title=f"{track.name}: {args.laps} laps"))
        result["animation"] = args.animate
    return result


def cmd_bench(args: argparse.Namespace) -> dict[str, Any]:
    """Solve-time figures of each solver configuration on the same closed-loop lap."""
    from racing_lib.bench import CONFIGS, run
    from racing_lib.params import av21

    configs = tuple(args.configs or CONFIGS)  # by default every configuration
    unknown = [c for c in configs if c not in CONFIGS]
    if unknown:
        raise CliError(f"--configs: unknown configuration(s) {', '.join(unknown)}; known: "
                       f"{', '.join(CONFIGS)}")
    _check_cache()
    track = _load_track(args)
    _check_width(track, av21())
    with _step("bench"):
        return run(configs, track, args.max_time, progress=True, repeat=args.repeat or 1)


# ---------------------------------------------------------------------------------------
# The parser.


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (no usage block), exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _add_track_options(p: argparse.ArgumentParser, required: bool = True) -> None:
    """``--track`` and the size limits of a track read from a file."""
    if required:
        p.add_argument("--track", required=True, metavar="NAME|FILE",
                       help="built-in name (ims, road) or a racetrack-database CSV file")
    else:
        p.add_argument("--track", default="road", metavar="NAME|FILE",
                       help="built-in name or a racetrack-database CSV file (default road)")
    _add_number(p, MAX_TRACK_KM, f"refuse a track longer than this [km] (default "
                f"{DEFAULT_MAX_TRACK_KM:g}: the raceline's solve grows with the length)",
                metavar="KM")
    _add_number(p, MAX_TRACK_POINTS, f"refuse a track of more points: CSV rows or samples (default "
                f"{DEFAULT_MAX_TRACK_POINTS})", metavar="N")


def _add_subcommands(sub: Any) -> None:
    def add(name: str, help_text: str, func: Callable[[argparse.Namespace], dict[str, Any]]
            ) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        p.set_defaults(func=func, numbers=())
        if name in ("raceline", "lap", "race"):
            p.add_argument("--braking", choices=BRAKING_MODELS, default=BRAKING_MODELS[0],
                           help="tyres: brakes and combined slip (default); paper: Eq. 1 "
                                "as printed, braking through the drivetrain term")
        return p

    p = add("track", "describe a track: length, minimum radius, width range", cmd_track)
    _add_track_options(p)

    p = add("raceline", "compute the time-optimal raceline", cmd_raceline)
    _add_track_options(p)
    p.add_argument("--method", choices=("mintime", "mincurv"), default="mintime")
    p.add_argument("--out", metavar="FILE.csv", help="write the raceline as CSV")
    p.add_argument("--no-cache", action="store_true", help="recompute even if cached")
    slide_help = ("weight of the lap's mean squared lateral speed in the minimum-time "
                  "cost [s/(m/s)^2], 0 to 100 (default: RacelineOptions.slide_weight, 0, "
                  "the plain minimum lap time)")
    _add_number(p, SLIDE_WEIGHT, slide_help, metavar="W")

    p = add("lap", "drive closed-loop laps with the NMPC", cmd_lap)
    _add_track_options(p)
    p.add_argument("--cost", choices=("paper", "contouring"), default="paper",
                   help="the paper's progress term or the contouring baseline")
    _add_number(p, LAPS, "laps to drive, 1 to 100", default=1, metavar="K")
    p.add_argument("--start", choices=STARTS, default="raceline",
                   help="where the car starts: on the raceline, beside it, slow or at an "
                        "angle (see racing_lib.simulation.named_start)")
    p.add_argument("--raceline", choices=("mintime", "mincurv"), default="mintime",
                   help="the reference line")

    p = add("race", "race against opponents", cmd_race)
    _add_track_options(p)
    _add_number(p, LAPS, "laps of the ego car, 1 to 100", required=True, metavar="K")
    _add_number(p, OPPONENTS, "seeded opponents, 0 to 5 (they must fit on the track: "
                "racing_lib.simulation.check_grid)", required=True, metavar="M")
    _add_number(p, SEED, "seed of the opponents' gaps, speeds and lines, 0 to 2^32 - 1",
                default=0, metavar="S")
    _add_number(p, OPPONENT_SPEED, "the opponents' fractions of the raceline's speed, in "
                "(0, 1.2]: one for all or one per opponent (default: seeded, 0.80 to 0.92)",
                nargs="+", metavar="F")
    p.add_argument("--no-drafting-cost", action="store_true")
    _add_number(p, SLIDE_WEIGHT, slide_help, metavar="W")
    p.add_argument("--animate", metavar="race.html")
    p.add_argument("--codegen", action="store_true",
                   help="compile the NMPC's derivatives to C with gcc first (minutes, once; "
                        "cached), then solve about twice as fast")
    _add_number(p, HORIZON, "the NMPC's steps of 0.04 s, 2 to 100 (default 25: the paper's "
                "one second)", default=25, metavar="N")
    p.add_argument("--safety", action="store_true",
                   help="check every plan before it is applied and brake when none passes "
                        "(racing_lib.safety; ours, off by default); adds brake_steps")
    p.add_argument("--planner", choices=("soft", "racecraft"), default="soft",
                   help="Algorithm 1 with the soft keep-out wall (default) or with the side, "
                        "follow and terminal rows (racing_lib.racecraft, ours)")
    p.add_argument("--prediction", choices=("line", "driver"), default="line",
                   help="forecast the opponents along the raceline (default) or with their "
                        "own driver (racing_lib.forecast)")
    p.add_argument("--delay", action="store_true",
                   help="apply each control one step late, planned from the predicted state")
    p.add_argument("--body-edges", action="store_true",
                   help="keep the body, not only the centre, inside the edges")

    from racing_lib import sweep_cli  # its own module: cli.py keeps under 600 lines
    sweep_cli.add_parser(add("sweep", "race many seeded scenarios on Dask, each record "
                             "stored as it finishes (resumable)", sweep_cli.cmd_sweep))

    p = add("bench", "print solve-time figures of each solver configuration", cmd_bench)
    p.add_argument("--configs", nargs="+", default=None,
                   help="configurations (default: all of racing_lib.bench.CONFIGS; early: "
                        "generated, stopping at IPOPT's first acceptable iterate; "
                        "racecraft: early with the racecraft planner; rti: the real-time "
                        "iteration, one QP per step)")
    _add_track_options(p, required=False)
    _add_number(p, MAX_TIME, f"stop each run after this many simulated seconds, "
                f"{MIN_BENCH_TIME:g} to 3600 (default: when the lap is done)", metavar="S")
    _add_number(p, REPEAT, "runs of each configuration, in turn, 1 to 20; the figures are "
                "their median, each run's under 'repeats' (default 1)", metavar="N")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="racing-lib",
        description="Local NMPC on a global optimised path for autonomous racing.",
    )
    parser.add_argument("--verbose", "-v", action="store_true", help="log progress to stderr")
    parser.add_argument("--debug", action="store_true",
                        help="on an error, raise it again so that Python prints the traceback")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_subcommands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``racing-lib``; returns the exit status (0, 1 or 2, see above)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)  # its errors: one line, exit status 2
    except SystemExit as stop:  # --help, or an error already printed
        return stop.code if isinstance(stop.code, int) else EXIT_BAD_INPUT
    # Progress and warnings of the library go to stderr; stdout keeps the result alone.
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("racing-lib: %(message)s"))
    library_log = logging.getLogger("racing_lib")
    library_log.addHandler(handler)
    library_log.setLevel(logging.INFO if args.verbose or args.command in PROGRESS
                         else logging.WARNING)
    try:
        _read_numbers(args)
        result = args.func(args)
    except KeyboardInterrupt:
        print(f"racing-lib {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if args.debug:
            raise
        return _report(args.command, exc)
    finally:
        library_log.removeHandler(handler)
    _emit(result, args.json)
    return getattr(args, "exit_status", EXIT_OK)  # a command's own status (sweep's errors)


def _report(command: str, exc: Exception) -> int:
    """Print one line for an error and return the exit status: 2 for bad input (raised by
    a check before the work, or the library's InputError), 1 for anything else."""
    message = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, StepError):
        print(f"racing-lib {command}: {message}", file=sys.stderr)
        return EXIT_INTERNAL
    if isinstance(exc, ValueError):  # CliError, TrackError, GridError or a check's own
        print(f"racing-lib {command}: error: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"racing-lib {command}: setup: internal error: {type(exc).__name__}: {message}",
          file=sys.stderr)
    return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
