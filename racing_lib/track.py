"""Race tracks: a closed centreline with widths to the left and right boundaries.

A :class:`Track` is a closed circuit sampled at N points evenly spaced in arc length
``s`` (the first point is not repeated at the end). Through the samples runs one
periodic cubic spline ``(x(s), y(s))``; heading, curvature, normals and the projection
of points onto the centreline all come from that spline, so they agree with each other.

Conventions (SI units throughout):

- ``s`` [m] is the arc length from the first sample, in ``[0, length)``; arguments
  wrap modulo ``length``.
- ``heading`` [rad] is the angle of the tangent from the x-axis, wrapped to (-pi, pi]
  (``np.unwrap`` gives a continuous one).
- ``curvature`` [1/m] is signed: positive where the centreline turns left.
- "left" is to the left of the direction of travel (increasing ``s``); the lateral offset
  ``n`` [m] is positive to the left, so a point is on the road when
  ``-w_right <= n <= w_left``.

Tracks come from :func:`load` (built-in names ``"ims"`` and ``"road"`` or a CSV file),
:func:`load_csv` (the racetrack-database format ``x_m,y_m,w_tr_right_m,w_tr_left_m``) or
:meth:`Track.from_centreline`. Every bad input raises :class:`TrackError` with a
one-line message naming the problem, among them a track longer than :data:`MAX_LENGTH_KM`
or of more than :data:`MAX_POINTS` points (keywords ``max_length_km`` and ``max_points``
raise the limits).
"""

from __future__ import annotations

import math
import re
import stat
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache, cached_property
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

from racing_lib.errors import InputError, read_number

__all__ = [
    "CSV_COLUMNS",
    "MAX_LENGTH_KM",
    "MAX_POINTS",
    "Track",
    "TrackError",
    "TrackPoint",
    "builtin_tracks",
    "load",
    "load_csv",
]

FloatArray = NDArray[np.float64]

CSV_COLUMNS = ("x_m", "y_m", "w_tr_right_m", "w_tr_left_m")
"""Columns of the racetrack-database CSV format, in order."""

MIN_INPUT_POINTS = 4
"""Fewest distinct centreline points accepted."""

MIN_SAMPLES = 32
"""Fewest samples of a resampled track, whatever the requested spacing."""

MAX_LENGTH_KM = 30.0
"""Longest track accepted by default [km]: the longest circuits raced are about 25 km (the
Nurburgring's combined layout). The raceline's solve grows with the length: a 50 km track
ran for over 240 s and 1.4 GB before it was stopped. Pass ``max_length_km`` to go further."""

MAX_POINTS = 100_000
"""Most centreline points (CSV rows) and resampled samples accepted by default: 30 km at
0.3 m. Pass ``max_points`` to go further; a CSV file may hold up to 256 bytes per point
(plus 64 KiB) before it is refused unread."""

_BYTES_PER_POINT = 256  # a row is ~40 bytes: room for comments in a real file
_BYTES_SPARE = 64 * 1024  # a long comment block on a small track

_SPACING_TOLERANCE = 1e-3  # resampled spacing even to 0.1 %
_COINCIDENT = 1e-6  # points closer than this fraction of the perimeter coincide
_GAUSS_T, _GAUSS_W = np.polynomial.legendre.leggauss(5)
_GAUSS_T = 0.5 * (_GAUSS_T + 1.0)  # nodes on [0, 1]
_GAUSS_W = 0.5 * _GAUSS_W


class TrackError(InputError):
    """A track could not be built or read; the message is one line naming the problem.

    An :class:`~racing_lib.errors.InputError`, so a :class:`ValueError` too.
    """


class TrackPoint(NamedTuple):
    """Centreline quantities at given arc lengths (floats for a scalar ``s``, else arrays).

    Attributes:
        x, y: centreline position [m].
        heading: tangent angle from the x-axis, wrapped to (-pi, pi] [rad].
        curvature: signed curvature, positive turning left [1/m].
        w_left, w_right: distances from the centreline to the left/right boundary [m].
    """

    x: Any
    y: Any
    heading: Any
    curvature: Any
    w_left: Any
    w_right: Any


# ---------------------------------------------------------------------------------------
# Where an input value came from, so that messages can name it.


@dataclass(frozen=True)
class _Source:
    """How to name input points and columns in error messages.

    Attributes:
        prefix: put in front of every message, e.g. ``"track.csv: "``.
        row: names input point ``i`` (0-based), e.g. ``"line 7"`` or ``"index 5"``.
        columns: names of the x, y, right-width and left-width inputs.
    """

    prefix: str = ""
    row: Callable[[int], str] = lambda i: f"index {i}"
    columns: tuple[str, str, str, str] = ("x", "y", "w_right", "w_left")

    def error(self, message: str) -> TrackError:
        return TrackError(f"{self.prefix}{message}")


@dataclass(frozen=True)
class _Limits:
    """How big a track may be, so that a huge input is refused before any long work.

    Attributes:
        max_length_km: longest closed centreline [km].
        max_points: most input points (CSV rows) and most resampled samples [-].
    """

    max_length_km: float = MAX_LENGTH_KM
    max_points: int = MAX_POINTS

    def __post_init__(self) -> None:
        km, points = self.max_length_km, self.max_points
        real = isinstance(km, (int, float, np.integer, np.floating)) and not isinstance(km, bool)
        if not (real and math.isfinite(km) and km > 0):
            raise TrackError(f"max_length_km: expected a finite number of km > 0, got {km!r}")
        if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or (
            points < MIN_INPUT_POINTS
        ):
            raise TrackError(
                f"max_points: expected a whole number >= {MIN_INPUT_POINTS}, got {points!r}"
            )

    @property
    def max_bytes(self) -> int:
        """Largest CSV file read [bytes]."""
        return _BYTES_SPARE + _BYTES_PER_POINT * int(self.max_points)

    def check_points(self, count: int, what: str, source: _Source) -> None:
        """Refuse more than ``max_points`` of ``what`` (e.g. "centreline points")."""
        if count > self.max_points:
            raise source.error(
                f"too many points: {count} {what}, more than max_points = {self.max_points}; "
                f"pass a larger max_points (racing-lib: --max-track-points) to use them"
            )

    def check_length(self, length: float, source: _Source) -> None:
        """Refuse a centreline longer than ``max_length_km`` (``length`` in metres)."""
        if length > 1e3 * self.max_length_km:
            raise source.error(
                f"track too long: {length / 1e3:.3g} km, longer than max_length_km = "
                f"{self.max_length_km:g} km; pass a larger max_length_km (racing-lib: "
                f"--max-track-km) to use it"
            )


