"""Seeded passing manoeuvres for chapter 6 (06_overtaking.ipynb), in a module of their own.

The chapter runs its scenarios in worker processes (two at a time, one per core of the
CI machine); a worker can only run a function it can import, so the function lives
here, beside the notebook, and not in a notebook cell.
"""

from __future__ import annotations

from typing import Any


def run_scenario(track_name: str, scenario: Any, memory: bool = True) -> dict[str, Any]:
    """One seeded scenario of :func:`racing_lib.simulation.overtake_scenarios`, raced
    with Algorithm 1 by :func:`racing_lib.simulation.run_overtake` (20 s at most; the
    pass is done when the ego car is 10 m ahead).

    Args:
        track_name: a built-in track ("ims" or "road").
        scenario: an :class:`racing_lib.simulation.OvertakeScenario`.
        memory: Algorithm 1's direction memory (``OvertakingOptions.memory``).

    Returns:
        The record of ``run_overtake`` without its log, plus ``track``, the ego car's
        and the opponent's arc lengths over time (``s_ego``, ``s_opp`` [m]), their states
        ``states`` ((2, n, 5): x, y, phi, v_x, v_y), and the chosen directions and IPOPT
        statuses per step. Algorithm 1 runs with the library's defaults
        (:class:`racing_lib.overtaking.OvertakingOptions`), the memory as given. The
        raceline is read from the disk cache of :func:`racing_lib.raceline.optimise`
        (the notebook computes it first).
    """
    from racing_lib import params, raceline
    from racing_lib.nmpc import NMPCOptions
    from racing_lib.overtaking import OvertakingOptions
    from racing_lib.simulation import run_overtake
    from racing_lib.track import load

    car = params.av21()
    track = load(track_name)
    line = raceline.optimise(track, car, "mintime")
    result = run_overtake(line, track, car, scenario, NMPCOptions(max_opponents=1),
                          OvertakingOptions(memory=memory))
    log = result.pop("log")
    result.update(track=track_name, s_ego=log.s[0], s_opp=log.s[1],
                  states=log.states[:2, :, :5], directions=list(log.directions),
                  statuses=list(log.statuses), max_solve_s=float(log.solve_s.max()))
    return result
