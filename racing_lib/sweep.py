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

import asyncio
import hashlib
import logging
import os
import socket
import sys
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable
from contextlib import ExitStack
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from racing_lib.sweep_spec import (
    KINDS,
    ScenarioSpec,
    SweepError,
    check_all,
    planner_options,
    scenarios,
)
from racing_lib.sweep_store import ResultStore

__all__ = ["KINDS", "ScenarioSpec", "SweepError", "SweepResult", "code_version", "execute",
           "run", "scenarios", "totals", "upper_bound"]

log = logging.getLogger(__name__)

#: The dashboard's port of a LocalCluster (Dask's usual one); a free one when it is taken.
DASHBOARD_PORT = 8787
#: Settings each worker keeps built, least recently used dropped first.
CONTEXTS_KEPT = 4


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
    from racing_lib.overtaking import OvertakingPlanner
    from racing_lib.racecraft import RacecraftPlanner
    from racing_lib.track import load

    t0 = time.perf_counter()
    car = params.av21()
    track = load(spec.track)
    line_options = (raceline.RacelineOptions() if spec.slide_weight is None
                    else raceline.RacelineOptions(slide_weight=spec.slide_weight))
    line = raceline.optimise(track, car, spec.method, options=line_options)
    options, overtaking, racecraft = planner_options(spec)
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
        build_s=round(context.build_s, 2) if built else 0.0,
        code=code_version())
    return record


_ONE_AT_A_TIME = threading.Lock()  # a worker of several threads runs one scenario at once


def _run_safely(spec_values: dict[str, Any]) -> tuple[dict[str, Any] | None, str | None, float]:
    """:func:`run` on a worker: the record or the error's one-line text, and the seconds
    the worker spent on it (for the engine's overhead)."""
    with _ONE_AT_A_TIME:  # the kept planners are not for two threads at once
        t0 = time.perf_counter()
        try:
            record, error = run(ScenarioSpec.from_dict(spec_values)), None
        except Exception as exc:  # stored with the scenario; the sweep goes on
            record, error = None, _one_line(exc)
        return record, error, time.perf_counter() - t0


@cache
def code_version() -> str:
    """The SHA-256 (16 hex digits) of racing_lib's Python sources: which code computed a
    record (keys name the scenario, not the code)."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]


def _versions() -> tuple[str, dict[str, str]]:
    from racing_lib.cache import versions

    return code_version(), versions()


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split()) or 'no message'}"


# ---- the sweep ------------------------------------------------------------------------


@dataclass
class SweepResult:
    """What :func:`execute` did.

    Attributes:
        computed: scenarios run now and stored (with their record or their error).
        skipped: scenarios found in the store.
        records: the stored records of every spec asked for.
        lost: scenarios whose workers kept dying, or that were cancelled: not stored,
            so that the next run computes them.
        worker_s: the workers' seconds per computed scenario.
        startup_s: the cluster's start-up [s]; 0 when nothing was computed.
        run_s: from the first submission to the last record stored [s].
        wall_s: the whole call, cluster start and shutdown included [s].
    """

    computed: int
    skipped: int
    records: list[dict[str, Any]]
    lost: int = 0
    worker_s: list[float] = field(default_factory=list)
    startup_s: float = 0.0
    run_s: float = 0.0
    wall_s: float = 0.0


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
            client = stack.enter_context(Client(scheduler, timeout="5s"))
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--scheduler {scheduler}: no Dask scheduler answers "
                             f"({' '.join(str(exc).split())[:200]})") from exc
        theirs = {str(v) for v in client.run(_versions).values()}
        if theirs and theirs != {str(_versions())}:
            raise SweepError(f"--scheduler {scheduler}: the workers run other versions of "
                             f"racing_lib or its solvers than this machine ({len(theirs)} "
                             f"kinds); install the same on both")
        return client
    count = _cores() if workers is None else workers
    if count < 1:
        raise SweepError(f"workers must be >= 1, got {count}")
    # Not daemonic, so that a planner with parallel candidates can start its own workers.
    # No statistical profiler: its stack sampling every 10 ms costs the solves time.
    stack.enter_context(dask.config.set({"distributed.worker.daemon": False,
                                         "distributed.worker.profile.enabled": False}))
    cluster = stack.enter_context(LocalCluster(
        n_workers=count, threads_per_worker=1, processes=True,
        dashboard_address=f":{DASHBOARD_PORT if _port_free(DASHBOARD_PORT) else 0}",
        silence_logs=logging.ERROR))
    return stack.enter_context(Client(cluster))


def _cores() -> int:
    """The cores this process may run on (its CPU affinity, not the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _port_free(port: int) -> bool:
    """Whether ``port`` can be bound on this machine (else another sweep has it)."""
    with socket.socket() as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _dashboard(client: Any) -> str | None:
    try:
        return client.dashboard_link if client.scheduler_info().get(
            "services", {}).get("dashboard") else None
    except Exception:  # no dashboard (bokeh missing): nothing to show
        return None


def execute(specs: Iterable[ScenarioSpec], store: ResultStore, *, workers: int | None = None,
            scheduler: str | None = None, client: Any = None, progress: bool = True,
            retry_errors: bool = False,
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
        retry_errors: run again the scenarios stored with an error (default False).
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
    done = store.keys(errors=not retry_errors)
    pending = {key: spec for key, spec in unique.items() if key not in done}
    check_all(pending.values())  # bad input: one line, before any cluster starts
    result = SweepResult(computed=0, skipped=len(unique) - len(pending), records=[])
    if pending:
        with ExitStack() as stack:
            if client is None:
                client = _client(stack, scheduler, workers)
            result.startup_s = time.perf_counter() - t0
            link = _dashboard(client)
            if link and progress:
                print(f"sweep: Dask dashboard at {link}", file=sys.stderr, flush=True)
            t_run = time.perf_counter()
            _gather(client, pending, store, result, on_record,
                    stack.enter_context(tqdm(total=len(pending), desc="sweep",
                                             unit="scenario", disable=not progress)))
            result.run_s = time.perf_counter() - t_run
    result.records = store.records(set(unique))
    result.wall_s = time.perf_counter() - t0
    return result


def _gather(client: Any, pending: dict[str, ScenarioSpec], store: ResultStore,
            result: SweepResult, on_record: Callable[[dict[str, Any]], None] | None,
            bar: Any) -> None:
    """Submit the pending scenarios and store each one as it finishes; a scenario whose
    workers kept dying (Dask's KilledWorker) or that was cancelled is counted as lost
    and left for the next run."""
    from distributed import as_completed

    futures = {client.submit(_run_safely, spec.to_dict(), key=f"scenario-{key}",
                             pure=False): key for key, spec in pending.items()}
    for future in as_completed(futures):
        key = futures[future]
        bar.update(1)
        try:
            record, error, seconds = future.result()
        except (Exception, asyncio.CancelledError) as exc:
            result.lost += 1
            log.warning("sweep: scenario %s lost, not stored (%s); run again to compute it",
                        key, _one_line(exc))
            continue
        store.add(key, pending[key].to_dict(), record, error)
        result.computed += 1
        result.worker_s.append(seconds)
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
