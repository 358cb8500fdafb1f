"""Small tracks built in code for fast tests."""

import numpy as np

from racing_lib.track import Track


def oval(width: float = 12.0, straight: float = 150.0, radius: float = 40.0) -> Track:
    """A stadium: two straights joined by half circles, counter-clockwise."""
    pts = []
    for x in np.linspace(0, straight, 16, endpoint=False):
        pts.append((x, -radius))
    for a in np.linspace(-np.pi / 2, np.pi / 2, 24, endpoint=False):
        pts.append((straight + radius * np.cos(a), radius * np.sin(a)))
    for x in np.linspace(straight, 0, 16, endpoint=False):
        pts.append((x, radius))
    for a in np.linspace(np.pi / 2, 3 * np.pi / 2, 24, endpoint=False):
        pts.append((radius * np.cos(a), radius * np.sin(a)))
    x, y = np.array(pts).T
    half = np.full(len(x), width / 2)
    return Track.from_centreline(x, y, half, half, name="oval", spacing=4.0)
