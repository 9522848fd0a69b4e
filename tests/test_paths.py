"""Desired paths, checked against brute force, quadrature and finite differences."""

from __future__ import annotations

import itertools
import math
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.integrate import quad

from curvtrack.paths import (
    CirclePath,
    DesiredPath,
    LinePath,
    PolynomialPath,
    WaypointsPath,
    read_waypoints_csv,
)

#: Samples of the brute-force closest-point search.
DENSE = 200_001
#: Distance (mm) by which a search may fall short of the best dense sample: rounding only,
#: since the search refines to a stationary point and the samples cannot beat it.
CLOSEST_TOL = 1e-9


# -- helpers ------------------------------------------------------------------------------
class Dense:
    """``DENSE`` samples of a path, for brute-force closest points."""

    def __init__(self, path: DesiredPath) -> None:
        self.path = path
        self.u = np.linspace(path.u_start, path.u_end, DENSE)
        self.xy = np.array([path.point(float(u)) for u in self.u])

    def nearest(self, x: float, y: float, lo: float = -math.inf, hi: float = math.inf) -> float:
        """Smallest sampled distance to ``(x, y)`` among the samples with ``lo <= u <= hi``."""
        mask = (self.u >= lo) & (self.u <= hi)
        d = np.hypot(self.xy[mask, 0] - x, self.xy[mask, 1] - y)
        return float(d.min())


def distance(path: DesiredPath, u: float, x: float, y: float) -> float:
    px, py = path.point(u)
    return math.hypot(px - x, py - y)


def normal_offset(path: DesiredPath, u: float, offset: float) -> tuple[float, float]:
    """The point ``offset`` mm to the left of the path at ``u``."""
    e = path.at(u)
    return e.x - offset * e.ty, e.y + offset * e.tx


def random_queries(path: DesiredPath, rng: random.Random, count: int, spread: float) -> list:
    """Points within about ``spread`` mm of random points of the path."""
    out = []
    for _ in range(count):
        u = rng.uniform(path.u_start, path.u_end)
        x, y = path.point(u)
        out.append((x + rng.uniform(-spread, spread), y + rng.uniform(-spread, spread)))
    return out


def check_global(path: DesiredPath, queries: list) -> None:
    dense = Dense(path)
    for x, y in queries:
        u = path.closest(x, y)
        assert path.u_start <= u <= path.u_end
        assert distance(path, u, x, y) <= dense.nearest(x, y) + CLOSEST_TOL, (x, y, u)


def walk(
    path: DesiredPath,
    amplitude: float,
    rng: random.Random,
    *,
    neighbourhood: float,
    window_scale: float = 1.0,
) -> list[float]:
    """Walk a query along a copy of the path offset by up to ``amplitude`` mm, warm-started
    as the tracker does; check every answer against brute force within ``neighbourhood`` mm
    of arc of the point the query was made from. Returns the answers."""
    dense = Dense(path)
    u_base = path.u_start
    x, y = normal_offset(path, u_base, 0.0)
    u = path.closest(x, y)
    answers = [u]
    err = distance(path, u, x, y)
    while u_base < path.u_end:
        u_base = min(path.u_end, u_base + rng.uniform(0.2, 2.0) / path._speed(u_base))
        offset = amplitude * math.sin(7.0 * path.arc_length(u_base) / path.length * math.pi)
        nx, ny = normal_offset(path, u_base, offset)
        moved = math.hypot(nx - x, ny - y)
        x, y = nx, ny
        u = path.closest(x, y, u_hint=u, window=window_scale * (2.0 * (moved + err) + 1.0))
        err = distance(path, u, x, y)
        du = neighbourhood / path._speed(u_base)
        local = dense.nearest(x, y, u_base - du, u_base + du)
        assert err <= local + CLOSEST_TOL, (u_base, u, err, local)
        assert abs(path.arc_length(u) - path.arc_length(u_base)) < neighbourhood
        answers.append(u)
    return answers


def quad_length(path: DesiredPath, a: float, b: float) -> float:
    points = [k for k in path.breakpoints() if a < k < b]
    value, _ = quad(path._speed, a, b, points=points or None, limit=500, epsabs=1e-12)
    return float(value)


def tangent_angle(path: DesiredPath, u: float) -> float:
    e = path.at(u)
    return math.atan2(e.ty, e.tx)


def check_differential(path: DesiredPath, us: list[float], h: float = 1e-3) -> None:
    """Tangent from positions, curvature from tangent angle, and its rate from curvature, by
    central differences over the arc length (``h`` in mm) computed by quadrature."""
    for u in us:
        du = h / path._speed(u)
        a, b = u - du, u + du
        ds = quad_length(path, a, b)
        e = path.at(u)
        (xa, ya), (xb, yb) = path.point(a), path.point(b)
        assert math.hypot(e.tx, e.ty) == pytest.approx(1.0, abs=1e-14)
        assert e.tx == pytest.approx((xb - xa) / ds, abs=1e-6)
        assert e.ty == pytest.approx((yb - ya) / ds, abs=1e-6)
        turn = math.remainder(tangent_angle(path, b) - tangent_angle(path, a), 2.0 * math.pi)
        assert e.curvature == pytest.approx(turn / ds, rel=1e-5, abs=1e-9)
        rate = (path.at(b).curvature - path.at(a).curvature) / ds
        assert e.curvature_rate == pytest.approx(rate, rel=1e-4, abs=1e-9)


def away_from_knots(path: DesiredPath, count: int, margin: float) -> list[float]:
    """``count`` parameters spread over the path, at least ``margin`` from every knot."""
    knots = [path.u_start, *path.breakpoints(), path.u_end]
    us = np.linspace(path.u_start, path.u_end, count + 2)[1:-1]
    return [float(u) for u in us if min(abs(u - k) for k in knots) > margin]


