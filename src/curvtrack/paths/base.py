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
from typing import NamedTuple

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

    def __init__(self, *, name: str, u_start: float, u_end: float, closed: bool = False) -> None:
        if not u_end > u_start:
            raise ValueError(f"`u_start < u_end` must hold, but got ({u_start=}, {u_end=}).")
        self.name = name
        self.u_start = float(u_start)
        self.u_end = float(u_end)
        self.closed = closed
        self._knots: list[float] | None = None
        self._cumulative: list[float] | None = None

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
        x, y, dx, dy, ddx, ddy, d3x, d3y = self.derivatives(u)
        v2 = dx * dx + dy * dy
        v = math.sqrt(v2)
        cross = dx * ddy - dy * ddx
        kappa = cross / (v2 * v)
        # d(kappa)/du = (x'y''' - y'x''')/v^3 - 3 (x'y'' - y'x'')(x'x'' + y'y'')/v^5
        dkappa_du = (dx * d3y - dy * d3x) / (v2 * v) - 3.0 * cross * (dx * ddx + dy * ddy) / (
            v2 * v2 * v
        )
        return PathPoint(u, x, y, dx / v, dy / v, kappa, dkappa_du / v)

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
        best_k, best_d = 0, math.inf
        for k, u in enumerate(grid):
            px, py = self.point(u)
            d = (px - x) ** 2 + (py - y) ** 2
            if d < best_d:
                best_k, best_d = k, d
        lo = grid[max(best_k - 1, 0)]
        hi = grid[min(best_k + 1, len(grid) - 1)]
        u = self._refine(x, y, lo, grid[best_k], hi)
        # The refined point can only improve on the best sample.
        px, py = self.point(u)
        return u if (px - x) ** 2 + (py - y) ** 2 <= best_d else grid[best_k]

    def closest(
        self, x: float, y: float, u_hint: float | None = None, window: float = 0.0
    ) -> float:
        """Parameter of the point E of the path closest to ``(x, y)``.

        Without ``u_hint`` the whole path is searched. With it, only the arc within
        ``window`` mm of ``u_hint`` is (widened while the minimum sits on its edge), so a
        tracker that moves a bounded distance per step pays O(1) per step and never jumps to
        another branch of a closed or self-approaching path.
        """
        if u_hint is None:
            knots = self._table()[0]
            return self._search(x, y, knots)
        speed = self._speed(u_hint)
        du = max(window, 1e-6) / speed
        for _ in range(40):
            lo = max(self.u_start, u_hint - du)
            hi = min(self.u_end, u_hint + du)
            grid = [lo + (hi - lo) * k / 8 for k in range(9)]
            u = self._search(x, y, grid)
            interior_lo = u > grid[0] or lo == self.u_start
            interior_hi = u < grid[-1] or hi == self.u_end
            if interior_lo and interior_hi:
                return u
            du *= 2.0
        return u

    def sample(self, num: int = 400) -> tuple[list[float], list[float]]:
        """``num`` points along the path, for drawing."""
        us = [self.u_start + (self.u_end - self.u_start) * k / (num - 1) for k in range(num)]
        pts = [self.point(u) for u in us]
        return [p[0] for p in pts], [p[1] for p in pts]
