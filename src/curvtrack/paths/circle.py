"""A circular arc, up to one full loop, with closed forms for everything the tracker asks."""

from __future__ import annotations

import math

from curvtrack._numbers import require_length, require_numbers
from curvtrack.paths._checks import as_point, require_finite
from curvtrack.paths.base import DesiredPath, PathPoint

__all__ = ["CirclePath"]

_TWO_PI = 2.0 * math.pi


class CirclePath(DesiredPath):
    """An arc of the circle about ``center`` of ``radius``, from the angle ``start_deg``.

    A positive ``sweep_deg`` travels counter-clockwise, a negative one clockwise; a sweep of
    +-360 degrees is a closed loop. The parameter is the angle travelled in radians,
    ``u`` in ``[0, |sweep|]`` and unwrapped, so a full loop has distinct parameters at its
    start and its end: a warm-started search near the end of the loop stays there and the
    tracker finishes after one loop.
    """

    def __init__(
        self,
        center: tuple[float, float],
        radius: float,
        start_deg: float,
        sweep_deg: float,
        *,
        name: str = "circle",
    ) -> None:
        cx, cy = as_point("center", center)
        require_numbers(radius=radius, start_deg=start_deg, sweep_deg=sweep_deg)
        require_finite(center=(cx, cy), radius=radius, start_deg=start_deg, sweep_deg=sweep_deg)
        require_length("radius", radius)
        if sweep_deg == 0.0:
            raise ValueError(f"`sweep_deg != 0` must hold, but got sweep_deg={sweep_deg!r}.")
        if abs(sweep_deg) > 360.0:
            raise ValueError(f"`|sweep_deg| <= 360` must hold, but got sweep_deg={sweep_deg!r}.")
        # An arc too short to track (a sweep of 1e-12 degrees) is refused as a line is.
        require_length("arc length", float(radius) * math.radians(abs(float(sweep_deg))))
        self.center = (cx, cy)
        self.radius = float(radius)
        # Reduced exactly (``fmod`` has no rounding), so that a start of 1e20 degrees is an
        # angle the arithmetic of a run can turn, and any start within a turn is itself.
        self.start_deg = math.fmod(float(start_deg), 360.0)
        self.sweep_deg = float(sweep_deg)
        self._cx, self._cy = self.center
        self._theta0 = math.radians(self.start_deg)
        # +1 counter-clockwise, -1 clockwise: the sign of the curvature and of d(theta)/du.
        self._dir = 1.0 if sweep_deg > 0.0 else -1.0
        super().__init__(
            name=name,
            u_start=0.0,
            u_end=math.radians(abs(self.sweep_deg)),
            closed=abs(self.sweep_deg) == 360.0,
        )

    def _angle(self, u: float) -> float:
        return self._theta0 + self._dir * u

    def derivatives(
        self, u: float
    ) -> tuple[float, float, float, float, float, float, float, float]:
        r, s = self.radius, self._dir
        c, sn = math.cos(self._angle(u)), math.sin(self._angle(u))
        return (
            self._cx + r * c,
            self._cy + r * sn,
            -s * r * sn,
            s * r * c,
            -r * c,
            -r * sn,
            s * r * sn,
            -s * r * c,
        )

    def point(self, u: float) -> tuple[float, float]:
        theta = self._angle(u)
        return self._cx + self.radius * math.cos(theta), self._cy + self.radius * math.sin(theta)

    def at(self, u: float) -> PathPoint:
        theta = self._angle(u)
        c, sn = math.cos(theta), math.sin(theta)
        s = self._dir
        return PathPoint(
            u,
            self._cx + self.radius * c,
            self._cy + self.radius * sn,
            -s * sn,
            s * c,
            s / self.radius,
            0.0,
        )

    def _at_speed(self, u: float) -> tuple[PathPoint, float]:
        return self.at(u), self._speed(u)

    def _speed(self, u: float) -> float:
        return self.radius

    @property
    def length(self) -> float:
        return self.radius * self.u_end

    def arc_length(self, u: float) -> float:
        return self.radius * min(max(u, self.u_start), self.u_end)

    def closest(
        self, x: float, y: float, u_hint: float | None = None, window: float = 0.0
    ) -> float:
        """Closed form: the angle of ``(x, y)`` about the centre, as a parameter.

        With ``u_hint`` the angle is unwrapped to the branch nearest the hint and clamped to
        the arc (``window`` is not needed: the answer is exact wherever C is). Without it,
        the closest point of the whole arc, an end point when C's angle lies outside it.
        At the centre every point is equally close; the hint, or the start, is kept.
        """
        ex, ey = x - self._cx, y - self._cy
        if u_hint is not None:
            hint = min(max(u_hint, self.u_start), self.u_end)
            if ex == 0.0 and ey == 0.0:
                return hint
            u = self._dir * (math.atan2(ey, ex) - self._theta0)
            u += _TWO_PI * round((hint - u) / _TWO_PI)
            return min(max(u, self.u_start), self.u_end)
        if ex == 0.0 and ey == 0.0:
            return self.u_start
        u = (self._dir * (math.atan2(ey, ex) - self._theta0)) % _TWO_PI
        if u <= self.u_end:
            return self._snap_seam(u)
        # Outside the arc: the nearer end point, the start on a tie.
        sx, sy = self.start
        fx, fy = self.end
        to_start = (sx - x) ** 2 + (sy - y) ** 2
        to_end = (fx - x) ** 2 + (fy - y) ** 2
        return self.u_start if to_start <= to_end else self.u_end
