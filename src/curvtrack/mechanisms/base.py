"""The interface the tracker needs from a two-degree-of-freedom positioner.

The tracker never looks inside a mechanism: it asks for the tracked point, the partial
derivatives of that point in the two control variables, the speed ratios for a desired
tangent and curvature, and whether a point or pose is still inside the workspace. Every
method takes and returns plain floats, because the tracker calls them once per step.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from curvtrack.speed_ratios import SpeedRatios, speed_ratios_from_partials

__all__ = ["JointSpaceSpeedRatios", "Mechanism"]


@runtime_checkable
class Mechanism(Protocol):
    """A planar two-DOF system with control variables ``(lam, mu)`` in radians.

    It must be hashable and immutable (a frozen dataclass, as :class:`RRArm`): a path
    keeps what it derives with a mechanism (the reachable length) keyed by it."""

    @property
    def name(self) -> str: ...

    def position(self, lam: float, mu: float) -> tuple[float, float]:
        """The tracked point C (mm)."""
        ...

    def partials(
        self, lam: float, mu: float
    ) -> tuple[float, float, float, float, float, float, float, float, float, float]:
        """``C_lam, C_mu, C_lamlam, C_lammu, C_mumu`` as ten floats (x then y of each)."""
        ...

    def speed_ratios(
        self, lam: float, mu: float, tx: float, ty: float, curvature: float
    ) -> SpeedRatios:
        """Speed ratios for a desired unit tangent ``(tx, ty)`` and signed curvature (1/mm)."""
        ...

    def reach_margin(self, x: float, y: float) -> float:
        """Distance (mm) from the point to the workspace boundary: positive inside."""
        ...

    def branch(self, lam: float, mu: float) -> int:
        """The assembly branch of a pose (+1 or -1); 0 on a singular pose.

        The tracker ends a run at the workspace boundary when the branch changes, since the
        arm then passed through a singular pose.
        """
        ...

    def inverse(self, x: float, y: float, branch: int) -> tuple[float, float]:
        """The pose ``(lam, mu)`` that puts C at ``(x, y)`` on the given branch."""
        ...

    def skeleton(self, lam: float, mu: float) -> list[tuple[float, float]]:
        """Joint positions from the base to C, for drawing the mechanism."""
        ...


class JointSpaceSpeedRatios:
    """Mixin giving any mechanism with :meth:`partials` its speed ratios.

    It uses the joint-space route (differential geometry of the coordinated curve), which
    holds for every two-DOF system, so a new mechanism needs only its kinematics.
    """

    # No ``partials`` here, not even one that raises: mixed in first, as a mixin is, it
    # would hide the mechanism's own.
    def speed_ratios(
        self: _HasPartials, lam: float, mu: float, tx: float, ty: float, curvature: float
    ) -> SpeedRatios:
        return speed_ratios_from_partials(self.partials(lam, mu), tx, ty, curvature)


class _HasPartials(Protocol):
    def partials(
        self, lam: float, mu: float
    ) -> tuple[float, float, float, float, float, float, float, float, float, float]: ...