def hairpin() -> WaypointsPath:
    """Two nearly parallel branches 2 mm apart, joined by a tight turn; the branches'
    waypoints differ, so their samples do not line up."""
    return WaypointsPath(
        [(0.0, 0.0), (60.0, 0.3), (100.0, 0.0), (104.0, 1.0), (100.0, 2.0), (37.0, 1.8),
         (0.0, 2.1)],
        name="hairpin",
    )  # fmt: skip


def figure_eight(start: float) -> WaypointsPath:
    """A closed lemniscate of Gerono (60 mm), from the parameter ``start``."""
    ts = [start + 2.0 * math.pi * k / 24 for k in range(24)]
    pts = [(60.0 * math.sin(t), 60.0 * math.sin(t) * math.cos(t)) for t in ts]
    return WaypointsPath([*pts, pts[0]], name="figure-eight")


@pytest.fixture
def rng() -> random.Random:
    return random.Random(20080101)


# -- circle ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("start_deg", "sweep_deg"), [(30.0, 120.0), (200.0, -250.0), (-90.0, 360.0), (10.0, -360.0)]
)
def test_circle_closest_matches_brute_force(
    rng: random.Random, start_deg: float, sweep_deg: float
) -> None:
    path = CirclePath((40.0, -15.0), 80.0, start_deg, sweep_deg)
    around = [
        (40.0 + r * math.cos(t), -15.0 + r * math.sin(t))
        for r, t in ((rng.uniform(1.0, 200.0), rng.uniform(0.0, 7.0)) for _ in range(150))
    ]
    check_global(path, random_queries(path, rng, 100, 10.0) + around)


def test_circle_closest_with_hint_unwraps_to_the_nearest_branch() -> None:
    path = CirclePath((0.0, 0.0), 10.0, 0.0, 360.0)
    # The angle 0.1 rad is both u=0.1 and u=2 pi + 0.1: the hint picks, and the arc clamps.
    x, y = 10.0 * math.cos(0.1), 10.0 * math.sin(0.1)
    assert path.closest(x, y, u_hint=0.3) == pytest.approx(0.1, abs=1e-14)
    assert path.closest(x, y, u_hint=2.0 * math.pi - 0.05) == path.u_end
    x, y = 10.0 * math.cos(-0.1), 10.0 * math.sin(-0.1)
    assert path.closest(x, y, u_hint=0.05) == path.u_start
    assert path.closest(x, y, u_hint=6.0) == pytest.approx(2.0 * math.pi - 0.1, abs=1e-14)
    assert path.closest(0.0, 0.0, u_hint=1.5) == 1.5


def test_circle_closest_without_hint_outside_the_arc_takes_the_nearer_end() -> None:
    path = CirclePath((0.0, 0.0), 10.0, 0.0, 90.0)
    assert path.closest(10.0, -1.0) == path.u_start
    assert path.closest(-1.0, 10.0) == path.u_end
    assert path.closest(-5.0, -5.0) == path.u_start  # opposite the middle: a tie
    assert path.closest(0.0, 0.0) == path.u_start


def test_closed_circle_is_tracked_once_round(rng: random.Random) -> None:
    path = CirclePath((5.0, 5.0), 30.0, 45.0, -360.0)
    assert path.closed
    answers = walk(path, 1.5, rng, neighbourhood=5.0)
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(answers))
    assert answers[0] == 0.0
    assert answers[-1] == path.u_end


def test_closed_circle_seam_belongs_to_the_start() -> None:
    path = CirclePath((0.0, 0.0), 10.0, 0.0, 360.0)
    # Just behind the start by rounding: the start, or a tracker would end at once.
    assert path.closest(10.0, -1e-12) == path.u_start
    assert path.closest(10.0, 0.0) == path.u_start
    assert path.closest(10.0, -1e-3) == pytest.approx(path.u_end - 1e-4, abs=1e-12)


@pytest.mark.parametrize("sweep_deg", [75.0, -300.0, 360.0])
def test_circle_geometry(sweep_deg: float) -> None:
    radius = 25.0
    path = CirclePath((-3.0, 7.0), radius, 100.0, sweep_deg)
    sign = math.copysign(1.0, sweep_deg)
    assert path.length == pytest.approx(radius * math.radians(abs(sweep_deg)), rel=1e-15)
    assert path.closed is (abs(sweep_deg) == 360.0)
    for u in np.linspace(path.u_start, path.u_end, 37):
        e = path.at(float(u))
        assert e.curvature == sign / radius
        assert e.curvature_rate == 0.0
        assert math.hypot(e.x + 3.0, e.y - 7.0) == pytest.approx(radius, rel=1e-15)
        # The generic formulas from the derivatives agree with the closed forms.
        assert tuple(DesiredPath.at(path, float(u))) == pytest.approx(tuple(e), abs=1e-13)
        assert path.arc_length(float(u)) == pytest.approx(
            quad_length(path, 0.0, float(u)), abs=1e-6
        )
    check_differential(path, [float(u) for u in np.linspace(0.1, path.u_end - 0.1, 9)])
    start = path.at(0.0)
    assert (start.x, start.y) == pytest.approx(
        (
            -3.0 + radius * math.cos(math.radians(100.0)),
            7.0 + radius * math.sin(math.radians(100.0)),
        )
    )
    # Along travel: counter-clockwise for a positive sweep, so the centre is on the left.
    assert -start.ty * (-3.0 - start.x) + start.tx * (7.0 - start.y) == pytest.approx(sign * radius)


