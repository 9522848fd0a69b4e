"""``y = c0 + c1 x + c2 x^2 + ...`` travelled from ``x_start`` to ``x_end``."""

from __future__ import annotations

import math
from collections.abc import Sequence

from curvtrack._numbers import require_length, require_numbers
from curvtrack.paths._checks import require_finite
from curvtrack.paths.base import DesiredPath

__all__ = ["MAX_COEFFICIENTS", "PolynomialPath"]

#: The most coefficients a polynomial path may have (degree 15).
MAX_COEFFICIENTS = 16


class PolynomialPath(DesiredPath):
    """An explicit polynomial ``y(x)``, the paper's kind of desired path.

    The parameter is ``u = sigma * x`` with ``sigma = sign(x_end - x_start)``, so that ``u``
    increases in the direction of travel whichever way along x that is.
    """

    def __init__(
        self,
        coefficients: Sequence[float],
        x_start: float,
        x_end: float,
        *,
        name: str = "polynomial",
    ) -> None:
        if isinstance(coefficients, str | bytes):  # its characters are no coefficients
            raise TypeError(f"`coefficients` must be a list of numbers, but got {coefficients!r}.")
        if len(coefficients) == 0:
            raise ValueError("`coefficients` must hold at least one value, but got [].")
        if len(coefficients) > MAX_COEFFICIENTS:
            # Each step evaluates the polynomial several times: thousands of coefficients
            # made a run take minutes, and past degree 15 a polynomial in mm is rounding.
            raise ValueError(
                f"`len(coefficients) <= {MAX_COEFFICIENTS}` must hold (degree 15 at most), but "
                f"got {len(coefficients)} coefficients."
            )
        coefficient = {f"coefficients[{i}]": c for i, c in enumerate(coefficients)}
        require_numbers(**coefficient, x_start=x_start, x_end=x_end)
        self.coefficients = tuple(float(c) for c in coefficients)
        require_finite(coefficients=self.coefficients, x_start=x_start, x_end=x_end)
        if x_start == x_end:
            raise ValueError(f"`x_start != x_end` must hold, but got ({x_start=}, {x_end=}).")
        require_length("|x_end - x_start|", abs(float(x_end) - float(x_start)))
        self.x_start, self.x_end = float(x_start), float(x_end)
        self.sigma = 1.0 if x_end > x_start else -1.0
        # Coefficients of y, y', y'', y''' highest power first, for Horner's rule.
        c = list(self.coefficients)
        derivs = [c]
        for _ in range(3):
            prev = derivs[-1]
            derivs.append([k * prev[k] for k in range(1, len(prev))] or [0.0])
        self._horner = [tuple(reversed(d)) for d in derivs]
        super().__init__(
            name=name, u_start=self.sigma * self.x_start, u_end=self.sigma * self.x_end
        )

    def y(self, x: float) -> float:
        return _horner(self._horner[0], x)

    def derivatives(
        self, u: float
    ) -> tuple[float, float, float, float, float, float, float, float]:
        # Horner's rule written out for each derivative (the same sums as ``_horner``): the
        # tracker asks for derivatives several times a step, and four calls cost more than
        # the arithmetic. ``point`` and ``_speed`` are not asked in a step.
        s = self.sigma
        x = s * u
        h0, h1, h2, h3 = self._horner
        y0 = y1 = y2 = y3 = 0.0
        for c in h0:
            y0 = y0 * x + c
        for c in h1:
            y1 = y1 * x + c
        for c in h2:
            y2 = y2 * x + c
        for c in h3:
            y3 = y3 * x + c
        return (x, y0, s, s * y1, 0.0, y2, 0.0, s * y3)

    def point(self, u: float) -> tuple[float, float]:
        x = self.sigma * u
        return x, _horner(self._horner[0], x)

    def _speed(self, u: float) -> float:
        # The base class's hypot of (x', y'), with y' alone evaluated.
        s = self.sigma
        return math.hypot(s, s * _horner(self._horner[1], s * u))


def _horner(coeffs: tuple[float, ...], x: float) -> float:
    acc = 0.0
    for c in coeffs:
        acc = acc * x + c
    return acc