# ---------------------------------------------------------------------------------------
# The track.


class Track:
    """A closed circuit sampled evenly in arc length.

    Build one with :meth:`from_centreline`, :func:`load_csv` or :func:`load`; the
    constructor itself trusts its arguments (samples ``k`` at ``s = k * length / N``).

    Attributes:
        name: a label for plots and messages.
        x, y: centreline samples, shape (N,) [m].
        w_right, w_left: distances to the right/left boundary, shape (N,), positive [m].
        s: arc length of each sample, ``s[0] = 0``, shape (N,) [m].
        length: length of the closed loop [m].
        spacing: distance between consecutive samples, ``length / N`` [m].
    """

    def __init__(
        self,
        name: str,
        x: ArrayLike,
        y: ArrayLike,
        w_right: ArrayLike,
        w_left: ArrayLike,
        length: float,
    ) -> None:
        """Wrap N evenly spaced samples of a closed centreline.

        Args:
            name: label of the track.
            x, y: centreline samples at ``s = k * length / N`` (first not repeated) [m].
            w_right, w_left: widths to the right/left boundary at those samples [m].
            length: length of the closed loop [m].
        """
        arrays = [np.array(a, dtype=float).reshape(-1) for a in (x, y, w_right, w_left)]
        n = arrays[0].size
        if n < MIN_INPUT_POINTS or any(a.size != n for a in arrays):
            raise TrackError(
                f"Track needs x, y, w_right, w_left of one length >= {MIN_INPUT_POINTS}, "
                f"got sizes {[a.size for a in arrays]}"
            )
        for a in arrays:
            a.flags.writeable = False
        self.name = str(name)
        self._x, self._y, self._w_right, self._w_left = arrays
        self._length = float(length)
        s = np.arange(n) * (self._length / n)
        s.flags.writeable = False
        self._s = s
        s_closed = np.append(s, self._length)
        self._s_closed = s_closed
        xy_closed = np.column_stack(
            [np.append(self._x, self._x[0]), np.append(self._y, self._y[0])]
        )
        self._spline = CubicSpline(s_closed, xy_closed, bc_type="periodic")
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)
        self._wl_closed = np.append(self._w_left, self._w_left[0])
        self._wr_closed = np.append(self._w_right, self._w_right[0])

    # -- samples --------------------------------------------------------------------

    @property
    def x(self) -> FloatArray:
        """Centreline x of the samples, shape (N,) [m]."""
        return self._x

    @property
    def y(self) -> FloatArray:
        """Centreline y of the samples, shape (N,) [m]."""
        return self._y

    @property
    def w_right(self) -> FloatArray:
        """Distance from the centreline to the right boundary, shape (N,) [m]."""
        return self._w_right

    @property
    def w_left(self) -> FloatArray:
        """Distance from the centreline to the left boundary, shape (N,) [m]."""
        return self._w_left

    @property
    def s(self) -> FloatArray:
        """Arc length of each sample, starting at 0, shape (N,) [m]."""
        return self._s

    @property
    def length(self) -> float:
        """Length of the closed centreline [m]."""
        return self._length

    @property
    def spacing(self) -> float:
        """Arc length between consecutive samples [m]."""
        return self._length / self._s.size

    def __len__(self) -> int:
        """Number of samples N."""
        return int(self._s.size)

    def __repr__(self) -> str:
        return (
            f"Track(name={self.name!r}, length={self.length:.1f} m, samples={len(self)}, "
            f"min_radius={self.min_radius:.1f} m)"
        )

    # -- derived sample quantities ------------------------------------------------------

    @cached_property
    def heading(self) -> FloatArray:
        """Tangent angle of the samples, wrapped to (-pi, pi], shape (N,) [rad]."""
        d1 = self._d1(self._s)
        return _read_only(np.arctan2(d1[:, 1], d1[:, 0]))

    @cached_property
    def curvature(self) -> FloatArray:
        """Signed curvature of the samples, positive turning left, shape (N,) [1/m]."""
        return _read_only(_curvature(self._d1(self._s), self._d2(self._s)))

    @cached_property
    def normals(self) -> FloatArray:
        """Unit normals pointing to the left of the direction of travel, shape (N, 2)."""
        return _read_only(_left_normal(self._d1(self._s)))

    @cached_property
    def left_boundary(self) -> FloatArray:
        """Points of the left boundary, ``centreline + w_left * normal``, shape (N, 2) [m]."""
        return _read_only(self.centreline + self._w_left[:, None] * self.normals)

    @cached_property
    def right_boundary(self) -> FloatArray:
        """Points of the right boundary, ``centreline - w_right * normal``, shape (N, 2) [m]."""
        return _read_only(self.centreline - self._w_right[:, None] * self.normals)

    @cached_property
    def centreline(self) -> FloatArray:
        """The samples as points, shape (N, 2) [m]."""
        return _read_only(np.column_stack([self._x, self._y]))

    @property
    def min_radius(self) -> float:
        """Smallest radius of curvature of the samples, ``1 / max |curvature|`` [m]."""
        k = float(np.max(np.abs(self.curvature)))
        return math.inf if k == 0.0 else 1.0 / k

    @property
    def width_range(self) -> tuple[float, float]:
        """Smallest and largest total width ``w_left + w_right`` of the samples [m]."""
        total = self._w_left + self._w_right
        return float(total.min()), float(total.max())

    @property
    def direction(self) -> str:
        """``"counter-clockwise"`` or ``"clockwise"``: the sense of travel round the loop."""
        x, y = self._x, self._y
        area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
        return "counter-clockwise" if area2 > 0 else "clockwise"

    # -- continuous queries ---------------------------------------------------------------

    def wrap(self, s: ArrayLike) -> Any:
        """Arc length(s) wrapped into ``[0, length)`` [m]; a float for a scalar ``s``."""
        wrapped = np.mod(np.asarray(s, dtype=float), self._length)
        # np.mod of a tiny negative number rounds to length itself.
        wrapped = np.where(wrapped >= self._length, 0.0, wrapped)
        return float(wrapped) if wrapped.ndim == 0 else wrapped

    def interpolate(self, s: ArrayLike) -> TrackPoint:
        """Centreline position, heading, curvature and widths at arc length(s) ``s`` [m].

        Periodic: ``s`` wraps modulo :attr:`length`. Position, heading and curvature come
        from the periodic cubic spline; the widths are interpolated linearly.

        Returns:
            A :class:`TrackPoint` with floats for a scalar ``s``, arrays shaped like ``s``
            otherwise.
        """
        scalar = np.ndim(s) == 0
        sw = np.atleast_1d(self.wrap(s))
        shape = sw.shape
        sw = sw.reshape(-1)
        p, d1, d2 = self._spline(sw), self._d1(sw), self._d2(sw)
        fields = (
            p[:, 0],
            p[:, 1],
            np.arctan2(d1[:, 1], d1[:, 0]),
            _curvature(d1, d2),
            np.interp(sw, self._s_closed, self._wl_closed),
            np.interp(sw, self._s_closed, self._wr_closed),
        )
        if scalar:
            return TrackPoint(*(float(f[0]) for f in fields))
        return TrackPoint(*(f.reshape(shape) for f in fields))

    def project(self, x: ArrayLike, y: ArrayLike, iterations: int = 6,
                s_guess: ArrayLike | None = None) -> tuple[Any, Any]:
        """Closest point on the centreline: its arc length and the signed lateral offset.

        Starts at the nearest sample (or at ``s_guess``) and refines with Newton
        iterations on the spline, ``d/ds |p(s) - q|^2 = 0``; each step is limited to one
        sample spacing. Where two parts of the track are almost equally near (a point
        midway between the legs of a hairpin), the nearest sample decides which one is
        taken.

        Args:
            x, y: the points [m], floats or arrays (broadcast together).
            iterations: Newton iterations (6 reach machine precision in practice).
            s_guess: start arc lengths [m] instead of the nearest samples, e.g. a moving
                car's last projection moved on (then 3 or 4 iterations reach
                machine precision).

        Returns:
            ``(s, n)``: arc length of the closest centreline point in ``[0, length)`` [m]
            and lateral offset, positive to the left [m]; floats for scalar inputs,
            arrays of the broadcast shape otherwise.
        """
        xb, yb = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        shape = xb.shape
        q = np.column_stack([xb.reshape(-1), yb.reshape(-1)])
        if s_guess is None:
            _, nearest = self._tree.query(q)
            s = self._s[nearest]
        else:
            s = self.wrap(np.broadcast_to(np.asarray(s_guess, dtype=float), shape).reshape(-1))
        ds = self.spacing
        for _ in range(iterations):
            r = self._spline(s) - q
            d1, d2 = self._d1(s), self._d2(s)
            g = np.einsum("ij,ij->i", r, d1)
            speed2 = np.einsum("ij,ij->i", d1, d1)
            h = speed2 + np.einsum("ij,ij->i", r, d2)
            # Newton where the distance is convex in s, a gradient step elsewhere.
            step = -g / np.where(h > 0.1 * speed2, h, speed2)
            s = s + np.clip(step, -ds, ds)
        s = self.wrap(s)
        n = np.einsum("ij,ij->i", q - self._spline(s), _left_normal(self._d1(s)))
        if not shape:
            return float(s[0]), float(n[0])
        return s.reshape(shape), n.reshape(shape)

    def lateral_offset(self, x: ArrayLike, y: ArrayLike) -> Any:
        """Signed distance from the centreline, positive to the left [m] (see :meth:`project`)."""
        return self.project(x, y)[1]

    def room(self, x: ArrayLike, y: ArrayLike, keep: float = 0.0) -> tuple[Any, Any]:
        """Room from points to the left and right edges, less ``keep`` [m] (e.g. half a car
        width): negative beyond an edge. Floats or arrays, as ``x`` and ``y``."""
        return self.room_at(*self.project(x, y), keep=keep)

    def room_at(self, s: ArrayLike, n: ArrayLike, keep: float = 0.0) -> tuple[Any, Any]:
        """:meth:`room` of the point at arc length ``s`` and lateral offset ``n`` [m]
        (as :meth:`project` returns them)."""
        pt = self.interpolate(s)
        return pt.w_left - n - keep, pt.w_right + n - keep

    def contains(self, x: ArrayLike, y: ArrayLike, margin: float = 0.0) -> Any:
        """Whether points are on the road: ``-w_right + margin <= n <= w_left - margin``.

        Args:
            x, y: the points [m], floats or arrays.
            margin: distance to keep from each boundary [m]; negative to allow beyond.

        Returns:
            A bool for scalar inputs, a boolean array otherwise.
        """
        s, n = self.project(x, y)
        w_left = np.interp(s, self._s_closed, self._wl_closed)
        w_right = np.interp(s, self._s_closed, self._wr_closed)
        inside = (n >= -w_right + margin) & (n <= w_left - margin)
        return bool(inside) if np.ndim(inside) == 0 else inside

    @cached_property
    def _tree(self) -> cKDTree:
        return cKDTree(self.centreline)

    # -- output -------------------------------------------------------------------------

    def to_csv(self, path: str | Path) -> None:
        """Write the samples as racetrack-database CSV (``x_m,y_m,w_tr_right_m,w_tr_left_m``).

        A ``#`` header line names the columns; the loop closes implicitly (the first
        sample is not repeated). Values in metres with 6 decimals.
        """
        data = np.column_stack([self._x, self._y, self._w_right, self._w_left])
        np.savetxt(path, data, fmt="%.6f", delimiter=",", header=",".join(CSV_COLUMNS))

    # -- builder --------------------------------------------------------------------------

    @classmethod
    def from_centreline(
        cls,
        x: ArrayLike,
        y: ArrayLike,
        w_right: ArrayLike,
        w_left: ArrayLike,
        name: str = "custom",
        spacing: float = 5.0,
        *,
        max_length_km: float = MAX_LENGTH_KM,
        max_points: int = MAX_POINTS,
    ) -> Track:
        """Build a track from the points of a closed centreline polygon and its widths.

        The polygon may or may not repeat its first point at the end. A periodic cubic
        spline (chord-length parameter) is fitted through the points and resampled evenly
        in arc length; the widths are interpolated linearly along the polygon.

        Args:
            x, y: centreline points in order of travel [m].
            w_right, w_left: distances to the right/left boundary at those points [m], > 0.
            name: label of the track.
            spacing: wanted distance between samples [m]; the track gets
                ``max(round(length / spacing), MIN_SAMPLES)`` samples.
            max_length_km: longest centreline accepted [km] (:data:`MAX_LENGTH_KM`).
            max_points: most input points and most samples accepted (:data:`MAX_POINTS`).

        Raises:
            TrackError: non-finite values, widths <= 0, fewer than 4 distinct points,
                repeated consecutive points, an open polyline (first and last points far
                apart), boundaries that cross, or a track over the size limits.
        """
        return _build(x, y, w_right, w_left, name=name, spacing=spacing, source=_Source(),
                      limits=_Limits(max_length_km, max_points))