def test_a_circle_start_past_a_turn_is_the_start_within_one() -> None:
    """start_deg 1e20 (280 degrees past whole turns, exactly) gave a run of 1420 mm error
    and a negative coverage: the angle's arithmetic lost its digits."""
    far = CirclePath((300.0, 400.0), 250.0, 1e20, 220.0)
    near = CirclePath((300.0, 400.0), 250.0, math.fmod(1e20, 360.0), 220.0)
    assert math.fmod(1e20, 360.0) == 280.0
    for u in (0.0, 0.7, far.u_end):
        assert far.point(u) == near.point(u)
    assert CirclePath((0.0, 0.0), 1.0, -90.0, 90.0).start_deg == -90.0  # within a turn: itself


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"radius": 0.0}, r"`radius > 0` must hold, but got radius=0\.0\."),
        ({"radius": -2.0}, r"`radius > 0` must hold, but got radius=-2\.0\."),
        ({"radius": math.inf}, r"`radius` must be finite, but got radius=inf\."),
        # A radius of 1e-300 made a path of 0 mm, and a traceback in the reach check.
        (
            {"radius": 1e-300},
            r"^`0\.001 <= radius <= 1e9` must hold \(mm\), but got radius=1e-300\.",
        ),
        ({"radius": 2e9}, r"^`0\.001 <= radius <= 1e9` must hold \(mm\)"),
        ({"sweep_deg": 0.0}, r"`sweep_deg != 0` must hold, but got sweep_deg=0\.0\."),
        ({"sweep_deg": -360.5}, r"`\|sweep_deg\| <= 360` must hold, but got sweep_deg=-360\.5\."),
        ({"sweep_deg": math.nan}, r"`sweep_deg` must be finite, but got sweep_deg=nan\."),
        ({"start_deg": math.nan}, r"`start_deg` must be finite, but got start_deg=nan\."),
        ({"center": (0.0, math.inf)}, r"`center` must be finite, but got center=\(0\.0, inf\)\."),
        # An arc of 2e-14 mm was tracked for 0 steps, "0.00 % of 0.0 mm".
        ({"sweep_deg": 1e-12}, r"^`0\.001 <= arc length <= 1e9` must hold \(mm\), but got arc"),
        ({"radius": 1e9, "sweep_deg": 90.0}, r"^`0\.001 <= arc length <= 1e9` must hold"),
    ],
)
def test_circle_validation(kwargs: dict, match: str) -> None:
    args = {"center": (0.0, 0.0), "radius": 1.0, "start_deg": 0.0, "sweep_deg": 90.0} | kwargs
    with pytest.raises(ValueError, match=match):
        CirclePath(**args)


# -- line -------------------------------------------------------------------------------------
def test_line(rng: random.Random) -> None:
    path = LinePath(start=(3.0, -4.0), end=(-9.0, 12.0), name="l")
    assert path.length == 20.0
    assert path.end == pytest.approx((-9.0, 12.0), abs=1e-14)
    e = path.at(7.0)
    assert (e.x, e.y, e.tx, e.ty, e.curvature, e.curvature_rate) == pytest.approx(
        (3.0 - 0.6 * 7.0, -4.0 + 0.8 * 7.0, -0.6, 0.8, 0.0, 0.0), abs=1e-14
    )
    assert path.arc_length(7.0) == 7.0
    assert path.arc_length(25.0) == 20.0
    check_global(path, [*random_queries(path, rng, 100, 15.0), (50.0, 50.0), (-50.0, -50.0)])
    assert path.closest(-9.0, 12.0, u_hint=0.0, window=0.0) == 20.0


