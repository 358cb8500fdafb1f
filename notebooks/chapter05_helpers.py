"""Closed-loop laps for chapter 5 (05_cost_terms.ipynb), in a module of their own.

The chapter drives its laps in worker processes (two at a time, one per core of the CI
machine); a worker can only run a function it can import, so the function lives here,
beside the notebook, and not in a notebook cell.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def run_lap(track_ref: str, cost: str, start: str = "raceline",
            q_contour: float | None = None) -> dict[str, Any]:
    """One lap with the NMPC from a named start; the lap's record and its summary.

    Args:
        track_ref: a built-in track name ("ims", "road") or the path of a CSV track.
        cost: "paper" or "contouring" (:class:`racing_lib.nmpc.NMPCOptions`).
        start: a kind of :func:`racing_lib.simulation.named_start`.
        q_contour: the contouring weight, if not the default of
            :class:`racing_lib.costs.CostWeights`.

    Returns:
        A dict with ``track``, ``cost``, ``start``, ``q_contour``, ``log`` (the
        :class:`racing_lib.simulation.LapLog`), ``summary`` (its ``summary()``) and
        ``laps_completed``. The raceline is read from the disk cache of
        :func:`racing_lib.raceline.optimise` (the notebook computes it first).
    """
    from racing_lib import params, raceline
    from racing_lib.costs import CostWeights
    from racing_lib.nmpc import NMPCOptions
    from racing_lib.simulation import drive_laps, named_start
    from racing_lib.track import load

    car = params.av21()
    track = load(Path(track_ref) if track_ref.endswith(".csv") else track_ref)
    line = raceline.optimise(track, car, "mintime")
    weights = CostWeights() if q_contour is None else CostWeights(q_contour=q_contour)
    log = drive_laps(line, track, car, laps=1, options=NMPCOptions(cost=cost, weights=weights),
                     x0=named_start(line, track, car, start))
    log.extra.pop("planner", None)
    return {"track": track.name, "cost": cost, "start": start, "q_contour": q_contour,
            "log": log, "summary": log.summary(), "laps_completed": log.laps_completed}
