"""Joint trajectories and the position error against the increment number (Fig. 7).

:func:`joints_error_plot_data` computes everything that is drawn;
:func:`plot_joints_error` only draws it, so tests can check the content without drawing.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from curvtrack.results import TrackResult

__all__ = ["DrivingSpan", "JointsErrorPlotData", "joints_error_plot_data", "plot_joints_error"]


class DrivingSpan(NamedTuple):
    """A run of steps ``first_step..last_step`` (inclusive) with one driving variable.

    The driving variable logged at a step is the one incremented from that step on, so
    the span drives the motion from ``first_step`` to ``last_step + 1``.
    """

    first_step: int
    last_step: int
    driving: str  # "lambda" or "mu"


@dataclass(frozen=True, kw_only=True, slots=True)
class JointsErrorPlotData:
    """What the Fig. 7-style figure shows (angles in degrees, lengths in mm)."""

    steps: tuple[int, ...]
    lambda_deg: tuple[float, ...]
    mu_deg: tuple[float, ...]
    #: Runs of the driving variable: they cover every step once, in order.
    spans: tuple[DrivingSpan, ...]
    position_error: tuple[float, ...]
    limit: float
    correction_steps: tuple[int, ...]
    correction_error: tuple[float, ...]
    title: str
    xlabel: str = "increment number"
    joints_ylabel: str = "joint angle (deg)"
    error_ylabel: str = "position error (mm)"
    lambda_label: str = r"$\lambda$"
    mu_label: str = r"$\mu$"
    error_label: str = "position error"
    limit_label: str = "permissible position error"
    correction_label: str = "correction points"


def driving_spans(steps: list[int], driving: list[str]) -> tuple[DrivingSpan, ...]:
    """The runs of equal consecutive entries of ``driving``, as step ranges."""
    spans = []
    k = 0
    for value, group in itertools.groupby(driving):
        n = sum(1 for _ in group)
        spans.append(DrivingSpan(steps[k], steps[k + n - 1], str(value)))
        k += n
    return tuple(spans)


def joints_error_plot_data(result: TrackResult) -> JointsErrorPlotData:
    """The data of :func:`plot_joints_error` for one run."""
    log = result.log
    corrections = [k for k, c in enumerate(log.correction) if c]
    return JointsErrorPlotData(
        steps=tuple(log.step),
        lambda_deg=tuple(math.degrees(v) for v in log.lam),
        mu_deg=tuple(math.degrees(v) for v in log.mu),
        spans=driving_spans(log.step, [str(d) for d in log.driving]),
        position_error=tuple(log.position_error),
        limit=result.settings.position_error_limit,
        correction_steps=tuple(log.step[k] for k in corrections),
        correction_error=tuple(log.position_error[k] for k in corrections),
        title=f"Tracking {result.path.name}: joint angles and position error",
    )


_SPAN_STYLE = {"lambda": ("tab:blue", r"$\lambda$ driving"), "mu": ("tab:orange", r"$\mu$ driving")}


def _shade_spans(ax: Axes, data: JointsErrorPlotData, *, text: bool) -> None:
    end = data.steps[-1]
    labelled: set[str] = set()
    for span in data.spans:
        color, label = _SPAN_STYLE[span.driving]
        hi = min(span.last_step + 1, end)
        ax.axvspan(
            span.first_step,
            hi,
            color=color,
            alpha=0.08,
            lw=0,
            label=None if span.driving in labelled or not text else label,
        )
        labelled.add(span.driving)
        if text:
            ax.text(
                0.5 * (span.first_step + hi),
                0.97,
                label,
                transform=ax.get_xaxis_transform(),
                ha="center",
                va="top",
                fontsize="small",
                color=color,
            )


def plot_joints_error(result: TrackResult) -> Figure:
    """Draw the Fig. 7-style figure of ``result``: (a) joint angles, (b) position error."""
    from matplotlib.figure import Figure

    data = joints_error_plot_data(result)
    fig = Figure(figsize=(7.0, 7.0), layout="constrained")
    ax_joints, ax_error = fig.subplots(2, 1, sharex=True)
    fig.suptitle(data.title)

    _shade_spans(ax_joints, data, text=True)
    ax_joints.plot(data.steps, data.lambda_deg, color="tab:blue", label=data.lambda_label)
    ax_joints.plot(data.steps, data.mu_deg, color="tab:orange", label=data.mu_label)
    ax_joints.set_ylabel(data.joints_ylabel)
    ax_joints.set_title("(a) joint trajectories", loc="left", fontsize="medium")
    ax_joints.grid(True, lw=0.3)
    ax_joints.legend(loc="best", fontsize="small")

    _shade_spans(ax_error, data, text=False)
    ax_error.plot(data.steps, data.position_error, color="black", lw=1.2, label=data.error_label)
    ax_error.axhline(data.limit, color="tab:red", ls="--", lw=1.0, label=data.limit_label)
    ax_error.plot(
        data.correction_steps,
        data.correction_error,
        ls="none",
        marker="o",
        mfc="none",
        color="tab:red",
        label=data.correction_label,
    )
    ax_error.set_xlabel(data.xlabel)
    ax_error.set_ylabel(data.error_ylabel)
    ax_error.set_ylim(bottom=0.0)
    ax_error.set_title("(b) position error", loc="left", fontsize="medium")
    ax_error.grid(True, lw=0.3)
    ax_error.legend(loc="upper right", fontsize="small")
    return fig
