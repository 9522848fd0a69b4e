"""The desired and the generated path with the arm drawn at its correction points (Fig. 6).

:func:`path_plot_data` computes everything that is drawn; :func:`plot_path` only draws it,
so tests can check the figure's content without drawing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from curvtrack.results import TrackResult

__all__ = ["ArmSkeleton", "PathPlotData", "path_plot_data", "plot_path"]

#: Points on the desired path drawn as its curve.
DESIRED_SAMPLES = 400

ArmRole = Literal["start", "correction", "end"]


@dataclass(frozen=True, kw_only=True, slots=True)
class ArmSkeleton:
    """The arm at one step: joint positions from the base to the tracked point C (mm)."""

    step: int
    role: ArmRole
    x: tuple[float, ...]
    y: tuple[float, ...]


@dataclass(frozen=True, kw_only=True, slots=True)
class PathPlotData:
    """What the Fig. 6-style figure shows (lengths in mm)."""

    desired_x: tuple[float, ...]
    desired_y: tuple[float, ...]
    generated_x: tuple[float, ...]
    generated_y: tuple[float, ...]
    #: The arm at the start, at each correction point and at the end, in step order, each
    #: step once (the start is also the first correction point).
    skeletons: tuple[ArmSkeleton, ...]
    correction_steps: tuple[int, ...]
    correction_x: tuple[float, ...]
    correction_y: tuple[float, ...]
    title: str
    xlabel: str = "x (mm)"
    ylabel: str = "y (mm)"
    desired_label: str = "desired path"
    generated_label: str = "generated path"
    correction_label: str = "correction points"


def path_plot_data(result: TrackResult) -> PathPlotData:
    """The data of :func:`plot_path` for one run."""
    log = result.log
    desired_x, desired_y = result.path.sample(DESIRED_SAMPLES)
    corrections = [k for k, c in enumerate(log.correction) if c]
    last = len(log.step) - 1
    arm_rows = sorted({0, last, *corrections})
    skeletons = []
    for k in arm_rows:
        joints = result.mechanism.skeleton(log.lam[k], log.mu[k])
        role: ArmRole = "start" if k == 0 else ("end" if k == last else "correction")
        skeletons.append(
            ArmSkeleton(
                step=log.step[k],
                role=role,
                x=tuple(p[0] for p in joints),
                y=tuple(p[1] for p in joints),
            )
        )
    return PathPlotData(
        desired_x=tuple(desired_x),
        desired_y=tuple(desired_y),
        generated_x=tuple(log.x),
        generated_y=tuple(log.y),
        skeletons=tuple(skeletons),
        correction_steps=tuple(log.step[k] for k in corrections),
        correction_x=tuple(log.x[k] for k in corrections),
        correction_y=tuple(log.y[k] for k in corrections),
        title=f"Path tracking: {result.path.name} path, {result.mechanism.name} mechanism",
    )


_ARM_STYLE: dict[ArmRole, tuple[str, str]] = {
    "start": ("tab:green", "arm at start"),
    "correction": ("0.6", "arm at correction points"),
    "end": ("tab:red", "arm at end"),
}


def _root_figure(ax: Axes) -> Figure:
    from matplotlib.figure import Figure

    fig: object
    try:
        fig = ax.get_figure(root=True)
    except TypeError:  # matplotlib < 3.10: no `root`, and no subfigures in play here
        fig = ax.get_figure()
    if not isinstance(fig, Figure):
        raise ValueError(f"`ax` must belong to a figure, but got {fig!r}.")
    return fig


def plot_path(result: TrackResult, ax: Axes | None = None) -> Figure:
    """Draw the Fig. 6-style figure of ``result``, on ``ax`` or on a new figure."""
    data = path_plot_data(result)
    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7.0, 6.0), layout="constrained")
        ax = fig.add_subplot()
    else:
        fig = _root_figure(ax)
    ax.plot(data.desired_x, data.desired_y, color="tab:blue", lw=1.5, label=data.desired_label)
    ax.plot(
        data.generated_x,
        data.generated_y,
        color="tab:orange",
        lw=1.2,
        ls="--",
        label=data.generated_label,
    )
    labelled: set[ArmRole] = set()
    for arm in data.skeletons:
        color, label = _ARM_STYLE[arm.role]
        ax.plot(
            arm.x,
            arm.y,
            color=color,
            lw=1.0,
            marker="o",
            ms=3,
            zorder=1,
            label=None if arm.role in labelled else label,
        )
        labelled.add(arm.role)
    ax.plot(
        data.correction_x,
        data.correction_y,
        ls="none",
        marker="x",
        ms=7,
        mew=1.5,
        color="black",
        label=data.correction_label,
    )
    ax.set_aspect("equal")
    ax.set_xlabel(data.xlabel)
    ax.set_ylabel(data.ylabel)
    ax.set_title(data.title)
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig
