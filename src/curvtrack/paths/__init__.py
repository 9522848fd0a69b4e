"""Desired paths."""

from curvtrack.paths.base import DesiredPath, PathPoint
from curvtrack.paths.circle import CirclePath
from curvtrack.paths.line import LinePath
from curvtrack.paths.polynomial import PolynomialPath
from curvtrack.paths.waypoints import WaypointsPath, read_waypoints_csv

__all__ = [
    "CirclePath",
    "DesiredPath",
    "LinePath",
    "PathPoint",
    "PolynomialPath",
    "WaypointsPath",
    "read_waypoints_csv",
]
