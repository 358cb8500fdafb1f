"""Scenario sweeps: many seeded races on Dask, each record stored the moment it finishes.

How safe and how good a planner is becomes a number only over many seeded scenarios:
zero collisions in 20 leaves a one-sided 95 % upper bound of 14 % on the true rate, zero
in 300 brings it to 1 % (:func:`upper_bound`). A sweep is

1. a list of :class:`ScenarioSpec` (what to race, with which planner), each hashed into
   a stable :meth:`ScenarioSpec.key`;
2. :func:`run` of each spec on a ``dask.distributed`` cluster: by default a
   ``LocalCluster`` of single-threaded worker processes, one per core; or an existing
   cluster by its scheduler's address;
3. a :class:`~racing_lib.sweep_store.ResultStore` that gets each record as it arrives,
   so that a sweep that is interrupted, killed or run again resumes where it stopped and
   never computes a finished key twice.

Each worker process keeps what it built (the track, the raceline, the planner's NLPs and
their compiled code) for every later scenario with the same settings; each scenario
still gets a planner of its own state (:class:`~racing_lib.overtaking.OvertakingPlanner`'s
``share``). A worker that dies has its scenarios rescheduled by Dask; a scenario that
raises is stored with its error, and the sweep goes on.

Example:
    >>> specs = scenarios("passing", tracks=["road"], seeds=[0, 1], count=2)
    >>> [(s.seed, s.index) for s in specs]
    [(0, 0), (0, 1), (1, 0), (1, 1)]
    >>> upper_bound(0, 300) < 0.01
    True
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import sys
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable
from contextlib import ExitStack
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from racing_lib.errors import InputError
from racing_lib.sweep_store import ResultStore

__all__ = ["KINDS", "ScenarioSpec", "SweepError", "SweepResult", "execute", "run",
           "scenarios", "totals", "upper_bound"]

log = logging.getLogger(__name__)

#: What a scenario races: ``passing``, one of chapter 6's seeded passing manoeuvres
#: (:func:`racing_lib.simulation.overtake_scenarios`); ``slipstream``, the same car ahead
#: at the raceline's full speed (:func:`~racing_lib.simulation.slipstream_scenario`);
#: ``race``, laps against seeded opponents (:func:`~racing_lib.simulation.seeded_opponents`);
#: ``racing``, the seed's opponent as fast as the ego car's ceiling that defends the inside
#: (:func:`~racing_lib.simulation.racing_scenario`).
KINDS = ("passing", "slipstream", "race", "racing")
PLANNERS = ("soft", "racecraft")
PREDICTIONS = ("line", "driver")
#: In every key: bump it when a spec's default changes what a scenario does.
SPEC_VERSION = 1
#: Settings each worker keeps built, least recently used dropped first.
CONTEXTS_KEPT = 4


class SweepError(InputError):
    """A sweep cannot start: a bad spec or a scheduler that does not answer."""


def _fields(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


@dataclass(frozen=True)
class ScenarioSpec:
    """One scenario of a sweep: what is raced and with which planner.

    Attributes:
        kind: one of :data:`KINDS` (default ``"passing"``).
        track: a built-in track's name or a CSV file's path (default ``"road"``).
        seed: the scenario batch's seed (default 0).
        index: the scenario's index in its seed's batch; 0 for ``racing`` and ``race``.
        method: the raceline's method, ``"mintime"`` or ``"mincurv"`` (default mintime).
        planner: ``"soft"`` (Algorithm 1 with the soft keep-out wall, the default) or
            ``"racecraft"`` (:mod:`racing_lib.racecraft`).
        prediction: the opponents' forecast, ``"line"`` (default) or ``"driver"``.
        safety: check every plan (:mod:`racing_lib.safety`; default False).
        delay: apply each control one step late (default False).
        max_time: simulated time of a passing or racing scenario [s] (default 20).
        laps: the ego car's laps in a ``race`` (default 5).
        opponents: seeded opponents in a ``race``, 1 to 5 (default 3).
        slide_weight: the raceline's ``RacelineOptions.slide_weight`` (default None:
            the library's default).
        drafting: every car feels the tow of the car ahead (default True; False:
            alpha_cd = 1 for all).
        drafting_cost: the NMPC's drafting term C_dt (default True; False: k_dt = 0).
        nmpc, overtaking, racecraft: fields of :class:`~racing_lib.nmpc.NMPCOptions`,
            :class:`~racing_lib.overtaking.OvertakingOptions` and
            :class:`~racing_lib.sides.RacecraftOptions` that differ from their defaults
            (passing and racing scenarios hold one opponent: ``max_opponents`` 1).
    """

    kind: str = "passing"
    track: str = "road"
    seed: int = 0
    index: int = 0
    method: str = "mintime"
    planner: str = "soft"
    prediction: str = "line"
    safety: bool = False
    delay: bool = False
    max_time: float = 20.0
    laps: int = 5
    opponents: int = 3
    slide_weight: float | None = None
    drafting: bool = True
    drafting_cost: bool = True
    nmpc: dict[str, Any] = field(default_factory=dict)
    overtaking: dict[str, Any] = field(default_factory=dict)
    racecraft: dict[str, Any] = field(default_factory=dict)

    def check(self) -> None:
        """Raise :class:`SweepError` (one line) for a spec that cannot run."""
        from racing_lib.nmpc import NMPCOptions
        from racing_lib.overtaking import OvertakingOptions
        from racing_lib.sides import RacecraftOptions

        choices = (("kind", KINDS), ("planner", PLANNERS), ("prediction", PREDICTIONS),
                   ("method", ("mintime", "mincurv")))
        for name, allowed in choices:
            if getattr(self, name) not in allowed:
                raise SweepError(f"scenario {name} must be one of {', '.join(allowed)}, "
                                 f"got {getattr(self, name)!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise SweepError(f"scenario seed must be a whole number >= 0, got {self.seed!r}")
        if not (isinstance(self.index, int) and self.index >= 0):
            raise SweepError(f"scenario index must be a whole number >= 0, got {self.index!r}")
        if self.kind != "passing" and self.index != 0:
            raise SweepError(f"a {self.kind} scenario has one per seed: index 0, "
                             f"got {self.index}")
        if not 0 < self.max_time <= 3600:
            raise SweepError(f"max_time must be in (0, 3600] s, got {self.max_time}")
        if self.kind == "race" and not (1 <= self.laps <= 100 and 1 <= self.opponents <= 5):
            raise SweepError(f"a race needs 1 to 100 laps and 1 to 5 opponents, got "
                             f"{self.laps} laps and {self.opponents} opponents")
        for name, cls in (("nmpc", NMPCOptions), ("overtaking", OvertakingOptions),
                          ("racecraft", RacecraftOptions)):
            unknown = sorted(set(getattr(self, name)) - _fields(cls))
            if unknown:
                raise SweepError(f"scenario {name} settings: {', '.join(unknown)} not a "
                                 f"field of {cls.__name__}")
        _track_identity(self.track)

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain JSON values."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ScenarioSpec:
        """The spec of :meth:`to_dict`'s values."""
        return cls(**{k: v for k, v in values.items() if k in _fields(cls)})

    def key(self) -> str:
        """A stable hash of what decides the scenario's outcome: the fields that differ
        from their defaults (a CSV track by its content), :data:`SPEC_VERSION` and the
        versions of racing_lib, CasADi, NumPy and SciPy. A field added later with a
        default that keeps the old behaviour leaves the stored keys as they were."""
        from racing_lib.cache import versions

        defaults = ScenarioSpec()
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                  if getattr(self, f.name) != getattr(defaults, f.name)}
        values["track"] = _track_identity(self.track)
        text = json.dumps({"spec": values, "format": SPEC_VERSION, "versions": versions()},
                          sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    def settings_key(self) -> str:
        """The hash of what a worker builds for this spec (track, raceline, planner)."""
        values = {k: getattr(self, k) for k in ("method", "planner", "slide_weight", "nmpc",
                                                 "overtaking", "racecraft", "drafting_cost")}
        values["track"] = _track_identity(self.track)
        values["one_opponent"] = self.kind != "race"
        return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()


def _track_identity(track: str) -> str:
    """A built-in track by its name, a CSV file by the SHA-256 of its bytes."""
    from racing_lib.track import builtin_tracks

    if track.strip().lower() in builtin_tracks():
        return track.strip().lower()
    path = Path(track)
    if not path.is_file():
        raise SweepError(f"no built-in track or file named {track!r}; built-in tracks: "
                         f"{', '.join(builtin_tracks())}")
    return "sha256:" + hashlib.sha256(path.read_bytes()).hexdigest()


def scenarios(kind: str = "passing", tracks: Iterable[str] = ("road",),
              seeds: Iterable[int] = (0,), count: int = 20, **settings: Any
              ) -> list[ScenarioSpec]:
    """The specs of a sweep: ``count`` scenarios (indices 0 to count - 1; one for the
    ``racing`` and ``race`` kinds) of each seed on each track, with ``settings`` (the
    other fields of :class:`ScenarioSpec`) for all of them; each spec is checked."""
    if count < 1:
        raise SweepError(f"count must be >= 1, got {count}")
    per_seed = range(count) if kind == "passing" else range(1)
    specs = [ScenarioSpec(kind=kind, track=track, seed=seed, index=i, **settings)
             for track in tracks for seed in seeds for i in per_seed]
    for spec in specs:
        spec.check()
    return specs


# ---- one scenario, on a worker ------------------------------------------------------


@dataclass
class _Context:
    """What a worker built for one set of settings, reused by its later scenarios."""

    line: Any
    track: Any
    car: Any
    options: Any
    overtaking: Any
    racecraft: Any
    prototype: Any  # the planner whose NLPs the scenarios' planners share
    build_s: float

    def planner(self) -> Any:
        """A planner of its own state on the prototype's NLPs."""
        from racing_lib.overtaking import OvertakingPlanner
        from racing_lib.racecraft import RacecraftPlanner

        if self.racecraft is not None:
            return RacecraftPlanner(self.line, self.track, self.car, self.options,
                                    self.overtaking, self.racecraft, share=self.prototype)
        return OvertakingPlanner(self.line, self.track, self.car, self.options,
                                 self.overtaking, share=self.prototype)


_CONTEXTS: OrderedDict[str, _Context] = OrderedDict()


def _context(spec: ScenarioSpec) -> tuple[_Context, bool]:
    """This process's context for the spec's settings, built on first use; and whether it
    was built now."""
    key = spec.settings_key()
    if key in _CONTEXTS:
        _CONTEXTS.move_to_end(key)
        return _CONTEXTS[key], False
    from racing_lib import params, raceline
    from racing_lib.nmpc import NMPCOptions
    from racing_lib.overtaking import OvertakingOptions, OvertakingPlanner
    from racing_lib.racecraft import RacecraftPlanner
    from racing_lib.sides import RacecraftOptions
    from racing_lib.track import load

    t0 = time.perf_counter()
    car = params.av21()
    track = load(spec.track)
    line_options = (raceline.RacelineOptions() if spec.slide_weight is None
                    else raceline.RacelineOptions(slide_weight=spec.slide_weight))
    line = raceline.optimise(track, car, spec.method, options=line_options)
    nmpc = ({"max_opponents": 1} if spec.kind != "race" else {}) | spec.nmpc
    if not spec.drafting_cost:
        nmpc["weights"] = replace(NMPCOptions(**nmpc).weights, k_dt=0.0)
    options, overtaking = NMPCOptions(**nmpc), OvertakingOptions(**spec.overtaking)
    racecraft = RacecraftOptions(**spec.racecraft) if spec.planner == "racecraft" else None
    prototype = (RacecraftPlanner(line, track, car, options, overtaking, racecraft)
                 if racecraft is not None
                 else OvertakingPlanner(line, track, car, options, overtaking))
    prototype.build_all()
    context = _Context(line, track, car, options, overtaking, racecraft, prototype,
                       time.perf_counter() - t0)
    _CONTEXTS[key] = context
    while len(_CONTEXTS) > CONTEXTS_KEPT:
        _CONTEXTS.popitem(last=False)
    return context, True


def run(spec: ScenarioSpec) -> dict[str, Any]:
    """Race one scenario; its record (plain JSON values).

    The record holds the counts of :func:`racing_lib.simulation.run_overtake` (``passed``,
    ``collisions``, ``track_limit_violations``, ``corner_track_limit_violations``,
    ``solver_failures``, ...; for a ``race``, ``passed`` is "finished first"), the solve
    times (``solve_ms_median``, ``solve_ms_p95``, ``solves``), where the collisions and
    corner-counted track-limit steps happened (``collision_s``, ``corner_limit_s``: the
    ego car's arc length on the raceline [m], in [0, lap length)), ``wall_s`` (the race
    alone), ``build_s`` (what this worker built first for it; 0 when reused).
    """
    from racing_lib.safety import SafetyOptions
    from racing_lib.simulation import (
        overtake_scenarios,
        race,
        racing_scenario,
        run_overtake,
        seeded_opponents,
        slipstream_scenario,
    )

    spec.check()
    context, built = _context(spec)
    line = context.line
    common = {"options": context.options, "overtaking": context.overtaking,
              "safety": SafetyOptions() if spec.safety else None,
              "racecraft": context.racecraft, "prediction": spec.prediction,
              "delay": spec.delay, "planner": context.planner()}
    t0 = time.perf_counter()
    if spec.kind == "race":
        race_log = race(line, context.track, context.car,
                        seeded_opponents(spec.opponents, spec.seed), laps=spec.laps,
                        drafting=spec.drafting, **common)
        summary = race_log.summary()
        record = {key: summary[key] for key in (
            "collisions", "track_limit_violations", "corner_track_limit_violations",
            "solver_failures", "side_switches", "violating_plans", "guarded_steps",
            "overtakes", "passed_by", "final_positions", "lap_times_s")}
        record["passed"] = summary["final_positions"][0] == 1
    else:
        scenario = {"racing": racing_scenario, "slipstream": slipstream_scenario}.get(
            spec.kind, lambda line, seed: overtake_scenarios(spec.index + 1, line,
                                                             seed=seed)[spec.index])(
            line, spec.seed)
        record = run_overtake(line, context.track, context.car, scenario,
                              max_time=spec.max_time, drafting=spec.drafting, **common)
        race_log = record.pop("log")
        record.pop("scenario")
        record.update(start_s=round(scenario.start_s, 2), gap_m=round(scenario.gap, 2),
                      opponent_speed_fraction=round(scenario.speed_fraction, 4),
                      closest_m=round(record["closest_m"], 2))
    solve_ms = 1e3 * race_log.solve_s
    record.update(
        solves=len(solve_ms),
        solve_ms_median=round(float(np.median(solve_ms)), 1) if len(solve_ms) else None,
        solve_ms_p95=round(float(np.percentile(solve_ms, 95)), 1) if len(solve_ms) else None,
        collision_s=[round(s % line.length, 1) for s in race_log.extra["collision_s"]],
        corner_limit_s=[round(s % line.length, 1) for s in race_log.extra["corner_limit_s"]],
        alpha_cd_min=round(float(race_log.alpha_cd[0].min()), 3) if solve_ms.size else None,
        wall_s=round(time.perf_counter() - t0, 2),
        build_s=round(context.build_s, 2) if built else 0.0)
    return record


def _run_safely(spec_values: dict[str, Any]) -> tuple[dict[str, Any] | None, str | None, float]:
    """:func:`run` on a worker: the record or the error's one-line text, and the seconds
    the worker spent on it (for the engine's overhead)."""
    t0 = time.perf_counter()
    try:
        record, error = run(ScenarioSpec.from_dict(spec_values)), None
    except Exception as exc:  # stored with the scenario; the sweep goes on
        record, error = None, _one_line(exc)
    return record, error, time.perf_counter() - t0


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split()) or 'no message'}"


