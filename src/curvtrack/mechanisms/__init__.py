"""Mechanisms: the two-DOF systems the tracker coordinates."""

from curvtrack.mechanisms.base import JointSpaceSpeedRatios, Mechanism
from curvtrack.mechanisms.rr import RRArm, UnreachableError

__all__ = ["JointSpaceSpeedRatios", "Mechanism", "RRArm", "UnreachableError"]