# ---------------------------------------------------------------------------------------
# Geometry helpers.


def _read_only(a: FloatArray) -> FloatArray:
    a.flags.writeable = False
    return a


def _curvature(d1: FloatArray, d2: FloatArray) -> FloatArray:
    """Signed curvature of a plane curve from its first and second derivatives (M, 2)."""
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    return cross / np.einsum("ij,ij->i", d1, d1) ** 1.5


def _left_normal(d1: FloatArray) -> FloatArray:
    """Unit normals to the left of the tangents ``d1`` (M, 2)."""
    t = d1 / np.linalg.norm(d1, axis=1, keepdims=True)
    return np.column_stack([-t[:, 1], t[:, 0]])


def _arc_length(spline: CubicSpline, a: FloatArray, b: FloatArray) -> FloatArray:
    """Arc length of the plane curve ``spline`` from parameters ``a`` to ``b`` (elementwise).

    Gauss-Legendre quadrature with 5 nodes of the speed ``|d(x, y)/dt|``, accurate to
    about 1e-9 relative on the pieces (a fraction of the sample spacing) it is used on.
    """
    h = b - a
    t = a[:, None] + h[:, None] * _GAUSS_T[None, :]
    d1 = spline(t.reshape(-1), 1)
    speed = np.hypot(d1[:, 0], d1[:, 1]).reshape(t.shape)
    return h * (speed @ _GAUSS_W)


