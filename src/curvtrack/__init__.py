"""curvtrack: curvature-theory path tracking for planar two-DOF robots.

The names most scripts need are here; all but the speed ratios load on first use, so that
``import curvtrack`` stays cheap. ``curvtrack.speed_ratios`` is the module of the speed
ratios; :func:`rr_speed_ratios` is the RR arm's, by the pole and the inflection circle.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from curvtrack._lazy import attach
from curvtrack.speed_ratios import SpeedRatios, rr_speed_ratios

if TYPE_CHECKING:
    from curvtrack.config import load_track_config, run_track
    from curvtrack.mechanisms import RRArm
    from curvtrack.results import TrackResult
    from curvtrack.settings import TrackerSettings
    from curvtrack.tracker import track

__version__ = "0.1.0"

__all__ = [
    "RRArm",
    "SpeedRatios",
    "TrackResult",
    "TrackerSettings",
    "__version__",
    "load_track_config",
    "rr_speed_ratios",
    "run_track",
    "track",
]

_HOMES = {
    "RRArm": "curvtrack.mechanisms",
    "TrackResult": "curvtrack.results",
    "TrackerSettings": "curvtrack.settings",
    "load_track_config": "curvtrack.config",
    "run_track": "curvtrack.config",
    "track": "curvtrack.tracker",
}

__getattr__, __dir__ = attach(__name__, _HOMES)
