"""The closed-loop drafting runs of chapter 7 (07_drafting_in_traffic.ipynb).

The chapter races its variants in worker processes (two at a time, one per core of the
CI machine). A worker can only run a function it can import, so the function lives here,
beside the notebook.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Variant:
    """One closed-loop run of the chapter: the ego car behind one slower leader.

    Attributes:
        name: a short label for tables and legends.
        k_dt: weight of the drafting term C_dt (0: the term is off) [1/m].
        drafting: the tow physics (alpha_cd in the plant and in the plan) on or off.
        gap: the leader's head start along the raceline, centre to centre [m].
        speed_fraction: the leader's speed as a fraction of the raceline's [-].
        offset: the leader's line, left of the raceline [m].
        before: the ego car starts this far before the middle of the longest straight [m].
        speed_margin: the NMPC's speed ceiling as a fraction of the raceline's speed [-].
        max_time: the run ends after this much simulated time [s] at the latest.
        clear: the pass is complete when the ego car is this far ahead, along the raceline
            (centre to centre) [m]; the run ends then.
    """

    name: str
    k_dt: float = 0.3
    drafting: bool = True
    gap: float = 50.0
    speed_fraction: float = 0.87
    offset: float = 6.0
    before: float = 350.0
    speed_margin: float = 0.97
    max_time: float = 16.0
    clear: float = 10.0


def run_variant(variant: Variant, track_name: str = "ims") -> dict[str, Any]:
    """Race ``variant`` with :func:`racing_lib.simulation.race` and return its record.

    The raceline is read from the disk cache of :func:`racing_lib.raceline.optimise`
    (the notebook computes it first, before it starts the workers).

    Returns:
        ``variant``, ``start_s`` [m], the race's ``log`` (a RaceLog: states, arc lengths,
        the drafting factor each car felt, solver records), its ``summary()`` and the
        worker's wall time ``wall_s`` [s].
    """
    import time

    from racing_lib import params, raceline
    from racing_lib.costs import CostWeights
    from racing_lib.nmpc import NMPCOptions
    from racing_lib.simulation import OpponentSpec, race, straight_start
    from racing_lib.track import load

    t0 = time.perf_counter()
    car = params.av21()
    track = load(track_name)
    line = raceline.optimise(track, car, "mintime")
    start_s = float((straight_start(line) - variant.before) % line.length)
    options = NMPCOptions(max_opponents=1, weights=CostWeights(k_dt=variant.k_dt),
                          speed_margin=variant.speed_margin)
    leader = OpponentSpec(gap=variant.gap, speed_fraction=variant.speed_fraction,
                          offset=variant.offset)
    log = race(line, track, car, [leader], laps=100, options=options,
               drafting=variant.drafting, start_s=start_s, max_time=variant.max_time,
               stop=lambda s: s[0] - s[1] > variant.clear)
    return {"variant": variant, "start_s": start_s, "log": log, "summary": log.summary(),
            "wall_s": time.perf_counter() - t0}