def _even_parameters(
    spline: CubicSpline, t_knots: FloatArray, spacing: float
) -> tuple[FloatArray, float]:
    """Parameters of points evenly spaced in arc length along the closed curve ``spline``.

    Args:
        spline: periodic spline of (x, y) in a parameter ``t`` over ``t_knots``.
        t_knots: its knots, first to last (the last closes the loop).
        spacing: wanted arc length between the points [m].

    Returns:
        ``(t, length)``: N parameters, the first ``t_knots[0]``, whose points are
        ``length / N`` apart along the curve, and the arc length of the loop [m].
    """
    # A fine grid, at least four pieces per wanted spacing, and the arc length along it.
    pieces = np.maximum(1, np.ceil(4.0 * np.diff(t_knots) / spacing)).astype(int)
    starts = np.repeat(t_knots[:-1], pieces)
    offsets = np.concatenate([np.arange(m) / m for m in pieces])
    fine = np.append(starts + offsets * np.repeat(np.diff(t_knots), pieces), t_knots[-1])
    s_fine = np.concatenate([[0.0], np.cumsum(_arc_length(spline, fine[:-1], fine[1:]))])
    length = float(s_fine[-1])
    n = max(round(length / spacing), MIN_SAMPLES)
    target = np.arange(n) * (length / n)
    # Invert s(t): a linear guess on the fine grid, then Newton steps from its grid point.
    j = np.clip(np.searchsorted(s_fine, target, side="right") - 1, 0, fine.size - 2)
    t = np.interp(target, s_fine, fine)
    for _ in range(3):
        s_t = s_fine[j] + _arc_length(spline, fine[j], t)
        d1 = spline(t, 1)
        t = t - (s_t - target) / np.hypot(d1[:, 0], d1[:, 1])
    return t, length


def _first(mask: NDArray[np.bool_]) -> int | None:
    """Index of the first True in ``mask``, or None."""
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else None


def _as_vectors(
    x: ArrayLike, y: ArrayLike, w_right: ArrayLike, w_left: ArrayLike, source: _Source
) -> list[FloatArray]:
    """The four inputs as float vectors of one length, finite, with positive widths."""
    try:
        arrays = [np.array(a, dtype=float) for a in (x, y, w_right, w_left)]
    except (TypeError, ValueError) as exc:
        raise source.error(f"expected numbers for x, y, w_right, w_left ({exc})") from None
    if any(a.ndim != 1 for a in arrays) or len({a.size for a in arrays}) != 1:
        shapes = ", ".join(f"{c} {a.shape}" for c, a in zip(source.columns, arrays, strict=True))
        raise source.error(f"expected four vectors of one length, got shapes {shapes}")
    for column, a in zip(source.columns, arrays, strict=True):
        i = _first(~np.isfinite(a))
        if i is not None:
            raise source.error(
                f"{source.row(i)}, column {column}: expected a finite number, got {a[i]!r}"
            )
    for column, a in zip(source.columns[2:], arrays[2:], strict=True):
        i = _first(a <= 0)
        if i is not None:
            raise source.error(
                f"{source.row(i)}, column {column}: expected a width > 0 m, got {a[i]:g}"
            )
    return arrays


