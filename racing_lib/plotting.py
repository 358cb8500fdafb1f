"""One look for every figure of the book.

Call :func:`figure` instead of ``plt.subplots``: it applies the book's style (sizes, grid,
fonts, colours) and returns the figure and axes. Helpers draw the recurring things the
same way everywhere: a track with its boundaries (:func:`draw_track`), a line coloured by
speed with a km/h colour bar (:func:`speed_line`), the paper's quantity labels
(:data:`LABELS`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import matplotlib as mpl
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection

#: Colours with a fixed meaning across chapters.
COLORS = {
    "ego": "#1f5fa8",
    "opponent": "#c8402f",
    "raceline": "#2e8540",
    "centreline": "#7a7a7a",
    "boundary": "#222222",
    "front": "#1f5fa8",
    "rear": "#e08a1e",
    "reference": "#7a7a7a",
}
#: A sequence for families of curves (loads, gaps, speeds).
CYCLE = ["#1f5fa8", "#e08a1e", "#2e8540", "#c8402f", "#7b4fa0", "#8c6d31", "#17a2b8"]
SPEED_CMAP = "viridis"

#: Axis labels with units, in the paper's symbols.
LABELS = {
    "t": "time $t$ [s]",
    "s": "arc length $s$ [m]",
    "X": "$X$ [m]",
    "Y": "$Y$ [m]",
    "vx": "$v_x$ [m/s]",
    "v_kmh": "speed [km/h]",
    "vy": "$v_y$ [m/s]",
    "r": "yaw rate $r$ [rad/s]",
    "delta": r"steering $\delta$ [rad]",
    "alpha": r"slip angle $\alpha$ [rad]",
    "alpha_deg": r"slip angle $\alpha$ [deg]",
    "Fy": "lateral force $F_y$ [N]",
    "Fz": "vertical load $F_z$ [N]",
    "mu": r"friction $\mu_y$ [-]",
    "ay": "lateral acceleration $a_y$ [m/s$^2$]",
    "dx": r"gap behind the leader $\Delta x$ [m]",
    "dy": r"lateral offset $\Delta y$ [m]",
    "alpha_cd": r"drag factor $\alpha_{cd}$ [-]",
    "beta_cd": r"$\beta_{cd}$ [-]",
}

STYLE: dict[str, Any] = {
    "figure.figsize": (7.0, 4.0),
    "figure.dpi": 100,
    "savefig.dpi": 100,
    "figure.constrained_layout.use": True,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.prop_cycle": mpl.cycler(color=CYCLE),
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "legend.frameon": False,
    "lines.linewidth": 1.6,
    "font.size": 10,
    "image.cmap": SPEED_CMAP,
}


def use_style() -> None:
    """Apply the book's matplotlib style globally (notebooks call it once)."""
    mpl.rcParams.update(STYLE)


def figure(nrows: int = 1, ncols: int = 1, *, width: float | None = None,
           height: float | None = None, **kwargs: Any) -> tuple[plt.Figure, Any]:
    """``plt.subplots`` in the book's style; width/height in inches.

    The style is applied globally (as :func:`use_style`): a temporary ``rc_context`` would
    also reset the backend that Jupyter's inline display selects on first use.
    """
    use_style()
    w = width if width is not None else STYLE["figure.figsize"][0]
    h = height if height is not None else STYLE["figure.figsize"][1] * (1 + 0.6 * (nrows - 1))
    return plt.subplots(nrows, ncols, figsize=(w, h), **kwargs)


def label(ax: Any, x: str, y: str, title: str | None = None) -> None:
    """Axis labels from :data:`LABELS` (or literal text when not a key)."""
    ax.set_xlabel(LABELS.get(x, x))
    ax.set_ylabel(LABELS.get(y, y))
    if title:
        ax.set_title(title)


def draw_track(ax: Any, track: Any, *, centreline: bool = True, start: bool = True) -> None:
    """Boundaries as solid dark lines, the centreline dashed; equal axes in metres.

    ``track`` is a :class:`racing_lib.track.Track` (anything with ``left_boundary``,
    ``right_boundary``, ``x`` and ``y``).
    """
    for edge in (track.left_boundary, track.right_boundary):
        closed = np.vstack([edge, edge[:1]])
        ax.plot(closed[:, 0], closed[:, 1], color=COLORS["boundary"], lw=1.0)
    if centreline:
        ax.plot(np.r_[track.x, track.x[0]], np.r_[track.y, track.y[0]], ls="--", lw=0.7,
                color=COLORS["centreline"], label="centreline")
    if start:
        ax.plot(track.x[0], track.y[0], marker="s", ms=5, color=COLORS["boundary"])
    ax.set_aspect("equal", adjustable="datalim")
    label(ax, "X", "Y")


def speed_line(ax: Any, x: Sequence[float], y: Sequence[float], speed_mps: Sequence[float],
               *, vmin: float | None = None, vmax: float | None = None, lw: float = 2.5,
               colorbar: bool = True) -> LineCollection:
    """A line coloured by speed, with a colour bar in km/h as in the paper's figures."""
    pts = np.column_stack([x, y]).reshape(-1, 1, 2)
    segs = np.concatenate([pts[:-1], pts[1:]], axis=1)
    kmh = 3.6 * np.asarray(speed_mps, dtype=float)
    norm = mpl.colors.Normalize(kmh.min() if vmin is None else 3.6 * vmin,
                                kmh.max() if vmax is None else 3.6 * vmax)
    lines = LineCollection(segs, cmap=SPEED_CMAP, norm=norm, linewidths=lw)
    lines.set_array(0.5 * (kmh[:-1] + kmh[1:]))
    ax.add_collection(lines)
    ax.autoscale_view()
    if colorbar:
        ax.figure.colorbar(lines, ax=ax, label=LABELS["v_kmh"], shrink=0.8)
    return lines
