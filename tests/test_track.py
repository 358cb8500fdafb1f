"""Tests of racing_lib.track: built-in tracks, geometry, projection, CSV reading and errors."""

from __future__ import annotations

import math
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest

from racing_lib import track as track_module
from racing_lib.track import Track, TrackError, builtin_tracks, load, load_csv

HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m"


def circle_rows(radius: float = 100.0, n: int = 40, width: float = 5.0) -> list[str]:
    """CSV data rows of a counter-clockwise circle centred on the origin."""
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return [f"{radius * math.cos(p):.6f},{radius * math.sin(p):.6f},{width},{width}" for p in phi]


def write_csv(tmp_path: Path, rows: list[str], header: str | None = HEADER) -> Path:
    """Write rows (with an optional header line) to a CSV file in tmp_path."""
    path = tmp_path / "track.csv"
    lines = ([header] if header is not None else []) + rows
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def circle() -> Track:
    """A counter-clockwise circle of radius 100 m, 5 m to each side."""
    phi = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)
    n = phi.size
    return Track.from_centreline(
        100 * np.cos(phi), 100 * np.sin(phi), np.full(n, 5.0), np.full(n, 5.0), name="circle"
    )


def segments_cross(a: np.ndarray, b: np.ndarray) -> bool:
    """Brute-force test: does any segment of closed polyline a properly cross one of b?

    Segments sharing a vertex (neighbours, when a is b) are skipped.
    """
    p, q = a, np.roll(a, -1, axis=0)
    r, t = b, np.roll(b, -1, axis=0)

    def orient(o, u, v):
        return (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (
            v[..., 0] - o[..., 0]
        )

    P, Q, R, T = p[:, None], q[:, None], r[None, :], t[None, :]
    hit = (orient(P, Q, R) * orient(P, Q, T) < 0) & (orient(R, T, P) * orient(R, T, Q) < 0)
    if a is b:
        i, j = np.indices(hit.shape)
        gap = np.abs(i - j)
        hit &= (gap > 1) & (gap < len(a) - 1)
    return bool(hit.any())


# --- built-in tracks ----------------------------------------------------------------------


def test_builtin_track_names() -> None:
    """builtin_tracks() lists ims and road, and load() accepts them in any case."""
    assert builtin_tracks() == ("ims", "road")
    assert load("IMS") is load("ims")
    assert load(" Road ").name == "road"


def test_ims_length_is_2_5_miles_within_half_percent() -> None:
    """IMS lap length is 2.5 mi = 4023.36 m to 0.5 % (in fact to 1e-6)."""
    ims = load("ims")
    assert ims.length == pytest.approx(4023.36, rel=5e-3)
    assert ims.length == pytest.approx(4023.36, rel=1e-6)


def test_ims_min_radius_is_published_turn_radius() -> None:
    """IMS smallest radius is the turn radius 402.336 m / (pi/2) = 256.1 m, within 2 %."""
    ims = load("ims")
    assert ims.min_radius == pytest.approx(402.336 / (math.pi / 2), rel=0.02)
    assert ims.min_radius <= 402.336 / (math.pi / 2) * 1.001  # the turns are reached


def test_ims_widths_between_straight_and_turn_widths() -> None:
    """IMS total width lies in [15.24, 18.288] m, reaches both, split equally left/right."""
    ims = load("ims")
    low, high = ims.width_range
    assert low == pytest.approx(15.24) and high == pytest.approx(18.288)
    np.testing.assert_allclose(ims.w_left, ims.w_right)


def test_ims_starts_on_front_straight_counter_clockwise() -> None:
    """IMS s = 0 is on a straight heading +x, and the lap turns left (counter-clockwise)."""
    ims = load("ims")
    assert ims.direction == "counter-clockwise"
    start = ims.interpolate(0.0)
    assert start.heading == pytest.approx(0.0, abs=1e-6)
    assert start.curvature == pytest.approx(0.0, abs=1e-6)
    assert np.all(ims.curvature > -1e-4)


def test_road_length_between_3_and_5_km() -> None:
    """The road course is 3 to 5 km long."""
    assert 3000.0 <= load("road").length <= 5000.0


def test_road_has_a_hairpin() -> None:
    """The road course has a hairpin: smallest radius below 25 m (but above 10 m)."""
    assert 10.0 < load("road").min_radius < 25.0


def test_road_turns_both_ways() -> None:
    """The road course has left and right turns tighter than 100 m radius."""
    k = load("road").curvature
    assert np.any(k > 1 / 100) and np.any(k < -1 / 100)


def test_road_boundaries_do_not_cross() -> None:
    """The road's boundaries cross neither themselves nor each other (brute-force check)."""
    road = load("road")
    left, right = road.left_boundary, road.right_boundary
    assert not segments_cross(left, left)
    assert not segments_cross(right, right)
    assert not segments_cross(left, right)
    assert np.all(road.w_left * np.maximum(road.curvature, 0) < 1)
    assert np.all(road.w_right * np.maximum(-road.curvature, 0) < 1)


def test_road_width_is_11_to_14_m() -> None:
    """The road course is 11 to 14 m wide."""
    low, high = load("road").width_range
    assert low >= 11.0 - 1e-9 and high <= 14.0 + 1e-9


@pytest.mark.parametrize("name", ["ims", "road"])
def test_builtin_samples_evenly_spaced(name: str) -> None:
    """Built-in samples are about 5 m apart, even in arc length to 0.1 %."""
    tr = load(name)
    sub = 16
    s = (tr.s[:, None] + tr.spacing * np.arange(sub + 1)[None, :] / sub).reshape(-1)
    p = tr.interpolate(s)
    xy = np.stack([p.x, p.y], axis=-1).reshape(len(tr), sub + 1, 2)
    arcs = np.linalg.norm(np.diff(xy, axis=1), axis=2).sum(axis=1)
    assert np.max(np.abs(arcs / tr.spacing - 1)) < 1e-3
    assert tr.spacing == pytest.approx(5.0, rel=0.01)
    assert arcs.sum() == pytest.approx(tr.length, rel=1e-4)


@pytest.mark.parametrize("name", ["ims", "road"])
def test_builtin_loads_in_under_0_3_s(name: str) -> None:
    """Building a built-in track from scratch (cache cleared) takes less than 0.3 s."""
    builder = track_module._BUILTINS[name]
    best = math.inf
    for _ in range(3):
        builder.cache_clear()
        start = time.perf_counter()
        load(name)
        best = min(best, time.perf_counter() - start)
    assert best < 0.3


def test_tracks_are_read_only() -> None:
    """Track arrays cannot be modified (built-in tracks are cached and shared)."""
    ims = load("ims")
    for a in (ims.x, ims.y, ims.s, ims.w_left, ims.w_right, ims.curvature, ims.normals):
        with pytest.raises(ValueError):
            a[0] = 1.0


# --- geometry on a circle -----------------------------------------------------------------


def test_circle_length_and_curvature(circle: Track) -> None:
    """A circle of radius 100 m: length 2 pi 100 m to 0.1 %, curvature 0.01 1/m, min radius."""
    assert circle.length == pytest.approx(2 * math.pi * 100, rel=1e-3)
    np.testing.assert_allclose(circle.curvature, 0.01, rtol=2e-3)
    assert circle.min_radius == pytest.approx(100.0, rel=2e-3)
    assert circle.direction == "counter-clockwise"


def test_circle_normals_point_inward(circle: Track) -> None:
    """For a counter-clockwise circle the left normals point to the centre."""
    radial = circle.centreline / np.linalg.norm(circle.centreline, axis=1, keepdims=True)
    np.testing.assert_allclose(circle.normals, -radial, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(circle.left_boundary, axis=1), 95.0, atol=1e-3)
    np.testing.assert_allclose(np.linalg.norm(circle.right_boundary, axis=1), 105.0, atol=1e-3)


def test_circle_heading_is_tangent(circle: Track) -> None:
    """On a CCW circle the heading is the polar angle plus pi/2, wrapped to (-pi, pi]."""
    phi = np.arctan2(circle.y, circle.x)
    expected = np.angle(np.exp(1j * (phi + np.pi / 2)))
    np.testing.assert_allclose(np.angle(np.exp(1j * (circle.heading - expected))), 0, atol=1e-5)
    assert np.all(np.abs(circle.heading) <= np.pi)


def test_circle_project_outside_is_right(circle: Track) -> None:
    """A point at radius 103 m is 3 m to the RIGHT of a CCW circle: n = -3; s = 100 phi."""
    s, n = circle.project(103.0 * math.cos(1.0), 103.0 * math.sin(1.0))
    assert isinstance(s, float) and isinstance(n, float)
    assert n == pytest.approx(-3.0, abs=1e-4)
    assert s == pytest.approx(100.0 * circle.length / (2 * math.pi * 100), abs=1e-3)
    assert circle.lateral_offset(0.0, 97.0) == pytest.approx(3.0, abs=1e-4)


def test_project_is_vectorised(circle: Track) -> None:
    """project() keeps the broadcast shape of its inputs and wraps s into [0, length)."""
    phi = np.linspace(-np.pi, np.pi, 12).reshape(3, 4)
    r = np.linspace(96, 104, 12).reshape(3, 4)
    s, n = circle.project(r * np.cos(phi), r * np.sin(phi))
    assert s.shape == n.shape == (3, 4)
    np.testing.assert_allclose(n, 100 - r, atol=1e-3)
    assert np.all((s >= 0) & (s < circle.length))


def test_circle_contains_at_the_edges(circle: Track) -> None:
    """contains() is true just inside both boundaries, false just outside, honours margin."""
    r = np.array([94.9, 95.1, 100.0, 104.9, 105.1])
    np.testing.assert_array_equal(circle.contains(r, 0 * r), [False, True, True, True, False])
    assert circle.contains(0.0, 104.0) is True
    assert circle.contains(0.0, 104.0, margin=1.5) is False
    assert circle.contains(0.0, 105.5, margin=-1.0) is True


def test_interpolate_is_periodic(circle: Track) -> None:
    """interpolate(s) equals interpolate(s + length) and gives floats for a scalar."""
    a = circle.interpolate(12.3)
    b = circle.interpolate(12.3 + circle.length)
    c = circle.interpolate(12.3 - 2 * circle.length)
    for u, v, w in zip(a, b, c, strict=True):
        assert isinstance(u, float)
        assert u == pytest.approx(v, abs=1e-9) and u == pytest.approx(w, abs=1e-9)
    assert a.curvature == pytest.approx(0.01, rel=2e-3)
    assert a.w_left == pytest.approx(5.0) and a.w_right == pytest.approx(5.0)
    assert math.hypot(a.x, a.y) == pytest.approx(100.0, abs=1e-3)
    arr = circle.interpolate(np.array([[0.0, 1.0], [2.0, 3.0]]))
    assert arr.x.shape == (2, 2)


def test_project_from_a_moved_on_guess_agrees_with_the_nearest_sample_start() -> None:
    """A car's last projection advanced by one control step of travel (4 m, near a
    sample spacing) is a start from which 4 Newton iterations reach the same point as
    the nearest-sample start with 6, across the start line too; room_at of it is room."""
    road = load("road")
    rng = np.random.default_rng(3)
    s_true = np.r_[rng.uniform(0, road.length, 200), road.length - 1.0, 0.5]
    n_true = rng.uniform(-6, 6, s_true.size)
    p = road.interpolate(s_true)
    qx, qy = p.x - n_true * np.sin(p.heading), p.y + n_true * np.cos(p.heading)
    s_ref, n_ref = road.project(qx, qy)
    guess = s_true - 4.0 + rng.uniform(-0.5, 0.5, s_true.size)  # last step's s, moved on
    s, n = road.project(qx, qy, iterations=4, s_guess=guess)
    ds = (s - s_ref + road.length / 2) % road.length - road.length / 2
    np.testing.assert_allclose(ds, 0.0, atol=1e-8)
    np.testing.assert_allclose(n, n_ref, atol=1e-8)
    left, right = road.room(qx, qy, keep=1.0)
    left_at, right_at = road.room_at(s, n, keep=1.0)
    np.testing.assert_allclose(left_at, left, atol=1e-8)
    np.testing.assert_allclose(right_at, right, atol=1e-8)


def test_project_matches_brute_force_on_road() -> None:
    """project() gives the true closest centreline point: distance equal to a dense search."""
    road = load("road")
    rng = np.random.default_rng(1)
    s_true = rng.uniform(0, road.length, 200)
    n_true = rng.uniform(-6, 6, 200)
    p = road.interpolate(s_true)
    qx = p.x - n_true * np.sin(p.heading)
    qy = p.y + n_true * np.cos(p.heading)
    s, n = road.project(qx, qy)
    np.testing.assert_allclose(n, n_true, atol=1e-6)
    ds = (s - s_true + road.length / 2) % road.length - road.length / 2
    np.testing.assert_allclose(ds, 0.0, atol=1e-6)
    # Arbitrary points, also far from the road: compare with a dense search.
    qx = rng.uniform(road.x.min() - 100, road.x.max() + 100, 100)
    qy = rng.uniform(road.y.min() - 100, road.y.max() + 100, 100)
    dense = road.interpolate(np.linspace(0, road.length, 100_000, endpoint=False))
    best = np.hypot(qx[:, None] - dense.x[None, :], qy[:, None] - dense.y[None, :]).min(axis=1)
    _, n = road.project(qx, qy)
    np.testing.assert_allclose(np.abs(n), best, atol=1e-3)


def test_boundaries_are_at_the_widths() -> None:
    """Boundary points project back onto the centreline at n = w_left and n = -w_right."""
    road = load("road")
    s, n = road.project(road.left_boundary[:, 0], road.left_boundary[:, 1])
    np.testing.assert_allclose(n, road.w_left, atol=1e-6)
    s, n = road.project(road.right_boundary[:, 0], road.right_boundary[:, 1])
    np.testing.assert_allclose(n, -road.w_right, atol=1e-6)


def test_from_centreline_drops_repeated_first_point() -> None:
    """A polygon that repeats its first point at the end gives the same track as one without."""
    phi = np.linspace(0, 2 * np.pi, 41)
    x, y, w = 50 * np.cos(phi), 80 * np.sin(phi), np.full(41, 4.0)
    closed = Track.from_centreline(x, y, w, w)
    open_ = Track.from_centreline(x[:-1], y[:-1], w[:-1], w[:-1])
    assert closed.length == pytest.approx(open_.length, rel=1e-12)
    assert len(closed) == len(open_)


def test_from_centreline_spacing_and_clockwise() -> None:
    """spacing sets the number of samples; a clockwise polygon gives negative curvature."""
    phi = np.linspace(0, -2 * np.pi, 30, endpoint=False)  # clockwise
    w = np.full(30, 3.0)
    tr = Track.from_centreline(200 * np.cos(phi), 200 * np.sin(phi), w, w, spacing=2.0)
    assert len(tr) == round(tr.length / 2.0)
    assert tr.direction == "clockwise"
    np.testing.assert_allclose(tr.curvature, -1 / 200, rtol=5e-3)  # 30 input points
    # A point outside a clockwise circle is to its left.
    assert tr.lateral_offset(0.0, 203.0) == pytest.approx(3.0, abs=1e-2)


def test_widths_interpolated_along_input() -> None:
    """Widths given per input point are carried to the resampled track (linear)."""
    phi = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    w_left = 4 + np.cos(phi)  # 5 m at phi = 0, 3 m at phi = pi
    tr = Track.from_centreline(100 * np.cos(phi), 100 * np.sin(phi), np.full(60, 2.0), w_left)
    assert tr.interpolate(0.0).w_left == pytest.approx(5.0, abs=1e-3)
    assert tr.interpolate(tr.length / 2).w_left == pytest.approx(3.0, abs=1e-2)
    assert tr.width_range == pytest.approx((5.0, 7.0), abs=1e-2)


# --- CSV ----------------------------------------------------------------------------------


def test_csv_round_trip(tmp_path: Path) -> None:
    """to_csv then load gives the same track: length to 0.1 %, same points."""
    road = load("road")
    path = tmp_path / "road.csv"
    road.to_csv(path)
    assert path.read_text().splitlines()[0] == HEADER
    again = load(path)
    assert again.name == "road"
    assert again.length == pytest.approx(road.length, rel=1e-3)
    assert len(again) == len(road)
    np.testing.assert_allclose(again.width_range, road.width_range, atol=1e-6)


def test_csv_header_variants(tmp_path: Path) -> None:
    """Comment lines, blank lines, an uncommented header and a repeated first row are fine."""
    rows = circle_rows()
    text = "# a comment\n# x_m,y_m,w_tr_right_m,w_tr_left_m\n\n" + "\n".join(rows) + "\n"
    (tmp_path / "a.csv").write_text(text)
    (tmp_path / "b.csv").write_text("x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows))
    (tmp_path / "c.csv").write_text("\n".join(rows + rows[:1]) + "\n")
    lengths = [load_csv(tmp_path / f"{n}.csv").length for n in "abc"]
    np.testing.assert_allclose(lengths, 2 * math.pi * 100, rtol=1e-3)
    assert load_csv(tmp_path / "a.csv", name="ring").name == "ring"


def replace_row(rows: list[str], index: int, row: str) -> list[str]:
    out = list(rows)
    out[index] = row
    return out


ROWS = circle_rows()
# data row k is on line k + 2 (line 1 is the header)
BAD_FILES = {
    "nan": (
        replace_row(ROWS, 5, "10.0,20.0,5.0,nan"),
        ["line 7", "column w_tr_left_m", "expected a finite number", "'nan'"],
    ),
    "inf": (
        replace_row(ROWS, 2, "inf,20.0,5.0,5.0"),
        ["line 4", "column x_m", "expected a finite number", "'inf'"],
    ),
    "text": (
        replace_row(ROWS, 5, "10.0,20.0,5.0,abc"),
        ["line 7, column w_tr_left_m: expected a finite number, got 'abc'"],
    ),
    "empty field": (
        replace_row(ROWS, 0, "100.0,,5.0,5.0"),
        ["line 2", "column y_m", "expected a finite number", "''"],
    ),
    "zero width": (
        replace_row(ROWS, 10, "0.0,100.0,0,5.0"),
        ["line 12", "column w_tr_right_m", "expected a width > 0 m", "got 0"],
    ),
    "negative width": (
        replace_row(ROWS, 3, ROWS[3].rsplit(",", 1)[0] + ",-2.5"),
        ["line 5", "column w_tr_left_m", "expected a width > 0 m", "got -2.5"],
    ),
    "too few points": (ROWS[:3:], ["too few points", "3 distinct", "at least 4"]),
    "empty": ([], ["no data rows", "x_m,y_m,w_tr_right_m,w_tr_left_m"]),
    "too few fields": (
        replace_row(ROWS, 2, "1.0,2.0,3.0"),
        ["line 4", "expected 4 comma-separated fields", "got 3"],
    ),
    "too many fields": (
        replace_row(ROWS, 2, ROWS[2] + ",1.0"),
        ["line 4", "expected 4 comma-separated fields", "got 5"],
    ),
    "repeated point": (
        ROWS[:8] + ROWS[7:],
        ["line 10", "repeats line 9", "zero-length segment"],
    ),
    "not closed": (
        [f"{x:.1f},0.0,5.0,5.0" for x in np.arange(0.0, 1001.0, 10.0)],
        ["not closed", "line 2 and line 102", "1000.0 m apart", "typically 10.0 m apart"],
    ),
    "boundaries cross": (circle_rows(radius=5.0, n=20, width=10.0), ["boundaries cross"]),
    "figure of eight": (
        [
            f"{300 * math.sin(t):.4f},{150 * math.sin(2 * t):.4f},5,5"
            for t in np.linspace(0, 2 * np.pi, 100, endpoint=False)
        ],
        ["boundaries cross", "left and right boundaries cross"],
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_rejected_with_precise_message(tmp_path: Path, case: str) -> None:
    """Every bad file raises TrackError with a one-line message naming file, line, column."""
    rows, expected = BAD_FILES[case]
    path = write_csv(tmp_path, rows)
    with pytest.raises(TrackError) as info:
        load(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path))
    for part in expected:
        assert part in message


def test_boundaries_cross_message_names_place(tmp_path: Path) -> None:
    """A folded boundary names arc length, sample index, input line, radius and width."""
    path = write_csv(tmp_path, circle_rows(radius=5.0, n=20, width=10.0))
    with pytest.raises(TrackError, match=r"at s = [\d.]+ m \(sample \d+, near line \d+\)"):
        load_csv(path)
    with pytest.raises(
        TrackError, match=r"radius 4\.\d+ m, not larger than the left width 10\.00 m"
    ):
        load_csv(path)


def test_missing_file(tmp_path: Path) -> None:
    """A missing file: load() says it is neither built-in nor a file; load_csv() says missing."""
    missing = tmp_path / "nope.csv"
    with pytest.raises(TrackError, match="no built-in track or file named .*nope.csv"):
        load(str(missing))
    with pytest.raises(TrackError, match="nope.csv: no such file"):
        load(missing)  # a Path is always a file
    with pytest.raises(TrackError, match="built-in tracks: ims, road"):
        load("monza")
    with pytest.raises(TrackError, match="nope.csv: no such file"):
        load_csv(missing)
    with pytest.raises(TrackError, match="is a directory"):
        load_csv(tmp_path)


def test_binary_file_rejected(tmp_path: Path) -> None:
    """A file that is not UTF-8 text is rejected with TrackError, not UnicodeDecodeError."""
    path = tmp_path / "bin.csv"
    path.write_bytes(b"\xff\xfe\x00\x81garbage")
    with pytest.raises(TrackError, match="not a UTF-8 text file"):
        load_csv(path)


def test_track_error_is_value_error() -> None:
    """TrackError is a ValueError, so callers may catch either."""
    assert issubclass(TrackError, ValueError)


def test_from_centreline_errors_name_the_index() -> None:
    """from_centreline() errors name the argument and index: shapes, non-finite, widths."""
    x, y, w = np.array([0.0, 10, 10, 0]), np.array([0.0, 0, 10, 10]), np.ones(4)
    with pytest.raises(TrackError, match="one length"):
        Track.from_centreline(x, y[:3], w, w)
    with pytest.raises(TrackError, match=r"index 2, column y: expected a finite number"):
        Track.from_centreline(x, np.array([0.0, 0, np.nan, 10]), w, w)
    with pytest.raises(TrackError, match=r"index 1, column w_left: expected a width > 0 m"):
        Track.from_centreline(x, y, w, np.array([1.0, -1, 1, 1]))
    with pytest.raises(TrackError, match="spacing"):
        Track.from_centreline(x, y, w, w, spacing=0.0)
    with pytest.raises(
        TrackError, match=r"index 3: point \(10, 10\) repeats index 2 \(zero-length segment\)"
    ):
        Track.from_centreline([0.0, 10, 10, 10, 0], [0.0, 0, 10, 10, 10], np.ones(5), np.ones(5))


# --- input read as meant (issue 21): header by name, ASCII numbers, file kinds, size ----


def asymmetric_rows(order: tuple[int, ...]) -> list[str]:
    """The circle of circle_rows() with 3 m right and 7 m left, columns in ``order``
    (indices into x, y, w_right, w_left)."""
    phi = np.linspace(0.0, 2 * np.pi, 40, endpoint=False)
    rows = [(100 * math.cos(p), 100 * math.sin(p), 3.0, 7.0) for p in phi]
    return [",".join(f"{r[i]:.6f}" for i in order) for r in rows]


@pytest.mark.parametrize("commented", [True, False])
def test_a_reordered_header_is_read_by_name(tmp_path: Path, commented: bool) -> None:
    """Columns listed in another order are read by name: the same track, not a mirror."""
    plain = load_csv(write_csv(tmp_path, asymmetric_rows((0, 1, 2, 3))))
    header = ("# " if commented else "") + "y_m,x_m,w_tr_left_m,w_tr_right_m"
    path = tmp_path / "reordered.csv"
    path.write_text("\n".join([header, *asymmetric_rows((1, 0, 3, 2))]) + "\n")
    again = load_csv(path)
    assert again.direction == plain.direction == "counter-clockwise"
    np.testing.assert_allclose(again.x, plain.x)
    np.testing.assert_allclose(again.y, plain.y)
    np.testing.assert_allclose(again.w_left, 7.0)
    np.testing.assert_allclose(again.w_right, 3.0)


def test_without_a_header_the_columns_are_in_the_fixed_order(tmp_path: Path) -> None:
    """No header (or a prose comment only): x_m, y_m, w_tr_right_m, w_tr_left_m."""
    path = write_csv(tmp_path, asymmetric_rows((0, 1, 2, 3)), header="# made by hand, 2024")
    track = load_csv(path)
    np.testing.assert_allclose(track.w_right, 3.0)
    np.testing.assert_allclose(track.w_left, 7.0)


BAD_HEADERS = {
    "unknown commented": ("# x_m,y_m,w_right,w_left",
                          ["line 1", "unknown column 'w_right'", "x_m,y_m,w_tr_right_m"]),
    "unknown uncommented": ("x,y,right,left", ["line 1", "unknown column 'x'"]),
    "extra column": ("x_m,y_m,w_tr_right_m,w_tr_left_m,z_m", ["unknown column 'z_m'"]),
    "repeated": ("x_m,y_m,x_m,w_tr_left_m", ["line 1", "column 'x_m' appears twice"]),
    "missing": ("x_m,y_m,w_tr_left_m", ["line 1", "header lacks w_tr_right_m"]),
}


@pytest.mark.parametrize("case", sorted(BAD_HEADERS))
def test_a_header_naming_unknown_columns_is_refused(tmp_path: Path, case: str) -> None:
    """A header must name exactly the four columns: one line naming the odd one."""
    header, expected = BAD_HEADERS[case]
    path = write_csv(tmp_path, circle_rows(), header=header)
    with pytest.raises(TrackError) as info:
        load_csv(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path))
    for part in expected:
        assert part in message


def test_two_headers_that_disagree_are_refused(tmp_path: Path) -> None:
    path = write_csv(tmp_path, ["y_m,x_m,w_tr_right_m,w_tr_left_m", *circle_rows()])
    with pytest.raises(TrackError, match="line 2: header y_m,x_m.* differs from the header "
                                         "on line 1"):
        load_csv(path)


@pytest.mark.parametrize(
    ("field", "char"),
    [("１２.5", "U+FF11"), ("١٢", "U+0661"), ("1²", "U+00B2"), ("12\u00a0", "U+00A0")],
)
def test_non_ascii_numerals_are_refused_naming_row_and_column(
    tmp_path: Path, field: str, char: str
) -> None:
    """Python's float() reads full-width and Arabic-Indic digits; the loader does not."""
    rows = replace_row(circle_rows(), 3, f"100.0,{field},5.0,5.0")
    with pytest.raises(TrackError) as info:
        load_csv(write_csv(tmp_path, rows))
    message = str(info.value)
    assert "line 5, column y_m: expected a finite number in ASCII digits" in message
    assert char in message


@pytest.mark.parametrize("field", ["1_000", "0x10", "infinity", "1e999", "+-1"])
def test_numbers_float_would_take_are_refused(tmp_path: Path, field: str) -> None:
    rows = replace_row(circle_rows(), 0, f"{field},0.0,5.0,5.0")
    with pytest.raises(TrackError, match=f"line 2, column x_m: expected a finite number, "
                                         f"got '{re.escape(field)}'"):
        load_csv(write_csv(tmp_path, rows))


def test_a_character_device_is_refused_unread() -> None:
    """/dev/zero would be read for ever (a MemoryError); it is refused by its kind."""
    with pytest.raises(TrackError, match=r"^/dev/zero: not a regular file \(a character "
                                         r"device\)"):
        load("/dev/zero")


def test_a_named_pipe_is_refused_without_blocking(tmp_path: Path) -> None:
    pipe = tmp_path / "pipe.csv"
    os.mkfifo(pipe)
    with pytest.raises(TrackError, match=r"not a regular file \(a named pipe\)"):
        load(pipe)


def test_a_huge_file_is_refused_before_it_is_read(tmp_path: Path) -> None:
    """The size is checked before reading: a sparse file past the bound costs nothing."""
    path = tmp_path / "huge.csv"
    with path.open("wb") as file:
        file.truncate(64 * 1024 + 256 * 1000 + 1)
    with pytest.raises(TrackError, match="more than 321536 bytes.*max_points = 1000"):
        load_csv(path, max_points=1000)


@pytest.mark.parametrize("content", [b"0,0,5,5\n\x00\x00\x00\n", b"1,2,3,4\x07\n"])
def test_binary_content_is_refused_naming_the_line(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "bin.csv"
    path.write_bytes(content)
    with pytest.raises(TrackError, match=r"line [12]: binary content \(control character"):
        load_csv(path)


def big_circle(tmp_path: Path, length_km: float, n: int = 400) -> Path:
    """A CSV file of a circle ``length_km`` long with ``n`` points."""
    radius = 1e3 * length_km / (2 * math.pi)
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    rows = [f"{radius * math.cos(p):.3f},{radius * math.sin(p):.3f},6,6" for p in phi]
    return write_csv(tmp_path, rows)


def test_a_track_over_the_length_limit_is_refused_unless_raised(tmp_path: Path) -> None:
    """50 km is refused (the raceline's solve would run for minutes and GBs) before the
    spline is fitted; max_length_km raises the limit."""
    path = big_circle(tmp_path, 50.0)
    assert track_module.MAX_LENGTH_KM == 30.0
    with pytest.raises(TrackError, match="track too long: 50 km, longer than max_length_km "
                                         "= 30 km.*--max-track-km"):
        load(path)
    assert load(path, max_length_km=60).length == pytest.approx(50e3, rel=1e-3)
    with pytest.raises(TrackError, match="track too long"):
        load("ims", max_length_km=4.0)  # built-in tracks obey the limit too


def test_a_track_with_too_many_points_is_refused_unless_raised(tmp_path: Path) -> None:
    path = big_circle(tmp_path, 1.0, n=200)
    with pytest.raises(TrackError, match=r"too many points: 101 data rows \(line 102\), more "
                                         r"than max_points = 100.*--max-track-points"):
        load_csv(path, max_points=100)
    assert len(load_csv(path, max_points=200)) == 200
    with pytest.raises(TrackError, match="samples at 0.001 m spacing, more than max_points"):
        load_csv(path, spacing=0.001)


@pytest.mark.parametrize(
    ("keyword", "value"),
    [("max_length_km", 0.0), ("max_length_km", math.inf), ("max_length_km", "30"),
     ("max_points", 3), ("max_points", 1.5)],
)
def test_bad_limits_are_refused(keyword: str, value: object) -> None:
    with pytest.raises(TrackError, match=keyword):
        load("ims", **{keyword: value})