def _build(
    x: ArrayLike,
    y: ArrayLike,
    w_right: ArrayLike,
    w_left: ArrayLike,
    *,
    name: str,
    spacing: float,
    source: _Source,
    limits: _Limits,
) -> Track:
    """Validate a closed centreline polygon, fit, resample evenly and check the boundaries.

    The size limits are checked on the polygon before the spline is fitted (a huge track
    would otherwise allocate samples without bound) and again on the fitted length.
    """
    try:
        step = float(spacing)
    except (TypeError, ValueError):
        step = math.nan
    if not (math.isfinite(step) and step > 0):
        raise source.error(f"spacing: expected a finite number of metres > 0, got {spacing!r}")
    px, py, wr, wl = _as_vectors(x, y, w_right, w_left, source)
    limits.check_points(px.size, "centreline points", source)
    rows = np.arange(px.size)  # input row of each point kept

    def segment_lengths() -> FloatArray:
        return np.hypot(np.roll(px, -1) - px, np.roll(py, -1) - py)

    if px.size >= 2:
        seg = segment_lengths()
        if seg[-1] <= _COINCIDENT * seg.sum():  # the last point repeats the first: drop it
            px, py, wr, wl, rows = px[:-1], py[:-1], wr[:-1], wl[:-1], rows[:-1]
    if px.size < MIN_INPUT_POINTS:
        raise source.error(
            f"too few points: {px.size} distinct centreline points, need at least "
            f"{MIN_INPUT_POINTS}"
        )
    seg = segment_lengths()
    perimeter = float(seg.sum())
    limits.check_length(perimeter, source)
    limits.check_points(round(perimeter / step), f"samples at {step:g} m spacing", source)
    i = _first(seg <= _COINCIDENT * perimeter)
    if i is not None:
        j = (i + 1) % px.size
        raise source.error(
            f"{source.row(int(rows[j]))}: point ({px[j]:g}, {py[j]:g}) repeats "
            f"{source.row(int(rows[i]))} (zero-length segment); consecutive points must differ"
        )
    gap, typical = float(seg[-1]), float(np.median(seg[:-1]))
    if gap > 5.0 * typical and gap > 50.0:
        raise source.error(
            f"centreline is not closed: the first and last points ({source.row(int(rows[0]))}"
            f" and {source.row(int(rows[-1]))}) are {gap:.1f} m apart while points are "
            f"typically {typical:.1f} m apart; a circuit's last point must lie near its first"
        )

    # Periodic spline in the chord-length parameter t, then even resampling in arc length.
    t_knots = np.concatenate([[0.0], np.cumsum(seg)])
    closed = np.column_stack([np.append(px, px[0]), np.append(py, py[0])])
    rough = CubicSpline(t_knots, closed, bc_type="periodic")
    t, length = _even_parameters(rough, t_knots, step)
    n = t.size
    for attempt in range(5):
        # The spline through the new samples is a slightly different curve: re-space the
        # samples along it until the spacing is even to _SPACING_TOLERANCE.
        points = rough(t)
        knots = np.arange(n + 1) * (length / n)
        fine = CubicSpline(knots, np.vstack([points, points[:1]]), bc_type="periodic")
        pieces = _arc_length(fine, knots[:-1], knots[1:])
        length = float(pieces.sum())  # the curve does not change with the knots' scale
        if attempt == 4 or np.max(np.abs(pieces * n / length - 1.0)) < _SPACING_TOLERANCE:
            break
        along = np.concatenate([[0.0], np.cumsum(pieces)])
        t = np.interp(np.arange(n) * (length / n), along, np.append(t, t_knots[-1]))
    w_right_s = np.interp(t, t_knots, np.append(wr, wr[0]))
    w_left_s = np.interp(t, t_knots, np.append(wl, wl[0]))
    limits.check_length(length, source)  # the spline is a little longer than the polygon
    track = Track(name, points[:, 0], points[:, 1], w_right_s, w_left_s, length)

    def near(k: int) -> str:
        """The input row nearest to sample ``k``, to point the user at their data."""
        i = int(np.argmin(np.abs(t_knots - t[k]))) % px.size  # the last knot is row 0
        return source.row(int(rows[i]))

    _check_boundaries(track, source, near)
    return track


def _check_boundaries(track: Track, source: _Source, near: Callable[[int], str]) -> None:
    """Raise TrackError if a boundary folds over itself or the boundaries cross."""
    k = track.curvature
    inside = np.where(k > 0, track.w_left, track.w_right)
    ratio = inside * np.abs(k)  # >= 1: radius not larger than the inside width
    worst = int(np.argmax(ratio))
    if ratio[worst] >= 1.0:
        side = "left" if k[worst] > 0 else "right"
        raise source.error(
            f"boundaries cross: at s = {track.s[worst]:.1f} m (sample {worst}, near "
            f"{near(worst)}) the centreline turns {side} with radius {1 / abs(k[worst]):.2f} m,"
            f" not larger than the {side} width {inside[worst]:.2f} m, so the {side} "
            f"boundary folds over itself"
        )
    crossing = _boundary_crossing(track.left_boundary, track.right_boundary)
    if crossing is not None:
        (side_a, a), (side_b, b) = crossing
        what = (
            f"the {side_a} boundary crosses itself"
            if side_a == side_b
            else "the left and right boundaries cross"
        )
        raise source.error(
            f"boundaries cross: {what} near s = {track.s[a]:.1f} m (sample {a}, near "
            f"{near(a)}) and s = {track.s[b]:.1f} m (sample {b}, near {near(b)}); "
            f"parts of the track overlap"
        )


def _boundary_crossing(
    left: FloatArray, right: FloatArray
) -> tuple[tuple[str, int], tuple[str, int]] | None:
    """First pair of crossing segments among two closed polylines, or None.

    Segments can only cross when their midpoints are closer than the longest segment, so
    a k-d tree of the midpoints gives the candidate pairs (O(N log N)); an exact
    orientation test decides. Segments sharing a vertex do not count.

    Returns:
        ``((side, i), (side, j))`` with side ``"left"`` or ``"right"`` and the index of
        the segment's first vertex, or None when nothing crosses.
    """
    n = left.shape[0]
    start = np.vstack([left, right])
    end = np.vstack([np.roll(left, -1, axis=0), np.roll(right, -1, axis=0)])
    owner = np.repeat([0, 1], n)
    index = np.tile(np.arange(n), 2)
    mid = 0.5 * (start + end)
    reach = float(np.max(np.linalg.norm(end - start, axis=1)))
    pairs = cKDTree(mid).query_pairs(reach, output_type="ndarray")
    if pairs.size == 0:
        return None
    i, j = pairs[:, 0], pairs[:, 1]
    gap = np.abs(index[i] - index[j])
    neighbours = (owner[i] == owner[j]) & ((gap == 1) | (gap == n - 1))
    i, j = i[~neighbours], j[~neighbours]

    def orient(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
        return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])

    p, q, r, t = start[i], end[i], start[j], end[j]
    cross = (orient(p, q, r) * orient(p, q, t) < 0) & (orient(r, t, p) * orient(r, t, q) < 0)
    if not cross.any():
        return None
    hits = np.column_stack([i[cross], j[cross]])
    first = hits[np.argmin(hits.min(axis=1))]
    sides = ("left", "right")
    a, b = sorted(int(v) for v in first)
    return (sides[owner[a]], int(index[a])), (sides[owner[b]], int(index[b]))


# ---------------------------------------------------------------------------------------
# CSV files.


_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
"""A column name in a header."""

_BLANKS = " \t\r"  # stripped around lines and fields; other (non-ASCII) spaces are not

# Control characters other than tab, line feed and carriage return: a binary file.
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")

_FILE_KINDS: tuple[tuple[Callable[[int], bool], str], ...] = (
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a named pipe"),
    (stat.S_ISSOCK, "a socket"),
)