# ---- the sweep ------------------------------------------------------------------------


@dataclass
class SweepResult:
    """What :func:`execute` did: ``computed`` scenarios run now, ``skipped`` found in the
    store, ``records`` of every spec asked for, ``worker_s`` the workers' seconds per
    computed scenario, ``wall_s`` the sweep's time (cluster start included) and
    ``startup_s`` the cluster's start-up."""

    computed: int
    skipped: int
    records: list[dict[str, Any]]
    worker_s: list[float] = field(default_factory=list)
    wall_s: float = 0.0
    startup_s: float = 0.0


def _client(stack: ExitStack, scheduler: str | None, workers: int | None) -> Any:
    """A Dask client: of the scheduler at ``scheduler``, or of a new LocalCluster with
    ``workers`` single-threaded worker processes (default: one per core)."""
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise SweepError("sweeps need Dask: pip install 'racing_lib[sweep]' (dask, "
                         "distributed)") from exc
    if scheduler is not None:
        try:
            return stack.enter_context(Client(scheduler, timeout="5s"))
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--scheduler {scheduler}: no Dask scheduler answers "
                             f"({' '.join(str(exc).split())[:200]})") from exc
    count = workers or os.cpu_count() or 1
    if count < 1:
        raise SweepError(f"workers must be >= 1, got {count}")
    # Not daemonic, so that a planner with parallel candidates can start its own workers.
    # No statistical profiler: its stack sampling every 10 ms costs the solves time.
    stack.enter_context(dask.config.set({"distributed.worker.daemon": False,
                                         "distributed.worker.profile.enabled": False}))
    cluster = stack.enter_context(LocalCluster(
        n_workers=count, threads_per_worker=1, processes=True, dashboard_address=":8787",
        silence_logs=logging.ERROR))
    return stack.enter_context(Client(cluster))


