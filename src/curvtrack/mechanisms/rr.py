"""The revolute-revolute arm of the paper's Section 4.

``lam`` is the absolute angle of link 1 (``A*A``) from the global x axis and ``mu`` the
elbow angle of link 2 (``AC``) relative to link 1, so
``C = l1 (cos lam, sin lam) + l2 (cos(lam + mu), sin(lam + mu))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from curvtrack._numbers import is_number, require_length
from curvtrack.speed_ratios import SpeedRatios, _rr_speed_ratios

__all__ = ["RRArm", "UnreachableError"]


class UnreachableError(ValueError):
    """A point lies outside the annulus the arm can reach."""


@dataclass(frozen=True, kw_only=True, slots=True)
class RRArm:
    """A planar RR arm with link lengths ``l1`` and ``l2`` (mm), base at the origin."""

    l1: float
    l2: float

    def __post_init__(self) -> None:
        for key in ("l1", "l2"):
            value = getattr(self, key)
            if not is_number(value):
                raise TypeError(f"`{key}` must be a number (mm), but got {key}={value!r}.")
            require_length(key, value)

    @property
    def name(self) -> str:
        return "rr"

    @property
    def r_max(self) -> float:
        return self.l1 + self.l2

    @property
    def r_min(self) -> float:
        return abs(self.l1 - self.l2)

    def position(self, lam: float, mu: float) -> tuple[float, float]:
        a = lam + mu
        return (
            self.l1 * math.cos(lam) + self.l2 * math.cos(a),
            self.l1 * math.sin(lam) + self.l2 * math.sin(a),
        )

    def elbow(self, lam: float) -> tuple[float, float]:
        """The elbow A."""
        return self.l1 * math.cos(lam), self.l1 * math.sin(lam)

    def skeleton(self, lam: float, mu: float) -> list[tuple[float, float]]:
        return [(0.0, 0.0), self.elbow(lam), self.position(lam, mu)]

    def partials(
        self, lam: float, mu: float
    ) -> tuple[float, float, float, float, float, float, float, float, float, float]:
        c1, s1 = math.cos(lam), math.sin(lam)
        a = lam + mu
        c12, s12 = self.l2 * math.cos(a), self.l2 * math.sin(a)
        x, y = self.l1 * c1 + c12, self.l1 * s1 + s12
        # C_lam = k x C, C_mu = k x (C - A); second partials turn each once more.
        return (-y, x, -s12, c12, -x, -y, -c12, -s12, -c12, -s12)

    def speed_ratios(
        self, lam: float, mu: float, tx: float, ty: float, curvature: float
    ) -> SpeedRatios:
        return _rr_speed_ratios(self.l1, self.l2, lam, mu, tx, ty, curvature)

    def reach_margin(self, x: float, y: float) -> float:
        r = math.hypot(x, y)
        # ``r_max`` and ``r_min`` written out: the tracker asks twice a step.
        return min((self.l1 + self.l2) - r, r - abs(self.l1 - self.l2))

    def branch(self, lam: float, mu: float) -> int:
        s = math.sin(mu)
        return 1 if s > 0.0 else (-1 if s < 0.0 else 0)

    def inverse(self, x: float, y: float, branch: int) -> tuple[float, float]:
        """The pose with C at ``(x, y)``; ``branch`` +1 puts the elbow angle mu in (0, pi)."""
        if branch not in (1, -1):
            raise ValueError(f"`branch` must be +1 or -1, but got {branch=}.")
        r2 = x * x + y * y
        cos_mu = (r2 - self.l1**2 - self.l2**2) / (2.0 * self.l1 * self.l2)
        if not -1.0 - 1e-12 <= cos_mu <= 1.0 + 1e-12:
            raise UnreachableError(
                f"point ({x:.6g}, {y:.6g}) mm is at distance {math.sqrt(r2):.6g} mm from the "
                f"base, outside the reachable annulus [{self.r_min:.6g}, {self.r_max:.6g}] mm"
            )
        mu = branch * math.acos(max(-1.0, min(1.0, cos_mu)))
        lam = math.atan2(y, x) - math.atan2(
            self.l2 * math.sin(mu), self.l1 + self.l2 * math.cos(mu)
        )
        lam = math.atan2(math.sin(lam), math.cos(lam))
        return lam, mu
