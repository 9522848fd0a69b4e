"""A smooth cubic spline through waypoints, and a reader for waypoint CSV files."""

from __future__ import annotations

import bisect
import csv
import itertools
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from curvtrack._numbers import MIN_LENGTH
from curvtrack.paths._checks import as_point
from curvtrack.paths.base import DesiredPath

__all__ = ["WaypointsPath", "read_waypoints_csv"]

#: Below this speed (mm of path per mm of chord parameter; about 1 away from cusps) the
#: spline has a cusp, where the tangent and the curvature are undefined.
_MIN_SPEED = 1e-6

# Per segment: x and y coefficients, highest power first, in ``s = u - knot``.
_Coefficients = tuple[float, float, float, float, float, float, float, float]


class WaypointsPath(DesiredPath):
    """The cubic spline through ``points``, travelled from the first point to the last.

    The parameter is the cumulative chord length (mm), so the speed stays near 1. The end
    conditions are natural, or periodic when the first and last points are the same: then
    the path is a closed, C2 loop. Two points give the straight segment between them.
    """

    def __init__(self, points: Sequence[tuple[float, float]], *, name: str = "waypoints") -> None:
        given: object = points  # checked as what it is, whatever the annotation says
        if isinstance(given, str | bytes) or not isinstance(given, Iterable):
            raise TypeError(f"`points` must be a list of points (x, y) in mm, but got {given!r}.")
        pts = [as_point(f"points[{i}]", p) for i, p in enumerate(points)]
        _check_points(pts)
        self.points = tuple(pts)
        chords = [math.dist(p, q) for p, q in itertools.pairwise(pts)]
        knots = list(itertools.accumulate(chords, initial=0.0))
        if not knots[-1] >= MIN_LENGTH:  # as a line shorter than 0.001 mm is refused
            raise ValueError(
                "`chord length >= 0.001` must hold (mm, the steps between the points summed), "
                f"but got chord length={knots[-1]!r}."
            )
        closed = len(pts) > 2 and pts[0] == pts[-1]
        if len(pts) == 2:
            (x0, y0), (x1, y1) = pts
            coefficients = [
                _segment((0.0, 0.0, (x1 - x0) / knots[1], x0), (0.0, 0.0, (y1 - y0) / knots[1], y0))
            ]
        else:
            from scipy.interpolate import CubicSpline  # only where a spline is built

            # Steps far shorter than the others overflow the spline's arithmetic: that is
            # reported below, with the points at fault, not as scipy's warnings and errors.
            with np.errstate(all="ignore"):
                try:
                    spline = CubicSpline(
                        np.array(knots), np.array(pts), bc_type="periodic" if closed else "natural"
                    )
                except ValueError:  # scipy's check of its own arrays, for infs or NaNs
                    spline = None
            if spline is None or not np.isfinite(spline.c).all():
                raise ValueError(_overflow(chords))
            c = spline.c  # indexed (power from 3 down to 0, segment, coordinate)
            coefficients = [_segment(c[:, k, 0], c[:, k, 1]) for k in range(len(chords))]
            knots = [float(v) for v in spline.x]
        self._spline_knots = tuple(knots)
        self._coefficients: tuple[_Coefficients, ...] = tuple(coefficients)
        _check_speed(self._spline_knots, self._coefficients)
        super().__init__(name=name, u_start=knots[0], u_end=knots[-1], closed=closed)

    def breakpoints(self) -> list[float]:
        return list(self._spline_knots[1:-1])

    def derivatives(
        self, u: float
    ) -> tuple[float, float, float, float, float, float, float, float]:
        knots = self._spline_knots
        k = min(max(bisect.bisect_right(knots, u) - 1, 0), len(knots) - 2)
        s = u - knots[k]
        a3, a2, a1, a0, b3, b2, b1, b0 = self._coefficients[k]
        return (
            ((a3 * s + a2) * s + a1) * s + a0,
            ((b3 * s + b2) * s + b1) * s + b0,
            (3.0 * a3 * s + 2.0 * a2) * s + a1,
            (3.0 * b3 * s + 2.0 * b2) * s + b1,
            6.0 * a3 * s + 2.0 * a2,
            6.0 * b3 * s + 2.0 * b2,
            6.0 * a3,
            6.0 * b3,
        )

    def point(self, u: float) -> tuple[float, float]:
        knots = self._spline_knots
        k = min(max(bisect.bisect_right(knots, u) - 1, 0), len(knots) - 2)
        s = u - knots[k]
        a3, a2, a1, a0, b3, b2, b1, b0 = self._coefficients[k]
        return ((a3 * s + a2) * s + a1) * s + a0, ((b3 * s + b2) * s + b1) * s + b0