def _read_text(p: Path, label: str, limits: _Limits) -> str:
    """The text of a regular file of at most ``limits.max_bytes``, UTF-8, not binary.

    The file's kind and size are checked before it is opened: reading ``/dev/zero`` or a
    named pipe would never end, and a huge file would fill the memory.
    """
    try:
        info = p.stat()
    except FileNotFoundError:
        raise TrackError(f"{label}: no such file") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL character in the path
        reason = getattr(exc, "strerror", None) or exc
        raise TrackError(f"{label}: cannot read the file ({reason})") from None
    if stat.S_ISDIR(info.st_mode):
        raise TrackError(f"{label}: is a directory, expected a CSV file")
    if not stat.S_ISREG(info.st_mode):
        kind = next((k for test, k in _FILE_KINDS if test(info.st_mode)), "a special file")
        raise TrackError(f"{label}: not a regular file ({kind}), expected a CSV file")

    def check_size(size: int) -> None:
        if size > limits.max_bytes:
            raise TrackError(
                f"{label}: the file has more than {limits.max_bytes} bytes, the most a track "
                f"of max_points = {limits.max_points} points may take; pass a larger "
                f"max_points (racing-lib: --max-track-points) to read it"
            )

    check_size(info.st_size)
    try:
        with p.open("rb") as file:
            data = file.read(limits.max_bytes + 1)  # bounded: the size may have lied
    except OSError as exc:
        raise TrackError(f"{label}: cannot read the file ({exc.strerror or exc})") from None
    check_size(len(data))
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise TrackError(
            f"{label}: not a UTF-8 text file (byte {exc.start}), expected a CSV file"
        ) from None
    bad = _CONTROL.search(text)
    if bad is not None:
        line = text.count("\n", 0, bad.start()) + 1
        raise TrackError(
            f"{label}: line {line}: binary content (control character "
            f"U+{ord(bad.group()):04X}), expected a CSV text file"
        )
    return text


def _reads_as_number(field: str) -> bool:
    """Whether Python reads ``field`` as a number (then a line holding it is data)."""
    try:
        float(field)
    except ValueError:
        return False
    return True


def _header(line: str) -> list[str] | None:
    """The column names if ``line`` (stripped, before any data row) is a header, else None.

    An uncommented line is a header when none of its fields reads as a number. A ``#``
    line is a header when it is a comma-separated list of at least two names (letters,
    digits, underscores) of which one is a known column, such as
    ``# x_m,y_m,w_tr_right_m,w_tr_left_m``; any other ``#`` line is a comment.
    """
    commented = line.startswith("#")
    fields = [f.strip(_BLANKS) for f in (line[1:] if commented else line).split(",")]
    if not commented:
        return None if any(_reads_as_number(f) for f in fields) else fields
    names = len(fields) >= 2 and all(_NAME.fullmatch(f) for f in fields)
    return fields if names and any(f.lower() in CSV_COLUMNS for f in fields) else None


def _column_order(fields: list[str], where: str) -> tuple[str, ...]:
    """The header's column names (lower case, file order); refuses unknown, repeated or
    missing names. ``where`` starts the message, e.g. ``"track.csv: line 1"``."""
    names = tuple(f.lower() for f in fields)
    expected = f"expected the columns {','.join(CSV_COLUMNS)} in any order"
    for field, lower in zip(fields, names, strict=True):
        if lower not in CSV_COLUMNS:
            raise TrackError(f"{where}: unknown column {field!r} in the header; {expected}")
        if names.count(lower) > 1:
            raise TrackError(f"{where}: column {field!r} appears twice in the header")
    missing = [c for c in CSV_COLUMNS if c not in names]
    if missing:
        raise TrackError(f"{where}: the header lacks {','.join(missing)}; {expected}")
    return names


def _data_row(line: str, where: str, names: tuple[str, ...]) -> list[float]:
    """One data line's values in the order of :data:`CSV_COLUMNS` [m]; ``names`` are the
    columns in file order."""
    fields = [f.strip(_BLANKS) for f in line.split(",")]
    if len(fields) != len(names):
        raise TrackError(
            f"{where}: expected {len(names)} comma-separated fields ({','.join(names)}), "
            f"got {len(fields)}"
        )
    values: dict[str, float] = {}
    for column, field in zip(names, fields, strict=True):
        try:
            values[column] = read_number(field)
        except ValueError as exc:
            raise TrackError(f"{where}, column {column}: {exc}") from None
    return [values[c] for c in CSV_COLUMNS]


def _parse(text: str, label: str, limits: _Limits) -> tuple[FloatArray, list[int]]:
    """The data rows of a CSV text, columns in the order of :data:`CSV_COLUMNS` [m], and
    the 1-based line number of each. Without a header the columns are in that order."""
    names, header_line = CSV_COLUMNS, 0
    values: list[list[float]] = []
    line_numbers: list[int] = []
    for number, raw in enumerate(text.split("\n"), start=1):
        line = raw.strip(_BLANKS)
        if not line:
            continue
        fields = None if values else _header(line)
        if fields is not None:
            found = _column_order(fields, f"{label}: line {number}")
            if header_line and found != names:
                raise TrackError(
                    f"{label}: line {number}: header {','.join(found)} differs from the "
                    f"header on line {header_line} ({','.join(names)})"
                )
            names, header_line = found, number
            continue
        if line.startswith("#"):
            continue
        values.append(_data_row(line, f"{label}: line {number}", names))
        line_numbers.append(number)
        if len(values) > limits.max_points:  # stop reading: the rest is not needed
            limits.check_points(len(values), f"data rows (line {number})",
                                _Source(prefix=f"{label}: "))
    if not values:
        raise TrackError(f"{label}: no data rows, expected lines of {','.join(names)}")
    return np.array(values), line_numbers


def load_csv(
    path: str | Path,
    name: str | None = None,
    spacing: float = 5.0,
    *,
    max_length_km: float = MAX_LENGTH_KM,
    max_points: int = MAX_POINTS,
) -> Track:
    """Read a track in the racetrack-database CSV format.

    Every data line holds the centreline point and the distances to the right and left
    boundaries in metres, ``x_m,y_m,w_tr_right_m,w_tr_left_m``, as ASCII numbers. A header
    naming these columns (commented, ``# x_m,y_m,w_tr_right_m,w_tr_left_m`` as in the
    racetrack database, or not) may list them in any order: the columns are read by
    name. A header naming any other column is refused. Without a header the columns are
    in the order above. Other ``#`` lines and blank lines are skipped. The loop closes
    implicitly (the last row connects to the first); repeating the first row at the end
    is allowed.

    Args:
        path: the CSV file: a regular file of at most 256 bytes per ``max_points`` (plus
            64 KiB), UTF-8 text.
        name: label of the track; the file name without extension by default.
        spacing: sample spacing of the resampled track [m] (see :meth:`Track.from_centreline`).
        max_length_km: longest centreline accepted [km] (:data:`MAX_LENGTH_KM`).
        max_points: most data rows and resampled samples accepted (:data:`MAX_POINTS`).

    Raises:
        TrackError: naming the file, the 1-based line number and the column: missing,
            unreadable, not a regular file, too large or binary file; a header with an
            unknown, repeated or missing column; no data rows; a row without 4 fields; a
            value that is not a finite ASCII number; a width <= 0; fewer than 4 points;
            repeated consecutive points; a centreline that is not closed; boundaries that
            cross; more than ``max_points`` rows or a track over ``max_length_km``.
    """
    limits = _Limits(max_length_km, max_points)
    label = str(path)
    p = Path(path)
    data, line_numbers = _parse(_read_text(p, label, limits), label, limits)
    source = _Source(
        prefix=f"{label}: ", row=lambda i: f"line {line_numbers[i]}", columns=CSV_COLUMNS
    )
    return _build(
        data[:, 0],
        data[:, 1],
        data[:, 2],
        data[:, 3],
        name=p.stem if name is None else name,
        spacing=spacing,
        source=source,
        limits=limits,
    )


