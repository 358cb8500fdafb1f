#!/usr/bin/env python3
"""The README's picture: the start of chapter 8's race, drawn from a short simulation.

    python scripts/race_picture.py [--seconds 8] [--out book/images/race.png]

It races the ego car (the NMPC of Eq. 10 with Algorithm 1, drafting on) against the
three seeded opponents of chapter 8 on the Indianapolis oval, as chapter 8 does, but
only for the first few seconds of simulated time, so that it runs in well under a
minute with the interpreted solver (the raceline comes from the disk cache, or is
computed once, about a minute). Left: the whole oval, the ego car's line and the cars
(drawn 8 times their size). Right: a close-up, to scale, of the step at which the ego
car is closest to an opponent (its first pass), with the cars a second before (pale)
and their lines in between. The numbers of the race itself are in chapter 8, not here.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

from racing_lib import av21  # noqa: E402
from racing_lib.nmpc import NMPCOptions  # noqa: E402
from racing_lib.plotting import (  # noqa: E402
    COLORS,
    CYCLE,
    draw_car,
    draw_track,
    figure,
    label,
    speed_line,
    use_style,
)
from racing_lib.raceline import optimise  # noqa: E402
from racing_lib.simulation import race, seeded_opponents  # noqa: E402
from racing_lib.track import load  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def closest_step(log) -> int:
    """The control step at which the ego car is closest to an opponent (the pass)."""
    gaps = np.hypot(*(log.states[1:, :, :2] - log.states[:1, :, :2]).transpose(2, 0, 1))
    return int(np.argmin(gaps.min(axis=0)))


def draw(log, track, car, *, tail_s: float = 1.0, half_width_m: float = 70.0):
    """The two-panel picture of a (short) race log; returns the figure."""
    use_style()
    fig, (ax_all, ax_zoom) = figure(1, 2, width=11.0, height=4.4,
                                    gridspec_kw={"width_ratios": [1.0, 1.25]})
    colours = [COLORS["ego"]] + [c for c in CYCLE if c != COLORS["ego"]]
    ego = log.states[0]
    speed = np.hypot(ego[:, 3], ego[:, 4])
    k = closest_step(log)
    dt = float(log.t[1] - log.t[0])
    k0 = max(0, k - int(round(tail_s / dt)))

    draw_track(ax_all, track, centreline=False)
    speed_line(ax_all, ego[: k + 1, 0], ego[: k + 1, 1], speed[: k + 1], lw=2.5,
               colorbar=False)
    for i in range(log.states.shape[0]):
        draw_car(ax_all, log.states[i, k, :3], car.length, car.width, color=colours[i],
                 scale=8.0, zorder=5)
    label(ax_all, "X", "Y", "Indianapolis: the ego car (blue) and three opponents")

    draw_track(ax_zoom, track, centreline=False, start=False)
    lines = speed_line(ax_zoom, ego[k0 : k + 1, 0], ego[k0 : k + 1, 1], speed[k0 : k + 1],
                       lw=3.0, colorbar=True)
    lines.set_zorder(3)
    for i in range(1, log.states.shape[0]):
        path = log.states[i, k0 : k + 1]
        ax_zoom.plot(path[:, 0], path[:, 1], color=colours[i], lw=1.2, ls="--")
    for i in range(log.states.shape[0]):
        for j, alpha in ((k0, 0.25), (k, 1.0)):
            draw_car(ax_zoom, log.states[i, j, :3], car.length, car.width, color=colours[i],
                     alpha=alpha, zorder=6,
                     label=("ego car" if i == 0 else f"car {i}") if j == k else None)
    x, y = ego[k, 0], ego[k, 1]
    ax_zoom.set_adjustable("box")
    ax_zoom.set_xlim(x - half_width_m, x + half_width_m)
    ax_zoom.set_ylim(y - 0.3 * half_width_m, y + 0.3 * half_width_m)
    label(ax_zoom, "X", "Y", f"close up at t = {log.t[k]:.1f} s and {tail_s:.0f} s before "
          "(the ego car's line by speed)")
    ax_zoom.legend(loc="upper left", fontsize=8, ncols=4)
    fig.suptitle("racing_lib: local NMPC on a global optimised path "
                 "(the start of chapter 8's race)")
    return fig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0,
                        help="simulated time of the race [s] (default 8)")
    parser.add_argument("--out", type=Path, default=ROOT / "book" / "images" / "race.png")
    parser.add_argument("--dpi", type=int, default=110)
    args = parser.parse_args(argv)
    if not 1.0 <= args.seconds <= 60.0:
        print("race_picture: --seconds must be between 1 and 60", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    car = av21()
    track = load("ims")
    line = optimise(track, car, "mintime")
    log = race(line, track, car, seeded_opponents(3, seed=0), laps=5, max_time=args.seconds,
               options=NMPCOptions(max_opponents=3))
    fig = draw(log, track, car)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=args.dpi, bbox_inches="tight")
    summary = log.summary()
    print(f"{args.out}: {log.t[-1]:.1f} s of racing, overtakes {summary['overtakes']}, "
          f"collisions {summary['collisions']}; {time.perf_counter() - t0:.0f} s in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
