"""The Fig. 6- and Fig. 7-style figures: their data against the run, then the drawing."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
import pytest

from curvtrack.mechanisms import RRArm
from curvtrack.paths import PolynomialPath
from curvtrack.results import TrackResult
from curvtrack.settings import TrackerSettings
from curvtrack.tracker import track
from curvtrack.visualization import (
    joints_error_plot_data,
    path_plot_data,
    plot_joints_error,
    plot_path,
)

matplotlib.use("Agg")

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def result(paper_arm: RRArm, paper_path: PolynomialPath) -> TrackResult:
    return track(paper_arm, paper_path, TrackerSettings(), math.radians(-10.0), math.radians(20.0))


@pytest.fixture
def table(result: TrackResult) -> pd.DataFrame:
    return result.to_pandas()


def _correction_rows(table: pd.DataFrame) -> pd.DataFrame:
    return table[table["correction"]]


# -- Fig. 6: the path figure's data -------------------------------------------------------


def test_generated_path_is_point_c_of_each_step(result: TrackResult, table: pd.DataFrame) -> None:
    data = path_plot_data(result)
    np.testing.assert_array_equal(data.generated_x, table["x"].to_numpy())
    np.testing.assert_array_equal(data.generated_y, table["y"].to_numpy())


def test_desired_path_lies_on_the_polynomial(
    result: TrackResult, paper_path: PolynomialPath
) -> None:
    data = path_plot_data(result)
    x = np.asarray(data.desired_x)
    assert x[0] == pytest.approx(paper_path.x_start)
    assert x[-1] == pytest.approx(paper_path.x_end)
    expected_y = [paper_path.y(v) for v in x]
    np.testing.assert_allclose(data.desired_y, expected_y, rtol=0, atol=1e-9)
    # Drawn densely enough to look smooth: the curve strays from its chords by a tenth of
    # a millimetre at most (a chord of the whole is off by far more), and in order.
    gaps = np.hypot(np.diff(x), np.diff(data.desired_y))
    assert gaps.max() < 10.0
    assert np.all(np.diff(x) < 0.0)  # this path runs towards -x
    for a, b in itertools.pairwise(range(len(x))):
        mid = 0.5 * (x[a] + x[b])
        chord_y = 0.5 * (data.desired_y[a] + data.desired_y[b])
        assert abs(paper_path.y(mid) - chord_y) < 0.1


def test_correction_points_are_the_rows_flagged_correction(
    result: TrackResult, table: pd.DataFrame
) -> None:
    data = path_plot_data(result)
    rows = _correction_rows(table)
    assert data.correction_steps == tuple(rows["step"])
    np.testing.assert_array_equal(data.correction_x, rows["x"].to_numpy())
    np.testing.assert_array_equal(data.correction_y, rows["y"].to_numpy())
    # The paper's run: speed ratios at eight steps, the first being the start.
    assert len(data.correction_steps) == result.summary.corrections
    assert data.correction_steps[0] == 0


def test_arm_is_drawn_at_start_end_and_each_correction_point(
    result: TrackResult, table: pd.DataFrame, paper_arm: RRArm
) -> None:
    data = path_plot_data(result)
    first, last = int(table["step"].iloc[0]), int(table["step"].iloc[-1])
    expected = sorted({first, last, *_correction_rows(table)["step"]})
    assert [arm.step for arm in data.skeletons] == expected
    roles = [arm.role for arm in data.skeletons]
    assert roles[0] == "start"
    assert roles[-1] == "end"
    assert set(roles[1:-1]) == {"correction"}

    by_step = table.set_index("step")
    for arm in data.skeletons:
        assert (arm.x[0], arm.y[0]) == (0.0, 0.0)  # the base A*
        row = by_step.loc[arm.step]
        assert arm.x[-1] == pytest.approx(row["x"], abs=1e-9)
        assert arm.y[-1] == pytest.approx(row["y"], abs=1e-9)
        assert math.hypot(arm.x[1] - arm.x[0], arm.y[1] - arm.y[0]) == pytest.approx(paper_arm.l1)
        assert math.hypot(arm.x[2] - arm.x[1], arm.y[2] - arm.y[1]) == pytest.approx(paper_arm.l2)
        # Link 1 at the angle lambda of that step.
        assert math.degrees(math.atan2(arm.y[1], arm.x[1])) == pytest.approx(
            row["lambda_deg"], abs=1e-9
        )


# -- Fig. 7: the joints and error figure's data ---------------------------------------------


def test_joint_angles_in_degrees_against_increment_number(
    result: TrackResult, table: pd.DataFrame
) -> None:
    data = joints_error_plot_data(result)
    assert data.steps == tuple(table["step"])
    assert data.steps == tuple(range(len(table)))
    np.testing.assert_allclose(data.lambda_deg, table["lambda_deg"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(data.mu_deg, table["mu_deg"], rtol=0, atol=1e-12)
    # The paper's initial pose.
    assert data.lambda_deg[0] == pytest.approx(-10.0)
    assert data.mu_deg[0] == pytest.approx(20.0)


def test_driving_spans_cover_every_step_once_and_agree_with_the_table(
    result: TrackResult, table: pd.DataFrame
) -> None:
    spans = joints_error_plot_data(result).spans
    assert spans[0].first_step == table["step"].iloc[0]
    assert spans[-1].last_step == table["step"].iloc[-1]
    covered: list[int] = []
    for span in spans:
        assert span.first_step <= span.last_step
        assert span.driving in {"lambda", "mu"}
        covered.extend(range(span.first_step, span.last_step + 1))
    assert covered == list(table["step"])  # contiguous, each step exactly once
    for before, after in itertools.pairwise(spans):
        assert after.first_step == before.last_step + 1
        assert after.driving != before.driving  # maximal runs
    driving = table.set_index("step")["driving"]
    for span in spans:
        assert set(driving.loc[span.first_step : span.last_step]) == {span.driving}


def test_driving_spans_of_the_paper_run_start_with_mu(result: TrackResult) -> None:
    # Section 4: lambda is near a dwell at the start, so mu drives first, then lambda.
    spans = joints_error_plot_data(result).spans
    assert [s.driving for s in spans] == ["mu", "lambda"]


def test_error_panel_data(result: TrackResult, table: pd.DataFrame) -> None:
    data = joints_error_plot_data(result)
    assert data.limit == result.settings.position_error_limit == 10.0
    np.testing.assert_array_equal(data.position_error, table["position_error"].to_numpy())
    rows = _correction_rows(table)
    assert data.correction_steps == tuple(rows["step"])
    np.testing.assert_array_equal(data.correction_error, rows["position_error"].to_numpy())
    assert data.correction_steps == path_plot_data(result).correction_steps


def test_limit_follows_the_settings(paper_arm: RRArm, paper_path: PolynomialPath) -> None:
    settings = TrackerSettings(position_error_limit=3.0)
    run = track(paper_arm, paper_path, settings, math.radians(-10.0), math.radians(20.0))
    assert joints_error_plot_data(run).limit == 3.0


def test_plot_data_is_frozen(result: TrackResult) -> None:
    data = path_plot_data(result)
    with pytest.raises(dataclasses.FrozenInstanceError, match="cannot assign to field 'title'"):
        data.title = "other"  # type: ignore[misc]


# -- drawing -----------------------------------------------------------------------------------


def _line(ax: matplotlib.axes.Axes, label: str) -> matplotlib.lines.Line2D:
    lines = [line for line in ax.get_lines() if line.get_label() == label]
    assert len(lines) == 1, [line.get_label() for line in ax.get_lines()]
    return lines[0]


def test_plot_path_draws_the_plot_data(result: TrackResult) -> None:
    data = path_plot_data(result)
    fig = plot_path(result)
    (ax,) = fig.axes
    desired = _line(ax, data.desired_label)
    np.testing.assert_array_equal(desired.get_xdata(), data.desired_x)
    np.testing.assert_array_equal(desired.get_ydata(), data.desired_y)
    generated = _line(ax, data.generated_label)
    np.testing.assert_array_equal(generated.get_xdata(), data.generated_x)
    np.testing.assert_array_equal(generated.get_ydata(), data.generated_y)
    marks = _line(ax, data.correction_label)
    np.testing.assert_array_equal(marks.get_xdata(), data.correction_x)
    np.testing.assert_array_equal(marks.get_ydata(), data.correction_y)
    arms = [line for line in ax.get_lines() if np.asarray(line.get_xdata()).size == 3]
    assert len(arms) == len(data.skeletons)
    for line, arm in zip(arms, data.skeletons, strict=True):
        np.testing.assert_array_equal(line.get_xdata(), arm.x)
        np.testing.assert_array_equal(line.get_ydata(), arm.y)
    assert ax.get_aspect() == 1.0
    assert "mm" in ax.get_xlabel()
    assert "mm" in ax.get_ylabel()
    legend = ax.get_legend()
    assert legend is not None
    texts = {t.get_text() for t in legend.get_texts()}
    assert {data.desired_label, data.generated_label, data.correction_label} <= texts


def test_plot_path_on_given_axes(result: TrackResult) -> None:
    from matplotlib.figure import Figure

    fig = Figure()
    ax = fig.add_subplot()
    assert plot_path(result, ax=ax) is fig
    assert len(ax.get_lines()) > 0


def test_plot_joints_error_draws_the_plot_data(result: TrackResult) -> None:
    data = joints_error_plot_data(result)
    fig = plot_joints_error(result)
    ax_joints, ax_error = fig.axes
    lam = _line(ax_joints, data.lambda_label)
    np.testing.assert_array_equal(lam.get_xdata(), data.steps)
    np.testing.assert_array_equal(lam.get_ydata(), data.lambda_deg)
    mu = _line(ax_joints, data.mu_label)
    np.testing.assert_array_equal(mu.get_ydata(), data.mu_deg)
    # One shaded band per driving span, as wide as the span (to the next span's first
    # step; the last to the last step), labelled with its driving variable.
    assert len(ax_joints.patches) == len(data.spans)
    last = data.steps[-1]
    for patch, span in zip(ax_joints.patches, data.spans, strict=True):
        if hasattr(patch, "get_width"):  # matplotlib >= 3.9 draws a Rectangle
            lo, hi = patch.get_x(), patch.get_x() + patch.get_width()
        else:
            xs = np.asarray(patch.get_xy())[:, 0]
            lo, hi = xs.min(), xs.max()
        assert (lo, hi) == (span.first_step, min(span.last_step + 1, last))
    assert data.spans[0].first_step == 0
    assert min(data.spans[-1].last_step + 1, last) == last
    span_texts = [t.get_text() for t in ax_joints.texts]
    assert len(span_texts) == len(data.spans)
    for text, span in zip(span_texts, data.spans, strict=True):
        assert ("lambda" if span.driving == "lambda" else "mu") in text

    error = _line(ax_error, data.error_label)
    np.testing.assert_array_equal(error.get_xdata(), data.steps)
    np.testing.assert_array_equal(error.get_ydata(), data.position_error)
    limit = _line(ax_error, data.limit_label)
    assert set(np.asarray(limit.get_ydata()).tolist()) == {data.limit}
    marks = _line(ax_error, data.correction_label)
    np.testing.assert_array_equal(marks.get_xdata(), data.correction_steps)
    np.testing.assert_array_equal(marks.get_ydata(), data.correction_error)
    assert ax_error.get_xlabel() == data.xlabel


def test_result_plot_gives_both_figures(result: TrackResult) -> None:
    path_fig, joints_fig = result.plot()
    assert len(path_fig.axes) == 1
    assert len(joints_fig.axes) == 2


@pytest.mark.parametrize("draw", [plot_path, plot_joints_error])
def test_figures_save_as_png(result: TrackResult, tmp_path: Path, draw: object) -> None:
    target = tmp_path / "figure.png"
    fig = draw(result)  # type: ignore[operator]
    fig.savefig(target)
    data = target.read_bytes()
    assert len(data) > 1000
    assert data.startswith(PNG_SIGNATURE)


def test_importing_visualization_does_not_import_matplotlib() -> None:
    import subprocess
    import sys

    code = (
        "import sys, curvtrack.visualization; "
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