@pytest.mark.parametrize(
    ("start", "end", "match"),
    [
        ((1.0, 2.0), (1.0, 2.0), r"`start != end` must hold, but got start=\(1\.0, 2\.0\)"),
        ((math.nan, 2.0), (1.0, 2.0), r"`start` must be finite, but got start=\(nan, 2\.0\)\."),
        ((0.0, 0.0), (1.0, -math.inf), r"`end` must be finite, but got end=\(1\.0, -inf\)\."),
        (
            (0.0, 0.0),
            (0.0, 1e-7),
            r"^`0\.001 <= length <= 1e9` must hold \(mm\), but got length=1e-07",
        ),
    ],
)
def test_line_validation(start: tuple, end: tuple, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LinePath(start=start, end=end)


# -- the paper's polynomial ----------------------------------------------------------------------
def test_polynomial_closest_matches_brute_force(
    paper_path: PolynomialPath, rng: random.Random
) -> None:
    check_global(paper_path, random_queries(paper_path, rng, 200, 40.0))


def test_polynomial_warm_started_walk(paper_path: PolynomialPath, rng: random.Random) -> None:
    answers = walk(paper_path, 3.0, rng, neighbourhood=20.0)
    assert answers[-1] == paper_path.u_end


def test_polynomial_arc_length_and_curvature(paper_path: PolynomialPath) -> None:
    for u in np.linspace(paper_path.u_start, paper_path.u_end, 11):
        assert paper_path.arc_length(float(u)) == pytest.approx(
            quad_length(paper_path, paper_path.u_start, float(u)), abs=1e-6
        )
    check_differential(paper_path, [float(u) for u in np.linspace(-980.0, 290.0, 25)])


# -- waypoint splines ---------------------------------------------------------------------
def test_spline_interpolates_with_natural_ends() -> None:
    pts = [(0.0, 0.0), (30.0, 10.0), (45.0, 40.0), (20.0, 60.0), (-10.0, 50.0)]
    path = WaypointsPath(pts, name="w")
    assert not path.closed
    assert path.breakpoints() == pytest.approx(
        list(np.cumsum([math.dist(p, q) for p, q in itertools.pairwise(pts)])[:-1])
    )
    for u, p in zip([path.u_start, *path.breakpoints(), path.u_end], pts, strict=True):
        assert path.point(u) == pytest.approx(p, abs=1e-12)
    for u in (path.u_start, path.u_end):
        d = path.derivatives(u)
        assert (d[4], d[5]) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert all(type(v) is float for v in path.derivatives(12.3))


def test_spline_arc_length_and_curvature() -> None:
    path = WaypointsPath([(0.0, 0.0), (30.0, 10.0), (45.0, 40.0), (20.0, 60.0), (-10.0, 50.0)])
    for u in np.linspace(path.u_start, path.u_end, 17):
        assert path.arc_length(float(u)) == pytest.approx(
            quad_length(path, path.u_start, float(u)), abs=1e-6
        )
    assert path.length == pytest.approx(quad_length(path, path.u_start, path.u_end), abs=1e-6)
    # The curvature rate jumps at the knots (the third derivative does): keep clear of them.
    check_differential(path, away_from_knots(path, 40, 0.01))


def test_periodic_spline_is_closed_and_c2_at_the_seam() -> None:
    path = figure_eight(0.4)
    assert path.closed
    d0, d1 = path.derivatives(path.u_start), path.derivatives(path.u_end)
    assert d0[:6] == pytest.approx(d1[:6], abs=1e-9)
    assert path.at(path.u_start).curvature == pytest.approx(
        path.at(path.u_end).curvature, abs=1e-12
    )
    for u, p in zip([path.u_start, *path.breakpoints()], path.points, strict=False):
        assert path.point(u) == pytest.approx(p, abs=1e-12)
    check_differential(path, away_from_knots(path, 40, 0.01))


def test_two_waypoints_are_a_straight_segment() -> None:
    path = WaypointsPath([(1.0, 1.0), (4.0, 5.0)])
    assert path.length == pytest.approx(5.0, abs=1e-12)
    e = path.at(2.5)
    assert (e.x, e.y, e.tx, e.ty, e.curvature, e.curvature_rate) == pytest.approx(
        (2.5, 3.0, 0.6, 0.8, 0.0, 0.0), abs=1e-14
    )


def test_hairpin_closest_matches_brute_force(rng: random.Random) -> None:
    path = hairpin()
    dense = Dense(path)
    half = DENSE // 2
    queries = random_queries(path, rng, 100, 3.0)
    # Between the branches, nearly equidistant: the best table sample can be on the branch
    # that is not the closest.
    for _ in range(300):
        i = rng.randrange(1000, half - 20000)
        xa, ya = dense.xy[i]
        other = np.hypot(dense.xy[half:, 0] - xa, dense.xy[half:, 1] - ya)
        xb, yb = dense.xy[half + int(np.argmin(other))]
        queries.append(
            (0.5 * (xa + xb) + rng.uniform(-0.2, 0.2), 0.5 * (ya + yb) + rng.uniform(-0.01, 0.01))
        )
    check_global(path, queries)


@pytest.mark.parametrize("start", [0.0, 0.4])
def test_figure_eight_closest_matches_brute_force(rng: random.Random, start: float) -> None:
    path = figure_eight(start)
    check_global(path, [*random_queries(path, rng, 200, 8.0), (0.0, 0.0), (0.1, -0.05)])


@pytest.mark.parametrize("window_scale", [1.0, 0.0])
def test_hairpin_warm_started_walk_keeps_its_branch(
    rng: random.Random, window_scale: float
) -> None:
    # window 0 makes every step leave the window, so the downhill walk does the work.
    path = hairpin()
    answers = walk(path, 0.8, rng, neighbourhood=3.0, window_scale=window_scale)
    assert answers[-1] == path.u_end


@pytest.mark.parametrize("start", [0.0, 0.4])
def test_figure_eight_warm_started_walk_keeps_its_branch(rng: random.Random, start: float) -> None:
    # From 0 the seam is at the crossing, where the other branch is as close as this one.
    path = figure_eight(start)
    answers = walk(path, 1.0, rng, neighbourhood=5.0)
    assert path.closest(*path.start) == path.u_start
    assert answers[0] == path.u_start
    assert answers[-1] == path.u_end
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(answers))


def test_warm_search_past_the_seam_stays_at_the_end() -> None:
    path = figure_eight(0.4)
    x, y = path.point(path.u_start + 3.0)
    # C went round the seam, farther than the window: the path ends there, it does not
    # start again.
    assert path.closest(x, y, u_hint=path.u_end - 2.0, window=0.5) == path.u_end
    assert path.closest(x, y, u_hint=path.u_start + 2.0, window=0.5) == pytest.approx(
        path.u_start + 3.0, abs=1e-9
    )


def test_wide_window_is_searched_at_the_table_resolution(rng: random.Random) -> None:
    # Waves 6 mm long under a window over twenty of them: a coarse grid over the window
    # settles in the wrong trough. The offsets stay inside the crests' radius (0.46 mm).
    waves = [(x, 2.0 * math.sin(math.pi * x / 3.0)) for x in np.arange(0.0, 201.0, 0.75)]
    path = WaypointsPath(waves)
    dense = Dense(path)
    hint = 0.5 * (path.u_start + path.u_end)
    for _ in range(200):
        u = hint + rng.uniform(-30.0, 30.0)
        x, y = normal_offset(path, u, rng.uniform(-0.3, 0.3))
        found = path.closest(x, y, u_hint=hint, window=60.0)
        assert distance(path, found, x, y) <= dense.nearest(x, y) + CLOSEST_TOL, (x, y)