def _segment(xs: Sequence[float], ys: Sequence[float]) -> _Coefficients:
    a3, a2, a1, a0 = (float(v) for v in xs)
    b3, b2, b1, b0 = (float(v) for v in ys)
    return a3, a2, a1, a0, b3, b2, b1, b0


def _check_points(pts: list[tuple[float, float]]) -> None:
    if len(pts) < 2:
        raise ValueError(f"`points` must hold at least two points, but got {len(pts)}.")
    for i, (x, y) in enumerate(pts):
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"`points` must be finite, but got points[{i}]={(x, y)!r}.")
    for i, (p, q) in enumerate(itertools.pairwise(pts)):
        if p == q:
            raise ValueError(f"`points[{i}] != points[{i + 1}]` must hold, but both are {p!r}.")
    if len(pts) == 3 and pts[0] == pts[-1]:
        raise ValueError(
            f"`points` must hold at least three distinct points to close a loop, but got {pts!r}."
        )


def _overflow(chords: list[float]) -> str:
    """Why a spline's arithmetic overflowed, in the points' terms: steps far shorter than
    the others (or points at the edge of the floats' range)."""
    k = min(range(len(chords)), key=chords.__getitem__)
    return (
        f"`points` give a spline whose arithmetic overflows: its shortest step, points[{k}] "
        f"to points[{k + 1}], is {chords[k]:.3g} mm, its longest {max(chords):.3g} mm."
    )


def _check_speed(knots: tuple[float, ...], coefficients: tuple[_Coefficients, ...]) -> None:
    """Reject a spline whose speed vanishes: points that double back give a cusp.

    Every segment at once, as arrays (a segment at a time, with numpy's polynomial
    functions, a spline through 5,000 points took 2 s): the squared speed is a quartic in
    the segment's parameter, whose minimum over the segment is at an end or where its
    derivative, a cubic, vanishes; the cubics' roots are the eigenvalues of their
    companion matrices, as ``numpy.roots`` finds them, all in one call. The speed there is
    taken from the velocity's components (the quartic expanded, as numpy's functions had
    it, found cusps in rounding noise)."""
    chords = [b - a for a, b in itertools.pairwise(knots)]
    c = np.asarray(coefficients, dtype=float).reshape(-1, 8)
    h = np.asarray(chords)
    with np.errstate(all="ignore"):
        # The velocity's coefficients, s^2 to s^0, and the squared speed's, s^4 to s^0.
        p2, p1, p0 = 3.0 * c[:, 0], 2.0 * c[:, 1], c[:, 2]
        q2, q1, q0 = 3.0 * c[:, 4], 2.0 * c[:, 5], c[:, 6]
        quartic = np.stack(
            [
                p2 * p2 + q2 * q2,
                2.0 * (p2 * p1 + q2 * q1),
                p1 * p1 + 2.0 * p2 * p0 + q1 * q1 + 2.0 * q2 * q0,
                2.0 * (p1 * p0 + q1 * q0),
                p0 * p0 + q0 * q0,
            ],
            axis=1,
        )
        # An overflow shows as a speed that is not finite, reported below.
        finite = np.isfinite(quartic).all(axis=1)
        cubic = quartic[:, :4] * np.array([4.0, 3.0, 2.0, 1.0])
        roots = _real_roots(np.where(finite[:, None], cubic, 0.0))
        inside = (roots > 0.0) & (roots < h[:, None])
        candidates = np.concatenate(
            [np.zeros((len(h), 1)), h[:, None], np.where(inside, roots, 0.0)], axis=1
        )
        # The speed from the velocity's components: the quartic expanded cancels near
        # its minimum, where this is accurate.
        vx = (p2[:, None] * candidates + p1[:, None]) * candidates + p0[:, None]
        vy = (q2[:, None] * candidates + q1[:, None]) * candidates + q0[:, None]
        lowest = (vx * vx + vy * vy).min(axis=1)
    overflow = ~(finite & np.isfinite(lowest))
    cusp = ~overflow & (lowest < _MIN_SPEED**2)
    bad = np.flatnonzero(overflow | cusp)
    if bad.size:
        k = int(bad[0])
        if overflow[k]:
            raise ValueError(_overflow(chords))
        raise ValueError(
            f"`points` must not double back, but the spline has a cusp between "
            f"points[{k}] and points[{k + 1}]."
        )


