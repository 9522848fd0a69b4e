"""Desired paths."""

from curvtrack.paths.base import DesiredPath, PathPoint
from curvtrack.paths.polynomial import PolynomialPath

__all__ = ["DesiredPath", "PathPoint", "PolynomialPath"]