def test_closed_spline_seam_belongs_to_the_start() -> None:
    path = figure_eight(0.4)
    for back in (1e-12, 1e-9):
        x, y = path.point(path.u_end - back)
        assert path.closest(x, y) == path.u_start
    x, y = path.point(path.u_end - 0.01)
    assert path.closest(x, y) == pytest.approx(path.u_end - 0.01, abs=1e-9)


@pytest.mark.parametrize(
    ("points", "match"),
    [
        ([(0.0, 0.0)], r"`points` must hold at least two points, but got 1\."),
        ([], r"`points` must hold at least two points, but got 0\."),
        ([(0.0, 0.0), (1.0, math.nan)], r"`points` must be finite, but got points\[1\]="),
        (
            [(0.0, 0.0), (1.0, 1.0), (1.0, 1.0), (2.0, 0.0)],
            r"`points\[1\] != points\[2\]` must hold, but both are \(1\.0, 1\.0\)\.",
        ),
        ([(0.0, 0.0), (1.0, 1.0), (0.0, 0.0)], r"`points` must hold at least three distinct"),
        ([(0.0, 0.0), (5.0, 0.0), (1.0, 0.0)], r"`points` must not double back, but the spline"),
        # Steps far shorter than the others, or points near the floats' limits: the
        # spline's arithmetic overflows (in scipy's solve, or in its speed), not silently.
        (
            [(700.0, 0.0), (700.0, 1e-300), (700.0, 2e-300), (710.0, 10.0)],
            r"^`points` give a spline whose arithmetic overflows: its shortest step, "
            r"points\[0\] to points\[1\], is 1e-300 mm, its longest 14\.1 mm\.$",
        ),
        (
            [(0.0, 0.0), (1e-300, 0.0), (1.0, 1.0), (2.0, 0.0)],
            r"overflows: its shortest step, points\[0\] to points\[1\], is 1e-300 mm",
        ),
        (  # a loop: scipy's coefficients are finite, the speed overflows
            [(0.0, 0.0), (1e-300, 0.0), (1.0, 1.0), (0.0, 0.0)],
            r"overflows: its shortest step, points\[0\] to points\[1\], is 1e-300 mm",
        ),
        (
            [(0.0, 0.0), (1e200, 0.0), (1e200, 1e200), (0.0, 1e200)],
            r"overflows: .* is 1e\+200 mm, its longest 1e\+200 mm\.$",
        ),
    ],
)
def test_spline_validation(points: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        WaypointsPath(points=points)


# -- waypoint files -----------------------------------------------------------------------
def test_read_waypoints_csv(tmp_path: Path) -> None:
    file = tmp_path / "w.csv"
    file.write_text("label, y ,x\na,1.5,2\nb,-3e2,4.25,,\n\nc,0,0\n", encoding="utf-8")
    assert read_waypoints_csv(file) == [(2.0, 1.5), (4.25, -300.0), (0.0, 0.0)]
    assert read_waypoints_csv(str(file)) == read_waypoints_csv(file)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("x,z\n1,2\n3,4\n", r"w\.csv' has no column 'y' \(columns: \['x', 'z'\]\)\."),
        ("x,y\n1,2\n3,abc\n", r"w\.csv', row 2: y must be a number, but got 'abc'\."),
        ("x,y\n1,2\n3\n", r"w\.csv', row 2: y must be a number, but got ''\."),
        ("x,y\n1,2\ninf,4\n", r"w\.csv', row 2: x must be finite, but got 'inf'\."),
        ("x,y\n1,2\n", r"w\.csv' must hold at least two rows, but holds 1\."),
        ("", r"w\.csv' is empty"),
        ("x,y,x\n1,2,3\n3,4,5\n", r"w\.csv' has 2 columns 'x': which one holds the waypoints"),
        # Decimal commas: read as x=1, y=5 the row would be wrong silently.
        ("x,y\n1,5,2,5\n3,0,4,0\n", r"w\.csv', row 1: 4 cells, but the header names 2 columns"),
        ("x,y\n1,2\n3,1_0\n", r"w\.csv', row 2: y must be a number, but got '1_0'\."),
        # Past the csv module's limit of a cell (131,072 characters): its own error.
        (
            "x,y\n1,2\n3," + "4" * 200_000 + "\n",
            r"w\.csv' cannot be read as CSV: field larger than field limit \(131072\)\.$",
        ),
    ],
)
def test_read_waypoints_csv_errors(tmp_path: Path, text: str, match: str) -> None:
    file = tmp_path / "w.csv"
    file.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=match) as info:
        read_waypoints_csv(file)
    assert "\n" not in str(info.value)


def test_read_waypoints_csv_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nope\.csv' does not exist\."):
        read_waypoints_csv(tmp_path / "nope.csv")


# -- the convex case of the windowed search ------------------------------------------------
def sampled_only(path: DesiredPath) -> DesiredPath:
    """The same path with the convex case of :meth:`DesiredPath.closest` switched off."""
    other = type(path).__new__(type(path))
    other.__dict__.update(path.__dict__)
    other.convex_margin = 0.0
    return other