# ---------------------------------------------------------------------------------------
# Built-in tracks, from segments of linearly varying curvature.


class _Segment(NamedTuple):
    """A piece of centreline whose curvature goes linearly from ``k0`` to ``k1``.

    Attributes:
        length: arc length [m].
        k0, k1: curvature at its start and end [1/m], positive turning left.
        width: total road width ``w_left + w_right`` along it [m].
    """

    length: float
    k0: float
    k1: float
    width: float

    @property
    def turn(self) -> float:
        """Change of heading along the segment [rad]."""
        return 0.5 * (self.k0 + self.k1) * self.length


def _straight(length: float, width: float) -> list[_Segment]:
    return [_Segment(length, 0.0, 0.0, width)]


def _corner(angle_deg: float, radius: float, ramp: float, width: float) -> list[_Segment]:
    """A corner turning ``angle_deg`` (positive left) at ``radius`` [m].

    Entered and left through clothoids of length ``ramp`` [m] (curvature linear in arc
    length), each turning ``ramp / (2 radius)``; the arc in between makes up the angle.
    """
    k = math.copysign(1.0 / radius, angle_deg)
    arc = abs(math.radians(angle_deg)) * radius - ramp
    if arc <= 0:
        raise ValueError(f"corner of {angle_deg} deg at {radius} m is too short for ramps {ramp}")
    ramps = [
        _Segment(ramp, 0.0, k, width),
        _Segment(arc, k, k, width),
        _Segment(ramp, k, 0.0, width),
    ]
    return ramps if ramp > 0 else [ramps[1]]


