"""Desired paths: the curve the tracked point C should follow.

Every path is a parametric curve ``p(u)``, ``u`` in ``[u_start, u_end]`` and increasing in
the direction of travel. A subclass gives the position and three derivatives in ``u``;
this base class turns them into what the tracker senses at a point E of the path: the unit
tangent, the signed curvature, its rate along the arc, the arc length, and the closest
point to C. Everything is plain floats, since the tracker asks once per step.
"""

from __future__ import annotations

import bisect
import itertools
import math
from abc import ABC, abstractmethod
from collections.abc import Hashable
from typing import Any, NamedTuple

__all__ = ["DesiredPath", "PathPoint"]

# Gauss-Legendre nodes and weights on [0, 1]: 8 points for the arc-length table, 5 for the
# partial segment at a query. Both are exact well below 1e-9 mm on the paths shipped here.
_GL8 = (
    (0.0198550717512319, 0.0506142681451881),
    (0.1016667612931866, 0.1111905172266872),
    (0.2372337950418355, 0.1568533229389436),
    (0.4082826787521751, 0.1813418916891810),
    (0.5917173212478249, 0.1813418916891810),
    (0.7627662049581645, 0.1568533229389436),
    (0.8983332387068134, 0.1111905172266872),
    (0.9801449282487681, 0.0506142681451881),
)
_GL5 = (
    (0.0469100770306680, 0.1184634425280945),
    (0.2307653449471585, 0.2393143352496832),
    (0.5, 0.2844444444444444),
    (0.7692346550528415, 0.2393143352496832),
    (0.9530899229693320, 0.1184634425280945),
)
#: Newton steps the convex case of the windowed search may take before it gives up.
_NEWTON_ITERATIONS = 8


class PathPoint(NamedTuple):
    """What the tracker senses at a path point E."""

    u: float
    x: float
    y: float
    tx: float
    ty: float
    curvature: float  # 1/mm, positive turning left
    curvature_rate: float  # d(curvature)/ds, 1/mm^2