def _dashboard(client: Any) -> str | None:
    try:
        return client.dashboard_link if client.scheduler_info().get(
            "services", {}).get("dashboard") else None
    except Exception:  # no dashboard (bokeh missing): nothing to show
        return None


def execute(specs: Iterable[ScenarioSpec], store: ResultStore, *, workers: int | None = None,
            scheduler: str | None = None, client: Any = None, progress: bool = True,
            on_record: Callable[[dict[str, Any]], None] | None = None) -> SweepResult:
    """Run every spec that ``store`` does not hold yet and store each record on arrival.

    Args:
        specs: the scenarios (duplicates are run once).
        store: the results file; what it holds is not computed again.
        workers: worker processes of the LocalCluster (default: one per core).
        scheduler: the address of an existing Dask scheduler, instead of a LocalCluster.
        client: an existing ``distributed.Client`` (then ``workers`` and ``scheduler`` are
            not used, and the client is left open).
        progress: a progress bar with the ETA on stderr (default True).
        on_record: called with each stored record, as it arrives.

    Raises:
        SweepError: a spec that cannot run, or a scheduler that does not answer (before
            any scenario runs).

    Example:
        >>> import tempfile
        >>> store = ResultStore(Path(tempfile.mkdtemp()) / "s.sqlite")
        >>> execute([], store, progress=False).computed
        0
    """
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    unique = {spec.key(): spec for spec in specs}
    for spec in unique.values():
        spec.check()
    done = store.keys()
    pending = {key: spec for key, spec in unique.items() if key not in done}
    result = SweepResult(computed=0, skipped=len(unique) - len(pending), records=[])
    if pending:
        with ExitStack() as stack:
            if client is None:
                client = _client(stack, scheduler, workers)
            result.startup_s = time.perf_counter() - t0
            link = _dashboard(client)
            if link and progress:
                print(f"sweep: Dask dashboard at {link}", file=sys.stderr, flush=True)
            _gather(client, pending, store, result, on_record,
                    stack.enter_context(tqdm(total=len(pending), desc="sweep",
                                             unit="scenario", disable=not progress)))
    result.records = store.records(set(unique))
    result.wall_s = time.perf_counter() - t0
    return result


