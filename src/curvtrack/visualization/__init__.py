"""Figures of a tracking run, like the paper's Figs. 6 and 7.

Each figure has a ``*_plot_data`` function that computes what is drawn and a ``plot_*``
function that draws it. matplotlib is imported only when drawing.
"""

from curvtrack.visualization.joints_error import (
    DrivingSpan,
    JointsErrorPlotData,
    joints_error_plot_data,
    plot_joints_error,
)
from curvtrack.visualization.path_figure import (
    ArmSkeleton,
    PathPlotData,
    path_plot_data,
    plot_path,
)

__all__ = [
    "ArmSkeleton",
    "DrivingSpan",
    "JointsErrorPlotData",
    "PathPlotData",
    "joints_error_plot_data",
    "path_plot_data",
    "plot_joints_error",
    "plot_path",
]