class DesiredPath(ABC):
    """A smooth planar curve travelled from ``u_start`` to ``u_end``."""

    #: Number of table segments for arc length and the global closest-point search.
    table_segments: int = 512
    #: Arc length (mm) before the end of a closed path within which a global search
    #: answers with the start: well above rounding, well below a tracking step.
    seam_tolerance: float = 1e-6
    #: The windowed search of :meth:`closest` takes Newton's method alone when a bound on
    #: the curvature in the window times the farthest C can be from it is below this: the
    #: squared distance is then convex in arc length there (see :meth:`_newton_if_convex`).
    convex_margin: float = 0.5

    def __init__(self, *, name: str, u_start: float, u_end: float, closed: bool = False) -> None:
        if not u_end > u_start:
            raise ValueError(f"`u_start < u_end` must hold, but got ({u_start=}, {u_end=}).")
        self.name = name
        self.u_start = float(u_start)
        self.u_end = float(u_end)
        self.closed = closed
        self._knots: list[float] | None = None
        self._cumulative: list[float] | None = None
        self._knot_points: list[tuple[float, float]] | None = None
        self._kappa_bounds: list[float] | None = None
        #: Memo of what is derived from the path alone or with a mechanism (the reachable
        #: length, the fast engine's arrays).
        self.memo: dict[Hashable, Any] = {}

    # -- what a subclass provides -------------------------------------------------------
    @abstractmethod
    def derivatives(
        self, u: float
    ) -> tuple[float, float, float, float, float, float, float, float]:
        """``x, y, x', y', x'', y'', x''', y'''`` at ``u`` (derivatives in ``u``)."""

    def breakpoints(self) -> list[float]:
        """Parameters where a derivative may jump (spline knots); the ends are implied."""
        return []

    # -- geometry at a parameter -----------------------------------------------------------
    def point(self, u: float) -> tuple[float, float]:
        d = self.derivatives(u)
        return d[0], d[1]

    def at(self, u: float) -> PathPoint:
        """Position, unit tangent, curvature and curvature rate at ``u``."""
        return _frame(u, self.derivatives(u))

    def _at_speed(self, u: float) -> tuple[PathPoint, float]:
        """:meth:`at` and :meth:`_speed` at ``u``, from one evaluation of the derivatives
        (the same values as apart): the tracker needs both at every step."""
        d = self.derivatives(u)
        return _frame(u, d), math.hypot(d[2], d[3])

    @property
    def start(self) -> tuple[float, float]:
        return self.point(self.u_start)

    @property
    def end(self) -> tuple[float, float]:
        return self.point(self.u_end)

    # -- arc length --------------------------------------------------------------------------
    def _speed(self, u: float) -> float:
        d = self.derivatives(u)
        return math.hypot(d[2], d[3])

    def _segment_length(self, a: float, b: float, rule: tuple[tuple[float, float], ...]) -> float:
        h = b - a
        return h * sum(w * self._speed(a + h * t) for t, w in rule)

    def _table(self) -> tuple[list[float], list[float]]:
        if self._knots is None or self._cumulative is None:
            n = self.table_segments
            span = self.u_end - self.u_start
            knots = {self.u_start + span * k / n for k in range(n + 1)}
            knots.update(b for b in self.breakpoints() if self.u_start < b < self.u_end)
            ordered = sorted(knots)
            cumulative = [0.0]
            for a, b in itertools.pairwise(ordered):
                cumulative.append(cumulative[-1] + self._segment_length(a, b, _GL8))
            self._knots, self._cumulative = ordered, cumulative
        return self._knots, self._cumulative

    @property
    def length(self) -> float:
        """Total arc length (mm)."""
        return self._table()[1][-1]

    def arc_length(self, u: float) -> float:
        """Arc length (mm) from the start to parameter ``u``."""
        knots, cumulative = self._table()
        u = min(max(u, self.u_start), self.u_end)
        k = min(bisect.bisect_right(knots, u) - 1, len(knots) - 2)
        return cumulative[k] + self._segment_length(knots[k], u, _GL5)

    # -- the closest point ---------------------------------------------------------------------
    def _refine(self, x: float, y: float, lo: float, u: float, hi: float) -> float:
        """Safeguarded Newton on ``g(u) = (p - c) . p'`` inside ``[lo, hi]``."""
        for _ in range(50):
            px, py, dx, dy, ddx, ddy, _, _ = self.derivatives(u)
            ex, ey = px - x, py - y
            g = ex * dx + ey * dy
            gp = dx * dx + dy * dy + ex * ddx + ey * ddy
            if g > 0.0:
                hi = u
            else:
                lo = u
            step = g / gp if gp > 0.0 else math.inf
            new = u - step
            if not lo <= new <= hi:
                new = 0.5 * (lo + hi)
            if abs(new - u) <= 1e-13 * (1.0 + abs(u)):
                return new
            u = new
        return u

    def _search(self, x: float, y: float, grid: list[float]) -> float:
        """Closest point to ``(x, y)`` over the increasing samples ``grid``.

        Every sampled local minimum that could beat the best sample is refined, not only the
        best sample: where two branches of the path (a hairpin, a figure-eight) are nearly
        as close, the best sample can sit on the wrong one; and on a closed path the start
        sample wins the tie with the end sample even when C is just before the end.
        """
        pts = self._table_points() if grid is self._knots else [self.point(u) for u in grid]
        # Squared distances order the samples; distances are taken only where they are
        # compared with lengths.
        sq = [(px - x) * (px - x) + (py - y) * (py - y) for px, py in pts]
        last = len(grid) - 1
        best = sq.index(min(sq))
        best_u = grid[best]
        best_d = math.hypot(pts[best][0] - x, pts[best][1] - y)
        for k in _local_minima(sq):
            left, right = max(k - 1, 0), min(k + 1, last)
            # The distance changes no faster than the arc length, and the arc between
            # samples is about the chord: a bracket farther than the best by more than its
            # spacing cannot hold a closer point.
            spacing = max(math.dist(pts[left], pts[k]), math.dist(pts[k], pts[right]))
            if math.hypot(pts[k][0] - x, pts[k][1] - y) - spacing > best_d:
                continue
            u = self._refine(x, y, grid[left], grid[k], grid[right])
            px, py = self.point(u)
            d = math.hypot(px - x, py - y)
            if d < best_d:
                best_u, best_d = u, d
        return best_u

    def _table_points(self) -> list[tuple[float, float]]:
        """The path's points at the table's knots, for the global search (computed once)."""
        if self._knot_points is None:
            self._knot_points = [self.point(u) for u in self._table()[0]]
        return self._knot_points

    def _curvature_bounds(self) -> list[float]:
        """A bound on ``|curvature|`` over each table segment (computed once).

        Sampled, with a margin: twice the largest ``|curvature|`` at the segment's ends and
        midpoint plus the largest ``|d curvature / ds|`` there times half the segment's
        arc length. The table is fine enough that the curvature varies little within a
        segment, so this is several times the true maximum; where the curvature is not
        finite (a cusp) the bound is infinite and the robust search is used.
        """
        if self._kappa_bounds is None:
            knots, cumulative = self._table()
            ends = [self.at(u) for u in knots]
            bounds = []
            for k, (a, b) in enumerate(itertools.pairwise(knots)):
                samples = (ends[k], self.at(0.5 * (a + b)), ends[k + 1])
                kappa = max(abs(p.curvature) for p in samples)
                rate = max(abs(p.curvature_rate) for p in samples)
                bound = 2.0 * (kappa + rate * 0.5 * (cumulative[k + 1] - cumulative[k]))
                bounds.append(bound if math.isfinite(bound) else math.inf)
            self._kappa_bounds = bounds
        return self._kappa_bounds

    def _newton_if_convex(
        self,
        x: float,
        y: float,
        hint: float,
        lo: float,
        hi: float,
        d: tuple[float, ...] | None = None,
    ) -> float:
        """The closest point in ``[lo, hi]`` by Newton's method alone, when that is sure to
        be the one the sampled search finds; NaN when it is not.

        The squared distance ``f(s) = |p(s) - C|^2 / 2`` has ``f'' = 1 - kappa n . (C - p)``
        in arc length ``s``, and in the window ``|C - p(s)|`` is at most the distance from
        the hint plus the window's arc length. When the curvature bound of the table
        segments the window touches times that is below ``convex_margin``, ``f`` is convex
        there with one minimum, which Newton's method from the hint finds; the sampled
        search ends in Newton's method at the same root, so the two agree to rounding. When
        Newton does not converge within a few steps or leaves the window (the minimum may be
        on or beyond its edge), the sampled search answers. ``d``: :meth:`derivatives` at
        the hint, when the caller has them (its point and Newton's first step are those).
        """
        # The tracker's every step comes here: the overheads are kept out of the loop.
        knots, cumulative = self._table()
        bounds = self._curvature_bounds()
        last = len(knots) - 2
        k_lo = min(bisect.bisect_right(knots, lo) - 1, last)
        k_hi = min(bisect.bisect_right(knots, hi) - 1, last)
        if d is None:
            d = self.derivatives(hint)
        px, py, dx, dy, ddx, ddy, _, _ = d
        ex, ey = px - x, py - y
        reach = math.sqrt(ex * ex + ey * ey) + (cumulative[k_hi + 1] - cumulative[k_lo])
        bound = bounds[k_lo] if k_lo == k_hi else max(bounds[k_lo : k_hi + 1])
        if not bound * reach < self.convex_margin:
            return math.nan
        u = hint
        edge_tol = 1e-9 * (hi - lo)
        inner_lo, inner_hi = lo + edge_tol, hi - edge_tol
        derivatives = self.derivatives
        for _ in range(_NEWTON_ITERATIONS):
            gp = dx * dx + dy * dy + ex * ddx + ey * ddy
            if not gp > 0.0:
                break
            new = u - (ex * dx + ey * dy) / gp
            if not inner_lo < new < inner_hi:
                break
            if abs(new - u) <= 1e-13 * (1.0 + abs(u)):
                return new
            u = new
            px, py, dx, dy, ddx, ddy, _, _ = derivatives(u)
            ex, ey = px - x, py - y
        return math.nan

    def _descend(self, x: float, y: float, inner: float, edge: float) -> float:
        """Follow the distance downhill from ``edge`` onwards, away from ``inner``.

        For when C moved farther than the window allowed for. Steps double up to the table's
        spacing, the resolution the global search relies on too, so the walk costs at most
        a global search and cannot leap to another branch across a gap the table resolves.
        """
        direction = 1.0 if edge > inner else -1.0
        limit = self.u_end if direction > 0.0 else self.u_start
        step_max = (self.u_end - self.u_start) / self.table_segments
        step = min(abs(edge - inner), step_max)
        a, b = inner, edge
        bx, by = self.point(b)
        db = math.hypot(bx - x, by - y)
        while True:
            c = b + direction * step
            c = min(c, limit) if direction > 0.0 else max(c, limit)
            cx, cy = self.point(c)
            dc = math.hypot(cx - x, cy - y)
            if dc >= db or c == limit:
                break
            a, b, db = b, c, dc
            step = min(2.0 * step, step_max)
        if dc < db:  # still downhill at the end of the path
            return c
        lo, hi = min(a, c), max(a, c)
        u = self._refine(x, y, lo, b, hi)
        px, py = self.point(u)
        return u if math.hypot(px - x, py - y) <= db else b

    def _snap_seam(self, u: float) -> float:
        """On a closed path the seam is both ends; a global search there answers the start.

        Otherwise a tracker started on the seam would find itself at the end at once.
        """
        if self.closed and (self.u_end - u) * self._speed(self.u_end) <= self.seam_tolerance:
            return self.u_start
        return u

    def closest(
        self, x: float, y: float, u_hint: float | None = None, window: float = 0.0
    ) -> float:
        """Parameter of the point E of the path closest to ``(x, y)``.

        Without ``u_hint`` the whole path is searched (on a closed path the seam counts as
        the start). With it, only the arc within about ``window`` mm of ``u_hint`` is; when
        the closest point there is on the window's edge, the search follows the distance
        downhill along the path from that edge. So a tracker that moves a bounded distance
        per step pays O(1) per step and never jumps to another branch of a closed or
        self-approaching path, nor back across the seam of a closed one.
        """
        if u_hint is None:
            # A sweep starts many runs from one pose: the last global search is kept.
            x0, y0, u0 = self.memo.get("global_closest", (math.nan, math.nan, math.nan))
            if x0 == x and y0 == y:
                return float(u0)
            u = self._snap_seam(self._search(x, y, self._table()[0]))
            self.memo["global_closest"] = (x, y, u)
            return u
        hint = min(max(u_hint, self.u_start), self.u_end)
        # The derivatives at the hint give the speed there (as :meth:`_speed`), and the
        # point and first step of Newton's method.
        d = self.derivatives(hint)
        du = max(window, 1e-6) / math.hypot(d[2], d[3])
        lo = max(self.u_start, hint - du)
        hi = min(self.u_end, hint + du)
        u = self._newton_if_convex(x, y, hint, lo, hi, d)
        if u == u:  # not NaN
            return u
        # No coarser than the table, whose resolution the global search relies on.
        n = max(8, math.ceil(self.table_segments * (hi - lo) / (self.u_end - self.u_start)))
        grid = [lo + (hi - lo) * k / n for k in range(n)] + [hi]
        u = self._search(x, y, grid)
        edge_tol = 1e-9 * (hi - lo)
        if u - lo <= edge_tol and lo > self.u_start:
            return self._descend(x, y, grid[1], lo)
        if hi - u <= edge_tol and hi < self.u_end:
            return self._descend(x, y, grid[-2], hi)
        return u

    def sample(self, num: int = 400) -> tuple[list[float], list[float]]:
        """``num`` points along the path, for drawing (its two ends among them)."""
        if isinstance(num, bool) or not isinstance(num, int) or num < 2:
            raise ValueError(f"`num >= 2` must hold (a whole number), but got {num=!r}.")
        us = [self.u_start + (self.u_end - self.u_start) * k / (num - 1) for k in range(num)]
        pts = [self.point(u) for u in us]
        return [p[0] for p in pts], [p[1] for p in pts]