def _gather(client: Any, pending: dict[str, ScenarioSpec], store: ResultStore,
            result: SweepResult, on_record: Callable[[dict[str, Any]], None] | None,
            bar: Any) -> None:
    """Submit the pending scenarios and store each one as it finishes."""
    from distributed import as_completed

    futures = {client.submit(_run_safely, spec.to_dict(), key=f"scenario-{key}",
                             pure=False): key for key, spec in pending.items()}
    for future in as_completed(futures):
        key = futures[future]
        try:
            record, error, seconds = future.result()
        except Exception as exc:  # e.g. KilledWorker: its workers died too often
            record, error, seconds = None, _one_line(exc), 0.0
        store.add(key, pending[key].to_dict(), record, error)
        result.computed += 1
        result.worker_s.append(seconds)
        bar.update(1)
        if error is not None:
            log.warning("sweep: scenario %s failed: %s", key, error)
        if on_record is not None:
            on_record(pending[key].to_dict() | (record or {}) | {"key": key, "error": error})


def upper_bound(events: int, trials: int, confidence: float = 0.95) -> float:
    """The exact (Clopper-Pearson) one-sided upper confidence bound of a rate seen
    ``events`` times in ``trials``; 1.0 with no trials.

    Example:
        >>> round(upper_bound(0, 20), 3)
        0.139
    """
    if trials <= 0:
        return 1.0
    if events >= trials:
        return 1.0
    from scipy.stats import beta

    return float(beta.ppf(confidence, events + 1, trials - events))