def _trace(segments: Sequence[_Segment], step: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Integrate segments into a centreline starting at the origin heading along +x.

    Args:
        segments: the pieces, in order.
        step: wanted distance between output points [m]; each segment gets a whole number
            of steps.

    Returns:
        ``(s, x, y)`` of the points, including the final end point [m].
    """
    lengths = np.array([g.length for g in segments])
    if np.any(lengths <= 0):
        raise ValueError(f"segment lengths must be > 0, got {lengths.min()}")
    k0 = np.array([g.k0 for g in segments])
    k1 = np.array([g.k1 for g in segments])
    starts = np.concatenate([[0.0], np.cumsum(lengths)])
    theta0 = np.concatenate([[0.0], np.cumsum(0.5 * (k0 + k1) * lengths)])
    counts = np.maximum(1, np.ceil(lengths / step)).astype(int)
    s = np.append(
        np.concatenate(
            [
                a + np.arange(m) * (ell / m)
                for a, ell, m in zip(starts[:-1], lengths, counts, strict=True)
            ]
        ),
        starts[-1],
    )

    def heading(u: FloatArray, seg: NDArray[np.int_]) -> FloatArray:
        local = u - starts[seg]
        slope = (k1[seg] - k0[seg]) / lengths[seg]
        return theta0[seg] + k0[seg] * local + 0.5 * slope * local**2

    a, h = s[:-1], np.diff(s)
    seg = np.repeat(np.arange(len(segments)), counts)
    u = a[:, None] + h[:, None] * _GAUSS_T[None, :]
    th = heading(u, seg[:, None])
    dx = h * (np.cos(th) @ _GAUSS_W)
    dy = h * (np.sin(th) @ _GAUSS_W)
    x = np.concatenate([[0.0], np.cumsum(dx)])
    y = np.concatenate([[0.0], np.cumsum(dy)])
    return s, x, y


def _widths(segments: Sequence[_Segment], s: FloatArray, blend: float) -> FloatArray:
    """Total width at arc lengths ``s`` [m], changing linearly over ``blend`` [m] between
    segments of different widths (centred on the joint), periodic over the loop."""
    knots_s: list[float] = []
    knots_w: list[float] = []
    start = 0.0
    for g in segments:
        end = start + g.length
        if g.length > blend:
            knots_s += [start + 0.5 * blend, end - 0.5 * blend]
            knots_w += [g.width, g.width]
        else:
            knots_s.append(0.5 * (start + end))
            knots_w.append(g.width)
        start = end
    return np.interp(s, knots_s, knots_w, period=start)


def _track_from_segments(
    name: str, segments: Sequence[_Segment], spacing: float = 5.0, blend: float = 50.0
) -> Track:
    """Trace segments (which must close), split the width equally and build the track."""
    s, x, y = _trace(segments, step=1.0)
    width = _widths(segments, s, blend)
    return Track.from_centreline(x, y, width / 2, width / 2, name=name, spacing=spacing)


def _close_with_straights(segments: Sequence[_Segment], i: int, j: int) -> list[_Segment]:
    """Lengthen or shorten straights ``i`` and ``j`` so that the centreline ends where it
    starts (the total turn must already be a multiple of 2 pi).

    A straight's length only moves everything after it along its direction, so the end
    point is linear in the two lengths: one 2x2 solve closes the loop exactly.
    """
    _, x, y = _trace(segments, step=5.0)
    theta = np.cumsum([0.0] + [g.turn for g in segments])
    dirs = np.array([[math.cos(theta[k]), math.sin(theta[k])] for k in (i, j)]).T
    di, dj = np.linalg.solve(dirs, [-x[-1], -y[-1]])
    out = list(segments)
    out[i] = segments[i]._replace(length=segments[i].length + di)
    out[j] = segments[j]._replace(length=segments[j].length + dj)
    if min(out[i].length, out[j].length) <= 0:
        raise ValueError("closing the loop needs a straight of negative length")
    return out


# Indianapolis Motor Speedway, public dimensions (the imperial figures are exact).
_MILE = 1609.344  # m
_FOOT = 0.3048  # m
IMS_LENGTH = 2.5 * _MILE  # 4023.36 m
IMS_STRAIGHT = 0.625 * _MILE  # 1005.84 m
IMS_CHUTE = 0.125 * _MILE  # 201.168 m
IMS_TURN = 0.25 * _MILE  # 402.336 m, each a quarter circle
IMS_TURN_RADIUS = IMS_TURN / (math.pi / 2)  # 256.13 m
IMS_STRAIGHT_WIDTH = 50 * _FOOT  # 15.24 m
IMS_TURN_WIDTH = 60 * _FOOT  # 18.288 m
IMS_TRANSITION = 40.0  # m, clothoid at each straight/turn joint (ours, see _ims)


@cache
def _ims() -> Track:
    """Indianapolis Motor Speedway: a 2.5 mi (4023.36 m) flat rectangle with rounded corners.

    Public dimensions: two 0.625 mi (1005.84 m) straights and two 0.125 mi (201.168 m)
    short chutes, 50 ft (15.24 m) wide; four 90-degree turns, each 0.25 mi (402.336 m)
    long, so of radius 256.13 m, and 60 ft (18.288 m) wide.

    One change of ours: the published straights and arcs meet with a jump in curvature,
    which a cubic spline sampled every 5 m cannot follow (it overshoots the curvature by
    15 %). Each joint is therefore a 40 m clothoid (curvature linear in arc length) centred
    on the published tangent point. Radius, turn angles, lap length and widths stay as
    published; the centreline moves by at most 40^2 / (24 R) = 0.26 m. Widths change
    linearly over 50 m centred on each joint and are split equally left and right. The
    9 deg 12 min banking of the turns is ignored: the paper's model assumes a flat road.
    Run counter-clockwise (left turns); s = 0 is the middle of the front straight.
    """
    r, k = IMS_TRANSITION, 1.0 / IMS_TURN_RADIUS
    turn = [
        _Segment(r, 0.0, k, IMS_TURN_WIDTH),
        _Segment(IMS_TURN - r, k, k, IMS_TURN_WIDTH),
        _Segment(r, k, 0.0, IMS_TURN_WIDTH),
    ]
    half = _straight(IMS_STRAIGHT / 2 - r / 2, IMS_STRAIGHT_WIDTH)
    chute = _straight(IMS_CHUTE - r, IMS_STRAIGHT_WIDTH)
    back = _straight(IMS_STRAIGHT - r, IMS_STRAIGHT_WIDTH)
    segments = half + turn + chute + turn + back + turn + chute + turn + half
    return _track_from_segments("ims", segments)


@cache
def _road() -> Track:
    """A 4.2 km road course of our own design, 11 to 14 m wide, run counter-clockwise.

    An 800 m main straight into a heavy-braking left (R 45 m), a fast right (R 300 m)
    and a long left sweeper (R 250 m), a back straight broken by a left-right chicane
    (R 30 m), a left hairpin (R 18 m), a medium right (R 70 m) and left (R 100 m), and a
    fast left (R 220 m) back onto the main straight. Every corner is entered and left
    through clothoids. Two straights are adjusted so the loop closes exactly. s = 0 is
    150 m down the main straight; the road is 14 m wide at the hairpin, 13 m at turn 1,
    11 m in the last corner and 12 m elsewhere.
    """
    w = 12.0
    segments = [
        *_straight(650.0, w),  # main straight, after the start line
        *_corner(90.0, 45.0, 30.0, 13.0),  # turn 1: heavy braking, left
        *_straight(150.0, w),  # closes the loop (north-south)
        *_corner(-40.0, 300.0, 50.0, w),  # fast right
        *_corner(130.0, 250.0, 60.0, w),  # long fast left sweeper
        *_straight(300.0, w),  # back straight
        *_corner(50.0, 30.0, 15.0, w),  # chicane: left ...
        *_corner(-50.0, 30.0, 15.0, w),  # ... right
        *_straight(200.0, w),  # back straight; closes the loop (east-west)
        *_corner(150.0, 18.0, 25.0, 14.0),  # hairpin, left
        *_straight(280.0, w),
        *_corner(-90.0, 70.0, 30.0, w),  # medium right
        *_straight(150.0, w),
        *_corner(60.0, 100.0, 30.0, w),  # medium left
        *_straight(100.0, w),
        *_corner(60.0, 220.0, 40.0, 11.0),  # fast left onto the main straight
        *_straight(150.0, w),  # main straight, up to the start line
    ]
    straights = [k for k, g in enumerate(segments) if g.k0 == g.k1 == 0.0]
    closed = _close_with_straights(segments, straights[1], straights[3])
    return _track_from_segments("road", closed)


_BUILTINS: dict[str, Callable[[], Track]] = {"ims": _ims, "road": _road}


def builtin_tracks() -> tuple[str, ...]:
    """Names of the built-in tracks, for :func:`load`."""
    return tuple(_BUILTINS)


def load(
    name_or_path: str | Path,
    *,
    max_length_km: float = MAX_LENGTH_KM,
    max_points: int = MAX_POINTS,
) -> Track:
    """A built-in track by name (``"ims"``, ``"road"``; any case) or a CSV file by path.

    Built-in tracks are built once and cached; :class:`Track` is immutable, so sharing
    them is safe. Anything that is not a built-in name is read with :func:`load_csv`; a
    built-in name wins over a file of the same name in the working directory (pass a
    :class:`~pathlib.Path` or ``./ims`` to read the file).

    Args:
        name_or_path: a built-in name or the path of a CSV file.
        max_length_km: longest track accepted [km] (:data:`MAX_LENGTH_KM`), built-in or not.
        max_points: most CSV rows and samples accepted (:data:`MAX_POINTS`).

    Raises:
        TrackError: neither a built-in name nor an existing file, a bad file, or a track
            over the size limits.
    """
    limits = _Limits(max_length_km, max_points)
    key = str(name_or_path).strip().lower()
    if isinstance(name_or_path, str) and key in _BUILTINS:
        track = _BUILTINS[key]()
        source = _Source(prefix=f"{track.name}: ")
        limits.check_length(track.length, source)
        limits.check_points(len(track), "samples", source)
        return track
    if isinstance(name_or_path, str) and not Path(name_or_path).exists():
        raise TrackError(
            f"no built-in track or file named {str(name_or_path)!r}; built-in tracks: "
            + ", ".join(builtin_tracks())
        )
    return load_csv(name_or_path, max_length_km=max_length_km, max_points=max_points)
