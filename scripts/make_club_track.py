"""Write examples/tracks/club.csv: a 2.6 km circuit of our own, in the CSV format.

It exists to show (and test) that everything works on a track read from a file: the
curve and widths below are made up, not a real venue. Run from the repository root:

    python scripts/make_club_track.py
"""

from pathlib import Path

import numpy as np

POINTS = 260


def club() -> np.ndarray:
    """Rows x_m, y_m, w_tr_right_m, w_tr_left_m, counter-clockwise."""
    theta = np.linspace(0.0, 2.0 * np.pi, POINTS, endpoint=False)
    radius = 360.0 * (1.0 + 0.34 * np.cos(2.0 * theta) + 0.14 * np.sin(3.0 * theta))
    x, y = radius * np.cos(theta), radius * np.sin(theta)
    # Narrower on one side of the loop than on the other, asymmetric left and right.
    w_right = 6.0 + 1.0 * np.sin(theta)
    w_left = 6.0 + 0.8 * np.cos(theta + 0.4)
    rows = np.column_stack([x, y, w_right, w_left])
    # The start line on the straightest part of the loop, as on a real circuit (a start
    # in a corner at the tyres' limit leaves no margin for a start off the raceline).
    dx, dy = np.gradient(x), np.gradient(y)
    ddx, ddy = np.gradient(dx), np.gradient(dy)
    curvature = np.abs(dx * ddy - dy * ddx) / (dx**2 + dy**2) ** 1.5
    return np.roll(rows, -int(np.argmin(curvature)), axis=0)


def main() -> None:
    path = Path(__file__).resolve().parents[1] / "examples" / "tracks" / "club.csv"
    rows = club()
    lines = ["# club: a made-up 2.6 km circuit (scripts/make_club_track.py)",
             "# x_m,y_m,w_tr_right_m,w_tr_left_m"]
    lines += [",".join(f"{v:.3f}" for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {path} ({len(rows)} rows)")


if __name__ == "__main__":
    main()