def totals(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The sweep's totals: scenarios, passes, collisions, track-limit steps, failed solves,
    solve-time percentiles, and the collision and track-limit rates (scenarios with at
    least one) with their exact one-sided 95 % upper bounds."""
    ok = [r for r in records if not r.get("error")]
    n = len(ok)
    hit = sum(r["collisions"] > 0 for r in ok)
    over = sum(r["corner_track_limit_violations"] > 0 for r in ok)
    medians = [r["solve_ms_median"] for r in ok if r.get("solve_ms_median") is not None]
    p95s = [r["solve_ms_p95"] for r in ok if r.get("solve_ms_p95") is not None]
    return {
        "scenarios": n,
        "errors": len(records) - n,
        "passed": sum(bool(r["passed"]) for r in ok),
        "collisions": sum(r["collisions"] for r in ok),
        "collision_scenarios": hit,
        "track_limit_violations": sum(r["track_limit_violations"] for r in ok),
        "corner_track_limit_violations": sum(r["corner_track_limit_violations"] for r in ok),
        "track_limit_scenarios": over,
        "solver_failures": sum(r["solver_failures"] for r in ok),
        "solves": sum(r.get("solves", 0) for r in ok),
        "solve_ms_median": round(float(np.median(medians)), 1) if medians else None,
        "solve_ms_p95_median": round(float(np.median(p95s)), 1) if p95s else None,
        "solve_ms_p95_max": round(float(np.max(p95s)), 1) if p95s else None,
        "collision_rate": round(hit / n, 4) if n else None,
        "collision_rate_upper95": round(upper_bound(hit, n), 4),
        "track_limit_rate": round(over / n, 4) if n else None,
        "track_limit_rate_upper95": round(upper_bound(over, n), 4),
    }