def _local_minima(dist: list[float]) -> list[int]:
    """Indices of the samples not farther than a neighbour on either side (an end sample
    has one neighbour; a NaN sample counts, as no comparison rules it out)."""
    last = len(dist) - 1
    if last == 0:
        return [0]
    found = [] if dist[0] > dist[1] else [0]
    found.extend(k for k in range(1, last) if not (dist[k] > dist[k - 1] or dist[k] > dist[k + 1]))
    if not dist[last] > dist[last - 1]:
        found.append(last)
    return found


def _frame(u: float, d: tuple[float, ...]) -> PathPoint:
    """The :class:`PathPoint` at ``u`` of a path whose derivatives there are ``d``."""
    x, y, dx, dy, ddx, ddy, d3x, d3y = d
    v2 = dx * dx + dy * dy
    v = math.sqrt(v2)
    cross = dx * ddy - dy * ddx
    kappa = cross / (v2 * v)
    # d(kappa)/du = (x'y''' - y'x''')/v^3 - 3 (x'y'' - y'x'')(x'x'' + y'y'')/v^5
    dkappa_du = (dx * d3y - dy * d3x) / (v2 * v) - 3.0 * cross * (dx * ddx + dy * ddy) / (
        v2 * v2 * v
    )
    return PathPoint(u, x, y, dx / v, dy / v, kappa, dkappa_du / v)