@pytest.mark.parametrize("name", ["paper", "spline", "hairpin", "figure_eight"])
def test_convex_case_gives_the_sampled_search_answer(
    name: str, paper_path: PolynomialPath, rng: random.Random
) -> None:
    path = {
        "paper": paper_path,
        "spline": WaypointsPath([(900.0, 0.0), (700.0, 300.0), (500.0, 250.0), (300.0, 500.0)]),
        "hairpin": hairpin(),
        "figure_eight": figure_eight(0.4),
    }[name]
    robust = sampled_only(path)
    taken = 0
    for _ in range(400):
        u0 = rng.uniform(path.u_start, path.u_end)
        x, y = normal_offset(path, u0, rng.uniform(-15.0, 15.0) * path.length / 1000.0)
        hint = u0 + rng.uniform(-3.0, 3.0) / path._speed(u0)
        window = rng.uniform(1.0, 40.0) * path.length / 1000.0
        hint_c = min(max(hint, path.u_start), path.u_end)
        du = window / path._speed(hint_c)
        lo, hi = max(path.u_start, hint_c - du), min(path.u_end, hint_c + du)
        fast = path._newton_if_convex(x, y, hint_c, lo, hi)
        expected = robust.closest(x, y, u_hint=hint, window=window)
        got = path.closest(x, y, u_hint=hint, window=window)
        if fast == fast:
            taken += 1
            assert got == fast
            assert abs(got - expected) <= 1e-12 * (1.0 + abs(expected)), (x, y, hint, window)
        else:
            assert got == expected
    if name in ("paper", "spline"):
        assert taken > 200  # gentle paths: unless the minimum is outside a small window
    else:
        assert taken < 400  # the tight turns are left to the sampled search


def test_convex_case_declines_on_the_hairpins_turn() -> None:
    path = hairpin()
    turn = path.closest(104.0, 1.0)
    du = 3.0 / path._speed(turn)
    assert math.isnan(path._newton_if_convex(103.0, 1.0, turn, turn - du, turn + du))
    # Off the turn's outside, where the distance is not convex, and far inside it.
    assert math.isnan(path._newton_if_convex(110.0, 1.0, turn, turn - du, turn + du))
    assert math.isnan(path._newton_if_convex(60.0, 1.0, turn, turn - du, turn + du))


@pytest.mark.parametrize("name", ["paper", "hairpin", "figure_eight"])
def test_curvature_bounds_are_above_the_curvature(name: str, paper_path: PolynomialPath) -> None:
    path = {"paper": paper_path, "hairpin": hairpin(), "figure_eight": figure_eight(0.0)}[name]
    knots = path._table()[0]
    bounds = path._curvature_bounds()
    assert len(bounds) == len(knots) - 1
    for k, (a, b) in enumerate(itertools.pairwise(knots)):
        dense = max(abs(path.at(a + (b - a) * t / 16).curvature) for t in range(17))
        assert bounds[k] >= 1.5 * dense, k


def test_polynomial_speed_is_the_bases(paper_path: PolynomialPath, rng: random.Random) -> None:
    for _ in range(500):
        u = rng.uniform(paper_path.u_start, paper_path.u_end)
        assert paper_path._speed(u) == DesiredPath._speed(paper_path, u)


def _horner_polynomial(path: PolynomialPath, u: float) -> tuple[float, ...]:
    """``PolynomialPath.derivatives`` done with ``numpy.polyval``, the textbook form of
    Horner's rule (for the same sums, the same bits)."""
    s = path.sigma
    x = s * u
    c = np.polynomial.polynomial.Polynomial(path.coefficients)
    y = [float(np.polyval(c.deriv(k).coef[::-1], x)) if k <= c.degree() else 0.0 for k in range(4)]
    return (x, y[0], s, s * y[1], 0.0, y[2], 0.0, s * y[3])


def test_polynomial_derivatives_are_horners_rule(
    paper_path: PolynomialPath, rng: random.Random
) -> None:
    quintic = PolynomialPath((3.0, -2.0, 0.5, 1e-3, -2e-5, 7e-8), 400.0, -50.0)
    for path in (paper_path, quintic):
        for _ in range(300):
            u = rng.uniform(path.u_start, path.u_end)
            d = path.derivatives(u)
            expected = _horner_polynomial(path, u)
            assert d == pytest.approx(expected, rel=1e-13, abs=1e-15)
            assert path.point(u) == d[:2]


def _every_path_kind(paper_path: PolynomialPath) -> list[DesiredPath]:
    return [
        paper_path,
        CirclePath((300.0, 400.0), 250.0, -90.0, 220.0),
        CirclePath((-200.0, 500.0), 300.0, 0.0, -270.0),
        LinePath((900.0, -200.0), (-300.0, 700.0)),
        WaypointsPath([(900.0, 0.0), (700.0, 300.0), (500.0, 250.0), (300.0, 500.0)]),
        figure_eight(0.4),
    ]


def test_at_speed_is_at_and_speed_to_the_bit(
    paper_path: PolynomialPath, rng: random.Random
) -> None:
    for path in _every_path_kind(paper_path):
        for _ in range(200):
            u = rng.uniform(path.u_start, path.u_end)
            e, speed = path._at_speed(u)
            assert e == path.at(u)
            assert speed == path._speed(u)


def test_a_repeated_global_search_gives_what_a_fresh_path_gives(
    paper_path: PolynomialPath, rng: random.Random
) -> None:
    """The last global search is kept: asked again for the same point it answers the
    same, and for another point it searches again."""
    spline = WaypointsPath([(900.0, 0.0), (700.0, 300.0), (500.0, 250.0), (300.0, 500.0)])
    for path in (paper_path, spline):
        fresh = type(path).__new__(type(path))
        fresh.__dict__.update(path.__dict__)
        fresh.memo = {}
        for x, y in random_queries(path, rng, 60, 40.0):
            fresh.memo.clear()
            expected = fresh.closest(x, y)
            assert path.closest(x, y) == expected
            assert path.closest(x, y) == expected
            other = fresh.closest(x + 25.0, y - 10.0)
            assert path.closest(x + 25.0, y - 10.0) == other


