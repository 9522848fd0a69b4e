"""A straight segment, with closed forms for everything the tracker asks."""

from __future__ import annotations

import math

from curvtrack._numbers import require_length
from curvtrack.paths._checks import as_point, require_finite
from curvtrack.paths.base import DesiredPath, PathPoint

__all__ = ["LinePath"]


class LinePath(DesiredPath):
    """The segment from ``start`` to ``end``; the parameter is the arc length (mm)."""

    def __init__(
        self,
        start: tuple[float, float],
        end: tuple[float, float],
        *,
        name: str = "line",
    ) -> None:
        x0, y0 = as_point("start", start)
        x1, y1 = as_point("end", end)
        require_finite(start=(x0, y0), end=(x1, y1))
        if (x0, y0) == (x1, y1):
            raise ValueError(f"`start != end` must hold, but got start={start!r}, end={end!r}.")
        self._x0, self._y0 = float(x0), float(y0)
        span = math.hypot(x1 - x0, y1 - y0)
        require_length("length", span)
        self._tx, self._ty = (x1 - x0) / span, (y1 - y0) / span
        super().__init__(name=name, u_start=0.0, u_end=span)

    def derivatives(
        self, u: float
    ) -> tuple[float, float, float, float, float, float, float, float]:
        x, y = self.point(u)
        return x, y, self._tx, self._ty, 0.0, 0.0, 0.0, 0.0

    def point(self, u: float) -> tuple[float, float]:
        return self._x0 + self._tx * u, self._y0 + self._ty * u

    def at(self, u: float) -> PathPoint:
        x, y = self.point(u)
        return PathPoint(u, x, y, self._tx, self._ty, 0.0, 0.0)

    def _at_speed(self, u: float) -> tuple[PathPoint, float]:
        return self.at(u), self._speed(u)

    def _speed(self, u: float) -> float:
        return 1.0

    @property
    def length(self) -> float:
        return self.u_end

    def arc_length(self, u: float) -> float:
        return min(max(u, self.u_start), self.u_end)

    def closest(
        self, x: float, y: float, u_hint: float | None = None, window: float = 0.0
    ) -> float:
        """The projection of ``(x, y)`` on the segment; a segment has one closest point, so
        ``u_hint`` and ``window`` do not change the answer."""
        along = (x - self._x0) * self._tx + (y - self._y0) * self._ty
        return min(max(along, self.u_start), self.u_end)