def _real_roots(cubic: np.ndarray) -> np.ndarray:
    """The real roots of each row's polynomial (coefficients from s^3 down, leading zeros
    allowed), NaN where a row has fewer: a root whose imaginary part is below 1e-12."""
    n = len(cubic)
    roots = np.full((n, 3), np.nan)
    # Each row's degree, once its leading zeros are dropped (numpy.roots drops them).
    lead = np.argmax(cubic != 0.0, axis=1)
    lead[~(cubic != 0.0).any(axis=1)] = 3  # a zero polynomial: no root
    for degree in (3, 2, 1):
        rows = np.flatnonzero(lead == 3 - degree)
        if not rows.size:
            continue
        poly = cubic[rows, 3 - degree :]
        companion = np.zeros((len(rows), degree, degree))
        companion[:, 0, :] = -poly[:, 1:] / poly[:, :1]
        companion[:, np.arange(1, degree), np.arange(degree - 1)] = 1.0
        ok = np.isfinite(companion).all(axis=(1, 2))
        found = np.full((len(rows), degree), np.nan + 0j)
        if ok.any():
            found[ok] = np.linalg.eigvals(companion[ok])
        real = np.where(np.abs(found.imag) < 1e-12, found.real, np.nan)
        roots[rows, :degree] = real
    return roots


def read_waypoints_csv(file: str | Path) -> list[tuple[float, float]]:
    """The ``(x, y)`` rows of a CSV file with a header naming columns ``x`` and ``y``.

    Other columns are ignored. Errors name the file and the problem in one line; rows are
    counted from 1 for the first row after the header.
    """
    path = Path(file)
    if path.is_dir():
        raise IsADirectoryError(f"waypoints file {str(path)!r} is a folder, not a file.")
    if not path.is_file():
        raise FileNotFoundError(f"waypoints file {str(path)!r} does not exist.")
    try:
        return _read_rows(path)
    except csv.Error as exc:  # a cell longer than the reader's limit, a NUL byte, ...
        raise ValueError(f"waypoints file {str(path)!r} cannot be read as CSV: {exc}.") from None
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"waypoints file {str(path)!r} is not UTF-8 text ({exc.reason})."
        ) from None


def _read_rows(path: Path) -> list[tuple[float, float]]:
    with path.open(newline="", encoding="utf-8-sig") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            raise ValueError(f"waypoints file {str(path)!r} is empty: expected a header with x, y.")
        columns = [name.strip() for name in header]
        for key in ("x", "y"):
            if key not in columns:
                raise ValueError(
                    f"waypoints file {str(path)!r} has no column {key!r} (columns: {columns})."
                )
            if columns.count(key) > 1:
                raise ValueError(
                    f"waypoints file {str(path)!r} has {columns.count(key)} columns {key!r}: "
                    f"which one holds the waypoints is ambiguous (columns: {columns})."
                )
        ix, iy = columns.index("x"), columns.index("y")
        points = []
        for row_number, row in enumerate(reader, start=1):
            if not row:
                continue
            if any(cell.strip() for cell in row[len(columns) :]):
                # e.g. decimal commas, ``1,5,2,5``: read as x=1, y=5 it would be wrong silently.
                # (Empty cells past the header's, a spreadsheet's trailing commas, are none.)
                raise ValueError(
                    f"waypoints file {str(path)!r}, row {row_number}: {len(row)} cells, but "
                    f"the header names {len(columns)} columns (got {row})."
                )
            points.append(
                (
                    _number(row, ix, "x", path, row_number),
                    _number(row, iy, "y", path, row_number),
                )
            )
    if len(points) < 2:
        raise ValueError(
            f"waypoints file {str(path)!r} must hold at least two rows, but holds {len(points)}."
        )
    return points


def _number(row: list[str], index: int, key: str, path: Path, row_number: int) -> float:
    text = row[index].strip() if index < len(row) else ""
    try:
        if "_" in text:  # Python's float takes 1_0 as 10; no CSV reader does
            raise ValueError(text)
        value = float(text)
    except ValueError:
        raise ValueError(
            f"waypoints file {str(path)!r}, row {row_number}: {key} must be a number, "
            f"but got {text!r}."
        ) from None
    if not math.isfinite(value):
        raise ValueError(
            f"waypoints file {str(path)!r}, row {row_number}: {key} must be finite, "
            f"but got {text!r}."
        )
    return value