@pytest.mark.parametrize(
    ("args", "error", "message"),
    [
        (([math.nan, 1.0], 0.0, 10.0), ValueError, r"^`coefficients` must be finite"),
        (([1.0], 0.0, math.inf), ValueError, r"^`x_end` must be finite, but got x_end=inf\.$"),
        (([1.0], math.nan, 1.0), ValueError, r"^`x_start` must be finite"),
        (
            ("12", 0.0, 1.0),
            TypeError,
            r"^`coefficients` must be a list of numbers, but got '12'\.$",
        ),
        (
            ([1.0, "2"], 0.0, 1.0),
            TypeError,
            r"^`coefficients\[1\]` must be a number, but got coefficients\[1\]='2'\.$",
        ),
        (([1.0], True, 1.0), TypeError, r"^`x_start` must be a number, but got x_start=True\.$"),
    ],
)
def test_a_polynomial_path_checks_its_numbers(args: tuple, error: type, message: str) -> None:
    with pytest.raises(error, match=message):
        PolynomialPath(*args)


def test_waypoints_shorter_than_a_micrometre_are_refused() -> None:
    with pytest.raises(ValueError, match=r"^`chord length >= 0\.001` must hold \(mm, the steps"):
        WaypointsPath([(700.0, 0.0), (700.0000001, 0.0)])
    assert WaypointsPath([(0.0, 0.0), (0.001, 0.0)]).length == pytest.approx(0.001)


def test_a_polynomial_has_at_most_sixteen_coefficients() -> None:
    """Thousands of coefficients made each step slow (a run of 5,000 took 16 s)."""
    PolynomialPath([0.0] * 16, 0.0, 100.0)
    with pytest.raises(
        ValueError,
        match=r"^`len\(coefficients\) <= 16` must hold \(degree 15 at most\), but got 17",
    ):
        PolynomialPath([0.0] * 17, 0.0, 100.0)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: CirclePath((0.0, 0.0, 0.0), 100.0, 0.0, 90.0), r"^`center` must be a point"),
        (lambda: CirclePath((0.0,), 100.0, 0.0, 90.0), r"^`center` must be a point .*\(0\.0,\)"),
        (lambda: CirclePath("ab", 100.0, 0.0, 90.0), r"^`center` .*center='ab'\.$"),
        (lambda: CirclePath((0.0, 0.0), "100", 0.0, 90.0), r"^`radius` must be a number"),
        (lambda: CirclePath((0.0, 0.0), 100.0, None, 90.0), r"^`start_deg` must be a number"),
        (lambda: CirclePath((0.0, 0.0), 100.0, 0.0, True), r"^`sweep_deg` .*sweep_deg=True\.$"),
        (lambda: LinePath((0.0, 0.0, 0.0), (1.0, 1.0)), r"^`start` must be a point"),
        (lambda: LinePath((0.0, 0.0), 5.0), r"^`end` must be a point .*end=5\.0\.$"),
        (lambda: LinePath(("a", "b"), (1.0, 1.0)), r"^`start` .*start=\('a', 'b'\)\.$"),
        (lambda: WaypointsPath("abc"), r"^`points` must be a list of points .*'abc'\.$"),
        (lambda: WaypointsPath(5), r"^`points` must be a list of points .*got 5\.$"),
        (lambda: WaypointsPath([(0, 0), (1, "x")]), r"^`points\[1\]` .*points\[1\]=\(1, 'x'\)"),
        (lambda: WaypointsPath([(0, 0), (1, 1, 1)]), r"^`points\[1\]` must be a point"),
    ],
)
def test_a_path_names_an_argument_of_the_wrong_kind(build: Any, message: str) -> None:
    """Not ``too many values to unpack``, nor a path built from a text's characters."""
    with pytest.raises(TypeError, match=message):
        build()


def test_a_path_takes_points_as_tuples_lists_or_arrays() -> None:
    """The same path from any pair of numbers, numpy's included."""
    circle = CirclePath((10.0, -5.0), 100.0, 30.0, 90.0)
    for center in ([10, -5], np.array([10.0, -5.0]), (np.int64(10), np.float32(-5.0))):
        other = CirclePath(center, np.float64(100.0), 30, 90)
        assert other.center == circle.center
        assert all(isinstance(v, float) for v in other.center)
        assert other.at(0.7) == circle.at(0.7)
    line = LinePath((0.0, 0.0), (3.0, 4.0))
    assert LinePath([0, 0], np.array([3, 4])).at(2.5) == line.at(2.5)
    spline = WaypointsPath([(0.0, 0.0), (50.0, 20.0), (100.0, 0.0)])
    array = WaypointsPath(np.array([[0, 0], [50, 20], [100, 0]]))
    assert array.points == spline.points
    assert array.at(33.0) == spline.at(33.0)


def test_sample_gives_both_ends_and_refuses_fewer_than_two_points() -> None:
    line = LinePath((0.0, 0.0), (30.0, 40.0))
    xs, ys = line.sample(3)
    assert xs == pytest.approx([0.0, 15.0, 30.0])
    assert ys == pytest.approx([0.0, 20.0, 40.0])
    for num in (1, 0, -3, 2.5, True):  # 1 divided by zero; 0 and -3 gave no points
        with pytest.raises(
            ValueError, match=rf"^`num >= 2` must hold \(a whole number\), but got num={num!r}\.$"
        ):
            line.sample(num)  # type: ignore[arg-type]


# -- the windowed search's walk, the global search's memo, the table kept -----------------
@pytest.mark.parametrize(("cx", "hint"), [(20.0, 60.0), (10.0, -50.0)])
def test_a_windowed_search_walks_downhill_past_its_window_either_way(
    cx: float, hint: float
) -> None:
    """The x axis from -100 to 100 mm, C at 1 mm above x = ``cx`` and a window of 2 mm
    around a hint 40-60 mm off, behind or ahead: the walk from the window's edge ends at
    the foot of the perpendicular, u = x = ``cx`` (by hand)."""
    axis = PolynomialPath([0.0], -100.0, 100.0)
    assert axis.closest(cx, 1.0, u_hint=hint, window=2.0) == pytest.approx(cx, abs=1e-9)


