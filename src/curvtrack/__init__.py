"""curvtrack: curvature-theory path tracking for planar two-DOF robots."""

from curvtrack.speed_ratios import SpeedRatios, speed_ratios

__version__ = "0.1.0"

__all__ = ["SpeedRatios", "__version__", "speed_ratios"]
