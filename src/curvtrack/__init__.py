"""curvtrack: curvature-theory path tracking for planar two-DOF robots.

The names most scripts need are here; all but the speed ratios load on first use, so that
``import curvtrack`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from curvtrack.speed_ratios import SpeedRatios, speed_ratios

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
    "run_track",
    "speed_ratios",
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


def __dir__() -> list[str]:
    # The names loaded on first use too, for completion and help().
    return sorted({*globals(), *__all__})


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module 'curvtrack' has no attribute {name!r}")