def test_the_global_search_keeps_only_the_point_it_answered_for() -> None:
    """Its memo is of one C: a C of the same y (or x) is searched afresh."""
    axis = PolynomialPath([0.0], -100.0, 100.0)
    found = [axis.closest(x, y) for x, y in ((10.0, 1.0), (30.0, 1.0), (30.0, 4.0), (-5.0, 4.0))]
    assert found == pytest.approx([10.0, 30.0, 30.0, -5.0], abs=1e-9)


class _Counted(PolynomialPath):
    """A parabola that counts the evaluations of its speed, which arc length integrates."""

    def __init__(self) -> None:
        super().__init__([0.0, 0.0, 0.002], -100.0, 100.0)
        self.calls = 0

    def _speed(self, u: float) -> float:
        self.calls += 1
        return super()._speed(u)


def test_the_arc_length_table_is_made_once() -> None:
    """``length`` and ``arc_length`` integrate the table once (512 segments, 8 points each)
    and then only a query's partial segment (5 points)."""
    path = _Counted()
    total = path.length
    first = path.calls
    assert first == 512 * 8
    assert path.length == total
    path.arc_length(10.0)
    assert path.calls == first + 5


def test_sample_gives_400_points_by_default() -> None:
    xs, ys = LinePath((0.0, 0.0), (10.0, 0.0)).sample()
    assert len(xs) == len(ys) == 400
    assert (xs[0], xs[-1]) == (0.0, 10.0)


def test_two_waypoint_rows_are_a_straight_segment(tmp_path: Path) -> None:
    """ "Two points give the straight segment": a file of two rows is enough."""
    file = tmp_path / "w.csv"
    file.write_text("x,y\n0,0\n3,4\n", encoding="utf-8")
    points = read_waypoints_csv(file)
    assert points == [(0.0, 0.0), (3.0, 4.0)]
    assert WaypointsPath(points=points).length == pytest.approx(5.0, rel=1e-12)


def _segment_speed_min(h: float, c: tuple[float, ...]) -> float:
    """The least squared speed of a spline segment over ``[0, h]``, brute force: a dense
    grid, then the grid's best bracket searched to the rounding (the velocity's
    components squared, each evaluated by Horner's rule)."""
    a3, a2, a1, _, b3, b2, b1, _ = c

    def speed2(s: np.ndarray | float) -> Any:
        vx = (3.0 * a3 * s + 2.0 * a2) * s + a1
        vy = (3.0 * b3 * s + 2.0 * b2) * s + b1
        return vx * vx + vy * vy

    s = np.linspace(0.0, h, 4001)
    j = int(np.argmin(speed2(s)))
    lo, hi = s[max(j - 1, 0)], s[min(j + 1, len(s) - 1)]
    for _ in range(200):  # golden section: the squared speed is smooth in the bracket
        m1, m2 = lo + 0.382 * (hi - lo), hi - 0.382 * (hi - lo)
        lo, hi = (lo, m2) if speed2(m1) < speed2(m2) else (m1, hi)
    return float(min(speed2(s).min(), speed2(0.5 * (lo + hi))))


def test_a_splines_cusp_is_found_where_its_velocity_vanishes_and_nowhere_else() -> None:
    """The cusp check of every segment at once against brute force. A segment whose
    velocity is ``3 (s - 2)(s - 5)`` and ``6 (s - 2)(s - 1)`` stops at ``s = 2``: a cusp if
    the segment reaches it. Random segments whose least squared speed is far from the
    threshold (1e-12) are refused exactly when it is below; the segment at fault is named.
    Quadratic and straight segments (their cubics' leading coefficients zero) included."""
    from curvtrack.paths.waypoints import _check_speed

    line = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    stops = (1.0, -10.5, 30.0, 0.0, 2.0, -9.0, 12.0, 0.0)
    with pytest.raises(ValueError, match=r"cusp between points\[1\] and points\[2\]\.$"):
        _check_speed((0.0, 1.0, 4.0), (line, stops))
    _check_speed((0.0, 1.0, 2.5), (line, stops))  # 1.5 long, it ends before s = 2
    rng = random.Random(5)
    checked = {"refused": 0, "taken": 0}
    for _ in range(400):
        h = rng.uniform(0.5, 20.0)
        c = [rng.uniform(-2.0, 2.0) for _ in range(8)]
        degree = rng.choice([3, 2, 1])
        for k in range(3 - degree):  # the highest powers dropped
            c[k] = c[4 + k] = 0.0
        if rng.random() < 0.5:  # both components' velocities vanish at one s0 inside
            s0 = float(rng.randint(1, 9)) * h / 10.0
            c[2] = -(3.0 * c[0] * s0 + 2.0 * c[1]) * s0
            c[6] = -(3.0 * c[4] * s0 + 2.0 * c[5]) * s0
        least = _segment_speed_min(h, tuple(c))
        if 1e-15 < least < 1e-9:
            continue  # too near the threshold for the brute force to say
        if least < 1e-12:
            with pytest.raises(ValueError, match=r"cusp between points\[0\] and points\[1\]"):
                _check_speed((0.0, h), (tuple(c),))
            checked["refused"] += 1
        else:
            _check_speed((0.0, h), (tuple(c),))
            checked["taken"] += 1
    assert min(checked.values()) > 100, checked
